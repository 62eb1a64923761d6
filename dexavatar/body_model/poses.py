"""Named demonstration poses (classroom): T-pose, hands in signer space, fist, flat hand, ...

Poses are built from rotations about axes of the rest (T-pose) frame, where every joint's
local frame is aligned with the world (x left, y up, z forward):

- shoulder: ``R_y`` swings the arm forward/back, ``R_z`` raises/lowers it (left arm: a
  negative z rotation lowers it; mirrored for the right);
- elbow flexion brings the forearm forward: about −y for the left elbow, +y for the right;
- finger bend curls a finger towards the palm (−y): about ``d × (−y)`` for a finger pointing
  along ``d`` (−z for the left hand's fingers, +z for the right's).

The anatomical joint frames and limits of paper §3.2 live in :mod:`dexavatar.anatomy`; these
poses only need to look right.
"""
from __future__ import annotations

import numpy as np
import roma
import torch

from dexavatar.body_model.skeleton import joint_index

__all__ = ["DEMO_POSES", "demo_pose", "finger_bend_axis"]

DEMO_POSES = ("t_pose", "signer_space", "fist", "flat_hand", "point", "arms_down")


def _rotvec(*rotations: tuple[str, float]) -> np.ndarray:
    """Compose world-axis rotations (applied right to left, like matrices) into a rotation vector."""
    R = np.eye(3)
    for axis, deg in rotations:
        a = {"x": 0, "y": 1, "z": 2}[axis]
        v = np.zeros(3)
        v[a] = np.radians(deg)
        R = R @ roma.rotvec_to_rotmat(torch.as_tensor(v)).numpy()
    return roma.rotmat_to_rotvec(torch.as_tensor(R)).numpy()


def finger_bend_axis(side: str, finger: str) -> np.ndarray:
    """Rest-frame axis about which a positive rotation curls the finger towards the palm.

    Fingers point along ±x (thumbs ~60° from the hand axis towards +z); the palm faces −y.
    """
    sign = 1.0 if side == "left" else -1.0
    d = np.array([sign, 0.0, 0.0])
    if finger == "thumb":
        d = np.array([sign * np.cos(np.radians(60)), 0.0, np.sin(np.radians(60))])  # rest thumb ~60° forward
    axis = np.cross(d, [0.0, -1.0, 0.0])
    return axis / np.linalg.norm(axis)


def _hand(side: str, bends: dict[str, tuple[float, float, float]], opposition: float = 0.0) -> np.ndarray:
    """(15, 3) hand pose: per finger the bend (degrees) of its three joints.

    ``opposition`` (degrees) first swings the thumb about the hand's long axis (±x) from its
    forward rest direction under the palm, so its bends then wrap it across the fingers.
    """
    pose = np.zeros((15, 3))
    for i, finger in enumerate(("index", "middle", "pinky", "ring", "thumb")):
        axis = finger_bend_axis(side, finger)
        for k, deg in enumerate(bends.get(finger, (0.0, 0.0, 0.0))):
            R = roma.rotvec_to_rotmat(torch.as_tensor(axis * np.radians(deg)))
            if finger == "thumb" and k == 0 and opposition:
                R = roma.rotvec_to_rotmat(torch.tensor([np.radians(opposition), 0.0, 0.0], dtype=R.dtype)) @ R
            pose[3 * i + k] = roma.rotmat_to_rotvec(R).numpy()
    return pose


FIST = {f: (85.0, 95.0, 60.0) for f in ("index", "middle", "ring", "pinky")} | {"thumb": (0.0, 35.0, 45.0)}
POINT = FIST | {"index": (0.0, 0.0, 0.0)}
THUMB_OPPOSITION = 55.0


def demo_pose(name: str, batch: int = 1, dtype: torch.dtype = torch.float32) -> dict[str, torch.Tensor]:
    """SMPL-X parameters of a named pose: ``body_pose (B, 21, 3)``, ``left/right_hand_pose (B, 15, 3)``."""
    if name not in DEMO_POSES:
        raise ValueError(f"unknown demo pose {name!r}; choose one of {DEMO_POSES}")
    body = np.zeros((21, 3))
    left, right = np.zeros((15, 3)), np.zeros((15, 3))

    def set_joint(joint: str, rotvec: np.ndarray):
        body[joint_index(joint) - 1] = rotvec

    if name in ("signer_space", "fist", "point", "arms_down"):
        # arms lowered; for signing, upper arms forward and forearms up to the chest
        down = 72.0 if name == "arms_down" else 65.0
        fwd = 0.0 if name == "arms_down" else 28.0
        set_joint("left_shoulder", _rotvec(("y", -fwd), ("z", -down)))
        set_joint("right_shoulder", _rotvec(("y", fwd), ("z", down)))
        if name != "arms_down":
            set_joint("left_elbow", _rotvec(("y", -100.0)))
            set_joint("right_elbow", _rotvec(("y", 100.0)))
            set_joint("left_wrist", _rotvec(("x", -20.0)))
            set_joint("right_wrist", _rotvec(("x", -20.0)))
    if name == "fist":
        left, right = _hand("left", FIST, THUMB_OPPOSITION), _hand("right", FIST, THUMB_OPPOSITION)
    elif name == "point":
        right = _hand("right", POINT, THUMB_OPPOSITION)
    elif name == "signer_space":
        relaxed = {f: (15.0, 20.0, 10.0) for f in ("index", "middle", "ring", "pinky")}
        left, right = _hand("left", relaxed), _hand("right", relaxed)

    def t(a):
        return torch.as_tensor(a, dtype=dtype).expand(batch, *a.shape).clone()

    return {"body_pose": t(body), "left_hand_pose": t(left), "right_hand_pose": t(right)}
