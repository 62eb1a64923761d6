"""What the synthetic corpora share (docs/conventions.md, synthetic world): minimum-jerk paths,
signer streams and splits, manifests, loading and summaries. The generators (:mod:`~dexavatar.synthetic.body_corpus`,
:mod:`~dexavatar.synthetic.hand_corpus`, :mod:`~dexavatar.synthetic.generic_corpus`) build on it;
:mod:`dexavatar.synthetic.corpora` is the one entry point over the three.

Splits are by signer (``train`` / ``dev`` / ``test``): a DEV or TEST signer never appears in
``train``.
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dexavatar import paths
from dexavatar.config import PROFILES
from dexavatar.io.jsonio import to_jsonable, write_json
from dexavatar.io.motion import load_amass_npz

__all__ = [
    "GENERATOR_SOURCES", "generator_fingerprint",
    "SPLITS", "CORPUS_PROFILES", "MANIFEST_NAME", "CorpusResult",
    "minimum_jerk", "minimum_jerk_path", "keyframe_trajectory", "segment_frames",
    "assign_signer_splits", "signer_rng", "write_manifest", "read_manifest", "load_corpus", "corpus_summary",
]

SPLITS = ("train", "dev", "test")
#: the profiles that size the corpora (``body_corpus`` etc. of :data:`dexavatar.config.PROFILES`)
CORPUS_PROFILES = tuple(p for p, entries in PROFILES.items() if "body_corpus" in entries)
MANIFEST_NAME = "manifest.json"
MANIFEST_VERSION = 1

#: what the embedded corpora are computed from, besides their config: the code of these packages
#: and modules (relative to the ``dexavatar`` package) and the limit tables in ``params/limits``
GENERATOR_SOURCES = ("synthetic", "anatomy", "body_model", "io/motion", "rotations.py", "config.py")


def generator_fingerprint(model) -> str:
    """sha256 (hex) of everything an embedded corpus depends on besides its config: the source
    of :data:`GENERATOR_SOURCES`, the joint-limit tables, the body model's rest geometry (the
    corpora pose that model's skeleton) and the torch / numpy versions.

    The corpus cache (:func:`dexavatar.priors.cleaning.prepare_corpus`) regenerates a corpus whose
    fingerprint differs. Keying the cache by the config alone let a corpus made by older code be
    reused without notice, so priors trained on it did not match what the code makes.
    """
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    files = []
    for name in GENERATOR_SOURCES:
        p = root / name
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    files += sorted((paths.params_dir() / "limits").glob("*.yaml"))
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    for key in ("v_template", "J_regressor", "lbs_weights", "parents", "shapedirs"):
        t = getattr(model, key)
        h.update(key.encode())
        h.update(np.ascontiguousarray(t.detach().cpu().numpy()).tobytes())
    h.update(f"torch {torch.__version__} numpy {np.__version__}".encode())
    return h.hexdigest()

# ------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------
@dataclass
class CorpusResult:
    """What a generator returns: the sequences (in file order), the files and the manifest.

    ``sequences[i]`` was written to ``files[i]`` (None when nothing was written);
    ``seconds`` is the generation wall time (not part of the manifest, which stays
    byte-identical between runs).
    """

    kind: str
    config: Any
    sequences: list
    files: list
    manifest: dict
    folder: Path | None
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(sum(len(s) for s in self.sequences))

    def split(self, name: str) -> list:
        """The sequences of one split (``train`` / ``dev`` / ``test``)."""
        return [s for s, entry in zip(self.sequences, self.manifest["files"]) if entry["split"] == name]


# ------------------------------------------------------------------------------------------
# minimum-jerk interpolation
# ------------------------------------------------------------------------------------------
def minimum_jerk(tau) -> np.ndarray:
    """The minimum-jerk profile ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` (tau clipped to [0, 1]).

    s(0) = 0, s(1) = 1 exactly, with zero velocity and acceleration at both ends (Flash & Hogan 1985).
    """
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def minimum_jerk_path(x0, x1, num: int) -> np.ndarray:
    """``num`` samples (num, *shape) of ``x(t) = x0 + (x1 - x0) s(t)``, t = 0..1, endpoints exact.

    Written as ``x0 (1 - s) + x1 s`` so that the first sample is exactly ``x0`` and the last
    exactly ``x1`` (bit for bit).
    """
    x0, x1 = np.asarray(x0, dtype=np.float64), np.asarray(x1, dtype=np.float64)
    if num < 2:
        raise ValueError(f"minimum_jerk_path needs num >= 2 samples, got {num}")
    s = minimum_jerk(np.linspace(0.0, 1.0, num)).reshape((num,) + (1,) * x0.ndim)
    return x0[None] * (1.0 - s) + x1[None] * s


def keyframe_trajectory(values, holds, moves) -> np.ndarray:
    """Hold each key, then move to the next along a minimum-jerk path; (T, *shape) float64.

    ``values (K, *shape)``; ``holds (K,)`` frames spent exactly at each key (>= 1);
    ``moves (K-1,)`` frames strictly between key k's hold and key k+1's (>= 0).
    T = sum(holds) + sum(moves). Vectorised (no per-frame Python loop).
    """
    values = np.asarray(values, dtype=np.float64)
    holds = np.asarray(holds, dtype=np.int64)
    moves = np.asarray(moves, dtype=np.int64)
    K = values.shape[0]
    if holds.shape != (K,) or moves.shape != (max(K - 1, 0),):
        raise ValueError(f"keyframe_trajectory: {K} keys need {K} holds and {K - 1} moves, got "
                         f"{holds.shape} and {moves.shape}")
    if np.any(holds < 1) or np.any(moves < 0):
        raise ValueError("keyframe_trajectory: holds must be >= 1 and moves >= 0 frames")
    a_idx, b_idx, s = [], [], []
    for k in range(K):
        a_idx.append(np.full(holds[k], k))
        b_idx.append(np.full(holds[k], k))
        s.append(np.zeros(holds[k]))
        if k < K - 1 and moves[k] > 0:
            m = int(moves[k])
            a_idx.append(np.full(m, k))
            b_idx.append(np.full(m, k + 1))
            s.append(minimum_jerk(np.arange(1, m + 1) / (m + 1)))
    a = np.concatenate(a_idx)
    b = np.concatenate(b_idx)
    s = np.concatenate(s).reshape((-1,) + (1,) * (values.ndim - 1))
    return values[a] * (1.0 - s) + values[b] * s


def segment_frames(holds, moves) -> np.ndarray:
    """(T,) index of the key whose hold or outgoing move each frame of :func:`keyframe_trajectory` belongs to."""
    holds = np.asarray(holds, dtype=np.int64)
    moves = np.asarray(moves, dtype=np.int64)
    parts = []
    for k in range(len(holds)):
        n = holds[k] + (moves[k] if k < len(moves) else 0)
        parts.append(np.full(n, k))
    return np.concatenate(parts)


# ------------------------------------------------------------------------------------------
# seeds and splits
# ------------------------------------------------------------------------------------------
_STREAMS = {"body": 1, "hand": 2, "generic": 3, "split": 9}


def signer_rng(seed: int, corpus: str, signer: int, *extra: int) -> np.random.Generator:
    """An independent random stream per (seed, corpus, signer, ...): adding signers changes no other."""
    return np.random.default_rng([int(seed), _STREAMS[corpus], int(signer), *map(int, extra)])


def assign_signer_splits(num_signers: int, num_dev: int, num_test: int, seed: int,
                         corpus: str = "split") -> list[str]:
    """Split name per signer (deterministic); DEV and TEST signers are disjoint from TRAIN.

    With at least 3 signers every split gets at least one train signer; ``num_dev + num_test``
    must leave one or more signers for training.
    """
    if num_signers < 1:
        raise ValueError(f"need at least one signer, got {num_signers}")
    if num_dev < 0 or num_test < 0 or num_dev + num_test >= num_signers:
        raise ValueError(f"{num_dev} dev + {num_test} test signers leave no training signer out of {num_signers}")
    order = np.random.default_rng([int(seed), _STREAMS["split"], _STREAMS.get(corpus, 0)]).permutation(num_signers)
    splits = ["train"] * num_signers
    for i in order[:num_test]:
        splits[i] = "test"
    for i in order[num_test:num_test + num_dev]:
        splits[i] = "dev"
    return splits


# ------------------------------------------------------------------------------------------
# manifest, loading, summary
# ------------------------------------------------------------------------------------------
def write_manifest(folder: str | Path, kind: str, config, entries: Sequence[dict], label_kinds: Sequence[str],
                   extra: dict | None = None) -> dict:
    """Write ``folder/manifest.json`` and return it.

    ``entries``: one dict per file with at least ``file`` (relative path), ``signer``, ``split``,
    ``frames`` and ``labels`` (label -> frame count). Totals per split and label are added.
    """
    folder = Path(folder)
    entries = [to_jsonable(e) for e in entries]
    splits: dict[str, list[str]] = {s: [] for s in SPLITS}
    for e in entries:
        if e["signer"] not in splits[e["split"]]:
            splits[e["split"]].append(e["signer"])
    totals: dict[str, dict[str, int]] = {}
    for s in SPLITS:
        rows = [e for e in entries if e["split"] == s]
        t = {"files": len(rows), "signers": len(splits[s]), "frames": int(sum(e["frames"] for e in rows))}
        for k in label_kinds:
            t[k] = int(sum(e["labels"].get(k, 0) for e in rows))
        totals[s] = t
    manifest = {
        "corpus": kind,
        "version": MANIFEST_VERSION,
        "generator": f"dexavatar.synthetic.{kind}_corpus",
        "format": "AMASS-style SMPL-X .npz (dexavatar.io.motion.save_amass_npz); labels and clean "
                  "poses in frame_data (frame__* keys)",
        "config": to_jsonable(config),
        "label_kinds": list(label_kinds),
        "splits": {s: sorted(v) for s, v in splits.items()},
        "totals": totals,
        "files": entries,
    }
    if extra:
        manifest.update(to_jsonable(extra))
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / MANIFEST_NAME, manifest, indent=1)
    return manifest


def read_manifest(folder: str | Path) -> dict:
    """The ``manifest.json`` of a corpus folder."""
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no corpus manifest (generate the corpus first).")
    return json.loads(path.read_text())


def load_corpus(folder: str | Path, split: str | None = None) -> list:
    """The sequences of a corpus folder (optionally one split), read with ``load_amass_npz``.

    Each sequence's ``meta`` gets ``signer`` and ``split`` from the manifest.
    """
    folder = Path(folder)
    manifest = read_manifest(folder)
    out = []
    for e in manifest["files"]:
        if split is not None and e["split"] != split:
            continue
        seq = load_amass_npz(folder / e["file"])
        seq.meta.setdefault("signer", e["signer"])
        seq.meta.setdefault("split", e["split"])
        out.append(seq)
    return out


def corpus_summary(folder: str | Path):
    """Frames per split and per label kind of a corpus folder, as a pandas DataFrame.

    Index: ``train``, ``dev``, ``test``, ``total``; columns ``signers``, ``files``, ``frames``,
    ``clean`` (frames with no label), then one column per label kind (frames carrying it; a hand
    frame may carry several kinds) and ``labelled_share``.
    """
    import pandas as pd

    manifest = read_manifest(folder)
    kinds = list(manifest.get("label_kinds", []))
    rows = {}
    for s in SPLITS:
        es = [e for e in manifest["files"] if e["split"] == s]
        row = {"signers": len({e["signer"] for e in es}), "files": len(es),
               "frames": int(sum(e["frames"] for e in es)),
               "clean": int(sum(e.get("clean_frames", e["frames"]) for e in es))}
        for k in kinds:
            row[k] = int(sum(e["labels"].get(k, 0) for e in es))
        rows[s] = row
    df = pd.DataFrame.from_dict(rows, orient="index")
    total = df.sum(axis=0)
    total["signers"] = len({e["signer"] for e in manifest["files"]})
    df.loc["total"] = total
    df = df.astype(int)
    df["labelled_share"] = np.where(df["frames"] > 0, 1.0 - df["clean"] / df["frames"].clip(lower=1), 0.0)
    df.index.name = "split"
    df.attrs["corpus"] = manifest.get("corpus")
    return df
