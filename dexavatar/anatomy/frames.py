"""Anatomical joint frames from a model's rest (T-pose) geometry, and angle conversions.

Body (docs/conventions.md, "Body joint frames and limits"): the six constrained joints L/R shoulder, elbow, wrist, as intrinsic XYZ
Euler angles (``R = Rx @ Ry @ Rz``, degrees) in a frame whose x axis runs along the bone
(shoulder -> elbow, elbow -> wrist, wrist -> middle-finger base) signed like the T-pose world x
(+x for the left arm, -x for the right). For an exact T-pose (the open model) the frame is the
model's own local frame, which is the frame of the released DexAvatar bounds; for a model whose
rest arms droop (the licensed SMPL-X's upper arm points ~16 degrees down) the frame follows
the bone, so "x = rotation about the bone" holds exactly. ``mode="raw"`` uses the local frame
unchanged (bit-for-bit the released code's angles).

Hands (docs/conventions.md, "Hand joint frames and limits"): each of the 15 joints per hand as (twist, splay, bend) degrees, intrinsic
XYZ Euler in the frame [t, n, b]: t = the bone (joint -> next joint, or -> fingertip vertex),
n = the palm normal pointing out of the palm (orthogonalised to t), b = t x n (in the palm
plane). The splay angle (the middle one) stays far from +-90 degrees, so a fist's 90-degree
bends sit away from gimbal lock. Sign convention, the same on both hands (the left hand's
twist and splay are mirrored into the right hand's convention, as the published bounds are):

- bend > 0: flexion, the finger curls towards the palm;
- splay > 0: towards the little-finger (ulnar) side;
- twist > 0: right-handed about the distal bone direction of a right hand.

Three conventions for the hand frames (:func:`hand_frames` ``convention``):

- ``"model"`` (default): t from the model's own rest finger directions, as above. Right for poses
  made on that model: the synthetic world's hands (built from anatomical angles with these frames)
  and their renders on the open model.
- ``"mano"``: for real MANO-convention poses (AMASS / SMPL-H / SMPL-X mocap, regressor outputs),
  whose axis-angles refer to MANO's rest hand, not the open model's. MANO's own finger directions
  differ from the open model's (the pinky and thumb most), so reading a real pose in the open
  model's frames shows twist and splay that are not there (the relaxed MANO hand was flagged on 6
  joints per hand by the kit table: pinky1/3 twist, thumb2 twist, middle3/ring3/thumb3 splay).
  Derivation from two published facts: (1) MANO's relaxed mean hand (``hands_mean`` of MANO /
  SMPL-H / SMPL-X) is the natural rest posture, in which every joint is flexed about its own
  flexion axis, so each joint's bend axis b is the axis of its relaxed rotation (the sign chosen so
  that b agrees with the model frame's b: bend > 0 stays flexion); (2) the SMPL-X T-pose
  convention (right fingers -x, left +x, palms -y) fixes the rest of the frame: t = the
  model's bone direction made orthogonal to b, n = b x t. A joint whose relaxed rotation is below
  ``min_relaxed_deg`` keeps the model frame. By construction the relaxed mean hand reads as pure
  bend (twist = splay = 0); what the frames add is that every other pose is decomposed about
  MANO's flexion axes. The relaxed mean comes from the licensed model when it has one (its
  ``hands_meanl`` / ``hands_meanr``; the open model's are zero) or is passed as ``relaxed``.
- ``"mano_finger"``: as ``"mano"``, but one flexion axis per finger, its hinge's: the axis of the
  PIP's relaxed rotation for the MCP, PIP and DIP of a finger, of the IP's for the thumb's MCP and
  IP (the thumb's CMC, a saddle joint, keeps its own). In the flat hand (MANO's zero pose) a finger
  is straight and its joints flex about parallel axes; the PIP (the thumb's IP) is its pure hinge
  and well flexed in the relaxed hand, whereas the MCP's relaxed rotation also holds abduction and
  the DIP's short one mostly a roll about the bone (MANO's relaxed pinky DIP), which ``"mano"``
  takes for that joint's flexion axis, so that every real flexion there reads as twist. Here a
  relaxed MCP reads as bend and splay and a rolled DIP as twist: the relaxed hand is not pure bend
  by construction (docs/decisions.md, "Real MANO hands against the hand table").

Shapes: ``(..., 21, 3)`` body_pose / ``(..., 15, 3)`` hand pose in axis-angle; angles ``(..., 6, 3)``
body and ``(..., 15, 3)`` hand, degrees.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import roma
import torch

from dexavatar.body_model.model_file import smplx_hands_mean
from dexavatar.body_model.skeleton import FINGERS, SIDES, joint_index

__all__ = [
    "ARM_JOINT_NAMES",
    "BODY_AXES",
    "HAND_JOINTS",
    "HAND_AXES",
    "SIDES",
    "BodyFrames",
    "HandFrames",
    "body_frames",
    "hand_frames",
    "body_pose_to_angles",
    "body_angles_to_pose",
    "hand_pose_to_angles",
    "hands_pose_to_angles",
    "hand_angles_to_pose",
    "body_rotmat_to_angles",
    "hands_rotmat_to_angles",
    "mirror_hand_pose",
    "mirror_body_angles",
]

ARM_JOINT_NAMES = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
BODY_AXES = ("X", "Y", "Z")
HAND_JOINTS = tuple(f"{finger}{k}" for finger in FINGERS for k in (1, 2, 3))  # SMPL-X hand order
HAND_AXES = ("twist", "splay", "bend")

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
    # Kept by hand, not roma: roma has no rotation between two directions, and the roma
    # formulation (rotvec_to_rotmat of the unit a x b times atan2(|a x b|, a . b)) changes float32
    # entries of body_frames (two near-zero ones of the open model's frames), which reach the
    # corpora, the shipped priors and the committed numbers; kept for their bit-identity.
    v, c = np.cross(a, b), float(np.dot(a, b))
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def body_frames(model, mode: str = "geometric") -> BodyFrames:
    """Anatomical frames of the six constrained body joints (see the module doc)."""
    if mode not in ("geometric", "raw"):
        raise ValueError(f"mode must be 'geometric' or 'raw', got {mode!r}")
    J, _, _ = _rest_points(model)
    rots = []
    for name in ARM_JOINT_NAMES:
        side, part = name.split("_")
        if mode == "raw":
            rots.append(np.eye(3))
            continue
        sign = 1.0 if side == "left" else -1.0
        d = _unit(J[joint_index(f"{side}_{_BODY_CHILD[part]}")] - J[joint_index(name)])
        rots.append(_align(np.array([sign, 0.0, 0.0]), d))
    dtype = model.v_template.dtype
    return BodyFrames(torch.as_tensor(np.stack(rots), dtype=dtype), mode)


def hand_frames(model, convention: str = "model", relaxed=None, min_relaxed_deg: float = 3.0) -> HandFrames:
    """Anatomical frames of the 2 x 15 hand joints (see the module doc).

    ``convention``: ``"model"`` (the model's rest geometry), ``"mano"`` (MANO's flexion axes
    from the relaxed mean hand, for real MANO-convention poses) or ``"mano_finger"`` (one such axis
    per finger). ``relaxed`` (the ``"mano"`` conventions only):
    the relaxed mean hand as ``{"left": (15, 3), "right": (15, 3)}`` axis-angle, a ``(2, 15, 3)``
    array (left, right), a right hand ``(15, 3)`` / ``(45,)`` (the left is its mirror,
    :func:`mirror_hand_pose`), or a path to an SMPL-X / SMPL-H model ``.npz`` with ``hands_meanl``
    / ``hands_meanr``; default: the model's own means (a licensed model's)."""
    if convention not in _HAND_CONVENTIONS:
        raise ValueError(f"convention must be one of {_HAND_CONVENTIONS}, got {convention!r}")
    frames = _model_hand_frames(model)
    if convention != "model":
        relaxed_axes = _relaxed_hands(model, relaxed)
        if convention == "mano_finger":
            relaxed_axes = _finger_axes(relaxed_axes, min_relaxed_deg)
        frames = _mano_frames(frames, relaxed_axes, min_relaxed_deg)
    return HandFrames(torch.as_tensor(frames, dtype=model.v_template.dtype))


_HAND_CONVENTIONS = ("model", "mano", "mano_finger")
# "mano_finger": each joint -> the hinge whose relaxed axis it takes (a finger's PIP, the thumb's IP)
_FINGER_HINGE = {3 * f + k: 3 * f + 1 for f in range(4) for k in range(3)} | {13: 14, 14: 14}


def _finger_axes(relaxed: np.ndarray, min_deg: float) -> np.ndarray:
    """(2, 15, 3) relaxed rotations turned onto their finger's hinge axis (module doc), each at its
    own angle, so that :func:`_mano_frames` keeps its per-joint threshold and sign rule."""
    out = relaxed.copy()
    for s in range(2):
        for j, h in _FINGER_HINGE.items():
            hinge = relaxed[s, h]
            if np.degrees(np.linalg.norm(hinge)) >= min_deg:
                out[s, j] = _unit(hinge) * np.linalg.norm(relaxed[s, j])
    return out


def _relaxed_hands(model, relaxed) -> np.ndarray:
    """(2, 15, 3) relaxed mean hand (left, right) for :func:`hand_frames` ``convention="mano"`` or ``"mano_finger"``."""
    if relaxed is None:
        path = getattr(model, "path", None)
        means = None
        if path is not None and str(path).endswith(".npz"):
            try:
                means = smplx_hands_mean(path)
            except (ValueError, OSError):
                means = None
        if means is None or not np.any(means[1]):
            raise ValueError(
                "hand_frames(convention='mano' or 'mano_finger') needs MANO's relaxed mean hand: this model has none "
                f"(model file {path}; the open model's hands_mean is zero). Pass relaxed= the licensed "
                "SMPL-X / SMPL-H model .npz (its hands_meanl / hands_meanr) or the (15, 3) right-hand mean"
            )
        relaxed = {"left": means[0], "right": means[1]}
    elif isinstance(relaxed, (str, Path)):
        l, r = smplx_hands_mean(relaxed)
        relaxed = {"left": l, "right": r}
    if isinstance(relaxed, dict):
        missing = {"left", "right"} - set(relaxed)
        if missing:
            raise ValueError(f"relaxed needs 'left' and 'right' hands, missing {sorted(missing)}")
        out = np.stack([np.asarray(relaxed[s], np.float64).reshape(15, 3) for s in SIDES])
    else:
        a = np.asarray(relaxed, np.float64)
        if a.size == 45:
            r = a.reshape(15, 3)
            out = np.stack([mirror_hand_pose(torch.as_tensor(r)).numpy(), r])
        elif a.shape == (2, 15, 3):
            out = a
        else:
            raise ValueError(
                f"relaxed must be (15, 3) / (45,) (right hand), (2, 15, 3) (left, right) or a dict; got shape {a.shape}"
            )
    if not np.isfinite(out).all():
        raise ValueError("relaxed mean hand has non-finite values")
    return out


def _mano_frames(model_frames: np.ndarray, relaxed: np.ndarray, min_deg: float) -> np.ndarray:
    """Frames (2, 15, 3, 3) whose b columns are the relaxed rotations' axes (module doc)."""
    out = model_frames.copy()
    for s in range(2):
        for j in range(15):
            rv = relaxed[s, j]
            if np.degrees(np.linalg.norm(rv)) < min_deg:
                continue
            t0, b0 = model_frames[s, j, :, 0], model_frames[s, j, :, 2]
            b = _unit(rv)
            b = b if np.dot(b, b0) >= 0 else -b
            t = t0 - np.dot(t0, b) * b
            if np.linalg.norm(t) < 1e-6:
                continue
            t = _unit(t)
            out[s, j] = np.stack([t, np.cross(b, t), b], axis=-1)
    return out


def _model_hand_frames(model) -> np.ndarray:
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
    return frames


# ------------------------------------------------------------------------------------------
# conversions
# ------------------------------------------------------------------------------------------
def _to_anatomical(rotvec: torch.Tensor, F: torch.Tensor) -> torch.Tensor:
    """Axis-angle (..., J, 3) in the local frame -> XYZ Euler degrees (..., J, 3) in frames F (J, 3, 3)."""
    R = roma.rotvec_to_rotmat(rotvec)
    F = F.to(R.dtype)
    return roma.rotmat_to_euler("XYZ", F.transpose(-1, -2) @ R @ F, degrees=True)


def _euler_xyz_deg(R: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` -> intrinsic XYZ Euler degrees ``(..., 3)`` (the canonical
    triple, middle angle in [-90, 90]), read off the matrix: ``R = Rx(a) Ry(b) Rz(c)`` has
    ``R02 = sin b``, ``(R12, R22) = cos b (-sin a, cos a)``, ``(R01, R00) = cos b (-sin c, cos c)``.

    The same angles as ``roma.rotmat_to_euler("XYZ", R, degrees=True)`` (2.9e-12 degrees apart
    at most in float64 on 1e5 random rotations) in six tensor operations instead of roma's
    quaternion route, and closer to the float64 angles in float32 (2.2e-5 degrees at most,
    roma's 2.4e-3). For the fit's bio-mechanical terms, evaluated hundreds of times on small
    batches; :func:`_to_anatomical` keeps roma's route, whose last bits the embedded corpora
    (and the shipped priors' data hashes) were built with.
    """
    a = torch.atan2(-R[..., 1, 2], R[..., 2, 2])
    b = torch.atan2(R[..., 0, 2], torch.hypot(R[..., 0, 0], R[..., 0, 1]))
    c = torch.atan2(-R[..., 0, 1], R[..., 0, 0])
    return torch.rad2deg(torch.stack([a, b, c], dim=-1))


def _from_anatomical(angles: torch.Tensor, F: torch.Tensor) -> torch.Tensor:
    R = roma.euler_to_rotmat("XYZ", angles, degrees=True)
    F = F.to(R.dtype)
    return roma.rotmat_to_rotvec(F @ R @ F.transpose(-1, -2))


def _tensor(x, like: torch.Tensor | None = None) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x
    return torch.as_tensor(np.asarray(x), dtype=like.dtype if like is not None else torch.float32)


_BODY_IDX = [joint_index(n) - 1 for n in ARM_JOINT_NAMES]  # indices into body_pose (21 joints)


def body_pose_to_angles(body_pose, frames: BodyFrames) -> torch.Tensor:
    """``body_pose (..., 21, 3)`` axis-angle -> ``(..., 6, 3)`` XYZ Euler degrees of :data:`ARM_JOINT_NAMES`."""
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
    out = (
        torch.zeros(*angles.shape[:-2], 21, 3, dtype=rotvec.dtype)
        if body_pose is None
        else _tensor(body_pose, rotvec).to(rotvec.dtype).clone()
    )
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


def hands_pose_to_angles(left_pose, right_pose, frames: HandFrames) -> torch.Tensor:
    """Both hands at once: ``(..., 15, 3)`` each -> ``(2, ..., 15, 3)`` degrees (left, right).

    The same numbers as two :func:`hand_pose_to_angles` calls, in one pass of tensor operations
    (a fit evaluates it hundreds of times on small batches, where the per-call overhead counts).
    """
    pose = torch.stack([_tensor(left_pose, frames.rotations), _tensor(right_pose, frames.rotations)])
    if pose.shape[-2:] != (15, 3):
        raise ValueError(f"hand poses must have shape (..., 15, 3), got {tuple(pose.shape[1:])}")
    F = frames.rotations.reshape(2, *([1] * (pose.ndim - 3)), 15, 3, 3)
    angles = _to_anatomical(pose, F)
    mirror = torch.stack([_MIRROR, torch.ones(3)]).to(angles).reshape(2, *([1] * (pose.ndim - 2)), 3)
    return angles * mirror


def body_rotmat_to_angles(body_rotmat: torch.Tensor, frames: BodyFrames) -> torch.Tensor:
    """``body_rotmat (..., 21, 3, 3)`` local rotations -> ``(..., 6, 3)`` XYZ Euler degrees of
    :data:`ARM_JOINT_NAMES` (:func:`body_pose_to_angles` from matrices, :func:`_euler_xyz_deg`)."""
    if body_rotmat.shape[-3:] != (21, 3, 3):
        raise ValueError(f"body rotation matrices must have shape (..., 21, 3, 3), got {tuple(body_rotmat.shape)}")
    F = frames.rotations.to(body_rotmat.dtype)
    return _euler_xyz_deg(F.transpose(-1, -2) @ body_rotmat[..., _BODY_IDX, :, :] @ F)


def hands_rotmat_to_angles(left_rotmat: torch.Tensor, right_rotmat: torch.Tensor, frames: HandFrames) -> torch.Tensor:
    """Both hands' local rotations ``(..., 15, 3, 3)`` -> ``(2, ..., 15, 3)`` (twist, splay, bend)
    degrees, left then right (:func:`hands_pose_to_angles` from matrices, :func:`_euler_xyz_deg`)."""
    R = torch.stack([left_rotmat, right_rotmat])
    if R.shape[-3:] != (15, 3, 3):
        raise ValueError(f"hand rotation matrices must have shape (..., 15, 3, 3), got {tuple(R.shape[1:])}")
    F = frames.rotations.to(R.dtype).reshape(2, *([1] * (R.ndim - 4)), 15, 3, 3)
    angles = _euler_xyz_deg(F.transpose(-1, -2) @ R @ F)
    mirror = torch.stack([_MIRROR, torch.ones(3)]).to(angles).reshape(2, *([1] * (R.ndim - 3)), 3)
    return angles * mirror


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
    """The mirror rule: the other side's angles are these with Y and Z negated."""
    angles = _tensor(angles)
    return angles * torch.tensor([1.0, -1.0, -1.0], dtype=angles.dtype)
