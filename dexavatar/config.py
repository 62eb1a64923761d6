"""The bottom of the house: YAML reading and merging, and THE profile table.

Every module that sizes work by a profile name (``tiny`` / ``quick`` / ``full``) reads
:data:`PROFILES`; every YAML file of the kit (parameter files, method presets, cluster specs) is
read with :func:`read_yaml` and combined with :func:`merge_params`. Nothing here imports the rest
of the kit, so any layer may use it.

>>> PROFILES["quick"]["eval_set"]                  # what the quick evaluation set holds
{'num_signs': 16, 'one_handed': 4, 'frames_per_sign': 16}
>>> merge_params({"lbfgs": {"iterations": 30, "lr": 1.0}}, {"lbfgs": {"iterations": 5}})
{'lbfgs': {'iterations': 5, 'lr': 1.0}}
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import yaml

__all__ = [
    "PROFILES",
    "RUN_PROFILES",
    "profile_entry",
    "ProfiledConfig",
    "YamlLoader",
    "read_yaml",
    "parse_value",
    "merge_params",
    "expand_dotted",
]

#: One row per profile, one entry per thing a profile sizes (keyword arguments of that thing's
#: config; ``{}`` = the config's own defaults):
#:
#: ``eval_set``        :class:`~dexavatar.synthetic.eval_set.EvalSetConfig` (the fits of 05-09):
#:                     quick = 16 signs (4 one-handed) x 16 frames, enough signs for intervals
#:                     narrower than the differences the paper's tables report; full = the
#:                     released set's size (57 signs x 50 frames, the config's defaults)
#: ``body_corpus``     :class:`~dexavatar.synthetic.body_corpus.BodyCorpusConfig`
#: ``hand_corpus``     :class:`~dexavatar.synthetic.hand_corpus.HandCorpusConfig`
#: ``generic_corpus``  :class:`~dexavatar.synthetic.generic_corpus.GenericCorpusConfig`
#: ``prior_data``      subsampling of :func:`~dexavatar.priors.data.prior_dataset` (quick keeps
#:                     <= 8,000 train poses and <= 500 DEV / TEST poses, every k-th frame, which
#:                     keeps a quick run's full-mesh evaluation near a second; full keeps all)
#: ``prior_training``  :class:`~dexavatar.priors.training.TrainConfig`
#:
#: ``fit`` is a prior budget, not a run profile: the priors the fitting uses in the quick run
#: (~10x the quick training budget; the quick priors' reconstruction error limits what a
#: latent-space fit can reach). It has only the two prior entries.
PROFILES: dict[str, dict[str, dict]] = {
    "tiny": {
        "eval_set": dict(num_signs=3, one_handed=1, frames_per_sign=4, occlusion=False),
        "body_corpus": {},
        "hand_corpus": {},
        "generic_corpus": {},  # the configs' defaults are tiny
        "prior_data": dict(max_train_frames=1000, max_eval_frames=200),
        "prior_training": dict(epochs=2, batch_size=64, max_train_frames=512, max_dev_frames=128, patience=None),
    },
    "quick": {
        "eval_set": dict(num_signs=16, one_handed=4, frames_per_sign=16),
        "body_corpus": dict(
            num_signers=40, sequences_per_signer=3, signs_per_sequence=8, num_dev_signers=4, num_test_signers=4
        ),
        "hand_corpus": dict(num_words=40),
        "generic_corpus": dict(
            num_subjects=20, sequences_per_subject=5, seconds_per_sequence=12.0, num_dev_subjects=2, num_test_subjects=2
        ),
        "prior_data": dict(max_train_frames=8000, max_eval_frames=500),
        "prior_training": dict(epochs=4, batch_size=128, max_train_frames=8000, max_dev_frames=1024, patience=None),
    },
    "fit": {
        "prior_data": dict(max_train_frames=12000, max_eval_frames=500),
        "prior_training": dict(epochs=12, batch_size=128, max_train_frames=12000, max_dev_frames=1024, patience=None),
    },
    "full": {
        "eval_set": {},
        "body_corpus": dict(
            num_signers=160, sequences_per_signer=4, signs_per_sequence=10, num_dev_signers=16, num_test_signers=16
        ),
        "hand_corpus": dict(num_words=93),  # every word of the fingerspelling list (hand_corpus.WORDS)
        "generic_corpus": dict(
            num_subjects=80, sequences_per_subject=8, seconds_per_sequence=20.0, num_dev_subjects=8, num_test_subjects=8
        ),
        "prior_data": dict(max_train_frames=None, max_eval_frames=None),
        "prior_training": dict(epochs=100, batch_size=256, max_train_frames=None, max_dev_frames=8192, patience=10),
    },
}

#: The profiles a whole run (``dexavatar reproduce --profile``, the parameter files) can take.
RUN_PROFILES = ("quick", "full")


def profile_entry(profile: str, what: str) -> dict:
    """A copy of ``PROFILES[profile][what]``; a clear ValueError for an unknown name."""
    if profile not in PROFILES or what not in PROFILES[profile]:
        have = [p for p in PROFILES if what in PROFILES[p]]
        raise ValueError(f"unknown {what.replace('_', ' ')} profile {profile!r}; choose one of {tuple(have)}")
    return copy.deepcopy(PROFILES[profile][what])


class ProfiledConfig:
    """Mixin of the config dataclasses a profile sizes: ``Config.from_profile("quick", **overrides)``
    (and the shorthands ``tiny`` / ``quick`` / ``full``) build the config from its entry
    ``PROFILE_ENTRY`` of :data:`PROFILES`, overrides on top."""

    PROFILE_ENTRY: ClassVar[str]

    @classmethod
    def from_profile(cls, name: str, **overrides):
        return cls(**{**profile_entry(name, cls.PROFILE_ENTRY), **overrides})

    @classmethod
    def tiny(cls, **overrides):
        return cls.from_profile("tiny", **overrides)

    @classmethod
    def quick(cls, **overrides):
        return cls.from_profile("quick", **overrides)

    @classmethod
    def full(cls, **overrides):
        return cls.from_profile("full", **overrides)


class YamlLoader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-3`` / ``5E+2`` (no dot) as floats."""


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+][0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def read_yaml(path: str | Path, what: str = "YAML file") -> Any:
    """The content of a YAML file (None when empty), read with :class:`YamlLoader`.

    Raises FileNotFoundError when the file is missing and ValueError (naming ``what`` and the
    path) when it cannot be read or is not valid YAML.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} not found")
    try:
        return yaml.load(path.read_text(encoding="utf-8"), Loader=YamlLoader)
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what} {path} could not be read: {exc}") from None
    except yaml.YAMLError as exc:
        detail = " ".join(str(exc).split())
        raise ValueError(f"{what} {path} is not valid YAML: {detail}") from None


def parse_value(text: str) -> Any:
    """Parse one value the way a parameter file would (``3`` → int, ``true`` → bool, ``[1, 2]`` → list,
    ``1e-3`` → float, ``null`` → None, anything else → the string itself)."""
    try:
        return yaml.load(text, Loader=YamlLoader)
    except yaml.YAMLError:
        return text


def merge_params(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict:
    """``base`` updated by ``override``; nested mappings are merged key by key (a copy; inputs untouched)."""
    out = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_params(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def expand_dotted(overrides: Mapping[str, Any]) -> dict:
    """``{"optimizer.lr": 0.1}`` → ``{"optimizer": {"lr": 0.1}}`` (keys without dots unchanged)."""
    out: dict = {}
    for key, value in overrides.items():
        parts = str(key).split(".")
        if any(not p for p in parts):
            raise ValueError(f"invalid parameter name {key!r}")
        nested: Any = value
        for part in reversed(parts[1:]):
            nested = {part: nested}
        out = merge_params(out, {parts[0]: nested})
    return out
