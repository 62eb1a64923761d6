"""Image and video files: PNG, animated GIF, MP4."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from dexavatar.render.checks import _check_image
from dexavatar.render.compose import _to_rgb

__all__ = ["save_png", "save_gif", "save_video"]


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
