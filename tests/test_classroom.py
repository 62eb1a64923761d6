"""Classroom and reports (issue 14): results_dir of notebooks opened by hand, the widgets, the
tiny-prior warning, the HTML exports and the index page."""
from __future__ import annotations

import base64
import io
import json

import nbformat
import numpy as np
import pytest
import torch

from dexavatar import paths


def test_resolve_results_dir_sends_runs_by_hand_to_the_lab_folder(monkeypatch, tmp_path):
    """A notebook run by hand (its relative default ``results/NAME``) writes to ``results/lab/NAME``,
    which git ignores; only the runner's absolute path reaches the committed ``results/NAME``."""
    import subprocess

    monkeypatch.delenv("DEXAVATAR_RESULTS", raising=False)
    monkeypatch.chdir(tmp_path)  # as JupyterLab runs a notebook: cwd = notebooks/ (anywhere)
    lab = paths.REPO_ROOT / "results" / "lab"
    assert paths.lab_results_root() == lab
    assert paths.resolve_results_dir("results/00_body_model") == lab / "00_body_model"
    assert paths.resolve_results_dir("results/lab/00_body_model") == lab / "00_body_model"  # not lab/lab
    assert paths.resolve_results_dir("other/x") == paths.REPO_ROOT / "other" / "x"
    assert paths.resolve_results_dir(tmp_path / "abs") == tmp_path / "abs"  # what the runner injects
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "res"))
    assert paths.resolve_results_dir("results/10_explore_priors") == tmp_path / "res" / "lab" / "10_explore_priors"
    if (paths.REPO_ROOT / ".git").exists():
        for f in ("results/lab/05_fit_sign/figures/x.png", "results/lab/05_fit_sign/metrics.json"):
            ignored = subprocess.run(["git", "check-ignore", "-q", f], cwd=paths.REPO_ROOT)
            assert ignored.returncode == 0, f"{f} must be ignored by git (results/lab/)"


def test_classroom_profiles_are_the_notebook_defaults():
    """``--profile classroom`` runs what JupyterLab runs: the notebook's own defaults; quick (the
    reproduce run) trains its priors and traces 05 on the sign's own set."""
    from dexavatar.experiments.params import notebook_parameters
    from dexavatar.experiments.runner import prepare_params

    for name in ("00_body_model", "05_fit_sign", "10_explore_priors", "11_fit_your_video"):
        defaults = {k: v.default for k, v in notebook_parameters(paths.notebook_path(name)).items()}
        classroom = prepare_params(paths.notebook_path(name), paths.params_path(name), None, "classroom")
        assert {k: v for k, v in classroom.items() if v != defaults[k]} == {}, name
    for name in ("05_fit_sign", "10_explore_priors"):
        quick = prepare_params(paths.notebook_path(name), paths.params_path(name), None, "quick")
        assert quick["shipped_priors"] is False, name
    assert prepare_params(paths.notebook_path("05_fit_sign"), paths.params_path("05_fit_sign"), None,
                          "quick")["trace_profile"] == ""


def _code(name):
    nb = nbformat.read(paths.notebook_path(name), as_version=4)
    return [c.source for c in nb.cells if c.cell_type == "code"]


@pytest.mark.parametrize("name", ["00_body_model", "10_explore_priors", "05_fit_sign", "11_fit_your_video"])
def test_classroom_notebooks_resolve_results_dir_and_show_widgets(name):
    code = _code(name)
    assert code[1].startswith("from dexavatar.paths import resolve_results_dir")  # right after the parameters
    assert any("widgets." in c for c in code)
    if name in ("05_fit_sign", "11_fit_your_video"):  # the frame slider over the fit: one library call
        calls = [c for c in code if "widgets.fit_viewer(" in c]
        assert len(calls) == 1 and calls[0].count("\n") == 0, calls
    nb = json.loads(paths.notebook_path(name).read_text(encoding="utf-8"))
    assert nb["metadata"]["kernelspec"] == {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}
    assert all(not c.get("outputs") for c in nb["cells"] if c["cell_type"] == "code")


def _decoded(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


@pytest.fixture(scope="module")
def rendering():
    from dexavatar import render

    if not render.rendering_available():
        pytest.skip("off-screen rendering (OSMesa) is not available")


def test_body_panel_rerenders_on_slider(body_model, rendering):
    from dexavatar import widgets

    panel = widgets.body_panel(body_model, "arms_down", joints=("right_shoulder", "left_elbow"), n_betas=2)
    joint, x, y, z, b0, b1 = panel.sliders
    before = panel.view.value
    z.value = 80.0  # raise the right arm
    raised = panel.view.value
    assert np.abs(_decoded(raised) - _decoded(before)).mean() > 1.0
    joint.value = "left_elbow"  # the sliders show the other joint's own angles
    assert (x.value, y.value, z.value) == (0.0, 0.0, 0.0)
    joint.value = "right_shoulder"
    assert z.value == 80.0 and panel.view.value == raised  # kept, and no change
    b0.value = 3.0
    assert panel.view.value != raised


class _LinearPrior(torch.nn.Module):
    """A stand-in prior: z -> pose is linear, so each latent coordinate moves the pose."""

    def __init__(self, joints: int, latent: int = 4):
        super().__init__()
        self.latent_dim, self.joints = latent, joints
        g = torch.Generator().manual_seed(0)
        self.w = torch.randn(latent, joints * 3, generator=g) * 0.4

    def decode(self, z):
        return {"pose": (z @ self.w).reshape(len(z), self.joints, 3)}

    def encode(self, pose):
        class _Q:
            mean = torch.linalg.lstsq(self.w.T, pose.reshape(len(pose), -1).T).solution.T
        return _Q()


@pytest.mark.parametrize("kind,joints", [("body", 21), ("hand", 15)])
def test_latent_and_interpolation_panels_change_the_view(body_model, rendering, kind, joints):
    from dexavatar import widgets

    prior = _LinearPrior(joints)
    panel = widgets.latent_panel(prior, kind, body_model, dims=(0, 1, 9))  # 9 is out of range: dropped
    assert [s.description for s in panel.sliders] == ["z[0]", "z[1]"]
    before = panel.view.value
    panel.sliders[0].value = 3.0
    assert np.abs(_decoded(panel.view.value) - _decoded(before)).mean() > 0.2
    a, b = prior.decode(torch.zeros(1, 4))["pose"][0], prior.decode(torch.ones(1, 4) * 2)["pose"][0]
    interp = widgets.interpolation_panel(prior, kind, body_model, a, b)
    start = interp.view.value
    interp.sliders[0].value = 1.0
    assert np.abs(_decoded(interp.view.value) - _decoded(start)).mean() > 0.2


def test_mesh_figure_is_a_plotly_mesh(body_model):
    from dexavatar import widgets

    fig = widgets.mesh_figure(body_model().vertices[0].detach().numpy(), body_model.faces_np, "t")
    mesh = fig.data[0]
    assert mesh.type == "mesh3d" and len(mesh.i) == len(body_model.faces_np)
    # shown through plotly's mime type only: no plotly.js and no script fetched from anywhere
    bundle = widgets.mesh_view(body_model, "t_pose")._repr_mimebundle_()
    assert set(bundle) == {"application/vnd.plotly.v1+json", "text/plain"}
    assert bundle["application/vnd.plotly.v1+json"]["data"][0]["type"] == "mesh3d"
    assert "<script" not in json.dumps(bundle)


def test_prior_warning_only_for_tiny_priors():
    from dexavatar import widgets

    assert widgets.prior_warning({"name": "a", "train_profile": "fit"}, {"name": "b", "train_profile": "quick"}) is None
    w = widgets.prior_warning({"name": "signbposer_f_z33", "train_profile": "tiny"}, {"name": "b", "train_profile": "fit"})
    assert "tiny" in w.data and "signbposer_f_z33" in w.data and "make reproduce" in w.data
    assert widgets.prior_warning({"name": "x", "train_profile": None}) is not None  # unknown budget: warn


def _gif() -> str:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (4, 4), (255, 0, 0)).save(buf, format="GIF")
    return base64.b64encode(buf.getvalue()).decode()


def test_html_export_embeds_gifs_with_alt_text_and_hides_paths(tmp_path):
    from dexavatar.experiments.html import export_html

    root = str(paths.REPO_ROOT)
    nb = nbformat.v4.new_notebook()
    params = nbformat.v4.new_code_cell(f'results_dir = "{root}/results/00_body_model"\ncache = "{paths.cache_dir()}"')
    params.metadata["tags"] = ["injected-parameters"]
    turntable = nbformat.v4.new_code_cell("display(Image(filename=gif))")
    turntable.outputs = [nbformat.v4.new_output("display_data", data={"image/gif": _gif(), "text/plain": "<IPython.core.display.Image object>"})]
    printed = nbformat.v4.new_code_cell("print(path)")
    printed.outputs = [nbformat.v4.new_output("stream", name="stdout", text=f"{root}/results/checkpoints/x.pt\n")]
    nb.cells = [nbformat.v4.new_markdown_cell("## The turntable"), params, turntable, printed]
    executed = tmp_path / "nb.ipynb"
    nbformat.write(nb, executed)
    html = export_html(executed, tmp_path / "nb.html").read_text(encoding="utf-8")
    assert "IPython.core.display.Image object" not in html
    assert 'src="data:image/gif;base64,' in html and 'alt="The turntable: figure 1"' in html
    assert root not in html and str(paths.cache_dir()) not in html
    assert "results/00_body_model" in html and "results/checkpoints/x.pt" in html
    # papermill gives its injected cell a new random id a run: the export does not show it
    params["id"] = "b61c5d3e"
    nbformat.write(nb, executed)
    assert export_html(executed, tmp_path / "again.html").read_text(encoding="utf-8") == html


def test_index_links_reports_and_report_sections(tmp_path):
    from dexavatar.experiments.html import write_index

    for name, status in (("00_body_model", "ok"), ("10_explore_priors", "failed")):
        (tmp_path / name).mkdir()
        (tmp_path / name / f"{name}.html").write_text("<html></html>")
        (tmp_path / name / "provenance.json").write_text(json.dumps({"status": status, "duration_s": 12.3}))
    (tmp_path / "REPORT.md").write_text("# Report\n\n## Table 1 (main)\n\ntext\n\n### Body prior\n\n![a](00_body_model/figures/x.png)\n")
    index = write_index(tmp_path).read_text(encoding="utf-8")
    assert 'href="00_body_model/00_body_model.html"' in index and 'href="10_explore_priors/10_explore_priors.html"' in index
    assert "failed" in index
    # every notebook of notebooks/ is listed, those without a report or an HTML export by name only
    assert "11_fit_your_video" in index and 'href="11_fit_your_video/11_fit_your_video.html"' not in index
    assert 'href="REPORT.html#table-1-main"' in index and 'href="REPORT.html#body-prior"' in index
    report = (tmp_path / "REPORT.html").read_text(encoding="utf-8")
    assert 'id="table-1-main"' in report and 'src="00_body_model/figures/x.png"' in report


def _tiny_sequence(T=3, V=40, F=60, H=24, W=32, seed=0):
    rng = np.random.default_rng(seed)
    vertices = rng.normal(size=(T, V, 3)).astype(np.float32) * 0.2
    faces = rng.integers(0, V, size=(F, 3))
    overlays = rng.integers(0, 256, size=(T, H, W, 3), dtype=np.uint8)
    return vertices, faces, overlays


def _mesh_data(box):
    (out,) = box.mesh.outputs
    return out["data"]["application/vnd.plotly.v1+json"]["data"][0]


def _plotly_array(x):
    if isinstance(x, dict):  # plotly's typed-array JSON ({"dtype", "bdata"})
        return np.frombuffer(base64.b64decode(x["bdata"]), dtype=np.dtype(x["dtype"]))
    return np.asarray(x)


def test_frame_viewer_slider_changes_the_overlay_and_the_mesh():
    from dexavatar import widgets

    vertices, faces, overlays = _tiny_sequence()
    box = widgets.frame_viewer(vertices, faces, overlays, title="tiny")
    assert (box.slider.min, box.slider.max, box.slider.value) == (0, 2, 0)
    assert np.array_equal(_decoded(box.view.value), overlays[0])
    first = _mesh_data(box)
    assert first["type"] == "mesh3d" and len(_plotly_array(first["i"])) == len(faces)
    # the 3D view shows frame 0's vertices (plotly's x is the model's -x, its z the model's y)
    assert np.allclose(_plotly_array(first["x"]), -vertices[0, :, 0], atol=1e-6)
    assert np.allclose(_plotly_array(first["z"]), vertices[0, :, 1], atol=1e-6)
    box.slider.value = 2
    assert np.array_equal(_decoded(box.view.value), overlays[2])
    last = _mesh_data(box)
    assert np.allclose(_plotly_array(last["x"]), -vertices[2, :, 0], atol=1e-6)
    assert not np.allclose(_plotly_array(last["x"]), _plotly_array(first["x"]))
    assert "frame 2" in box.mesh.outputs[0]["data"]["text/plain"]
    assert "<script" not in json.dumps(box.mesh.outputs[0])  # plotly's mime type only: nothing from a CDN
    with pytest.raises(ValueError, match="overlay images"):
        widgets.frame_viewer(vertices, faces, overlays[:2])


def test_fit_viewer_of_a_video_fit_uses_its_meshes_and_overlays():
    from types import SimpleNamespace

    from dexavatar import widgets

    vertices, faces, overlays = _tiny_sequence(T=4, seed=1)
    fit = SimpleNamespace(vertices=vertices, faces=faces, overlay_frames=overlays, name="clip",
                          report={"method": "dexavatar"})
    box = widgets.fit_viewer(fit)
    assert box.slider.max == 3
    box.slider.value = 3
    assert np.array_equal(_decoded(box.view.value), overlays[3])
    assert np.allclose(_plotly_array(_mesh_data(box)["y"]), vertices[3, :, 2], atol=1e-6)


def test_frame_viewer_without_overlays_renders_the_mesh(body_model, rendering):
    from dexavatar import widgets
    from dexavatar.anatomy.poses import demo_pose

    v = np.stack([body_model(**demo_pose(n, body_model)).vertices[0].detach().numpy() for n in ("t_pose", "arms_down")])
    box = widgets.frame_viewer(v, body_model.faces_np, None)
    before = _decoded(box.view.value)
    assert (before < 250).any(axis=2).mean() > 0.05  # the body is in the picture
    box.slider.value = 1
    assert np.abs(_decoded(box.view.value) - before).mean() > 1.0


def test_hand_closeups_frame_the_hand_alone(body_model, rendering):
    """The close-ups of notebook 00 (the report's first figure): the hand's projected box fills a
    good part of each picture, it is wholly inside it, and the mesh pixels are the hand's (the
    hand region red, the rest of the body blue): no torso or hips behind it. The earlier framing
    (the fist / point arm poses, the hand before the groin) gave ~0.2 hand pixels and ~0.2 box."""
    from dexavatar import camera as cam
    from dexavatar import render, scenes
    from dexavatar.body_model.regions import vertex_regions

    hand = vertex_regions(body_model)["RHand"]
    colors = np.where(hand[:, None], [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    names = ("flat_hand", "fist", "point")
    closeups = scenes.hand_closeups(body_model, names)
    assert len(closeups) == 3
    for name, (v, f, camera) in zip(names, closeups):
        img = render.render_mesh(v, f, camera, vertex_colors=colors)
        covered = img[..., 3] > 0
        red = covered & (img[..., 0].astype(int) > img[..., 2].astype(int))
        assert red.sum() / covered.sum() > 0.8, (name, red.sum() / covered.sum())
        uv = cam.project(v[hand], camera)
        assert uv[:, 0].min() >= 0 and uv[:, 1].min() >= 0 and uv[:, 0].max() < camera.width and uv[:, 1].max() < camera.height
        box = np.ptp(uv[:, 0]) * np.ptp(uv[:, 1]) / (camera.width * camera.height)
        assert box > 0.3, (name, box)
    # the figure is those pictures side by side, titled
    figure = scenes.render_hands(body_model, names)
    assert figure.shape[1] >= 3 * closeups[0][2].width


def test_the_committed_index_lists_every_notebook_with_pages_that_exist():
    """results/index.html (committed): a row per notebook of notebooks/, each with its section of
    REPORT.html; every link it holds points at a file of the checkout."""
    index = paths.REPO_ROOT / "results" / "index.html"
    assert index.is_file() and (paths.REPO_ROOT / "results" / "REPORT.html").is_file()
    text = index.read_text(encoding="utf-8")
    report = (paths.REPO_ROOT / "results" / "REPORT.html").read_text(encoding="utf-8")
    for nb in sorted(paths.notebooks_dir().glob("[0-9][0-9]_*.ipynb")):
        assert f'href="REPORT.html#{nb.stem}"' in text and f'id="{nb.stem}"' in report, nb.stem
    import re

    for href in re.findall(r'href="([^"#]+)', text):
        assert (index.parent / href).exists(), href
