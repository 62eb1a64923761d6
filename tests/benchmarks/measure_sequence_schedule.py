"""Quality and speed of the fit's sequence schedule against the released frame-after-frame one on
the quick evaluation set (16 signs x 16 frames): TR-V2V UBody(-F) / LHand / RHand with 95 %
bootstrap intervals over signs, the paired difference (sequence - frame) and its verdict, seconds
per frame. A script that prints figures (not a test):

    OMP_NUM_THREADS=1 DEXAVATAR_RESULTS=/tmp/seq_results python tests/benchmarks/measure_sequence_schedule.py [--window 16] [--batch 64]
"""
from __future__ import annotations

import argparse

import torch


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--window", type=int, nargs="+", default=[16])
    ap.add_argument("--batch", type=int, nargs="+", default=[64])
    ap.add_argument("--preset", default="dexavatar")
    ap.add_argument("--iterations", type=int, nargs="+", default=[None],
                    help="LBFGS iterations a stage of the sequence runs (default: the preset's)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    from dexavatar.body_model import load_body_model
    from dexavatar.evaluation.bootstrap import format_interval, paired_region_difference, region_interval, verdict
    from dexavatar.experiments.fitting_runs import run_method, synthetic_source
    from dexavatar.fitting.methods import load_method

    model = load_body_model()
    src = synthetic_source(a.profile, model)
    runs = {"frame": run_method(a.preset, src, model, progress=False)}
    for w in a.window:
        for bs in a.batch:
            for it in a.iterations:
                extra = {"lbfgs": {"iterations": it}} if it else {}
                m = load_method(a.preset, schedule="sequence", window=w, batch_size=bs, **extra)
                runs[f"sequence W={w} batch={bs}" + (f" iter={it}" if it else "")] = run_method(m, src, model,
                                                                                                 progress=False)
    regions = ("UBody(-F)", "LHand", "RHand")
    print(f"{a.preset} on {src.label} ({src.num_frames} frames), torch threads 1")
    for name, r in runs.items():
        ps = r.evaluation.per_sign
        cells = [format_interval(*region_interval(ps, reg), digits=2) for reg in regions]
        print(f"  {name:28s} " + "  ".join(f"{reg} {c}" for reg, c in zip(regions, cells))
              + f"  {r.seconds_per_frame:.3f} s/frame ({r.seconds:.0f} s{', cached' if r.reused else ''})")
    base = runs["frame"].evaluation.per_sign
    for name, r in runs.items():
        if name == "frame":
            continue
        parts = []
        for reg in regions:
            d, lo, hi = paired_region_difference(r.evaluation.per_sign, base, reg)
            parts.append(f"{reg} {d:+.2f} [{lo:+.2f}, {hi:+.2f}] ({verdict(lo, hi, 'lower')} that sequence is lower)")
        print(f"  {name} - frame: " + "; ".join(parts))


if __name__ == "__main__":
    main()
