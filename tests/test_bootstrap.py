"""The bootstrap over signs behind every interval of the tables (dexavatar.evaluation.bootstrap)."""
import numpy as np
import pandas as pd
import pytest

from dexavatar.evaluation.bootstrap import (
    bootstrap_pooled,
    bootstrap_seeds_signs,
    format_interval,
    paired_difference,
    paired_region_difference,
    paired_seed_difference,
    paired_seed_region_difference,
    region_interval,
    seed_region_interval,
    seed_spread,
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


def test_two_level_interval_equals_the_sign_only_one_when_seeds_agree_and_widens_when_they_disagree():
    m, c = _signs(16)
    one = bootstrap_pooled(m, c)
    same = bootstrap_seeds_signs(np.stack([m, m, m]), np.stack([c, c, c]))
    assert same == pytest.approx(one, abs=1e-12)
    # seeds that shift every sign by -3 / 0 / +3 mm: same pooled mean, a wider interval
    off = np.array([-3.0, 0.0, 3.0])[:, None]
    p, lo, hi = bootstrap_seeds_signs(m[None] + off, np.stack([c, c, c]))
    assert p == pytest.approx(one[0])
    assert hi - lo > 1.3 * (one[2] - one[1])
    assert lo < one[1] and hi > one[2]
    # a (S,) input is one seed
    assert bootstrap_seeds_signs(m, c) == pytest.approx(one, abs=1e-12)


def test_paired_seed_difference_pairs_seeds_and_signs():
    m, c = _signs(16)
    cc = np.stack([c, c, c])
    seeds = np.random.default_rng(5).normal(0, 4, (3, 1))
    a = m[None] + seeds
    # identical per seed: the difference is 0 in every draw
    assert paired_seed_difference(a, cc, a, cc) == (0.0, 0.0, 0.0)
    # b is a shifted by the same seed effects plus 1 mm: paired over seeds the gap holds
    d, lo, hi = paired_seed_difference(a - 1.0, cc, a, cc)
    assert d == pytest.approx(-1.0) and hi < 0
    # with one seed the paired two-level difference is the sign-only paired one
    assert paired_seed_difference(m - 1, c, m, c) == pytest.approx(paired_difference(m - 1, c, m, c), abs=1e-12)
    # seed effects that do not pair (b's seeds reversed) widen the interval
    d2, lo2, hi2 = paired_seed_difference(a - 1.0, cc, a[::-1], cc)
    assert hi2 - lo2 > hi - lo
    # an unseeded side is repeated for every seed; mismatched seed counts are an error
    assert paired_seed_difference(a, cc, m, c)[0] == pytest.approx(float((a * cc).sum() / cc.sum() - (m * c).sum() / c.sum()))
    with pytest.raises(ValueError, match="seeds"):
        paired_seed_difference(a[:2], cc[:2], a, cc)


def test_seeded_per_sign_tables_and_the_spread():
    signs = ["x", "y", "z", "w"]
    rows = [{"sign": s, "seed": k, "UBody(-F)": 10.0 * (i + 1) + k, "n_UBody(-F)": 100}
            for k in (0, 1, 2) for i, s in enumerate(signs)]
    t = pd.DataFrame(rows)
    p, lo, hi = seed_region_interval(t, "UBody(-F)")
    assert p == pytest.approx(26.0)
    spread = seed_spread(t, "UBody(-F)")
    assert spread["per_seed"] == {0: 25.0, 1: 26.0, 2: 27.0} and spread["range"] == pytest.approx(2.0)
    assert 0 < spread["seed_share"] < 1
    flat = t.assign(**{"UBody(-F)": t["UBody(-F)"] - t["seed"]})
    assert seed_spread(flat, "UBody(-F)")["seed_share"] == pytest.approx(0.0)
    # matched by sign name whatever the row order; an unseeded table pairs with every seed
    other = t.iloc[::-1].assign(**{"UBody(-F)": t["UBody(-F)"].iloc[::-1] + 1.0})
    assert paired_seed_region_difference(t, other, "UBody(-F)") == pytest.approx((-1.0, -1.0, -1.0))
    base = flat[flat["seed"] == 0].drop(columns="seed")
    assert paired_seed_region_difference(t, base, "UBody(-F)")[0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="every seed needs every sign"):
        seed_region_interval(t.iloc[:-1], "UBody(-F)")
