"""Read a video (file or folder of frames) into memory, and write one.

:func:`read_frames` returns ``(frames (T, H, W, 3) uint8 RGB, fps)``. Sources:

- a video file (anything ffmpeg reads: .mp4, .mov, .avi, .mkv, .webm, ...), decoded through
  imageio-ffmpeg (in the kit's main environment);
- a folder of images (.png, .jpg, .jpeg, .bmp, .tif, .tiff, .webp), read in the order of the
  frame number in each name (the last integer: ``frame_2`` before ``frame_10``, whatever the
  prefix; a name without a number or two images of one number is an error); all must have the
  same size; its fps is ``folder_fps``;
- a single image file (one frame).

Orientation metadata is applied before anything else sees the pixels, and reported by
:func:`read_frames` with ``return_info=True`` (``info["orientation"]``):

- images: the EXIF ``Orientation`` tag (0x0112; values 2-8 flip and / or turn the stored pixels,
  e.g. 6 = "rotate 90 degrees clockwise to display", what portrait phone photos carry) is applied
  with Pillow's ``ImageOps.exif_transpose`` (Pillow documentation, ``PIL.ImageOps``);
- videos: phone videos store upright-ness as a display matrix / ``rotate`` tag. The ffmpeg
  that imageio-ffmpeg runs rotates the decoded frames by it (ffmpeg's ``-autorotate``, on by
  default); the tag itself is read with OpenCV (``cv2.CAP_PROP_ORIENTATION_META``, degrees,
  OpenCV's videoio documentation) and the frame size checked against the stored size. Where the
  decoder did not turn a 90 / 270 degree clip (the frames keep the stored width x height), the
  frames are turned here.

Every problem with the input (missing path, empty folder, corrupt or unsupported file, images
of different sizes, no frames) raises :class:`VideoInputError`, a ``ValueError`` whose message
names the file and says what to do; no decoder traceback escapes.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dexavatar.io.detections import DetectionFormatError, order_by_frame_number
from dexavatar.render import save_video

__all__ = ["VideoInputError", "IMAGE_SUFFIXES", "EXIF_ORIENTATION", "read_frames", "write_video",
           "image_orientation", "video_rotation"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


class VideoInputError(ValueError):
    """A video or frame folder that cannot be read; the message names it and says what to do."""


def _as_rgb(image: np.ndarray, where) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        if np.issubdtype(image.dtype, np.integer) and image.max(initial=0) > 255:  # 16-bit images
            image = (image / 257.0).round()
        image = np.clip(image, 0, 255).astype(np.uint8)
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (1, 3, 4):
        raise VideoInputError(f"{where}: expected an RGB image, got an array of shape {image.shape}")
    if image.shape[2] == 1:
        image = np.repeat(image, 3, axis=2)
    return np.ascontiguousarray(image[..., :3])


def _check_args(max_frames, stride):
    if max_frames is not None and (int(max_frames) != max_frames or max_frames < 1):
        raise ValueError(f"max_frames: expected a positive integer or None, got {max_frames!r}")
    if int(stride) != stride or stride < 1:
        raise ValueError(f"stride: expected a positive integer, got {stride!r}")


def _progress(iterable, total, desc, enabled):
    if not enabled:
        return iterable
    from tqdm.auto import tqdm

    return tqdm(iterable, total=total, desc=desc, unit="frame", leave=False)


#: EXIF Orientation values (TIFF/EXIF tag 0x0112) -> what they mean
EXIF_ORIENTATION = {1: "upright", 2: "mirrored", 3: "rotated 180", 4: "flipped vertically",
                    5: "mirrored, rotated 90 counter-clockwise", 6: "rotated 90 clockwise",
                    7: "mirrored, rotated 90 clockwise", 8: "rotated 90 counter-clockwise"}


def image_orientation(path) -> int:
    """The EXIF Orientation tag of an image file (1 when absent or unreadable)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            value = im.getexif().get(0x0112, 1)
    except Exception:
        return 1
    try:
        value = int(value)
    except (TypeError, ValueError):
        return 1
    return value if value in EXIF_ORIENTATION else 1


def _read_image(path: Path, info: dict | None = None) -> np.ndarray:
    from PIL import Image, ImageOps, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            stored = im.size
            orientation = int(im.getexif().get(0x0112, 1) or 1)
            im = ImageOps.exif_transpose(im)  # the EXIF Orientation applied (a copy); None-safe since Pillow 9
            if info is not None:
                info.setdefault("orientation", {"kind": "exif", "exif_orientation": orientation,
                                                "meaning": EXIF_ORIENTATION.get(orientation, "unknown"),
                                                "applied": orientation not in (0, 1),
                                                "stored_size": list(stored), "size": list(im.size)})
            im = im.convert("RGB") if im.mode not in ("RGB", "L", "I;16", "I") else im
            return _as_rgb(np.asarray(im), path)
    except (UnidentifiedImageError, OSError, ValueError) as e:
        raise VideoInputError(f"{path}: not a readable image ({type(e).__name__}: {e}); "
                              f"re-save it as PNG or JPEG, or remove it from the folder") from None


def _read_folder(folder: Path, max_frames, stride, progress, folder_fps, info=None):
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    if files:
        try:
            files, _numbers = order_by_frame_number(files, folder, what="images")
        except DetectionFormatError as e:
            raise VideoInputError(str(e)) from None
    if not files:
        others = sorted(p.name for p in folder.iterdir())[:5]
        hint = f" (it holds {', '.join(others)}{', ...' if len(others) == 5 else ''})" if others else " (it is empty)"
        raise VideoInputError(f"{folder}: no image frames ({', '.join(IMAGE_SUFFIXES)}) in this folder{hint}; "
                              f"pass a video file, or a folder of frames such as one written by "
                              f"`ffmpeg -i clip.mp4 {folder}/frame_%06d.png`")
    files = files[::stride]
    if max_frames is not None:
        files = files[:max_frames]
    frames = []
    for path in _progress(files, len(files), f"reading {folder.name}", progress):
        image = _read_image(path, info)
        if frames and image.shape != frames[0].shape:
            raise VideoInputError(f"{path}: size {image.shape[1]}x{image.shape[0]} differs from the first frame "
                                  f"{files[0].name} ({frames[0].shape[1]}x{frames[0].shape[0]}); all frames of a "
                                  f"folder must have the same size (resize them, or split the folder)")
        frames.append(image)
    return np.stack(frames), float(folder_fps)


def video_rotation(path) -> float | None:
    """The rotation tag of a video file in degrees (OpenCV's ``CAP_PROP_ORIENTATION_META``:
    0, 90, 180 or 270), or None when OpenCV cannot open it / does not know the property."""
    try:
        import cv2
    except ImportError:
        return None
    prop = getattr(cv2, "CAP_PROP_ORIENTATION_META", None)
    if prop is None:
        return None
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return None
        value = float(cap.get(prop))
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    finally:
        cap.release()
    return (value % 360.0, size) if np.isfinite(value) else None


def _read_video(path: Path, max_frames, stride, progress, info=None):
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the plugin's binary)
    except ImportError:
        raise VideoInputError(f"{path}: reading video files needs imageio and imageio-ffmpeg "
                              f"(`pip install imageio imageio-ffmpeg`, part of `make setup`), or extract "
                              f"the frames to a folder of PNGs and pass the folder") from None
    hint = ("check that the file plays (e.g. `ffprobe FILE`), re-encode it "
            "(`ffmpeg -i FILE -c:v libx264 -pix_fmt yuv420p out.mp4`), or extract its frames to a "
            "folder of PNGs and pass the folder")
    not_video = _not_a_video(path)
    if not_video:
        raise VideoInputError(f"{path}: {not_video}, not a video; pass the video file itself (.mp4, .mov, ...) or a "
                              "folder of its frames")
    frames = []
    fps = None
    try:
        import warnings

        with warnings.catch_warnings():  # imageio-ffmpeg warns when ffmpeg's autorotation changes the size
            warnings.simplefilter("ignore")
            reader = imageio.get_reader(path, format="FFMPEG")
    except Exception as e:  # imageio raises OSError / RuntimeError / IndexError depending on the damage
        raise VideoInputError(f"{path}: not a readable video ({type(e).__name__}: {_short(e)}); "
                              f"{hint.replace('FILE', str(path))}") from None
    try:
        meta = reader.get_meta_data()
        fps = float(meta.get("fps") or 0.0) or None
        total = None
        duration = meta.get("duration")
        if fps and duration and np.isfinite(duration):
            total = int(round(fps * duration))
            total = -(-total // stride)
            if max_frames is not None:
                total = min(total, max_frames)
        iterator = _progress(enumerate(reader), total, f"reading {path.name}", progress)
        for i, frame in iterator:
            if i % stride:
                continue
            frames.append(_as_rgb(frame, path))
            if max_frames is not None and len(frames) >= max_frames:
                break
    except VideoInputError:
        raise
    except Exception as e:
        if not frames:
            raise VideoInputError(f"{path}: cannot decode the video ({type(e).__name__}: {_short(e)}); "
                                  f"{hint.replace('FILE', str(path))}") from None
        # a truncated file: keep the frames decoded so far (ffmpeg does the same)
    finally:
        try:
            reader.close()
        except Exception:
            pass
    if not frames:
        raise VideoInputError(f"{path}: the video has no frames; {hint.replace('FILE', str(path))}")
    frames = np.stack(frames)
    rot = video_rotation(path)
    rotation, stored = (rot if rot is not None else (None, None))
    applied_here = False
    if rotation is not None and int(round(rotation)) % 180 == 90 and stored is not None and stored[0] != stored[1] \
            and frames.shape[2] == stored[0] and frames.shape[1] == stored[1]:
        # the decoder kept the stored (unturned) size: turn the frames to display orientation
        # (the tag is the clockwise angle to display, as ffmpeg's `rotate`)
        frames = np.ascontiguousarray(np.rot90(frames, k=-1 if int(round(rotation)) == 90 else 1, axes=(1, 2)))
        applied_here = True
    if info is not None:
        info["orientation"] = {"kind": "video_rotation", "rotation_deg": rotation,
                               "stored_size": list(stored) if stored else None,
                               "size": [int(frames.shape[2]), int(frames.shape[1])],
                               "applied": bool(rotation) if rotation is not None else False,
                               "applied_by": (None if not rotation else ("dexavatar" if applied_here else "ffmpeg"))}
    return frames, float(fps or 25.0)


def _not_a_video(path: Path) -> str | None:
    """What ``path`` holds when it plainly cannot be a video (nothing, or text), else None: ffmpeg's
    message for both ("no moov atom": a recording cut off) would send the user looking for a camera fault."""
    with open(path, "rb") as f:
        head = f.read(512)
    if not head:
        return "an empty file (0 bytes)"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:  # binary: a container, or a damaged one (ffmpeg says which)
        return None
    if "\0" in text or not text.strip() or not all(c.isprintable() or c.isspace() for c in text):
        return None
    return f"a text file (it starts {' '.join(text.split())[:40]!r})"


def _short(e: BaseException, n: int = 200) -> str:
    text = " ".join(str(e).split())
    return text if len(text) <= n else text[: n - 3] + "..."


def read_frames(source, max_frames: int | None = None, stride: int = 1, progress: bool = True,
                folder_fps: float = 25.0, return_info: bool = False):
    """Read a video file, a folder of frames or one image into memory.

    Parameters
    ----------
    source : str or Path
        Video file, folder of images, or image file.
    max_frames : int, optional
        Keep at most this many frames (after ``stride``).
    stride : int
        Keep every ``stride``-th frame (the returned fps is divided by it).
    progress : bool
        Show a tqdm progress bar.
    folder_fps : float
        Frame rate reported for folders and single images (they carry none).
    return_info : bool
        Also return ``info``: ``{"kind": "video" | "frames" | "image", "orientation": {...}}``
        (module doc: the EXIF orientation of the (first) image, or the video's rotation tag, and
        whether it was applied).

    Returns
    -------
    frames : (T, H, W, 3) uint8
        RGB frames.
    fps : float
        Frames per second of the returned frames (the file's rate / ``stride``; 25 when a
        video file does not say).
    info : dict
        Only with ``return_info=True``.

    Raises
    ------
    VideoInputError
        Missing path, empty folder, unreadable or corrupt file, mixed frame sizes, no frames.
    """
    _check_args(max_frames, stride)
    path = Path(source).expanduser()
    if not path.exists():
        raise VideoInputError(f"{path}: no such file or folder; pass a video file (.mp4, .mov, ...) "
                              f"or a folder of frames (.png / .jpg)")
    info: dict = {}
    if path.is_dir():
        info["kind"] = "frames"
        frames, fps = _read_folder(path, max_frames, stride, progress, folder_fps, info)
        fps = fps / stride
    elif path.suffix.lower() in IMAGE_SUFFIXES:
        info["kind"] = "image"
        frames, fps = _read_image(path, info)[None], float(folder_fps)
    else:
        info["kind"] = "video"
        frames, fps = _read_video(path, max_frames, stride, progress, info)
        fps = fps / stride
    return (frames, fps, info) if return_info else (frames, fps)


def write_video(frames, path, fps: float = 25.0) -> Path:
    """Write frames ((T, H, W, 3|4) uint8, or a list) as .mp4 (H.264) or .gif; returns the path.

    Thin wrapper over :func:`dexavatar.render.save_video` (odd sizes are padded by one pixel).
    """
    if len(frames) == 0:
        raise ValueError(f"write_video: no frames to write to {path}")
    return save_video(list(frames) if not isinstance(frames, np.ndarray) else frames, path, fps=fps)
