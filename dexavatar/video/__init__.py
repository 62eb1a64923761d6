"""Fit your own video on a CPU: read a clip, detect 2D keypoints, initialise, show the result.

- :mod:`~dexavatar.video.io`: :func:`read_frames` (a video file or a folder of images) and
  :func:`write_video`; every unreadable input raises :class:`VideoInputError`.
- :mod:`~dexavatar.video.detect`: :func:`detect_holistic`, offline MediaPipe Holistic
  (in environment.txt) mapped into COCO-WholeBody 133.
- :mod:`~dexavatar.video.pose_file`: :func:`load_pose_file` for ``.pose`` files of the
  ``pose-format`` package (MediaPipe Holistic or OpenPose layout).
- :mod:`~dexavatar.video.initialise`: :func:`camera_from_torso`, a camera and per-frame body
  translation from the detected torso, without learned regressors.
- :mod:`~dexavatar.video.whole_body`: whole-body input: when the hips and legs are
  used (:func:`plan_body_parts`), the camera from the torso's width and height, the generic prior.
- :mod:`~dexavatar.video.overlay`: :func:`overlay_video` and :func:`side_by_side_video`.
- :mod:`~dexavatar.video.inputs`: :func:`load_video_input` (a video, images, or keypoints only;
  a :class:`~dexavatar.video.inputs.VideoInput`).
- :mod:`~dexavatar.video.fit_video`: :func:`fit_video` (the whole pipeline: input, detection,
  regressor-free initialisation, DexAvatar fit, outputs; ``dexavatar fit-video``), its options
  :class:`VideoFitOptions`.
- :mod:`~dexavatar.video.report`: :class:`VideoReport`, the typed ``report.json`` of a fit.
- :mod:`~dexavatar.video.refit`: :func:`refit_lost_frames` (frames whose fit lost the head and
  shoulders, fitted again with the hands weaker).
- :mod:`~dexavatar.video.benchmark`: :func:`run_footage_benchmark` (fit-video on the synthetic
  signers filmed as users film themselves, scored against their ground truth).
- :mod:`~dexavatar.video.demo`: :func:`demo_clip` (a clip rendered from the open model signing).
- :mod:`~dexavatar.video.views`: the figures of notebook 11.

Exports of fitted meshes (OBJ sequences, animated glTF) live in :mod:`dexavatar.io.meshes`.
Nothing here imports mediapipe or pose-format until it is used.
"""
from __future__ import annotations

from dexavatar.video.demo import demo_clip
from dexavatar.video.detect import DetectorUnavailable, detect_holistic, holistic_landmarks, holistic_to_coco
from dexavatar.video.fit_video import VideoFit, VideoFitOptions, fit_video
from dexavatar.video.initialise import camera_from_torso, default_focal, video_camera
from dexavatar.video.io import VideoInputError, read_frames, write_video
from dexavatar.video.overlay import overlay_video, side_by_side_video
from dexavatar.video.pose_file import load_pose_file
from dexavatar.video.report import VideoReport

__all__ = [
    "VideoInputError", "read_frames", "write_video",
    "DetectorUnavailable", "detect_holistic", "holistic_landmarks", "holistic_to_coco",
    "load_pose_file", "camera_from_torso", "default_focal", "video_camera",
    "overlay_video", "side_by_side_video", "VideoFit", "VideoFitOptions", "VideoReport", "demo_clip", "fit_video",
]
