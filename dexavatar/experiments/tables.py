"""The paper's tables from fits: what notebooks 06-09 call (one call per step).

- :func:`evaluation_source`: the evaluation source of a notebook's parameters (a real
  SGNify-layout folder, or the embedded synthetic set of a profile with size overrides).
- :func:`method_table`: fit / reuse the presets on a source (:func:`~dexavatar.experiments.fitting_runs.compare_methods`)
  and return the kit's table (TR-V2V per region, MPVPE, seconds per frame) and the runs.
- :func:`beside_paper`: the paper's rows of a table, then the kit's (a ``source`` column tells them
  apart; the kit's cells read ``mean [lo, hi]``, the 95 % bootstrap interval over signs).
- :func:`per_sign_table`: every run's per-sign errors and sample counts in one long table, what
  the report's paired verdicts resample (:func:`~dexavatar.experiments.report.check_orderings`).
- :func:`interval_metrics`: the intervals of a table as JSON-ready ``{method: {region: ...}}``.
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

from dexavatar.config import profile_entry
from dexavatar.evaluation.bootstrap import (
    INTERVAL_METHOD,
    SEED_INTERVAL_METHOD,
    format_interval,
    region_interval,
    seed_region_interval,
    seed_spread,
)
from dexavatar.evaluation.paper import with_paper_rows
from dexavatar.evaluation.plausibility import PLAUSIBILITY_METRICS, Plausibility, plausibility_cells
from dexavatar.evaluation.views import method_overlay_strip
from dexavatar.experiments.fitting_runs import (
    compare_methods,
    real_source,
    sign_frames,
    sign_overlays,
    synthetic_source,
)

__all__ = ["TABLE1_PRESETS", "TABLE2_PRESETS", "TABLE3_PRESETS", "TABLES3_PRESETS", "ROBUSTNESS_PRESETS",
           "ALL_REGIONS", "PAPER_ROWS", "evaluation_source", "kit_label", "fit_options", "method_table", "beside_paper",
           "interval_columns", "run_intervals", "per_sign_table", "interval_metrics", "table_metrics", "check_table",
           "method_overlays", "source_size", "seed_spread_table", "reused_runs", "plausibility_per_sign",
           "plausibility_table", "GROUND_TRUTH_ROW"]

TABLE1_PRESETS = ["init_only", "smplifyx", "eva_like", "dexavatar"]
TABLE2_PRESETS = ["dexavatar_bp_u", "dexavatar_bp_f", "dexavatar_bp_f_bio", "dexavatar_no_biomech"]
TABLE3_PRESETS = ["dexavatar_hp_u", "dexavatar_hp_f", "dexavatar_hp_f_bio"]
TABLES3_PRESETS = ["dexavatar_vposer_hp_u", "dexavatar_vposer_hp_f", "dexavatar_vposer_hp_f_bio"]
ROBUSTNESS_PRESETS = ["smplifyx", "eva_like", "dexavatar"]
#: kit labels -> the paper's row names, per paper table (the S3 presets say "(VPoser)" in their labels)
PAPER_ROWS = {"tableS3": {"HP_u (VPoser)": "HP_u", "HP_f (VPoser)": "HP_f", "HP_f+bio (VPoser)": "HP_f+bio"}}
ALL_REGIONS = ["FBody", "UBody", "UBody(-H)", "UBody(-F)", "LHand", "RHand"]


def interval_columns(region: str) -> tuple[str, str]:
    """The names of the interval columns of ``region`` in :func:`method_table`'s table:
    ``("<region> lo", "<region> hi")``."""
    return f"{region} lo", f"{region} hi"


def _is_interval_column(name) -> bool:
    return any(str(name) in interval_columns(r) for r in ALL_REGIONS)


def evaluation_source(model, source: str = "", eval_profile: str = "quick", corruption=None, progress: bool = False,
                      **overrides):
    """The real SGNify-layout folder ``source`` or, when empty, the embedded synthetic set of
    ``eval_profile`` with :class:`~dexavatar.synthetic.eval_set.EvalSetConfig` ``overrides`` (sizes:
    ``num_signs``, ``frames_per_sign``; None values are ignored) and optional ``corruption``
    (``progress``: a bar while the synthetic set is generated)."""
    if source:
        if corruption is not None and corruption[1]:
            raise ValueError("corruptions act on the synthetic set's detector model; a real source cannot be "
                             "corrupted (leave source empty for the robustness study)")
        return real_source(source, model)
    overrides = {k: int(v) if isinstance(v, float) and v.is_integer() else v for k, v in overrides.items()
                 if v is not None and v != 0}
    if "num_signs" in overrides:  # keep the profile's share of one-handed signs, at least one
        prof = profile_entry(eval_profile, "eval_set")
        n0 = prof.get("num_signs", 57)
        one0 = prof.get("one_handed", 15)
        overrides.setdefault("one_handed", max(1, min(overrides["num_signs"] - 1, round(overrides["num_signs"] * one0 / n0))))
    return synthetic_source(eval_profile, model, corruption=corruption, progress=progress, **overrides)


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


def run_intervals(runs: dict, regions=ALL_REGIONS, **kw) -> pd.DataFrame:
    """The 95 % bootstrap interval over signs of each region's pooled TR-V2V for every run of
    ``runs`` (``{name: MethodRun}``): indexed by method label, columns ``<region> lo`` and
    ``<region> hi`` (:func:`interval_columns`) per region; ``kw`` go to
    :func:`~dexavatar.evaluation.bootstrap.region_interval` (``n_boot``, ``seed``, ``level``)."""
    rows = {}
    for run in runs.values():
        row = {}
        for r in regions:
            _, lo, hi = region_interval(run.evaluation.per_sign, r, **kw)
            row.update(zip(interval_columns(r), (lo, hi)))
        rows[run.label] = row
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index.name = "method"
    return out


def method_table(presets, src, model, reuse: bool = True, lbfgs_iterations: int = 0, prior_training: str = "fit",
                 progress: bool = True, prior_seeds=(0,), seeded_part: str = "body",
                 seeded_methods=None, shipped_priors: bool = False) -> tuple[pd.DataFrame, dict]:
    """Fit (or reuse) every preset on ``src``: the table indexed by method label (TR-V2V per
    region in mm, MPVPE, seconds per frame, whether the fits were reused, then the 95 %
    bootstrap interval over signs of every region, columns ``<region> lo`` / ``<region> hi``:
    :func:`run_intervals`) and the runs. ``shipped_priors``: the priors shipped with the kit count
    as found (:func:`~dexavatar.experiments.fitting_runs.run_methods`' ``shipped``).

    With ``prior_seeds`` beyond ``(0,)`` the ``seeded_part`` prior of ``seeded_methods`` (default:
    every preset) is trained once per seed and fitted with each
    (:func:`~dexavatar.experiments.fitting_runs.run_methods`): a seeded row holds the values pooled
    over its seeds (column ``seeds``: how many) and the two-level interval over seeds and signs
    (:func:`~dexavatar.evaluation.bootstrap.bootstrap_seeds_signs`); the runs hold every seed."""
    extra = {} if tuple(prior_seeds or (0,)) == (0,) else {
        "prior_seeds": tuple(int(k) for k in prior_seeds), "seeded_part": seeded_part,
        "seeded_methods": None if seeded_methods is None else list(seeded_methods)}
    table, runs = compare_methods(list(presets), src, model, reuse=reuse, progress=progress, shipped=shipped_priors,
                                  **fit_options(lbfgs_iterations, prior_training), **extra)
    regions = [c for c in ALL_REGIONS if c in table]
    cols = regions + [c for c in table if c not in ALL_REGIONS]
    if not extra:
        intervals = run_intervals(runs, regions)
        return table[cols].join(intervals), runs
    # seeded: one row per label, the mean over its seeds (equal counts per seed: = the pooled value)
    seeds = table.groupby(level=0, sort=False).size().rename("seeds")
    pooled = table[cols].groupby(level=0, sort=False).mean(numeric_only=True)
    long = per_sign_table(runs, rename={})
    rows = {}
    for label in pooled.index:
        d = long[long["method"] == label]
        row = {}
        for r in regions:
            _, lo, hi = seed_region_interval(d, r) if "seed" in d else region_interval(d.set_index("sign"), r)
            row.update(zip(interval_columns(r), (lo, hi)))
        rows[label] = row
    intervals = pd.DataFrame.from_dict(rows, orient="index")
    intervals.index.name = "method"
    return pooled.join(seeds).join(intervals), runs


def seed_spread_table(runs: dict, regions=("UBody(-F)",), paper_name: str = "", rename: dict | None = None) -> pd.DataFrame:
    """The seed spread of every seeded row of ``runs`` (:func:`method_table` with seeds): per
    method and region the pooled TR-V2V of each seed (``seed <k>`` columns), their ``range``
    (max - min), the width of the two-level interval (``width seeds+signs``), the mean width of
    the single seeds' sign-only intervals (``width signs``) and the ``seed share`` of the width
    (:func:`~dexavatar.evaluation.bootstrap.seed_spread`); methods with one seed are left out."""
    long = per_sign_table(runs, paper_name, rename)
    if "seed" not in long:
        return pd.DataFrame(columns=["method", "region"])
    out = []
    for method in dict.fromkeys(long["method"]):
        d = long[long["method"] == method]
        if d["seed"].nunique() < 2:
            continue
        for r in regions:
            sp = seed_spread(d, r)
            out.append({"method": method, "region": r, "seeds": len(sp["per_seed"]),
                        **{f"seed {k}": v for k, v in sp["per_seed"].items()}, "range": sp["range"],
                        "width seeds+signs": sp["width_seeds_signs"], "width signs": sp["width_signs"],
                        "seed share": sp["seed_share"]})
    return pd.DataFrame(out)


def per_sign_table(runs: dict, paper_name: str = "", rename: dict | None = None) -> pd.DataFrame:
    """Every run's per-sign errors as one long table: a row per (method, sign), columns
    ``method``, ``sign`` (then ``seed``, the prior's training seed, when some run is seeded: a row per
    (method, seed, sign)), ``one_handed``, ``frames``, the region means (mm) and their vertex-frame
    sample counts ``n_<region>`` (:attr:`~dexavatar.evaluation.metrics.Evaluation.per_sign`).
    Methods are named as in :func:`beside_paper` (``rename``, default :data:`PAPER_ROWS` of
    ``paper_name``), so the report pairs them with the rows of the saved table."""
    names = PAPER_ROWS.get(paper_name, {}) if rename is None else rename
    regions = ALL_REGIONS
    seeded = any(getattr(run, "seed", 0) for run in runs.values())
    frames = []
    for run in runs.values():
        ps = run.evaluation.per_sign
        cols = [c for c in ("one_handed", "frames") if c in ps] + [c for r in regions for c in (r, f"n_{r}") if c in ps]
        d = ps[cols].copy()
        if seeded:  # one row per (method, seed, sign): the prior's training seed of the fit
            d.insert(0, "seed", int(getattr(run, "seed", 0)))
        d.insert(0, "sign", [str(i) for i in ps.index])
        d.insert(0, "method", names.get(run.label, run.label))
        frames.append(d.reset_index(drop=True))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=["method", "sign"])


def beside_paper(table: pd.DataFrame, paper_name: str, src=None, rename: dict | None = None,
                 digits: int = 2) -> pd.DataFrame:
    """The paper's rows of ``paper_name`` (:data:`~dexavatar.evaluation.paper.PAPER_TABLES`), then
    the kit's rows of ``table`` (its region columns only; ``rename`` maps kit labels to the
    paper's row names, default :data:`PAPER_ROWS`). Reset index: columns ``method``, ``source``, the
    regions. Where ``table`` has a region's interval columns (:func:`method_table`) the kit's
    cells read ``"mean [lo, hi]"`` (``digits`` decimals); the paper's stay plain numbers."""
    kit = table.rename(index=PAPER_ROWS.get(paper_name, {}) if rename is None else rename)
    label = kit_label(src) if src is not None else "kit"
    out = with_paper_rows(kit, paper_name, label)
    mine = (out["source"] == label).to_numpy()
    for r in [c for c in out.columns if c != "source"]:
        lo, hi = interval_columns(r)
        if lo in kit and hi in kit:
            col = out[r].astype(object)
            col[mine] = [format_interval(m, a, b, digits) for m, a, b in
                         zip(out[r][mine], kit[lo].astype(float), kit[hi].astype(float))]
            out[r] = col
    return out.reset_index()


def interval_metrics(table: pd.DataFrame, regions=ALL_REGIONS) -> dict:
    """``{method: {region: {"mean", "lo", "hi"}}}`` of a :func:`method_table` table (the regions
    that have interval columns), for ``metrics.json``."""
    out = {}
    for i, row in table.iterrows():
        cells = {}
        for r in regions:
            lo, hi = interval_columns(r)
            if r in table and lo in table and hi in table:
                cells[r] = {"mean": float(row[r]), "lo": float(row[lo]), "hi": float(row[hi])}
        out[str(i)] = cells
    seeded = "seeds" in table and (pd.to_numeric(table["seeds"], errors="coerce") > 1).any()
    return {"method": INTERVAL_METHOD, "rows": out,
            **({"seeded_method": SEED_INTERVAL_METHOD,
                "seeds": {str(i): int(v) for i, v in table["seeds"].items()}} if seeded else {})}


def table_metrics(table: pd.DataFrame) -> dict:
    """``{method: {column: value}}`` (NaN -> None when written); the interval columns of
    :func:`method_table` are left to :func:`interval_metrics`."""
    return {str(i): {str(c): (v.item() if hasattr(v, "item") else v) for c, v in row.items()
                     if not _is_interval_column(c)}
            for i, row in table.iterrows()}


def check_table(table: pd.DataFrame, regions=("UBody(-F)",)) -> None:
    """Raise when a region value of a kit table is missing or not finite (a failed fit)."""
    for r in regions:
        if r not in table:
            raise ValueError(f"table has no column {r!r} (has {list(table.columns)})")
        bad = [str(i) for i, v in table[r].items() if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v))]
        if bad:
            raise ValueError(f"non-finite {r} for {bad}")


def reused_runs(runs: dict) -> dict:
    """``{label: reused}`` of every run (a seeded run ``label@seed<k>``), for ``metrics.json``."""
    return {(r.label if not getattr(r, "seed", 0) else f"{r.label}@seed{r.seed}"): r.reused for r in runs.values()}


def method_overlays(runs: dict, src, model, sign: int = 0, frames=None, n_frames: int = 3, corruption=None) -> np.ndarray:
    """One image: a row per run of ``runs`` (its fit drawn over the frames of ``sign``, with
    the detections; of seeded runs only seed 0's), plus the plain frames first when the source
    has images; ``n_frames`` columns spread over the sign."""
    runs = {k: r for k, r in runs.items() if not getattr(r, "seed", 0)}
    sign = int(sign) % len(src.observations)
    if frames is None:
        frames = sign_frames(src, sign, model, corruption=corruption)
    images = sign_overlays(runs, src, sign, model, frames)
    if frames is not None:
        title = "frames" + (f" ({corruption[0]} level {corruption[1]})" if corruption and corruption[1] else "")
        images = {title: frames, **images}
    T = src.observations[sign].num_frames
    cols = sorted({int(round(x)) for x in np.linspace(0, T - 1, max(1, min(n_frames, T)))})
    return method_overlay_strip(images, frames=tuple(cols))


#: the plausibility tables' reference row: the evaluation set's own ground-truth motion
GROUND_TRUTH_ROW = "ground truth"


def plausibility_per_sign(runs: dict, src, model, paper_name: str = "", rename: dict | None = None,
                          ground_truth: bool = True, progress: bool = False) -> pd.DataFrame:
    """The plausibility of every run's fits per sign (:mod:`dexavatar.evaluation.plausibility`):
    a row per (method, sign) (and ``seed`` where some run is seeded), the metrics of
    :data:`~dexavatar.evaluation.plausibility.PLAUSIBILITY_METRICS` with their counts ``frames`` /
    ``accel_frames``; first the rows of the source's true motion (:data:`GROUND_TRUTH_ROW`) when it
    has true parameters and ``ground_truth``. Methods named as in :func:`per_sign_table`."""
    from tqdm.auto import tqdm

    names = PAPER_ROWS.get(paper_name, {}) if rename is None else rename
    seeded = any(getattr(r, "seed", 0) for r in runs.values())
    ctx = Plausibility(model)
    groups = []
    if ground_truth and all(o.gt is not None for o in src.observations):
        groups.append((GROUND_TRUTH_ROW, 0, [dict(o.gt) for o in src.observations]))
    groups += [(names.get(r.label, r.label), int(getattr(r, "seed", 0)), [f.params for f in r.results])
               for r in runs.values()]
    rows = []
    for label, seed, params in tqdm(groups, desc="plausibility", disable=not progress):
        for s, p in zip(src.signs, params):
            row = {"method": label, "sign": str(s["name"]), **({"seed": seed} if seeded else {})}
            rows.append({**row, **ctx(p, bool(s["one_handed"]), s.get("dominant") or "right")})
    return pd.DataFrame(rows)


def plausibility_table(per_sign: pd.DataFrame, digits: int = 2) -> pd.DataFrame:
    """One row per method of a :func:`plausibility_per_sign` table, cells ``"mean [lo, hi]"``:
    shares in percent (body / hand violation, penetration: of frames; penetrating vertices: of the
    mesh's vertices), jitter in mm / frame², the 95 % bootstrap over signs (seeds and signs for a
    seeded row); ``jitter / GT``: the pooled jitter over the ground truth's."""
    labels = {"body_violation": "body violation %", "hand_violation": "hand violation %",
              "penetration": "penetration %", "penetrating_vertices": "penetrating vertices %",
              "jitter": "jitter mm/frame^2"}
    rows, gt_jitter = [], None
    for method in dict.fromkeys(per_sign["method"]):
        cells = plausibility_cells(per_sign[per_sign["method"] == method])
        row = {"method": method}
        for metric in PLAUSIBILITY_METRICS:
            scale = 1.0 if metric == "jitter" else 100.0
            m, lo, hi = (scale * x for x in cells[metric])
            row[labels[metric]] = format_interval(m, lo, hi, digits)
        if method == GROUND_TRUTH_ROW:
            gt_jitter = cells["jitter"][0]
        row["jitter / GT"] = (f"{cells['jitter'][0] / gt_jitter:.2f}" if gt_jitter and math.isfinite(gt_jitter)
                              else "-")
        rows.append(row)
    return pd.DataFrame(rows)
