"""Hyper-parameter sweeps of Supp Tables S1 (SignBPoser) and S2 (SignHPoser).

The sweep runs notebook ``03_train_prior`` through papermill once per configuration (each run
has its own results folder, executed notebook and metrics) and assembles the tables from the
recorded metrics. Grids (the paper's Supp. Tables S1, S2): latent size {31, 32, 33} (body) / {22, 23, 24} (hand);
data variants u (unfiltered), f (filtered / rectified), f+bio (f + biomech loss); for f+bio the
biomech constant {0.5, 1.5, 2.5}.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from dexavatar import paths
from dexavatar.experiments import save_table
from dexavatar.experiments.cluster import SCHEDULER_ENV, run_units
from dexavatar.experiments.runner import run_notebook
from dexavatar.paths import scoped_env
from dexavatar.priors.cleaning import data_label
from dexavatar.priors.models import DEFAULT_LATENT, PriorConfig

__all__ = ["SWEEP_GRIDS", "SweepRun", "sweep_runs", "grid_runs", "run_sweep", "sweep_unit", "sweep_table",
           "save_sweep_tables", "PAPER_NOTE", "TABLE_NAMES"]

TABLE_NAMES = {"body": "S1", "hand": "S2"}

SWEEP_GRIDS = {
    "body": {"latent_dim": (31, 32, 33), "variant": ("u", "f", "f+bio"), "biomech_weight": (0.5, 1.5, 2.5)},
    "hand": {"latent_dim": (22, 23, 24), "variant": ("u", "f", "f+bio"), "biomech_weight": (0.5, 1.5, 2.5)},
}
PAPER_NOTE = {
    "body": "paper Supp Table S1 (SignBPoser, real data): MPJPE about 5.7-7.6 mm across the grid",
    "hand": "paper Supp Table S2 (SignHPoser, real data): MPJPE about 0.37-0.60 mm across the grid",
}


@dataclass(frozen=True)
class SweepRun:
    kind: str
    variant: str
    latent_dim: int
    biomech_weight: float

    @property
    def name(self) -> str:
        bio = f"_b{self.biomech_weight:g}" if self.variant == "f+bio" else ""
        return f"{self.kind}_{self.variant.replace('+', '')}_L{self.latent_dim}{bio}"


def sweep_runs(kind: str, latents=None, variants=None, biomech_weights=None) -> list[SweepRun]:
    """The runs of one table; the biomech constant only varies for f+bio (others use 1.5, unused)."""
    grid = SWEEP_GRIDS[kind]
    latents = tuple(latents or grid["latent_dim"])
    variants = tuple(variants or grid["variant"])
    weights = tuple(biomech_weights or grid["biomech_weight"])
    runs = []
    for v in variants:
        for L in latents:
            for w in (weights if v == "f+bio" else (1.5,)):
                runs.append(SweepRun(kind, v, int(L), float(w)))
    return runs


def one_factor_runs(kind: str, latents, variants, biomech_weights) -> list[SweepRun]:
    """A one-factor-at-a-time design around the paper's default (f+bio, default latent, c6 = 1.5):
    every latent size at the default, every biomech constant at the default latent, every other
    variant at the default latent — 7 runs instead of the full grid's 15."""
    L0, w0 = DEFAULT_LATENT[kind], 1.5
    runs = [SweepRun(kind, "f+bio", int(L), w0) for L in latents]
    runs += [SweepRun(kind, "f+bio", L0, float(w)) for w in biomech_weights if float(w) != w0]
    runs += [SweepRun(kind, v, L0, w0) for v in variants if v != "f+bio"]
    seen, out = set(), []
    for r in runs:
        if r.name not in seen:
            seen.add(r.name)
            out.append(r)
    return out


def grid_runs(kinds, latents_body, latents_hand, variants, biomech_weights, generic_baseline: bool = True,
              design: str = "full") -> list[SweepRun]:
    """The runs of the tables ``kinds`` (body -> S1, hand -> S2) in one list, plus (by default)
    the generic VPoser-like prior (latent 32) as the baseline row of S1. ``design``: "full" (the
    paper's grid) or "one_factor" (:func:`one_factor_runs`, the quick profile's)."""
    latents = {"body": latents_body, "hand": latents_hand}
    unknown = [k for k in kinds if k not in latents]
    if unknown:
        raise ValueError(f"unknown sweep kinds {unknown}; expected body and/or hand")
    if design not in ("full", "one_factor"):
        raise ValueError(f"design must be 'full' or 'one_factor', got {design!r}")
    make = sweep_runs if design == "full" else one_factor_runs
    runs = [r for k in kinds for r in make(k, latents[k], variants, biomech_weights)]
    if generic_baseline and "body" in kinds:
        runs.append(SweepRun("generic", "u", 32, 1.5))
    return runs


def run_sweep(runs: list[SweepRun], results_dir: str | Path, base: dict | None = None,
              progress: bool = True, scheduler: str | None = None) -> pd.DataFrame:
    """Run notebook 03 for every configuration into ``results_dir/runs/<name>/``; a run that fails
    is recorded (status, error) and the sweep goes on. Returns one row per run, in the order of
    ``runs``. The configurations are independent units: they run where ``scheduler`` says
    (:mod:`dexavatar.experiments.cluster`; by default a LocalCluster, one configuration per
    worker at a time), each in its own kernel, with the same numbers as one after another."""
    root = Path(results_dir).resolve() / "runs"
    units = [(run, dict(base or {}), str(root), str(paths.results_root().resolve())) for run in runs]
    return pd.DataFrame(run_units(sweep_unit, units, scheduler=scheduler, progress=progress, desc="sweep"))


def sweep_unit(run: SweepRun, base: dict, root: str, results_root: str) -> dict:
    """One sweep configuration: notebook 03 into ``root/<run name>/`` (checkpoint under
    ``<results_root>/checkpoints/sweeps/``); its table row. Runs on Dask workers too."""
    # the sweep's kernel reads the caller's results root, and never waits on the cluster running it
    with scoped_env({"DEXAVATAR_RESULTS": results_root, SCHEDULER_ENV: "serial"}):
        return _sweep_row(run, base, root)


def _sweep_row(run: SweepRun, base: dict, root: str) -> dict:
    # sweep checkpoints live under checkpoints/sweeps/ (canonical names there), apart from the
    # priors the fitting uses (checkpoints/NAME.pt, trained with the fitting budget)
    cfg = PriorConfig(run.kind, run.variant, latent_dim=run.latent_dim, c6=run.biomech_weight)
    overrides = dict(base) | {"kind": run.kind, "variant": run.variant, "latent_dim": run.latent_dim,
                              "biomech_weight": run.biomech_weight, "checkpoint_name": f"sweeps/{cfg.name}",
                              "n_render": 1, "premise_variants": []}  # the premise is notebook 03's own run's
    record = run_notebook("03_train_prior", overrides=overrides, results_root=Path(root) / run.name, progress=False)
    return {"run": run.name, "kind": run.kind, "variant": run.variant, "latent_dim": run.latent_dim,
            "biomech_weight": run.biomech_weight if run.variant == "f+bio" else None,
            "status": record.status, "error": record.error_line if not record.ok else "",
            "seconds": round(record.duration_s, 1), **(record.metrics or {})}


def sweep_table(runs: pd.DataFrame, kind: str, data_label: str) -> pd.DataFrame:
    """Supp Table S1 / S2 layout: one row per (variant, latent, biomech constant), DEV and TEST
    MPJPE / MPVPE in mm, with the data the numbers come from."""
    cols = ["dev_mpjpe_mm", "dev_mpvpe_mm", "test_mpjpe_mm", "test_mpvpe_mm", "sample_violation_rate"]
    kinds = ("body", "generic") if kind == "body" else (kind,)
    df = runs[runs.kind.isin(kinds)].copy()
    for c in cols:
        if c not in df:
            df[c] = float("nan")
    df["variant"] = [("VPoser-like (generic)" if k == "generic" else v) for k, v in zip(df.kind, df.variant)]
    for c in cols:  # the generic prior is scored on the sign corpus's DEV / TEST
        if f"sign_{c}" in df:
            df.loc[df.kind == "generic", c] = df.loc[df.kind == "generic", f"sign_{c}"]
    df["bio const"] = df["biomech_weight"].map(lambda w: "-" if w is None or pd.isna(w) else f"{w:g}")
    table = df[["variant", "latent_dim", "bio const", *cols]].rename(columns={
        "latent_dim": "latent", "dev_mpjpe_mm": "DEV MPJPE", "dev_mpvpe_mm": "DEV MPVPE",
        "test_mpjpe_mm": "TEST MPJPE", "test_mpvpe_mm": "TEST MPVPE",
        "sample_violation_rate": "samples out of bounds"})
    table.attrs["data"] = data_label
    table.attrs["paper"] = PAPER_NOTE[kind]
    return table.reset_index(drop=True)


def save_sweep_tables(runs: pd.DataFrame, kinds, results_dir, corpus_path: str = "",
                      corpus_profile: str = "quick") -> dict[str, pd.DataFrame]:
    """Build and save (``tables/table_S1``, ``table_S2``: CSV + Markdown) the tables of ``kinds``."""
    out = {}
    for kind in kinds:
        table = sweep_table(runs, kind, data_label(kind, corpus_path, corpus_profile))
        save_table(table, results_dir, f"table_{TABLE_NAMES[kind]}")
        out[TABLE_NAMES[kind]] = table
    return out
