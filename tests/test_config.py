"""The one profile table: every config a profile sizes reads its entry, and nothing else."""
from __future__ import annotations

import dataclasses

import pytest

from dexavatar.config import PROFILES, ProfiledConfig
from dexavatar.priors.training import TrainConfig
from dexavatar.synthetic.body_corpus import BodyCorpusConfig
from dexavatar.synthetic.eval_set import EvalSetConfig
from dexavatar.synthetic.generic_corpus import GenericCorpusConfig
from dexavatar.synthetic.hand_corpus import WORDS, HandCorpusConfig

CONFIGS = (EvalSetConfig, BodyCorpusConfig, HandCorpusConfig, GenericCorpusConfig, TrainConfig)


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_each_profile_gives_its_table_entry(cls):
    assert issubclass(cls, ProfiledConfig)
    names = [p for p in PROFILES if cls.PROFILE_ENTRY in PROFILES[p]]
    assert {"tiny", "quick", "full"} <= set(names)
    defaults = cls()
    for name in names:
        cfg = cls.from_profile(name)
        entry = PROFILES[name][cls.PROFILE_ENTRY]
        for f in dataclasses.fields(cls):  # the entry's values, the defaults elsewhere
            want = entry.get(f.name, getattr(defaults, f.name))
            if f.name == "profile":  # TrainConfig records its budget
                want = name
            assert getattr(cfg, f.name) == want, (cls.__name__, name, f.name)
    assert cls.quick(seed=7).seed == 7  # overrides on top
    with pytest.raises(ValueError, match="choose one of"):
        cls.from_profile("huge")


def test_full_hand_corpus_spells_every_word():
    assert HandCorpusConfig.full().num_words == len(WORDS)
