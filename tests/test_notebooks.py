"""Notebooks run end to end through papermill with tiny parameters; their metrics are checked."""
from __future__ import annotations

import json

import pytest

from dexavatar.experiments.runner import run_notebook
from dexavatar.render import rendering_available

pytestmark = pytest.mark.slow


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
    for key in ("dev_mpjpe_mm", "dev_mpvpe_mm", "test_mpjpe_mm", "test_mpvpe_mm"):
        assert 0 < m[key] < 200, key
    assert 0.0 <= m["sample_violation_rate"] <= 1.0
    assert (tmp_path / "03_train_prior" / "figures" / "loss_curves.png").exists()


def test_04_prior_sweeps_and_10_explore(tmp_path, open_model_path, monkeypatch):
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))
    record = run_notebook("04_prior_sweeps", results_root=tmp_path, progress=False,
                          overrides={"kinds": ["hand"], "latents_hand": [6], "variants": ["u", "f"],
                                     "corpus_profile": "tiny", "training": "tiny"})
    assert record.ok, record.error
    out = tmp_path / "04_prior_sweeps"
    table = (out / "tables" / "table_S2.csv").read_text().splitlines()
    assert len(table) == 3 and "DEV MPJPE" in table[0]  # header + u + f
    assert json.loads((out / "metrics.json").read_text())["failed"] == 0
    assert (tmp_path / "checkpoints" / "sweeps" / "signhposer_f_z6.pt").exists()
    record = run_notebook("10_explore_priors", results_root=tmp_path, progress=False,
                          overrides={"hand_variant": "f", "hand_latent": 6, "body_latent": 5, "n_samples": 2,
                                     "traverse_dims": [0]})
    assert record.ok, record.error
    m = json.loads((tmp_path / "10_explore_priors" / "metrics.json").read_text())
    assert m["hand_prior"]["trained_here"] is False and m["body_prior"]["trained_here"] is True
    assert (tmp_path / "10_explore_priors" / "figures" / "handshape_interpolation.png").exists()


def test_05_fit_sign(tmp_path, open_model_path, monkeypatch):
    """Two prior-free presets on the tiny synthetic set (the default presets need trained priors)."""
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))
    preset = tmp_path / "quickfit.yaml"
    preset.write_text("base: dexavatar\nlabel: quickfit\nbody_prior: ''\nhand_prior: ''\nlatent_init: encode\n"
                      "lbfgs: {iterations: 5}\n")
    record = run_notebook("05_fit_sign", results_root=tmp_path, progress=False,
                          overrides={"eval_profile": "tiny", "methods": ["init_only", str(preset)],
                                     "trace_methods": ["init_only", str(preset)], "turntable_views": 2})
    assert record.ok, record.error
    out = tmp_path / "05_fit_sign"
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["methods"]) == {"init-only", "quickfit"}
    for row in m["methods"].values():
        assert 0 < row["UBody(-F)"] < 500
    assert m["decision"]["quickfit"]["one_handed"] in (True, False)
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
    assert 0 <= end["orient_median_deg"] < 30
    assert (out / "figures" / "stage_trace.png").exists()
