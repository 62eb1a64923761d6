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
