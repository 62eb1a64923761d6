"""Training-data cleaning of paper §3.2 applied to corpora: the body filter and the hand rectifier.

One call per notebook step:

>>> folder, seqs = prepare_corpus("body", corpus_path="", profile="quick", model=model)
>>> frames = stack_body_frames(seqs)                      # (N, 21, 3) poses + labels
>>> result = filter_body(frames.body_pose, body_frames(model), load_body_limits())
>>> metrics = body_filter_metrics(result, frames)
>>> out = write_filtered_corpus(seqs, result.keep, results_dir / "filtered")

``corpus_path`` empty = the embedded synthetic corpus (generated into the kit's cache on first
use); otherwise a folder of AMASS-style ``.npz`` files (with or without the kit's manifest), so
real data runs through the same steps. Metrics that need injected labels (precision, recall,
distance to the clean poses) are NaN for unlabelled real data.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from dexavatar import paths
from dexavatar.anatomy import (
    HandFrames,
    JointLimits,
    filter_precision_recall,
    fingertip_error_mm,
    rectify_hands,
    rotation_distance_deg,
)
from dexavatar.body_model import load_body_model
from dexavatar.body_model.skeleton import SIDES
from dexavatar.io.jsonio import dumps_json, read_json, to_jsonable, write_json
from dexavatar.io.motion import load_motion, save_amass_npz
from dexavatar.synthetic.corpora import (
    corpus_config,
    corpus_summary,
    generate_corpus,
    generator_fingerprint,
    load_corpus,
    read_manifest,
)

__all__ = [
    "prepare_corpus", "BodyFrameTable", "stack_body_frames", "body_filter_metrics",
    "per_kind_recall", "write_filtered_corpus", "HandCorpusRectification", "rectify_corpus",
    "hand_rectification_metrics", "write_rectified_corpus", "corpus_overview", "body_examples",
    "hand_examples", "hand_distance_samples", "data_label", "headline", "violation_groups",
]



# ------------------------------------------------------------------------------------------
# corpora
# ------------------------------------------------------------------------------------------
def prepare_corpus(kind: str, corpus_path: str = "", profile: str = "quick", model=None,
                   progress: bool = True, **overrides) -> tuple[Path, list]:
    """The corpus folder and its sequences.

    ``corpus_path`` empty: the embedded corpus ``kind`` of ``profile`` (generated into
    ``paths.corpus_dir`` if missing, made with another config, or made by other code or for
    another body model: ``generator.json`` there holds the
    :func:`~dexavatar.synthetic.common.generator_fingerprint` it was made with); otherwise the
    given folder: a kit corpus (with ``manifest.json``) or any folder of AMASS-style ``.npz`` files.
    """
    if corpus_path:
        folder = Path(corpus_path).expanduser()
        if not folder.is_dir():
            raise FileNotFoundError(f"corpus folder {folder} does not exist (corpus_path); expected a folder of "
                                    "AMASS-style .npz files, or leave corpus_path empty for the embedded corpus.")
        if (folder / "manifest.json").exists():
            return folder, load_corpus(folder)
        files = sorted(folder.rglob("*.npz"))
        if not files:
            raise FileNotFoundError(f"corpus folder {folder} holds no .npz files")
        return folder, [load_motion(f) for f in files]
    config = corpus_config(kind, profile, **overrides)
    tag = profile
    if overrides:  # a config other than the profile's own gets its own folder
        tag += "-" + hashlib.sha1(dumps_json(overrides, sort_keys=True).encode()).hexdigest()[:8]
    folder = paths.corpus_dir(kind, tag)
    model = load_body_model() if model is None else model
    want, fingerprint = to_jsonable(config), generator_fingerprint(model)
    try:
        current = read_manifest(folder).get("config")
        made_by = read_json(folder / _GENERATOR_FILE, what="corpus generator record").get("fingerprint")
    except (FileNotFoundError, ValueError):
        current = made_by = None
    if current != want or made_by != fingerprint:
        generate_corpus(kind, config, folder, model=model, progress=progress)
        write_json(folder / _GENERATOR_FILE, {"fingerprint": fingerprint, "note": "see generator_fingerprint"})
    return folder, load_corpus(folder)


#: beside a cached corpus's manifest: the generator fingerprint it was made with
_GENERATOR_FILE = "generator.json"


def headline(metrics: dict) -> dict:
    """The scalar entries of a metrics dict (for display)."""
    return {k: v for k, v in metrics.items() if not isinstance(v, (dict, list))}


def data_label(kind: str, corpus_path: str = "", profile: str = "quick") -> str:
    """How results are labelled: the embedded synthetic corpus or the user's folder."""
    if corpus_path:
        return f"real data: {corpus_path}"
    return f"embedded synthetic {kind} corpus (DexAvatar kit, profile {profile}); not the paper's data"


def corpus_overview(folder: Path, sequences):
    """Frames per split (and per label kind) of a corpus, as a DataFrame."""
    import pandas as pd


    if (Path(folder) / "manifest.json").exists():
        try:
            return corpus_summary(folder)
        except (KeyError, ValueError):
            pass
    return pd.DataFrame({"files": [len(sequences)], "frames": [sum(len(s) for s in sequences)]}, index=["total"])


@dataclass
class BodyFrameTable:
    """All frames of a corpus stacked: body_pose (N, 21, 3); per frame the sequence index,
    frame index, signer and split; the injected corruption label ('' = clean) and the clean
    pose when the corpus has them (else None)."""

    body_pose: np.ndarray
    sequence: np.ndarray
    frame: np.ndarray
    signer: np.ndarray
    split: np.ndarray
    corruption: np.ndarray | None
    clean_body_pose: np.ndarray | None

    def __len__(self) -> int:
        return len(self.body_pose)

    def to_params(self, index) -> dict:
        return {"body_pose": torch.as_tensor(self.body_pose[index], dtype=torch.float32)}


def stack_body_frames(sequences) -> BodyFrameTable:
    """Stack the frames of ``sequences`` (MotionSequence list) into a :class:`BodyFrameTable`."""
    if not sequences:
        raise ValueError("the corpus has no sequences")
    labelled = all("corruption" in s.frame_data for s in sequences)
    clean = all("clean_body_pose" in s.frame_data for s in sequences)
    cat = np.concatenate
    return BodyFrameTable(
        body_pose=cat([s.body_pose for s in sequences]).astype(np.float64),
        sequence=cat([np.full(len(s), i) for i, s in enumerate(sequences)]),
        frame=cat([np.arange(len(s)) for s in sequences]),
        signer=cat([np.full(len(s), str(s.meta.get("signer", ""))) for s in sequences]),
        split=cat([np.full(len(s), str(s.meta.get("split", ""))) for s in sequences]),
        corruption=cat([np.asarray(s.frame_data["corruption"]).astype(str) for s in sequences]) if labelled else None,
        clean_body_pose=cat([s.frame_data["clean_body_pose"] for s in sequences]).astype(np.float64) if clean else None,
    )


def per_kind_recall(keep: np.ndarray, corruption: np.ndarray) -> dict[str, dict]:
    """Per injected corruption kind: frames and the share the filter rejected."""
    out = {}
    for kind in sorted(set(corruption) - {""}):
        mask = corruption == kind
        out[kind] = {"frames": int(mask.sum()), "rejected_share": float(np.mean(~keep[mask]))}
    return out


def body_filter_metrics(result, frames: BodyFrameTable) -> dict:
    """Metrics of a body filter run: kept share, rejections per rule, and (with labels)
    precision / recall of rejection against the injected corruptions, per kind and split."""
    keep = result.keep
    metrics = {
        "frames": int(len(keep)),
        "kept": int(keep.sum()),
        "kept_share": float(keep.mean()),
        "rejections_per_rule": {k: int(v) for k, v in result.summary()["frames"].items()},
    }
    if frames.corruption is None:
        metrics["labelled"] = False
        return metrics
    corrupted = frames.corruption != ""
    metrics["labelled"] = True
    metrics |= {f"filter_{k}": v for k, v in filter_precision_recall(keep, corrupted).items()}
    metrics["recall_per_kind"] = per_kind_recall(keep, frames.corruption)
    metrics["per_split"] = {
        s: filter_precision_recall(keep[frames.split == s], corrupted[frames.split == s])
        for s in sorted(set(frames.split))
    }
    return metrics


def body_examples(result, frames: BodyFrameTable, n: int = 4, seed: int = 0) -> tuple[list[int], list[str]]:
    """Frames to show: up to ``n`` rejected ones (the most frequent rules first, one each) and
    ``n`` kept ones; returns frame indices and titles."""
    rng = np.random.default_rng(seed)
    picked, titles = [], []
    for rule in result.summary().index:
        if len(picked) >= n:
            break
        rows = np.flatnonzero(result.rules[rule].to_numpy() & ~np.isin(np.arange(len(frames)), picked))
        if len(rows):
            i = int(rng.choice(rows))
            picked.append(i)
            label = f" [{frames.corruption[i] or 'clean'}]" if frames.corruption is not None else ""
            titles.append(f"rejected: {rule}{label}")
    kept = np.flatnonzero(result.keep)
    for i in rng.choice(kept, size=min(n, len(kept)), replace=False) if len(kept) else []:
        picked.append(int(i))
        titles.append("kept")
    return picked, titles


def _write(sequences, folder: Path, kind: str, note: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for i, seq in enumerate(sequences):
        name = f"{i:04d}_{Path(str(seq.source)).stem}.npz"
        save_amass_npz(seq, folder / name, layout="smplx")
        entries.append({"file": name, "frames": len(seq), "signer": seq.meta.get("signer", ""),
                        "split": seq.meta.get("split", "")})
    manifest = {"corpus": kind, "files": entries, "frames": int(sum(e["frames"] for e in entries))} | note
    (folder / "manifest.json").write_text(dumps_json(manifest, indent=1))
    return folder


def write_filtered_corpus(sequences, keep: np.ndarray, folder: str | Path, source: str = "") -> Path:
    """Write the kept frames of every sequence (AMASS-style ``.npz`` + ``manifest.json``)."""
    keep = np.asarray(keep, dtype=bool)
    offsets = np.cumsum([0] + [len(s) for s in sequences])
    if offsets[-1] != len(keep):
        raise ValueError(f"keep has {len(keep)} entries for {offsets[-1]} frames")
    kept = [s.take(keep[a:b]) for s, a, b in zip(sequences, offsets[:-1], offsets[1:]) if keep[a:b].any()]
    return _write(kept, Path(folder), "body_filtered",
                  {"filtered_from": str(source), "kept_frames": int(keep.sum()), "input_frames": int(len(keep)),
                   "split_by": "signer", "label_kinds": []})


# ------------------------------------------------------------------------------------------
# hands
# ------------------------------------------------------------------------------------------
@dataclass
class HandCorpusRectification:
    """Per side, the stacked raw, rectified and (if labelled) clean poses (N, 15, 3), the
    rectifier's result, and the artefact codes (N, 15) (None without labels)."""

    raw: dict
    rectified: dict
    clean: dict
    results: dict
    artefacts: dict
    lengths: list


def rectify_corpus(sequences, frames: HandFrames, limits: JointLimits) -> HandCorpusRectification:
    """Rectify both hands of every frame of ``sequences``."""
    if not sequences:
        raise ValueError("the corpus has no sequences")
    raw, rect, clean, res, art = {}, {}, {}, {}, {}
    for side in SIDES:
        pose = np.concatenate([getattr(s, f"{side}_hand_pose") for s in sequences]).astype(np.float64)
        r = rectify_hands(torch.as_tensor(pose), side, frames, limits)
        raw[side], rect[side], res[side] = pose, r.pose.double().numpy(), r
        key = f"clean_{side}_hand_pose"
        clean[side] = np.concatenate([s.frame_data[key] for s in sequences]).astype(np.float64) \
            if all(key in s.frame_data for s in sequences) else None
        key = f"artefact_{side}"
        art[side] = np.concatenate([np.asarray(s.frame_data[key]) for s in sequences]) \
            if all(key in s.frame_data for s in sequences) else None
    return HandCorpusRectification(raw, rect, clean, res, art, [len(s) for s in sequences])


def hand_rectification_metrics(rect: HandCorpusRectification, model=None, tolerance: float = 1e-3) -> dict:
    """Violations before / after, corrections, and (with clean poses) the distance of the raw
    and of the rectified poses to the clean ones: joint rotation (deg) over all joints and over
    the corrupted joints, and fingertip position (mm, on ``model`` when given)."""
    m: dict = {"frames": int(len(rect.raw["left"])), "per_side": {}}
    for side in SIDES:
        r = rect.results[side]
        before = np.any(r.excess_before != 0, axis=-1)
        after = np.any(np.abs(r.excess_after) > tolerance, axis=-1)
        s = {
            "violating_joint_frames_before": float(before.mean()),
            "violating_joint_frames_after": float(after.mean()),
            "max_excess_after_deg": float(np.abs(r.excess_after).max()),
            "frames_with_violation_before": float(before.any(-1).mean()),
            "mean_correction_deg": float(r.correction_deg.mean()),
            "mean_correction_corrected_deg": float(r.correction_deg[before].mean()) if before.any() else 0.0,
        }
        if rect.clean[side] is not None:
            d_raw = rotation_distance_deg(rect.raw[side], rect.clean[side])
            d_rect = rotation_distance_deg(rect.rectified[side], rect.clean[side])
            s |= {"to_clean_raw_deg": float(d_raw.mean()), "to_clean_rectified_deg": float(d_rect.mean())}
            if rect.artefacts[side] is not None:
                bad = rect.artefacts[side] != 0
                s |= {"to_clean_raw_deg_on_artefacts": float(d_raw[bad].mean()) if bad.any() else 0.0,
                      "to_clean_rectified_deg_on_artefacts": float(d_rect[bad].mean()) if bad.any() else 0.0,
                      "artefact_joint_frames": float(bad.mean()),
                      "artefacts_flagged_share": float(before[bad].mean()) if bad.any() else float("nan"),
                      "clean_joints_flagged_share": float(before[~bad].mean()) if (~bad).any() else float("nan")}
            if model is not None:
                tip_raw = fingertip_error_mm(model, side, rect.raw[side], rect.clean[side])
                tip_rect = fingertip_error_mm(model, side, rect.rectified[side], rect.clean[side])
                s |= {"fingertip_to_clean_raw_mm": float(tip_raw.mean()),
                      "fingertip_to_clean_rectified_mm": float(tip_rect.mean())}
        m["per_side"][side] = s
    keys = m["per_side"]["left"].keys()
    m |= {k: float(np.mean([m["per_side"][sd][k] for sd in SIDES])) for k in keys}
    return m


def hand_examples(rect: HandCorpusRectification, side: str, n: int = 3, spacing: int = 60) -> list[int]:
    """The ``n`` frames of one hand with the largest total correction, at least ``spacing``
    frames apart (so the examples come from different moments)."""
    total = rect.results[side].correction_deg.sum(-1)
    picked: list[int] = []
    for i in np.argsort(-total, kind="stable"):
        if total[i] <= 0 or len(picked) == n:
            break
        if all(abs(int(i) - j) >= spacing for j in picked):
            picked.append(int(i))
    return picked


def violation_groups(rect: HandCorpusRectification, side: str) -> dict[str, np.ndarray]:
    """Frame masks (N,) of one hand: no joint out of bounds / some joint out of bounds."""
    violating = np.any(rect.results[side].excess_before != 0, axis=(1, 2))
    return {"inside": ~violating, "violating": violating}


def hand_distance_samples(rect: HandCorpusRectification, side: str) -> dict[str, np.ndarray]:
    """Per corrupted joint-frame, the rotation distance (deg) to the clean pose of the raw and
    of the rectified pose (empty without labels)."""
    if rect.clean[side] is None or rect.artefacts[side] is None:
        raise ValueError(f"the corpus has no clean {side} hand poses / artefact labels (real data): "
                         "the distance to the clean poses cannot be measured")
    bad = rect.artefacts[side] != 0
    return {"raw": rotation_distance_deg(rect.raw[side], rect.clean[side])[bad],
            "rectified": rotation_distance_deg(rect.rectified[side], rect.clean[side])[bad]}


def write_rectified_corpus(sequences, rect: HandCorpusRectification, folder: str | Path, source: str = "") -> Path:
    """Write the sequences with both hands replaced by their rectified poses."""
    import dataclasses

    offsets = np.cumsum([0] + rect.lengths)
    out = []
    for i, seq in enumerate(sequences):
        a, b = offsets[i], offsets[i + 1]
        out.append(dataclasses.replace(
            seq, left_hand_pose=rect.rectified["left"][a:b].astype(np.float32),
            right_hand_pose=rect.rectified["right"][a:b].astype(np.float32)))
    return _write(out, Path(folder), "hand_rectified", {"rectified_from": str(source), "split_by": "signer",
                                                        "label_kinds": []})
