"""Training data of the priors: pose tensors per split for each prior and data variant (paper §3.3).

=======  ========================================================================================
kind     TRAIN poses, per variant
=======  ========================================================================================
body     ``(N, 21, 3)`` body_pose of the body corpus' train signers (pseudo-ground truth).
         u: every frame, corrupted ones included (as real pseudo-ground truth would be);
         f / f+bio: the frames that pass the paper's body filter
         (:func:`~dexavatar.anatomy.filter_body` with ``body_frames(model)`` and
         ``load_body_limits()``), or the train split of ``filtered_path`` (notebook 01's output).
hand     ``(2N, 15, 3)`` both hands of the hand corpus' train signers, in the right-hand
         convention: the left hand mirrored (:func:`~dexavatar.anatomy.mirror_hand_pose`), then
         the right hands. u: raw mocap (artefacts included); f / f+bio: rectified
         (:func:`~dexavatar.anatomy.rectify_hands` with ``load_hand_limits()``, the function
         :func:`~dexavatar.priors.cleaning.rectify_corpus` applies), or ``filtered_path``
         (notebook 02's rectified corpus).
generic  ``(N, 21, 3)`` body_pose of the generic corpus (stands in for AMASS); variant "u" only.
=======  ========================================================================================

DEV and TEST are always evaluated on CLEAN poses when the corpus has them: body, the dev / test
signers' ``clean_body_pose`` (frame_data); hands, ``clean_left_hand_pose`` (mirrored) and
``clean_right_hand_pose``. Every variant is therefore scored against the same truth, and a
prior trained on corrupted data is not rewarded for reproducing the corruptions. Real data
without clean poses falls back to the split's own poses (raw for u, filtered / rectified for f);
``info["eval_poses"]`` says which.

Subsampling: every ``frame_step``-th frame of the stacked train frames (``max_train_frames``
picks the step ``ceil(N / max)`` when no step is given), and likewise ``eval_step`` /
``max_eval_frames`` for DEV and TEST. The filter / rectifier runs after subsampling (both work
per frame, so this equals subsampling their output), so the f train set is exactly the subset
of the u train set that passes the filter: the variants differ only in the cleaning.

All poses are canonical axis-angle (norm <= π) float32. Real data without split labels is split
by file: every 10th file (index 8 mod 10) DEV, (9 mod 10) TEST, the rest TRAIN.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np
import torch

from dexavatar.anatomy import (
    body_frames,
    filter_body,
    hand_frames,
    load_body_limits,
    load_hand_limits,
    mirror_hand_pose,
    rectify_hands,
)
from dexavatar.body_model import load_body_model
from dexavatar.priors.cleaning import data_label, prepare_corpus
from dexavatar.priors.losses import canonical_rotvec
from dexavatar.priors.models import KINDS, VARIANTS
from dexavatar.synthetic.common import SPLITS

__all__ = ["prior_dataset", "data_hash", "SPLITS", "subsample_step"]



def subsample_step(n: int, max_frames: int | None) -> int:
    """The step ``k`` so that every k-th of ``n`` frames is at most ``max_frames`` (1 when None)."""
    if not max_frames or n <= max_frames:
        return 1
    return int(math.ceil(n / max_frames))


def _splits(seqs) -> dict[str, list]:
    labelled = any(s.meta.get("split") in SPLITS for s in seqs)
    out: dict[str, list] = {s: [] for s in SPLITS}
    for i, seq in enumerate(seqs):
        if labelled:
            split = seq.meta.get("split")
            out[split if split in SPLITS else "train"].append(seq)
        else:
            out[{8: "dev", 9: "test"}.get(i % 10, "train")].append(seq)
    return out


def _stack(seqs, field: str, shape: tuple) -> np.ndarray:
    if not seqs:
        return np.zeros((0, *shape), np.float64)
    return np.concatenate([np.asarray(getattr(s, field)) for s in seqs]).astype(np.float64)


def _stack_fd(seqs, key: str, shape: tuple) -> np.ndarray | None:
    if not seqs:
        return np.zeros((0, *shape), np.float64)
    if not all(key in s.frame_data for s in seqs):
        return None
    return np.concatenate([np.asarray(s.frame_data[key]) for s in seqs]).astype(np.float64)


def _canon(x) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x), dtype=torch.float64)
    if len(t) == 0:
        return t.float()
    return canonical_rotvec(t).float().contiguous()


def _hands(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Both hands in the right-hand convention: mirrored left hands, then right hands."""
    return np.concatenate([mirror_hand_pose(torch.as_tensor(left)).numpy(), right])


def prior_dataset(kind: str, variant: str = "f", model=None, profile: str = "quick", corpus_path: str = "",
                  filtered_path: str = "", frame_step: int | None = None, max_train_frames: int | None = None,
                  eval_step: int | None = None, max_eval_frames: int | None = None,
                  body_limits: str = "released", hand_limits: str = "kit", progress: bool = False) -> dict:
    """The pose tensors of one prior's data variant: ``dict(train, dev, test, info)``.

    ``kind``: body / hand / generic; ``variant``: u / f / f+bio (f+bio uses f's data);
    ``model``: the body model (its rest geometry defines the anatomical frames);
    ``profile`` / ``corpus_path``: the corpus (:func:`~dexavatar.priors.cleaning.prepare_corpus`:
    the embedded synthetic corpus of that profile when ``corpus_path`` is empty);
    ``filtered_path``: for f, an already filtered / rectified corpus folder (train split used);
    subsampling knobs as in the module doc (``prior_data`` of :data:`dexavatar.config.PROFILES` has each profile's values);
    ``body_limits`` / ``hand_limits``: the limit tables of the filter / rectifier.
    ``train``, ``dev``, ``test``: float32 ``(N, J, 3)`` tensors; ``info``: what was done.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    if kind == "generic" and variant != "u":
        raise ValueError(f"the generic corpus has no filtered variant; variant must be 'u', got {variant!r}")
    if model is None:
        model = load_body_model()
    filtered = variant != "u"
    folder, seqs = prepare_corpus(kind, corpus_path, profile, model, progress=progress)
    splits = _splits(seqs)
    info: dict = {"kind": kind, "variant": variant, "corpus": str(folder),
                  "label": data_label(kind, corpus_path, profile), "profile": profile,
                  "sequences": {s: len(v) for s, v in splits.items()}}

    hand = kind == "hand"
    shape = (15, 3) if hand else (21, 3)

    def poses_of(v, clean_key: bool = False):
        """Stacked poses of sequences v: (N, 21, 3) body, or (left, right) hands; None if absent."""
        if hand:
            if clean_key:
                cl, cr = _stack_fd(v, "clean_left_hand_pose", shape), _stack_fd(v, "clean_right_hand_pose", shape)
                return None if cl is None or cr is None else (cl, cr)
            return _stack(v, "left_hand_pose", shape), _stack(v, "right_hand_pose", shape)
        return _stack_fd(v, "clean_body_pose", shape) if clean_key else _stack(v, "body_pose", shape)

    def take(x, step):
        return (x[0][::step], x[1][::step]) if hand else x[::step]

    def count(x) -> int:
        return 2 * len(x[0]) if hand else len(x)

    def merged(x) -> np.ndarray:
        return _hands(*x) if hand else x

    def clean_up(x):
        """The f variant of poses x: filtered (body) or rectified (each hand in its own frame,
        as rectify_corpus does), and the share kept (body) / changed (hands)."""
        if count(x) == 0:
            return x, float("nan")
        if not hand:
            keep = filter_body(torch.as_tensor(x), body_frames(model), load_body_limits(body_limits)).keep
            return x[keep], float(keep.mean())
        frames, limits = hand_frames(model), load_hand_limits(hand_limits)
        res = [rectify_hands(torch.as_tensor(p), side, frames, limits) for p, side in zip(x, ("left", "right"))]
        changed = np.concatenate([(r.correction_deg > 0).any(-1) for r in res])
        return (res[0].pose.double().numpy(), res[1].pose.double().numpy()), float(changed.mean())

    raw = {s: poses_of(v) for s, v in splits.items()}
    clean = {s: poses_of(v, clean_key=True) for s, v in splits.items()}
    if hand:
        info["hand_convention"] = "right hand (left hands mirrored with mirror_hand_pose, listed first)"

    n_raw = count(raw["train"])
    step = int(frame_step) if frame_step else subsample_step(n_raw, max_train_frames)
    train = take(raw["train"], step)
    info |= {"train_frames_raw": int(n_raw), "frame_step": step, "train_frames_subsampled": int(count(train))}

    if filtered and filtered_path:
        _, fseqs = prepare_corpus(kind, filtered_path, profile, model, progress=progress)
        ftrain = poses_of(_splits(fseqs)["train"])
        train = take(ftrain, step)
        info |= {"cleaning": f"read from {filtered_path}", "kept_share": float(count(ftrain) / max(n_raw, 1))}
    elif filtered:
        train, share = clean_up(train)
        if hand:
            info |= {"cleaning": f"hand rectifier ({hand_limits} limits)", "rectified_share": share}
        else:
            info |= {"cleaning": f"body filter ({body_limits} limits)", "kept_share": share}
    else:
        info["cleaning"] = "none"
    train = merged(train)

    out: dict = {"train": _canon(train)}
    eval_source = []
    for s in ("dev", "test"):
        e_step = int(eval_step) if eval_step else subsample_step(count(raw[s]), max_eval_frames)
        if clean[s] is not None:
            poses, src = take(clean[s], e_step), "clean"
        elif filtered:
            poses, _ = clean_up(take(raw[s], e_step))
            src = "filtered" if kind == "body" else "rectified"
        else:
            poses, src = take(raw[s], e_step), "raw"
        out[s] = _canon(merged(poses))
        eval_source.append(src)
        info[f"{s}_step"] = e_step
    info["eval_poses"] = eval_source[0] if len(set(eval_source)) == 1 else "/".join(eval_source)
    info |= {f"{s}_frames": int(len(out[s])) for s in SPLITS}
    out["info"] = info
    return out


def data_hash(tensors) -> str:
    """sha256 (hex) of the arrays of a :func:`prior_dataset` dict (keys train / dev / test, in that
    order; non-tensor entries such as ``info`` are ignored) or of one tensor / array."""
    h = hashlib.sha256()
    if isinstance(tensors, dict):
        items = [(k, tensors[k]) for k in SPLITS if k in tensors]
        items += [(k, v) for k, v in sorted(tensors.items()) if k not in SPLITS and isinstance(v, (torch.Tensor, np.ndarray))]
    else:
        items = [("array", tensors)]
    for key, value in items:
        a = value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else np.asarray(value)
        a = np.ascontiguousarray(a)
        h.update(f"{key}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()
