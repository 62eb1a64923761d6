"""Tests of dexavatar.render: lazy import, off-screen rendering (marked ``render``), image helpers."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh

from dexavatar import render
from dexavatar.camera import PinholeCamera, front_camera, project

SKIP_REASON = ("off-screen rendering unavailable: needs OSMesa (`apt-get install -y libosmesa6`) and "
               "`pip install pyrender2==0.2.2`, with PYOPENGL_PLATFORM=osmesa")


@pytest.fixture
def rendering():
    """Skip the test unless off-screen rendering works here."""
    if not render.rendering_available():
        pytest.skip(SKIP_REASON)


@pytest.fixture(scope="module")
def sphere():
    """An icosphere (2562 vertices) of radius 0.3 m at the origin."""
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


@pytest.fixture(scope="module")
def camera():
    """160 x 200 camera 2 m in front of the origin, off-centre principal point, fx != fy."""
    base = front_camera(width=200, height=160, focal=300.0, distance=2.0, target=(0.0, 0.0, 0.0))
    return PinholeCamera(fx=300.0, fy=310.0, cx=90.0, cy=70.0, width=200, height=160, R=base.R, t=base.t)


def _run_python(code: str, **env) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"} | env
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env=environment, timeout=60)


def _centroid(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return np.array([cols.mean(), rows.mean()])


# ---------------------------------------------------------------------------------------------
# import and availability
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("platform", [None, "osmesa", "egl"])
def test_import_is_lazy(platform):
    env = {} if platform is None else {"PYOPENGL_PLATFORM": platform}
    result = _run_python("""
        import os, sys
        import dexavatar.render
        assert "pyrender" not in sys.modules, "pyrender imported"
        assert "OpenGL" not in sys.modules, "OpenGL imported"
        print(os.environ["PYOPENGL_PLATFORM"])
    """, **env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == (platform or "osmesa")


def test_missing_pyrender_raises_render_unavailable():
    result = _run_python("""
        import sys
        sys.modules["pyrender"] = None  # makes `import pyrender` fail
        import numpy as np
        from dexavatar import render
        from dexavatar.camera import front_camera
        assert render.rendering_available() is False
        try:
            render.render_mesh(np.eye(3), np.array([[0, 1, 2]]), front_camera())
        except render.RenderUnavailable as error:
            assert isinstance(error, RuntimeError)
            print(error)
        else:
            raise SystemExit("no RenderUnavailable")
    """)
    assert result.returncode == 0, result.stderr
    for hint in ("apt-get install -y libosmesa6", "pip install pyrender2==0.2.2", "PYOPENGL_PLATFORM=osmesa"):
        assert hint in result.stdout


# ---------------------------------------------------------------------------------------------
# rendering
# ---------------------------------------------------------------------------------------------

@pytest.mark.render
def test_sphere_silhouette_centre_and_radius(rendering, sphere, camera):
    rgba = render.render_mesh(*sphere, camera)
    assert rgba.shape == (160, 200, 4) and rgba.dtype == np.uint8
    mask = rgba[..., 3] > 0
    assert set(np.unique(rgba[..., 3])) == {0, 255}
    assert _centroid(mask) == pytest.approx(project(np.zeros(3), camera), abs=0.5)
    # A sphere of radius r at distance d on the axis projects to a disc of radius f r / sqrt(d^2 - r^2).
    scale = 0.3 / np.sqrt(2.0**2 - 0.3**2)
    cols, rows = np.nonzero(mask.any(axis=0))[0], np.nonzero(mask.any(axis=1))[0]
    assert (cols[-1] - cols[0] + 1) / 2 == pytest.approx(camera.fx * scale, abs=2)
    assert (rows[-1] - rows[0] + 1) / 2 == pytest.approx(camera.fy * scale, abs=2)
    assert np.sqrt(mask.sum() / np.pi / (camera.fy / camera.fx)) == pytest.approx(camera.fx * scale, abs=1)
    # Lit: the front is bright, and the key light (upper left) makes the upper left brighter.
    grey = rgba[..., :3].astype(float).mean(axis=2)
    assert grey[70, 90] > 100
    assert grey[70 - 30, 90 - 30] > grey[70 + 30, 90 + 30]
    assert (rgba[~mask][:, :3] == 0).all()


@pytest.mark.render
def test_body_left_renders_on_image_right(rendering, sphere):
    camera = front_camera(width=160, height=120)
    vertices, faces = sphere
    small = vertices * 0.3
    left = render.render_mesh(small + [0.4, 0.1, 0.0], faces, camera)[..., 3] > 0
    high = render.render_mesh(small + [0.0, 0.4, 0.0], faces, camera)[..., 3] > 0
    assert _centroid(left)[0] > camera.cx + 20
    assert _centroid(high)[1] < camera.cy - 20


@pytest.mark.render
def test_depth_matches_alpha_and_geometry(rendering, sphere, camera):
    rgba = render.render_mesh(*sphere, camera)
    depth = render.render_depth(*sphere, camera)
    assert depth.shape == (160, 200) and depth.dtype == np.float32
    assert np.array_equal(depth > 0, rgba[..., 3] > 0)
    assert depth[70, 90] == pytest.approx(2.0 - 0.3, abs=2e-3)  # the sphere's nearest point
    assert depth.max() <= 2.0


@pytest.mark.render
def test_visible_points(rendering, sphere, camera):
    depth = render.render_depth(*sphere, camera)
    points = np.array([[0, 0, 0.3], [0, 0, -0.3], [0, 0, 0.0], [0.5, 0.4, 0.0], [0, 0, 5.0]])
    visible = render.visible_points(points, depth, camera)
    assert visible.tolist() == [True, False, False, True, False]  # front, back, centre, beside, behind camera


@pytest.mark.render
def test_render_meshes_colors_and_background(rendering, sphere, camera):
    vertices, faces = sphere
    red, blue = (1.0, 0.0, 0.0), np.array([0, 0, 255], np.uint8)
    rgba = render.render_meshes([(vertices * 0.4 - [0.3, 0, 0], faces, red),
                                 (vertices * 0.4 + [0.3, 0, 0], faces, blue)], camera)
    mask = rgba[..., 3] > 0
    left_half, right_half = mask.copy(), mask.copy()
    left_half[:, int(camera.cx):] = False
    right_half[:, :int(camera.cx)] = False
    assert rgba[left_half][:, 0].mean() > 3 * rgba[left_half][:, 2].mean()   # red on world -x (left)
    assert rgba[right_half][:, 2].mean() > 3 * rgba[right_half][:, 0].mean()  # blue on world +x (right)
    # Per-vertex colours (uint8 or float) and a solid background.
    colors = np.tile(np.array([[0, 255, 0]], np.uint8), (len(vertices), 1))
    green = render.render_mesh(vertices, faces, camera, vertex_colors=colors, background=(255, 255, 255))
    assert (green[..., 3] == 255).all() and tuple(green[0, 0]) == (255, 255, 255, 255)
    centre = green[70, 90]
    assert centre[1] > 2 * max(centre[0], centre[2])


@pytest.mark.render
def test_flat_shading_same_silhouette(rendering, camera):
    box = trimesh.creation.box((0.4, 0.3, 0.2))
    colors = np.tile([0.2, 0.8, 0.2], (len(box.vertices), 1))
    smooth = render.render_mesh(box.vertices, box.faces, camera, vertex_colors=colors)
    flat = render.render_mesh(box.vertices, box.faces, camera, vertex_colors=colors, smooth=False)
    assert np.array_equal(smooth[..., 3], flat[..., 3])
    face = flat[flat[..., 3] > 0][:, :3].astype(int)  # only the front face is seen: one shade
    assert np.ptp(face, axis=0).max() <= 2 and np.ptp(smooth[smooth[..., 3] > 0][:, :3], axis=0).max() > 10


@pytest.mark.render
def test_supersample_gives_soft_edges(rendering, sphere, camera):
    rgba = render.render_mesh(*sphere, camera, supersample=2)
    alpha = rgba[..., 3]
    assert ((alpha > 0) & (alpha < 255)).any()
    assert _centroid(alpha > 127) == pytest.approx([camera.cx, camera.cy], abs=0.5)


@pytest.mark.render
def test_renderer_is_reused_and_freed(rendering, sphere, camera):
    render.render_mesh(*sphere, camera)
    first = render.backend._RENDERERS[(camera.width, camera.height)]
    render.render_depth(*sphere, camera)
    assert render.backend._RENDERERS[(camera.width, camera.height)] is first
    render.free_renderers()
    assert not render.backend._RENDERERS
    assert (render.render_depth(*sphere, camera) > 0).any()


@pytest.mark.render
def test_turntable_frames_are_distinct(rendering):
    box = trimesh.creation.box((0.6, 0.5, 0.08))
    knob = trimesh.creation.icosphere(2, radius=0.03)  # on the front, toward the body's left
    knob.apply_translation((0.2, 0.1, 0.06))
    mesh = trimesh.util.concatenate([box, knob])  # symmetric shapes would repeat views
    camera = front_camera(width=96, height=64)
    frames = render.turntable(mesh.vertices, mesh.faces, n_views=4, camera=camera)
    assert len(frames) == 4 and all(f.shape == (64, 96, 4) for f in frames)
    masks = [f[..., 3] > 0 for f in frames]
    # Front and back views show the wide side, the side views the thin one.
    widths = [m.any(axis=0).sum() for m in masks]
    assert widths[0] > 2 * widths[1] and widths[2] > 2 * widths[3]
    assert all(not np.array_equal(frames[i], frames[j]) for i in range(4) for j in range(i))


def test_render_input_errors(sphere, camera):
    vertices, faces = sphere
    with pytest.raises(ValueError, match=r"vertices: expected shape \(V, 3\)"):
        render.checks._check_mesh(vertices[:, :2], faces)
    with pytest.raises(ValueError, match="faces: expected indices"):
        render.checks._check_mesh(vertices[:10], faces)
    with pytest.raises(ValueError, match=r"colors: expected None, an RGB\(A\) colour"):
        render.checks._rgba_colors(np.ones((5, 3)), len(vertices))
    with pytest.raises(ValueError, match=r"expected floats in \[0, 1\]"):
        render.checks._rgba_colors((255.0, 0.0, 0.0), len(vertices))


# ---------------------------------------------------------------------------------------------
# image helpers (no OpenGL)
# ---------------------------------------------------------------------------------------------

def test_overlay():
    frame = np.full((4, 5, 3), 100, np.uint8)
    rgba = np.zeros((4, 5, 4), np.uint8)
    rgba[1, 2] = (200, 0, 50, 255)
    out = render.overlay(frame, rgba, alpha=0.5)
    assert out.shape == (4, 5, 3) and out.dtype == np.uint8
    assert tuple(out[1, 2]) == (150, 50, 75) and tuple(out[0, 0]) == (100, 100, 100)
    with pytest.raises(ValueError, match="frame's size"):
        render.overlay(frame, rgba[:3])
    with pytest.raises(ValueError, match=r"frame: expected a uint8 image of shape \(H, W, 3\)"):
        render.overlay(frame.astype(float), rgba)


def test_side_by_side_pads_and_titles():
    a = np.zeros((10, 20, 3), np.uint8)
    b = np.zeros((30, 5, 4), np.uint8)  # fully transparent: becomes background
    out = render.side_by_side([a, b], pad=4)
    assert out.shape == (30 + 8, 20 + 5 + 12, 3) and out.dtype == np.uint8
    assert (out[4:34, 28:33] == 255).all() and (out[14:24, 4:24] == 0).all()  # b white, a centred
    titled = render.side_by_side([a, b], titles=["one", "two"], pad=2)
    assert titled.shape[0] > 30 + 4 and titled.shape[1] == 20 + 5 + 6
    assert (titled[:titled.shape[0] - 32] < 128).any()  # some dark title ink above the images
    with pytest.raises(ValueError, match="expected 2 titles, got 1"):
        render.side_by_side([a, b], titles=["one"])


def test_colors_by_scalar_endpoints():
    import matplotlib

    values = np.array([0.0, 0.5, 1.0, 2.0, -1.0, np.nan])
    colors = render.colors_by_scalar(values, vmin=0.0, vmax=1.0, cmap="viridis")
    viridis = matplotlib.colormaps["viridis"]
    assert colors.shape == (6, 3) and colors.dtype == np.float32
    assert colors[0] == pytest.approx(viridis(0.0)[:3]) and colors[2] == pytest.approx(viridis(1.0)[:3])
    assert colors[3] == pytest.approx(colors[2]) and colors[4] == pytest.approx(colors[0])  # clipped
    assert colors[5] == pytest.approx([0.5, 0.5, 0.5])
    auto = render.colors_by_scalar(np.array([3.0, 4.0, 5.0]), cmap="magma")
    assert auto[0] == pytest.approx(matplotlib.colormaps["magma"](0.0)[:3])
    assert auto[-1] == pytest.approx(matplotlib.colormaps["magma"](1.0)[:3])
    with pytest.raises(ValueError, match="expected a matplotlib colormap name"):
        render.colors_by_scalar(values, cmap="no-such-map")


def test_colors_by_labels():
    palette = np.array([[255, 0, 0], [0, 255, 0]], np.uint8)
    colors = render.colors_by_labels(np.array([0, 1, 2, -1]), palette)
    assert colors.tolist() == [[1, 0, 0], [0, 1, 0], [1, 0, 0], [0.5, 0.5, 0.5]]
    assert render.colors_by_labels(np.arange(30)).shape == (30, 3)
    with pytest.raises(ValueError, match="integer array"):
        render.colors_by_labels(np.array([0.5]))


def test_colorbar_images():
    bar = render.colorbar_image(0.0, 10.0, "viridis", label="error (mm)", height=200)
    assert bar.shape == (200, 96, 3) and bar.dtype == np.uint8
    assert bar.std() > 10  # not blank
    image = np.zeros((120, 80, 4), np.uint8)
    combined = render.with_colorbar(image, 0.0, 1.0, label="x")
    assert combined.shape == (120, 80 + 96, 3)


def test_draw_keypoints():
    image = np.zeros((20, 30, 3), np.uint8)
    uv = np.array([[5.0, 5.0], [20.0, 10.0], [np.nan, 3.0]])
    out = render.draw_keypoints(image, uv, conf=np.array([1.0, 0.0, 1.0]), color=(0, 255, 0), radius=2)
    assert out.shape == image.shape and (image == 0).all()  # input untouched
    assert tuple(out[5, 5]) == (0, 255, 0) and tuple(out[10, 20]) == (0, 0, 0)
    rgba = render.draw_keypoints(np.zeros((20, 30, 4), np.uint8), uv[:2], color=(1.0, 0.0, 0.0))
    assert tuple(rgba[10, 20]) == (255, 0, 0, 255)


def test_save_png_gif_and_video(tmp_path):
    from PIL import Image

    frames = [np.full((8, 10, 4), (i * 60, 0, 0, 255), np.uint8) for i in range(3)]
    png = render.save_png(frames[1], tmp_path / "a" / "b" / "frame.png")
    assert np.array_equal(np.asarray(Image.open(png)), frames[1])
    gif = render.save_gif(frames, tmp_path / "gif" / "t.gif", fps=5)
    with Image.open(gif) as opened:
        assert opened.n_frames == 3 and opened.size == (10, 8)
    assert render.save_video(frames, tmp_path / "v.gif", fps=5).exists()
    with pytest.raises(ValueError, match="frames of one size"):
        render.save_gif([frames[0], frames[0][:4]], tmp_path / "bad.gif")


def test_save_video_without_ffmpeg_says_what_to_install(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "imageio_ffmpeg" else real(name, *a))
    with pytest.raises(RuntimeError, match="pip install imageio-ffmpeg"):
        render.save_video([np.zeros((8, 8, 3), np.uint8)], tmp_path / "v.mp4")


@pytest.mark.render
def test_scene_gives_the_renderer_lights_and_meshes_in_the_order_added(rendering, sphere):
    """pyrender keeps lights and meshes in sets (memory-address order); the shader sums the lights
    in the order it gets them, so that order must be the one the scene was built in."""
    from dexavatar.render.scene import _LIGHTS, _scene

    vertices, faces = sphere
    meshes = [(vertices + [0.1 * i, 0.0, 0.0], faces, None) for i in range(6)]
    scene = _scene(render.backend._pyrender(), meshes, front_camera(width=32, height=32))
    assert [n.light.intensity for n in scene.light_nodes] == [light[2] for light in _LIGHTS]
    assert [float(n.mesh.primitives[0].positions[:, 0].min()) for n in scene.mesh_nodes] == pytest.approx(
        [float(m[0][:, 0].min()) for m in meshes])


@pytest.mark.render
def test_a_figure_rendered_again_is_byte_identical(rendering, body_model, tmp_path):
    """notebook 00's hand close-ups (one intensity level in a pixel or two moved between reruns),
    rendered four times in one process with the heap moved between: the same PNG bytes."""
    from dexavatar import scenes
    from dexavatar.experiments import save_image

    pngs, junk = [], []
    for i in range(4):
        junk.append([object() for _ in range(101 * (i + 1))])  # new nodes land at other addresses
        path = save_image(scenes.render_hands(body_model, ("flat_hand", "point")), tmp_path / str(i), "hands")
        pngs.append(path.read_bytes())
    assert all(png == pngs[0] for png in pngs[1:])
