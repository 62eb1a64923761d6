"""Off-screen rendering of meshes (pyrender + OSMesa) and the image helpers the figures use.

Rendering is optional. ``import dexavatar.render`` never imports pyrender or OpenGL and never
fails; the first render call imports them and raises :class:`RenderUnavailable`, saying what to
install, when they are missing. Before anything else this package sets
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

# the backend sets PYOPENGL_PLATFORM before anything can import OpenGL: keep it first
from dexavatar.render.backend import RenderUnavailable, free_renderers  # isort: skip
from dexavatar.render.compose import (
    colorbar_image,
    colors_by_labels,
    colors_by_scalar,
    draw_keypoints,
    overlay,
    side_by_side,
    with_colorbar,
)
from dexavatar.render.files import save_gif, save_png, save_video
from dexavatar.render.scene import (
    SKIN_COLOR,
    Z_FAR,
    Z_NEAR,
    render_depth,
    render_mesh,
    render_meshes,
    rendering_available,
    visible_points,
)
from dexavatar.render.views import turntable, turntable_camera

__all__ = [
    "RenderUnavailable",
    "SKIN_COLOR",
    "Z_NEAR",
    "Z_FAR",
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
    "turntable_camera",
    "save_png",
    "save_gif",
    "save_video",
]

#: the modules, for a newcomer: backend (OpenGL / OSMesa), checks (inputs), scene (building and
#: rendering), views (turntables), compose (overlays, colour maps, panels), files (PNG / GIF / MP4)
