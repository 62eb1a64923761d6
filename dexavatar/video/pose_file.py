"""``.pose`` files of the ``pose-format`` package -> COCO-WholeBody 133 :class:`Keypoints2D`.

``pose-format`` (sign-language-processing/pose; in environment.txt) stores poses as
a header of named components, each a list of named points, and a body of
``data (frames, people, points, dims)`` (a masked array) with ``confidence (frames, people,
points)``. Two layouts are read, recognised by their component names:

- MediaPipe Holistic (``pose_format.utils.holistic``, what ``video_to_pose`` writes):
  ``POSE_LANDMARKS`` (33 PoseLandmark names), ``FACE_LANDMARKS``, ``LEFT_HAND_LANDMARKS``,
  ``RIGHT_HAND_LANDMARKS`` (21 HandLandmark names), optionally ``POSE_WORLD_LANDMARKS``
  (ignored). Mapped as :func:`dexavatar.video.detect.holistic_to_coco` does (same left/right:
  the person's), and like it, coordinates are shifted by -0.5 px (MediaPipe's normalised
  coordinates times the image size put 0 at the image edge; the kit puts 0 at the first pixel
  centre). The face stays at confidence 0.
- OpenPose (``pose_format.utils.openpose``): ``pose_keypoints_2d`` (BODY25 names: Nose, Neck,
  RShoulder, ...), ``face_keypoints_2d`` (70: the 68 dlib points + 2 pupils),
  ``hand_left_keypoints_2d``, ``hand_right_keypoints_2d`` (21, COCO-WholeBody's order).
  Body and feet by name, face 0-67 -> COCO 23-90, coordinates as stored.

Body points are looked up by name, so files whose components were reduced
(``pose.get_components``) still map. Masked, NaN or zero-confidence points get confidence 0.
Several people: per frame, the one with the highest mean confidence. A file without both hand
components, or of another layout, raises :class:`DetectionFormatError` naming the file and the
components it has.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dexavatar.io.detections import NUM_COCO_WHOLEBODY, DetectionFormatError, Keypoints2D
from dexavatar.video.detect import INSTALL_HINT, LEFT_HAND_START, POSE33_TO_COCO, RIGHT_HAND_START

__all__ = ["load_pose_file", "HOLISTIC_COMPONENTS", "OPENPOSE_COMPONENTS", "BODY25_TO_COCO"]

HOLISTIC_COMPONENTS = ("POSE_LANDMARKS", "FACE_LANDMARKS", "LEFT_HAND_LANDMARKS", "RIGHT_HAND_LANDMARKS")
OPENPOSE_COMPONENTS = ("pose_keypoints_2d", "face_keypoints_2d", "hand_left_keypoints_2d", "hand_right_keypoints_2d")
#: COCO-WholeBody index -> OpenPose BODY25 point name (as in pose_format.utils.openpose.BODY_POINTS).
BODY25_TO_COCO = {
    0: "Nose", 1: "LEye", 2: "REye", 3: "LEar", 4: "REar", 5: "LShoulder", 6: "RShoulder",
    7: "LElbow", 8: "RElbow", 9: "LWrist", 10: "RWrist", 11: "LHip", 12: "RHip", 13: "LKnee",
    14: "RKnee", 15: "LAnkle", 16: "RAnkle", 17: "LBigToe", 18: "LSmallToe", 19: "LHeel",
    20: "RBigToe", 21: "RSmallToe", 22: "RHeel",
}
FACE_START = 23


def _read(path: Path):
    try:
        from pose_format import Pose
    except ImportError as e:
        raise DetectionFormatError(f"{path}: reading .pose files needs the pose-format package ({e}); "
                                   f"{INSTALL_HINT}") from None
    if not path.is_file():
        raise DetectionFormatError(f"{path}: no such file")
    try:
        return Pose.read(path.read_bytes())
    except Exception as e:  # pose-format raises struct.error / ValueError / IndexError on damage
        raise DetectionFormatError(f"{path}: not a readable .pose file ({type(e).__name__}: {e})") from None


def _best_person(data: np.ndarray, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, P, N, D), (T, P, N) -> the person with the highest mean confidence per frame."""
    if data.shape[1] == 1:
        return data[:, 0], conf[:, 0]
    best = np.nan_to_num(conf).mean(axis=2).argmax(axis=1)
    t = np.arange(len(data))
    return data[t, best], conf[t, best]


def load_pose_file(path, image_size=None) -> Keypoints2D:
    """Read a pose-format ``.pose`` file (MediaPipe Holistic or OpenPose layout).

    Parameters
    ----------
    path : str or Path
    image_size : (W, H), optional
        Overrides the header's dimensions (``image_size`` of the result).

    Returns
    -------
    Keypoints2D
        ``coco_wholebody`` layout, one row per frame, ``image_size`` from the header.

    Raises
    ------
    DetectionFormatError
        Missing / unreadable file, pose-format not installed, an unknown layout, or missing hand
        components (the message lists the components the file has).
    """
    path = Path(path).expanduser()
    pose = _read(path)
    header = pose.header
    components = [c.name for c in header.components]
    if "POSE_LANDMARKS" in components:
        layout, needed = "MediaPipe Holistic", ("POSE_LANDMARKS", "LEFT_HAND_LANDMARKS", "RIGHT_HAND_LANDMARKS")
        body_name, hands, body_map, shift = "POSE_LANDMARKS", ("LEFT_HAND_LANDMARKS", "RIGHT_HAND_LANDMARKS"), POSE33_TO_COCO, -0.5
        face_name = None
    elif "pose_keypoints_2d" in components:
        layout, needed = "OpenPose", ("pose_keypoints_2d", "hand_left_keypoints_2d", "hand_right_keypoints_2d")
        body_name, hands, body_map, shift = "pose_keypoints_2d", ("hand_left_keypoints_2d", "hand_right_keypoints_2d"), BODY25_TO_COCO, 0.0
        face_name = "face_keypoints_2d"
    else:
        raise DetectionFormatError(
            f"{path}: unknown .pose layout with components {components}; expected MediaPipe Holistic "
            f"({', '.join(HOLISTIC_COMPONENTS)}) or OpenPose ({', '.join(OPENPOSE_COMPONENTS)})")
    missing = [c for c in needed if c not in components]
    if missing:
        raise DetectionFormatError(
            f"{path}: {layout} .pose file without {', '.join(missing)} (it has components {components}); "
            f"hand fitting needs both hands' keypoints: re-run the pose estimation with hands")

    body = pose.body
    data = np.ma.asarray(body.data)
    mask = np.ma.getmaskarray(data)
    values = np.asarray(data.filled(np.nan), dtype=np.float64)
    conf_all = np.asarray(body.confidence, dtype=np.float64)
    if values.ndim != 4 or conf_all.shape != values.shape[:3]:
        raise DetectionFormatError(f"{path}: unexpected body shapes data {values.shape}, confidence {conf_all.shape}")
    if values.shape[-1] < 2:
        raise DetectionFormatError(f"{path}: points have {values.shape[-1]} dimensions, need at least x, y")
    # a masked point, or one with a NaN coordinate, is missing
    conf_all = np.where(mask[..., :2].any(-1) | ~np.isfinite(values[..., :2]).all(-1), 0.0, conf_all)
    T = values.shape[0]
    if T == 0 or values.shape[1] == 0:
        xy = np.zeros((T, NUM_COCO_WHOLEBODY, 2))
        conf = np.zeros((T, NUM_COCO_WHOLEBODY))
    else:
        values, conf_all = _best_person(values[..., :2], conf_all)
        offsets, start = {}, 0
        for c in header.components:
            offsets[c.name] = (start, list(c.points))
            start += len(c.points)
        if start != values.shape[1]:
            raise DetectionFormatError(f"{path}: header has {start} points, body {values.shape[1]}")

        xy = np.zeros((T, NUM_COCO_WHOLEBODY, 2))
        conf = np.zeros((T, NUM_COCO_WHOLEBODY))

        def put(coco_index, component, point_index):
            first, _ = offsets[component]
            xy[:, coco_index] = values[:, first + point_index] + shift
            conf[:, coco_index] = conf_all[:, first + point_index]

        first, names = offsets[body_name]
        for coco, name in body_map.items():
            if name in names:
                put(coco, body_name, names.index(name))
        for comp, start_index in zip(hands, (LEFT_HAND_START, RIGHT_HAND_START)):
            n = len(offsets[comp][1])
            if n != 21:
                raise DetectionFormatError(f"{path}: component {comp} has {n} points, expected 21")
            for k in range(21):
                put(start_index + k, comp, k)
        if face_name in offsets and len(offsets[face_name][1]) >= 68:
            for k in range(68):
                put(FACE_START + k, face_name, k)
    bad = (conf <= 0) | ~np.isfinite(xy).all(-1) | ~np.isfinite(conf)
    conf = np.where(bad, 0.0, conf)
    xy = np.where(bad[..., None], 0.0, xy)
    if image_size is None:
        dims = header.dimensions
        image_size = (dims.width, dims.height) if dims.width and dims.height else None
    return Keypoints2D(xy, conf, "coco_wholebody", image_size, str(path), list(range(T)))
