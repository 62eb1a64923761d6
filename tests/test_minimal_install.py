"""A minimal install: without pyrender / PyOpenGL (rendering) and MediaPipe (detection) every module
of the library imports, and only asking for a render or a detection fails, with a message that says
what to install."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent('''
    import importlib, importlib.abc, json, pkgutil, sys

    BLOCKED = ("pyrender", "OpenGL", "mediapipe")

    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ImportError(f"No module named {name!r} (blocked by the minimal-install test)")
            return None

    sys.meta_path.insert(0, Block())
    import numpy as np
    import dexavatar

    report = {"imported": [], "failed": {}}
    for info in pkgutil.walk_packages(dexavatar.__path__, "dexavatar."):
        if info.name == "dexavatar.__main__":
            continue
        try:
            importlib.import_module(info.name)
            report["imported"].append(info.name)
        except Exception as exc:
            report["failed"][info.name] = f"{type(exc).__name__}: {exc}"
    report["loaded_blocked"] = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)

    from dexavatar import render
    from dexavatar.camera import front_camera
    report["rendering_available"] = render.rendering_available()
    try:
        render.render_mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), front_camera(32, 24))
        report["render"] = "no error"
    except render.RenderUnavailable as exc:
        report["render"] = str(exc)

    from dexavatar.video.detect import DetectorUnavailable, detect_holistic
    try:
        detect_holistic(np.zeros((1, 24, 32, 3), np.uint8), progress=False)
        report["detect"] = "no error"
    except DetectorUnavailable as exc:
        report["detect"] = str(exc)
    print(json.dumps(report))
''')


@pytest.fixture(scope="module")
def report():
    done = subprocess.run([sys.executable, "-c", SCRIPT], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_every_module_imports_without_the_optional_packages(report):
    assert not report["failed"], report["failed"]
    assert len(report["imported"]) > 80  # the whole library was walked
    assert report["loaded_blocked"] == []


def test_a_render_says_what_to_install(report):
    assert report["rendering_available"] is False
    assert "pyrender2" in report["render"] and "libosmesa6" in report["render"], report["render"]


def test_a_detection_says_what_to_install(report):
    assert "MediaPipe" in report["detect"] and "mediapipe" in report["detect"].lower(), report["detect"]
    assert "blocked by the minimal-install test" in report["detect"]  # the real cause is named too
