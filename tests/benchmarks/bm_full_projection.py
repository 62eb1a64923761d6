"""Project the full profile's cost from a quick run's measured per-task costs (docs/performance.md).

    .venv/bin/python tests/benchmarks/bm_full_projection.py [RESULTS] [--workers 1 2 8 32]

RESULTS: the results folder of a finished quick reproduce (default: results/; it needs the run's
``fits/*/run.json``, ``checkpoints/*.pt`` and ``reproduce_summary.json``, which a fresh clone's
``make reproduce`` leaves there). Prints, from what that run measured:

- the fits: each (preset, evaluation source) fitted, its compute seconds per frame, and the
  frames the full profile gives it (57 signs / 2,872 frames for the tables, 15 signs x 30 frames
  per corruption level for the robustness study, every level fitted);
- the prior trainings: seconds per training sample of the fit-budget checkpoints (their own
  training history), times the full budget's samples (up to 100 epochs over the full corpus:
  160,507 body / 176,894 hand training poses, measured with ``prior_dataset(..., profile="full")``),
  for the fitting priors and the 31 configurations of the full sweep grid;
- the rest of the notebooks at their quick cost;
- the wall time on N workers: at least the total over N, and at least the longest single unit
  (a full-budget prior training is one unit).

Early stopping (patience 10) can end a full training before 100 epochs; the projection assumes
all 100 (an upper bound), and says so.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

FULL_FRAMES = 2872          # the full evaluation set (57 signs), data/eval_set full profile
FULL_ROBUST_FRAMES = 15 * 30  # params/09_robustness.yaml full: robust_signs x robust_frames
ROBUST_SOURCES_FULL = 1 + 3 * 3  # clean + 3 kinds x levels 1-3, all fitted (fit_levels: [])
FULL_TRAIN = {"body": 160507, "hand": 176894}  # training poses of the full corpora (measured)
# the generic (VPoser-like) prior's full corpus was not counted: taken as the body corpus's size
FULL_EPOCHS = 100
SWEEP_RUNS_FULL = 31        # 2 kinds x 3 latents x (u, f, f+bio x 3 constants) + the generic baseline
FIT_NOTEBOOKS = ("04_prior_sweeps", "05_fit_sign", "06_main_table", "07_ablation_body_prior",
                 "08_ablation_hand_prior", "09_robustness")


def fits(root: Path) -> list[dict]:
    out = []
    for run in sorted((root / "fits").glob("*/run.json")):
        d = json.loads(run.read_text())
        method, source = run.parent.name.split("__")[:2]
        frames = d["seconds"] / d["seconds_per_frame"] if d["seconds_per_frame"] else 0.0
        if "_img_" in source:
            full = FULL_ROBUST_FRAMES
        elif source.startswith("synthetic_quick_E"):  # notebook 05's one sign: one sign in full too
            full = frames * 3
        else:
            full = FULL_FRAMES
        out.append({"method": method, "source": source, "frames": round(frames), "s_per_frame": d["seconds_per_frame"],
                    "seconds": d["seconds"], "full_frames": full, "full_seconds": d["seconds_per_frame"] * full,
                    "robust": "_img_" in source})
    return out


def priors(root: Path) -> list[dict]:
    from dexavatar.priors import load_checkpoint

    out = []
    for path in sorted((root / "checkpoints").glob("*.pt")):
        _, cfg, meta = load_checkpoint(path)
        h, tc = meta.get("history"), meta.get("train_config")
        if h is None or tc is None or not len(h):
            continue
        samples = int(tc.epochs) * int(tc.max_train_frames or 0)
        sec = float(h["seconds"].iloc[-1])
        per = sec / samples if samples else float("nan")
        out.append({"prior": path.stem, "kind": cfg.kind, "budget": tc.profile, "seconds": sec,
                    "s_per_sample": per, "full_seconds": per * FULL_EPOCHS * FULL_TRAIN.get(cfg.kind, FULL_TRAIN["body"])})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("results", nargs="?", default="results")
    ap.add_argument("--workers", nargs="+", type=int, default=[1, 2, 8, 32])
    a = ap.parse_args(argv)
    root = Path(a.results)
    summary = json.loads((root / "reproduce_summary.json").read_text()) if (root / "reproduce_summary.json").exists() else {}
    f, p = fits(root), priors(root)
    if not f or not p:
        print(f"{root}: no fits/*/run.json or fit-budget checkpoints: run a quick `make reproduce` first", file=sys.stderr)
        return 1
    print(f"quick run: {root}  ({summary.get('scheduler', 'scheduler not recorded')}, "
          f"{summary.get('duration_s', float('nan')) / 60:.1f} min wall)")
    print("\nfits (compute s/frame measured on the quick set -> full profile):")
    for r in f:
        print(f"  {r['method']:28s} {r['source']:34s} {r['frames']:5d} fr  {r['s_per_frame']:.3f} s/fr"
              f"  -> {r['full_frames']:6.0f} fr  {r['full_seconds'] / 3600:6.2f} h")
    fit_h = sum(r["full_seconds"] for r in f) / 3600
    unit_h = max(r["s_per_frame"] * 8 * FULL_FRAMES / 57 for r in f) / 3600  # one 8-sign chunk, the slowest preset
    print(f"  total fits, full profile: {fit_h:.1f} h of compute (longest unit ~{unit_h * 60:.0f} min)")
    print("\npriors (fit-budget training cost per sample -> full budget, 100 epochs over the full corpus):")
    for r in p:
        print(f"  {r['prior']:32s} {r['budget']:5s} {r['seconds']:6.0f} s  {r['s_per_sample'] * 1e3:.3f} ms/sample"
              f"  -> {r['full_seconds'] / 3600:5.2f} h")
    per_prior = {k: [r["full_seconds"] for r in p if r["kind"] == k] for k in ("body", "hand")}  # the sweeps' kinds
    mean_prior = {k: sum(v) / len(v) for k, v in per_prior.items() if v}
    fit_priors_h = sum(r["full_seconds"] for r in p) / 3600
    sweep_h = SWEEP_RUNS_FULL * (sum(mean_prior.values()) / len(mean_prior)) / 3600
    print(f"  fitting priors at full budget: {len(p)} x -> {fit_priors_h:.1f} h; "
          f"sweep grid {SWEEP_RUNS_FULL} runs -> {sweep_h:.1f} h")
    rest = sum(r["duration_s"] for r in summary.get("runs", []) if r.get("name") not in FIT_NOTEBOOKS) / 3600
    total = fit_h + fit_priors_h + sweep_h + rest
    longest = max([unit_h] + [r["full_seconds"] / 3600 for r in p])
    print(f"  other notebooks at their quick cost: {rest * 60:.1f} min")
    print(f"\nfull profile: {total:.1f} h of compute; the longest single unit {longest:.1f} h (a full-budget prior)")
    for n in a.workers:
        print(f"  on {n:3d} workers: >= {max(total / n, longest):6.1f} h wall")
    print("(an upper bound on the trainings: early stopping, patience 10, can end them before 100 epochs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
