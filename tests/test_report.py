"""results/REPORT.md from a hand-made results tree (nothing is fitted here)."""
from __future__ import annotations

import json

import pandas as pd
import pytest

from dexavatar.evaluation.paper import paper_table, side_by_side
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
    t1 = side_by_side(kit1, "table1", "kit (embedded synthetic data)").reset_index()
    kit2 = pd.DataFrame({"FBody": [40.0, 41.0, 42.0], "UBody": [30.0, 29.0, 28.0], "UBody(-H)": [20.0, 19.0, 18.0],
                         "UBody(-F)": [35.0, 34.0, 33.0]}, index=["BP_u", "BP_f", "BP_f+bio"])
    t2 = side_by_side(kit2, "table2", "kit (embedded synthetic data)").reset_index()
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
