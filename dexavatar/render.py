"""Off-screen rendering of meshes (pyrender + OSMesa) and the image helpers the figures use.

Rendering is optional. ``import dexavatar.render`` never imports pyrender or OpenGL and never
fails; the first render call imports them and raises :class:`RenderUnavailable`, saying what to
install, when they are missing. Before anything else this module sets
``PYOPENGL_PLATFORM=osmesa`` unless the variable is already set (PyOpenGL picks its platform
once, when first imported, so this must happen before pyrender or OpenGL is imported; a
machine with a GPU may set ``PYOPENGL_PLATFORM=egl`` itself).

Conventions: vertices are world points in the SMPL-X frame (x = the body's left, y = up,
z = forward), cameras are :class:`dexavatar.camera.PinholeCamera` (OpenCV convention, pixel
centres at integer coordinates: a vertex projecting to ``(u, v)`` lands in pixel
``(round(v), round(u))``). Images are uint8 arrays, row 0 at the top: RGB ``(H, W, 3)`` or
RGBA ``(H, W, 4)``. Colours are sRGB, floats in [0, 1] or uint8; the renderer converts them to
linear light for shading, so a fully lit surface shows the colour given.

One OpenGL context (pyrender ``OffscreenRenderer``) is kept per image size and reused; free
them with :func:`free_renderers`. The module is not thread-safe.
"""
from __future__ import annotations

import os
import sys

_OPENGL_PREIMPORTED = "OpenGL" in sys.modules and "PYOPENGL_PLATFORM" not in os.environ
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import atexit  # noqa: E402
import importlib.util  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Sequence  # noqa: E402

import numpy as np  # noqa: E402

from dexavatar.camera import (  # noqa: E402
    PinholeCamera,
    camera_to_opengl_pose,
    front_camera,
    orbit_camera,
    world_to_camera,
)

__all__ = [
    "RenderUnavailable",
    "SKIN_COLOR",
    "rendering_available",
    "free_renderers",
    "render_mesh",
    "render_meshes",
    "render_depth",
    "visible_points",
    "overlay",
    "draw_keypoints",
    "colors_by_labels",
    "colors_by_scalar",
    "colorbar_image",
    "with_colorbar",
    "side_by_side",
    "turntable",
    "save_png",
    "save_gif",
    "save_video",
]

#: Default mesh colour (sRGB, 0-1): a light skin tone.
SKIN_COLOR = (0.87, 0.72, 0.62)
#: Clipping planes of the render camera, metres in front of the camera.
Z_NEAR, Z_FAR = 0.01, 100.0

_INSTALL_HINT = (
    "To enable off-screen rendering: install OSMesa as root (`apt-get install -y libosmesa6`), "
    "then `pip install pyrender2==0.2.2`; PYOPENGL_PLATFORM=osmesa must be set before pyrender "
    "(or OpenGL) is first imported (importing dexavatar.render first sets it)."
)

#: Directional lights, relative to the camera: (degrees up, degrees right, intensity). A key
#: light from the upper left, a softer fill from the camera and a faint one from the right.
_LIGHTS = ((40.0, -35.0, 3.0), (0.0, 0.0, 1.0), (10.0, 60.0, 0.5))
_AMBIENT = 0.15

_RENDERERS: dict[tuple[int, int], object] = {}
_AVAILABLE: bool | None = None


class RenderUnavailable(RuntimeError):
    """Off-screen rendering cannot run here (pyrender, PyOpenGL or OSMesa missing or broken)."""


# ----------------------------------------------------------------------------------------------
# pyrender access
# ----------------------------------------------------------------------------------------------

def _unavailable(cause: BaseException) -> RenderUnavailable:
    """A RenderUnavailable naming ``cause`` and what to install."""
    extra = ""
    if _OPENGL_PREIMPORTED:
        extra = (" Note: OpenGL was imported before dexavatar.render without PYOPENGL_PLATFORM set, "
                 "so PyOpenGL may have picked another platform; set the variable first.")
    platform = os.environ.get("PYOPENGL_PLATFORM")
    return RenderUnavailable(f"Off-screen rendering is unavailable ({type(cause).__name__}: {cause}; "
                             f"PYOPENGL_PLATFORM={platform!r}). {_INSTALL_HINT}{extra}")


def _pyrender():
    """The pyrender module, imported on first use; RenderUnavailable if it cannot be."""
    try:
        import pyrender
    except Exception as error:  # ImportError, or OpenGL failing to find libOSMesa
        raise _unavailable(error) from error
    return pyrender


def _renderer(width: int, height: int):
    """The cached ``pyrender.OffscreenRenderer`` for ``width`` x ``height``, created on first use."""
    key = (int(width), int(height))
    if key not in _RENDERERS:
        pyrender = _pyrender()
        try:
            _RENDERERS[key] = pyrender.OffscreenRenderer(*key)
        except Exception as error:
            raise _unavailable(error) from error
    return _RENDERERS[key]


def _free(key: tuple[int, int]) -> None:
    renderer = _RENDERERS.pop(key, None)
    if renderer is not None:
        try:
            renderer.delete()
        except Exception:  # a context already torn down at exit
            pass


def free_renderers() -> None:
    """Delete every cached renderer and its OpenGL context (they are recreated on demand)."""
    for key in list(_RENDERERS):
        _free(key)


atexit.register(free_renderers)


def rendering_available() -> bool:
    """Whether off-screen rendering works here (imports pyrender and opens a tiny context once)."""
    global _AVAILABLE
    if _AVAILABLE is None:
        try:
            render_depth(np.zeros((3, 3)), np.array([[0, 1, 2]]),
                         PinholeCamera(fx=8.0, fy=8.0, cx=3.5, cy=3.5, width=8, height=8))
            _AVAILABLE = True
        except RenderUnavailable:
            _AVAILABLE = False
        finally:
            _free((8, 8))
    return _AVAILABLE


# ----------------------------------------------------------------------------------------------
# inputs
# ----------------------------------------------------------------------------------------------

def _numpy(array, name: str) -> np.ndarray:
    """``array`` (numpy, torch tensor or sequence) as a numpy array."""
    if hasattr(array, "detach"):
        array = array.detach().cpu().numpy()
    try:
        return np.asarray(array)
    except Exception as error:
        raise ValueError(f"{name}: expected an array, got {type(array).__name__}") from error


def _check_mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``(V, 3)`` float32 vertices and ``(F, 3)`` uint32 faces."""
    vertices = _numpy(vertices, "vertices")
    faces = _numpy(faces, "faces")
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices: expected shape (V, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        raise ValueError(f"faces: expected integer shape (F, 3), got {faces.dtype} {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"faces: expected indices in [0, {len(vertices)}), "
                         f"got [{faces.min()}, {faces.max()}]")
    return vertices.astype(np.float32), faces.astype(np.uint32)


def _color01(color, name: str) -> np.ndarray:
    """A colour array (uint8, or floats in [0, 1]) as float32 in [0, 1], same shape."""
    color = _numpy(color, name)
    if color.dtype == np.uint8:
        return color.astype(np.float32) / 255.0
    if not np.issubdtype(color.dtype, np.number):
        raise ValueError(f"{name}: expected uint8 or floats in [0, 1], got dtype {color.dtype}")
    color = color.astype(np.float32)
    if color.size and (np.nanmin(color) < -1e-6 or np.nanmax(color) > 1 + 1e-6):
        raise ValueError(f"{name}: expected floats in [0, 1] (or uint8), "
                         f"got range [{np.nanmin(color)}, {np.nanmax(color)}]")
    return np.clip(color, 0.0, 1.0)


def _rgba_colors(colors, n_vertices: int) -> tuple[np.ndarray | None, np.ndarray]:
    """``colors`` as ``(vertex RGBA (V, 4) or None, uniform RGBA (4,))``, sRGB in [0, 1].

    ``colors`` may be None (skin colour), one RGB/RGBA colour, or per-vertex ``(V, 3|4)``.
    """
    if colors is None:
        colors = SKIN_COLOR
    colors = _color01(colors, "colors")
    if colors.shape in ((3,), (4,)):
        return None, np.append(colors, 1.0)[:4].astype(np.float32)
    if colors.ndim == 2 and colors.shape[0] == n_vertices and colors.shape[1] in (3, 4):
        if colors.shape[1] == 3:
            colors = np.concatenate([colors, np.ones((n_vertices, 1), np.float32)], axis=1)
        return colors, np.ones(4, np.float32)
    raise ValueError(f"colors: expected None, an RGB(A) colour (3,)/(4,) or per-vertex ({n_vertices}, 3|4), "
                     f"got shape {colors.shape}")


def _srgb_to_linear(rgba: np.ndarray) -> np.ndarray:
    """sRGB colours (..., 4) in [0, 1] to linear light (alpha unchanged)."""
    rgb = rgba[..., :3]
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return np.concatenate([linear, rgba[..., 3:]], axis=-1).astype(np.float32)


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit vertex normals: area-weighted sums of the adjacent face normals."""
    tri = vertices[faces.astype(np.int64)]
    face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 * area
    index = faces.astype(np.int64).ravel()  # vertex ids, three per face, face-major
    normals = np.stack([np.bincount(index, np.repeat(face_normals[:, k], 3), minlength=len(vertices))
                        for k in range(3)], axis=1)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return (normals / np.where(length > 0, length, 1.0)).astype(np.float32)


# ----------------------------------------------------------------------------------------------
# scenes
# ----------------------------------------------------------------------------------------------

def _flat(vertices: np.ndarray, faces: np.ndarray, vertex_rgba: np.ndarray | None):
    """Unshared corners for flat shading: positions, normals, colours ``(3F, .)``, no indices."""
    corners = faces.astype(np.int64).ravel()
    tri = vertices[faces.astype(np.int64)]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    colors = None if vertex_rgba is None else vertex_rgba[corners]
    return vertices[corners], np.repeat(normals, 3, axis=0).astype(np.float32), colors


def _pyrender_mesh(pyrender, vertices, faces, colors, smooth: bool = True):
    """A double-sided pyrender Mesh of one ``(vertices, faces, colors)``."""
    vertices, faces = _check_mesh(vertices, faces)
    vertex_rgba, uniform_rgba = _rgba_colors(colors, len(vertices))
    if smooth:
        positions, normals, indices = vertices, _vertex_normals(vertices, faces), faces
    else:
        positions, normals, vertex_rgba = _flat(vertices, faces, vertex_rgba)
        indices = None
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=_srgb_to_linear(uniform_rgba), metallicFactor=0.0, roughnessFactor=0.7,
        alphaMode="OPAQUE", doubleSided=True)
    primitive = pyrender.Primitive(
        positions=positions, normals=normals, indices=indices,
        color_0=None if vertex_rgba is None else _srgb_to_linear(vertex_rgba),
        material=material, mode=pyrender.constants.GLTF.TRIANGLES)
    return pyrender.Mesh(primitives=[primitive])


def _light_pose(camera_pose: np.ndarray, up_deg: float, right_deg: float) -> np.ndarray:
    """Pose of a directional light shining from ``up_deg`` above and ``right_deg`` right of the view.

    pyrender's lights shine along their node's -z; the camera's -z is the viewing direction,
    so the camera pose itself is a light from the camera, which we tilt and pan.
    """
    a, b = np.radians(-up_deg), np.radians(right_deg)
    tilt = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    pan = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    pose = camera_pose.copy()
    pose[:3, :3] = camera_pose[:3, :3] @ pan @ tilt
    return pose


def _scene(pyrender, meshes, camera: PinholeCamera, lit: bool = True, smooth: bool = True):
    """A pyrender Scene holding ``meshes``, the camera and (if ``lit``) the :data:`_LIGHTS`."""
    scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[_AMBIENT] * 3)
    for vertices, faces, colors in meshes:
        scene.add(_pyrender_mesh(pyrender, vertices, faces, colors, smooth=smooth))
    # pyrender's (cx, cy) are window coordinates, pixel centres at half-integers: shift by 0.5.
    render_camera = pyrender.IntrinsicsCamera(fx=camera.fx, fy=camera.fy, cx=camera.cx + 0.5,
                                              cy=camera.cy + 0.5, znear=Z_NEAR, zfar=Z_FAR)
    pose = camera_to_opengl_pose(camera)
    scene.add(render_camera, pose=pose)
    if lit:
        for up_deg, right_deg, intensity in _LIGHTS:
            scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=intensity),
                      pose=_light_pose(pose, up_deg=up_deg, right_deg=right_deg))
    return scene


def _as_mesh_list(meshes) -> list[tuple]:
    """``meshes`` as a list of ``(vertices, faces, colors)`` triples (colors may be None)."""
    if isinstance(meshes, tuple) and len(meshes) in (2, 3) and np.ndim(meshes[0]) == 2:
        meshes = [meshes]
    items = []
    for i, mesh in enumerate(meshes):
        if not isinstance(mesh, (tuple, list)) or len(mesh) not in (2, 3):
            raise ValueError(f"meshes[{i}]: expected (vertices, faces) or (vertices, faces, colors), "
                             f"got {type(mesh).__name__} of length {len(mesh) if hasattr(mesh, '__len__') else '?'}")
        items.append((mesh[0], mesh[1], mesh[2] if len(mesh) == 3 else None))
    if not items:
        raise ValueError("meshes: expected at least one mesh, got none")
    return items


def _render(meshes, camera: PinholeCamera, depth_only: bool = False, smooth: bool = True):
    """Render; returns ``depth (H, W)`` or ``(color (H, W, 3) uint8, depth (H, W) float32)``."""
    pyrender = _pyrender()
    if not isinstance(camera, PinholeCamera):
        raise ValueError(f"camera: expected a PinholeCamera, got {type(camera).__name__}")
    scene = _scene(pyrender, _as_mesh_list(meshes), camera, lit=not depth_only, smooth=smooth)
    renderer = _renderer(camera.width, camera.height)
    flags = pyrender.RenderFlags.DEPTH_ONLY if depth_only else pyrender.RenderFlags.NONE
    try:
        return renderer.render(scene, flags=flags)
    except Exception as error:
        if isinstance(error, ValueError):
            raise
        raise _unavailable(error) from error


def _scaled_camera(camera: PinholeCamera, factor: int) -> PinholeCamera:
    """``camera`` with ``factor`` times the resolution (same field of view)."""
    return PinholeCamera(fx=camera.fx * factor, fy=camera.fy * factor,
                         cx=(camera.cx + 0.5) * factor - 0.5, cy=(camera.cy + 0.5) * factor - 0.5,
                         width=camera.width * factor, height=camera.height * factor,
                         R=camera.R, t=camera.t)


def _downsample_rgba(color: np.ndarray, covered: np.ndarray, factor: int) -> np.ndarray:
    """RGBA from averaging ``factor`` x ``factor`` blocks of an RGB render and its bool mask."""
    h, w = color.shape[0] // factor, color.shape[1] // factor
    rgb = np.where(covered[..., None], color, 0).astype(np.float32)  # premultiplied by the mask
    stacked = np.concatenate([rgb, covered[..., None].astype(np.float32)], axis=2)
    blocks = stacked.reshape(h, factor, w, factor, 4).mean(axis=(1, 3))
    coverage = blocks[..., 3:]
    straight = blocks[..., :3] / np.maximum(coverage, 1e-6)
    return np.concatenate([straight, coverage * 255.0], axis=2).round().clip(0, 255).astype(np.uint8)


def _with_background(rgba: np.ndarray, background) -> np.ndarray:
    """``rgba`` over ``background`` (None: keep transparent; a colour; or an (H, W, 3|4) image)."""
    if background is None:
        return rgba
    background = np.asarray(background)
    if background.ndim == 1:
        if background.shape not in ((3,), (4,)):
            raise ValueError(f"background: expected an RGB colour (3,), got shape {background.shape}")
        back = np.empty(rgba.shape[:2] + (3,), np.uint8)
        back[:] = _rgb255(background, "background")
    else:
        back = _to_rgb(background, "background")
        if back.shape[:2] != rgba.shape[:2]:
            raise ValueError(f"background: expected an image of shape {rgba.shape[:2]}, got {back.shape[:2]}")
    out = overlay(back, rgba, alpha=1.0)
    return np.concatenate([out, np.full(out.shape[:2] + (1,), 255, np.uint8)], axis=2)


def render_meshes(meshes: Sequence[tuple], camera: PinholeCamera, background=None,
                  supersample: int = 1, smooth: bool = True) -> np.ndarray:
    """Render several meshes into one image (e.g. two bodies side by side).

    Parameters
    ----------
    meshes : sequence of ``(vertices (V, 3), faces (F, 3))`` or ``(vertices, faces, colors)``
        World-space meshes; ``colors`` is None (skin colour), one RGB(A) colour, or per-vertex
        ``(V, 3|4)``; float in [0, 1] or uint8. Arrays may be numpy or torch.
    camera : PinholeCamera
    background : None, (3,) colour, or (H, W, 3|4) uint8 image
        None leaves empty pixels transparent (alpha 0, RGB 0); otherwise the render is
        composited over it and alpha is 255 everywhere.
    supersample : int
        Render at this many times the resolution and average down (anti-aliased edges and a
        fractional alpha at the silhouette); 1 gives a binary alpha.
    smooth : bool
        Interpolate vertex normals (bodies); False shades each face flat (boxes, low-poly
        meshes, per-face inspection).

    Returns
    -------
    (H, W, 4) uint8
        RGBA image, ``H, W = camera.height, camera.width``; alpha is 255 where a mesh covers
        the pixel (OSMesa has no alpha channel, so it is built from depth > 0).
    """
    if int(supersample) != supersample or supersample < 1:
        raise ValueError(f"supersample: expected a positive integer, got {supersample!r}")
    supersample = int(supersample)
    big = _scaled_camera(camera, supersample) if supersample > 1 else camera
    color, depth = _render(meshes, big, smooth=smooth)
    covered = depth > 0
    if supersample > 1:
        rgba = _downsample_rgba(color, covered, supersample)
    else:
        alpha = np.where(covered, 255, 0).astype(np.uint8)[..., None]
        rgba = np.concatenate([np.where(covered[..., None], color, 0).astype(np.uint8), alpha], axis=2)
    return _with_background(rgba, background)


def render_mesh(vertices, faces, camera: PinholeCamera, vertex_colors=None, color=SKIN_COLOR,
                background=None, supersample: int = 1, smooth: bool = True) -> np.ndarray:
    """Render one mesh, smooth-shaded, lit by a key light and a fill light.

    Parameters
    ----------
    vertices : (V, 3) array
        World-space vertices, metres (numpy or torch).
    faces : (F, 3) int array
    camera : PinholeCamera
    vertex_colors : (V, 3|4) array, optional
        Per-vertex sRGB colours, float in [0, 1] or uint8; override ``color``.
    color : (3,) colour
        Uniform colour when ``vertex_colors`` is None (default :data:`SKIN_COLOR`).
    background, supersample, smooth
        As in :func:`render_meshes`.

    Returns
    -------
    (H, W, 4) uint8
        RGBA image; alpha 255 on the mesh, 0 elsewhere (with ``background=None``).
    """
    colors = color if vertex_colors is None else vertex_colors
    return render_meshes([(vertices, faces, colors)], camera, background=background,
                         supersample=supersample, smooth=smooth)


def render_depth(vertices, faces, camera: PinholeCamera) -> np.ndarray:
    """Depth map of a mesh (or of several: pass a list of ``(vertices, faces)`` as ``vertices``).

    Parameters
    ----------
    vertices : (V, 3) array, or a sequence of ``(vertices, faces[, colors])``
        World-space vertices (then ``faces`` is the ``(F, 3)`` face array, else None).
    faces : (F, 3) int array or None
    camera : PinholeCamera

    Returns
    -------
    (H, W) float32
        Camera-frame depth ``Z`` (metres along the viewing direction) of the nearest surface,
        0 where no mesh covers the pixel; nonzero exactly where :func:`render_mesh`'s alpha is.
    """
    meshes = vertices if faces is None else [(vertices, faces)]
    return np.ascontiguousarray(_render(meshes, camera, depth_only=True), dtype=np.float32)


def visible_points(points, depth: np.ndarray, camera: PinholeCamera, tolerance: float = 0.01) -> np.ndarray:
    """Which points are not occluded, judged against a depth map from :func:`render_depth`.

    Parameters
    ----------
    points : (N, 3) array
        World points (e.g. joints or vertices).
    depth : (H, W) float array
        Depth map rendered from ``camera``.
    camera : PinholeCamera
    tolerance : float
        Metres a point may lie behind the rendered surface and still count as visible (points
        on the surface itself render at their own depth, up to rasterisation error).

    Returns
    -------
    (N,) bool
        True for points in front of the camera, inside the image, and either over empty
        background or no farther than ``depth + tolerance``.
    """
    points = _numpy(points, "points").astype(np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3), got {points.shape}")
    if depth.shape != (camera.height, camera.width):
        raise ValueError(f"depth: expected shape {(camera.height, camera.width)}, got {depth.shape}")
    cam = world_to_camera(points, camera)
    z = cam[:, 2]
    front = z > Z_NEAR
    safe_z = np.where(front, z, 1.0)
    cols = np.round(camera.fx * cam[:, 0] / safe_z + camera.cx)
    rows = np.round(camera.fy * cam[:, 1] / safe_z + camera.cy)
    inside = front & (cols >= 0) & (cols < camera.width) & (rows >= 0) & (rows < camera.height)
    surface = np.zeros(len(points))
    surface[inside] = depth[rows[inside].astype(int), cols[inside].astype(int)]
    return inside & ((surface <= 0) | (z <= surface + tolerance))


# ----------------------------------------------------------------------------------------------
# image helpers
# ----------------------------------------------------------------------------------------------

def _check_image(image, name: str, channels: tuple[int, ...]) -> np.ndarray:
    """``image`` as a uint8 array with one of ``channels`` (0 meaning a 2-D grey image)."""
    image = np.asarray(image)
    nch = 0 if image.ndim == 2 else (image.shape[2] if image.ndim == 3 else -1)
    if image.dtype != np.uint8 or nch not in channels:
        shapes = " or ".join("(H, W)" if c == 0 else f"(H, W, {c})" for c in channels)
        raise ValueError(f"{name}: expected a uint8 image of shape {shapes}, got {image.dtype} {image.shape}")
    return image


def _to_rgb(image, name: str = "image", background=(255, 255, 255)) -> np.ndarray:
    """A grey, RGB or RGBA uint8 image as RGB (RGBA composited over ``background``)."""
    image = _check_image(image, name, (0, 3, 4))
    if image.ndim == 2:
        return np.repeat(image[..., None], 3, axis=2)
    if image.shape[2] == 3:
        return image
    back = np.empty(image.shape[:2] + (3,), np.uint8)
    back[:] = np.asarray(background, np.uint8)
    return overlay(back, image, alpha=1.0)


def overlay(frame, rgba, alpha: float = 0.8) -> np.ndarray:
    """Blend a rendered RGBA image onto a frame.

    Parameters
    ----------
    frame : (H, W, 3) uint8
        Background image (e.g. a video frame).
    rgba : (H, W, 4) uint8
        Render whose alpha says where (and how much) it covers.
    alpha : float
        Opacity of the render in [0, 1], multiplied with its alpha channel.

    Returns
    -------
    (H, W, 3) uint8
    """
    frame = _check_image(frame, "frame", (3,))
    rgba = _check_image(rgba, "rgba", (4,))
    if frame.shape[:2] != rgba.shape[:2]:
        raise ValueError(f"rgba: expected the frame's size {frame.shape[:2]}, got {rgba.shape[:2]}")
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha: expected an opacity in [0, 1], got {alpha}")
    weight = rgba[..., 3:].astype(np.float32) * (alpha / 255.0)
    out = frame.astype(np.float32) * (1.0 - weight) + rgba[..., :3].astype(np.float32) * weight
    return np.round(out).clip(0, 255).astype(np.uint8)


def _rgb255(color, name: str) -> tuple[int, ...]:
    """A colour (uint8 / 0-255 ints, or floats in [0, 1]) as an RGB tuple of ints 0-255."""
    color = np.asarray(color)
    if color.shape not in ((3,), (4,)):
        raise ValueError(f"{name}: expected an RGB colour of shape (3,), got {color.shape}")
    if np.issubdtype(color.dtype, np.floating) and color.max() <= 1.0:
        color = np.round(color * 255)
    return tuple(int(c) for c in np.clip(color[:3], 0, 255))


def draw_keypoints(image, uv, conf=None, color=(255, 0, 0), radius: float = 3.0,
                   min_conf: float = 0.0) -> np.ndarray:
    """Draw keypoints (e.g. projected joints) as filled dots.

    Parameters
    ----------
    image : (H, W, 3|4) uint8
    uv : (K, 2) array
        Pixel coordinates ``(u, v)`` (u right, v down); NaN rows are skipped.
    conf : (K,) array, optional
        Confidences; keypoints with ``conf <= min_conf`` are skipped.
    color : RGB colour
        0-255 ints or floats in [0, 1].
    radius : float
        Dot radius in pixels.
    min_conf : float

    Returns
    -------
    (H, W, 3|4) uint8
        A copy of ``image`` with the dots (opaque where drawn).
    """
    from PIL import Image, ImageDraw

    image = _check_image(image, "image", (3, 4))
    uv = _numpy(uv, "uv").astype(np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"uv: expected shape (K, 2), got {uv.shape}")
    keep = np.all(np.isfinite(uv), axis=1)
    if conf is not None:
        conf = _numpy(conf, "conf").astype(np.float64).reshape(-1)
        if conf.shape != (len(uv),):
            raise ValueError(f"conf: expected shape ({len(uv)},), got {conf.shape}")
        keep &= conf > min_conf
    rgb = _rgb255(color, "color")
    fill = rgb + ((255,) if image.shape[2] == 4 else ())
    canvas = Image.fromarray(image.copy())
    draw = ImageDraw.Draw(canvas)
    for u, v in uv[keep]:
        draw.ellipse([u - radius, v - radius, u + radius, v + radius], fill=fill)
    return np.asarray(canvas).copy()


def _colormap(cmap):
    """A matplotlib colormap from a name or a Colormap."""
    import matplotlib

    if isinstance(cmap, str):
        if cmap not in matplotlib.colormaps:
            raise ValueError(f"cmap: expected a matplotlib colormap name, got {cmap!r}")
        return matplotlib.colormaps[cmap]
    return cmap


def colors_by_labels(labels, palette=None) -> np.ndarray:
    """Per-vertex colours from integer labels (e.g. body-part segmentation).

    Parameters
    ----------
    labels : (V,) int array
        Label per vertex; negative labels are "unlabelled" and get grey.
    palette : (N, 3) array, optional
        Colours (floats in [0, 1] or uint8), indexed by ``label % N``; default matplotlib's
        ``tab20``.

    Returns
    -------
    (V, 3) float32 in [0, 1]
    """
    labels = _numpy(labels, "labels")
    if labels.ndim != 1 or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"labels: expected an integer array of shape (V,), got {labels.dtype} {labels.shape}")
    if palette is None:
        palette = np.asarray(_colormap("tab20").colors)[:, :3]
    palette = _color01(palette, "palette")
    if palette.ndim != 2 or palette.shape[1] not in (3, 4) or len(palette) == 0:
        raise ValueError(f"palette: expected shape (N, 3), got {palette.shape}")
    colors = palette[np.mod(labels, len(palette)), :3]
    colors[labels < 0] = 0.5
    return colors.astype(np.float32)


def _value_range(values: np.ndarray, vmin, vmax) -> tuple[float, float]:
    """``(vmin, vmax)``, defaulting to the finite range of ``values``."""
    finite = values[np.isfinite(values)]
    vmin = float(finite.min()) if vmin is None and finite.size else (0.0 if vmin is None else float(vmin))
    vmax = float(finite.max()) if vmax is None and finite.size else (1.0 if vmax is None else float(vmax))
    if vmax < vmin:
        raise ValueError(f"vmin, vmax: expected vmin <= vmax, got {vmin} > {vmax}")
    return vmin, vmax


def colors_by_scalar(values, vmin=None, vmax=None, cmap="viridis") -> np.ndarray:
    """Per-vertex colours from a scalar (e.g. per-vertex error) through a colormap.

    Parameters
    ----------
    values : (V,) float array
    vmin, vmax : float, optional
        Values mapped to the first and last colormap colours (clipped beyond); default the
        finite minimum and maximum of ``values``.
    cmap : str or matplotlib Colormap

    Returns
    -------
    (V, 3) float32 in [0, 1]
        NaN values get grey.
    """
    values = _numpy(values, "values").astype(np.float64)
    if values.ndim != 1:
        raise ValueError(f"values: expected shape (V,), got {values.shape}")
    vmin, vmax = _value_range(values, vmin, vmax)
    span = vmax - vmin
    normalized = np.clip((values - vmin) / span, 0.0, 1.0) if span > 0 else np.zeros_like(values)
    colors = _colormap(cmap)(np.nan_to_num(normalized))[:, :3]
    colors[~np.isfinite(values)] = 0.5
    return colors.astype(np.float32)


def colorbar_image(vmin: float, vmax: float, cmap="viridis", label: str = "", height: int = 300,
                   width: int = 96) -> np.ndarray:
    """A vertical colour bar with ticks and a label, as an image.

    Parameters
    ----------
    vmin, vmax : float
        Range shown (as passed to :func:`colors_by_scalar`).
    cmap : str or matplotlib Colormap
    label : str
        Axis label (e.g. ``"error (mm)"``).
    height, width : int
        Image size in pixels.

    Returns
    -------
    (height, width, 3) uint8
        White background.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    if height < 40 or width < 40:
        raise ValueError(f"height, width: expected at least 40 px each, got {height} x {width}")
    vmin, vmax = _value_range(np.array([]), vmin, vmax)
    dpi = 100
    figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="white")
    canvas = FigureCanvasAgg(figure)
    bar_left = 0.12
    axes = figure.add_axes([bar_left, 0.06, 0.18, 0.88])
    mappable = ScalarMappable(norm=Normalize(vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1e-9),
                              cmap=_colormap(cmap))
    bar = figure.colorbar(mappable, cax=axes)
    bar.ax.tick_params(labelsize=8)
    if label:
        bar.set_label(label, fontsize=9)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def with_colorbar(image, vmin: float, vmax: float, cmap="viridis", label: str = "",
                  width: int = 96) -> np.ndarray:
    """``image`` (RGBA composited on white) with a colour bar of its height on the right.

    Returns
    -------
    (H, W + width, 3) uint8
    """
    rgb = _to_rgb(image)
    bar = colorbar_image(vmin, vmax, cmap=cmap, label=label, height=rgb.shape[0], width=width)
    return np.concatenate([rgb, bar[: rgb.shape[0]]], axis=1)


def _title_font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has a single bitmap font
        return ImageFont.load_default()


def side_by_side(images: Sequence, titles: Sequence[str] | None = None, pad: int = 4,
                 background=(255, 255, 255), title_size: int = 14) -> np.ndarray:
    """Images in a row (vertically centred), optionally with a title above each.

    Parameters
    ----------
    images : sequence of (H_i, W_i) or (H_i, W_i, 3|4) uint8
        RGBA images are composited over ``background``; heights may differ.
    titles : sequence of str, optional
        One per image.
    pad : int
        Pixels between images and around the row.
    background : RGB colour (0-255)
    title_size : int
        Font size of the titles in pixels.

    Returns
    -------
    (H, W, 3) uint8
    """
    from PIL import Image, ImageDraw

    if len(images) == 0:
        raise ValueError("images: expected at least one image, got none")
    if titles is not None and len(titles) != len(images):
        raise ValueError(f"titles: expected {len(images)} titles, got {len(titles)}")
    if pad < 0:
        raise ValueError(f"pad: expected a non-negative number of pixels, got {pad}")
    back = _rgb255(background, "background")
    rgbs = [_to_rgb(image, f"images[{i}]", back) for i, image in enumerate(images)]
    title_h = 0 if not titles else int(title_size * 1.5)
    height = max(image.shape[0] for image in rgbs) + title_h + 2 * pad
    width = sum(image.shape[1] for image in rgbs) + pad * (len(rgbs) + 1)
    canvas = np.empty((height, width, 3), np.uint8)
    canvas[:] = back
    x, anchors = pad, []
    for image in rgbs:
        y = pad + title_h + (height - 2 * pad - title_h - image.shape[0]) // 2
        canvas[y:y + image.shape[0], x:x + image.shape[1]] = image
        anchors.append(x + image.shape[1] / 2)
        x += image.shape[1] + pad
    if not titles:
        return canvas
    picture = Image.fromarray(canvas)
    draw, font = ImageDraw.Draw(picture), _title_font(title_size)
    ink = (0, 0, 0) if sum(back) > 382 else (255, 255, 255)
    for title, centre in zip(titles, anchors):
        draw.text((centre, pad + title_h / 2), str(title), fill=ink, font=font, anchor="mm")
    return np.asarray(picture).copy()


# ----------------------------------------------------------------------------------------------
# turntables and files
# ----------------------------------------------------------------------------------------------

def turntable(vertices, faces, n_views: int = 8, camera: PinholeCamera | None = None,
              vertex_colors=None, color=SKIN_COLOR, target=None, background=None,
              supersample: int = 1, smooth: bool = True) -> list[np.ndarray]:
    """Render a mesh from ``n_views`` cameras evenly spaced around the vertical axis.

    Parameters
    ----------
    vertices : (V, 3) array
    faces : (F, 3) int array
    n_views : int
        Number of frames; frame ``i`` is ``camera`` turned by ``360 * i / n_views`` degrees
        (see :func:`dexavatar.camera.orbit_camera`: toward the body's left first).
    camera : PinholeCamera, optional
        The first view; default ``front_camera(target=target)``.
    vertex_colors, color, background, supersample, smooth
        As in :func:`render_mesh`.
    target : (3,) array-like, optional
        A point on the turning axis; default the centre of the vertices' bounding box.

    Returns
    -------
    list of (H, W, 4) uint8
        RGBA frames.
    """
    if int(n_views) != n_views or n_views < 1:
        raise ValueError(f"n_views: expected a positive integer, got {n_views!r}")
    if target is None:
        points = _check_mesh(vertices, faces)[0]
        target = (points.min(axis=0) + points.max(axis=0)) / 2.0
    if camera is None:
        camera = front_camera(target=target)
    frames = []
    for i in range(int(n_views)):
        view = orbit_camera(360.0 * i / n_views, camera=camera, target=target)
        frames.append(render_mesh(vertices, faces, view, vertex_colors=vertex_colors, color=color,
                                  background=background, supersample=supersample, smooth=smooth))
    return frames


def _prepare_path(path) -> Path:
    path = Path(path).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def save_png(image, path) -> Path:
    """Write a uint8 image ``(H, W)``, ``(H, W, 3)`` or ``(H, W, 4)`` as PNG, creating folders."""
    from PIL import Image

    image = _check_image(image, "image", (0, 3, 4))
    path = _prepare_path(path)
    Image.fromarray(image).save(path, format="PNG")
    return path


def _frames_rgb(frames, background=(255, 255, 255)) -> np.ndarray:
    """``(N, H, W, 3)`` uint8 from a list of equally sized images (RGBA over ``background``)."""
    if len(frames) == 0:
        raise ValueError("frames: expected at least one frame, got none")
    rgbs = [_to_rgb(frame, f"frames[{i}]", background) for i, frame in enumerate(frames)]
    shapes = {frame.shape for frame in rgbs}
    if len(shapes) != 1:
        raise ValueError(f"frames: expected frames of one size, got sizes {sorted(shapes)}")
    return np.stack(rgbs)


def save_gif(frames, path, fps: float = 10.0, loop: int = 0, background=(255, 255, 255)) -> Path:
    """Write frames as an animated GIF (Pillow, always available); RGBA goes over ``background``.

    Parameters
    ----------
    frames : sequence of (H, W[, 3|4]) uint8, all the same size
    path : str or Path
    fps : float
        Frames per second (GIF stores whole hundredths of a second per frame).
    loop : int
        Number of loops, 0 for forever.
    """
    import imageio.v3 as iio

    if not fps > 0:
        raise ValueError(f"fps: expected a positive frame rate, got {fps}")
    stack = _frames_rgb(frames, background)
    path = _prepare_path(path)
    iio.imwrite(path, stack, extension=".gif", plugin="pillow", duration=1000.0 / fps, loop=loop)
    return path


def _even(stack: np.ndarray) -> np.ndarray:
    """Pad ``(N, H, W, 3)`` frames with edge pixels to even H and W (yuv420p needs them)."""
    pad_h, pad_w = stack.shape[1] % 2, stack.shape[2] % 2
    if pad_h or pad_w:
        stack = np.pad(stack, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    return stack


def save_video(frames, path, fps: float = 25.0, background=(255, 255, 255)) -> Path:
    """Write frames as a video: ``.gif`` through :func:`save_gif`, anything else (``.mp4``) via ffmpeg.

    MP4 needs the ``imageio-ffmpeg`` package (``pip install imageio-ffmpeg``); without it this
    raises RuntimeError. Frames are padded to even sizes for H.264 (yuv420p).
    """
    path = Path(path)
    if path.suffix.lower() == ".gif":
        return save_gif(frames, path, fps=fps, background=background)
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        raise RuntimeError(f"save_video: writing {path.suffix or 'video'} files needs ffmpeg through "
                           f"imageio-ffmpeg (`pip install imageio-ffmpeg`), which is not installed; "
                           f"save a GIF instead (save_gif or a .gif path)")
    import imageio.v2 as imageio

    stack = _even(_frames_rgb(frames, background))
    path = _prepare_path(path)
    with imageio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                            pixelformat="yuv420p", macro_block_size=2) as writer:
        for frame in stack:
            writer.append_data(frame)
    return path
