"""Anatomical joint frames from a model's rest (T-pose) geometry, and angle conversions.

Body (DESIGN §4.2): the six constrained joints L/R shoulder, elbow, wrist, as intrinsic XYZ
Euler angles (``R = Rx @ Ry @ Rz``, degrees) in a frame whose x axis runs along the bone
(shoulder -> elbow, elbow -> wrist, wrist -> middle-finger base) signed like the T-pose world x
(+x for the left arm, -x for the right). For an exact T-pose (the open model) the frame is the
model's own local frame, which is the frame of the released DexAvatar bounds; for a model whose
rest arms droop (the licensed SMPL-X's upper arm points ~16 degrees down) the frame follows
the bone, so "x = rotation about the bone" holds exactly. ``mode="raw"`` uses the local frame
unchanged (bit-for-bit the released code's angles).

Hands (DESIGN §4.3): each of the 15 joints per hand as (twist, splay, bend) degrees, intrinsic
XYZ Euler in the frame [t, n, b]: t = the bone (joint -> next joint, or -> fingertip vertex),
n = the palm normal pointing out of the palm (orthogonalised to t), b = t x n (in the palm
plane). The splay angle (the middle one) stays far from +-90 degrees, so a fist's 90-degree
bends sit away from gimbal lock. Sign convention, the same on both hands (the left hand's
twist and splay are mirrored into the right hand's convention, as the published bounds are):

- bend > 0: flexion, the finger curls towards the palm;
- splay > 0: towards the little-finger (ulnar) side;
- twist > 0: right-handed about the distal bone direction of a right hand.

Shapes: ``(..., 21, 3)`` body_pose / ``(..., 15, 3)`` hand pose in axis-angle; angles ``(..., 6, 3)``
body and ``(..., 15, 3)`` hand, degrees.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import roma
import torch

from dexavatar.body_model.skeleton import FINGERS, joint_index

__all__ = [
    "BODY_JOINTS", "BODY_AXES", "HAND_JOINTS", "HAND_AXES", "SIDES",
    "BodyFrames", "HandFrames", "body_frames", "hand_frames",
    "body_pose_to_angles", "body_angles_to_pose", "hand_pose_to_angles", "hand_angles_to_pose",
    "mirror_hand_pose", "mirror_body_angles",
]

BODY_JOINTS = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
BODY_AXES = ("X", "Y", "Z")
HAND_JOINTS = tuple(f"{finger}{k}" for finger in FINGERS for k in (1, 2, 3))  # SMPL-X hand order
HAND_AXES = ("twist", "splay", "bend")
SIDES = ("left", "right")

_BODY_CHILD = {"shoulder": "elbow", "elbow": "wrist", "wrist": "middle1"}
_TIP = {"thumb": "thumb", "index": "index", "middle": "middle", "ring": "ring", "pinky": "pinky"}


@dataclass(frozen=True)
class BodyFrames:
    """Rotations B (6, 3, 3) from each joint's anatomical frame to the model's local frame."""

    rotations: torch.Tensor
    mode: str


@dataclass(frozen=True)
class HandFrames:
    """Frames F (2, 15, 3, 3) (left, right): columns t, n, b in the model's rest frame."""

    rotations: torch.Tensor

    def side(self, side: str) -> torch.Tensor:
        return self.rotations[_side_index(side)]


def _side_index(side: str) -> int:
    if side not in SIDES:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    return SIDES.index(side)


def _rest_points(model) -> tuple[np.ndarray, np.ndarray, dict]:
    out = model()
    J = out.joints[0].detach().cpu().double().numpy()
    V = out.vertices[0].detach().cpu().double().numpy()
    return J, V, model.landmarks


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimal rotation (3, 3) taking unit vector a onto unit vector b."""
    v, c = np.cross(a, b), float(np.dot(a, b))
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def body_frames(model, mode: str = "geometric") -> BodyFrames:
    """Anatomical frames of the six constrained body joints (see the module doc)."""
    if mode not in ("geometric", "raw"):
        raise ValueError(f"mode must be 'geometric' or 'raw', got {mode!r}")
    J, _, _ = _rest_points(model)
    rots = []
    for name in BODY_JOINTS:
        side, part = name.split("_")
        if mode == "raw":
            rots.append(np.eye(3))
            continue
        sign = 1.0 if side == "left" else -1.0
        d = _unit(J[joint_index(f"{side}_{_BODY_CHILD[part]}")] - J[joint_index(name)])
        rots.append(_align(np.array([sign, 0.0, 0.0]), d))
    dtype = model.v_template.dtype
    return BodyFrames(torch.as_tensor(np.stack(rots), dtype=dtype), mode)


def hand_frames(model) -> HandFrames:
    """Anatomical frames of the 2 x 15 hand joints from the rest geometry (see the module doc)."""
    J, V, lm = _rest_points(model)
    frames = np.zeros((2, 15, 3, 3))
    for s, side in enumerate(SIDES):
        sigma = 1.0 if side == "left" else -1.0
        w = J[joint_index(f"{side}_wrist")]
        i1, p1 = J[joint_index(f"{side}_index1")], J[joint_index(f"{side}_pinky1")]
        palmar = -sigma * _unit(np.cross(i1 - w, p1 - w))  # out of the palm
        for f, finger in enumerate(FINGERS):
            for k in (1, 2, 3):
                joint = J[joint_index(f"{side}_{finger}{k}")]
                nxt = J[joint_index(f"{side}_{finger}{k + 1}")] if k < 3 else V[lm[f"{side[0]}{_TIP[finger]}"]]
                t = _unit(nxt - joint)
                n = _unit(palmar - np.dot(palmar, t) * t)
                frames[s, 3 * f + k - 1] = np.stack([t, n, np.cross(t, n)], axis=-1)
    return HandFrames(torch.as_tensor(frames, dtype=model.v_template.dtype))


# ------------------------------------------------------------------------------------------
# conversions
# ------------------------------------------------------------------------------------------
def _to_anatomical(rotvec: torch.Tensor, F: torch.Tensor) -> torch.Tensor:
    """Axis-angle (..., J, 3) in the local frame -> XYZ Euler degrees (..., J, 3) in frames F (J, 3, 3)."""
    R = roma.rotvec_to_rotmat(rotvec)
    F = F.to(R.dtype)
    return roma.rotmat_to_euler("XYZ", F.transpose(-1, -2) @ R @ F, degrees=True)


def _from_anatomical(angles: torch.Tensor, F: torch.Tensor) -> torch.Tensor:
    R = roma.euler_to_rotmat("XYZ", angles, degrees=True)
    F = F.to(R.dtype)
    return roma.rotmat_to_rotvec(F @ R @ F.transpose(-1, -2))


def _tensor(x, like: torch.Tensor | None = None) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x
    return torch.as_tensor(np.asarray(x), dtype=like.dtype if like is not None else torch.float32)


_BODY_IDX = [joint_index(n) - 1 for n in BODY_JOINTS]  # indices into body_pose (21 joints)


def body_pose_to_angles(body_pose, frames: BodyFrames) -> torch.Tensor:
    """``body_pose (..., 21, 3)`` axis-angle -> ``(..., 6, 3)`` XYZ Euler degrees of :data:`BODY_JOINTS`."""
    body_pose = _tensor(body_pose, frames.rotations)
    if body_pose.shape[-2:] != (21, 3):
        raise ValueError(f"body_pose must have shape (..., 21, 3), got {tuple(body_pose.shape)}")
    return _to_anatomical(body_pose[..., _BODY_IDX, :], frames.rotations)


def body_angles_to_pose(angles, frames: BodyFrames, body_pose=None) -> torch.Tensor:
    """``(..., 6, 3)`` degrees -> ``body_pose (..., 21, 3)``: the six joints set, others from
    ``body_pose`` (zeros when None)."""
    angles = _tensor(angles, frames.rotations)
    if angles.shape[-2:] != (6, 3):
        raise ValueError(f"body angles must have shape (..., 6, 3), got {tuple(angles.shape)}")
    rotvec = _from_anatomical(angles, frames.rotations)
    out = torch.zeros(*angles.shape[:-2], 21, 3, dtype=rotvec.dtype) if body_pose is None \
        else _tensor(body_pose, rotvec).to(rotvec.dtype).clone()
    out[..., _BODY_IDX, :] = rotvec
    return out


_MIRROR = torch.tensor([-1.0, -1.0, 1.0])  # left hand: twist and splay mirrored


def hand_pose_to_angles(hand_pose, side: str, frames: HandFrames) -> torch.Tensor:
    """``(..., 15, 3)`` axis-angle of one hand -> ``(..., 15, 3)`` (twist, splay, bend) degrees."""
    F = frames.side(side)
    hand_pose = _tensor(hand_pose, F)
    if hand_pose.shape[-2:] != (15, 3):
        raise ValueError(f"{side} hand pose must have shape (..., 15, 3), got {tuple(hand_pose.shape)}")
    angles = _to_anatomical(hand_pose, F)
    return angles * _MIRROR.to(angles) if side == "left" else angles


def hand_angles_to_pose(angles, side: str, frames: HandFrames) -> torch.Tensor:
    """``(..., 15, 3)`` (twist, splay, bend) degrees -> ``(..., 15, 3)`` axis-angle of one hand."""
    F = frames.side(side)
    angles = _tensor(angles, F)
    if angles.shape[-2:] != (15, 3):
        raise ValueError(f"{side} hand angles must have shape (..., 15, 3), got {tuple(angles.shape)}")
    if side == "left":
        angles = angles * _MIRROR.to(angles)
    return _from_anatomical(angles, F)


def mirror_hand_pose(hand_pose) -> torch.Tensor:
    """A hand pose mirrored through the body's sagittal plane (x -> -x): axis (x, y, z) -> (x, -y, -z)."""
    hand_pose = _tensor(hand_pose)
    return hand_pose * torch.tensor([1.0, -1.0, -1.0], dtype=hand_pose.dtype)


def mirror_body_angles(angles) -> torch.Tensor:
    """DESIGN §4.2's mirror rule: the other side's angles are these with Y and Z negated."""
    angles = _tensor(angles)
    return angles * torch.tensor([1.0, -1.0, -1.0], dtype=angles.dtype)
