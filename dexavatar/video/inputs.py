"""What ``dexavatar fit-video`` reads: a video, an image folder, one image, or keypoints only (a
``.pose`` file, an OpenPose / MMPose / COCO-WholeBody JSON file or folder), as frames and 2D keypoints."""
from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dexavatar.io.detections import (
    Keypoints2D,
    check_keypoint_range,
    is_openpose_json,
    load_coco_wholebody,
    load_mmpose_wholebody,
    load_openpose_file,
    load_openpose_folder,
    load_sapiens_json,
    openpose_to_coco_wholebody,
)
from dexavatar.video.detect import DetectorUnavailable, detect_holistic
from dexavatar.video.hands import recover_hands
from dexavatar.video.io import IMAGE_SUFFIXES, _check_args, read_frames
from dexavatar.video.pose_file import _read, load_pose_file
from dexavatar.video.report import DictReads

__all__ = ['load_video_input', 'KEYPOINT_SUFFIXES', 'VideoInput']

KEYPOINT_SUFFIXES = (".pose", ".json")


@dataclass
class VideoInput(DictReads):
    """What :func:`load_video_input` read: ``frames`` (T, H, W, 3) uint8 or None for keypoints
    only, ``keypoints`` (COCO-WholeBody, ``image_size`` set), ``fps``, ``kind`` (``"video"``,
    ``"frames"``, ``"image"``, ``"keypoints"`` or ``"<kind>+keypoints"`` for frames with a
    keypoint file), the seconds of reading and of detection, ``orientation`` (the input's
    orientation metadata, or None), ``hands`` (the hand fallback's report, or None) and
    ``offimage_frames`` (frame numbers whose far off-image points were dropped). Its items read
    as a dict's too (``inp["keypoints"]``)."""

    frames: np.ndarray | None
    keypoints: Keypoints2D
    fps: float
    kind: str
    seconds_read: float
    seconds_detect: float
    orientation: dict | None = None
    hands: dict | None = None
    offimage_frames: list[int] = field(default_factory=list)


def _keypoints_only(path: Path) -> bool:
    if path.is_file():
        return path.suffix.lower() in KEYPOINT_SUFFIXES
    if path.is_dir():
        has_json = any(p.suffix.lower() == ".json" for p in path.iterdir() if p.is_file())
        has_images = any(p.suffix.lower() in IMAGE_SUFFIXES for p in path.iterdir() if p.is_file())
        return has_json and not has_images
    return False


def _load_keypoint_file(path: Path, image_size):
    if path.suffix.lower() == ".pose":
        kp = load_pose_file(path, image_size=image_size)
        fps = None
        try:
            fps = float(_read(path).body.fps) or None
        except Exception:
            pass
        return kp, fps
    if path.is_dir() and any(path.glob("*_keypoints.json")):
        op = load_openpose_folder(path, image_size=image_size)
        xy, conf = openpose_to_coco_wholebody(op)
        return Keypoints2D(xy, conf, "coco_wholebody", op.image_size, str(path), op.frame_ids), None
    if path.is_file():
        if is_openpose_json(path):
            return load_openpose_file(path, image_size=image_size), None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"{path}: not a readable JSON file ({type(e).__name__}: {e})") from None
        if isinstance(data, dict) and isinstance(data.get("annotations"), list):
            return _load_coco_clip(path, data, image_size), None
        if isinstance(data, list) or (isinstance(data, dict) and "instance_info" in data and
                                      isinstance(data["instance_info"], list) and data["instance_info"]
                                      and "frame_id" in data["instance_info"][0]):
            return load_mmpose_wholebody(path, image_size=image_size), None
    return load_sapiens_json(path, image_size=image_size), None


def _load_coco_clip(path: Path, data: dict, image_size) -> Keypoints2D:
    """A COCO-WholeBody annotation file as a clip: its images are the frames, in image-id order,
    with one signer annotated in each; the image size from ``images`` when they all share one."""
    kp = load_coco_wholebody(path)
    try:
        image_ids = [int(a["image_id"]) for a in data["annotations"]]
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{path}: every COCO annotation needs a whole-number 'image_id' (the frame it belongs "
                         "to)") from None
    repeated = sorted({i for i in image_ids if image_ids.count(i) > 1})
    if repeated:
        raise ValueError(f"{path}: image {repeated[0]} has {image_ids.count(repeated[0])} person annotations; "
                         "fit-video fits one signer a frame, so keep one annotation per image (the signer's)")
    sizes = {(im.get("width"), im.get("height")) for im in data.get("images") or [] if isinstance(im, dict)}
    size = image_size or (next(iter(sizes)) if len(sizes) == 1 and None not in next(iter(sizes)) else None)
    order = np.argsort(image_ids, kind="stable")
    return Keypoints2D(kp.xy[order], kp.conf[order], "coco_wholebody", size, str(path),
                       [image_ids[i] for i in order])


def load_video_input(source, max_frames: int | None = None, stride: int = 1, image_size=None,
                     fps: float | None = None, progress: bool = True, keypoints=None,
                     hand_fallback: bool = True, offimage_keypoints: str = "error") -> VideoInput:
    """Read ``source`` and detect (or load) its COCO-WholeBody keypoints.

    ``source`` may be one image (.jpg, .png, ...: a one-frame video, its EXIF orientation
    applied; MediaPipe runs in its still-image mode), and ``keypoints`` a keypoint file for the
    frames instead of MediaPipe (an OpenPose ``*_keypoints.json`` for one image, or any keypoint
    input fit_video reads, with as many frames). ``hand_fallback``: MediaPipe Hands where
    Holistic found no hand (:func:`dexavatar.video.hands.recover_hands`). ``offimage_keypoints``:
    keypoints far outside the image (a broken file, the wrong units) are checked as ``dexavatar
    fit`` checks them (:func:`~dexavatar.io.detections.check_keypoint_range`): ``"error"``
    (default) fails naming the frame, ``"drop"`` gives them confidence 0 (the frame numbers in
    ``"offimage_frames"``).

    Returns a :class:`VideoInput`.
    Raises ValueError / FileNotFoundError with a one-line message for every input problem
    (missing path, corrupt file, no image size for keypoints, keypoints far off the image,
    mediapipe missing).
    """
    if offimage_keypoints not in ("error", "drop"):
        raise ValueError(f"offimage_keypoints must be 'error' or 'drop', got {offimage_keypoints!r}")
    out = _read_input(source, max_frames, stride, image_size, fps, progress, keypoints, hand_fallback)
    kp = out.keypoints
    ids = list(kp.frame_ids) if len(kp.frame_ids) == kp.num_frames else list(range(kp.num_frames))
    kp.conf, rows = check_keypoint_range(kp.xy, kp.conf, kp.image_size, frame_ids=ids,
                                         source=f"keypoints of {kp.source}", drop=offimage_keypoints == "drop")
    return dataclasses.replace(out, offimage_frames=[int(ids[r]) for r in rows])


def _read_input(source, max_frames, stride, image_size, fps, progress, keypoints, hand_fallback) -> VideoInput:
    """:func:`load_video_input` before the range check."""
    _check_args(max_frames, stride)
    path = Path(source).expanduser()
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file or folder; pass a video file (.mp4, .mov, ...), a folder "
                                f"of frames, a .pose file or a folder of keypoint JSON files")
    if image_size is not None:
        image_size = (int(image_size[0]), int(image_size[1]))
    t0 = time.perf_counter()
    if keypoints is None and _keypoints_only(path):
        kp, file_fps = _load_keypoint_file(path, image_size)
        if image_size is not None:
            kp.image_size = image_size
        if kp.image_size is None:
            raise ValueError(f"{path}: the keypoint file does not record the image size; give it "
                             f"(fit_video(..., image_size=(W, H)) or --image-size WxH)")
        keep = np.arange(kp.num_frames)[::stride]
        if max_frames is not None:
            keep = keep[:max_frames]
        kp = Keypoints2D(kp.xy[keep], kp.conf[keep], kp.layout, kp.image_size, kp.source,
                         [kp.frame_ids[i] for i in keep])
        rate = float(fps or file_fps or 25.0) / (1 if fps else stride)
        return VideoInput(None, kp, rate, "keypoints", time.perf_counter() - t0, 0.0)
    frames, rate, info = read_frames(path, max_frames=max_frames, stride=stride, progress=progress, return_info=True)
    kind = info["kind"]
    t1 = time.perf_counter()
    H, W = frames.shape[1:3]
    if isinstance(keypoints, Keypoints2D):  # already detected (e.g. a cache of earlier detections)
        kp, kpath = keypoints, Path(str(keypoints.source or "keypoints"))
        kp = Keypoints2D(kp.xy, kp.conf, kp.layout, kp.image_size, kp.source, list(kp.frame_ids))
    elif keypoints is not None:
        kpath = Path(keypoints).expanduser()
        if not kpath.exists():
            raise FileNotFoundError(f"{kpath}: no such keypoint file")

        if is_openpose_json(kpath):
            kp = load_openpose_file(kpath, image_size=(W, H))
        else:
            kp, _ = _load_keypoint_file(kpath, (W, H))
    if keypoints is not None:
        if kp.image_size is not None and tuple(kp.image_size) != (W, H):
            raise ValueError(f"{kpath}: the keypoints are for a {kp.image_size[0]}x{kp.image_size[1]} image, "
                             f"{path} is {W}x{H} (after its orientation metadata); pass the matching image")
        kp.image_size = (W, H)
        if kp.num_frames != len(frames):
            raise ValueError(f"{kpath}: {kp.num_frames} keypoint frames for the {len(frames)} frames of {path}")
        kp.source = str(kpath)
        return VideoInput(frames, kp, float(fps or rate), f"{kind}+keypoints", t1 - t0, 0.0,
                          orientation=info.get("orientation"))

    try:
        kp, raw = detect_holistic(frames, progress=progress, return_raw=True, static_image_mode=len(frames) == 1)
        hands = None
        if hand_fallback:
            kp, hands = recover_hands(frames, kp, raw, progress=progress)
    except DetectorUnavailable as e:
        raise ValueError(str(e)) from None
    kp.source = str(path)
    return VideoInput(frames, kp, float(fps or rate), kind, t1 - t0, time.perf_counter() - t1,
                      orientation=info.get("orientation"), hands=hands)


# ------------------------------------------------------------------------------ initialisation
