"""results/REPORT.md from a hand-made results tree (nothing is fitted here)."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from dexavatar.evaluation.paper import paper_table, with_paper_rows
from dexavatar.experiments.record import record_metrics, save_table
from dexavatar.experiments.report import build_report, check_orderings, read_kit_table


def _paper_as_kit(name):
    """The paper's own numbers as if the kit had produced them: every ordering must hold."""
    return paper_table(name)


def _by_id(results):
    return {r["id"]: r for r in results}


def test_orderings_hold_on_the_papers_own_numbers():
    got = _by_id(check_orderings({k: _paper_as_kit(k) for k in ("table1", "table2", "table3", "tableS3")}))
    assert all(r["holds"] is True for r in got.values()), got
    assert "30.13" in got["table1_dexavatar_best"]["detail"] and "EVA*" in got["table1_dexavatar_best"]["detail"]
    assert "37.25" in got["signbposer_better_than_vposer"]["detail"]


def test_orderings_on_hand_made_tables():
    t1 = pd.DataFrame({"UBody(-F)": [50.0, 40.0, 41.0], "LHand": [1, 2, 3], "RHand": [1, 2, 3]},
                      index=["SMPLify-X", "EVA*-like", "DexAvatar"])
    t2 = pd.DataFrame({"FBody": [10.0, 9.0], "UBody": [10.0, 11.0], "UBody(-H)": [5.0, 4.0], "UBody(-F)": [7.0, 6.0]},
                      index=["BP_u", "BP_f"])
    t3 = pd.DataFrame({"UBody(-F)": [31.0, 30.5, 30.0], "LHand": [14.0, 13.0, 12.0], "RHand": [1.0, 1.0, 2.0]},
                      index=["HP_u", "HP_f", "HP_f+bio"])
    s3 = pd.DataFrame({"UBody(-F)": [35.0, 30.0, 36.0], "LHand": [1.0, 1.0, 1.0], "RHand": [1.0, 1.0, 1.0]},
                      index=["HP_u", "HP_f", "HP_f+bio"])
    got = _by_id(check_orderings({"table1": t1, "table2": t2, "table3": t3, "tableS3": s3}))
    assert got["table1_dexavatar_best"]["holds"] is False          # EVA*-like 40 < DexAvatar 41
    assert "41.00" in got["table1_dexavatar_best"]["detail"] and "EVA*-like 40.00" in got["table1_dexavatar_best"]["detail"]
    assert got["table2_bpf_better"]["holds"] is False              # UBody: BP_f 11 > BP_u 10
    assert got["table3_hpfbio_best"]["holds"] is True              # RHand is not part of the claim
    assert got["signbposer_better_than_vposer"]["holds"] is False  # HP_f: 30.5 vs 30.0
    t1.loc["DexAvatar", "UBody(-F)"] = 39.0
    t2.loc["BP_f", "UBody"] = 9.5
    s3.loc["HP_f", "UBody(-F)"] = 31.0
    got = _by_id(check_orderings({"table1": t1, "table2": t2, "table3": t3, "tableS3": s3}))
    assert all(r["holds"] is True for r in got.values()), got
    got = _by_id(check_orderings({"table1": t1}))                  # the others were not run
    assert got["table1_dexavatar_best"]["holds"] is True
    assert got["table2_bpf_better"]["holds"] is None and "not run" in got["table2_bpf_better"]["detail"]


def _png(path, size=1000):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + b"0" * size)


def _notebook(root, name, data, seconds, tables=(), figures=(), status="ok"):
    out = root / name
    record_metrics(out, data=data, model_kind="open")
    (out / "provenance.json").write_text(json.dumps({"name": name, "status": status, "duration_s": seconds,
                                                     "profile": "quick", "parameters": {"body_model_path": ""}}))
    for stem, df in tables:
        save_table(df, out, stem)
    for fig in figures:
        _png(out / "figures" / f"{fig}.png")
    return out


@pytest.fixture
def tree(tmp_path):
    synth = "embedded synthetic evaluation set (8 signs x 10 frames, profile quick); not the SGNify set"
    kit1 = pd.DataFrame({"UBody(-F)": [60.0, 45.0, 30.0], "LHand": [20.0, 15.0, 12.0], "RHand": [19.0, 14.0, 11.0]},
                        index=["SMPLify-X", "EVA*-like", "DexAvatar"])
    t1 = with_paper_rows(kit1, "table1", "kit (embedded synthetic data)").reset_index()
    kit2 = pd.DataFrame({"FBody": [40.0, 41.0, 42.0], "UBody": [30.0, 29.0, 28.0], "UBody(-H)": [20.0, 19.0, 18.0],
                         "UBody(-F)": [35.0, 34.0, 33.0]}, index=["BP_u", "BP_f", "BP_f+bio"])
    t2 = with_paper_rows(kit2, "table2", "kit (embedded synthetic data)").reset_index()
    _notebook(tmp_path, "00_body_model", "open model", 12.0, figures=["regions"])
    _notebook(tmp_path, "06_main_table", synth, 150.0, tables=[("table1", t1)], figures=["table1_bars", "overlays"])
    _notebook(tmp_path, "07_ablation_body_prior", "real data: /data/sgnify", 200.0, tables=[("table2", t2)])
    _png(tmp_path / "06_main_table" / "figures" / "huge.png", size=2_000_000)
    return tmp_path


def test_read_kit_table_drops_paper_rows(tree):
    t = read_kit_table(tree / "06_main_table" / "tables" / "table1.csv")
    assert list(t.index) == ["SMPLify-X", "EVA*-like", "DexAvatar"]
    assert read_kit_table(tree / "nothing.csv") is None


def test_report_content(tree):
    path = build_report(tree, profile="quick")
    assert path == tree / "REPORT.md"
    text = path.read_text()
    assert text.startswith("# ")
    assert "commit: `" in text and "profile: `quick`" in text and "date: " in text
    assert "body model: the open model" in text
    # the notebooks in order; those without results are noted
    i0, i6, i7 = text.index("## 00_body_model"), text.index("## 06_main_table"), text.index("## 07_ablation_body_prior")
    assert i0 < i6 < i7
    assert "## 08_ablation_hand_prior" in text and "has not been run" in text
    # data labels per notebook
    assert "| 06_main_table | ok | 2 min 30 s | embedded synthetic" in text
    assert "| 07_ablation_body_prior | ok | 3 min 20 s | real" in text
    assert "not** comparable" in text
    # tables inlined from tables/*.md, figures linked relatively (the huge one only listed)
    assert (tree / "06_main_table" / "tables" / "table1.md").read_text().strip() in text
    assert "](06_main_table/figures/table1_bars.png)" in text and "![" in text
    assert "![06_main_table: huge]" not in text and "[huge](06_main_table/figures/huge.png)" in text
    # wall times and the total
    assert "Total wall time of the notebooks: 6 min 02 s" in text
    # orderings computed from the kit rows
    section = text[text.index("## Which of the paper's orderings hold here"):i0]
    line1 = next(l for l in section.splitlines() if l.startswith("- Table 1"))
    assert "**holds**" in line1 and "30.00" in line1 and "45.00" in line1
    line2 = next(l for l in section.splitlines() if l.startswith("- Table 2"))
    assert "**does not hold**" in line2 and "FBody: BP_f 41.00 vs BP_u 40.00" in line2
    assert "undecided" in section  # Tables 3 / S3 were not run


def test_report_uses_the_reproduce_summary_when_provenance_lacks_times(tree):
    prov = tree / "07_ablation_body_prior" / "provenance.json"
    prov.write_text(json.dumps({"name": "07_ablation_body_prior", "status": "ok"}))
    (tree / "reproduce_summary.json").write_text(json.dumps(
        {"profile": "full", "duration_s": 400.0,
         "runs": [{"name": "07_ablation_body_prior", "status": "ok", "duration_s": 61.0}]}))
    text = build_report(tree, profile="quick").read_text()
    assert "| 07_ablation_body_prior | ok | 1 min 01 s |" in text
    assert "the last reproduce ran profile `full`" in text and "whole reproduce run: 6 min 40 s" in text


# ------------------------------------------------------------------ verdicts from paired intervals
REGIONS4 = ("FBody", "UBody", "UBody(-H)", "UBody(-F)", "LHand", "RHand")


def _signs(n=12, seed=0):
    """Per-sign base errors (mm) and vertex-frame counts of ``n`` signs of different difficulty."""
    rng = np.random.default_rng(seed)
    return {r: rng.normal(40.0, 6.0, n) for r in REGIONS4}, rng.integers(500, 1500, n)


def _long(methods: dict, counts) -> pd.DataFrame:
    """A per-sign long table (as per_sign_table writes it): ``methods`` = {name: {region: (S,) means}}."""
    rows = []
    for name, by_region in methods.items():
        for i in range(len(counts)):
            rows.append({"method": name, "sign": f"s{i:02d}",
                         **{c: v for r, m in by_region.items() for c, v in ((r, m[i]), (f"n_{r}", int(counts[i])))}})
    return pd.DataFrame(rows)


def _kit(per_sign: pd.DataFrame) -> pd.DataFrame:
    """The kit table of a per-sign table: pooled means and their intervals (method_table's columns)."""
    from dexavatar.evaluation.bootstrap import region_interval
    from dexavatar.experiments.tables import interval_columns

    out = {}
    for name, d in per_sign.groupby("method", sort=False):
        row = {}
        for r in REGIONS4:
            if r in d:
                mean, lo, hi = region_interval(d.set_index("sign"), r)
                row.update({r: mean, **dict(zip(interval_columns(r), (lo, hi)))})
        out[name] = row
    return pd.DataFrame.from_dict(out, orient="index")


def _shift(base, delta):
    return {r: m + delta for r, m in base.items()}


def _claims(per_sign: dict, use_intervals=True):
    tables = {k: _kit(v) for k, v in per_sign.items()}
    return _by_id(check_orderings(tables, per_sign if use_intervals else None))


def test_identical_methods_are_within_noise_and_clear_gaps_decide():
    base, n = _signs()
    # DexAvatar identical to EVA*-like on every sign, far better than SMPLify-X
    t1 = _long({"SMPLify-X": _shift(base, 10.0), "EVA*-like": base, "DexAvatar": base}, n)
    got = _claims({"table1": t1})["table1_dexavatar_best"]
    assert got["verdict"] == "within noise" and got["holds"] is None and got["intervals"] is True
    assert "paired over 12 signs" in got["detail"] and "DexAvatar" in got["detail"]
    assert "difference +0.00 [+0.00, +0.00] mm (within noise)" in got["detail"]     # vs EVA*-like
    assert "(holds)" in got["detail"]                                             # vs SMPLify-X
    # the means alone would call a tie a failure: the interval is what makes it "within noise"
    assert _claims({"table1": t1}, use_intervals=False)["table1_dexavatar_best"]["verdict"] == "does not hold"
    # 3 mm better / worse on every sign: decided, although the signs spread by 6 mm
    t1 = _long({"SMPLify-X": _shift(base, 10.0), "EVA*-like": base, "DexAvatar": _shift(base, -3.0)}, n)
    assert _claims({"table1": t1})["table1_dexavatar_best"]["verdict"] == "holds"
    t1 = _long({"SMPLify-X": _shift(base, 10.0), "EVA*-like": base, "DexAvatar": _shift(base, 3.0)}, n)
    assert _claims({"table1": t1})["table1_dexavatar_best"]["verdict"] == "does not hold"


def test_every_region_and_across_tables():
    base, n = _signs(seed=1)
    better = _shift(base, -2.0)
    t2 = _long({"BP_u": base, "BP_f": better}, n)
    assert _claims({"table2": t2})["table2_bpf_better"]["verdict"] == "holds"
    same_ubody = {**better, "UBody": base["UBody"]}                 # a tie on one region
    got = _claims({"table2": _long({"BP_u": base, "BP_f": same_ubody}, n)})["table2_bpf_better"]
    assert got["verdict"] == "within noise" and got["detail"].count("(holds)") == 3
    worse_fbody = {**better, "FBody": base["FBody"] + 2.0}         # worse on one region: the claim fails
    assert _claims({"table2": _long({"BP_u": base, "BP_f": worse_fbody}, n)})["table2_bpf_better"]["verdict"] \
        == "does not hold"
    # Table 3 vs S3: the same signs under both body priors, paired across the two tables
    t3 = _long({"HP_u": _shift(base, 2.0), "HP_f": _shift(base, 1.0), "HP_f+bio": base}, n)
    s3 = _long({"HP_u": _shift(base, 7.0), "HP_f": _shift(base, 6.0), "HP_f+bio": _shift(base, 5.0)}, n)
    got = _claims({"table3": t3, "tableS3": s3})
    assert got["table3_hpfbio_best"]["verdict"] == "holds"
    assert got["signbposer_better_than_vposer"]["verdict"] == "holds"
    got = _claims({"table3": t3, "tableS3": t3.copy()})
    assert got["signbposer_better_than_vposer"]["verdict"] == "within noise"
    # per-sign tables of different signs cannot be paired: the means decide, and the detail says so
    other = s3.assign(sign=s3["sign"] + "x")
    got = _by_id(check_orderings({"table3": _kit(t3), "tableS3": _kit(other)}, {"table3": t3, "tableS3": other}))
    c = got["signbposer_better_than_vposer"]
    assert c["verdict"] == "holds" and c["intervals"] is False and "means only, no interval" in c["detail"]


def test_seeded_rows_are_decided_over_the_same_seeds_and_signs():
    base, n = _signs(seed=2)

    def seeded(offsets):  # one block of rows per training seed: the seed's effect shifts every sign
        t = pd.concat([_long({name: _shift(base, off[k]) for name, off in offsets.items()}, n).assign(seed=k)
                       for k in range(3)], ignore_index=True)
        return t

    # BP_f 2 mm better than BP_u under every seed, seeds spreading each by 4 mm: paired, it holds
    t2 = seeded({"BP_u": [0.0, 4.0, -4.0], "BP_f": [-2.0, 2.0, -6.0]})
    got = _claims({"table2": t2})["table2_bpf_better"]
    assert got["verdict"] == "holds" and "over 3 seeds and the signs" in got["detail"]
    # the same mean gap, but the seeds' effects unpaired (BP_f's seed 0 is its best, BP_u's its worst): noise
    t2 = seeded({"BP_u": [-4.0, 0.0, 4.0], "BP_f": [2.0, -2.0, -6.0]})
    assert _claims({"table2": t2})["table2_bpf_better"]["verdict"] == "within noise"


def test_report_prints_verdicts_and_intervals(tmp_path):
    from dexavatar.evaluation.bootstrap import INTERVAL_METHOD
    from dexavatar.experiments import scan
    from dexavatar.experiments.tables import beside_paper

    base, n = _signs(seed=2)
    ps1 = _long({"SMPLify-X": _shift(base, 10.0), "EVA*-like": _shift(base, 4.0), "DexAvatar": base}, n)
    ps2 = _long({"BP_u": base, "BP_f": base, "BP_f+bio": _shift(base, -1.0)}, n)   # BP_f = BP_u: within noise
    synth = "embedded synthetic evaluation set (12 signs x 10 frames, profile quick); not the SGNify set"
    _notebook(tmp_path, "06_main_table", synth, 10.0,
              tables=[("table1", beside_paper(_kit(ps1), "table1")), ("table1_per_sign", ps1)])
    _notebook(tmp_path, "07_ablation_body_prior", synth, 10.0,
              tables=[("table2", beside_paper(_kit(ps2), "table2")), ("table2_per_sign", ps2)])
    text = build_report(tmp_path, profile="quick").read_text()
    section = text[text.index("## Which of the paper's orderings hold here"):text.index("## 00_body_model")]
    assert INTERVAL_METHOD in section and section.count("2000 resamples") == 1
    line1 = next(l for l in section.splitlines() if l.startswith("- Table 1"))
    assert "**holds**" in line1 and "paired over 12 signs" in line1
    line2 = next(l for l in section.splitlines() if l.startswith("- Table 2"))
    assert "**within noise**" in line2 and "difference +0.00 [+0.00, +0.00] mm" in line2
    assert "undecided" in section                                                # Tables 3 / S3 not run
    # the kit's cells read mean [lo, hi]; the per-sign tables are linked, not inlined
    t1 = read_kit_table(tmp_path / "06_main_table" / "tables" / "table1.csv")
    assert t1.loc["DexAvatar", "UBody(-F)"] == pytest.approx(_kit(ps1).loc["DexAvatar", "UBody(-F)"], abs=0.006)
    md = (tmp_path / "06_main_table" / "tables" / "table1.md").read_text()
    cell = beside_paper(_kit(ps1), "table1").set_index("method").iloc[-1]["UBody(-F)"]
    assert isinstance(cell, str) and cell in md and cell in text and "[" in cell
    assert "**table1_per_sign**" not in text
    assert "[table1_per_sign](06_main_table/tables/table1_per_sign.csv)" in text
    assert not scan.absolute_paths(text)


def test_report_without_per_sign_tables_says_means_only(tree):
    text = build_report(tree, profile="quick").read_text()
    line1 = next(l for l in text.splitlines() if l.startswith("- Table 1"))
    assert "**holds**" in line1 and "means only, no interval (no per-sign table for table1)" in line1


def test_overview_table_of_notebooks():
    """The report's notebook table on its own: a row a notebook, the ones without results marked,
    the total over those with a wall time."""
    from dexavatar.experiments.report import _overview_lines

    info = {"05_fit": {"status": "ok", "duration": 90.0, "data": "synthetic:quick"},
            "06_table": {"status": "failed", "duration": None, "data": None}}
    kinds = {"05_fit": "embedded synthetic", "06_table": "not recorded"}
    entries = [("05_fit", True), ("06_table", True), ("07_none", False)]
    lines = _overview_lines(entries, info, kinds, {"duration_s": 120.0})
    assert lines[:4] == ["## Notebooks", "", "| notebook | status | wall time | data |", "|---|---|---:|---|"]
    assert lines[4] == "| 05_fit | ok | 1 min 30 s | embedded synthetic: synthetic:quick |"
    assert lines[5] == "| 06_table | failed | n/a | not recorded |" and lines[6] == "| 07_none | no results | n/a | |"
    assert lines[8] == "Total wall time of the notebooks: 1 min 30 s (whole reproduce run: 2 min 00 s)"
