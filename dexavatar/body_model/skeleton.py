"""The SMPL-X skeleton: joint names, order and kinematic tree (smplx ``joint_names.py``; docs/conventions.md).

Joint order (55): 0 pelvis … 21 right wrist, 22 jaw, 23/24 eyes, 25–39 left hand, 40–54 right
hand, each hand index1–3, middle1–3, pinky1–3, ring1–3, thumb1–3. ``body_pose`` covers joints
1–21 (21 × 3 axis-angle values).
"""

from __future__ import annotations

__all__ = [
    "JOINT_NAMES",
    "NUM_JOINTS",
    "PARENTS",
    "SIDES",
    "NUM_BODY_JOINTS",
    "NUM_HAND_JOINTS",
    "BODY_JOINTS",
    "LEFT_HAND_JOINTS",
    "RIGHT_HAND_JOINTS",
    "FINGERS",
    "joint_index",
]

_HAND = [f"{finger}{k}" for finger in ("index", "middle", "pinky", "ring", "thumb") for k in (1, 2, 3)]

JOINT_NAMES: list[str] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "jaw",
    "left_eye",
    "right_eye",
    *[f"left_{n}" for n in _HAND],
    *[f"right_{n}" for n in _HAND],
]
NUM_JOINTS = len(JOINT_NAMES)  # 55
#: the two sides, in the kit's order everywhere (left first, as SMPL-X orders its joints)
SIDES = ("left", "right")

PARENTS: list[int] = [
    -1,
    0,
    0,
    0,
    1,
    2,
    3,
    4,
    5,
    6,
    7,
    8,
    9,
    9,
    9,
    12,
    13,
    14,
    16,
    17,
    18,
    19,
    15,
    15,
    15,
    20,
    25,
    26,
    20,
    28,
    29,
    20,
    31,
    32,
    20,
    34,
    35,
    20,
    37,
    38,
    21,
    40,
    41,
    21,
    43,
    44,
    21,
    46,
    47,
    21,
    49,
    50,
    21,
    52,
    53,
]

NUM_BODY_JOINTS = 21  # body_pose: joints 1..21
NUM_HAND_JOINTS = 15
BODY_JOINTS = list(range(1, 22))
LEFT_HAND_JOINTS = list(range(25, 40))
RIGHT_HAND_JOINTS = list(range(40, 55))
FINGERS = ("index", "middle", "pinky", "ring", "thumb")  # SMPL-X hand order


def joint_index(name: str) -> int:
    """Index of an SMPL-X joint by name (``"left_wrist"`` -> 20)."""
    try:
        return JOINT_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown SMPL-X joint {name!r}; expected one of {JOINT_NAMES}") from None
