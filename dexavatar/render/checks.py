"""Input checks and conversions shared by the renderer and the compositing: arrays from numpy /
torch / sequences, meshes, colours (sRGB floats or uint8), images."""
from __future__ import annotations

import numpy as np

#: Default mesh colour (sRGB, 0-1): a light skin tone.
SKIN_COLOR = (0.87, 0.72, 0.62)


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


def _check_image(image, name: str, channels: tuple[int, ...]) -> np.ndarray:
    """``image`` as a uint8 array with one of ``channels`` (0 meaning a 2-D grey image)."""
    image = np.asarray(image)
    nch = 0 if image.ndim == 2 else (image.shape[2] if image.ndim == 3 else -1)
    if image.dtype != np.uint8 or nch not in channels:
        shapes = " or ".join("(H, W)" if c == 0 else f"(H, W, {c})" for c in channels)
        raise ValueError(f"{name}: expected a uint8 image of shape {shapes}, got {image.dtype} {image.shape}")
    return image


def _rgb255(color, name: str) -> tuple[int, ...]:
    """A colour (uint8 / 0-255 ints, or floats in [0, 1]) as an RGB tuple of ints 0-255."""
    color = np.asarray(color)
    if color.shape not in ((3,), (4,)):
        raise ValueError(f"{name}: expected an RGB colour of shape (3,), got {color.shape}")
    if np.issubdtype(color.dtype, np.floating) and color.max() <= 1.0:
        color = np.round(color * 255)
    return tuple(int(c) for c in np.clip(color[:3], 0, 255))
