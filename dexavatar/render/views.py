"""Camera views of a mesh: the turntable (one render per view around the body)."""
from __future__ import annotations

import numpy as np

from dexavatar.camera import PinholeCamera, front_camera, orbit_camera, project
from dexavatar.render.checks import _check_mesh
from dexavatar.render.scene import SKIN_COLOR, render_mesh

__all__ = ["turntable", "turntable_camera"]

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



def turntable_camera(vertices, n_views: int = 8, width: int = 320, height: int = 480, fill: float = 0.92,
                     target=None) -> tuple[PinholeCamera, np.ndarray]:
    """``(camera, target)`` for :func:`turntable` that keeps the whole mesh in every one of the
    ``n_views`` views: a front camera on the vertical axis through ``target`` (default the centre
    of the vertices' bounding box), its focal length set so that the mesh, turned to every view,
    spans at most ``fill`` of the image (an arm reaching toward the camera looks bigger)."""
    import dataclasses

    points = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    target = (points.min(axis=0) + points.max(axis=0)) / 2.0 if target is None else np.asarray(target, np.float64)
    n = max(int(n_views), 1)
    start = front_camera(width=width, height=height, target=target, extent=1.6 * (float(np.ptp(points[:, 1])) or 1.0))
    reach = 1e-9  # the farthest projected point, as a share of the half image, over all views
    for i in range(n):
        uv = np.asarray(project(points, orbit_camera(360.0 * i / n, camera=start, target=target)))
        reach = max(reach, float(np.abs(uv[:, 0] - start.cx).max() / (width / 2)),
                    float(np.abs(uv[:, 1] - start.cy).max() / (height / 2)))
    scale = fill / reach
    return dataclasses.replace(start, fx=start.fx * scale, fy=start.fy * scale), target
