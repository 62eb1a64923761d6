"""Does a sign's fit depend on its batch mates? And what does the per-problem LBFGS cost or gain?

Two parts, each printing figures (a script, not a test):

1. **Independence.** ``--signs`` quick signs are each fitted alone, within the first 4 signs and
   within all 16, with ``torch.optim.LBFGS`` over the summed loss and with the per-problem
   :class:`~dexavatar.fitting.lbfgs.BatchedLBFGS`. Printed: the largest change of a pose
   coordinate (rad) and of a vertex (mm) against the fit alone, beside the fit's own sensitivity
   (the same sign alone with its keypoints shifted by ``--shift`` px): float32 rounding differs
   with the batch size, and a fit amplifies it as much as any input change of that size.
2. **Accuracy and speed** (``--quick-set``): every preset of ``--presets`` on the whole quick
   evaluation set with both optimizers, in alternating order (the machine's speed drifts), with
   TR-V2V UBody(-F) / LHand / RHand intervals over signs, the paired difference (batched - torch)
   and seconds per frame. Fits go to ``$DEXAVATAR_RESULTS/fits`` (set it to a scratch folder).

    OMP_NUM_THREADS=1 DEXAVATAR_RESULTS=/tmp/bi python tests/benchmarks/measure_batch_independence.py \
        [--signs 3] [--frames 3] [--quick-set] [--presets dexavatar smplifyx eva_like]
Priors: those shipped with the kit (the same for both optimizers).
"""
from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch

OPTIMIZERS = ("torch", "batched")


def _delta(a, b, model) -> tuple[float, float]:
    from dexavatar.fitting.fit import fit_vertices

    pose = max(float(np.abs(a.params[k] - b.params[k]).max()) for k in ("body_pose", "left_hand_pose", "right_hand_pose"))
    mm = 1000 * float(np.linalg.norm(fit_vertices(a, model) - fit_vertices(b, model), axis=-1).max())
    return pose, mm


def independence(model, signs: int, frames: int, shift: float) -> None:
    from dexavatar.experiments.fitting_runs import synthetic_source
    from dexavatar.fitting.fit import fit_signs, load_priors
    from dexavatar.fitting.methods import load_method

    src = synthetic_source("quick", model, num_signs=16, one_handed=4, frames_per_sign=frames)
    obs = src.observations
    print(f"independence: {src.label}, {frames} frames a sign; largest pose change (rad) / vertex change (mm) "
          "against the sign fitted alone")
    for opt in OPTIMIZERS:
        m = load_method("dexavatar", lbfgs={"optimizer": opt})
        pri = load_priors(m, model, train_if_missing="quick", shipped=True)
        t0 = time.perf_counter()
        with16 = fit_signs(obs, m, model, priors=pri, progress=False)
        t16 = time.perf_counter() - t0
        with4 = fit_signs(obs[:4], m, model, priors=pri, progress=False)
        for i in range(signs):
            alone = fit_signs([obs[i]], m, model, priors=pri, progress=False)[0]
            moved = copy.deepcopy(obs[i])
            moved.kp2d = moved.kp2d + np.float32(shift)
            nudged = fit_signs([moved], m, model, priors=pri, progress=False)[0]
            p4, v4 = _delta(alone, with4[i], model)
            p16, v16 = _delta(alone, with16[i], model)
            ps, vs = _delta(alone, nudged, model)
            print(f"  {opt:7s} {obs[i].name:14s} with 3 mates {p4:.3g} rad / {v4:.2f} mm; with 15 mates "
                  f"{p16:.3g} / {v16:.2f}; alone, keypoints + {shift:g} px {ps:.3g} / {vs:.2f}")
        print(f"  {opt:7s} 16 signs x {frames} frames in {t16:.1f} s")


def quick_set(model, presets: list) -> None:
    from dexavatar.evaluation.bootstrap import format_interval, paired_region_difference, region_interval, verdict
    from dexavatar.experiments.fitting_runs import run_method, synthetic_source
    from dexavatar.fitting.methods import load_method

    src = synthetic_source("quick", model)
    regions = ("UBody(-F)", "LHand", "RHand")
    print(f"accuracy and speed: {src.label} ({src.num_frames} frames), torch threads {torch.get_num_threads()}")
    for i, name in enumerate(presets):
        runs = {}
        for opt in (OPTIMIZERS if i % 2 == 0 else OPTIMIZERS[::-1]):  # alternate which one runs first
            m = load_method(name, lbfgs={"optimizer": opt})
            runs[opt] = run_method(m, src, model, reuse=False, progress=False, shipped=True, scheduler="serial")
        for opt in OPTIMIZERS:
            r = runs[opt]
            cells = [format_interval(*region_interval(r.evaluation.per_sign, reg), digits=2) for reg in regions]
            print(f"  {name:10s} {opt:7s} " + "  ".join(f"{reg} {c}" for reg, c in zip(regions, cells))
                  + f"  {r.seconds_per_frame:.3f} s/frame")
        parts = []
        for reg in regions:
            d, lo, hi = paired_region_difference(runs["batched"].evaluation.per_sign, runs["torch"].evaluation.per_sign,
                                                 reg)
            parts.append(f"{reg} {d:+.2f} [{lo:+.2f}, {hi:+.2f}] ({verdict(lo, hi, 'lower')} that batched is lower)")
        print(f"  {name} batched - torch: " + "; ".join(parts))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--signs", type=int, default=3, help="signs fitted alone (part 1; 0: skip it)")
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--shift", type=float, default=1e-3, help="keypoint shift (px) of the sensitivity row")
    ap.add_argument("--quick-set", action="store_true", help="part 2: the whole quick set, both optimizers")
    ap.add_argument("--presets", nargs="*", default=["dexavatar", "smplifyx", "eva_like"])
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    from dexavatar.body_model import load_body_model

    model = load_body_model()
    if a.signs:
        independence(model, a.signs, a.frames, a.shift)
    if a.quick_set:
        quick_set(model, a.presets)


if __name__ == "__main__":
    main()
