"""Did a change that moves the fits keep the tables within their intervals? Compare the kit cells
of two results folders: for every table's ``*_kit_all_regions.csv`` (one row per method, each
region's mean and its 95 % bootstrap interval ``<region> lo`` / ``<region> hi``), whether the new
mean lies inside the old cell's interval, and by how much it moved.

    .venv/bin/python tests/benchmarks/interval_drift.py OLD_RESULTS NEW_RESULTS [--regions UBody(-F) LHand RHand]

Typical use: OLD_RESULTS = the committed ``results/`` (or a ``git worktree`` of the commit before),
NEW_RESULTS = a fresh clone's ``results/`` after ``make reproduce``. Prints one line per cell that
left its interval and a count per table; asserts nothing.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd


def cells(folder: Path) -> dict:
    """``{(table file, method, region): (mean, lo, hi)}`` of every ``*_kit_all_regions.csv`` under ``folder``."""
    out = {}
    for path in sorted(folder.glob("*/tables/*_kit_all_regions.csv")):
        df = pd.read_csv(path)
        regions = [c[:-3] for c in df.columns if c.endswith(" lo") and f"{c[:-3]} hi" in df.columns]
        for _, row in df.iterrows():
            for r in regions:
                out[(str(path.relative_to(folder)), str(row["method"]), r)] = (float(row[r]), float(row[f"{r} lo"]),
                                                                               float(row[f"{r} hi"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--regions", nargs="*", default=None, help="only these regions (default: every one with an interval)")
    a = ap.parse_args()
    old, new = cells(a.old), cells(a.new)
    if not old or not new:
        raise SystemExit(f"no *_kit_all_regions.csv tables under {a.old if not old else a.new}/*/tables/")
    common = [k for k in old if k in new and (a.regions is None or k[2] in a.regions)]
    per_table: dict = {}
    for key in common:
        m0, lo, hi = old[key]
        m1 = new[key][0]
        inside = lo <= m1 <= hi
        t = per_table.setdefault(key[0], [0, 0])
        t[0] += inside
        t[1] += 1
        if not inside:
            print(f"outside: {key[0]}: {key[1]} {key[2]}: {m0:.2f} [{lo:.2f}, {hi:.2f}] -> {m1:.2f}")
    moved = [abs(new[k][0] - old[k][0]) for k in common]
    for table, (n_in, n) in per_table.items():
        print(f"{table}: {n_in} of {n} cells inside the old intervals")
    print(f"all: {sum(t[0] for t in per_table.values())} of {len(common)} inside; largest move "
          f"{max(moved):.3f} mm, median {sorted(moved)[len(moved) // 2]:.3f} mm"
          + (f"; only in one folder: {len(set(old) ^ set(new))} cells" if set(old) ^ set(new) else ""))


if __name__ == "__main__":
    main()
