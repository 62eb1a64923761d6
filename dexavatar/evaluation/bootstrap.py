"""Confidence intervals for pooled TR-V2V: a bootstrap over signs.

Signs are the sampling unit of the evaluation set (frames of one sign are strongly correlated:
neighbouring frames of one signer's motion), so the intervals resample **signs** with
replacement and recompute the pooled statistic of the protocol (Σ errors / Σ
samples over the drawn signs, longer signs weigh more), the percentile interval of the
resampled values being the interval (Efron & Tibshirani, *An Introduction to the Bootstrap*,
1993, ch. 13).

A comparison of two methods on the **same** signs uses the paired bootstrap: every draw takes
the same signs for both and records the difference of their pooled values, so what the signs
share (a hard sign is hard for both) cancels. :func:`verdict` turns the interval of the
difference into the report's words: **holds** (the whole interval on the claimed side),
**does not hold** (the whole interval on the other side) or **within noise** (it contains 0).

Inputs are per-sign means and sample counts, as in
:attr:`~dexavatar.evaluation.metrics.Evaluation.per_sign` (columns ``<region>`` and
``n_<region>``).

A prior ablation has a second source of variance: the prior's own training (its seed: weight
init, data order, noise). With one fit per training seed, :func:`bootstrap_seeds_signs` is the
two-level bootstrap: every draw resamples the **seeds** with replacement, then the **signs**
(one draw of signs for all drawn seeds: every seed was fitted on every sign), and pools over
both; :func:`paired_seed_difference` does the same for ``a - b`` with the same seed and sign
draws for both sides. The sign draws are those of the sign-only bootstrap (the same generator
stream; the seeds have their own), so where every seed gives the same per-sign values the
interval is exactly the sign-only one, and seeds that disagree widen it.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

__all__ = ["N_BOOT", "LEVEL", "INTERVAL_METHOD", "bootstrap_pooled", "paired_difference", "verdict", "region_interval",
           "paired_region_difference", "format_interval", "SEED_INTERVAL_METHOD", "bootstrap_seeds_signs",
           "paired_seed_difference", "seed_sign_arrays", "seed_region_interval", "paired_seed_region_difference",
           "seed_spread"]

N_BOOT = 2000      # resamples: the 2.5 / 97.5 % percentiles move by < 0.1 mm between seeds at this size
LEVEL = 0.95
#: the intervals in words, as the report and metrics state it
INTERVAL_METHOD = (f"bootstrap over signs (signs resampled with replacement, pooled TR-V2V recomputed; "
                   f"{N_BOOT} resamples, {100 * LEVEL:.0f} % percentile interval)")


#: the two-level intervals in words
SEED_INTERVAL_METHOD = (f"two-level bootstrap over prior training seeds and signs (each resample draws the seeds with "
                        f"replacement, then the signs, and recomputes pooled TR-V2V over both; {N_BOOT} resamples, "
                        f"{100 * LEVEL:.0f} % percentile interval)")


def _arrays(means, counts) -> tuple[np.ndarray, np.ndarray]:
    m = np.asarray(means, np.float64).reshape(-1)
    n = np.asarray(counts, np.float64).reshape(-1)
    if m.shape != n.shape:
        raise ValueError(f"bootstrap: {m.size} per-sign means but {n.size} sample counts; pass one of each per sign")
    ok = (n > 0) & np.isfinite(m)
    return np.where(ok, m * n, 0.0), np.where(ok, n, 0.0)


def _draws(num_signs: int, n_boot: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, num_signs, size=(int(n_boot), num_signs))


def _percentiles(values: np.ndarray, level: float) -> tuple[float, float]:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return math.nan, math.nan
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(values, [a, 1.0 - a])
    return float(lo), float(hi)


def bootstrap_pooled(means, counts, n_boot: int = N_BOOT, seed: int = 0, level: float = LEVEL) -> tuple[float, float, float]:
    """Pooled mean and its bootstrap interval over signs.

    ``means``: ``(S,)`` per-sign mean error (NaN where the sign has no sample of the region);
    ``counts``: ``(S,)`` its vertex-frame samples. Returns ``(pooled, lo, hi)`` (NaN when no sign
    has samples; a single sign gives a zero-width interval: with one sign there is no
    between-sign spread to measure)."""
    s, n = _arrays(means, counts)
    if n.sum() == 0:
        return math.nan, math.nan, math.nan
    pooled = float(s.sum() / n.sum())
    idx = _draws(len(s), n_boot, seed)
    with np.errstate(invalid="ignore", divide="ignore"):
        boot = s[idx].sum(1) / n[idx].sum(1)
    lo, hi = _percentiles(boot, level)
    return pooled, lo, hi


def paired_difference(means_a, counts_a, means_b, counts_b, n_boot: int = N_BOOT, seed: int = 0,
                      level: float = LEVEL) -> tuple[float, float, float]:
    """Pooled ``a - b`` on the same signs (row ``i`` of both inputs is one sign) and its paired
    bootstrap interval: ``(difference, lo, hi)`` in the inputs' unit."""
    sa, na = _arrays(means_a, counts_a)
    sb, nb = _arrays(means_b, counts_b)
    if sa.shape != sb.shape:
        raise ValueError(f"paired_difference: {sa.size} signs for one method and {sb.size} for the other; a paired "
                         "comparison needs the same signs in the same order")
    if na.sum() == 0 or nb.sum() == 0:
        return math.nan, math.nan, math.nan
    diff = float(sa.sum() / na.sum() - sb.sum() / nb.sum())
    idx = _draws(len(sa), n_boot, seed)
    with np.errstate(invalid="ignore", divide="ignore"):
        boot = sa[idx].sum(1) / na[idx].sum(1) - sb[idx].sum(1) / nb[idx].sum(1)
    lo, hi = _percentiles(boot, level)
    return diff, lo, hi


def verdict(lo: float, hi: float, claim: str = "lower") -> str | None:
    """The report's word for a claim about ``a - b`` with interval ``[lo, hi]``.

    ``claim="lower"``: the claim is that ``a`` is lower than ``b`` (a difference below 0).
    Returns ``"holds"`` (``hi < 0``), ``"does not hold"`` (``lo > 0``), ``"within noise"``
    (the interval contains 0) or None (no interval)."""
    if claim not in ("lower", "higher"):
        raise ValueError(f"verdict: claim must be 'lower' or 'higher', not {claim!r}")
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    if claim == "higher":
        lo, hi = -hi, -lo
    if hi < 0:
        return "holds"
    if lo > 0:
        return "does not hold"
    return "within noise"


def _region_columns(per_sign: pd.DataFrame, region: str) -> tuple[np.ndarray, np.ndarray]:
    if region not in per_sign:
        raise ValueError(f"per-sign table has no column {region!r} (has {list(per_sign.columns)})")
    ncol = f"n_{region}"
    if ncol not in per_sign:
        raise ValueError(f"per-sign table has no sample counts {ncol!r}: it predates the intervals; "
                         "re-run the evaluation (evaluate_sequences writes them)")
    return per_sign[region].to_numpy(np.float64), per_sign[ncol].to_numpy(np.float64)


def region_interval(per_sign: pd.DataFrame, region: str, **kw) -> tuple[float, float, float]:
    """:func:`bootstrap_pooled` of ``region`` from a per-sign table (``Evaluation.per_sign``)."""
    return bootstrap_pooled(*_region_columns(per_sign, region), **kw)


def paired_region_difference(per_sign_a: pd.DataFrame, per_sign_b: pd.DataFrame, region: str,
                             **kw) -> tuple[float, float, float]:
    """:func:`paired_difference` of ``region`` between two per-sign tables, matched by sign name
    (index); raises when they do not hold the same signs."""
    a, b = per_sign_a, per_sign_b
    if set(map(str, a.index)) != set(map(str, b.index)):
        raise ValueError("paired_region_difference: the two methods were scored on different signs "
                         f"({sorted(set(map(str, a.index)) ^ set(map(str, b.index)))[:5]} ...); compare fits of one source")
    b = b.loc[a.index]
    return paired_difference(*_region_columns(a, region), *_region_columns(b, region), **kw)


def format_interval(mean: float, lo: float, hi: float, digits: int = 1) -> str:
    """``"mean [lo, hi]"`` (``"-"`` when the mean is missing; the bare mean without an interval)."""
    if mean is None or not math.isfinite(mean):
        return "-"
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


# ------------------------------------------------------------------------ seeds, then signs
def _seed_arrays(means, counts, what: str) -> tuple[np.ndarray, np.ndarray]:
    m = np.asarray(means, np.float64)
    n = np.asarray(counts, np.float64)
    if m.ndim == 1:
        m, n = m[None], n.reshape(1, -1)
    if m.ndim != 2 or m.shape != n.shape:
        raise ValueError(f"{what}: per-seed means {m.shape} and counts {n.shape} must both be (seeds, signs)")
    ok = (n > 0) & np.isfinite(m)
    return np.where(ok, m * n, 0.0), np.where(ok, n, 0.0)


def _seed_draws(num_seeds: int, n_boot: int, seed: int) -> np.ndarray:
    # a generator of its own (seed + 1 offset), so the sign draws stay those of the sign-only bootstrap
    rng = np.random.default_rng([int(seed), 1])
    return rng.integers(0, num_seeds, size=(int(n_boot), num_seeds))


def _two_level(s: np.ndarray, n: np.ndarray, k_idx: np.ndarray, s_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # per resample b: sums over the drawn seeds k_idx[b] and the drawn signs s_idx[b]
    if s.shape[0] == 1:  # one seed: the seed draw changes nothing
        return s[0][s_idx].sum(1), n[0][s_idx].sum(1)
    # weight of each seed in a draw (how often it was drawn), then the drawn signs' columns
    w = np.stack([np.bincount(row, minlength=s.shape[0]) for row in k_idx]).astype(np.float64)   # (B, K)
    sw, nw = w @ s, w @ n                                                                          # (B, S)
    rows = np.arange(len(s_idx))[:, None]
    return sw[rows, s_idx].sum(1), nw[rows, s_idx].sum(1)


def bootstrap_seeds_signs(means, counts, n_boot: int = N_BOOT, seed: int = 0,
                          level: float = LEVEL) -> tuple[float, float, float]:
    """Pooled mean over seeds and signs and its two-level bootstrap interval (module doc).

    ``means`` / ``counts``: ``(K, S)``, row ``k`` the per-sign means and sample counts of the fit
    with the prior of training seed ``k`` (a ``(S,)`` input is one seed: then this is
    :func:`bootstrap_pooled`). Returns ``(pooled, lo, hi)``."""
    s, n = _seed_arrays(means, counts, "bootstrap_seeds_signs")
    if n.sum() == 0:
        return math.nan, math.nan, math.nan
    pooled = float(s.sum() / n.sum())
    bs, bn = _two_level(s, n, _seed_draws(s.shape[0], n_boot, seed), _draws(s.shape[1], n_boot, seed))
    with np.errstate(invalid="ignore", divide="ignore"):
        boot = bs / bn
    lo, hi = _percentiles(boot, level)
    return pooled, lo, hi


def paired_seed_difference(means_a, counts_a, means_b, counts_b, n_boot: int = N_BOOT, seed: int = 0,
                           level: float = LEVEL) -> tuple[float, float, float]:
    """Pooled ``a - b`` over seeds and signs and its paired two-level interval: every resample
    draws the same seeds (row ``k`` of both: the priors of training seed ``k``) and the same signs
    (column ``i`` of both) for both sides. A side with one row (a method whose priors were not
    seeded) uses it in every seed draw. ``(difference, lo, hi)``."""
    sa, na = _seed_arrays(means_a, counts_a, "paired_seed_difference")
    sb, nb = _seed_arrays(means_b, counts_b, "paired_seed_difference")
    if sa.shape[1] != sb.shape[1]:
        raise ValueError(f"paired_seed_difference: {sa.shape[1]} signs for one method and {sb.shape[1]} for the "
                         "other; a paired comparison needs the same signs in the same order")
    k = max(sa.shape[0], sb.shape[0])
    if min(sa.shape[0], sb.shape[0]) != 1 and sa.shape[0] != sb.shape[0]:
        raise ValueError(f"paired_seed_difference: {sa.shape[0]} seeds for one method and {sb.shape[0]} for the "
                         "other; pair the same seeds (or one unseeded side)")
    if na.sum() == 0 or nb.sum() == 0:
        return math.nan, math.nan, math.nan

    def full(x):  # an unseeded side repeated for every seed
        return np.repeat(x, k, 0) if x.shape[0] == 1 else x

    sa, na, sb, nb = full(sa), full(na), full(sb), full(nb)
    diff = float(sa.sum() / na.sum() - sb.sum() / nb.sum())
    k_idx, s_idx = _seed_draws(k, n_boot, seed), _draws(sa.shape[1], n_boot, seed)
    (xa, ya), (xb, yb) = _two_level(sa, na, k_idx, s_idx), _two_level(sb, nb, k_idx, s_idx)
    with np.errstate(invalid="ignore", divide="ignore"):
        boot = xa / ya - xb / yb
    lo, hi = _percentiles(boot, level)
    return diff, lo, hi


def seed_sign_arrays(per_sign: pd.DataFrame, region: str, signs=None) -> tuple[np.ndarray, np.ndarray, list]:
    """``(means (K, S), counts (K, S), seeds)`` of ``region`` from a long per-sign table with a
    ``seed`` column (one row per seed and sign; without the column: one seed), signs in the order
    ``signs`` (default: the table's first-seen order); raises when a seed lacks a sign."""
    if "sign" not in per_sign:
        per_sign = per_sign.rename_axis("sign").reset_index()
    d = per_sign.assign(sign=per_sign["sign"].astype(str))
    if "seed" not in d:
        d = d.assign(seed=0)
    order = [str(x) for x in (signs if signs is not None else dict.fromkeys(d["sign"]))]
    seeds = sorted({int(x) for x in d["seed"]})
    ms, ns = [], []
    for k in seeds:
        rows = d[d["seed"].astype(int) == k].set_index("sign")
        missing = [x for x in order if x not in rows.index]
        if missing:
            raise ValueError(f"per-sign table: seed {k} has no rows for signs {missing[:5]}; every seed needs every sign")
        m, n = _region_columns(rows.loc[order], region)
        ms.append(m)
        ns.append(n)
    return np.stack(ms), np.stack(ns), seeds


def seed_region_interval(per_sign: pd.DataFrame, region: str, **kw) -> tuple[float, float, float]:
    """:func:`bootstrap_seeds_signs` of ``region`` from a long per-sign table with a ``seed`` column."""
    m, n, _ = seed_sign_arrays(per_sign, region)
    return bootstrap_seeds_signs(m, n, **kw)


def paired_seed_region_difference(per_sign_a: pd.DataFrame, per_sign_b: pd.DataFrame, region: str,
                                  **kw) -> tuple[float, float, float]:
    """:func:`paired_seed_difference` of ``region`` between two long per-sign tables (signs
    matched by name, seeds by number; a table without seeds is one unseeded side)."""
    sa = set(map(str, per_sign_a["sign"] if "sign" in per_sign_a else per_sign_a.index))
    sb = set(map(str, per_sign_b["sign"] if "sign" in per_sign_b else per_sign_b.index))
    if sa != sb:
        raise ValueError("paired_seed_region_difference: the two methods were scored on different signs "
                         f"({sorted(sa ^ sb)[:5]} ...); compare fits of one source")
    ma, na, ka = seed_sign_arrays(per_sign_a, region)
    order = list(dict.fromkeys(map(str, per_sign_a["sign"] if "sign" in per_sign_a else per_sign_a.index)))
    mb, nb, kb = seed_sign_arrays(per_sign_b, region, signs=order)
    if len(ka) > 1 and len(kb) > 1 and ka != kb:
        raise ValueError(f"paired_seed_region_difference: seeds {ka} against {kb}; pair the same seeds")
    return paired_seed_difference(ma, na, mb, nb, **kw)


def seed_spread(per_sign: pd.DataFrame, region: str, **kw) -> dict:
    """How a cell's uncertainty splits: ``per_seed`` (pooled value of each seed), ``range``
    (max - min over seeds), the two-level interval's width ``width_seeds_signs`` and the mean
    width of the sign-only intervals of the single seeds ``width_signs`` (what resampling signs
    alone gives); ``seed_share`` = 1 - width_signs / width_seeds_signs (0 when seeds agree)."""
    m, n, seeds = seed_sign_arrays(per_sign, region)
    per_seed = {}
    widths = []
    for k, mk, nk in zip(seeds, m, n):
        p, lo, hi = bootstrap_pooled(mk, nk, **kw)
        per_seed[int(k)] = p
        widths.append(hi - lo)
    _, lo, hi = bootstrap_seeds_signs(m, n, **kw)
    vals = [v for v in per_seed.values() if math.isfinite(v)]
    w2, w1 = hi - lo, float(np.mean(widths)) if widths else math.nan
    return {"per_seed": per_seed, "range": (max(vals) - min(vals)) if vals else math.nan,
            "width_seeds_signs": w2, "width_signs": w1,
            "seed_share": (max(0.0, 1.0 - w1 / w2) if w2 > 0 else 0.0) if math.isfinite(w2) else math.nan}
