"""Mesh and joint errors of the evaluation protocol (the SGNify protocol; docs/conventions.md).

TR-V2V (translation-aligned vertex-to-vertex error, mm): for every frame and every region,
subtract from each mesh its *own* region centroid (the prediction's from the prediction, the
ground truth's from the ground truth), take the per-vertex L2 distance, and average over all
vertex-frame samples pooled across signs (sum of all errors / number of samples, so a longer
sign weighs more). Inputs are in metres, outputs in millimetres.

One-handed signs: the non-dominant hand's region is skipped and its vertices are removed from
every other region (:func:`sign_regions`).

Shapes: ``T`` frames, ``V`` vertices, ``J`` joints; meshes ``(T, V, 3)``, joints ``(T, J, 3)``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

__all__ = [
    "REGIONS", "HAND_REGIONS", "sign_regions", "tr_v2v_sums", "tr_v2v", "mpjpe", "mpvpe",
    "Evaluation", "evaluate_sequences", "to_markdown",
]

#: The regions of the paper's tables, in column order.
REGIONS = ("FBody", "UBody", "UBody(-H)", "UBody(-F)", "LHand", "RHand")
#: The hand region of each side.
HAND_REGIONS = {"left": "LHand", "right": "RHand"}

_M_TO_MM = 1000.0


# --------------------------------------------------------------------------- regions
def _check_dominant(dominant: str) -> str:
    d = str(dominant).lower()
    if d not in HAND_REGIONS:
        raise ValueError(f"dominant must be 'right' or 'left', got {dominant!r}")
    return d


def sign_regions(regions: Mapping[str, np.ndarray], one_handed: bool, dominant: str = "right",
                 names: Sequence[str] = REGIONS) -> dict[str, np.ndarray]:
    """The vertex index arrays to evaluate for one sign.

    ``regions``: ``{name: (V,) bool mask}`` (as from
    :func:`dexavatar.body_model.regions.vertex_regions`; index arrays are accepted too when a
    ``"FBody"`` mask gives the vertex count). ``one_handed`` and ``dominant`` (``"right"`` /
    ``"left"``) apply the one-handed rule: the non-dominant hand's region is absent from the
    result and its vertices are removed from every other region. ``names``: which regions to
    return (default :data:`REGIONS`).

    Returns ``{name: (n,) int64 sorted vertex indices}`` in the order of ``names``.
    """
    dominant = _check_dominant(dominant)
    missing = [n for n in names if n not in regions]
    if missing:
        raise KeyError(f"regions {missing} not in the region masks (have {sorted(regions)})")
    n_vertices = None
    masks = {}
    for name in set(names) | set(HAND_REGIONS.values()) & set(regions):
        m = np.asarray(regions[name])
        if m.dtype != bool:
            if n_vertices is None:
                if "FBody" not in regions or np.asarray(regions["FBody"]).dtype != bool:
                    raise ValueError("index-array regions need a boolean 'FBody' mask for the vertex count")
                n_vertices = len(regions["FBody"])
            b = np.zeros(n_vertices, dtype=bool)
            b[m.astype(np.int64)] = True
            m = b
        masks[name] = m
    sizes = {len(m) for m in masks.values()}
    if len(sizes) != 1:
        raise ValueError(f"region masks of different lengths: { {k: len(m) for k, m in masks.items()} }")

    skip = None
    if one_handed:
        skip = HAND_REGIONS["left" if dominant == "right" else "right"]
        if skip not in masks:
            raise KeyError(f"one-handed sign needs the {skip!r} mask to remove the non-dominant hand")
    out = {}
    for name in names:
        if name == skip:
            continue
        m = masks[name]
        if skip is not None:
            m = m & ~masks[skip]
        out[name] = np.flatnonzero(m).astype(np.int64)
    return out


# --------------------------------------------------------------------------- errors
def _as_frames(x, what: str, ndim: int = 3) -> np.ndarray:
    a = np.asarray(x.detach().cpu().numpy() if hasattr(x, "detach") else x, dtype=np.float64)
    if a.ndim == ndim - 1:
        a = a[None]
    if a.ndim != ndim or a.shape[-1] != 3:
        raise ValueError(f"{what}: expected shape (T, N, 3), got {a.shape}")
    return a


def _check_finite(a: np.ndarray, what: str) -> None:
    bad = np.flatnonzero(~np.isfinite(a).reshape(len(a), -1).all(1))
    if len(bad):
        shown = ", ".join(str(int(f)) for f in bad[:10]) + (f" (and {len(bad) - 10} more)" if len(bad) > 10 else "")
        raise ValueError(f"{what}: non-finite values (NaN/inf) in {len(bad)} of {len(a)} frames: frame index {shown}")


def _check_pair(pred: np.ndarray, gt: np.ndarray, what: str) -> None:
    if pred.shape != gt.shape:
        raise ValueError(f"{what}: prediction shape {pred.shape} != ground-truth shape {gt.shape}")
    _check_finite(pred, f"{what}: prediction")
    _check_finite(gt, f"{what}: ground truth")


def tr_v2v_sums(pred, gt, regions: Mapping[str, np.ndarray], what: str = "tr_v2v") -> dict[str, tuple[float, int]]:
    """Per-region sums of translation-aligned vertex errors, for pooling.

    ``pred``, ``gt``: ``(T, V, 3)`` metres (``(V, 3)`` = one frame). ``regions``: ``{name: index
    array (n,) or bool mask (V,)}``. Per frame and region each mesh has its own region centroid
    subtracted, then the per-vertex L2 distance (mm) is summed (float64).

    Returns ``{name: (sum_of_errors_mm, count)}`` with ``count = T * n`` vertex-frame samples;
    pooled TR-V2V = Σ sums / Σ counts. Raises ValueError on shape mismatch or non-finite frames.
    """
    p, g = _as_frames(pred, f"{what} prediction"), _as_frames(gt, f"{what} ground truth")
    _check_pair(p, g, what)
    out = {}
    for name, idx in regions.items():
        idx = np.asarray(idx)
        if idx.dtype == bool:
            if len(idx) != p.shape[1]:
                raise ValueError(f"{what}: region {name!r} mask has {len(idx)} entries, meshes have {p.shape[1]} vertices")
            idx = np.flatnonzero(idx)
        elif len(idx) and (idx.min() < 0 or idx.max() >= p.shape[1]):
            raise ValueError(f"{what}: region {name!r} indexes vertices outside [0, {p.shape[1]})")
        if len(idx) == 0:
            out[name] = (0.0, 0)
            continue
        pr, gr = p[:, idx], g[:, idx]  # (T, n, 3)
        pr = pr - pr.mean(1, keepdims=True)
        gr = gr - gr.mean(1, keepdims=True)
        err = np.linalg.norm(pr - gr, axis=-1)  # (T, n)
        out[name] = (float(err.sum(dtype=np.float64) * _M_TO_MM), int(err.size))
    return out


def tr_v2v(pred, gt, regions: Mapping[str, np.ndarray]) -> dict[str, float]:
    """TR-V2V mm per region of one sequence (``(T, V, 3)`` each); NaN for an empty region."""
    return {k: (s / n if n else math.nan) for k, (s, n) in tr_v2v_sums(pred, gt, regions).items()}


def mpjpe(pred_joints, gt_joints, align: str = "pelvis") -> float:
    """Mean per-joint position error, mm. ``(T, J, 3)`` metres each (``(J, 3)`` = one frame).

    ``align="pelvis"``: joint 0 of each skeleton is subtracted first; ``"none"``: raw positions.
    """
    p, g = _as_frames(pred_joints, "mpjpe prediction"), _as_frames(gt_joints, "mpjpe ground truth")
    _check_pair(p, g, "mpjpe")
    if align == "pelvis":
        p, g = p - p[:, :1], g - g[:, :1]
    elif align != "none":
        raise ValueError(f"mpjpe: align must be 'pelvis' or 'none', got {align!r}")
    return float(np.linalg.norm(p - g, axis=-1).mean() * _M_TO_MM)


def mpvpe(pred, gt, align: str = "centroid") -> float:
    """Mean per-vertex position error, mm. ``(T, V, 3)`` metres each (``(V, 3)`` = one frame).

    ``align="centroid"``: each mesh's own vertex centroid is subtracted per frame (= TR-V2V over
    all vertices); ``"none"``: raw positions.
    """
    p, g = _as_frames(pred, "mpvpe prediction"), _as_frames(gt, "mpvpe ground truth")
    _check_pair(p, g, "mpvpe")
    if align == "centroid":
        p, g = p - p.mean(1, keepdims=True), g - g.mean(1, keepdims=True)
    elif align != "none":
        raise ValueError(f"mpvpe: align must be 'centroid' or 'none', got {align!r}")
    return float(np.linalg.norm(p - g, axis=-1).mean() * _M_TO_MM)


# --------------------------------------------------------------------------- whole set
def _clean(v):
    if isinstance(v, (float, np.floating)):
        return None if not np.isfinite(v) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


@dataclass
class Evaluation:
    """The result of an evaluation.

    - ``table``: one row ``"all"``; a column per region of :data:`REGIONS` (pooled TR-V2V mm),
      ``MPVPE`` (mm, centroid-aligned, all vertices) and, when joints were given, ``MPJPE`` (mm,
      pelvis-aligned); plus ``frames`` and ``signs``.
    - ``per_sign``: one row per sign (index = sign name), the same error columns plus
      ``one_handed``, ``dominant``, ``frames`` and ``n_<region>`` (the sign's vertex-frame samples
      of each region: pooled = Σ mean·n / Σ n, what :mod:`~dexavatar.evaluation.bootstrap`
      resamples); NaN (and n 0) where a region is skipped.
    - ``samples``: ``{region: vertex-frame samples pooled}``.
    - ``missing``: ``{sign: [frame, ...]}`` frames skipped (folder evaluation with ``allow_missing``).
    """

    table: pd.DataFrame
    per_sign: pd.DataFrame
    samples: dict = field(default_factory=dict)
    missing: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready dict (NaN -> None) for ``metrics.json``."""
        return {
            "protocol": "TR-V2V mm (per-frame per-region centroid alignment, pooled over vertex-frame "
                        "samples; one-handed signs skip the non-dominant hand) - the SGNify protocol",
            "metrics": {k: _clean(v) for k, v in self.table.to_dict(orient="records")[0].items()},
            "samples": {k: int(v) for k, v in self.samples.items()},
            "per_sign": {str(s): {k: _clean(v) for k, v in r.items()}
                         for s, r in self.per_sign.to_dict(orient="index").items()},
            "missing": {s: [int(f) for f in fr] for s, fr in self.missing.items()},
            "extra": {s: [str(f) for f in fr] for s, fr in self.extra.items()},
            "info": {k: _clean(v) for k, v in self.info.items()},
        }

    def markdown(self, floatfmt: str = ".2f") -> str:
        """The pooled table as Markdown."""
        return to_markdown(self.table, floatfmt)


def to_markdown(df: pd.DataFrame, floatfmt: str = ".2f") -> str:
    """A DataFrame as a GitHub Markdown table (no extra dependency); NaN shows as ``-``."""
    def fmt(v):
        if isinstance(v, (float, np.floating)):
            return "-" if not np.isfinite(v) else format(float(v), floatfmt)
        return str(v)

    head = [str(df.index.name or "")] + [str(c) for c in df.columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * len(df.columns)) + "|"]
    for idx, *values in df.itertuples(index=True, name=None):  # keeps each column's dtype
        lines.append("| " + " | ".join([str(idx)] + [fmt(v) for v in values]) + " |")
    return "\n".join(lines)


def evaluate_sequences(preds: Mapping[str, np.ndarray], gts: Mapping[str, np.ndarray],
                       signs: Sequence[Mapping], missing: Mapping | None = None,
                       progress: bool = False) -> Evaluation:
    """Evaluate predicted mesh sequences against ground truth, the SGNify way.

    ``preds`` / ``gts``: ``{sign: (T, V, 3)}`` metres (T per sign; the two must match).
    ``signs``: one dict per sign with keys ``name``, ``one_handed`` (bool), ``dominant``
    (``"right"``/``"left"``, default right), ``regions`` (``{name: (V,) bool mask}``, as from
    ``vertex_regions``) and optionally ``pred_joints`` / ``gt_joints`` (``(T, J, 3)``; MPJPE is
    reported only when every sign has them). ``missing``: passed through to the result.
    ``preds`` / ``gts`` may be lazy mappings: each sign's arrays are fetched once, in sign order,
    and not kept, so a whole evaluation set need not fit in memory. ``progress``: a tqdm bar.

    Returns an :class:`Evaluation`. Raises ValueError for a sign missing from / extra in
    ``preds`` or ``gts``, mismatched shapes (naming the sign and both shapes) and non-finite
    frames (naming the sign and the frames).
    """
    names = [str(s["name"]) for s in signs]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"signs listed twice: {dup}")
    for what, d in (("predictions", preds), ("ground truth", gts)):
        lacking = [n for n in names if n not in d]
        extra = sorted(set(d) - set(names))
        if lacking or extra:
            parts = []
            if lacking:
                parts.append(f"missing sign(s) {lacking}")
            if extra:
                parts.append(f"extra sign(s) {extra} not in the sign list")
            raise ValueError(f"{what}: " + "; ".join(parts))
    if not names:
        raise ValueError("no signs to evaluate")

    with_joints = all(s.get("pred_joints") is not None and s.get("gt_joints") is not None for s in signs)
    sums = {r: 0.0 for r in REGIONS}
    counts = {r: 0 for r in REGIONS}
    v_sum = v_n = j_sum = j_n = 0.0
    rows = []
    from tqdm.auto import tqdm

    for s in tqdm(signs, desc="evaluate", unit="sign", disable=not progress):
        name = str(s["name"])
        p, g = np.asarray(preds[name], dtype=np.float64), np.asarray(gts[name], dtype=np.float64)
        if p.ndim != 3 or p.shape != g.shape or p.shape[-1] != 3:
            raise ValueError(f"sign {name!r}: prediction shape {p.shape} vs ground-truth shape {g.shape} "
                             "(need equal (T, V, 3): same frames and the same mesh topology)")
        one = bool(s.get("one_handed", False))
        dom = _check_dominant(s.get("dominant", "right"))
        regs = sign_regions(s["regions"], one, dom)
        if len(np.asarray(s["regions"]["FBody"])) != p.shape[1]:
            raise ValueError(f"sign {name!r}: region masks are for {len(s['regions']['FBody'])} vertices, "
                             f"meshes have {p.shape[1]} (use the regions of the model the meshes came from)")
        res = tr_v2v_sums(p, g, regs, what=f"sign {name!r}")
        row, ns = {}, {}
        for r in REGIONS:
            if r in res:
                sm, n = res[r]
                sums[r] += sm
                counts[r] += n
                row[r] = sm / n if n else math.nan
                ns[f"n_{r}"] = int(n)
            else:
                row[r] = math.nan
                ns[f"n_{r}"] = 0
        row["MPVPE"] = mpvpe(p, g)
        v_sum += row["MPVPE"] * p.shape[0] * p.shape[1]
        v_n += p.shape[0] * p.shape[1]
        if with_joints:
            pj, gj = np.asarray(s["pred_joints"], np.float64), np.asarray(s["gt_joints"], np.float64)
            if pj.shape != gj.shape or pj.ndim != 3 or pj.shape[0] != p.shape[0]:
                raise ValueError(f"sign {name!r}: prediction joints {pj.shape} vs ground-truth joints {gj.shape} "
                                 f"(need equal (T, J, 3) with T = {p.shape[0]})")
            _check_pair(pj, gj, f"sign {name!r} joints")
            row["MPJPE"] = mpjpe(pj, gj)
            j_sum += row["MPJPE"] * pj.shape[0] * pj.shape[1]
            j_n += pj.shape[0] * pj.shape[1]
        row.update(one_handed=one, dominant=dom, frames=int(p.shape[0]), **ns)
        rows.append((name, row))

    per_sign = pd.DataFrame([r for _, r in rows], index=pd.Index([n for n, _ in rows], name="sign"))
    pooled = {r: (sums[r] / counts[r] if counts[r] else math.nan) for r in REGIONS}
    pooled["MPVPE"] = v_sum / v_n
    if with_joints:
        pooled["MPJPE"] = j_sum / j_n
    pooled["frames"] = int(per_sign["frames"].sum())
    pooled["signs"] = len(rows)
    table = pd.DataFrame([pooled], index=pd.Index(["all"], name="set"))
    return Evaluation(table=table, per_sign=per_sign, samples=dict(counts),
                      missing={k: list(v) for k, v in (missing or {}).items()})
