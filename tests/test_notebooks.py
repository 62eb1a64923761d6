"""Notebooks run end to end through papermill with tiny parameters; their metrics are checked."""
from __future__ import annotations

import json

import pandas as pd
import pytest

from dexavatar.experiments.runner import run_notebook
from dexavatar.render import rendering_available

pytestmark = pytest.mark.slow

# A tiny-budget hand prior's reconstruction error over the mean pose's (the TRAIN split's rotation mean
# per joint predicting every DEV / TEST pose, :func:`_mean_pose_errors`), measured with OMP_NUM_THREADS=1:
# 03 (f+bio, latent 8) MPJPE 7.9 / 7.7 mm vs 12.4 / 13.0 (0.64 / 0.59), MPVPE 11.6 / 11.1 vs 18.6 / 20.1
# (0.62 / 0.55); 04 (u and f, latent 6) MPJPE 7.7 / 7.7 vs 12.4 (0.62). An untrained prior: 16.3 (1.31).
PRIOR_VS_MEAN_POSE = 0.8
# share of samples out of the joint limits: 03 0.142, 04 0.063 / 0.063; an untrained prior 0.998 / 1.0
PRIOR_VIOLATION_MAX = 0.3


def _mean_pose_errors(kind: str, variant: str, corpus_profile: str, training: str) -> dict:
    """``<split>_mpjpe_mm`` / ``<split>_mpvpe_mm`` (DEV, TEST) of predicting every pose by the TRAIN
    split's mean pose, on the data notebook 03 builds for the prior (a prior that learned only the mean)."""
    from dexavatar.body_model import load_body_model
    from dexavatar.config import profile_entry
    from dexavatar.priors import prior_dataset, skin_targets
    from dexavatar.priors.evaluation import mean_pose

    model = load_body_model()
    data = prior_dataset(kind, variant, model, profile=corpus_profile, **profile_entry(training, "prior_data"))
    mean = mean_pose(data["train"])
    out = {}
    for split in ("dev", "test"):
        truth = skin_targets(data[split], kind, model)
        pred = skin_targets(mean.expand(len(data[split]), -1, -1), kind, model)
        for key, what in (("mpjpe_mm", "joints"), ("mpvpe_mm", "vertices")):
            out[f"{split}_{key}"] = 1000.0 * float((pred[what] - truth[what]).norm(dim=-1).mean())
    return out


@pytest.mark.skipif(not rendering_available(), reason="needs OSMesa (apt-get install -y libosmesa6)")
def test_00_body_model(tmp_path, open_model_path):
    record = run_notebook("00_body_model", results_root=tmp_path, progress=False,
                          overrides={"turntable_views": 2, "poses": ["t_pose", "fist"],
                                     "hand_poses": ["fist"], "shape_betas": [[0.0], [1.5]]})
    assert record.ok, record.error
    out = tmp_path / "00_body_model"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["model_kind"] == "open"
    assert metrics["joints"] == 55 and metrics["vertices"] > 10000
    regions = metrics["region_vertices"]
    assert regions["FBody"] == metrics["vertices"]
    assert regions["UBody(-H)"] < regions["UBody(-F)"] < regions["UBody"] < regions["FBody"]
    assert 1.4 < metrics["stature_m"] < 2.0
    for name in ("regions", "joint_map_coco_wholebody", "joint_map_openpose", "poses", "hands", "shapes"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 5000, name
    assert (out / "figures" / "turntable.gif").exists()
    assert (out / "00_body_model.html").exists() and (out / "provenance.json").exists()


def test_01_body_filtering(tmp_path, open_model_path):
    record = run_notebook("01_body_filtering", results_root=tmp_path, progress=False,
                          overrides={"corpus_profile": "tiny", "n_render": 1})
    assert record.ok, record.error
    out = tmp_path / "01_body_filtering"
    m = json.loads((out / "metrics.json").read_text())
    assert m["labelled"] and "embedded synthetic" in m["data"]
    assert m["frames"] > 100 and 0 < m["kept"] < m["frames"]
    # the filter catches the injected corruptions far better than chance
    assert m["filter_recall"] > 0.7 and m["filter_precision"] > 0.6
    assert set(m["recall_per_kind"]) <= {"over_elevated", "behind_torso", "outstretched", "over_twisted", "jitter"}
    assert (out / "filtered_corpus" / "manifest.json").exists()
    assert json.loads((out / "filtered_corpus" / "manifest.json").read_text())["frames"] == m["kept"]
    for name in ("angle_histograms", "rejections_per_rule", "examples"):
        assert (out / "figures" / f"{name}.png").exists()


def test_02_hand_rectification(tmp_path, open_model_path):
    record = run_notebook("02_hand_rectification", results_root=tmp_path, progress=False,
                          overrides={"corpus_profile": "tiny", "n_render": 1})
    assert record.ok, record.error
    out = tmp_path / "02_hand_rectification"
    m = json.loads((out / "metrics.json").read_text())
    assert m["violating_joint_frames_before"] > 0
    assert m["violating_joint_frames_after"] == 0 and m["max_excess_after_deg"] < 1e-3
    assert m["to_clean_rectified_deg_on_artefacts"] < m["to_clean_raw_deg_on_artefacts"]
    assert m["fingertip_to_clean_rectified_mm"] < m["fingertip_to_clean_raw_mm"]
    assert (out / "rectified_corpus" / "manifest.json").exists()
    for name in ("right_hand_violations", "right_hand_angle_histograms", "distance_to_clean", "hands_before_after"):
        assert (out / "figures" / f"{name}.png").exists()


def test_03_train_prior(tmp_path, open_model_path, monkeypatch):
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))  # checkpoints go to tmp too
    record = run_notebook("03_train_prior", results_root=tmp_path, progress=False,
                          overrides={"kind": "hand", "variant": "f+bio", "latent_dim": 8, "corpus_profile": "tiny",
                                     "training": "tiny", "n_render": 1})
    assert record.ok, record.error
    m = json.loads((tmp_path / "03_train_prior" / "metrics.json").read_text())
    assert m["prior"] == "signhposer_f+bio_z8_b1.5"
    assert (tmp_path / "checkpoints" / "signhposer_f+bio_z8_b1.5.pt").exists()
    mean = _mean_pose_errors("hand", "f+bio", "tiny", "tiny")
    for key in ("dev_mpjpe_mm", "dev_mpvpe_mm", "test_mpjpe_mm", "test_mpvpe_mm"):  # better than the mean pose
        assert 0 < m[key] < PRIOR_VS_MEAN_POSE * mean[key], (key, m[key], mean[key])
    assert m["samples"] == 1000 and 0 <= m["sample_violation_rate"] < PRIOR_VIOLATION_MAX, m["sample_violation_rate"]
    assert (tmp_path / "03_train_prior" / "figures" / "loss_curves.png").exists()


SWEEP = {"kinds": ["hand"], "latents_hand": [6], "variants": ["u", "f"], "corpus_profile": "tiny", "training": "tiny"}


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory, open_model_path):
    """Notebook 04 run once into a results tree of the module's (10 explores its checkpoints):
    ``(root, record)``."""
    root = tmp_path_factory.mktemp("results")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEXAVATAR_RESULTS", str(root))  # the checkpoints go to the tree too
        return root, run_notebook("04_prior_sweeps", results_root=root, progress=False, overrides=SWEEP)


def test_04_prior_sweeps(sweep_run):
    root, record = sweep_run
    assert record.ok, record.error
    out = root / "04_prior_sweeps"
    table = (out / "tables" / "table_S2.csv").read_text().splitlines()
    assert len(table) == 3 and "DEV MPJPE" in table[0]  # header + u + f
    assert json.loads((out / "metrics.json").read_text())["failed"] == 0
    assert (root / "checkpoints" / "sweeps" / "signhposer_f_z6.pt").exists()
    rows = pd.read_csv(out / "tables" / "table_S2.csv")
    assert list(rows["variant"]) == ["u", "f"] and set(rows["latent"]) == {6}, rows
    for _, row in rows.iterrows():  # each prior better than the mean pose of its data, few impossible samples
        mean = _mean_pose_errors("hand", row["variant"], "tiny", "tiny")
        for col, key in (("DEV MPJPE", "dev_mpjpe_mm"), ("DEV MPVPE", "dev_mpvpe_mm"), ("TEST MPJPE", "test_mpjpe_mm"),
                         ("TEST MPVPE", "test_mpvpe_mm")):
            assert 0 < row[col] < PRIOR_VS_MEAN_POSE * mean[key], (row["variant"], col, row[col], mean[key])
        assert 0 <= row["samples out of bounds"] < PRIOR_VIOLATION_MAX, row


def test_10_explore_priors(sweep_run, monkeypatch):
    root, record = sweep_run
    if not record.ok:
        pytest.skip("notebook 04_prior_sweeps, whose hand prior 10 explores, failed "
                    "(test_04_prior_sweeps has the error)")
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(root))
    record = run_notebook("10_explore_priors", results_root=root, progress=False,
                          overrides={"hand_variant": "f", "hand_latent": 6, "body_latent": 5, "n_samples": 2,
                                     "traverse_dims": [0], "prior_budget": ""})  # any checkpoint: 04's sweeps too
    assert record.ok, record.error
    m = json.loads((root / "10_explore_priors" / "metrics.json").read_text())
    assert m["hand_prior"]["trained_here"] is False and m["body_prior"]["trained_here"] is True
    assert m["hand_prior"]["name"] == "signhposer_f_z6" and m["body_prior"]["name"] == "signbposer_f_z5", m
    assert m["hand_prior"]["checkpoint"] == str(root / "checkpoints" / "sweeps" / "signhposer_f_z6.pt"), m  # 04's
    assert (root / "10_explore_priors" / "figures" / "handshape_interpolation.png").exists()


# 05 on the tiny set's one-handed sign 2 (4 frames; TR-V2V mm, measured with OMP_NUM_THREADS=1)
INIT_BAND = (10.0, 100.0)  # init-only UBody(-F): 53.3 (sign 0: 64.3; the tiny 2 x 3 set of 06: 38.4)
# the prior-free 5-iteration fit over init-only: UBody(-F) 29.5 / 53.3 (0.55), RHand 4.1 / 13.9 (0.29);
# on the stage trace's 3 signs UBody(-F) 36.2 / 54.2 (0.67)
QUICKFIT_VS_INIT = 1.0


def test_05_fit_sign(tmp_path, open_model_path, monkeypatch):
    """Two prior-free presets on the tiny synthetic set (the default presets need trained priors)."""
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))
    preset = tmp_path / "quickfit.yaml"
    preset.write_text("base: dexavatar\nlabel: quickfit\nbody_prior: ''\nhand_prior: ''\nlatent_init: encode\n"
                      "lbfgs: {iterations: 5}\n")
    record = run_notebook("05_fit_sign", results_root=tmp_path, progress=False,
                          overrides={"eval_profile": "tiny", "sign": 2, "methods": ["init_only", str(preset)],
                                     "trace_methods": ["init_only", str(preset)], "turntable_views": 2})
    assert record.ok, record.error
    out = tmp_path / "05_fit_sign"
    m = json.loads((out / "metrics.json").read_text())
    assert m["sign"] == {"name": "E002_one_D", "one_handed": True, "dominant": "right"}  # tiny's one-handed sign
    assert set(m["methods"]) == {"init-only", "quickfit"}
    init, fit = m["methods"]["init-only"], m["methods"]["quickfit"]
    assert INIT_BAND[0] < init["UBody(-F)"] < INIT_BAND[1], init
    assert fit["UBody(-F)"] < QUICKFIT_VS_INIT * init["UBody(-F)"], (fit, init)
    assert 0 < fit["RHand"] < QUICKFIT_VS_INIT * init["RHand"], (fit, init)
    assert fit["LHand"] is None and init["LHand"] is None  # a one-handed sign: only the dominant hand is scored
    # the Hand Decision Maker (quickfit: the track rule) names the dominant hand; init-only decides nothing
    assert m["decision"]["quickfit"]["one_handed"] is True, m["decision"]
    assert m["decision"]["quickfit"]["used"] == "right", m["decision"]
    assert m["decision"]["init-only"]["used"] is None, m["decision"]
    for name in ("overlays", "loss_curves", "per_frame_error"):
        assert (out / "figures" / f"{name}.png").exists(), name
    executed = json.loads((out / "05_fit_sign.ipynb").read_text(encoding="utf-8"))  # the frame slider ran (widget output)
    viewer = next(c for c in executed["cells"] if "widgets.fit_viewer(" in "".join(c["source"]))
    assert any("application/vnd.jupyter.widget-view+json" in o.get("data", {}) for o in viewer["outputs"])
    assert (out / "tables" / "fit_summary.csv").exists()
    # the stage trace: the start, each of the preset's three stages, and init-only's single row
    trace = {(r["method"], r["stage"]): r for r in m["stage_trace"]}
    assert [s for (meth, s) in trace if meth == "quickfit"] == ["start", "stage 1", "stage 2", "stage 3"]
    assert ("init-only", "final") in trace
    start, end = trace[("quickfit", "start")], trace[("quickfit", "stage 3")]
    assert end["UBody(-F)"] < start["UBody(-F)"] + 5.0  # a 5-iteration fit from the regressor's pose: no blow-up
    assert end["UBody(-F)"] < QUICKFIT_VS_INIT * trace[("init-only", "final")]["UBody(-F)"], (end, trace)
    # the orientation is not free (the preset's free: body, hands): it stays the regressor's, exact on this set
    assert end["orient_median_deg"] < 1.0 and end["orient_within_30"] == 1.0, end
    assert (out / "figures" / "stage_trace.png").exists()
