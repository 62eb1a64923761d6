"""Deterministic synthetic corpora (docs/conventions.md): body signing motion, fingerspelled hands, generic poses.

Three generators stand in for the licensed training data of the paper:

================  ======================================  ==========================================
corpus            stands in for                           module
================  ======================================  ==========================================
``body``          SignAvatars / How2Sign SMPL-X fits      :mod:`dexavatar.synthetic.body_corpus`
``hand``          the mocap fingerspelling set            :mod:`dexavatar.synthetic.hand_corpus`
                  (8 signers x 93 words)
``generic``       AMASS / CMU (VPoser-like baseline)      :mod:`dexavatar.synthetic.generic_corpus`
================  ======================================  ==========================================

Every generator takes a frozen config dataclass (small defaults for tests; ``Config.quick()`` and
``Config.full()`` give the two profiles), is seeded and deterministic (same config -> identical
arrays; every signer has its own random stream, so signer ``k`` does not change when more
signers are asked for), returns the sequences and writes them as AMASS-style ``.npz`` files
(:func:`dexavatar.io.motion.save_amass_npz`) with a ``manifest.json``. Per-frame labels and the
clean poses travel in each file's ``frame_data`` (``frame__*`` keys, read back by
:func:`~dexavatar.io.motion.load_amass_npz`); nothing needs a sidecar file.

Splits are by signer (``train`` / ``dev`` / ``test``): a DEV or TEST signer never appears in
``train``.

>>> from dexavatar.synthetic.corpora import generate_corpus, corpus_summary
>>> result = generate_corpus("body", "quick", "results/corpora/body_quick", model=model)
>>> corpus_summary(result.folder)                    # frames per split and corruption kind

This module is the entry point over the three generators; what they share (minimum-jerk paths,
splits, manifests, summaries) is in :mod:`dexavatar.synthetic.common`, re-exported here.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from dexavatar.body_model import load_body_model
from dexavatar.synthetic.body_corpus import CORRUPTION_KINDS, BodyCorpusConfig, generate_body_corpus
from dexavatar.synthetic.common import (
    CORPUS_PROFILES,
    MANIFEST_NAME,
    SPLITS,
    CorpusResult,
    assign_signer_splits,
    corpus_summary,
    generator_fingerprint,
    keyframe_trajectory,
    load_corpus,
    minimum_jerk,
    minimum_jerk_path,
    read_manifest,
    segment_frames,
    signer_rng,
    write_manifest,
)
from dexavatar.synthetic.generic_corpus import GenericCorpusConfig, generate_generic_corpus
from dexavatar.synthetic.hand_corpus import ARTEFACT_KINDS, WORDS, HandCorpusConfig, generate_hand_corpus
from dexavatar.synthetic.handshapes import HANDSHAPES, TWO_HANDED_LETTERS, handshape_angles
from dexavatar.synthetic.signing_space import rest_joints, two_bone_ik

__all__ = [
    "SPLITS", "CORPUS_PROFILES", "MANIFEST_NAME", "CorpusResult",
    "minimum_jerk", "minimum_jerk_path", "keyframe_trajectory", "segment_frames",
    "assign_signer_splits", "signer_rng", "write_manifest", "read_manifest", "load_corpus",
    "corpus_summary", "corpus_config", "generate_corpus", "generator_fingerprint",
    # re-exported from the generators
    "BodyCorpusConfig", "generate_body_corpus", "CORRUPTION_KINDS", "two_bone_ik", "rest_joints",
    "HandCorpusConfig", "generate_hand_corpus", "HANDSHAPES", "TWO_HANDED_LETTERS", "WORDS",
    "ARTEFACT_KINDS", "handshape_angles",
    "GenericCorpusConfig", "generate_generic_corpus",
]


# ------------------------------------------------------------------------------------------
# facade
# ------------------------------------------------------------------------------------------
_CONFIGS = {"body": BodyCorpusConfig, "hand": HandCorpusConfig, "generic": GenericCorpusConfig}
_GENERATORS = {"body": generate_body_corpus, "hand": generate_hand_corpus, "generic": generate_generic_corpus}


def corpus_config(kind: str, profile: str = "quick", **overrides):
    """The config of corpus ``kind`` (body / hand / generic) for a profile (tiny / quick / full)."""
    if kind not in _CONFIGS:
        raise ValueError(f"unknown corpus {kind!r}; choose one of {tuple(_CONFIGS)}")
    if profile not in CORPUS_PROFILES:
        raise ValueError(f"unknown profile {profile!r}; choose one of {CORPUS_PROFILES}")
    return _CONFIGS[kind].from_profile(profile, **overrides)


def generate_corpus(kind: str, profile: str | Any = "quick", folder: str | Path | None = None,
                    model=None, progress: bool = True, **overrides) -> CorpusResult:
    """Generate corpus ``kind`` with a profile name or a config object; write it to ``folder``.

    ``model``: the body model (:func:`dexavatar.body_model.load_body_model`; loaded when None).
    """
    config = corpus_config(kind, profile, **overrides) if isinstance(profile, str) else profile
    if model is None:
        model = load_body_model()
    return _GENERATORS[kind](config, folder, model=model, progress=progress)

