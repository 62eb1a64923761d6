"""Synthetic fingerspelling corpus (docs/conventions.md, synthetic world): stands in for the hand mocap set (8 signers x 93 words).

Handshapes are per-joint (twist, splay, bend) profiles in degrees, in the anatomical convention
of :mod:`dexavatar.anatomy` (bend > 0 = flexion towards the palm, splay > 0 = towards the little
finger, twist about the bone; the same numbers mean the same motion on either hand) and are
converted with :func:`dexavatar.anatomy.hand_angles_to_pose`. :data:`HANDSHAPES` holds a
one-handed ASL-like A-Z (plus ``5``, ``point``, ``relaxed``); :data:`TWO_HANDED_LETTERS` a dozen
two-handed (Auslan / BANZSL-like) letters as (dominant, non-dominant) handshape pairs with a
contact offset. Thumb profiles were fitted once (offline, least squares on the open model's hand
skeleton) so that the thumb tip lands where the letter wants it (alongside the index for A,
across the palm for B, on the index tip for O and F, ...) within about 1-2.5 cm; the values are
written in the table, not recomputed. These are approximations of the real alphabets: letters
whose identity lies in a movement (J, Z) or an orientation (G/Q, K/P, H/U) share or nearly share a
handshape, and P / Q / G / H get a wrist orientation instead.

Words: :data:`WORDS`, a fixed list of 93 English words (written by hand, covering all 26 letters
and some double letters); every fourth word (index 3, 7, ...) is spelled with the two-handed
alphabet where it has the letter (else the one-handed one), the rest one-handed. Each word is
spelled letter by letter: a relaxed hand, then each letter held 0.2-0.35 s, transitions of
0.12-0.22 s by minimum-jerk interpolation in angle space (double letters release a little
between), relaxed at the end; at 60 fps (mocap-like). Per signer: an offset of every profile
(twist +-2, splay +-5, bend +-7 deg) and a scale of the bends (0.93-1.07), a speed factor and a
small per-occurrence variation; clean angles stay inside the kit's hand bounds
(``params/limits/hand_kit.yaml``). The body holds the hand(s) in fingerspelling space by the body
corpus's IK.

Artefacts (mocap / retargeting failures) are injected into a copy, per hand, as events with a
rate per second, on (frame, joint) cells that never overlap:

=================  ====  ================================================================
kind               code  change
=================  ====  ================================================================
``jitter``         1     Gaussian noise (sigma 2-5 deg) on all angles of all 15 joints, per frame
``drift``          2     a slow random walk on the bend and splay of one finger's 3 joints
``hyperextension`` 3     bend of one MCP / PIP / DIP (or thumb) joint pulled to -32..-60 deg
``over_splay``     4     splay of one MCP (or thumb CMC) pushed 15-35 deg past its bound
``twist``          5     20-45 deg of twist about one joint's bone
=================  ====  ================================================================

Per file ``frame_data``: ``artefact_left`` / ``artefact_right`` (T, 15) int8 codes (0 clean),
``clean_left_hand_pose`` / ``clean_right_hand_pose`` (T, 15, 3) axis-angle,
``angles_left`` / ``angles_right`` and ``clean_angles_left`` / ``clean_angles_right`` (T, 15, 3)
degrees, ``letter`` (T,) str (the letter held or moved to: ``'A'`` one-handed, ``'2A'``
two-handed, '' while relaxed), ``letter_index`` (T,) int16 (position in the word, -1 while
relaxed). ``meta``: ``word``, ``alphabet``, ``letters``, ``dominant``. Where a code is 0
the corrupted angles and poses equal the clean ones exactly; where it is not, they differ.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from dexavatar.anatomy import body_frames, hand_angles_to_pose, hand_frames, load_hand_limits
from dexavatar.config import ProfiledConfig
from dexavatar.io.motion import MotionSequence, save_amass_npz
from dexavatar.synthetic.common import (
    CorpusResult,
    assign_signer_splits,
    keyframe_trajectory,
    segment_frames,
    signer_rng,
    write_manifest,
)
from dexavatar.synthetic.handshapes import LETTER_WRIST, SPELL_WRIST, TWO_HANDED_LETTERS, handshape_angles
from dexavatar.synthetic.signing_space import (
    OPEN_ARM_LENGTH,
    SIDE_SIGN,
    arm_length,
    arm_poses,
    local_to_body_pose,
    rest_joints,
    signer_location,
)

__all__ = [
    "WORDS", "TWO_HANDED_WORDS", "ARTEFACT_KINDS", "ARTEFACT_CODES",
    "HandCorpusConfig", "generate_hand_corpus", "word_letters", "inject_artefacts",
]

WORDS: tuple[str, ...] = (
    "CAT", "DOG", "SUN", "MOON", "STAR", "TREE", "FISH", "BIRD", "BOOK", "HOME",
    "WATER", "BREAD", "APPLE", "MILK", "COFFEE", "HELLO", "THANKS", "PLEASE", "FRIEND", "FAMILY",
    "MOTHER", "FATHER", "SISTER", "BROTHER", "SCHOOL", "TEACHER", "LEARN", "SIGN", "HAND", "FINGER",
    "LETTER", "WORD", "NAME", "CITY", "TRAIN", "BUS", "CAR", "ROAD", "RIVER", "OCEAN",
    "MOUNTAIN", "FOREST", "GARDEN", "FLOWER", "GREEN", "YELLOW", "PURPLE", "ORANGE", "BLACK", "WHITE",
    "QUIET", "QUICK", "QUIZ", "QUEEN", "JAZZ", "JUMP", "JUICE", "JOKE", "ZERO", "ZOO",
    "ZEBRA", "PIZZA", "BOX", "FOX", "SIX", "TAXI", "EXIT", "KING", "KITE", "KNIFE",
    "LEMON", "VOICE", "VISIT", "WAVE", "WINTER", "SUMMER", "SPRING", "AUTUMN", "MONDAY", "FRIDAY",
    "MUSIC", "DANCE", "PAPER", "PENCIL", "TABLE", "CHAIR", "WINDOW", "DOOR", "HAPPY", "SORRY",
    "YES", "HELP", "BALL",
)
TWO_HANDED_WORDS = frozenset(w for i, w in enumerate(WORDS) if i % 4 == 3)

ARTEFACT_KINDS = ("jitter", "drift", "hyperextension", "over_splay", "twist")
ARTEFACT_CODES = {"": 0, **{k: i + 1 for i, k in enumerate(ARTEFACT_KINDS)}}
_FINGER_JOINTS = {"index": (0, 1, 2), "middle": (3, 4, 5), "pinky": (6, 7, 8), "ring": (9, 10, 11), "thumb": (12, 13, 14)}


def word_letters(word: str, two_handed: bool) -> list[str]:
    """The letter keys of a word: ``'A'`` (one-handed) or ``'2A'`` (two-handed, when it exists)."""
    return [f"2{c}" if two_handed and c in TWO_HANDED_LETTERS else c for c in word.upper()]


# ------------------------------------------------------------------------------------------
# config
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HandCorpusConfig(ProfiledConfig):
    """Sizes and knobs of the hand corpus. Defaults: tiny (8 signers x 3 words, for tests).

    Profiles: :meth:`quick` (8 signers x 40 words: 320 files, ~49 k frames at 60 fps,
    120 MB) and :meth:`full` (8 signers x 93 words, the size of the mocap set: 744 files,
    ~117 k frames, 285 MB). Fewer words than 93 are an evenly spaced subset of :data:`WORDS`.
    """

    PROFILE_ENTRY = "hand_corpus"

    num_signers: int = 8
    num_words: int = 3
    num_dev_signers: int = 1
    num_test_signers: int = 1
    seed: int = 0
    fps: float = 60.0
    hold_range: tuple[float, float] = (0.2, 0.35)
    transition_range: tuple[float, float] = (0.12, 0.22)
    speed_range: tuple[float, float] = (0.85, 1.2)
    signer_offset: tuple[float, float, float] = (2.0, 5.0, 7.0)  # +- twist, splay, bend degrees
    signer_bend_scale: float = 0.07
    left_handed_share: float = 0.10
    betas_std: float = 0.8
    # artefact events per second per hand
    artefact_rates: tuple[float, ...] = (0.25, 0.1, 0.2, 0.15, 0.15)
    jitter_sigma: tuple[float, float] = (2.0, 5.0)

    def __post_init__(self):
        if not 1 <= self.num_words <= len(WORDS):
            raise ValueError(f"num_words must be in [1, {len(WORDS)}], got {self.num_words}")
        if len(self.artefact_rates) != len(ARTEFACT_KINDS):
            raise ValueError(f"artefact_rates needs one rate per kind {ARTEFACT_KINDS}")


def _kit_bounds():
    lim = load_hand_limits("kit")
    return np.asarray(lim.lo, dtype=np.float64), np.asarray(lim.hi, dtype=np.float64)


def _word_choice(cfg: HandCorpusConfig) -> list[str]:
    """The words used: all 93 for the full profile, else an evenly spaced deterministic subset."""
    if cfg.num_words == len(WORDS):
        return list(WORDS)
    idx = np.unique(np.linspace(0, len(WORDS) - 1, cfg.num_words).round().astype(int))
    return [WORDS[i] for i in idx]


# ------------------------------------------------------------------------------------------
# artefacts
# ------------------------------------------------------------------------------------------
def _window(n: int, ramp: int) -> np.ndarray:
    """(n,) weights in (0, 1]: linear ramps of ``ramp`` frames at both ends, never zero inside."""
    k = np.arange(n)
    return np.minimum(1.0, np.minimum((k + 1) / (ramp + 1), (n - k) / (ramp + 1)))


def inject_artefacts(clean: np.ndarray, rng: np.random.Generator, fps: float, rates, bounds,
                     jitter_sigma=(2.0, 5.0)) -> tuple[np.ndarray, np.ndarray]:
    """Corrupt a copy of one hand's angles ``clean (T, 15, 3)`` (degrees); returns (angles, codes (T, 15)).

    Events per kind ~ Poisson(rate x duration); cells (frame, joint) never carry two artefacts.
    Every labelled cell differs from the clean one by at least 0.5 degree on some axis.
    """
    lo, hi = bounds
    T = clean.shape[0]
    out = clean.copy()
    codes = np.zeros((T, 15), dtype=np.int8)
    dur = T / fps

    def place(n_frames: int, joints) -> int | None:
        n_frames = min(n_frames, T)
        for _ in range(12):
            start = int(rng.integers(0, T - n_frames + 1))
            if not codes[start:start + n_frames][:, joints].any():
                return start
        return None

    for kind, rate in zip(ARTEFACT_KINDS, rates):
        code = ARTEFACT_CODES[kind]
        for _ in range(int(rng.poisson(rate * dur))):
            if kind == "jitter":
                n = int(rng.integers(2, 11))
                joints = list(range(15))
            elif kind == "drift":
                n = int(rng.uniform(0.4, 1.2) * fps)
                joints = list(_FINGER_JOINTS[str(rng.choice(list(_FINGER_JOINTS)))])
            else:
                n = int(rng.uniform(0.1, 0.5) * fps)
                if kind == "hyperextension":
                    joints = [int(rng.choice([j for j in range(15) if j != 12]))]
                elif kind == "over_splay":
                    joints = [int(rng.choice([0, 3, 6, 9, 12]))]
                else:
                    joints = [int(rng.integers(0, 15))]
            n = max(1, min(n, T))
            start = place(n, joints)
            if start is None:
                continue
            fr = np.arange(start, start + n)
            w = _window(n, 2 if n > 6 else 0)[:, None]
            block = out[np.ix_(fr, joints)]  # (n, J, 3)
            if kind == "jitter":
                sigma = rng.uniform(*jitter_sigma)
                block = block + rng.normal(0.0, sigma, block.shape)
            elif kind == "drift":
                steps = rng.normal(0.0, 1.5, (n, len(joints), 2))
                walk = np.cumsum(steps, axis=0) + rng.choice([-1.0, 1.0], (1, len(joints), 2)) * 2.0
                block[..., 1:] = block[..., 1:] + w[..., None] * walk
            elif kind == "hyperextension":
                j = joints[0]
                target = min(-rng.uniform(32.0, 60.0), lo[j, 2] - 10.0)
                block[..., 2] = block[..., 2] * (1 - w) + target * w
            elif kind == "over_splay":
                j = joints[0]
                target = hi[j, 1] + rng.uniform(15.0, 35.0) if rng.random() < 0.5 else lo[j, 1] - rng.uniform(15.0, 35.0)
                block[..., 1] = block[..., 1] * (1 - w) + target * w
            else:  # twist
                block[..., 0] = block[..., 0] + w * rng.choice([-1.0, 1.0]) * rng.uniform(20.0, 45.0)
            # guarantee a visible change on every labelled cell
            delta = block - clean[np.ix_(fr, joints)]
            small = np.abs(delta).max(-1) < 0.5
            if small.any():
                block[..., 2] = np.where(small, clean[np.ix_(fr, joints)][..., 2] + 0.5 * np.sign(delta[..., 2] + 1e-9), block[..., 2])
            out[np.ix_(fr, joints)] = block
            codes[np.ix_(fr, joints)] = code
    return out, codes


# ------------------------------------------------------------------------------------------
# spelling
# ------------------------------------------------------------------------------------------
def _spell(cfg: HandCorpusConfig, rng, word: str, two: bool, signer: dict, bounds):
    """Clean angles (T, 15, 3) for both hands, letter labels and per-frame body keys."""
    lo, hi = bounds
    fps, speed = cfg.fps, signer["speed"]
    dominant = signer["dominant"]
    other = "left" if dominant == "right" else "right"
    letters = word_letters(word, two)

    def n_frames(rng_range):
        return max(1, int(round(rng.uniform(*rng_range) / speed * fps)))

    def personal(angles):
        a = angles.copy()
        a[:, 2] *= signer["bend_scale"]
        a = a + signer["offset"]
        a = a + rng.uniform(-2.0, 2.0, a.shape) * np.array([0.3, 0.7, 1.0])
        return np.clip(a, lo + 0.5, hi - 0.5)

    relaxed = handshape_angles("relaxed")
    keys = [(personal(relaxed), personal(relaxed), "", -1, "one")]
    holds, moves = [n_frames((0.2, 0.3))], []
    prev = None
    for i, key in enumerate(letters):
        if key.startswith("2"):
            dom_s, nd_s, _, _ = TWO_HANDED_LETTERS[key[1:]]
            mode = "two"
        else:
            dom_s, nd_s, mode = key, "relaxed", "one"
        dom, nd = personal(handshape_angles(dom_s)), personal(handshape_angles(nd_s))
        if key == prev:  # double letter: a short release between the two
            rel = np.clip(dom * np.array([1.0, 1.0, 0.85]), lo + 0.5, hi - 0.5)
            moves.append(n_frames((0.05, 0.08)))
            keys.append((rel, nd, key, i, mode))
            holds.append(1)
        moves.append(n_frames(cfg.transition_range))
        keys.append((dom, nd, key, i, mode))
        holds.append(n_frames(cfg.hold_range))
        prev = key
    moves.append(n_frames((0.15, 0.25)))
    keys.append((personal(relaxed), personal(relaxed), "", -1, "one"))
    holds.append(n_frames((0.2, 0.3)))

    dom_traj = keyframe_trajectory(np.stack([k[0] for k in keys]), holds, moves)
    nd_traj = keyframe_trajectory(np.stack([k[1] for k in keys]), holds, moves)
    T = len(dom_traj)
    # clean micro-motion: a slow, small (< 1 deg) wobble of every angle
    t = np.arange(T)[:, None, None] / fps
    freq = rng.uniform(0.3, 1.2, (2, 15, 3))
    phase = rng.uniform(0, 2 * np.pi, (2, 15, 3))
    dom_traj = np.clip(dom_traj + 0.6 * np.sin(2 * np.pi * freq[0] * t + phase[0]), lo + 0.1, hi - 0.1)
    nd_traj = np.clip(nd_traj + 0.6 * np.sin(2 * np.pi * freq[1] * t + phase[1]), lo + 0.1, hi - 0.1)
    seg = segment_frames(holds, moves)
    # label a frame with the letter it holds or moves towards
    hold_mask = np.concatenate([np.r_[np.ones(holds[k], bool), np.zeros(moves[k] if k < len(moves) else 0, bool)]
                                for k in range(len(holds))])
    key_of = np.where(hold_mask, seg, np.minimum(seg + 1, len(keys) - 1))
    letter = np.array([keys[k][2] for k in key_of], dtype="<U8")
    letter_index = np.array([keys[k][3] for k in key_of], dtype=np.int16)
    modes = [k[4] for k in keys]
    angles = {dominant: dom_traj, other: nd_traj}
    return angles, letter, letter_index, (keys, holds, moves, modes), T


def _body_for_word(cfg, rng, J0, signer, schedule, T, frames_body):
    """Static-ish body: the dominant hand in fingerspelling space (both hands together for
    two-handed letters), by the body corpus's IK; returns body_pose (T, 21, 3)."""

    keys, holds, moves, modes = schedule
    dominant = signer["dominant"]
    other = "left" if dominant == "right" else "right"
    s_d = SIDE_SIGN[dominant]
    k = arm_length(J0, dominant) / OPEN_ARM_LENGTH
    spell = signer_location(J0, "fingerspell", dominant)
    base = signer_location(J0, "neutral_11", other, (-0.02, 0.0, -0.02))
    rest = signer_location(J0, "rest", other)
    tg = {dominant: [], other: []}
    wr = {dominant: [], other: []}
    pron = {dominant: [], other: []}
    for key, mode in zip(keys, modes):
        letter = key[2]
        if mode == "two":
            off = np.array(TWO_HANDED_LETTERS[letter[1:]][2])
            tg[dominant].append(base + k * np.array([s_d * off[0], off[1], off[2]]) + rng.uniform(-0.005, 0.005, 3))
            tg[other].append(base + rng.uniform(-0.005, 0.005, 3))
            wr[dominant].append(np.array([0.0, 0.0, 10.0]))
            wr[other].append(np.array([0.0, 0.0, -10.0]))
            pron[dominant].append(30.0)  # pointing hand palm down
            pron[other].append(-100.0)  # base hand palm up, towards the other hand
        else:
            w_off, p_off = LETTER_WRIST.get(letter, ((0, 0, 0), 0.0))
            tg[dominant].append(spell + rng.uniform(-0.01, 0.01, 3))
            tg[other].append(rest + rng.uniform(-0.005, 0.005, 3))
            wr[dominant].append(np.asarray(SPELL_WRIST) + np.asarray(w_off, dtype=np.float64) + rng.uniform(-3, 3, 3))
            wr[other].append(np.zeros(3))
            pron[dominant].append(signer["pronation"] + p_off)
            pron[other].append(0.0)
    traj = {f: {s: keyframe_trajectory(np.stack([np.asarray(x, dtype=np.float64) for x in d[s]]), holds, moves)
                for s in (dominant, other)} for f, d in (("target", tg), ("wrist", wr), ("pron", pron))}
    sway = np.zeros((T, 5, 3))
    Fw = {"left": frames_body.rotations[4].double().numpy(), "right": frames_body.rotations[5].double().numpy()}
    arms = arm_poses(J0, sway, traj["target"], {s: np.zeros(T) for s in (dominant, other)}, traj["pron"],
                     traj["wrist"], Fw, dominant)
    return local_to_body_pose(arms.local)


# ------------------------------------------------------------------------------------------
# the generator
# ------------------------------------------------------------------------------------------
def generate_hand_corpus(config: HandCorpusConfig | None = None, folder: str | Path | None = None, *,
                         model, progress: bool = True) -> CorpusResult:
    """Generate the fingerspelling corpus (see the module doc); write it to ``folder`` when given.

    Files: ``folder/<split>/<signer>/<signer>_<WORD>.npz`` + ``folder/manifest.json``.
    """
    cfg = config or HandCorpusConfig()
    t0 = time.perf_counter()
    folder = Path(folder) if folder is not None else None
    splits = assign_signer_splits(cfg.num_signers, cfg.num_dev_signers, cfg.num_test_signers, cfg.seed, "hand")
    fb, fh = body_frames(model), hand_frames(model)
    bounds = _kit_bounds()
    words = _word_choice(cfg)
    signers = []
    for i in range(cfg.num_signers):
        rng = signer_rng(cfg.seed, "hand", i)
        signers.append({
            "index": i, "id": f"S{i:03d}", "split": splits[i],
            "betas": rng.normal(0.0, cfg.betas_std, 10),
            "dominant": "left" if rng.random() < cfg.left_handed_share else "right",
            "speed": float(rng.uniform(*cfg.speed_range)),
            "offset": rng.uniform(-1, 1, (15, 3)) * np.asarray(cfg.signer_offset),
            "bend_scale": 1.0 + rng.uniform(-cfg.signer_bend_scale, cfg.signer_bend_scale, 15),
            "pronation": float(rng.uniform(75.0, 88.0)),
        })
    J0s = rest_joints(model, np.stack([s["betas"] for s in signers]))
    sequences, files, entries = [], [], []
    bar = tqdm(total=len(signers) * len(words), desc="hand corpus", disable=not progress)
    for sg, J0 in zip(signers, J0s):
        for word in words:
            rng = signer_rng(cfg.seed, "hand", sg["index"], WORDS.index(word) + 1)
            two = word in TWO_HANDED_WORDS
            angles, letter, letter_index, schedule, T = _spell(cfg, rng, word, two, sg, bounds)
            body_pose = _body_for_word(cfg, rng, J0, sg, schedule, T, fb)
            fd = {"letter": letter, "letter_index": letter_index}
            poses = {}
            for side in ("left", "right"):
                clean = angles[side]
                bad, codes = inject_artefacts(clean, rng, cfg.fps, cfg.artefact_rates, bounds, cfg.jitter_sigma)
                both = hand_angles_to_pose(torch.as_tensor(np.concatenate([clean, bad])), side, fh).double().numpy()
                clean_pose = both[:T].astype(np.float32)
                bad_pose = np.where((codes == 0)[..., None], clean_pose, both[T:].astype(np.float32))
                bad32 = np.where((codes == 0)[..., None], clean.astype(np.float32), bad.astype(np.float32))
                fd[f"artefact_{side}"] = codes
                fd[f"clean_{side}_hand_pose"] = clean_pose
                fd[f"angles_{side}"] = bad32
                fd[f"clean_angles_{side}"] = clean.astype(np.float32)
                poses[side] = bad_pose
            rel = f"{sg['split']}/{sg['id']}/{sg['id']}_{word}.npz"
            seq = MotionSequence(
                global_orient=np.zeros((T, 3), np.float32), body_pose=body_pose.astype(np.float32),
                left_hand_pose=poses["left"], right_hand_pose=poses["right"],
                jaw_pose=np.zeros((T, 3), np.float32), transl=np.zeros((T, 3), np.float32),
                betas=sg["betas"].astype(np.float32), fps=cfg.fps, gender="neutral", source=rel, layout="smplx",
                meta={"corpus": "hand", "signer": sg["id"], "split": sg["split"], "word": word,
                      "alphabet": "two-handed" if two else "one-handed", "letters": word_letters(word, two),
                      "dominant": sg["dominant"], "speed": round(sg["speed"], 6),
                      "artefact_codes": ARTEFACT_CODES},
                frame_data=fd,
            ).validate()
            files.append(save_amass_npz(seq, folder / rel) if folder is not None else None)
            sequences.append(seq)
            any_code = np.concatenate([fd["artefact_left"], fd["artefact_right"]], axis=1)
            counts = {k: int(np.any(any_code == ARTEFACT_CODES[k], axis=1).sum()) for k in ARTEFACT_KINDS}
            joint_counts = {k: int(np.sum(any_code == ARTEFACT_CODES[k])) for k in ARTEFACT_KINDS}
            entries.append({"file": rel, "signer": sg["id"], "split": sg["split"], "frames": T,
                            "clean_frames": int(np.sum(~np.any(any_code != 0, axis=1))), "labels": counts,
                            "joint_labels": joint_counts, "word": word,
                            "alphabet": "two-handed" if two else "one-handed", "dominant": sg["dominant"]})
            bar.update(1)
    bar.close()
    extra = {"words": words, "two_handed_words": sorted(w for w in words if w in TWO_HANDED_WORDS),
             "artefact_codes": ARTEFACT_CODES,
             "signers": [{"id": s["id"], "split": s["split"], "dominant": s["dominant"],
                          "speed": round(s["speed"], 6)} for s in signers],
             "labels_in": "frame_data: artefact_left/right (T,15) int8 codes, clean_left/right_hand_pose, "
                          "angles_left/right, clean_angles_left/right (degrees), letter, letter_index",
             "note": "labels per frame count a frame once per kind present on either hand; "
                     "joint_labels count (frame, joint, hand) cells"}
    manifest = write_manifest(folder, "hand", cfg, entries, ARTEFACT_KINDS, extra) if folder is not None else {
        "corpus": "hand", "files": entries, "config": cfg}
    return CorpusResult("hand", cfg, sequences, files, manifest, folder, time.perf_counter() - t0)
