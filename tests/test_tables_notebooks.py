"""Notebooks 06-09 (the paper's tables) end to end through papermill on the tiny evaluation set.

One test per notebook and one for the report, on one results tree that the module shares, as
``dexavatar reproduce`` runs them: a module-scoped fixture runs each notebook once, 07 and 08
reuse the DexAvatar fits of 06 through ``results/fits``, and a test whose notebook needs one
that failed is skipped with that reason (the failed notebook's own test has the error).

The tree starts with DexAvatar's two priors as the kit ships them (``dexavatar/priors/shipped``,
trained at the ``fit`` budget); the other five (VPoser-like, SignBPoser u / f, SignHPoser u / f)
are missing and the notebooks train them with the tiny budget. Why: with one LBFGS iteration a
fit stays near its start, the prior's decoding of the regressor's pose, and a tiny-budget
prior decodes every pose near the rest pose (measured, DexAvatar on tiny priors: UBody(-F)
299 mm at the start, 304 mm after the fit; on the shipped ones 49 -> 44 mm). A row on a prior
that was trained can be held to the regressor's error; a row on a tiny prior only to the rest
pose's. The rows' bounds, with the values they were chosen from, are the constants below.
"""
from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pandas as pd
import pytest

from dexavatar.experiments import scan
from dexavatar.experiments.report import build_report, parse_interval, read_kit_table
from dexavatar.experiments.runner import run_notebook

pytestmark = pytest.mark.slow

FAST = {"eval_profile": "tiny", "lbfgs_iterations": 1, "prior_training": "tiny"}
SMALL = {**FAST, "eval_signs": 2, "eval_frames": 3}  # 2 signs (1 one-handed) x 3 frames
ROBUST = {**FAST, "robust_signs": 2, "robust_frames": 3, "levels": [0, 1]}  # the same 2 x 3 true poses, rendered

# two training seeds of the tiny-budget variants only (a seeded shipped prior would be a tiny one past seed 0)
SEEDS07 = {"prior_seeds": [0, 1], "seeded_methods": ["dexavatar_bp_u"]}
SEEDS08 = {"prior_seeds": [0, 1], "seeded_methods": ["dexavatar_hp_u"], "vposer_prior_seeds": [0, 1]}
BODY = ("FBody", "UBody", "UBody(-H)", "UBody(-F)")
HANDS = ("LHand", "RHand")
ALL = (*BODY, *HANDS, "MPVPE")

# Bounds (TR-V2V mm) on the tiny runs (SMALL / ROBUST, one LBFGS iteration), measured with
# OMP_NUM_THREADS=1 on the kit's 2-core machine. `init` / `rest` are the `baselines` fixture's
# rows (init-only: 38.4 UBody(-F), 10.1 / 10.0 hands; rest pose: 400.6, 90.5 / 80.1); the
# committed quick run (16 signs x 16 frames, full iterations) is in results/06_main_table etc.
INIT_BODY_BAND = (10.0, 80.0)  # init-only UBody(-F): 38.4 here, 50.5 on quick; below 10: the truth leaked in
INIT_HAND_BAND = (2.0, 25.0)  # init-only hands: 10.1 / 10.0 here, 12.0 / 11.7 on quick
# rows on the shipped (fit-budget) body prior, each body region over init-only's: DexAvatar 1.08-1.14,
# its no-biomech twin the same, HP_u / HP_f 1.18-1.32 (their tiny hand priors' hands count in UBody)
TRAINED_VS_INIT = 2.0
# hands of rows on both shipped priors: DexAvatar 19.1 / 18.5 (the shipped SignHPoser's decoding of the
# regressor's hands, init-only 10.1 / 10.0); 09 19.4-21.4; every tiny-prior row 31-87, the rest pose 90.5 / 80.1
TRAINED_HAND_MAX = 40.0
# rows on a tiny-budget prior (UBody(-F) and hands) over the rest pose's: 0.34-0.96 (SMPLify-X 0.94 UBody(-F),
# 0.96 LHand; EVA*-like 0.89; BP_u / BP_f 0.73 / 0.76; VPoser rows 0.89; 09 0.87-0.96). Such a row cannot
# be told from a broken fit by its value (it is hundreds of mm anyway); this catches one that moves far past
# having learned nothing (e.g. 5x its start), and the rest of the row's checks are on its structure
TINY_VS_REST = 1.25
# 09: every level-1 row over the same method's level-0 row, UBody(-F): DexAvatar 1.29-1.43, SMPLify-X
# 1.01-1.03, EVA*-like 1.00
LEVEL1_VS_LEVEL0 = 2.0
KP_ERROR_MAX_PX = 20.0  # MediaPipe keypoint error, levels 0-1: 7.5-9.1 px here; quick levels 0-1 6.6-8.5 px
HAND_RATE_MIN = 0.5  # hands found on the clean renders (level 0): 0.67 here (6 of 9), 0.71 on quick


def _metrics(root, name):
    return json.loads((root / name / "metrics.json").read_text())


def _bounded(table: dict, rows, regions, limit, why: str):
    """Every ``table[row][region]`` finite and in (0, limit]; ``limit``: mm, or per region a dict."""
    assert set(rows) <= set(table), (sorted(table), rows)
    for row in rows:
        for reg in regions:
            v, lim = table[row][reg], limit[reg] if isinstance(limit, dict) else limit
            assert v is not None and math.isfinite(v) and 0 < v <= lim, f"{row} {reg}: {v} mm, bound {lim:.1f} ({why})"


def _scaled(base: dict, factor: float) -> dict:
    return {k: factor * v for k, v in base.items()}


def _needs(record, name):
    if not record.ok:
        pytest.skip(f"notebook {name}, whose results this one reuses, failed (its test has the error)")


@pytest.fixture(scope="module")
def tree(tmp_path_factory, open_model_path):
    """The module's results tree, with the shipped DexAvatar priors in ``checkpoints/``."""
    from dexavatar import paths
    from dexavatar.priors.ready import SHIPPED_PRIORS, shipped_checkpoint

    root = tmp_path_factory.mktemp("results")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEXAVATAR_RESULTS", str(root))
        for name in SHIPPED_PRIORS:
            src = shipped_checkpoint(name)
            assert src is not None, f"the kit ships no checkpoint of {name} (dexavatar/priors/shipped)"
            dst = paths.checkpoint_path(name)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    return root


def _run(tree, name, overrides):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEXAVATAR_RESULTS", str(tree))  # checkpoints, fits and detections go to the tree too
        return run_notebook(name, results_root=tree, progress=False, overrides=overrides)


@pytest.fixture(scope="module")
def baselines(tree):
    """TR-V2V per region (mm) on the tiny set the notebooks score (2 signs x 3 frames): ``init``,
    the regressors' output (what init-only scores), and ``rest``, the true shape and orientation
    with every joint at rest (zero body and hand poses): a fit that learned nothing."""
    from dexavatar.body_model import load_body_model
    from dexavatar.experiments.fitting_runs import evaluate_results
    from dexavatar.experiments.tables import evaluation_source
    from dexavatar.fitting.fit import FitResult, fit_signs

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEXAVATAR_RESULTS", str(tree))
        model = load_body_model()
        src = evaluation_source(model, "", "tiny", num_signs=SMALL["eval_signs"], frames_per_sign=SMALL["eval_frames"])
        rest = [FitResult(o.name, "rest", {k: np.zeros_like(v) if k.endswith("_pose") else v for k, v in o.gt.items()})
                for o in src.observations]
        init = fit_signs(src.observations, "init_only", model, progress=False)
        out = {}
        for name, fits in (("rest", rest), ("init", init)):
            row = evaluate_results(fits, src, model).table.iloc[0]
            out[name] = {r: float(row[r]) for r in ALL}
        return out


@pytest.fixture(scope="module")
def nb06(tree):
    return _run(tree, "06_main_table", SMALL)


@pytest.fixture(scope="module")
def nb07(tree, nb06):
    _needs(nb06, "06_main_table")
    return _run(tree, "07_ablation_body_prior", {**SMALL, **SEEDS07})


@pytest.fixture(scope="module")
def nb08(tree, nb06):
    _needs(nb06, "06_main_table")
    return _run(tree, "08_ablation_hand_prior", {**SMALL, **SEEDS08})


@pytest.fixture(scope="module")
def nb09(tree):
    return _run(tree, "09_robustness", ROBUST)


def test_06_main_table(tree, nb06, baselines):
    assert nb06.ok, nb06.error
    m = _metrics(tree, "06_main_table")
    assert "embedded synthetic" in m["data"] and m["size"]["signs"] == 2 and m["size"]["frames"] == 6
    labels = ["init-only", "SMPLify-X", "EVA*-like", "DexAvatar"]
    assert m["methods"] == labels
    t, init, rest = m["table1"], baselines["init"], baselines["rest"]
    for r in ALL:  # init-only is the regressors' output, scored as the library scores it
        assert t["init-only"][r] == pytest.approx(init[r], abs=1e-3), r
    lo, hi = INIT_BODY_BAND
    assert lo < t["init-only"]["UBody(-F)"] < hi, t["init-only"]
    _bounded(t, ["init-only"], HANDS, INIT_HAND_BAND[1], "init-only hands")
    assert min(t["init-only"][h] for h in HANDS) > INIT_HAND_BAND[0], t["init-only"]
    # DexAvatar (the shipped priors): near the regressor; SMPLify-X / EVA*-like (tiny VPoser-like prior): the rest pose
    _bounded(t, ["DexAvatar"], BODY, _scaled(init, TRAINED_VS_INIT), "2x init-only")
    _bounded(t, ["DexAvatar"], HANDS, TRAINED_HAND_MAX, "trained hand prior")
    _bounded(t, ["SMPLify-X", "EVA*-like"], ("UBody(-F)", *HANDS), _scaled(rest, TINY_VS_REST),
             "1.25x the rest pose")
    _bounded(t, labels, ALL, math.inf, "finite")
    d = m["decision"]  # the one one-handed sign (E000_one_U, right): the kit's track rule decides it right
    assert d["one_handed_signs"] == 1 and d["released_rule"] is not None
    assert d["track_rule"]["accuracy"] == 1.0 and d["track_rule_labels"] == d["truth"] == {"E000_one_U": "right"}, d
    assert m["hand_decision_accuracy"] == 1.0 and m["hand_decision_wrong"] == [], m["hand_decision_wrong"]
    # the same one-handed sign once right- and once left-dominant: one row per (hand, rule)
    hands = pd.DataFrame(m["hand_decision_per_hand"])
    assert sorted(set(zip(hands["dominant"], hands["rule"]))) == [("left", "released"), ("left", "track"),
                                                                ("right", "released"), ("right", "track")]
    assert (hands["signs"] == 1).all()
    assert list(m["plausibility"]) == ["ground truth", *labels]
    out = tree / "06_main_table"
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


def test_07_ablation_body_prior(tree, nb07, baselines):
    assert nb07.ok, nb07.error
    m = _metrics(tree, "07_ablation_body_prior")
    t, dex = m["table2"], _metrics(tree, "06_main_table")["table1"]["DexAvatar"]
    trained = ["BP_f+bio", "DexAvatar, no biomech in fitting"]  # the shipped body prior; BP_u / BP_f: tiny ones
    _bounded(t, trained, BODY, _scaled(baselines["init"], TRAINED_VS_INIT), "2x init-only")
    _bounded(t, trained, HANDS, TRAINED_HAND_MAX, "trained hand prior")
    _bounded(t, ["BP_u", "BP_f"], ("UBody(-F)", *HANDS), _scaled(baselines["rest"], TINY_VS_REST),
             "1.25x the rest pose")
    _bounded(t, ["BP_u", "BP_f", *trained], ALL, math.inf, "finite")
    assert m["reused"]["BP_f+bio"] is True  # the same settings as DexAvatar, fitted by 06
    for r in ALL:
        assert t["BP_f+bio"][r] == pytest.approx(dex[r]), r
    # BP_u trained with two seeds: a per-sign row per seed, a spread row per region, a seeded interval
    tables = tree / "07_ablation_body_prior" / "tables"
    ps = pd.read_csv(tables / "table2_per_sign.csv")
    assert sorted(set(ps[ps["method"] == "BP_u"]["seed"])) == [0, 1]
    assert set(ps[ps["method"] == "BP_f"]["seed"]) == {0}
    assert t["BP_u"]["seeds"] == 2 and m["table2_intervals"]["seeds"]["BP_u"] == 2
    spread = pd.read_csv(tables / "table2_seed_spread.csv")
    assert set(spread["method"]) == {"BP_u"} and (spread["range"] >= 0).all()
    assert m["reused"]["BP_u@seed1"] is False
    plaus = pd.read_csv(tables / "table2_plausibility.csv")
    assert list(plaus["method"]) == ["ground truth", "BP_u", "BP_f", "BP_f+bio", "DexAvatar, no biomech in fitting"]
    assert (tree / "07_ablation_body_prior" / "figures" / "table2_seed_spread.png").exists()


def test_08_ablation_hand_prior(tree, nb08, baselines):
    assert nb08.ok, nb08.error
    m = _metrics(tree, "08_ablation_hand_prior")
    t, s3, dex = m["table3"], m["tableS3"], _metrics(tree, "06_main_table")["table1"]["DexAvatar"]
    init, rest = baselines["init"], _scaled(baselines["rest"], TINY_VS_REST)
    # table 3: all on the shipped body prior; HP_f+bio on the shipped hand prior too, HP_u / HP_f on tiny ones
    _bounded(t, ["HP_u", "HP_f", "HP_f+bio"], BODY, _scaled(init, TRAINED_VS_INIT), "2x init-only")
    _bounded(t, ["HP_f+bio"], HANDS, TRAINED_HAND_MAX, "trained hand prior")
    _bounded(t, ["HP_u", "HP_f"], HANDS, rest, "1.25x the rest pose")
    vposer = ["HP_u (VPoser)", "HP_f (VPoser)", "HP_f+bio (VPoser)"]  # the tiny VPoser-like body prior
    _bounded(s3, vposer, ("UBody(-F)", *HANDS), rest, "1.25x the rest pose")
    _bounded(t, list(t), ALL, math.inf, "finite")
    _bounded(s3, vposer, ALL, math.inf, "finite")
    assert m["reused"]["HP_f+bio"] is True
    for r in ALL:
        assert t["HP_f+bio"][r] == pytest.approx(dex[r]), r
    s3csv = (tree / "08_ablation_hand_prior" / "tables" / "tableS3.csv").read_text()
    assert "HP_f+bio,kit (embedded synthetic data)" in s3csv  # kit rows named as the paper's
    for name in ("table3", "tableS3"):
        ps = pd.read_csv(tree / "08_ablation_hand_prior" / "tables" / f"{name}_per_sign.csv")
        assert set(ps["method"]) == {"HP_u", "HP_f", "HP_f+bio"}, name  # paired by row name across the two tables
        assert set(m[f"{name}_intervals"]["rows"]) == set(m[name])


def test_09_robustness(tree, nb09, baselines):
    assert nb09.ok, nb09.error
    m = _metrics(tree, "09_robustness")
    assert m["signs"] == 2 and m["frames_per_sign"] == [3, 3] and m["corruption_source"] == "image"
    rows = m["robustness"]
    assert len(rows) == 3 * 2 * 3  # kinds x levels x methods
    assert {(r["kind"], r["level"]) for r in rows} == {(k, lv) for k in ("blur", "occlusion", "noise") for lv in (0, 1)}
    for r in rows:
        assert r["UBody(-F)"] is not None and math.isfinite(r["UBody(-F)"]), r
        assert r["lo"] <= r["UBody(-F)"] <= r["hi"] and r["lo"] == r["UBody(-F) lo"], r  # bootstrap over the 2 signs
    level0 = {(r["method"], r["UBody(-F)"]) for r in rows if r["level"] == 0}
    assert len(level0) == 3  # level 0 is the same set (the clean renders) for every kind
    # the robust set has the same true poses as 06's tiny set, so the same baselines hold
    by = {(r["kind"], r["level"], r["method"]): r for r in rows}
    init, rest = _scaled(baselines["init"], TRAINED_VS_INIT), _scaled(baselines["rest"], TINY_VS_REST)
    for (kind, level, method), r in by.items():
        key = f"{method} {kind} {level}"
        if method == "DexAvatar":  # shipped priors; on MediaPipe keypoints of the renders
            if level == 0:
                _bounded({key: r}, [key], BODY, init, "2x init-only")
            _bounded({key: r}, [key], HANDS, TRAINED_HAND_MAX, "trained hand prior")
        else:  # SMPLify-X, EVA*-like: tiny VPoser-like prior
            _bounded({key: r}, [key], ("UBody(-F)", *HANDS), rest, "1.25x the rest pose")
        if level == 1:
            start = by[(kind, 0, method)]["UBody(-F)"]
            assert r["UBody(-F)"] <= LEVEL1_VS_LEVEL0 * start, (key, r["UBody(-F)"], start)
    for kind in ("blur", "occlusion", "noise"):  # the detection quality of every level, recorded
        det = m["detection"][kind]
        for lv in ("0", "1"):
            d = det[lv]
            for key in ("kp_error_px", "kp_error_common_px"):
                assert 0 < d[key] < KP_ERROR_MAX_PX, (kind, lv, key, d)
            n = {s: d[f"n_{s}_frames"] for s in ("left", "right")}
            assert n == {"left": 3, "right": 6}, (kind, lv, n)  # frames with the hand in the image (the truth's)
            for s in ("left", "right"):  # a share of those frames
                assert d[f"{s}_rate"] * n[s] == pytest.approx(round(d[f"{s}_rate"] * n[s])), (kind, lv, s, d)
            pooled = (d["left_rate"] * n["left"] + d["right_rate"] * n["right"]) / (n["left"] + n["right"])
            assert d["hand_rate"] == pytest.approx(pooled), (kind, lv, d)
            assert 0 < d["n_points"] <= 6 * (17 + 2 * 21), (kind, lv, d)  # body points 0-16 and two hands, 6 frames
        assert det["0"]["hand_rate"] >= HAND_RATE_MIN, (kind, det["0"])
        # level 0 is the same detection for every kind; only the points common to a kind's levels differ
        same = {k: v for k, v in det["0"].items() if k != "kp_error_common_px"}
        assert same == {k: v for k, v in m["detection"]["blur"]["0"].items() if k != "kp_error_common_px"}
        mono = m["monotone"][kind]  # the verdicts, from the numbers above (two levels)
        assert mono["levels"] == [0, 1]
        for flag, key in (("kp_error_rises", "kp_error_common_px"), ("kp_error_detected_rises", "kp_error_px")):
            assert mono[flag] is (det["1"][key] > det["0"][key]), (kind, flag, mono)
        for s in ("left", "right", "hand"):
            assert mono[f"{s}_rate_falls"] is (det["1"][f"{s}_rate"] < det["0"][f"{s}_rate"]), (kind, s, mono)
        assert mono["all"] is (mono["kp_error_rises"] and mono["left_rate_falls"] and mono["right_rate_falls"]), mono
    assert m["detect_s_per_frame"] is not None and 0 < m["detect_s_per_frame"] < 5  # MediaPipe ran (fresh tree)
    out = tree / "09_robustness"
    for fig in ("robustness", "detection_quality", "panel_blur", "panel_occlusion", "panel_noise", "fits_blur"):
        assert (out / "figures" / f"{fig}.png").exists(), fig
    assert (out / "tables" / "detection_quality.csv").exists()
    assert any((tree / "detections" / "robustness").glob("noise1_*.npz"))  # the detections are cached


def test_report(tree, nb06, nb07, nb08, nb09):
    for rec, name in ((nb06, "06_main_table"), (nb07, "07_ablation_body_prior"), (nb08, "08_ablation_hand_prior"),
                      (nb09, "09_robustness")):
        _needs(rec, name)
    text = build_report(tree, profile="tiny").read_text()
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
