"""Benchmark: fit-video seconds per frame, the sequence schedule against frame after frame, on a
rendered clip; and the DexAvatar / SMPLify-X presets' batched seconds per frame with and without
L_pen on a slice of the quick evaluation set.

Run: ``OMP_NUM_THREADS=1 python tests/benchmarks/bm_video_speed.py [--frames 40] [--window 16]
[--signs 16] [--sign-frames 6]`` (prints figures; asserts nothing). Priors: ``results/checkpoints``,
else the ones shipped with the kit (nothing is trained). Aims (docs/performance.md): fit-video <= 0.5 s/frame,
DexAvatar batched <= 0.2 s/frame with L_pen on 2 cores. The figures depend on the load of the
machine: say whether it was shared.
"""
from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40, help="frames of the rendered clip (>= 40 for the issue's figure)")
    ap.add_argument("--window", type=int, nargs="*", default=[],
                    help="also time sequence windows of these sizes at the preset's 30 iterations (0: whole clip)")
    ap.add_argument("--signs", type=int, default=16, help="signs of the batched presets (16: one fit unit of the tables)")
    ap.add_argument("--sign-frames", type=int, default=6)
    ap.add_argument("--skip-video", action="store_true")
    ap.add_argument("--skip-presets", action="store_true")
    args = ap.parse_args()

    from dexavatar.body_model import load_body_model
    from dexavatar.fitting.fit import fit_signs, load_priors
    from dexavatar.fitting.methods import load_method

    model = load_body_model()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"threads {torch.get_num_threads()}", flush=True)
    base = load_method("dexavatar")
    priors = load_priors(base, model, train_if_missing="quick", shipped=True)

    if not args.skip_video:
        from dexavatar.video.demo import demo_clip
        from dexavatar.video.fit_video import fit_video

        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            clip = demo_clip(Path(tmp) / "signer.mp4", model, frames=args.frames)
            print(f"fit-video on a rendered clip of {args.frames} frames (demo_clip, {time.perf_counter() - t0:.1f} s "
                  f"to render); DexAvatar preset, {base.num_stages} stages x {base.lbfgs['iterations']} iterations",
                  flush=True)
            # fit-video's default (VIDEO_SCHEDULE_DEFAULT), the paper's frame after frame, extra windows
            runs = [(None, None, None), ("frame", None, None)] + [("sequence", w, 30) for w in args.window]
            for schedule, window, iters in runs:
                t0 = time.perf_counter()
                fit = fit_video(clip, out=None, body_model=model, priors=priors, progress=False, export=False,
                                videos=False, schedule=schedule, window=window,
                                method_overrides={"lbfgs": {"iterations": iters}} if iters else None)
                r = fit.report
                spf, rep = r["seconds_per_frame"], r["reprojection_px"]
                sch = r["schedule"]
                label = (f"{'default: ' if schedule is None else ''}{sch['schedule']}"
                         + (f", window {sch['window'] or 'all'}" if sch["window"] is not None else "")
                         + f", {sch['iterations']} it")
                print(f"  {label:36s} fit {spf['fit']:6.3f} s/frame (+ init {spf['init']:.3f}, detection "
                      f"{spf['detection']:.3f}); reprojection all {rep['all']:.2f} px, body {rep['body']:.2f}, "
                      f"hands {rep['hands']:.2f}; wall {time.perf_counter() - t0:.1f} s", flush=True)

    if not args.skip_presets:
        from dexavatar.experiments.fitting_runs import synthetic_source

        src = synthetic_source("quick", model, num_signs=args.signs, one_handed=max(1, args.signs // 4),
                               frames_per_sign=args.sign_frames)
        n = src.num_frames
        print(f"presets, batched over signs: {src.label}; {n} frames", flush=True)
        cases = [("dexavatar", {}), ("dexavatar", {"schedule": "sequence", "window": 16}), ("smplifyx", {})]
        for name, extra in cases:
            m0 = load_method(name, **extra)
            pr = priors if name == "dexavatar" else load_priors(m0, model, train_if_missing="quick", shipped=True)
            for pen in (True, False):
                m = m0 if pen else load_method(name, **extra, weights={"collision": 0})
                t0 = time.perf_counter()
                fit_signs(src.observations, m, model, priors=pr, progress=False)
                dt = time.perf_counter() - t0
                what = name + (f" (sequence, window {extra['window']}, {m.lbfgs['iterations']} it)" if extra else
                               (" (frame after frame)" if m.temporal else " (independent frames)"))
                print(f"  {what:36s} L_pen {'on ' if pen else 'off'}  {dt / n:6.3f} s/frame  ({dt:.1f} s)", flush=True)
    print("aims (issue 13): fit-video <= 0.5 s/frame; DexAvatar batched <= 0.2 s/frame with L_pen (2 cores)")


if __name__ == "__main__":
    main()
