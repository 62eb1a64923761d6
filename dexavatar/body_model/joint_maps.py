"""Keypoint maps from the kit's 76 model keypoints to detector layouts (docs/conventions.md, keypoints).

Model keypoints (``BodyOutput.keypoints``, (B, 76, 3)): the 55 SMPL-X joints, then landmark
vertices 55 nose, 56 R eye, 57 L eye, 58 R ear, 59 L ear, 60 L big toe, 61 L small toe,
62 L heel, 63 R big toe, 64 R small toe, 65 R heel, 66-70 left fingertips (thumb -> pinky),
71-75 right fingertips (smplify-x ``smpl_to_openpose`` order).

Layouts: OpenPose BODY25 + 2 x 21 hands, and COCO-WholeBody 133 (Sapiens / MMPose / ViTPose).
Keypoints a model cannot provide are -1 in a map and masked out by :func:`select`.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = [
    "NUM_KEYPOINTS",
    "OPENPOSE_BODY25",
    "OPENPOSE_LHAND",
    "OPENPOSE_RHAND",
    "COCO_WHOLEBODY",
    "COCO_WHOLEBODY_NAMES_BODY",
    "select",
    "to_openpose",
    "to_coco_wholebody",
]

NUM_KEYPOINTS = 76

# smplify-x smpl_to_openpose (use_hands, no face)
OPENPOSE_BODY25 = [55, 12, 17, 19, 21, 16, 18, 20, 0, 2, 5, 8, 1, 4, 7, 56, 57, 58, 59, 60, 61, 62, 63, 64, 65]
OPENPOSE_LHAND = [20, 37, 38, 39, 66, 25, 26, 27, 67, 28, 29, 30, 68, 34, 35, 36, 69, 31, 32, 33, 70]
OPENPOSE_RHAND = [21, 52, 53, 54, 71, 40, 41, 42, 72, 43, 44, 45, 73, 49, 50, 51, 74, 46, 47, 48, 75]

COCO_WHOLEBODY_NAMES_BODY = [
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_big_toe",
    "left_small_toe",
    "left_heel",
    "right_big_toe",
    "right_small_toe",
    "right_heel",
]
# 0-16 COCO body, 17-22 feet, 23-90 face (68, not provided by the model keypoints),
# 91-111 left hand, 112-132 right hand (root, thumb1-4, index1-4, middle1-4, ring1-4, pinky1-4;
# the same 21-point order as OpenPose hands).
COCO_WHOLEBODY = (
    [55, 57, 56, 59, 58, 16, 17, 18, 19, 20, 21, 1, 2, 4, 5, 7, 8]
    + [60, 61, 62, 63, 64, 65]
    + [-1] * 68
    + OPENPOSE_LHAND
    + OPENPOSE_RHAND
)
assert len(COCO_WHOLEBODY) == 133 and len(OPENPOSE_BODY25) == 25


def select(keypoints, index_map):
    """Gather ``keypoints`` (..., 76, D) into a layout -> (values (..., K, D), valid (K,) bool).

    Unavailable entries (-1) are filled with zeros and marked invalid.
    """
    idx = np.asarray(index_map)
    valid = idx >= 0
    safe = np.where(valid, idx, 0)
    if isinstance(keypoints, torch.Tensor):
        out = keypoints[..., torch.as_tensor(safe, device=keypoints.device), :]
        mask = torch.as_tensor(valid, device=keypoints.device)
        out = out * mask[:, None].to(out.dtype)
    else:
        keypoints = np.asarray(keypoints)
        out = keypoints[..., safe, :] * valid[:, None]
    return out, valid


def to_openpose(keypoints):
    """(..., 76, D) -> dict body (..., 25, D), lhand (..., 21, D), rhand (..., 21, D)."""
    return {
        "body": select(keypoints, OPENPOSE_BODY25)[0],
        "lhand": select(keypoints, OPENPOSE_LHAND)[0],
        "rhand": select(keypoints, OPENPOSE_RHAND)[0],
    }


def to_coco_wholebody(keypoints):
    """(..., 76, D) -> ((..., 133, D), valid (133,)); the 68 face points are invalid."""
    return select(keypoints, COCO_WHOLEBODY)
