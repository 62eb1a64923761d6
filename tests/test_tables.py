"""The kit's tables carry bootstrap intervals over signs (dexavatar.experiments.tables), on a tiny
source fitted with a prior-free preset and one LBFGS iteration per stage."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def fitted(tmp_path_factory, body_model, no_prior_preset):
    """method_table on the tiny synthetic source (3 signs x 4 frames, one one-handed)."""
    from dexavatar.experiments.fitting_runs import synthetic_source
    from dexavatar.experiments.tables import method_table

    root = tmp_path_factory.mktemp("results")
    preset = no_prior_preset
    mp = pytest.MonkeyPatch()
    mp.setenv("DEXAVATAR_RESULTS", str(root))
    try:
        src = synthetic_source("tiny", body_model)
        table, runs = method_table(["init_only", str(preset)], src, body_model, lbfgs_iterations=1,
                                   prior_training="", progress=False)
    finally:
        mp.undo()
    return src, table, runs


def test_method_table_has_an_interval_per_region(fitted):
    from dexavatar.evaluation.bootstrap import region_interval
    from dexavatar.experiments.tables import ALL_REGIONS, interval_columns

    src, table, runs = fitted
    assert list(table.index) == ["init-only", "test preset"]
    for r in ALL_REGIONS:
        lo, hi = interval_columns(r)
        assert lo in table and hi in table, r
        for m in table.index:
            assert table.loc[m, lo] <= table.loc[m, r] <= table.loc[m, hi], (m, r)
    # the intervals come from the runs' per-sign errors: 3 signs of different difficulty, a real width
    for run in runs.values():
        mean, lo, hi = region_interval(run.evaluation.per_sign, "UBody(-F)")
        assert mean == pytest.approx(table.loc[run.label, "UBody(-F)"])
        assert (lo, hi) == (table.loc[run.label, "UBody(-F) lo"], table.loc[run.label, "UBody(-F) hi"])
        assert hi - lo > 0


def test_beside_paper_shows_mean_and_interval_on_kit_rows(fitted):
    from dexavatar.experiments.report import parse_interval
    from dexavatar.experiments.tables import beside_paper

    src, table, _ = fitted
    t = beside_paper(table, "table1", src)
    kit, paper = t[t["source"] != "paper"], t[t["source"] == "paper"]
    assert list(kit["method"]) == ["init-only", "test preset"]
    for r in ("UBody(-F)", "LHand", "RHand"):
        assert all(isinstance(v, float) for v in paper[r]), r            # the paper's rows: plain numbers
        for m, cell in zip(kit["method"], kit[r]):
            got = parse_interval(cell)
            assert got is not None, cell
            want = [round(float(table.loc[m, c]), 2) for c in (r, f"{r} lo", f"{r} hi")]
            assert list(got) == pytest.approx(want, abs=1e-9), (m, r, cell)


def test_per_sign_table_pools_to_the_table(fitted):
    from dexavatar.experiments.tables import ALL_REGIONS, per_sign_table

    src, table, runs = fitted
    ps = per_sign_table(runs)
    assert len(ps) == len(runs) * len(src.signs)
    assert set(ps["sign"]) == {s["name"] for s in src.signs}
    for m, d in ps.groupby("method"):
        for r in ALL_REGIONS:
            n = d[f"n_{r}"].to_numpy(float)
            ok = n > 0
            pooled = (d[r].to_numpy(float)[ok] * n[ok]).sum() / n[ok].sum()
            assert pooled == pytest.approx(table.loc[m, r]), (m, r)
    # one-handed sign: the non-dominant hand has no samples
    one = next(s for s in src.signs if s["one_handed"])
    other = "LHand" if one["dominant"] == "right" else "RHand"
    assert (ps.loc[ps["sign"] == one["name"], f"n_{other}"] == 0).all()
    renamed = per_sign_table(runs, rename={"test preset": "X"})
    assert set(renamed["method"]) == {"init-only", "X"}


def test_metrics_keep_intervals_apart(fitted):
    from dexavatar.evaluation.bootstrap import INTERVAL_METHOD
    from dexavatar.experiments.tables import interval_metrics, table_metrics

    _, table, _ = fitted
    plain = table_metrics(table)
    assert "UBody(-F)" in plain["init-only"] and "UBody(-F) lo" not in plain["init-only"]
    ci = interval_metrics(table)
    assert ci["method"] == INTERVAL_METHOD and "2000 resamples" in ci["method"]
    cell = ci["rows"]["test preset"]["UBody(-F)"]
    assert cell["lo"] <= cell["mean"] <= cell["hi"] and cell["mean"] == table.loc["test preset", "UBody(-F)"]


def test_bars_carry_the_intervals(fitted):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dexavatar.evaluation.views import plot_method_bars

    _, table, _ = fitted
    fig = plot_method_bars(table)
    ax = fig.axes[0]
    bars = [c for c in ax.containers if hasattr(c, "errorbar")]
    assert len(bars) == len(table)
    for (name, row), c in zip(table.iterrows(), bars):
        assert c.errorbar is not None, name
        segs = c.errorbar.lines[2][0].get_segments()
        for seg, r in zip(segs, ("UBody(-F)", "LHand", "RHand")):
            ys = sorted(seg[:, 1])
            assert ys == pytest.approx([row[f"{r} lo"], row[f"{r} hi"]]), (name, r)
    plt.close(fig)
    fig = plot_method_bars(table[["UBody(-F)", "LHand", "RHand"]])  # no interval columns: plain bars
    assert all(c.errorbar is None for c in fig.axes[0].containers if hasattr(c, "errorbar"))
    plt.close(fig)
