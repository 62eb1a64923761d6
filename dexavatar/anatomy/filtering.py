"""The body filter and the hand rectifier of paper §3.2 (training-data cleaning).

- :func:`filter_body` rejects a frame when a shoulder, elbow or wrist angle leaves its bounds,
  or the frame breaks the signer-space rule (no horizontal abduction of the upper arm behind the
  torso; horizontal adduction at most 130 degrees), keeping a per-frame, per-rule reason.
- :func:`rectify_hands` projects every hand joint's (twist, splay, bend) into its bounds and
  converts back to axis-angle, reporting per-joint violations before and after and the size of
  each correction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import roma
import torch

from dexavatar.anatomy.frames import (
    ARM_JOINT_NAMES,
    BODY_AXES,
    HAND_JOINTS,
    BodyFrames,
    HandFrames,
    body_pose_to_angles,
    hand_angles_to_pose,
    hand_pose_to_angles,
)
from dexavatar.anatomy.limits import JointLimits, closest_euler, effective_bounds, violations

__all__ = [
    "SIGNER_SPACE_MAX_ADDUCTION",
    "BodyFilterResult",
    "filter_body",
    "HandRectifyResult",
    "rectify_hands",
    "filter_precision_recall",
    "rotation_distance_deg",
    "fingertip_error_mm",
]

SIGNER_SPACE_MAX_ADDUCTION = 130.0  # degrees of horizontal adduction (paper §3.2.1)
_SIGN = {"left": -1.0, "right": 1.0}  # adduction is -Y on the left, +Y on the right


@dataclass
class BodyFilterResult:
    """keep (T,) bool; rules (T, R) bool DataFrame (True = rule broken); angles (T, 6, 3) deg."""

    keep: np.ndarray
    rules: pd.DataFrame
    angles: np.ndarray

    @property
    def reasons(self) -> list[str]:
        """Per frame, the broken rules joined by ', ' ('' for kept frames)."""
        cols = np.asarray(self.rules.columns)
        return [", ".join(cols[row]) for row in self.rules.to_numpy()]

    def summary(self) -> pd.DataFrame:
        """Frames breaking each rule (a frame may break several) and the share kept."""
        counts = self.rules.sum(axis=0)
        out = pd.DataFrame({"frames": counts, "share": counts / max(len(self.keep), 1)})
        return out[out.frames > 0].sort_values("frames", ascending=False)


def filter_body(
    body_pose, frames: BodyFrames, limits: JointLimits, max_adduction: float = SIGNER_SPACE_MAX_ADDUCTION
) -> BodyFilterResult:
    """Filter frames of ``body_pose (T, 21, 3)`` (axis-angle) against ``limits`` (body table).

    Rules (columns of ``result.rules``): ``<joint>.<axis>`` for every bound of the table (e.g.
    ``left_elbow.Y``), ``signer_space.behind_torso`` and ``signer_space.adduction`` per side,
    and ``invalid`` for frames with NaN / infinite values. Of the two XYZ Euler triples of a
    joint rotation the one closer to the bounds is judged (:func:`~dexavatar.anatomy.limits.closest_euler`).
    """
    body_pose = torch.as_tensor(body_pose)
    if body_pose.ndim != 3 or body_pose.shape[-2:] != (21, 3):
        raise ValueError(f"body_pose must have shape (T, 21, 3), got {tuple(body_pose.shape)}")
    invalid = ~torch.isfinite(body_pose).all(dim=(-1, -2))
    safe = torch.where(invalid[:, None, None], torch.zeros_like(body_pose), body_pose)
    angles = closest_euler(body_pose_to_angles(safe, frames).double(), limits)
    excess = violations(angles, limits).numpy() != 0.0  # (T, 6, 3)
    cols: dict[str, np.ndarray] = {}
    for j, joint in enumerate(ARM_JOINT_NAMES):
        for a, axis in enumerate(BODY_AXES):
            cols[f"{joint}.{axis}"] = excess[:, j, a]
    y = angles[..., 1].numpy()
    for side in ("left", "right"):
        j = ARM_JOINT_NAMES.index(f"{side}_shoulder")
        adduction = _SIGN[side] * y[:, j]  # > 0 towards the chest, < 0 behind the torso
        cols[f"signer_space.{side}_behind_torso"] = adduction < 0.0
        cols[f"signer_space.{side}_adduction"] = adduction > max_adduction
    cols["invalid"] = invalid.numpy()
    rules = pd.DataFrame(cols)
    for c in rules.columns:  # an invalid frame breaks only the 'invalid' rule
        if c != "invalid":
            rules.loc[rules["invalid"], c] = False
    keep = ~rules.to_numpy().any(axis=1)
    return BodyFilterResult(keep=keep, rules=rules, angles=angles.numpy())


def filter_precision_recall(keep: np.ndarray, corrupted: np.ndarray) -> dict[str, float]:
    """Precision / recall of rejection against injected labels (True = corrupted frame).

    precision = rejected & corrupted / rejected; recall = rejected & corrupted / corrupted;
    also the share of clean frames kept.
    """
    rejected = ~np.asarray(keep, dtype=bool)
    corrupted = np.asarray(corrupted, dtype=bool)
    tp = float(np.sum(rejected & corrupted))
    return {
        "precision": tp / rejected.sum() if rejected.any() else float("nan"),
        "recall": tp / corrupted.sum() if corrupted.any() else float("nan"),
        "clean_kept": float(np.mean(~rejected[~corrupted])) if (~corrupted).any() else float("nan"),
        "rejected": int(rejected.sum()),
        "corrupted": int(corrupted.sum()),
        "frames": int(len(corrupted)),
    }


@dataclass
class HandRectifyResult:
    """Rectified ``pose (T, 15, 3)``; angles and signed excess (T, 15, 3) degrees before and
    after; ``correction_deg (T, 15)``: the rotation angle between each original and rectified
    joint rotation."""

    pose: torch.Tensor
    angles_before: np.ndarray
    angles_after: np.ndarray
    excess_before: np.ndarray
    excess_after: np.ndarray
    correction_deg: np.ndarray

    def summary(self) -> pd.DataFrame:
        """Per joint: share of frames violating before / after, mean and max correction."""
        before = np.any(self.excess_before != 0, axis=-1)
        after = np.any(np.abs(self.excess_after) > 1e-3, axis=-1)
        return pd.DataFrame(
            {
                "violating_before": before.mean(0),
                "violating_after": after.mean(0),
                "mean_correction_deg": self.correction_deg.mean(0),
                "max_correction_deg": self.correction_deg.max(0),
            },
            index=list(HAND_JOINTS),
        )


def rectify_hands(hand_pose, side: str, frames: HandFrames, limits: JointLimits) -> HandRectifyResult:
    """Project ``hand_pose (T, 15, 3)`` of one hand into ``limits`` (a hand table)."""
    hand_pose = torch.as_tensor(hand_pose)
    if hand_pose.ndim != 3 or hand_pose.shape[-2:] != (15, 3):
        raise ValueError(f"{side} hand pose must have shape (T, 15, 3), got {tuple(hand_pose.shape)}")
    if not torch.isfinite(hand_pose).all():
        raise ValueError(f"{side} hand pose contains NaN or infinite values; drop or repair those frames first")
    hand_pose = hand_pose.double()
    angles = hand_pose_to_angles(hand_pose, side, frames)
    lo, hi = effective_bounds(angles, limits)
    clamped = torch.minimum(torch.maximum(angles, lo), hi)
    # the splay bounds depend on the bend when scaled: recompute them from the clamped bend
    lo, hi = effective_bounds(clamped, limits)
    clamped = torch.minimum(torch.maximum(clamped, lo), hi)
    changed = (clamped != angles).any(dim=-1, keepdim=True)
    rectified = torch.where(changed, hand_angles_to_pose(clamped, side, frames), hand_pose)
    after = hand_pose_to_angles(rectified, side, frames)
    delta = roma.rotvec_to_rotmat(hand_pose).transpose(-1, -2) @ roma.rotvec_to_rotmat(rectified)
    correction = torch.rad2deg(roma.rotmat_to_rotvec(delta).norm(dim=-1))
    return HandRectifyResult(
        pose=rectified.to(torch.float32),
        angles_before=angles.numpy(),
        angles_after=after.numpy(),
        excess_before=violations(angles, limits).numpy(),
        excess_after=violations(after, limits).numpy(),
        correction_deg=correction.numpy(),
    )


def rotation_distance_deg(pose_a, pose_b) -> np.ndarray:
    """Per joint rotation angle between two axis-angle poses ``(..., J, 3)`` -> ``(..., J)`` degrees."""
    Ra = roma.rotvec_to_rotmat(torch.as_tensor(pose_a, dtype=torch.float64))
    Rb = roma.rotvec_to_rotmat(torch.as_tensor(pose_b, dtype=torch.float64))
    return torch.rad2deg(roma.rotmat_to_rotvec(Ra.transpose(-1, -2) @ Rb).norm(dim=-1)).numpy()


def fingertip_error_mm(model, side: str, pose_a, pose_b, batch: int = 4096) -> np.ndarray:
    """Distance (mm) between the five fingertips of two hand poses ``(T, 15, 3)`` of one hand,
    posed on ``model`` with the body at rest -> ``(T, 5)`` (thumb, index, middle, ring, pinky)."""
    pose_a, pose_b = torch.as_tensor(pose_a), torch.as_tensor(pose_b)
    first = 66 if side == "left" else 71  # fingertip keypoints (dexavatar.body_model.joint_maps)
    out = []
    with torch.no_grad():
        for i in range(0, len(pose_a), batch):
            ka = model(**{f"{side}_hand_pose": pose_a[i : i + batch]}, vertices=False).keypoints[:, first : first + 5]
            kb = model(**{f"{side}_hand_pose": pose_b[i : i + batch]}, vertices=False).keypoints[:, first : first + 5]
            out.append(1000.0 * (ka - kb).norm(dim=-1).double().numpy())
    return np.concatenate(out) if out else np.zeros((0, 5))
