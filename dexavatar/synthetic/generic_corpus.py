"""Synthetic everyday full-body motion (docs/conventions.md, synthetic world): stands in for AMASS / CMU (VPoser-like baseline).

Not signing-specific: each subject (10 betas ~ N(0, 0.8^2)) performs sequences that chain
activities -- standing, reaching (one or both arms, with a lean), sitting-like, crouching /
bending, a broad "general" pose drawn across the everyday range of every joint, conversational
gesturing (hands in front of the torso, elbows bent: AMASS's CMU / BMLrub subsets hold such talking
and gesturing takes; without them a generic prior cannot express a signer's arms at all), and walking
(a gait cycle of hips, knees, ankles with counter-swinging arms, a little trunk rotation and
forward translation) -- with minimum-jerk transitions between key poses. All 21 body joints move.
Key poses are drawn per joint as intrinsic XYZ Euler angles in the T-pose frame (docs/conventions.md;
right side = left with y and z negated) inside :data:`EVERYDAY_RANGE`, a generous everyday range
(within the clinical range of motion, params/limits/body_clinical.yaml, for the arms). Hands are flat to lightly curled.

Per file ``frame_data``: ``activity`` (T,) str (one of :data:`ACTIVITIES`, or ``transition``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from dexavatar.anatomy import hand_angles_to_pose, hand_frames
from dexavatar.config import ProfiledConfig
from dexavatar.io.motion import MotionSequence, save_amass_npz
from dexavatar.rotations import euler_to_rotmat, euler_to_rotvec
from dexavatar.synthetic.common import CorpusResult, assign_signer_splits, minimum_jerk, signer_rng, write_manifest
from dexavatar.synthetic.handshapes import handshape_angles

__all__ = ["ACTIVITIES", "EVERYDAY_RANGE", "GenericCorpusConfig", "generate_generic_corpus", "sample_key_pose"]

ACTIVITIES = ("stand", "reach", "sit", "crouch", "general", "walk", "gesture")
LABELS = ACTIVITIES + ("transition",)

# Left-side / central joints, (min, max) per Euler axis in degrees, T-pose frame. body_pose index
# = joint - 1. Hip/knee: x < 0 flexes the hip (thigh forward), x > 0 flexes the knee; spine,
# neck, head: x > 0 bends forward; shoulder: y < 0 swings the left arm forward, z < 0 lowers it;
# elbow: y < 0 flexes the left elbow, x is forearm rotation.
EVERYDAY_RANGE: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "left_hip": ((-100, 20), (-30, 30), (-15, 40)),
    "spine1": ((-10, 35), (-20, 20), (-15, 15)),
    "left_knee": ((0, 130), (-5, 5), (-5, 5)),
    "spine2": ((-10, 25), (-20, 20), (-10, 10)),
    "left_ankle": ((-25, 30), (-15, 15), (-15, 15)),
    "spine3": ((-10, 20), (-15, 15), (-10, 10)),
    "left_foot": ((-15, 15), (-5, 5), (-5, 5)),
    "neck": ((-20, 30), (-30, 30), (-15, 15)),
    "left_collar": ((-10, 10), (-15, 10), (-15, 20)),
    "head": ((-25, 30), (-45, 45), (-20, 20)),
    "left_shoulder": ((-60, 60), (-100, 30), (-80, 70)),
    "left_elbow": ((-60, 60), (-140, 0), (-5, 5)),
    "left_wrist": ((-40, 40), (-20, 20), (-50, 50)),
}
_CENTRAL = ("spine1", "spine2", "spine3", "neck", "head")
_JOINT_NAMES = ("left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle", "right_ankle",
                "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head", "left_shoulder",
                "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
_IDX = {n: i for i, n in enumerate(_JOINT_NAMES)}  # body_pose index


def _ranges() -> np.ndarray:
    """(21, 3, 2) min/max for every body_pose joint (right = left mirrored: y, z negated)."""
    out = np.zeros((21, 3, 2))
    for name, i in _IDX.items():
        if name in _CENTRAL:
            out[i] = EVERYDAY_RANGE[name]
        elif name.startswith("left_"):
            out[i] = EVERYDAY_RANGE[name]
        else:
            lo_hi = np.array(EVERYDAY_RANGE["left_" + name[6:]], dtype=np.float64)
            out[i] = lo_hi
            out[i, 1:] = -lo_hi[1:, ::-1]
    return out


RANGES = _ranges()


def _mirror_set(pose, name, xyz):
    """Set a left joint and mirror it onto the right (y, z negated)."""
    x, y, z = xyz
    pose[_IDX["left_" + name]] = (x, y, z)
    pose[_IDX["right_" + name]] = (x, -y, -z)


def sample_key_pose(rng: np.random.Generator, activity: str) -> np.ndarray:
    """(21, 3) Euler degrees of one key pose of an activity (clipped to :data:`RANGES`)."""
    u = rng.uniform
    pose = np.zeros((21, 3))
    # a little of everything everywhere
    width = RANGES[..., 1] - RANGES[..., 0]
    pose += rng.normal(0.0, 0.04, (21, 3)) * width
    if activity == "general":
        lo, hi = RANGES[..., 0], RANGES[..., 1]
        mid = (lo + hi) / 2
        pose = mid + (rng.uniform(-0.5, 0.5, (21, 3)) * 0.85) * (hi - lo)
    else:
        reaching = {"left": False, "right": False}
        gesturing = {"left": False, "right": False}
        if activity == "reach":
            arms = str(rng.choice(["left", "right", "both"], p=[0.4, 0.4, 0.2]))
            reaching = {"left": arms in ("left", "both"), "right": arms in ("right", "both")}
        elif activity == "gesture":
            arms = str(rng.choice(["left", "right", "both"], p=[0.3, 0.3, 0.4]))
            gesturing = {"left": arms in ("left", "both"), "right": arms in ("right", "both")}
        for side, sg in (("left", 1.0), ("right", -1.0)):
            j = lambda n: _IDX[f"{side}_{n}"]  # noqa: E731
            if activity in ("stand", "reach", "walk", "gesture"):
                pose[j("hip")] += (u(-12, 6), u(-8, 8), sg * u(-3, 8))
                pose[j("knee")] += (u(0, 15), 0, 0)
            elif activity == "sit":
                pose[j("hip")] += (u(-100, -75), u(-10, 10), sg * u(0, 20))
                pose[j("knee")] += (u(75, 110), 0, 0)
            elif activity == "crouch":
                hip = u(-110, -40)
                pose[j("hip")] += (hip, u(-15, 15), sg * u(5, 35))
                pose[j("knee")] += (min(130.0, -hip * u(0.9, 1.3)), 0, 0)
                pose[j("ankle")] += (u(5, 25), 0, 0)
            # arms
            if gesturing[side]:  # hand in front of the torso: upper arm forward and lowered, elbow bent
                sh = (u(-35, 35), sg * u(-60, 0), sg * u(-75, -30))
                el = (u(-50, 50), sg * u(-135, -50), 0)
            elif reaching[side]:
                sh = (u(-40, 40), sg * u(-100, 20), sg * u(-30, 70))
                el = (u(-40, 40), sg * u(-60, 0), 0)
            elif activity == "sit":
                sh = (u(-30, 30), sg * u(-50, -10), sg * u(-75, -40))
                el = (u(-40, 40), sg * u(-90, -30), 0)
            else:
                sh = (u(-30, 30), sg * u(-30, 10), sg * u(-80, -55))
                el = (u(-30, 30), sg * u(-60, 0), 0)
            pose[j("shoulder")] += sh
            pose[j("elbow")] += el
            pose[j("wrist")] += (u(-20, 20), u(-10, 10), u(-25, 25))
        if activity == "reach":
            pose[_IDX["spine1"]] += (u(0, 20), u(-20, 20), u(-10, 10))
            pose[_IDX["spine2"]] += (u(0, 15), u(-10, 10), u(-8, 8))
        elif activity == "crouch":
            pose[_IDX["spine1"]] += (u(10, 35), 0, 0)
            pose[_IDX["spine2"]] += (u(5, 20), 0, 0)
        pose[_IDX["head"]] += (u(-15, 20), u(-30, 30), u(-8, 8))
    return np.clip(pose, RANGES[..., 0], RANGES[..., 1])


def _walk(rng, n: int, fps: float, start_phase: float):
    """(n, 21, 3) Euler degrees of a gait cycle, forward speed (m/s) and the end phase."""
    f = rng.uniform(0.8, 1.0)  # strides per second
    phi = start_phase + 2 * np.pi * f * np.arange(n) / fps
    pose = np.zeros((n, 21, 3))
    amp_hip, amp_knee, amp_arm = rng.uniform(15, 25), rng.uniform(45, 60), rng.uniform(10, 22)
    for side, sg, off in (("left", 1.0, 0.0), ("right", -1.0, np.pi)):
        p = phi + off
        pose[:, _IDX[f"{side}_hip"], 0] = -8 - amp_hip * np.sin(p)
        pose[:, _IDX[f"{side}_knee"], 0] = 5 + amp_knee * np.maximum(0.0, np.sin(p + 0.9)) ** 1.5
        pose[:, _IDX[f"{side}_ankle"], 0] = 10 * np.sin(p + 1.5)
        pose[:, _IDX[f"{side}_shoulder"], 1] = sg * amp_arm * np.sin(p)  # arm swings with the other leg
        pose[:, _IDX[f"{side}_shoulder"], 2] = sg * -rng.uniform(68, 76)
        pose[:, _IDX[f"{side}_elbow"], 1] = sg * -(15 + 10 * (0.5 + 0.5 * np.sin(p)))
    pose[:, _IDX["spine1"], 1] = 4 * np.sin(phi)
    pose[:, _IDX["spine2"], 0] = 3
    speed = 2.0 * f * rng.uniform(0.6, 0.75)  # two steps of 0.6-0.75 m per stride
    return np.clip(pose, RANGES[..., 0], RANGES[..., 1]), float(speed), float(phi[-1])


@dataclass(frozen=True)
class GenericCorpusConfig(ProfiledConfig):
    """Sizes of the generic corpus. Defaults: tiny (3 subjects x 2 sequences x 6 s, for tests).

    Profiles: :meth:`quick` (20 x 5 x 12 s = 36 k frames at 30 fps, 48 MB) and :meth:`full`
    (80 x 8 x 20 s = 384 k frames, 510 MB).
    """

    PROFILE_ENTRY = "generic_corpus"

    num_subjects: int = 3
    sequences_per_subject: int = 2
    seconds_per_sequence: float = 6.0
    num_dev_subjects: int = 1
    num_test_subjects: int = 1
    seed: int = 0
    fps: float = 30.0
    betas_std: float = 0.8
    activity_weights: tuple[float, ...] = (1.0, 1.5, 1.0, 1.0, 1.5, 1.0, 1.5)

    def __post_init__(self):
        if len(self.activity_weights) != len(ACTIVITIES):
            raise ValueError(f"activity_weights needs one weight per activity {ACTIVITIES}")


def _sequence(cfg: GenericCorpusConfig, rng):
    """Euler body pose (T, 21, 3), hand curl (T,), yaw (T,), forward distance (T,), labels (T,)."""
    fps = cfg.fps
    T = int(round(cfg.seconds_per_sequence * fps))
    w = np.asarray(cfg.activity_weights, dtype=np.float64)
    w = w / w.sum()
    poses, labels, curl, fwd = [], [], [], []
    dist, phase = 0.0, 0.0
    prev = sample_key_pose(rng, "stand")
    prev_curl = rng.uniform(0, 1)
    total = 0
    while total < T:
        act = ACTIVITIES[int(rng.choice(len(ACTIVITIES), p=w))]
        c = rng.uniform(0.0, 1.2)
        if act == "walk":
            n = int(rng.uniform(2.0, 5.0) * fps)
            seg, speed, phase = _walk(rng, n, fps, phase)
            start = seg[0]
        else:
            start = sample_key_pose(rng, act)
            n = int(rng.uniform(0.2, 1.0) * fps)
            seg, speed = np.repeat(start[None], n, 0), 0.0
        m = int(rng.uniform(0.5, 1.4) * fps)  # transition from the previous pose
        s = minimum_jerk(np.arange(1, m + 1) / (m + 1))
        poses.append(prev[None] * (1 - s)[:, None, None] + start[None] * s[:, None, None])
        curl.append(prev_curl * (1 - s) + c * s)
        labels += ["transition"] * m
        fwd.append(np.full(m, dist))
        poses.append(seg)
        curl.append(np.full(n, c))
        labels += [act] * n
        fwd.append(dist + speed * np.arange(n) / fps)
        dist += speed * n / fps
        prev, prev_curl = seg[-1], c
        total += m + n
    pose = np.concatenate(poses)[:T]
    return (pose, np.concatenate(curl)[:T], np.concatenate(fwd)[:T], np.array(labels[:T], dtype="<U10"))


def generate_generic_corpus(config: GenericCorpusConfig | None = None, folder: str | Path | None = None, *,
                            model, progress: bool = True) -> CorpusResult:
    """Generate the generic corpus (see the module doc); write it to ``folder`` when given.

    Files: ``folder/<split>/<subject>/<subject>_seqNN.npz`` + ``folder/manifest.json``.
    """
    cfg = config or GenericCorpusConfig()
    t0 = time.perf_counter()
    folder = Path(folder) if folder is not None else None
    splits = assign_signer_splits(cfg.num_subjects, cfg.num_dev_subjects, cfg.num_test_subjects, cfg.seed, "generic")
    fh = hand_frames(model)
    relaxed = handshape_angles("relaxed")
    sequences, files, entries = [], [], []
    bar = tqdm(total=cfg.num_subjects * cfg.sequences_per_subject, desc="generic corpus", disable=not progress)
    for i in range(cfg.num_subjects):
        sid = f"S{i:03d}"
        betas = signer_rng(cfg.seed, "generic", i).normal(0.0, cfg.betas_std, 10)
        for q in range(cfg.sequences_per_subject):
            rng = signer_rng(cfg.seed, "generic", i, q + 1)
            euler, curl, fwd, labels = _sequence(cfg, rng)
            T = len(euler)
            body_pose = euler_to_rotvec("XYZ", euler.reshape(-1, 3)).reshape(T, 21, 3)
            yaw = rng.uniform(-180, 180) + np.cumsum(rng.normal(0, 0.3, T))  # slow heading drift
            heading = euler_to_rotmat("y", yaw[:, None]) @ np.array([0.0, 0.0, 1.0])
            global_orient = euler_to_rotvec("y", yaw[:, None])
            transl = np.cumsum(np.concatenate([[0.0], np.diff(fwd)])[:, None] * heading, axis=0)
            noise = rng.normal(0, 2.0, (2, 15, 3)) * np.array([0.2, 0.5, 1.0])
            hands = {s: hand_angles_to_pose(torch.as_tensor(relaxed[None] * curl[:, None, None] + noise[k]), s, fh)
                     .double().numpy() for k, s in enumerate(("left", "right"))}
            rel = f"{splits[i]}/{sid}/{sid}_seq{q:02d}.npz"
            seq = MotionSequence(
                global_orient=global_orient.astype(np.float32), body_pose=body_pose.astype(np.float32),
                left_hand_pose=hands["left"], right_hand_pose=hands["right"],
                jaw_pose=np.zeros((T, 3), np.float32), transl=transl.astype(np.float32),
                betas=betas.astype(np.float32), fps=cfg.fps, gender="neutral", source=rel, layout="smplx",
                meta={"corpus": "generic", "signer": sid, "split": splits[i], "sequence": q},
                frame_data={"activity": labels},
            ).validate()
            files.append(save_amass_npz(seq, folder / rel) if folder is not None else None)
            sequences.append(seq)
            entries.append({"file": rel, "signer": sid, "split": splits[i], "frames": T, "clean_frames": T,
                            "labels": {k: int(np.sum(labels == k)) for k in LABELS}})
            bar.update(1)
    bar.close()
    extra = {"labels_in": "frame_data: activity", "note": "label counts are activities, not corruptions"}
    manifest = write_manifest(folder, "generic", cfg, entries, LABELS, extra) if folder is not None else {
        "corpus": "generic", "files": entries, "config": cfg}
    return CorpusResult("generic", cfg, sequences, files, manifest, folder, time.perf_counter() - t0)
