"""Image compositing: overlays of renders on frames, keypoints, colour maps and colour bars, titled
side-by-side panels (uint8 RGB / RGBA images, row 0 at the top)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dexavatar.render.checks import _check_image, _color01, _numpy, _rgb255

__all__ = ["overlay", "draw_keypoints", "colors_by_labels", "colors_by_scalar", "colorbar_image",
           "with_colorbar", "side_by_side"]

# image helpers
# ----------------------------------------------------------------------------------------------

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
