"""Interactive widgets of the classroom notebooks (00_body_model, 10_explore_priors) and of the
fits (05_fit_sign, 11_fit_your_video: a frame slider over the fit).

Each function returns an ``ipywidgets`` box that the notebook displays with one call: sliders on
the left, the body re-rendered off-screen (the kit's renderer, the same pictures as the static
figures) on the right. :func:`mesh_view` is an inline 3D view (rotate, zoom) built with plotly's
``Mesh3d``; it is shown with plotly's mime renderer, which JupyterLab draws with the plotly
extension installed with the package: nothing is fetched from a CDN.

The static PNGs of the notebooks stay what papermill runs and the reports show; these widgets are
for people working in JupyterLab. Every widget keeps its last rendered picture as PNG bytes in
``box.view.value`` (an ``ipywidgets.Image``), so a test can move a slider and see the picture
change. :func:`frame_viewer` also keeps its 3D view's output (the plotly mime bundle) in
``box.mesh.outputs`` (an ``ipywidgets.Output``).
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import tempfile
from collections.abc import Sequence

import numpy as np
import torch

from dexavatar import camera as camera_views
from dexavatar import render
from dexavatar.anatomy.poses import demo_pose
from dexavatar.body_model import joint_index
from dexavatar.fitting.fit import fit_vertices
from dexavatar.paths import portable_path
from dexavatar.video.overlay import overlay_frames

__all__ = ["png_bytes", "framed_scene", "mesh_figure", "MeshView", "mesh_view", "body_panel", "latent_panel", "interpolation_panel",
           "prior_warning", "prior_note", "quiet_native_logs", "frame_viewer", "fit_viewer"]

#: body joints offered by the joint panel of notebook 00 (the arms move the most)
PANEL_JOINTS = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
                "spine1", "spine2", "spine3", "neck", "head", "left_collar", "right_collar")
_SKIN = "#d9b38c"


def png_bytes(image: np.ndarray) -> bytes:
    """An ``(H, W, 3|4) uint8`` image as PNG bytes."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _vertices(body_model, params: dict) -> np.ndarray:
    with torch.no_grad():
        return body_model(**params).vertices[0].detach().numpy()


#: plotly's 3D views: vertical field of view of its perspective camera (45 degrees)
_PLOTLY_HALF_FOV_TAN = float(np.tan(np.pi / 8))


def _plotly_axes(v: np.ndarray) -> np.ndarray:
    """Model coordinates (y up) as the 3D views' axes (x = the model's -x, y = its z, z = its y)."""
    return np.stack([-v[..., 0], v[..., 2], v[..., 1]], axis=-1)


def framed_scene(points, width: int, height: int, fill: float = 0.9, elevation: float = 0.15) -> dict:
    """A plotly ``scene`` that frames ``points`` (model coordinates, any shape ``(..., 3)``; e.g.
    every frame of a sequence, so the view holds still while a slider moves) from the front:
    fixed axis ranges on their bounding box (equal scale), and the camera at the distance where
    the whole box fills ``fill`` of the ``width`` x ``height`` view, slightly from above.

    The camera is the scene's own and also the figure template's default, so plotly's "reset
    camera" buttons come back to it (they drop the camera to the template's, else plotly's
    diagonal default). Plotly's scene box spans ``aspectratio / 2`` either side of its centre and
    its perspective camera sees 45 degrees vertically."""
    p = _plotly_axes(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    lo, hi = p.min(0), p.max(0)
    pad = 0.03 * max(float((hi - lo).max()), 1e-3)
    lo, hi = lo - pad, hi + pad
    ext = hi - lo
    ratio = ext / ext.max()
    half = ratio / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    direction = np.array([0.0, 1.0, elevation]) / np.hypot(1.0, elevation)
    up = np.array([0.0, 0.0, 1.0])
    tan_y, tan_x = _PLOTLY_HALF_FOV_TAN * fill, _PLOTLY_HALF_FOV_TAN * fill * width / height

    def fits(d: float) -> bool:
        eye = direction * d
        f = -eye / np.linalg.norm(eye)
        r = np.cross(f, up)
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        rel = corners - eye
        z = rel @ f
        return bool((z > 0).all() and (np.abs(rel @ r / z) <= tan_x).all() and (np.abs(rel @ u / z) <= tan_y).all())

    near, far = 0.05, 50.0
    for _ in range(40):  # the nearest distance at which the box fits
        mid = 0.5 * (near + far)
        near, far = (near, mid) if fits(mid) else (mid, far)
    eye = direction * far
    camera = {"eye": dict(zip("xyz", map(float, eye))), "up": {"x": 0.0, "y": 0.0, "z": 1.0},
              "center": {"x": 0.0, "y": 0.0, "z": 0.0}}
    axes = {f"{a}axis": {"visible": False, "range": [float(lo[i]), float(hi[i])], "autorange": False}
            for i, a in enumerate("xyz")}
    return {"aspectmode": "manual", "aspectratio": dict(zip("xyz", map(float, ratio))), "camera": camera,
            "uirevision": "dexavatar", **axes}


def mesh_figure(vertices, faces, title: str = "", color: str = _SKIN, frame=None):
    """A plotly figure of one mesh (``Mesh3d``, y up as in SMPL-X, equal axes), seen from the front
    and framed whole (:func:`framed_scene`) on ``frame``: points to keep in view (default the
    mesh's own vertices; a sequence's every frame, so the view does not jump between frames)."""
    import plotly.graph_objects as go

    v = np.asarray(vertices, dtype=np.float32)
    f = np.asarray(faces, dtype=np.int32)
    p = _plotly_axes(v)
    mesh = go.Mesh3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], i=f[:, 0], j=f[:, 1], k=f[:, 2], color=color,
                     flatshading=False, lighting={"ambient": 0.45, "diffuse": 0.8, "specular": 0.15},
                     hoverinfo="skip", name=title or "mesh")
    fig = go.Figure(mesh)
    width, height, top = 460, 520, 30 if title else 0
    scene = framed_scene(v if frame is None else frame, width, height - top)
    fig.update_layout(title=title or None, width=width, height=height, margin={"l": 0, "r": 0, "t": top, "b": 0},
                      scene=scene, uirevision="dexavatar", modebar={"orientation": "v"},  # not over the title
                      template={"layout": {"scene": {"camera": scene["camera"]}}})  # what "reset camera" returns to
    return fig


class MeshView:
    """A plotly figure shown through its mime type only (``application/vnd.plotly.v1+json``):
    JupyterLab draws it (rotate, zoom) with the plotly extension installed with the package; no
    plotly.js is written into the notebook and nothing is fetched from a CDN."""

    def __init__(self, figure):
        self.figure = figure

    def _repr_mimebundle_(self, include=None, exclude=None):
        return {"application/vnd.plotly.v1+json": json.loads(self.figure.to_json()),
                "text/plain": f"<3D view: {self.figure.layout.title.text or 'mesh'} (open in JupyterLab to rotate)>"}


def mesh_view(body_model, pose: str | dict = "signer_space", title: str | None = None) -> MeshView:
    """An inline, rotatable 3D view of the body in a named demo pose (or a parameter dict)."""
    params = demo_pose(pose, body_model) if isinstance(pose, str) else pose
    name = title if title is not None else (pose.replace("_", " ") if isinstance(pose, str) else "")
    return MeshView(mesh_figure(_vertices(body_model, params), body_model.faces_np, name))


#: the body panels' fixed camera: the whole body with room above the head for a raised hand and a
#: tall shape (beta 0 = +3 puts the head 0.34 m higher) and to the sides for outstretched arms
_PANEL_CAMERA = {"width": 400, "height": 520, "target": (0.0, -0.2, 0.0), "extent": 2.6}


def _render_body(body_model, params: dict, kind: str = "body") -> bytes:
    v = _vertices(body_model, params)
    if kind == "hand":
        camera = camera_views.hand_camera(body_model, "right", None, 320, 280)
    else:
        camera = camera_views.front_camera(**_PANEL_CAMERA)
    return png_bytes(render.render_mesh(v, body_model.faces_np, camera, supersample=2))


def _panel(sliders: Sequence, view, caption: str):
    import ipywidgets as w

    box = w.HBox([w.VBox([w.HTML(f"<b>{caption}</b>"), *sliders], layout={"width": "380px"}), view])
    box.add_class("dexavatar-panel")
    box.view = view
    box.sliders = list(sliders)
    return box


def body_panel(body_model, pose: str = "arms_down", joints: Sequence[str] = PANEL_JOINTS, n_betas: int = 3):
    """Joint and shape sliders that re-render the body: pick a joint, turn it about x / y / z
    (degrees, added to ``pose``), move the first ``n_betas`` shape coefficients."""
    import ipywidgets as w

    base = demo_pose(pose, body_model)
    n_betas = min(int(n_betas), int(getattr(body_model, "num_betas", n_betas)))
    angles = {j: np.zeros(3) for j in joints}  # degrees per joint, kept when the dropdown changes
    joint = w.Dropdown(options=list(joints), value=joints[0], description="joint")
    axes = [w.FloatSlider(0.0, min=-120, max=120, step=5, description=f"{a} (deg)", continuous_update=False)
            for a in "xyz"]
    betas = [w.FloatSlider(0.0, min=-3, max=3, step=0.25, description=f"beta {i}", continuous_update=False)
             for i in range(n_betas)]
    view = w.Image(format="png", layout={"width": "320px"})
    syncing = [False]

    def params() -> dict:
        p = {k: v.clone() for k, v in base.items()}
        body = p["body_pose"][0]
        for name, deg in angles.items():
            body[joint_index(name) - 1] += torch.as_tensor(np.deg2rad(deg), dtype=body.dtype)
        if betas:
            p["betas"] = torch.tensor([[s.value for s in betas]], dtype=torch.float32)
        return p

    def redraw(*_):
        if syncing[0]:
            return
        angles[joint.value] = np.array([s.value for s in axes])
        view.value = _render_body(body_model, params())

    def pick(change):
        syncing[0] = True
        for s, a in zip(axes, angles[change["new"]]):
            s.value = float(a)
        syncing[0] = False

    joint.observe(pick, names="value")
    for s in (*axes, *betas):
        s.observe(redraw, names="value")
    redraw()
    return _panel([joint, *axes, *betas], view, f"Pose '{pose.replace('_', ' ')}' plus your rotations; body shape")


def _decode(prior, z: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return prior.decode(z)["pose"]


def _params(kind: str, pose: torch.Tensor) -> dict:
    pose = pose.reshape(1, *pose.shape[-2:]).to(torch.float32)
    return {"right_hand_pose": pose} if kind == "hand" else {"body_pose": pose}


def latent_panel(prior, kind: str, body_model, dims: Sequence[int] = (0, 1, 2), limit: float = 3.0):
    """Sliders over latent coordinates ``dims`` of a prior (the others stay 0); each move decodes
    the code and re-renders the pose (``kind``: "body" or "hand", shown as a right hand)."""
    import ipywidgets as w

    prior.eval()
    dims = [int(d) for d in dims if 0 <= int(d) < prior.latent_dim]
    sliders = [w.FloatSlider(0.0, min=-limit, max=limit, step=0.25, description=f"z[{d}]", continuous_update=False)
               for d in dims]
    view = w.Image(format="png", layout={"width": "320px"})

    def redraw(*_):
        z = torch.zeros(1, prior.latent_dim)
        for d, s in zip(dims, sliders):
            z[0, d] = s.value
        view.value = _render_body(body_model, _params(kind, _decode(prior, z)[0]), kind)

    for s in sliders:
        s.observe(redraw, names="value")
    redraw()
    return _panel(sliders, view, f"{kind} prior: latent coordinates (standard deviations)")


def interpolation_panel(prior, kind: str, body_model, pose_a: torch.Tensor, pose_b: torch.Tensor):
    """A slider ``t`` along the straight line between the latent means of two poses."""
    import ipywidgets as w

    prior.eval()
    with torch.no_grad():
        za = prior.encode(pose_a.reshape(1, *pose_a.shape[-2:]).float()).mean
        zb = prior.encode(pose_b.reshape(1, *pose_b.shape[-2:]).float()).mean
    t = w.FloatSlider(0.0, min=0.0, max=1.0, step=0.05, description="t", continuous_update=False)
    view = w.Image(format="png", layout={"width": "320px"})

    def redraw(*_):
        z = (1 - t.value) * za + t.value * zb
        view.value = _render_body(body_model, _params(kind, _decode(prior, z)[0]), kind)

    t.observe(redraw, names="value")
    redraw()
    return _panel([t], view, f"{kind} prior: from the first pose (t = 0) to the second (t = 1)")


def _mesh_output(vertices, faces, title: str, frame=None) -> dict:
    """One display_data output holding the plotly mime bundle of a mesh (what an Output widget shows)."""
    return {"output_type": "display_data", "metadata": {},
            "data": MeshView(mesh_figure(vertices, faces, title, frame=frame))._repr_mimebundle_()}


def _render_frame(vertices, faces, camera) -> bytes:
    return png_bytes(render.render_mesh(vertices, faces, camera, supersample=2))


def frame_viewer(vertices, faces, overlays=None, title: str = "fit", frame: int = 0):
    """A frame slider over a fitted sequence: the frame's overlay image (``overlays[t]``, the fit
    drawn over the input frame) beside an inline, rotatable 3D view of the frame's mesh.

    ``vertices``: ``(T, V, 3)`` world metres; ``faces``: ``(F, 3)``; ``overlays``: ``(T, H, W, 3)``
    uint8 images, or None (then the mesh is rendered off-screen from the front, framed on every
    frame's vertices). The 3D view is plotly's mime bundle in an ``ipywidgets.Output``, drawn by
    JupyterLab's plotly extension (nothing from a CDN). Under papermill the box is saved in its
    first state (frame ``frame``); the notebooks keep static PNGs for the reports."""
    import ipywidgets as w

    v = np.asarray(vertices, dtype=np.float32)
    f = np.asarray(faces)
    if v.ndim != 3 or v.shape[-1] != 3 or len(v) == 0:
        raise ValueError(f"frame_viewer: vertices should be (T, V, 3) with T >= 1, got {v.shape}")
    T = len(v)
    if overlays is not None and len(overlays) != T:
        raise ValueError(f"frame_viewer: {len(overlays)} overlay images for {T} frames of vertices")
    camera = None
    if overlays is None:
        camera = camera_views.framing_camera(v.reshape(-1, 3), (0.0, 0.0, 1.0), 320, 400, fill=0.9, distance=3.0)
    lo, hi = v.reshape(-1, 3).min(0), v.reshape(-1, 3).max(0)  # every frame in view: the 3D view holds still
    bounds = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    slider = w.IntSlider(value=int(frame) % T, min=0, max=T - 1, step=1, description="frame",
                         continuous_update=False)
    view = w.Image(format="png", layout={"width": "360px"})
    mesh = w.Output(layout={"width": "470px"})

    def redraw(*_):
        t = int(slider.value)
        view.value = png_bytes(overlays[t]) if overlays is not None else _render_frame(v[t], f, camera)
        mesh.outputs = (_mesh_output(v[t], f, f"{title} · frame {t}", frame=bounds),)

    slider.observe(redraw, names="value")
    redraw()
    box = w.VBox([w.HTML(f"<b>{title}: move the slider through the {T} frames; drag the 3D view to rotate</b>"),
                  slider, w.HBox([view, mesh])])
    box.add_class("dexavatar-panel")
    box.view, box.mesh, box.slider, box.sliders = view, mesh, slider, [slider]
    return box


def fit_viewer(fit, body_model=None, overlays=None, sign: int = 0):
    """:func:`frame_viewer` over a fit as the notebooks hold it.

    ``fit``: a :class:`~dexavatar.video.fit_video.VideoFit` (notebook 11: its meshes and overlay
    frames, rendered here if they were not yet), or a
    :class:`~dexavatar.experiments.fitting_runs.MethodRun` (notebook 05: sign ``sign``'s meshes,
    which need ``body_model``; ``overlays`` the ``{label: (T, H, W, 3)}`` of
    :func:`~dexavatar.experiments.fitting_runs.sign_overlays`, or one array, or None)."""
    if hasattr(fit, "overlay_frames") and hasattr(fit, "vertices"):  # a VideoFit
        if fit.overlay_frames is None:
            fit.overlay_frames = overlay_frames(fit.background(), fit.vertices, fit.faces, fit.observations.camera,
                                                keypoints=fit.keypoints, progress=False)
        return frame_viewer(fit.vertices, fit.faces, fit.overlay_frames, title=f"{fit.name} ({fit.report['method']})")
    if body_model is None:
        raise ValueError("fit_viewer: a MethodRun's meshes need the body model (fit_viewer(run, model, overlays))")

    label = getattr(fit, "label", "fit")
    images = overlays.get(label) if isinstance(overlays, dict) else overlays
    return frame_viewer(fit_vertices(fit.results[sign], body_model), body_model.faces_np, images, title=label)


@contextlib.contextmanager
def quiet_native_logs():
    """Keep what native libraries write straight to the process's stderr (MediaPipe's TFLite and
    absl lines: "INFO: Created TensorFlow Lite XNNPACK delegate", "W0000 ... inference_feedback_
    manager") out of the notebook cell; Python's own stderr (warnings, progress bars) still shows.
    When the block raises, the captured lines are shown after all, since they may say why."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        failed = False
        try:
            yield
        except BaseException:
            failed = True
            raise
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if failed:
                captured.seek(0)
                text = captured.read().decode("utf-8", "replace")
                if text:
                    sys.stderr.write(text)
                    sys.stderr.flush()


_SOURCES = {"shipped": "shipped with the kit", "results": "from results/checkpoints"}


def _prior_lines(priors) -> list[tuple[str, dict]]:
    """``(label, info)`` pairs of info dicts given as a list, ``{label: info}`` or
    ``{label: {part: info}}``."""
    if isinstance(priors, dict) and "name" in priors:
        return [("", priors)]
    if isinstance(priors, dict):
        out = []
        for label, v in priors.items():
            if isinstance(v, dict) and "name" not in v:
                out += [(f"{label} {part}" if label else str(part), i) for part, i in v.items() if i]
            elif v:
                out.append((str(label), v))
        return out
    return [(i.get("kind", ""), i) for i in priors if i]


def prior_note(*priors):
    """A short note naming the checkpoint each prior came from (shipped with the kit, from
    ``results/checkpoints`` or trained here, and its training budget), with
    :func:`prior_warning`'s box when one is tiny. ``priors``: the info dicts of
    :func:`~dexavatar.priors.ready.load_ready_prior` / the priors' ``checkpoint_info``
    (:func:`~dexavatar.fitting.fit.load_priors`), or one mapping ``{label: info}`` /
    ``{label: {part: info}}`` (notebook 05's runs)."""
    from html import escape

    from IPython.display import HTML

    lines = []
    for given in priors:
        lines += _prior_lines(given)
    if not lines:
        return HTML("<p><i>No learned priors used.</i></p>")
    items = []
    for label, info in lines:
        where = "trained here" if info.get("trained_here") else _SOURCES.get(info.get("source"), info.get("source") or "")
        budget = info.get("train_profile") or "unknown"
        items.append(f"<li>{escape(label) + ': ' if label else ''}<code>{escape(str(info.get('name')))}</code>, "
                     f"{escape(where)} (<code>{escape(portable_path(info.get('checkpoint') or ''))}</code>, "
                     f"{escape(budget)} budget)</li>")
    warning = prior_warning(*(i for _, i in lines))
    return HTML('<div class="dexavatar-priors"><b>Priors used</b> (looked up by training budget: a weaker '
                "checkpoint never replaces a shipped one)<ul style=\"margin:2px 0\">" + "".join(items) + "</ul></div>"
                + (warning.data if warning is not None else ""))


def prior_warning(*infos: dict):
    """A visible warning (HTML) when a prior was trained with the tiny budget (the fallback of
    :func:`~dexavatar.priors.explore.load_or_train_prior` when no trained checkpoint exists);
    None when every prior comes from a real training run. ``infos``: the info dicts it returns."""
    from IPython.display import HTML

    weak = [i for i in infos if (i.get("train_profile") or "tiny") == "tiny"]
    if not weak:
        return None
    names = ", ".join(f"<code>{i.get('name')}</code>" for i in weak)
    return HTML(
        '<div class="dexavatar-warning" role="alert" style="border-left:6px solid #d9822b;'
        'background:#fff4e5;padding:8px 12px;margin:6px 0">'
        f"<b>Warning: tiny priors.</b> No trained checkpoint was found for {names}, so "
        f"{'it was' if len(weak) == 1 else 'they were'} trained here with the tiny budget (seconds "
        "of training). Its samples, traversals and interpolations teach little: expect nearly "
        "identical, twisted poses. Run <code>make reproduce</code> (or notebooks 03 / 04) first to "
        "train the priors properly, then rerun this notebook.</div>")
