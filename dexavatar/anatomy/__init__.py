"""Anatomy (paper §3.2, Supp §2): joint frames, angle conversions, limits, penalty, filter, rectifier.

>>> from dexavatar.anatomy import body_frames, hand_frames, load_body_limits, filter_body
"""
from dexavatar.anatomy.filtering import (
    BodyFilterResult,
    HandRectifyResult,
    filter_body,
    filter_precision_recall,
    fingertip_error_mm,
    rectify_hands,
    rotation_distance_deg,
)
from dexavatar.anatomy.frames import (
    ARM_JOINT_NAMES,
    BODY_AXES,
    HAND_AXES,
    HAND_JOINTS,
    BodyFrames,
    HandFrames,
    body_angles_to_pose,
    body_frames,
    body_pose_to_angles,
    body_rotmat_to_angles,
    hand_angles_to_pose,
    hand_frames,
    hand_pose_to_angles,
    hands_pose_to_angles,
    hands_rotmat_to_angles,
    mirror_body_angles,
    mirror_hand_pose,
)
from dexavatar.anatomy.limits import (
    JointLimits,
    alternative_euler,
    biomech_penalty,
    closest_euler,
    effective_bounds,
    limit_tables,
    load_body_limits,
    load_hand_limits,
    violations,
)

__all__ = [
    "BODY_AXES", "ARM_JOINT_NAMES", "HAND_AXES", "HAND_JOINTS", "BodyFrames", "HandFrames",
    "body_frames", "hand_frames", "body_pose_to_angles", "body_angles_to_pose",
    "hand_pose_to_angles", "hands_pose_to_angles", "hand_angles_to_pose", "body_rotmat_to_angles",
    "hands_rotmat_to_angles", "mirror_hand_pose", "mirror_body_angles",
    "JointLimits", "load_body_limits", "load_hand_limits", "limit_tables", "violations",
    "biomech_penalty", "effective_bounds", "alternative_euler", "closest_euler", "BodyFilterResult", "filter_body",
    "filter_precision_recall", "HandRectifyResult", "rectify_hands", "rotation_distance_deg",
    "fingertip_error_mm",
]
