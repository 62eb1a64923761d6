"""Does a code change move the fits? Fit a slice of the quick set with the DexAvatar and SMPLify-X
presets and save every fitted parameter and vertex; compare with a file saved at another commit.

    OMP_NUM_THREADS=1 .venv/bin/python tests/benchmarks/fit_fingerprint.py OUT.npz [--compare OLD.npz]
        [--signs 8] [--frames 3]

Typical use for a speed change that should be bit-identical: run it at the old commit
(``git stash`` or ``git checkout``), then at the new one with ``--compare``; it prints how many of
the arrays differ and the largest difference. Fits depend on the thread count: use the same one.
Priors: ``results/checkpoints``, else the ones shipped with the kit. Asserts nothing.
"""
from __future__ import annotations

import argparse

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", help="where to save the fits (.npz)")
    ap.add_argument("--compare", help="a file this script saved before (another commit)")
    ap.add_argument("--signs", type=int, default=8)
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--methods", nargs="*", default=["dexavatar", "smplifyx"])
    args = ap.parse_args()

    from dexavatar.body_model import load_body_model
    from dexavatar.experiments.fitting_runs import synthetic_source
    from dexavatar.fitting.fit import fit_signs, fit_vertices, load_priors
    from dexavatar.fitting.methods import load_method

    model = load_body_model()
    src = synthetic_source("quick", model, num_signs=args.signs, one_handed=max(1, args.signs // 4),
                           frames_per_sign=args.frames)
    print(f"{src.label}; torch threads {torch.get_num_threads()}", flush=True)
    out = {}
    for name in args.methods:
        method = load_method(name)
        priors = load_priors(method, model, train_if_missing="quick", shipped=True)
        for r in fit_signs(src.observations, method, model, priors=priors, progress=False):
            for k, v in r.params.items():
                out[f"{name}/{r.name}/{k}"] = np.asarray(v)
            out[f"{name}/{r.name}/vertices"] = fit_vertices(r, model)
    np.savez(args.out, **out)
    print(f"saved {len(out)} arrays to {args.out}")
    if args.compare:
        old = np.load(args.compare)
        if sorted(old.files) != sorted(out):
            print(f"different contents: {sorted(set(old.files) ^ set(out))[:5]} ...")
            return
        diff = {k: float(np.abs(out[k].astype(np.float64) - old[k]).max())
                for k in out if not np.array_equal(out[k], old[k])}
        worst = f"; largest difference {max(diff.values()):.3g} ({max(diff, key=diff.get)})" if diff else " (bit-identical)"
        print(f"{len(diff)} of {len(out)} arrays differ from {args.compare}{worst}")


if __name__ == "__main__":
    main()
