"""Notebooks 06-09 (the paper's tables) end to end through papermill on the tiny evaluation set.

One test runs all four in order on one results tree, as ``dexavatar reproduce`` does: priors
missing in the fresh tree are trained once with the tiny budget, and fits are shared between
the notebooks through ``results/fits`` (DexAvatar of 06 is reused by 07 and 08)."""
from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from dexavatar.experiments import scan
from dexavatar.experiments.report import build_report, parse_interval, read_kit_table
from dexavatar.experiments.runner import run_notebook

pytestmark = pytest.mark.slow

FAST = {"eval_profile": "tiny", "lbfgs_iterations": 1, "prior_training": "tiny"}
SMALL = {**FAST, "eval_signs": 2, "eval_frames": 3}  # 2 signs (1 one-handed) x 3 frames


def _finite_rows(table: dict, methods, regions):
    assert set(methods) <= set(table), (sorted(table), methods)
    for m in methods:
        for r in regions:
            v = table[m][r]
            assert v is not None and math.isfinite(v) and 0 < v < 1000, (m, r, v)


def _metrics(root, name):
    return json.loads((root / name / "metrics.json").read_text())


def test_tables_notebooks_06_to_09(tmp_path, open_model_path, monkeypatch):
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))  # checkpoints and fits go to tmp too

    rec = run_notebook("06_main_table", results_root=tmp_path, progress=False, overrides=SMALL)
    assert rec.ok, rec.error
    m = _metrics(tmp_path, "06_main_table")
    assert "embedded synthetic" in m["data"] and m["size"]["signs"] == 2 and m["size"]["frames"] == 6
    labels = ["init-only", "SMPLify-X", "EVA*-like", "DexAvatar"]
    assert m["methods"] == labels
    _finite_rows(m["table1"], labels, ["FBody", "UBody", "UBody(-H)", "UBody(-F)", "LHand", "RHand", "MPVPE"])
    assert m["decision"]["one_handed_signs"] == 1 and m["decision"]["released_rule"] is not None
    out = tmp_path / "06_main_table"
    csv = (out / "tables" / "table1.csv").read_text().splitlines()
    assert csv[0].startswith("method,source,UBody(-F)") and len(csv) == 1 + 9 + 4  # 9 paper rows + 4 kit rows
    assert sum(",paper," in line for line in csv) == 9
    assert (out / "tables" / "table1.md").exists() and (out / "tables" / "table1_kit_all_regions.csv").exists()
    kit = read_kit_table(out / "tables" / "table1.csv")
    raw = pd.read_csv(out / "tables" / "table1.csv")
    for cell in raw.loc[raw["source"] != "paper", "UBody(-F)"]:  # the kit rows: mean [lo, hi]
        mean, lo, hi = parse_interval(cell)
        assert lo <= mean <= hi, cell
    ci = m["table1_intervals"]["rows"]
    for label in labels:
        assert kit.loc[label, "UBody(-F)"] == pytest.approx(ci[label]["UBody(-F)"]["mean"], abs=0.006)
        assert ci[label]["UBody(-F)"]["lo"] <= ci[label]["UBody(-F)"]["hi"]
    per_sign = pd.read_csv(out / "tables" / "table1_per_sign.csv")
    assert len(per_sign) == 4 * 2 and set(per_sign["method"]) == set(labels)
    for fig in ("table1_bars", "overlays"):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 2000, fig

    rec = run_notebook("07_ablation_body_prior", results_root=tmp_path, progress=False, overrides=SMALL)
    assert rec.ok, rec.error
    m = _metrics(tmp_path, "07_ablation_body_prior")
    rows = ["BP_u", "BP_f", "BP_f+bio", "DexAvatar, no biomech in fitting"]
    _finite_rows(m["table2"], rows, ["FBody", "UBody", "UBody(-H)", "UBody(-F)"])
    assert m["reused"]["BP_f+bio"] is True  # the same settings as DexAvatar, fitted by 06
    assert m["table2"]["BP_f+bio"]["UBody(-F)"] == pytest.approx(_metrics(tmp_path, "06_main_table")["table1"]["DexAvatar"]["UBody(-F)"])

    rec = run_notebook("08_ablation_hand_prior", results_root=tmp_path, progress=False, overrides=SMALL)
    assert rec.ok, rec.error
    m = _metrics(tmp_path, "08_ablation_hand_prior")
    _finite_rows(m["table3"], ["HP_u", "HP_f", "HP_f+bio"], ["UBody(-F)", "LHand", "RHand"])
    _finite_rows(m["tableS3"], ["HP_u (VPoser)", "HP_f (VPoser)", "HP_f+bio (VPoser)"], ["UBody(-F)", "LHand", "RHand"])
    assert m["reused"]["HP_f+bio"] is True
    s3 = (tmp_path / "08_ablation_hand_prior" / "tables" / "tableS3.csv").read_text()
    assert "HP_f+bio,kit (embedded synthetic data)" in s3  # kit rows named as the paper's
    for t in ("table3", "tableS3"):
        ps = pd.read_csv(tmp_path / "08_ablation_hand_prior" / "tables" / f"{t}_per_sign.csv")
        assert set(ps["method"]) == {"HP_u", "HP_f", "HP_f+bio"}, t  # paired by row name across the two tables
        assert set(m[f"{t}_intervals"]["rows"]) == set(m[t])

    rec = run_notebook("09_robustness", results_root=tmp_path, progress=False,
                       overrides={**FAST, "robust_signs": 2, "robust_frames": 3, "levels": [0, 1]})
    assert rec.ok, rec.error
    m = _metrics(tmp_path, "09_robustness")
    assert m["signs"] == 2 and m["frames_per_sign"] == [3, 3] and m["corruption_source"] == "image"
    rows = m["robustness"]
    assert len(rows) == 3 * 2 * 3  # kinds x levels x methods
    assert {(r["kind"], r["level"]) for r in rows} == {(k, lv) for k in ("blur", "occlusion", "noise") for lv in (0, 1)}
    for r in rows:
        assert r["UBody(-F)"] is not None and math.isfinite(r["UBody(-F)"]), r
        assert r["lo"] <= r["UBody(-F)"] <= r["hi"] and r["lo"] == r["UBody(-F) lo"], r  # bootstrap over the 2 signs
    level0 = {(r["method"], r["UBody(-F)"]) for r in rows if r["level"] == 0}
    assert len(level0) == 3  # level 0 is the same set (the clean renders) for every kind
    for kind in ("blur", "occlusion", "noise"):  # the detection quality of every level, recorded
        for lv in ("0", "1"):
            d = m["detection"][kind][lv]
            assert d["kp_error_px"] is not None and 0 < d["kp_error_px"] < 300, (kind, lv, d)
            assert 0 <= d["left_rate"] <= 1 and 0 <= d["right_rate"] <= 1 and d["n_points"] > 0
        # level 0 is the same detection for every kind; only the points common to a kind's levels differ
        same = {k: v for k, v in m["detection"][kind]["0"].items() if k != "kp_error_common_px"}
        assert same == {k: v for k, v in m["detection"]["blur"]["0"].items() if k != "kp_error_common_px"}
        common = [m["detection"][kind][lv]["kp_error_common_px"] for lv in ("0", "1")]
        assert common[0] <= m["detection"][kind]["0"]["kp_error_px"] * 3 and all(c > 0 for c in common), common
        assert isinstance(m["monotone"][kind]["all"], bool) and m["monotone"][kind]["levels"] == [0, 1]
    assert m["detect_s_per_frame"] is not None and 0 < m["detect_s_per_frame"] < 5  # MediaPipe ran (fresh tree)
    out = tmp_path / "09_robustness"
    for fig in ("robustness", "detection_quality", "panel_blur", "panel_occlusion", "panel_noise", "fits_blur"):
        assert (out / "figures" / f"{fig}.png").exists(), fig
    assert (out / "tables" / "detection_quality.csv").exists()
    assert any((tmp_path / "detections" / "robustness").glob("noise1_*.npz"))  # the detections are cached

    text = build_report(tmp_path, profile="tiny").read_text()
    for name in ("06_main_table", "07_ablation_body_prior", "08_ablation_hand_prior", "09_robustness"):
        assert f"## {name}" in text
    section = text[text.index("## Which of the paper's orderings hold here"):text.index("## 06_main_table")]
    claims = [l for l in section.splitlines() if l.startswith("- Table")]
    assert len(claims) == 4
    for line in claims:  # every claim decided from the paired intervals of the per-sign tables
        assert sum(w in line for w in ("**holds**", "**does not hold**", "**within noise**")) == 1, line
        assert "paired over 2 signs" in line and "means only" not in line, line
    assert "undecided" not in section and "2000 resamples" in section
    assert not scan.absolute_paths(text)
