"""Scene building and rendering: meshes (with per-vertex colours) lit from the camera, rendered
to RGBA or depth, and which points the rendered surface hides."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dexavatar.camera import PinholeCamera, camera_to_opengl_pose, world_to_camera
from dexavatar.render.backend import RenderUnavailable, _free, _pyrender, _renderer, _unavailable
from dexavatar.render.checks import (
    SKIN_COLOR,
    _check_mesh,
    _numpy,
    _rgb255,
    _rgba_colors,
    _srgb_to_linear,
    _vertex_normals,
)
from dexavatar.render.compose import _to_rgb, overlay

__all__ = ["SKIN_COLOR", "Z_NEAR", "Z_FAR", "render_meshes", "render_mesh", "render_depth", "visible_points",
           "rendering_available"]

#: Clipping planes of the render camera, metres in front of the camera.
Z_NEAR, Z_FAR = 0.01, 100.0

#: Directional lights, relative to the camera: (degrees up, degrees right, intensity). A key
#: light from the upper left, a softer fill from the camera and a faint one from the right.
_LIGHTS = ((40.0, -35.0, 3.0), (0.0, 0.0, 1.0), (10.0, 60.0, 0.5))
_AMBIENT = 0.15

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
    # Written out, not roma: roma.euler_to_rotmat("YX", (right_deg, -up_deg)) (and
    # dexavatar.rotations') differs from pan @ tilt in float32 (one entry, third light), which
    # would change rendered pixels (the evaluation set's frames, committed figures); kept for that.
    a, b = np.radians(-up_deg), np.radians(right_deg)
    tilt = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    pan = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    pose = camera_pose.copy()
    pose[:3, :3] = camera_pose[:3, :3] @ pan @ tilt
    return pose


_ORDERED_SCENE: type | None = None


def _ordered_scene_class(pyrender) -> type:
    """A ``pyrender.Scene`` that gives the renderer its meshes and lights in the order they were added.

    pyrender keeps them in sets, which iterate in the order of the nodes' memory addresses; the
    shader sums the lights in that order (and draws the meshes in it), so float rounding moved a
    few pixels by one intensity level from one run to the next (docs/decisions.md)."""
    global _ORDERED_SCENE
    if _ORDERED_SCENE is None:

        class OrderedScene(pyrender.Scene):
            def __init__(self, *args, **kwargs):
                self._added: dict = {}  # every node ever added, in order (a dict keeps insertion order)
                super().__init__(*args, **kwargs)

            def add_node(self, node, parent_node=None):
                super().add_node(node, parent_node)
                self._added[node] = None

            @property
            def mesh_nodes(self):
                return [n for n in self._added if n in self._mesh_nodes]

            @property
            def light_nodes(self):
                lights = self._point_light_nodes | self._spot_light_nodes | self._directional_light_nodes
                return [n for n in self._added if n in lights]

        _ORDERED_SCENE = OrderedScene
    return _ORDERED_SCENE


def _scene(pyrender, meshes, camera: PinholeCamera, lit: bool = True, smooth: bool = True):
    """A pyrender Scene holding ``meshes``, the camera and (if ``lit``) the :data:`_LIGHTS`, which
    renders them in that order (:func:`_ordered_scene_class`)."""
    scene = _ordered_scene_class(pyrender)(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[_AMBIENT] * 3)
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


_AVAILABLE: bool | None = None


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
