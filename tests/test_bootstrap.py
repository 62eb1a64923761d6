"""The bootstrap over signs behind every interval of the tables (dexavatar.evaluation.bootstrap)."""
import numpy as np
import pandas as pd
import pytest

from dexavatar.evaluation.bootstrap import (
    bootstrap_pooled,
    format_interval,
    paired_difference,
    paired_region_difference,
    region_interval,
    verdict,
)


def _signs(n, seed=0, mu=30.0, sd=5.0):
    rng = np.random.default_rng(seed)
    return rng.normal(mu, sd, n), rng.integers(500, 1500, n)


def test_interval_covers_the_pooled_mean_and_shrinks_with_more_signs():
    widths = []
    for n in (8, 32, 128):
        m, c = _signs(n, seed=n)
        pooled, lo, hi = bootstrap_pooled(m, c)
        assert pooled == pytest.approx((m * c).sum() / c.sum())
        assert lo < pooled < hi
        widths.append(hi - lo)
    assert widths[0] > widths[1] > widths[2]
    # about 1/sqrt(n): 16x the signs, roughly a quarter of the width
    assert 0.15 < widths[2] / widths[0] < 0.45


def test_identical_methods_are_within_noise_and_a_clear_gap_holds():
    m, c = _signs(16)
    d, lo, hi = paired_difference(m, c, m, c)
    assert d == 0 and lo == 0 and hi == 0
    assert verdict(lo, hi) == "within noise"
    # a method 2 mm better on every sign: the paired interval excludes 0 although the
    # unpaired spread of the signs (5 mm) is larger than the gap
    d, lo, hi = paired_difference(m - 2.0, c, m, c)
    assert d == pytest.approx(-2.0) and hi < 0
    assert verdict(lo, hi) == "holds" and verdict(-hi, -lo) == "does not hold"
    assert verdict(lo, hi, claim="higher") == "does not hold"
    # unrelated noise of the size of the gap: the verdict is not forced
    rng = np.random.default_rng(3)
    d, lo, hi = paired_difference(m + rng.normal(0, 3, 16), c, m, c)
    assert lo < d < hi


def test_per_sign_tables_are_matched_by_name_and_need_counts():
    a = pd.DataFrame({"UBody(-F)": [10.0, 20.0, 30.0], "n_UBody(-F)": [100, 100, 200]}, index=["x", "y", "z"])
    b = a.iloc[::-1] + 0.0
    assert paired_region_difference(a, b, "UBody(-F)")[0] == 0
    assert region_interval(a, "UBody(-F)")[0] == pytest.approx(22.5)
    with pytest.raises(ValueError, match="different signs"):
        paired_region_difference(a, b.rename(index={"x": "w"}), "UBody(-F)")
    with pytest.raises(ValueError, match="sample counts"):
        region_interval(a[["UBody(-F)"]], "UBody(-F)")


def test_skipped_regions_and_formatting():
    # NaN / 0-sample signs (a one-handed sign's other hand) do not count
    p, lo, hi = bootstrap_pooled([np.nan, 4.0, 6.0], [0, 10, 10])
    assert p == 5.0 and 4.0 <= lo <= hi <= 6.0
    assert np.isnan(bootstrap_pooled([np.nan], [0])[0])
    assert format_interval(5.04, 4.0, 6.2) == "5.0 [4.0, 6.2]"
    assert format_interval(float("nan"), 1, 2) == "-"
    assert verdict(float("nan"), 1.0) is None
