"""Signing space and arm kinematics of the synthetic signing world (docs/conventions.md).

Signer-space locations (forehead, chin, chest, neutral space ...) as wrist targets relative to a
signer's rest joints, forward kinematics of the body chain, the analytic two-bone arm IK with an
elbow swivel, and the conversion of local joint rotations to ``body_pose``. numpy, float64; the
rest joints come from the body model (:func:`rest_joints`). Used by the signing corpus
(:mod:`~dexavatar.synthetic.body_corpus`), the fingerspelling corpus and the evaluation set.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dexavatar.body_model.skeleton import PARENTS
from dexavatar.rotations import axis_angle_to_rotmat, euler_to_rotmat, rotmat_to_rotvec

NUM_CHAIN_JOINTS = 22  # pelvis + body_pose joints 1..21
SPINE_JOINTS = (3, 6, 9)
NECK_JOINT, HEAD_JOINT = 12, 15
ARM_JOINTS = {"left": (13, 16, 18, 20), "right": (14, 17, 19, 21)}  # collar, shoulder, elbow, wrist
SIDE_SIGN = {"left": 1.0, "right": -1.0}  # +x is the body's left
ANATOMY_ROWS = {"left": (0, 2, 4), "right": (1, 3, 5)}  # shoulder, elbow, wrist rows of anatomy.ARM_JOINT_NAMES
MIRROR = {"left": np.array([1.0, -1.0, -1.0]), "right": np.array([1.0, 1.0, 1.0])}
ADDUCTION_SIGN = {"left": -1.0, "right": 1.0}  # anatomical y: adduction / elbow flexion sign (the mirror rule)
ELEVATION_SIGN = {"left": 1.0, "right": -1.0}  # anatomical z: shoulder elevation (arm raised) sign
# default elbow direction (x towards the arm's own side, y up, z forward, in the spine3 frame):
# down, out and a little forward, so that the upper arm stays in front of the torso plane
SWIVEL_REF = np.array([0.6, -1.0, 0.1])
SWIVEL_MARGIN = 4.0  # degrees inside the released bounds that a key's pose must keep
OPEN_ARM_LENGTH = 0.493  # shoulder->elbow->wrist of the open model's mean shape (m)

# ------------------------------------------------------------------------------------------
# signer-space locations: anchor joint and offset (m, for the open model's mean arm length;
# x towards the hand's own side, y up, z forward), converted to spine3-local rest coordinates
# ------------------------------------------------------------------------------------------
LOCATIONS: dict[str, tuple[int, tuple[float, float, float]]] = {
    "forehead": (HEAD_JOINT, (0.07, 0.07, 0.21)),
    "cheek": (HEAD_JOINT, (0.13, -0.01, 0.16)),
    "chin": (HEAD_JOINT, (0.05, -0.08, 0.21)),
    "mouth": (HEAD_JOINT, (0.05, -0.03, 0.22)),
    "chest": (9, (0.10, 0.05, 0.24)),
    "chest_centre": (9, (0.04, 0.04, 0.26)),
    "stomach": (6, (0.09, -0.02, 0.25)),
    "shoulder_other": (9, (-0.05, 0.12, 0.21)),
    "rest": (0, (0.17, 0.07, 0.22)),
    "fingerspell": (9, (0.17, 0.10, 0.33)),
}
NEUTRAL_LATERAL = (-0.02, 0.08, 0.16, 0.25)
NEUTRAL_HEIGHT = (-0.22, -0.10, 0.02, 0.14)
for _h, _y in enumerate(NEUTRAL_HEIGHT):
    for _l, _x in enumerate(NEUTRAL_LATERAL):
        LOCATIONS[f"neutral_{_h}{_l}"] = (9, (_x, _y, 0.33))
CONTACT_LOCATIONS = ("forehead", "cheek", "chin", "mouth", "chest", "chest_centre", "stomach", "shoulder_other")
NEUTRAL_LOCATIONS = tuple(k for k in LOCATIONS if k.startswith("neutral_"))
SYMMETRIC_LOCATIONS = ("forehead", "cheek", "chest", "stomach") + NEUTRAL_LOCATIONS[4:]


def signer_location(J0: np.ndarray, name: str, side: str, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Wrist target of location ``name`` for the ``side`` hand, in spine3-local rest coordinates (3,).

    ``J0`` (55, 3) rest joints of the signer (offsets scale with the signer's arm length);
    ``offset`` (x towards the hand's side, y, z) is added before scaling.
    """
    anchor, off = LOCATIONS[name]
    k = arm_length(J0, side) / OPEN_ARM_LENGTH
    s = SIDE_SIGN[side]
    o = np.asarray(off, dtype=np.float64) + np.asarray(offset, dtype=np.float64)
    return J0[anchor] + k * np.array([s * o[0], o[1], o[2]]) - J0[9]


def arm_length(J0, side):
    _, sh, el, wr = ARM_JOINTS[side]
    return float(np.linalg.norm(J0[el] - J0[sh]) + np.linalg.norm(J0[wr] - J0[el]))




# ------------------------------------------------------------------------------------------
# rotations and kinematics (numpy, float64)
# ------------------------------------------------------------------------------------------
def unit(v, eps=1e-12):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), eps)


def forward_kinematics(J0: np.ndarray, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (T, 22, 3, 3) and positions (T, 22, 3) of body joints 0..21.

    ``local (T, 22, 3, 3)`` local joint rotations (0 = global orient); no translation. Matches the
    model's joints (linear blend skinning moves joints rigidly with their parents).
    """
    T = local.shape[0]
    Rw = np.empty_like(local)
    Pw = np.empty((T, NUM_CHAIN_JOINTS, 3))
    Rw[:, 0] = local[:, 0]
    Pw[:, 0] = J0[0]
    for j in range(1, NUM_CHAIN_JOINTS):
        p = PARENTS[j]
        Rw[:, j] = Rw[:, p] @ local[:, j]
        Pw[:, j] = Pw[:, p] + np.einsum("tab,b->ta", Rw[:, p], J0[j] - J0[p])
    return Rw, Pw


def rest_joints(model, betas) -> np.ndarray:
    """Rest (T-pose) joints (N, 55, 3) float64 of the model for betas (N, Nb)."""
    betas = np.atleast_2d(np.asarray(betas, dtype=np.float64))
    out = []
    dtype = model.v_template.dtype
    with torch.no_grad():
        for i in range(0, len(betas), 16):
            b = torch.as_tensor(betas[i:i + 16], dtype=dtype)
            out.append(model(betas=b).joints.double().cpu().numpy().reshape(len(b), -1, 3))
    return np.concatenate(out)


def two_bone_ik(shoulder, target, upper, fore, parent_rot, swivel_dir, side: str,
                reach: tuple[float, float] = (0.3, 0.97)):
    """Analytic two-bone IK for one arm; all arrays (T, ...) float64, model frame.

    ``shoulder (T, 3)`` world shoulder joint; ``target (T, 3)`` wrist target; ``upper (3,)`` and
    ``fore (3,)`` the rest bone vectors shoulder->elbow and elbow->wrist (any rest geometry:
    straight or drooping arms); ``parent_rot (T, 3, 3)`` world rotation of the shoulder's parent
    (the collar); ``swivel_dir (T, 3)`` world direction the elbow should bend towards (projected
    onto the plane normal to shoulder->target). The elbow is a hinge about the rest axis -y
    (left) / +y (right) orthogonalised to the upper arm, so flexion is positive.

    Targets closer than ``reach[0]`` or farther than ``reach[1]`` times the arm length are moved
    along the shoulder->target line into reach. Returns ``(shoulder_local (T,3,3),
    elbow_local (T,3,3), reached_target (T,3), elbow_position (T,3))``; the wrist lands on
    ``reached_target`` exactly (up to float rounding).
    """
    S = np.asarray(shoulder, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    L1, L2 = float(np.linalg.norm(upper)), float(np.linalg.norm(fore))
    D = target - S
    d = np.linalg.norm(D, axis=-1)
    u = unit(D)
    d = np.clip(d, max(reach[0] * (L1 + L2), abs(L1 - L2) * 1.001), reach[1] * (L1 + L2))
    W = S + d[:, None] * u
    cos_a = np.clip((L1 ** 2 + d ** 2 - L2 ** 2) / (2 * L1 * d), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a ** 2)
    n = swivel_dir - np.sum(swivel_dir * u, -1, keepdims=True) * u
    bad = np.linalg.norm(n, axis=-1) < 1e-6
    if np.any(bad):  # swivel along the reach line: fall back to the world's down direction
        alt = np.array([0.0, -1.0, 0.0]) - u[bad, 1:2] * u[bad]
        n[bad] = alt
    n = unit(n)
    E = S + L1 * (cos_a[:, None] * u + sin_a[:, None] * n)
    Pt = np.swapaxes(parent_rot, -1, -2)
    a_l = np.einsum("tab,tb->ta", Pt, (E - S) / L1)
    v_l = np.einsum("tab,tb->ta", Pt, W - E)
    a0 = np.asarray(upper, dtype=np.float64) / L1
    h = np.array([0.0, -1.0, 0.0]) if side == "left" else np.array([0.0, 1.0, 0.0])
    h0 = unit(h - np.dot(h, a0) * a0)
    k0 = np.cross(h0, a0)
    fore = np.asarray(fore, dtype=np.float64)
    p, r = float(np.dot(fore, a0)), float(np.dot(fore, k0))
    rho, phi = np.hypot(p, r), np.arctan2(r, p)
    C = np.sum(a_l * v_l, -1)
    delta = np.arccos(np.clip(C / rho, -1.0, 1.0)) - phi
    R_el = axis_angle_to_rotmat(h0, delta)
    w_d = np.einsum("tab,b->ta", R_el, fore)
    e2 = unit(w_d - np.sum(w_d * a0, -1, keepdims=True) * a0)
    f2 = unit(v_l - np.sum(v_l * a_l, -1, keepdims=True) * a_l)
    Erest = np.stack([np.broadcast_to(a0, e2.shape), e2, np.cross(a0, e2)], axis=-1)
    Fpose = np.stack([a_l, f2, np.cross(a_l, f2)], axis=-1)
    R_sh = Fpose @ np.swapaxes(Erest, -1, -2)
    return R_sh, R_el, W, E


@dataclass
class ArmPoses:
    """Output of :func:`arm_poses`: local (T, 22, 3, 3) rotations of joints 0..21, world targets."""

    local: np.ndarray
    targets: np.ndarray  # (T, 2, 3) reached wrist targets (left, right), model frame
    world_rot: np.ndarray
    world_pos: np.ndarray


def arm_poses(J0, sway, targets, swivel, pronation, wrist, wrist_frames, dominant: str = "right") -> ArmPoses:
    """Pose the body for per-frame wrist targets (both arms) by two-bone IK.

    ``J0 (55, 3)`` rest joints; ``sway (T, 5, 3)`` intrinsic XYZ Euler degrees of spine1, spine2,
    spine3, neck, head; ``targets`` {side: (T, 3)} wrist targets in spine3-local rest
    coordinates (:func:`signer_location`); ``swivel`` {side: (T,)} degrees about the
    shoulder->target line from the default elbow direction (down, a little out and back);
    ``pronation`` {side: (T,)} degrees of forearm rotation about the forearm bone; ``wrist``
    {side: (T, 3)} anatomical wrist Euler degrees; ``wrist_frames`` {side: (3, 3)} the wrists'
    anatomical frames (``dexavatar.anatomy.body_frames(model).rotations[4:6]``). Swivel,
    pronation and wrist angles are in the right arm's convention and mirrored for the left arm
    (the mirror rule: y and z negated), so equal numbers give mirror-image arms.
    """
    T = sway.shape[0]
    local = np.broadcast_to(np.eye(3), (T, NUM_CHAIN_JOINTS, 3, 3)).copy()
    for j, joint in enumerate((*SPINE_JOINTS, NECK_JOINT, HEAD_JOINT)):
        local[:, joint] = euler_to_rotmat("XYZ", sway[:, j])
    Rw, Pw = forward_kinematics(J0, local)
    reached = np.zeros((T, 2, 3))
    for s_i, side in enumerate(("left", "right")):
        collar, sh, el, wr = ARM_JOINTS[side]
        tgt = Pw[:, 9] + np.einsum("tab,tb->ta", Rw[:, 9], targets[side])
        s = SIDE_SIGN[side]
        ref = SWIVEL_REF * np.array([s, 1.0, 1.0])
        base = np.einsum("tab,b->ta", Rw[:, 9], unit(ref))
        parent = Rw[:, collar]
        S = Pw[:, collar] + np.einsum("tab,b->ta", parent, J0[sh] - J0[collar])
        u = unit(tgt - S)
        psi = np.radians(swivel[side]) * s
        n = np.einsum("tab,tb->ta", axis_angle_to_rotmat(u, psi), base)  # base turned about the reach line
        R_sh, R_el, W, _ = two_bone_ik(S, tgt, J0[el] - J0[sh], J0[wr] - J0[el], parent, n, side)
        w_axis = unit(J0[wr] - J0[el])
        R_el = R_el @ axis_angle_to_rotmat(w_axis, s * np.radians(pronation[side]))
        F = wrist_frames[side]
        local[:, sh], local[:, el] = R_sh, R_el
        local[:, wr] = F @ euler_to_rotmat("XYZ", np.asarray(wrist[side]) * MIRROR[side]) @ F.T
        reached[:, s_i] = W
    Rw, Pw = forward_kinematics(J0, local)
    return ArmPoses(local=local, targets=reached, world_rot=Rw, world_pos=Pw)


def local_to_body_pose(local: np.ndarray) -> np.ndarray:
    """(T, 22, 3, 3) local rotations -> body_pose (T, 21, 3) axis-angle (joints 1..21)."""
    return rotmat_to_rotvec(local[:, 1:])
