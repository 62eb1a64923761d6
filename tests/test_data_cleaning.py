"""The cleaning pipeline on corpora: real-data folders, filtered and rectified corpora."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dexavatar.anatomy import body_frames, filter_body, hand_frames, load_body_limits, load_hand_limits
from dexavatar.io.motion import MotionSequence, save_amass_npz
from dexavatar.priors import cleaning


def _sequence(T, seed, bad_frames=()):
    rng = np.random.default_rng(seed)
    z = np.zeros
    body = z((T, 21, 3), np.float32)
    body[:, 15, 2] = -0.3  # left shoulder lowered a little (body_pose index 15 = joint 16)
    for t in bad_frames:
        body[t, 15] = [0.0, 1.2, 0.0]  # swung back behind the torso
    hands = rng.normal(0, 0.05, (T, 15, 3)).astype(np.float32)
    return MotionSequence(global_orient=z((T, 3), np.float32), body_pose=body, left_hand_pose=hands,
                          right_hand_pose=hands.copy(), jaw_pose=z((T, 3), np.float32),
                          transl=z((T, 3), np.float32), betas=z(10, np.float32), fps=30.0)


def test_real_data_folder_without_labels(tmp_path, body_model):
    for i in range(2):
        save_amass_npz(_sequence(20, i, bad_frames=[3, 4] if i == 0 else []), tmp_path / f"take{i}.npz")
    folder, seqs = cleaning.prepare_corpus("body", str(tmp_path))
    assert len(seqs) == 2 and folder == tmp_path
    frames = cleaning.stack_body_frames(seqs)
    assert frames.corruption is None and frames.body_pose.shape == (40, 21, 3)
    result = filter_body(frames.body_pose, body_frames(body_model), load_body_limits())
    m = cleaning.body_filter_metrics(result, frames)
    assert m["labelled"] is False and m["kept"] == 38
    assert m["rejections_per_rule"]["signer_space.left_behind_torso"] == 2
    out = cleaning.write_filtered_corpus(seqs, result.keep, tmp_path / "filtered")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["frames"] == 38 and manifest["input_frames"] == 40
    again = cleaning.prepare_corpus("body", str(out))[1]
    assert sum(len(s) for s in again) == 38


def test_missing_corpus_folder_says_what_to_do(tmp_path):
    with pytest.raises(FileNotFoundError, match="corpus_path"):
        cleaning.prepare_corpus("body", str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match="no .npz"):
        cleaning.prepare_corpus("body", str(tmp_path))


def test_rectified_corpus_round_trip(tmp_path, body_model):
    seqs = [_sequence(12, 0), _sequence(8, 1)]
    rect = cleaning.rectify_corpus(seqs, hand_frames(body_model), load_hand_limits())
    m = cleaning.hand_rectification_metrics(rect)
    assert m["violating_joint_frames_after"] == 0.0
    out = cleaning.write_rectified_corpus(seqs, rect, tmp_path / "rect")
    back = cleaning.prepare_corpus("hand", str(out))[1]
    assert [len(s) for s in back] == [12, 8]
    assert np.allclose(back[1].right_hand_pose, rect.rectified["right"][12:], atol=1e-6)
    with pytest.raises(ValueError, match="no clean"):
        cleaning.hand_distance_samples(rect, "right")


def test_embedded_corpus_cache_is_keyed_by_the_generator(tmp_path, monkeypatch, body_model):
    """A cached embedded corpus is reused only when its config and the generator fingerprint
    (code, limit tables, body model, library versions) both match; otherwise it is remade."""
    from dexavatar.synthetic.common import generator_fingerprint

    monkeypatch.setenv("DEXAVATAR_CACHE", str(tmp_path))
    made = []
    real = cleaning.generate_corpus
    monkeypatch.setattr(cleaning, "generate_corpus", lambda *a, **k: made.append(a[0]) or real(*a, **k))
    folder, seqs = cleaning.prepare_corpus("hand", profile="tiny", model=body_model, progress=False)
    assert made == ["hand"] and len(seqs) > 0
    record = json.loads((folder / "generator.json").read_text())
    assert record["fingerprint"] == generator_fingerprint(body_model)
    cleaning.prepare_corpus("hand", profile="tiny", model=body_model, progress=False)
    assert made == ["hand"]  # same config, same generator: reused
    (folder / "generator.json").write_text(json.dumps({"fingerprint": "made by older code"}))
    cleaning.prepare_corpus("hand", profile="tiny", model=body_model, progress=False)
    assert made == ["hand", "hand"]  # another generator: remade
    (folder / "generator.json").unlink()
    cleaning.prepare_corpus("hand", profile="tiny", model=body_model, progress=False)
    assert len(made) == 3  # a cache from before the record existed: remade


def test_generator_fingerprint_sees_the_body_model(body_model):
    import copy

    from dexavatar.synthetic.common import generator_fingerprint

    other = copy.deepcopy(body_model)
    other.v_template[0, 0] += 1e-3
    assert generator_fingerprint(other) != generator_fingerprint(body_model)
    assert generator_fingerprint(copy.deepcopy(body_model)) == generator_fingerprint(body_model)
