"""The README's Python quick-start runs as written, on tiny settings.

The test takes the README's first ``python`` code block and executes it in a temporary folder
with a results folder of its own (so the shipped priors are the ones found), the quick
evaluation set shrunk to the tiny profile's and a few LBFGS iterations a stage: the same calls
a user makes, minutes shorter.
"""
from __future__ import annotations

import importlib
import importlib.util
import re

import pytest

from dexavatar import paths
from dexavatar.render import rendering_available

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not rendering_available(), reason="off-screen rendering (OSMesa) unavailable"),
    pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None, reason="mediapipe not installed"),
]

README = paths.REPO_ROOT / "README.md"
FAST = {"lbfgs": {"iterations": 3}}


def readme_python() -> str:
    """The first ```python block of the README."""
    blocks = re.findall(r"^```python\n(.*?)^```", README.read_text(encoding="utf-8"), flags=re.S | re.M)
    assert blocks, "README.md should have a ```python quick-start block"
    return blocks[0]


def test_readme_has_a_short_quick_start():
    code = readme_python()
    lines = [line for line in code.splitlines() if line.strip()]
    assert len(lines) <= 16, f"the quick-start has {len(lines)} lines"
    for step in ("load_body_model(", "fit_signs(", "fit_video(", "evaluate_results("):
        assert step in code, f"the quick-start should show {step}"


def test_readme_quick_start_runs(tmp_path, monkeypatch, open_model_path):
    from dexavatar import config
    from dexavatar.fitting import methods
    fv = importlib.import_module("dexavatar.video.fit_video")  # the module (the package exports the function)

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "results"))
    monkeypatch.setitem(config.PROFILES["quick"], "eval_set", config.PROFILES["tiny"]["eval_set"])
    real_load = methods.load_method

    def fast_load(name_or_path, **overrides):
        return real_load(name_or_path, **config.merge_params(FAST, overrides))

    monkeypatch.setattr(methods, "load_method", fast_load)
    monkeypatch.setattr(fv, "load_method", fast_load)
    monkeypatch.setitem(fv.VIDEO_SCHEDULE_DEFAULT, "iterations", FAST["lbfgs"]["iterations"])

    ns: dict = {}
    exec(compile(readme_python(), str(README), "exec"), ns)

    assert len(ns["fits"]) == 2
    assert ns["video"].num_frames > 0 and (tmp_path / "demo_fit" / "report.json").is_file()
    assert set(ns["video"].report["reprojection_px"]) == {"all", "body", "hands"}
