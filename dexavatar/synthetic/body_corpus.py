"""Synthetic upper-body signing corpus (docs/conventions.md, synthetic world): stands in for SignAvatars / How2Sign fits.

Every synthetic signer has a shape (10 betas ~ N(0, 0.8^2)), a speed factor and a dominant hand
(left 10 %, right 90 %). A sequence is a string of "signs": the dominant wrist (both wrists in
two-handed signs) travels between signer-space locations -- forehead, cheek, chin, mouth, chest,
stomach, the other shoulder, neutral space in front of the torso at four heights and four lateral
offsets, the other hand -- along minimum-jerk paths, holds there briefly, and moves on. Arms are
posed by analytic two-bone inverse kinematics on the model's own rest joints for the signer's
betas (so the wrist lands on its target to float precision, see :func:`two_bone_ik`), with an
elbow swivel (down, out and a little forward, varied per hold), a forearm pronation and a wrist
orientation that vary smoothly. In one-handed signs the other arm rests low; two-handed signs are
either symmetric (mirrored locations) or "base hand" signs (the dominant hand moves to the still
other hand). Spine1-3, neck and head sway a little. Handshapes come from the manual alphabet of
:mod:`dexavatar.synthetic.hand_corpus` (one per sign, relaxed between).

A share of frames (``corruption_rate``, default 15 %) is then corrupted the way pseudo ground
truth fails, in short bursts, by rotating joints of that frame's clean pose:

=================  =====================================================================
``over_elevated``  the upper arm raised overhead: swung 10-50 deg forward, then elevated 95-140
``behind_torso``   the upper arm swung back behind the torso plane (horizontal abduction 20-60)
``outstretched``   the arm raised high in front (elevation 30-75) with the elbow straight and
                   hyperextended (12-35 deg)
``over_twisted``   the upper arm or forearm rotated 100-170 deg about its bone, or the wrist at
                   an extreme (deviation 62-85 / flexion-extension 105-150)
``jitter``         a one- or two-frame glitch: a random 40-120 deg rotation of one arm joint
=================  =====================================================================

Shoulder, elbow and wrist angles of over_elevated / behind_torso / outstretched and of the wrist
are set as intrinsic XYZ Euler angles in the anatomical frames of :mod:`dexavatar.anatomy`
(docs/conventions.md, "Body joint frames and limits"), with little twist, so they mean what they say physically and break the released
bounds in both of their Euler triples; twists are true rotations about the rest bone.

Clean keys keep each arm inside the released range of motion and the signer-space rule (the elbow
swivel of a key is moved, in 5-degree steps, to the nearest value that complies; transitions that
still leave the bounds get a smooth swivel bump), so the paper's body filter keeps ~98 % of the
clean frames; the rest are transitions near the Euler singularity (horizontal adduction ~90).

Per frame ``frame_data`` (saved in the ``.npz``): ``corruption`` (T,) str ('' = clean), ``corruption_side`` (T,) int8 (0 left, 1 right, -1 none), ``corruption_joint`` (T,) int8
(the body_pose index of the main joint changed, -1 none), ``clean_body_pose`` (T, 21, 3),
``wrist_target`` (T, 2, 3) (left, right; model frame, metres), ``sign`` (T,) int16 (-1 outside
signs), ``two_handed`` (T,) bool. ``body_pose == clean_body_pose`` exactly where
``corruption == ''``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from dexavatar.anatomy import (
    body_angles_to_pose,
    body_frames,
    body_pose_to_angles,
    filter_body,
    hand_angles_to_pose,
    hand_frames,
    load_body_limits,
)
from dexavatar.body_model.skeleton import joint_index
from dexavatar.config import ProfiledConfig
from dexavatar.io.motion import MotionSequence, save_amass_npz
from dexavatar.rotations import axis_angle_to_rotmat, rotmat_to_rotvec, rotvec_to_rotmat
from dexavatar.synthetic.common import (
    CorpusResult,
    assign_signer_splits,
    keyframe_trajectory,
    segment_frames,
    signer_rng,
    write_manifest,
)
from dexavatar.synthetic.handshapes import HANDSHAPES, handshape_angles
from dexavatar.synthetic.signing_space import (
    ADDUCTION_SIGN,
    ANATOMY_ROWS,
    CONTACT_LOCATIONS,
    ELEVATION_SIGN,
    NEUTRAL_LOCATIONS,
    OPEN_ARM_LENGTH,
    SIDE_SIGN,
    SWIVEL_MARGIN,
    SYMMETRIC_LOCATIONS,
    arm_length,
    arm_poses,
    local_to_body_pose,
    rest_joints,
    signer_location,
    unit,
)

__all__ = ["CORRUPTION_KINDS", "BodyCorpusConfig", "generate_body_corpus", "corrupt_body_pose", "sign_sequence"]

CORRUPTION_KINDS = ("over_elevated", "behind_torso", "outstretched", "over_twisted", "jitter")

# ------------------------------------------------------------------------------------------
# config
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BodyCorpusConfig(ProfiledConfig):
    """Sizes and knobs of the body corpus. Defaults: a tiny corpus for tests.

    Profiles: :meth:`quick` (40 signers x 3 sequences x 8 signs: 120 files, ~38 k frames at
    30 fps, 62 MB) and :meth:`full` (160 x 4 x 10: 640 files, ~240 k frames, 390 MB); generation
    times in docs/performance.md. The defaults (4 x 1 x 3, ~600 frames) are for tests.
    """

    PROFILE_ENTRY = "body_corpus"

    num_signers: int = 4
    sequences_per_signer: int = 1
    signs_per_sequence: int = 3
    num_dev_signers: int = 1
    num_test_signers: int = 1
    seed: int = 0
    fps: float = 30.0
    corruption_rate: float = 0.15
    corruption_kinds: tuple[str, ...] = CORRUPTION_KINDS
    corruption_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)
    corrupt_dominant_share: float = 0.75  # share of corruptions on the dominant arm
    two_handed_share: float = 0.45
    left_handed_share: float = 0.10
    betas_std: float = 0.8
    num_betas: int = 10
    speed_range: tuple[float, float] = (0.8, 1.25)
    swivel_range: float = 20.0  # +- degrees about the default elbow direction, per hold
    handshapes: bool = True

    def __post_init__(self):
        unknown = set(self.corruption_kinds) - set(CORRUPTION_KINDS)
        if unknown:
            raise ValueError(f"unknown corruption kinds {sorted(unknown)}; choose from {CORRUPTION_KINDS}")
        if len(self.corruption_weights) != len(self.corruption_kinds):
            raise ValueError("corruption_weights needs one weight per corruption kind")
        if not 0.0 <= self.corruption_rate < 1.0:
            raise ValueError(f"corruption_rate must be in [0, 1), got {self.corruption_rate}")


# ------------------------------------------------------------------------------------------
# corruption
# ------------------------------------------------------------------------------------------
def _segments(rng, T: int, n_target: int, kinds, weights) -> list[tuple[int, int, str]]:
    """Non-overlapping (start, length, kind) segments covering exactly ``n_target`` of T frames."""
    if n_target <= 0:
        return []
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    segs, total = [], 0
    while total < n_target:
        kind = kinds[int(rng.choice(len(kinds), p=w))]
        n = (1 if rng.random() < 0.7 else 2) if kind == "jitter" else int(rng.integers(2, 9))
        n = min(n, n_target - total)
        segs.append([kind, n])
        total += n
    order = rng.permutation(len(segs))
    segs = [segs[i] for i in order]
    free = T - n_target
    gaps = np.sort(rng.integers(0, free + 1, size=len(segs)))
    out, used = [], 0
    for (kind, n), g in zip(segs, gaps):
        start = int(g) + used
        out.append((start, n, kind))
        used += n
    return out


def corrupt_body_pose(clean: np.ndarray, rng: np.random.Generator, rate: float, kinds, weights, dominant: str,
                      J0: np.ndarray, frames, dominant_share: float = 0.75):
    """Corrupt ``rate`` of the frames of ``clean (T, 21, 3)``; returns (pose, kind (T,), side (T,), joint (T,)).

    See the module doc for the kinds. Only the joints a corruption changes are rewritten; every
    other value (and every clean frame) stays bit-identical to ``clean``.
    """
    T = clean.shape[0]
    pose = clean.copy()
    label = np.full(T, "", dtype="<U13")
    side_lab = np.full(T, -1, dtype=np.int8)
    joint_lab = np.full(T, -1, dtype=np.int8)
    n_target = int(round(rate * T))
    segs = _segments(rng, T, n_target, list(kinds), list(weights))
    other = "left" if dominant == "right" else "right"
    for start, n, kind in segs:
        fr = np.arange(start, start + n)
        side = dominant if rng.random() < dominant_share else other
        sh_i, el_i, wr_i = ANATOMY_ROWS[side]
        sh, el, wr = (joint_index(f"{side}_{p}") - 1 for p in ("shoulder", "elbow", "wrist"))
        ang = body_pose_to_angles(torch.as_tensor(clean[fr]), frames).double().numpy()  # (n, 6, 3)
        new = ang.copy()
        changed: list[int] = []
        main = sh
        if kind == "over_elevated":  # swung 10-50 deg forward, then raised 95-140 deg: overhead
            new[:, sh_i] = [rng.uniform(-20, 20), ADDUCTION_SIGN[side] * rng.uniform(10.0, 50.0), ELEVATION_SIGN[side] * rng.uniform(95.0, 140.0)]
            changed = [sh_i]
        elif kind == "behind_torso":  # swung 20-60 deg back behind the torso plane, little twist
            elev = np.clip(new[:, sh_i, 2] * ELEVATION_SIGN[side], -70.0, 30.0) * ELEVATION_SIGN[side]
            new[:, sh_i, 0] = rng.uniform(-30, 30)
            new[:, sh_i, 1] = -ADDUCTION_SIGN[side] * rng.uniform(20.0, 60.0)
            new[:, sh_i, 2] = elev
            changed = [sh_i]
        elif kind == "outstretched":  # arm raised high in front, elbow straight and hyperextended
            new[:, sh_i] = [rng.uniform(-20, 20), ADDUCTION_SIGN[side] * rng.uniform(20.0, 80.0), ELEVATION_SIGN[side] * rng.uniform(30.0, 75.0)]
            new[:, el_i] = [rng.uniform(-20, 20), -ADDUCTION_SIGN[side] * rng.uniform(12.0, 35.0), rng.uniform(-8, 8)]
            changed, main = [sh_i, el_i], el
        elif kind == "over_twisted":
            which = rng.choice(["shoulder", "elbow", "wrist"])
            if which == "wrist":
                if rng.random() < 0.5:
                    new[:, wr_i, 1] = rng.choice([-1.0, 1.0]) * rng.uniform(62.0, 85.0)
                else:
                    new[:, wr_i, 2] = rng.choice([-1.0, 1.0]) * rng.uniform(105.0, 150.0)
                changed, main = [wr_i], wr
        elif kind == "jitter":
            main = int(rng.choice([sh, el, wr]))
        if changed:
            full = body_angles_to_pose(torch.as_tensor(new), frames).double().numpy()
            for c in changed:
                j = (sh, el, wr)[(sh_i, el_i, wr_i).index(c)]
                pose[fr, j] = full[:, j]
        elif kind == "over_twisted":  # a true twist about the shoulder->elbow or elbow->wrist bone
            a, b = (("shoulder", "elbow"), ("elbow", "wrist"))[int(which == "elbow")]
            axis = unit(J0[joint_index(f"{side}_{b}")] - J0[joint_index(f"{side}_{a}")])
            j = sh if which == "shoulder" else el
            phi = np.radians(rng.choice([-1.0, 1.0]) * rng.uniform(100.0, 170.0))
            pose[fr, j] = rotmat_to_rotvec(rotvec_to_rotmat(clean[fr, j]) @ axis_angle_to_rotmat(axis, phi))
            main = j
        elif kind == "jitter":
            axis = unit(rng.normal(size=3))
            R = axis_angle_to_rotmat(axis, np.radians(rng.uniform(40.0, 120.0)))
            pose[fr, main] = rotmat_to_rotvec(R @ rotvec_to_rotmat(clean[fr, main]))
        label[fr] = kind
        side_lab[fr] = 0 if side == "left" else 1
        joint_lab[fr] = main
    return pose, label, side_lab, joint_lab


# ------------------------------------------------------------------------------------------
# sign scripts
# ------------------------------------------------------------------------------------------
def _sample_sign(rng, J0, dominant: str, two_handed: bool, shapes: list[str]) -> list[dict]:
    """Hold keys of one sign: per hold, each hand's location (spine3 rest coords) and handshape."""
    other = "left" if dominant == "right" else "right"
    n_holds = int(rng.choice([1, 2, 3], p=[0.3, 0.5, 0.2]))
    kind = "one" if not two_handed else ("symmetric" if rng.random() < 0.5 else "base")
    dom_shape = str(rng.choice(shapes))
    holds = []
    if kind == "base":
        base_loc = str(rng.choice([f"neutral_{h}{l}" for h in (1, 2) for l in (1, 2)]))
        base_jit = rng.uniform(-0.02, 0.02, 3)
        base = signer_location(J0, base_loc, other, base_jit)
        base_shape = str(rng.choice(["B", "5", "S", dom_shape]))
    for h in range(n_holds):
        jit = rng.uniform(-0.025, 0.025, 3)
        if kind == "one":
            loc = str(rng.choice(CONTACT_LOCATIONS)) if (h == 0 and rng.random() < 0.5) else str(rng.choice(NEUTRAL_LOCATIONS))
            dom = signer_location(J0, loc, dominant, jit)
            nd = signer_location(J0, "rest", other, rng.uniform(-0.02, 0.02, 3))
            nd_loc, nd_shape = "rest", "relaxed"
        elif kind == "symmetric":
            loc = str(rng.choice(SYMMETRIC_LOCATIONS))
            dom = signer_location(J0, loc, dominant, jit)
            nd = signer_location(J0, loc, other, jit * np.array([1, 1, 1]) + rng.uniform(-0.01, 0.01, 3))
            nd_loc, nd_shape = loc, dom_shape
        else:
            s_d = SIDE_SIGN[dominant]
            k = arm_length(J0, dominant) / OPEN_ARM_LENGTH
            lift = rng.uniform(0.03, 0.10) if h % 2 == 0 else rng.uniform(0.08, 0.16)
            dom = base + k * np.array([s_d * rng.uniform(0.07, 0.12), lift, rng.uniform(-0.01, 0.04)])
            loc, nd, nd_loc, nd_shape = "other_hand", base, base_loc, base_shape
        holds.append({"loc": loc, "dom": dom, "nd": nd, "nd_loc": nd_loc, "dom_shape": dom_shape,
                      "nd_shape": nd_shape, "kind": kind})
    return holds


_SWIVEL_OFFSETS = np.arange(-60.0, 61.0, 5.0)


def _fit_swivels(J0, keys, sides, frames_body, limits=None) -> None:
    """Per key and arm, move the elbow swivel to the nearest value (5-degree steps, +-60) whose
    pose keeps that arm inside the released range of motion and the signer-space rule, as clean
    signing does (in place; the key keeps its swivel when it already complies)."""
    limits = limits or _released_limits()
    K, C = len(keys), len(_SWIVEL_OFFSETS)
    Fw = {"left": frames_body.rotations[4].double().numpy(), "right": frames_body.rotations[5].double().numpy()}

    def rep(field, side):
        v = np.stack([np.asarray(k[side][field], dtype=np.float64) for k in keys])
        return np.repeat(v, C, axis=0)

    tg = {s: rep("target", s) for s in sides}
    sw = {s: rep("swivel", s) + np.tile(_SWIVEL_OFFSETS, K) for s in sides}
    arms = arm_poses(J0, np.zeros((K * C, 5, 3)), tg, sw, {s: rep("pron", s) for s in sides},
                     {s: rep("wrist", s) for s in sides}, Fw)
    rules = filter_body(local_to_body_pose(arms.local), frames_body, limits).rules
    for side in sides:
        cols = [c for c in rules.columns if c.startswith(f"{side}_") or c.startswith(f"signer_space.{side}_")]
        broken = rules[cols].to_numpy().sum(axis=1).reshape(K, C)
        cost = broken * 1000.0 + np.abs(_SWIVEL_OFFSETS)[None]
        best = np.argmin(cost, axis=1)
        for k in range(K):
            keys[k][side]["swivel"] = float(keys[k][side]["swivel"] + _SWIVEL_OFFSETS[best[k]])


def _repair_swivels(arms, swivels, J0, sway, traj, sides, frames_body, Fw, fps):
    """Swivel trajectories with smooth bumps where a frame leaves the (shrunk) released bounds.

    For each run of out-of-bounds frames of an arm, the swivel offset (5-degree steps, +-60) that
    brings the run's frames back (the median of the per-frame best) is applied over the run and
    blended in and out over ~0.2 s with minimum-jerk ramps. Returns (swivels, changed).
    """
    limits = _released_limits(SWIVEL_MARGIN / 2)
    rules = filter_body(local_to_body_pose(arms.local), frames_body, limits).rules
    T = arms.local.shape[0]
    C = len(_SWIVEL_OFFSETS)
    out, changed = {s: np.array(v, dtype=np.float64) for s, v in swivels.items()}, False
    ramp = max(2, int(0.2 * fps))
    for side in sides:
        cols = [c for c in rules.columns if c.startswith(f"{side}_") or c.startswith(f"signer_space.{side}_")]
        bad = rules[cols].to_numpy().any(axis=1)
        if not bad.any():
            continue
        idx = np.flatnonzero(bad)
        n = len(idx)
        rep = lambda a: np.repeat(a[idx], C, axis=0)  # noqa: E731
        tg = {s: rep(traj[s]["target"]) for s in sides}
        sw = {s: rep(out[s]) + (np.tile(_SWIVEL_OFFSETS, n) if s == side else 0.0) for s in sides}
        cand = arm_poses(J0, rep(sway), tg, sw, {s: rep(traj[s]["pron"]) for s in sides},
                         {s: rep(traj[s]["wrist"]) for s in sides}, Fw)
        r2 = filter_body(local_to_body_pose(cand.local), frames_body, _released_limits()).rules
        broken = r2[cols].to_numpy().sum(axis=1).reshape(n, C)
        best = _SWIVEL_OFFSETS[np.argmin(broken * 1000.0 + np.abs(_SWIVEL_OFFSETS)[None], axis=1)]
        bump = np.zeros(T)
        runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        pos = 0
        for run in runs:
            off = float(np.median(best[pos:pos + len(run)]))
            pos += len(run)
            if off == 0.0:
                continue
            a, b = int(run[0]), int(run[-1])
            prof = np.zeros(T)
            prof[a:b + 1] = 1.0
            k = np.arange(1, ramp + 1)
            s_in = 1.0 - np.clip(k / (ramp + 1), 0, 1)
            s_in = 1.0 - (10 * s_in ** 3 - 15 * s_in ** 4 + 6 * s_in ** 5)
            lo_i = a - k
            prof[lo_i[lo_i >= 0]] = np.maximum(prof[lo_i[lo_i >= 0]], 1.0 - s_in[lo_i >= 0])
            hi_i = b + k
            prof[hi_i[hi_i < T]] = np.maximum(prof[hi_i[hi_i < T]], 1.0 - s_in[hi_i < T])
            bump = np.where(np.abs(off * prof) > np.abs(bump), off * prof, bump)
        if np.any(bump != 0):
            out[side] = out[side] + bump
            changed = True
    return out, changed


_LIMITS_CACHE: dict = {}


def _released_limits(margin: float = SWIVEL_MARGIN):
    """The released body bounds shrunk by ``margin`` degrees on every side (cached)."""
    import dataclasses


    if margin not in _LIMITS_CACHE:
        lim = load_body_limits("released")
        _LIMITS_CACHE[margin] = dataclasses.replace(lim, lo=np.asarray(lim.lo) + margin, hi=np.asarray(lim.hi) - margin)
    return _LIMITS_CACHE[margin]


def _sway_keys(rng, T, fps):
    """(T, 5, 3) Euler degrees of spine1-3, neck, head: min-jerk between random keys ~every second."""
    amp = np.array([[2.5, 3.0, 2.0], [2.5, 3.0, 2.0], [2.5, 3.0, 2.0], [3.0, 4.0, 2.0], [6.0, 8.0, 3.0]])
    keys, holds, moves, total = [], [], [], 0
    while total < T:
        keys.append(rng.uniform(-1, 1, (5, 3)) * amp)
        holds.append(1)
        m = int(rng.uniform(0.8, 1.6) * fps)
        moves.append(m)
        total += 1 + m
    moves = moves[:-1]
    traj = keyframe_trajectory(np.stack(keys), holds, moves)
    if len(traj) < T:
        traj = np.concatenate([traj, np.repeat(traj[-1:], T - len(traj), 0)])
    return traj[:T]


def _hand_angles(shape: str, rng) -> np.ndarray:

    return handshape_angles(shape) + rng.uniform(-2.0, 2.0, (15, 3)) * np.array([0.3, 1.0, 1.0])


def sign_sequence(cfg: BodyCorpusConfig, rng, J0, dominant, speed, frames_body, frames_hand, shapes):
    """One signed sequence: clean pose dict + per-frame annotations."""
    fps = cfg.fps
    other = "left" if dominant == "right" else "right"
    sides = (dominant, other)

    def sec(lo, hi):
        return max(1, int(round(rng.uniform(lo, hi) / speed * fps)))

    def rest_key():
        return {side: {"target": signer_location(J0, "rest", side, rng.uniform(-0.015, 0.015, 3)),
                       "swivel": rng.uniform(-5, 5), "pron": rng.uniform(-10, 10),
                       "wrist": rng.uniform(-8, 8, 3), "hand": _hand_angles("relaxed", rng)} for side in sides}

    keys, holds, moves, sign_of_key, two_of_key, script = [rest_key()], [sec(0.3, 0.6)], [], [-1], [False], []
    for i in range(cfg.signs_per_sequence):
        two = bool(rng.random() < cfg.two_handed_share)
        sign = _sample_sign(rng, J0, dominant, two, shapes)
        script.append({"holds": [h["loc"] for h in sign], "other": [h["nd_loc"] for h in sign],
                       "kind": sign[0]["kind"], "shape": sign[0]["dom_shape"]})
        dom_hand = _hand_angles(sign[0]["dom_shape"], rng)
        nd_hand = _hand_angles(sign[0]["nd_shape"], rng)
        for h_i, h in enumerate(sign):
            moves.append(sec(0.3, 0.6) if h_i == 0 else sec(0.22, 0.45))
            sw = rng.uniform(-cfg.swivel_range, cfg.swivel_range)
            key = {dominant: {"target": h["dom"], "swivel": sw, "pron": rng.uniform(-40, 60),
                              "wrist": rng.uniform(-1, 1, 3) * np.array([25, 15, 30]), "hand": dom_hand},
                   other: {"target": h["nd"], "swivel": sw if h["kind"] == "symmetric" else rng.uniform(-5, 5),
                           "pron": rng.uniform(-40, 60) if h["kind"] != "one" else rng.uniform(-10, 10),
                           "wrist": rng.uniform(-1, 1, 3) * np.array([20, 12, 25]), "hand": nd_hand}}
            keys.append(key)
            holds.append(sec(0.08, 0.3))
            sign_of_key.append(i)
            two_of_key.append(h["kind"] != "one")
    moves.append(sec(0.4, 0.7))
    keys.append(rest_key())
    holds.append(sec(0.3, 0.5))
    sign_of_key.append(-1)
    two_of_key.append(False)

    _fit_swivels(J0, keys, sides, frames_body)

    def stack(field, side):
        return np.stack([np.asarray(k[side][field], dtype=np.float64) for k in keys])

    traj = {side: {f: keyframe_trajectory(stack(f, side), holds, moves) for f in ("target", "swivel", "pron", "wrist", "hand")}
            for side in sides}
    seg = segment_frames(holds, moves)
    T = len(seg)
    # a frame belongs to a sign while holding one of its keys or moving between two of its keys
    nxt = np.minimum(seg + 1, len(keys) - 1)
    sk = np.asarray(sign_of_key)
    in_sign = np.where(sk[seg] == sk[nxt], sk[seg], -1)
    hold_mask = np.concatenate([np.r_[np.ones(holds[k], bool), np.zeros(moves[k] if k < len(moves) else 0, bool)]
                                for k in range(len(holds))])
    in_sign = np.where(hold_mask & (sk[seg] >= 0), sk[seg], in_sign)
    two = np.asarray(two_of_key)[seg] & (in_sign >= 0)

    sway = _sway_keys(rng, T, fps)
    Fw = {"left": frames_body.rotations[4].double().numpy(), "right": frames_body.rotations[5].double().numpy()}
    def pose_with(swivels):
        return arm_poses(J0, sway, {s: traj[s]["target"] for s in sides}, swivels,
                         {s: traj[s]["pron"] for s in sides}, {s: traj[s]["wrist"] for s in sides}, Fw, dominant)

    swivels = {s: traj[s]["swivel"] for s in sides}
    arms = pose_with(swivels)
    for _ in range(2):  # transitions between compliant keys can still leave the bounds: bend them back
        swivels, changed = _repair_swivels(arms, swivels, J0, sway, traj, sides, frames_body, Fw, fps)
        if not changed:
            break
        arms = pose_with(swivels)
    body_pose = local_to_body_pose(arms.local)
    hands = {s: hand_angles_to_pose(torch.as_tensor(traj[s]["hand"]), s, frames_hand).double().numpy()
             for s in sides}
    return {"body_pose": body_pose, "left_hand_pose": hands["left"], "right_hand_pose": hands["right"],
            "wrist_target": arms.targets, "sign": in_sign.astype(np.int16), "two_handed": two, "script": script}


# ------------------------------------------------------------------------------------------
# the generator
# ------------------------------------------------------------------------------------------
def generate_body_corpus(config: BodyCorpusConfig | None = None, folder: str | Path | None = None, *,
                         model, progress: bool = True) -> CorpusResult:
    """Generate the body corpus (see the module doc); write it to ``folder`` when given.

    Files: ``folder/<split>/<signer>/<signer>_seqNN.npz`` + ``folder/manifest.json``.
    ``model``: the body model (rest joints per signer's betas, anatomical frames).
    """
    cfg = config or BodyCorpusConfig()
    t0 = time.perf_counter()
    folder = Path(folder) if folder is not None else None
    splits = assign_signer_splits(cfg.num_signers, cfg.num_dev_signers, cfg.num_test_signers, cfg.seed, "body")
    fb, fh = body_frames(model), hand_frames(model)
    shapes = sorted(HANDSHAPES) if cfg.handshapes else ["relaxed"]
    signers = []
    for i in range(cfg.num_signers):
        rng = signer_rng(cfg.seed, "body", i)
        betas = rng.normal(0.0, cfg.betas_std, cfg.num_betas)
        dominant = "left" if rng.random() < cfg.left_handed_share else "right"
        speed = float(rng.uniform(*cfg.speed_range))
        signers.append({"index": i, "id": f"S{i:03d}", "betas": betas, "dominant": dominant, "speed": speed,
                        "split": splits[i]})
    J0s = rest_joints(model, np.stack([s["betas"] for s in signers]))
    sequences, files, entries = [], [], []
    bar = tqdm(total=cfg.num_signers * cfg.sequences_per_signer, desc="body corpus", disable=not progress)
    for sg, J0 in zip(signers, J0s):
        for q in range(cfg.sequences_per_signer):
            rng = signer_rng(cfg.seed, "body", sg["index"], q + 1)
            out = sign_sequence(cfg, rng, J0, sg["dominant"], sg["speed"], fb, fh, shapes)
            clean = out["body_pose"]
            pose, label, side_lab, joint_lab = corrupt_body_pose(
                clean, rng, cfg.corruption_rate, cfg.corruption_kinds, cfg.corruption_weights, sg["dominant"],
                J0, fb, cfg.corrupt_dominant_share)
            T = len(pose)
            name = f"{sg['id']}_seq{q:02d}"
            rel = f"{sg['split']}/{sg['id']}/{name}.npz"
            clean32 = clean.astype(np.float32)
            pose32 = np.where((label == "")[:, None, None], clean32, pose.astype(np.float32))
            seq = MotionSequence(
                global_orient=np.zeros((T, 3), np.float32), body_pose=pose32,
                left_hand_pose=out["left_hand_pose"], right_hand_pose=out["right_hand_pose"],
                jaw_pose=np.zeros((T, 3), np.float32), transl=np.zeros((T, 3), np.float32),
                betas=sg["betas"].astype(np.float32), fps=cfg.fps, gender="neutral", source=rel, layout="smplx",
                meta={"corpus": "body", "signer": sg["id"], "split": sg["split"], "dominant": sg["dominant"],
                      "speed": round(sg["speed"], 6), "sequence": q, "signs": out["script"],
                      "corruption_kinds": list(CORRUPTION_KINDS)},
                frame_data={"corruption": label, "corruption_side": side_lab, "corruption_joint": joint_lab,
                            "clean_body_pose": clean32, "wrist_target": out["wrist_target"].astype(np.float32),
                            "sign": out["sign"], "two_handed": out["two_handed"]},
            ).validate()
            if folder is not None:
                files.append(save_amass_npz(seq, folder / rel))
            else:
                files.append(None)
            sequences.append(seq)
            counts = {k: int(np.sum(label == k)) for k in CORRUPTION_KINDS}
            entries.append({"file": rel, "signer": sg["id"], "split": sg["split"], "frames": T,
                            "clean_frames": int(np.sum(label == "")), "labels": counts,
                            "dominant": sg["dominant"], "speed": round(sg["speed"], 6),
                            "signs": len(out["script"]),
                            "two_handed_signs": int(sum(s["kind"] != "one" for s in out["script"]))})
            bar.update(1)
    bar.close()
    extra = {"signers": [{"id": s["id"], "split": s["split"], "dominant": s["dominant"],
                          "speed": round(s["speed"], 6), "betas": np.round(s["betas"], 6).tolist()} for s in signers],
             "labels_in": "frame_data: corruption, corruption_side, corruption_joint, clean_body_pose, "
                          "wrist_target, sign, two_handed"}
    manifest = write_manifest(folder, "body", cfg, entries, CORRUPTION_KINDS, extra) if folder is not None else {
        "corpus": "body", "files": entries, "config": cfg}
    return CorpusResult("body", cfg, sequences, files, manifest, folder, time.perf_counter() - t0)
