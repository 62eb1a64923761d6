"""Benchmark: seconds per frame of the DexAvatar preset at the released budget (3 stages x 30
LBFGS iterations), with and without L_pen, one sign at a time versus all signs batched.

Run: ``python tests/benchmarks/bm_fit.py [--signs 16] [--frames 6]`` (prints figures; asserts nothing).
16 signs is one fit unit of the experiments (``FIT_CHUNK_SIGNS``): the batch the tables fit.
Uses the prior checkpoints in ``results/checkpoints`` (trained with the quick budget when missing).
Published anchors (docs/performance.md): SMPLify-X ~60 s per image on a GPU, ~27 s on a multi-core CPU; SGNify
55-71 s per frame on an A100.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--signs", type=int, default=16)
    ap.add_argument("--frames", type=int, default=6)
    args = ap.parse_args()

    from dexavatar.body_model import load_body_model
    from dexavatar.experiments.fitting_runs import synthetic_source
    from dexavatar.fitting.fit import fit_signs, load_priors
    from dexavatar.fitting.methods import load_method

    model = load_body_model()
    src = synthetic_source("quick", model, num_signs=args.signs, one_handed=max(1, args.signs // 4),
                           frames_per_sign=args.frames)
    n = src.num_frames
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"threads {torch.get_num_threads()}")
    print(f"data: {src.label}; {n} frames")
    base = load_method("dexavatar")
    priors = load_priors(base, model)
    print(f"preset: {base.name}, {base.num_stages} stages x {base.lbfgs['iterations']} LBFGS iterations, "
          f"L_pen re-detected every {base.penetration['refresh']} evaluations")
    rows = []
    for pen in (True, False):
        m = base if pen else load_method("dexavatar", weights={"collision": 0})
        for mode in ("batched", "sequential"):
            t0 = time.perf_counter()
            if mode == "batched":
                fit_signs(src.observations, m, model, priors=priors, progress=False)
            else:
                for o in src.observations:
                    fit_signs([o], m, model, priors=priors, progress=False)
            dt = time.perf_counter() - t0
            rows.append((pen, mode, dt / n))
            print(f"  L_pen {'on ' if pen else 'off'}  {mode:10s}  {dt / n:6.2f} s/frame  ({dt:.1f} s for {n} frames)",
                  flush=True)
    print("anchors: SMPLify-X ~60 s/image (GPU, its issue #35), ~27 s/image (multi-core CPU, #163); "
          "SGNify 55-71 s/frame (A100)")


if __name__ == "__main__":
    main()
