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
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

__all__ = ["N_BOOT", "LEVEL", "INTERVAL_METHOD", "bootstrap_pooled", "paired_difference", "verdict", "region_interval",
           "paired_region_difference", "format_interval"]

N_BOOT = 2000      # resamples: the 2.5 / 97.5 % percentiles move by < 0.1 mm between seeds at this size
LEVEL = 0.95
#: the intervals in words, as the report and metrics state it
INTERVAL_METHOD = (f"bootstrap over signs (signs resampled with replacement, pooled TR-V2V recomputed; "
                   f"{N_BOOT} resamples, {100 * LEVEL:.0f} % percentile interval)")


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
