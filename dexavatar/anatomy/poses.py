"""Named demonstration poses (classroom): T-pose, hands in signer space, fist, flat hand, ...

Poses are built from rotations about axes of the rest (T-pose) frame, where every joint's
local frame is aligned with the world (x left, y up, z forward):

- shoulder: ``R_y`` swings the arm forward/back, ``R_z`` raises/lowers it (left arm: a
  negative z rotation lowers it; mirrored for the right);
- elbow flexion brings the forearm forward: about −y for the left elbow, +y for the right;
- handshapes are anatomical (twist, splay, bend) angles converted with the model's own hand
  frames (:mod:`dexavatar.anatomy`).
"""

from __future__ import annotations

import numpy as np
import torch

from dexavatar.anatomy import hand_angles_to_pose, hand_frames
from dexavatar.body_model.skeleton import joint_index
from dexavatar.rotations import rotmat_to_rotvec, rotvec_to_rotmat

__all__ = ["DEMO_POSES", "DEMO_HANDSHAPES", "demo_pose", "demo_handshape_angles", "axis_rotations"]

DEMO_POSES = ("t_pose", "signer_space", "fist", "flat_hand", "point", "arms_down", "hand_through_chest")


def axis_rotations(*rotations: tuple[str, float]) -> np.ndarray:
    """Rotation vector (3,) float64 of rotations about the rest frame's axes, ``(axis, degrees)``
    pairs composed like matrices (``axis_rotations(("y", a), ("z", b))`` is R_y(a) R_z(b))."""
    R = np.eye(3)
    for axis, deg in rotations:
        v = np.zeros(3)
        v[{"x": 0, "y": 1, "z": 2}[axis]] = np.radians(deg)
        R = R @ rotvec_to_rotmat(v)
    return rotmat_to_rotvec(R)


# Handshapes as anatomical (twist, splay, bend) degrees per finger and joint (1, 2, 3), in the
# convention of dexavatar.anatomy (bend > 0 curls towards the palm, splay > 0 towards the
# little finger); fingers not listed stay straight.
_CURLED = ((0.0, 0.0, 85.0), (0.0, 0.0, 95.0), (0.0, 0.0, 60.0))
DEMO_HANDSHAPES: dict[str, dict[str, tuple]] = {
    "flat": {},
    "fist": {f: _CURLED for f in ("index", "middle", "ring", "pinky")}
    | {"thumb": ((0.0, 45.0, 35.0), (0.0, 0.0, 40.0), (0.0, 0.0, 50.0))},  # thumb across the fingers
    "point": {f: _CURLED for f in ("middle", "ring", "pinky")}
    | {"thumb": ((0.0, 45.0, 35.0), (0.0, 0.0, 40.0), (0.0, 0.0, 50.0))},
    "relaxed": {
        f: ((0.0, 0.0, 15.0), (0.0, 0.0, 20.0), (0.0, 0.0, 10.0)) for f in ("index", "middle", "ring", "pinky")
    },
}


def demo_handshape_angles(name: str) -> np.ndarray:
    """(15, 3) anatomical angles (degrees) of a named handshape, SMPL-X hand joint order."""
    if name not in DEMO_HANDSHAPES:
        raise ValueError(f"unknown handshape {name!r}; choose one of {sorted(DEMO_HANDSHAPES)}")
    out = np.zeros((15, 3))
    for i, finger in enumerate(("index", "middle", "pinky", "ring", "thumb")):
        for k, angles in enumerate(DEMO_HANDSHAPES[name].get(finger, ())):
            out[3 * i + k] = angles
    return out


def demo_pose(name: str, model=None, batch: int = 1, dtype: torch.dtype = torch.float32) -> dict[str, torch.Tensor]:
    """SMPL-X parameters of a named pose: ``body_pose (B, 21, 3)``, ``left/right_hand_pose (B, 15, 3)``.

    ``model`` (a :class:`~dexavatar.body_model.layer.BodyModel`) is needed for poses with
    handshapes: they are defined as anatomical angles in the model's own hand frames.
    """
    if name not in DEMO_POSES:
        raise ValueError(f"unknown demo pose {name!r}; choose one of {DEMO_POSES}")
    body = np.zeros((21, 3))

    def set_joint(joint: str, rotvec: np.ndarray):
        body[joint_index(joint) - 1] = rotvec

    if name in ("signer_space", "fist", "point", "arms_down", "hand_through_chest"):
        # arms lowered; for signing, upper arms forward and forearms up to the chest
        down = 72.0 if name == "arms_down" else 65.0
        fwd = 0.0 if name == "arms_down" else 28.0
        set_joint("left_shoulder", axis_rotations(("y", -fwd), ("z", -down)))
        set_joint("right_shoulder", axis_rotations(("y", fwd), ("z", down)))
        if name != "arms_down":
            set_joint("left_elbow", axis_rotations(("y", -100.0)))
            set_joint("right_elbow", axis_rotations(("y", 100.0)))
            set_joint("left_wrist", axis_rotations(("x", -20.0)))
            set_joint("right_wrist", axis_rotations(("x", -20.0)))
    if name == "hand_through_chest":  # an impossible pose: the right forearm and hand inside the torso
        set_joint("right_shoulder", axis_rotations(("y", 60.0), ("z", 80.0)))
        set_joint("right_elbow", axis_rotations(("y", 140.0)))
    shapes = {
        "fist": ("fist", "fist"),
        "point": ("flat", "point"),
        "signer_space": ("relaxed", "relaxed"),
        "hand_through_chest": ("relaxed", "relaxed"),
    }
    hands = {"left": np.zeros((15, 3)), "right": np.zeros((15, 3))}
    if name in shapes:
        if model is None:
            raise ValueError(f"demo pose {name!r} has handshapes: pass the body model (demo_pose(name, model))")

        frames = hand_frames(model)
        for side, shape in zip(("left", "right"), shapes[name]):
            hands[side] = hand_angles_to_pose(torch.as_tensor(demo_handshape_angles(shape)), side, frames).numpy()

    def t(a):
        return torch.as_tensor(a, dtype=dtype).expand(batch, *a.shape).clone()

    return {"body_pose": t(body), "left_hand_pose": t(hands["left"]), "right_hand_pose": t(hands["right"])}
