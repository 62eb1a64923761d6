"""Seconds per frame of detection: MediaPipe Holistic alone, and the hand fallback on top of it
(MediaPipe Hands on the frame and the wrist crop where Holistic missed a hand, then bridging;
:mod:`dexavatar.video.hands`).

Run: ``python tests/benchmarks/bm_hand_fallback.py [VIDEO] [--mask K]``. Without VIDEO, a clip
rendered from the open model; ``--mask K`` drops Holistic's hands on every K-th frame first (the
rendered signer's hands are always found, so the fallback would otherwise have nothing to do).
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("video", nargs="?")
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--mask", type=int, default=0, metavar="K")
    args = ap.parse_args(argv)
    from dexavatar.video.detect import detect_holistic
    from dexavatar.video.hands import recover_hands
    from dexavatar.video.io import read_frames

    if args.video:
        frames, _ = read_frames(args.video, max_frames=args.frames, progress=False)
    else:
        from dexavatar.video.demo import demo_clip

        with tempfile.TemporaryDirectory() as d:
            path = demo_clip(Path(d) / "clip.mp4", frames=args.frames)
            frames, _ = read_frames(path, progress=False)
    T = len(frames)
    t0 = time.perf_counter()
    kp, raw = detect_holistic(frames, progress=False, return_raw=True)
    holistic = (time.perf_counter() - t0) / T
    if args.mask:
        for t in range(0, T, args.mask):
            kp.conf[t, 91:133] = 0
            kp.xy[t, 91:133] = 0
    t0 = time.perf_counter()
    _, rep = recover_hands(frames, kp, raw)
    fallback = (time.perf_counter() - t0) / T
    print(f"{T} frames {frames.shape[2]}x{frames.shape[1]}: Holistic {holistic:.4f} s/frame, "
          f"fallback {fallback:.4f} s/frame, total {holistic + fallback:.4f} s/frame")
    print(f"detection rate: {rep['detection_rate']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
