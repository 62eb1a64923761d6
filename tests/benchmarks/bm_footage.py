"""Benchmark: fit-video on footage framed as people film themselves, against ground truth.

The synthetic signers of :mod:`dexavatar.synthetic.footage` are rendered in four framings
(laptop webcam, phone selfie, the whole upper body as the control, a whole-body photo), written
as MP4, detected by MediaPipe and fitted by ``fit_video`` with its defaults
(:func:`dexavatar.video.benchmark.run_footage_benchmark`). Prints one row per clip and the table
per framing: TR-V2V (mm; UBody(-F), the scored hands), reprojection (px; body, hands), the share
of detected-hand frames whose fitted hand is more than 100 px off, body reprojection as a share
of the image height, fit seconds per frame.

``--real CLIP``: a real clip (e.g. an ASL dictionary video) cropped here to head and shoulders
(from MediaPipe's shoulders and head on the whole clip; upscaled to at least 480 px high), then
fitted by ``fit_video`` into ``--out`` (overlay video and frames to look at); prints its
reprojection figures and seconds per frame. Nothing is read from outside unless given.

``--busy``: run everything with a second CPU-bound process spinning beside it (a shared machine).

Run: ``python tests/benchmarks/bm_footage.py [--framings webcam,selfie,upper,whole]
[--scripts face,two_hands,fast] [--max-frames N] [--real CLIP] [--out DIR] [--busy]
[--detections DIR]``.
Asserts nothing; say whether the machine was shared when quoting the figures.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _crop_head_and_shoulders(frames: np.ndarray) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """The clip cropped to a box around the head and shoulders (one box for all frames, from
    MediaPipe's median shoulders and nose), upscaled so that it is at least 480 px high."""
    from PIL import Image

    from dexavatar.video.detect import detect_holistic

    kp = detect_holistic(frames, progress=False)
    ok = (kp.conf[:, [0, 5, 6]] > 0.5).all(axis=1)
    if not ok.any():
        raise SystemExit("--real: MediaPipe finds no head and shoulders in the clip")
    nose, ls, rs = (np.median(kp.xy[ok, i], axis=0) for i in (0, 5, 6))
    width = float(np.linalg.norm(ls - rs))
    mid = 0.5 * (ls + rs)
    top = nose[1] - 1.0 * width
    bottom = mid[1] + 0.45 * width
    half = 0.5 * (bottom - top) * 4 / 3  # a 4:3 landscape box, as a webcam
    H, W = frames.shape[1:3]
    x0, x1 = int(max(0, mid[0] - half)), int(min(W, mid[0] + half))
    y0, y1 = int(max(0, top)), int(min(H, bottom))
    crop = frames[:, y0:y1, x0:x1]
    scale = max(1.0, 480.0 / crop.shape[1])
    size = (int(round(crop.shape[2] * scale)) // 2 * 2, int(round(crop.shape[1] * scale)) // 2 * 2)
    out = np.stack([np.asarray(Image.fromarray(f).resize(size, Image.BICUBIC)) for f in crop])
    return out, (x0, y0, x1, y1)


def _real_clip(path: Path, out: Path, body_model, priors) -> None:
    from dexavatar.render import save_png, save_video
    from dexavatar.video.fit_video import fit_video
    from dexavatar.video.io import read_frames

    frames, fps = read_frames(path, progress=False)
    crop, box = _crop_head_and_shoulders(frames)
    out.mkdir(parents=True, exist_ok=True)
    clip = save_video(crop, out / f"{path.stem}_head_and_shoulders.mp4", fps=fps)
    t0 = time.perf_counter()
    target = out / f"{path.stem}_fit"
    shutil.rmtree(target, ignore_errors=True)  # this benchmark's own output of an earlier run
    fit = fit_video(clip, out=target, body_model=body_model, priors=priors, progress=False)
    wall = time.perf_counter() - t0
    r = fit.report
    print(f"\nreal clip {path.name}: {len(frames)} frames {frames.shape[2]}x{frames.shape[1]}, cropped to box {box} "
          f"and scaled to {crop.shape[2]}x{crop.shape[1]}")
    print(f"  reprojection px: body {r['reprojection_px']['body']}, hands {r['reprojection_px']['hands']}; "
          f"body {100 * (r['reprojection_px']['body'] or np.nan) / crop.shape[1]:.2f} % of the height; "
          f"hand detection rate {(r['hands'] or {}).get('detection_rate')}")
    hands = np.array([np.nan if x is None else x for x in r["per_frame_reprojection_px"]["hands"]])
    seen = np.isfinite(hands)
    print(f"  frames with a detected hand {int(seen.sum())}, of which > 100 px: {int((hands[seen] > 100).sum())}; "
          f"hand-far flags {len(r['hands_far']['frames']) if 'hands_far' in r else 'n/a'}; bad fit {r['fit_quality']['bad_fit']}")
    print(f"  fit-video {wall:.1f} s in all, {wall / len(frames):.3f} s/frame; fit {r['seconds_per_frame']['fit']} s/frame, "
          f"threads {r.get('threads')}")
    if fit.overlay_frames is not None:
        sel = np.linspace(0, len(crop) - 1, 6).astype(int)
        save_png(np.concatenate([fit.overlay_frames[i] for i in sel], axis=1), out / f"{path.stem}_overlay_strip.png")
        print(f"  overlay frames {sel.tolist()}: {out / (path.stem + '_overlay_strip.png')}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--framings", default="webcam,selfie,upper,whole")
    ap.add_argument("--scripts", default="face,two_hands,fast")
    ap.add_argument("--max-frames", type=int, default=None, help="shorten every clip (default: whole, ~35-70 frames)")
    ap.add_argument("--real", type=Path, default=None, help="a real clip to crop to head and shoulders and fit")
    ap.add_argument("--real-only", action="store_true", help="only the real clip")
    ap.add_argument("--out", type=Path, default=None, help="write the tables (CSV) and the real clip's outputs here")
    ap.add_argument("--no-photos", action="store_true", help="skip the one-frame photos of each clip")
    ap.add_argument("--busy", action="store_true", help="a second CPU-bound process spins beside the benchmark")
    ap.add_argument("--detections", type=Path, default=None,
                    help="cache each clip's MediaPipe detections here (an A/B of two settings fits the same keypoints)")
    args = ap.parse_args()

    import pandas as pd
    import torch

    from dexavatar.body_model import load_body_model
    from dexavatar.fitting.fit import load_priors
    from dexavatar.fitting.methods import load_method
    from dexavatar.video.benchmark import run_footage_benchmark, summarise_footage

    torch.set_num_threads(int(os.environ.get("DEXAVATAR_THREADS", "1")))
    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 40)
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy else None
    try:
        print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
              f"threads {torch.get_num_threads()}, {'a second CPU-bound job beside it' if busy else 'no other job started'}",
              flush=True)
        model = load_body_model()
        priors = load_priors(load_method("dexavatar"), model, train_if_missing="quick", shipped=True)
        out = args.out or Path(tempfile.mkdtemp(prefix="bm-footage-"))
        if not args.real_only:
            rows = run_footage_benchmark(args.framings.split(","), args.scripts.split(","), max_frames=args.max_frames,
                                         body_model=model, priors=priors, photos=not args.no_photos,
                                         detections=args.detections)
            cols = ["clip", "frames", "UBody(-F)", "Hands", "reproj_body_px", "reproj_hands_px", "hand_frames",
                    "lost_hand_frames", "flagged_frames", "fit_s_per_frame", "init_s_per_frame", "wall_s"]
            print(rows[cols].round(3).to_string(index=False))
            table = summarise_footage(rows)
            print(table.round(2).to_string(index=False))
            out.mkdir(parents=True, exist_ok=True)
            rows.to_csv(out / "footage_clips.csv", index=False)
            table.to_csv(out / "footage_table.csv", index=False)
            print(f"tables: {out}")
        if args.real is not None:
            _real_clip(args.real, out, model, priors)
    finally:
        if busy is not None:
            busy.kill()


if __name__ == "__main__":
    main()
