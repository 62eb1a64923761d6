"""The paper's tables from fits: what notebooks 06-09 call (one call per step).

- :func:`evaluation_source`: the evaluation source of a notebook's parameters (a real
  SGNify-layout folder, or the embedded synthetic set of a profile with size overrides).
- :func:`method_table`: fit / reuse the presets on a source (:func:`~dexavatar.experiments.fitting_runs.compare_methods`)
  and return the kit's table (TR-V2V per region, MPVPE, seconds per frame) and the runs.
- :func:`beside_paper`: the paper's rows of a table, then the kit's (a ``source`` column tells them apart).
- :func:`robustness_study`: error against corruption severity per kind, level and method
  (:mod:`dexavatar.experiments.robustness`: keypoints detected on corrupted renders, or the
  cheaper keypoint-level corruptions).
- :func:`method_overlays`, :func:`robustness_panels`: the qualitative images.
- :func:`table_metrics`: a table as a JSON-ready ``{method: {column: value}}``.

Every fit goes through :func:`~dexavatar.experiments.fitting_runs.run_method` (cached under
``results/fits``), so notebooks with the same source and presets share their fits.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

__all__ = ["TABLE1_PRESETS", "TABLE2_PRESETS", "TABLE3_PRESETS", "TABLES3_PRESETS", "ROBUSTNESS_PRESETS",
           "ALL_REGIONS", "PAPER_ROWS", "evaluation_source", "kit_label", "fit_options", "method_table", "beside_paper",
           "table_metrics", "check_table", "method_overlays", "robustness_study", "robustness_panels",
           "robustness_summary", "robustness_fit_panels", "robustness_metrics", "detection_table", "detection_monotone", "source_size"]

TABLE1_PRESETS = ["init_only", "smplifyx", "eva_like", "dexavatar"]
TABLE2_PRESETS = ["dexavatar_bp_u", "dexavatar_bp_f", "dexavatar_bp_f_bio", "dexavatar_no_biomech"]
TABLE3_PRESETS = ["dexavatar_hp_u", "dexavatar_hp_f", "dexavatar_hp_f_bio"]
TABLES3_PRESETS = ["dexavatar_vposer_hp_u", "dexavatar_vposer_hp_f", "dexavatar_vposer_hp_f_bio"]
ROBUSTNESS_PRESETS = ["smplifyx", "eva_like", "dexavatar"]
#: kit labels -> the paper's row names, per paper table (the S3 presets say "(VPoser)" in their labels)
PAPER_ROWS = {"tableS3": {"HP_u (VPoser)": "HP_u", "HP_f (VPoser)": "HP_f", "HP_f+bio (VPoser)": "HP_f+bio"}}
ALL_REGIONS = ["FBody", "UBody", "UBody(-H)", "UBody(-F)", "LHand", "RHand"]


def evaluation_source(model, source: str = "", eval_profile: str = "quick", corruption=None, **overrides):
    """The real SGNify-layout folder ``source`` or, when empty, the embedded synthetic set of
    ``eval_profile`` with :class:`~dexavatar.data.eval_set.EvalSetConfig` ``overrides`` (sizes:
    ``num_signs``, ``frames_per_sign``; None values are ignored) and optional ``corruption``."""
    from dexavatar.experiments.fitting_runs import real_source, synthetic_source

    if source:
        if corruption is not None and corruption[1]:
            raise ValueError("corruptions act on the synthetic set's detector model; a real source cannot be "
                             "corrupted (leave source empty for the robustness study)")
        return real_source(source, model)
    overrides = {k: int(v) if isinstance(v, float) and v.is_integer() else v for k, v in overrides.items()
                 if v is not None and v != 0}
    if "num_signs" in overrides:  # keep the profile's share of one-handed signs, at least one
        from dexavatar.experiments.fitting_runs import EVAL_PROFILES

        prof = EVAL_PROFILES[eval_profile]
        n0 = prof.get("num_signs", 57)
        one0 = prof.get("one_handed", 15)
        overrides.setdefault("one_handed", max(1, min(overrides["num_signs"] - 1, round(overrides["num_signs"] * one0 / n0))))
    return synthetic_source(eval_profile, model, corruption=corruption, **overrides)


def kit_label(src) -> str:
    """The ``source`` column value of the kit's rows: embedded synthetic data or real data."""
    return "kit (embedded synthetic data)" if src.eval_set is not None else "kit (real data)"


def source_size(src) -> dict:
    """Signs, one-handed signs and frames of a source (recorded in metrics)."""
    return {"signs": len(src.signs), "one_handed": int(sum(s["one_handed"] for s in src.signs)),
            "frames": src.num_frames, "frames_per_sign": [o.num_frames for o in src.observations]}


def fit_options(lbfgs_iterations: int = 0, prior_training: str = "fit") -> dict:
    """Keyword arguments of ``run_method`` / ``compare_methods``: LBFGS iterations per stage
    (0 = the preset's) and the training budget of a missing prior checkpoint ("" = error)."""
    out = {"train_if_missing": prior_training or None}
    if lbfgs_iterations:
        out["lbfgs"] = {"iterations": int(lbfgs_iterations)}
    return out


def method_table(presets, src, model, reuse: bool = True, lbfgs_iterations: int = 0, prior_training: str = "fit",
                 progress: bool = True) -> tuple[pd.DataFrame, dict]:
    """Fit (or reuse) every preset on ``src``: the table indexed by method label (TR-V2V per
    region in mm, MPVPE, seconds per frame, and whether the fits were reused) and the runs."""
    from dexavatar.experiments.fitting_runs import compare_methods

    table, runs = compare_methods(list(presets), src, model, reuse=reuse, progress=progress,
                                  **fit_options(lbfgs_iterations, prior_training))
    cols = [c for c in ALL_REGIONS if c in table] + [c for c in table if c not in ALL_REGIONS]
    return table[cols], runs


def beside_paper(table: pd.DataFrame, paper_name: str, src=None, rename: dict | None = None) -> pd.DataFrame:
    """The paper's rows of ``paper_name`` (:data:`~dexavatar.evaluation.paper.PAPER_TABLES`), then
    the kit's rows of ``table`` (its region columns only; ``rename`` maps kit labels to the
    paper's row names, default :data:`PAPER_ROWS`). Reset index: columns ``method``, ``source``, the regions."""
    from dexavatar.evaluation.paper import side_by_side

    kit = table.rename(index=PAPER_ROWS.get(paper_name, {}) if rename is None else rename)
    label = kit_label(src) if src is not None else "kit"
    return side_by_side(kit, paper_name, label).reset_index()


def table_metrics(table: pd.DataFrame) -> dict:
    """``{method: {column: value}}`` (NaN -> None when written)."""
    return {str(i): {str(c): (v.item() if hasattr(v, "item") else v) for c, v in row.items()}
            for i, row in table.iterrows()}


def check_table(table: pd.DataFrame, regions=("UBody(-F)",)) -> None:
    """Raise when a region value of a kit table is missing or not finite (a failed fit)."""
    for r in regions:
        if r not in table:
            raise ValueError(f"table has no column {r!r} (has {list(table.columns)})")
        bad = [str(i) for i, v in table[r].items() if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v))]
        if bad:
            raise ValueError(f"non-finite {r} for {bad}")


def method_overlays(runs: dict, src, model, sign: int = 0, frames=None, n_frames: int = 3, corruption=None) -> np.ndarray:
    """One image: a row per run of ``runs`` (its fit drawn over the frames of ``sign``, with
    the detections), plus the plain frames first when the source has images; ``n_frames``
    columns spread over the sign."""
    from dexavatar.experiments.fitting_runs import sign_frames, sign_overlays
    from dexavatar.fitting.views import overlay_strip

    sign = int(sign) % len(src.observations)
    if frames is None:
        frames = sign_frames(src, sign, model, corruption=corruption)
    images = sign_overlays(runs, src, sign, model, frames)
    if frames is not None:
        title = "frames" + (f" ({corruption[0]} level {corruption[1]})" if corruption and corruption[1] else "")
        images = {title: frames, **images}
    T = src.observations[sign].num_frames
    cols = sorted({int(round(x)) for x in np.linspace(0, T - 1, max(1, min(n_frames, T)))})
    return overlay_strip(images, frames=tuple(cols))


# the robustness study lives in dexavatar.experiments.robustness (issue 12); its names stay importable here
from dexavatar.experiments.robustness import (  # noqa: E402
    detection_monotone,
    detection_table,
    robustness_fit_panels,
    robustness_metrics,
    robustness_panels,
    robustness_study,
    robustness_summary,
)
