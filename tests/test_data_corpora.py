"""Synthetic corpora (docs/conventions.md, synthetic world): determinism, files, splits, IK accuracy, labels, handshapes."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
import torch

from dexavatar.io.motion import load_amass_npz
from dexavatar.synthetic import corpora
from dexavatar.synthetic.body_corpus import CORRUPTION_KINDS, BodyCorpusConfig, generate_body_corpus
from dexavatar.synthetic.corpora import (
    assign_signer_splits,
    corpus_config,
    corpus_summary,
    keyframe_trajectory,
    load_corpus,
    minimum_jerk,
    minimum_jerk_path,
    read_manifest,
)
from dexavatar.synthetic.generic_corpus import GenericCorpusConfig, generate_generic_corpus
from dexavatar.synthetic.hand_corpus import (
    ARTEFACT_CODES,
    TWO_HANDED_WORDS,
    WORDS,
    HandCorpusConfig,
    generate_hand_corpus,
)
from dexavatar.synthetic.handshapes import HANDSHAPES, TWO_HANDED_LETTERS, handshape_angles
from dexavatar.synthetic.signing_space import forward_kinematics, two_bone_ik

BODY_CFG = BodyCorpusConfig(num_signers=4, sequences_per_signer=1, signs_per_sequence=4, seed=3)
HAND_CFG = HandCorpusConfig(num_signers=8, num_words=3, seed=5)
GENERIC_CFG = GenericCorpusConfig(num_subjects=3, sequences_per_subject=1, seconds_per_sequence=4.0, seed=1)


@pytest.fixture(scope="module")
def body_corpus(body_model, tmp_path_factory):
    return generate_body_corpus(BODY_CFG, tmp_path_factory.mktemp("body"), model=body_model, progress=False)


@pytest.fixture(scope="module")
def hand_corpus(body_model, tmp_path_factory):
    return generate_hand_corpus(HAND_CFG, tmp_path_factory.mktemp("hand"), model=body_model, progress=False)


@pytest.fixture(scope="module")
def generic_corpus(body_model, tmp_path_factory):
    return generate_generic_corpus(GENERIC_CFG, tmp_path_factory.mktemp("generic"), model=body_model, progress=False)


def _arrays(seq) -> dict:
    out = {k: getattr(seq, k) for k in ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose",
                                        "jaw_pose", "transl", "betas")}
    out.update({f"fd.{k}": v for k, v in seq.frame_data.items()})
    return out


def _assert_same_sequences(a, b):
    assert len(a) == len(b)
    for s, t in zip(a, b):
        x, y = _arrays(s), _arrays(t)
        assert x.keys() == y.keys()
        for k in x:
            assert np.array_equal(x[k], y[k]), f"{s.source}: {k} differs"


# ------------------------------------------------------------------------------------------
# shared pieces
# ------------------------------------------------------------------------------------------
def test_minimum_jerk_profile_and_path_endpoints_exact():
    assert minimum_jerk(0.0) == 0.0 and minimum_jerk(1.0) == 1.0
    assert np.isclose(minimum_jerk(0.5), 0.5)
    x0, x1 = np.array([0.1, -2.3, 7.77]), np.array([-0.4, 5.5, 1.0 / 3.0])
    path = minimum_jerk_path(x0, x1, 17)
    assert path.shape == (17, 3)
    assert np.array_equal(path[0], x0) and np.array_equal(path[-1], x1)
    # zero velocity at both ends, monotone in between
    s = minimum_jerk(np.linspace(0, 1, 1001))
    v = np.diff(s)
    assert v[0] < 1e-8 and v[-1] < 1e-8 and np.all(v >= 0)


def test_keyframe_trajectory_holds_keys_exactly():
    keys = np.array([[0.0, 1.0], [2.0, -1.0], [5.0, 0.5]])
    traj = keyframe_trajectory(keys, holds=[2, 3, 1], moves=[4, 2])
    assert traj.shape == (2 + 3 + 1 + 4 + 2, 2)
    assert np.array_equal(traj[0], keys[0]) and np.array_equal(traj[1], keys[0])
    assert np.array_equal(traj[6:9], np.repeat(keys[1:2], 3, 0))
    assert np.array_equal(traj[-1], keys[2])


def test_signer_splits_deterministic_and_disjoint():
    a = assign_signer_splits(20, 3, 2, seed=7)
    assert a == assign_signer_splits(20, 3, 2, seed=7)
    assert a.count("dev") == 3 and a.count("test") == 2 and a.count("train") == 15
    with pytest.raises(ValueError):
        assign_signer_splits(3, 2, 1, seed=0)


def test_profiles_have_the_documented_sizes():
    assert corpus_config("hand", "full").num_signers == 8
    assert corpus_config("hand", "full").num_words == 93
    quick, full = corpus_config("body", "quick"), corpus_config("body", "full")
    assert quick.num_signers < full.num_signers
    assert corpus_config("generic", "tiny") == GenericCorpusConfig()
    with pytest.raises(ValueError):
        corpus_config("body", "huge")


def test_two_bone_ik_reaches_targets_with_a_drooping_rest_arm():
    """IK is exact for any rest geometry (the licensed SMPL-X's arms are not straight)."""
    rng = np.random.default_rng(0)
    J0 = np.zeros((55, 3))
    J0[16], J0[18], J0[20] = (0.164, 0.085, -0.016), (0.418, 0.013, -0.058), (0.670, 0.036, -0.061)
    J0[13], J0[9], J0[6], J0[3], J0[0] = (0.08, 0.07, -0.01), (0, 0.0, -0.02), (0, -0.12, -0.01), (0, -0.27, -0.02), (0, -0.35, 0.01)
    T = 50
    parent = np.broadcast_to(np.eye(3), (T, 3, 3))
    S = np.broadcast_to(J0[16], (T, 3))
    target = S + rng.uniform([-0.1, -0.4, 0.1], [0.3, 0.1, 0.35], (T, 3))
    R_sh, R_el, W, _ = two_bone_ik(S, target, J0[18] - J0[16], J0[20] - J0[18], parent,
                                   np.broadcast_to([0.4, -1.0, 0.0], (T, 3)), "left")
    local = np.broadcast_to(np.eye(3), (T, 22, 3, 3)).copy()
    local[:, 16], local[:, 18] = R_sh, R_el
    _, P = forward_kinematics(J0, local)
    assert np.abs(P[:, 20] - W).max() < 1e-9
    d = np.linalg.norm(target - S, axis=-1)
    ok = (d > 0.3 * 0.51) & (d < 0.97 * 0.51)
    assert np.abs(W[ok] - target[ok]).max() < 1e-12
    assert np.allclose(np.linalg.det(R_sh), 1.0) and np.allclose(np.linalg.det(R_el), 1.0)


# ------------------------------------------------------------------------------------------
# body corpus
# ------------------------------------------------------------------------------------------
def test_body_corpus_is_deterministic(body_model, body_corpus):
    again = generate_body_corpus(BODY_CFG, None, model=body_model, progress=False)
    _assert_same_sequences(body_corpus.sequences, again.sequences)
    other = generate_body_corpus(dataclasses.replace(BODY_CFG, seed=4), None, model=body_model,
                                 progress=False)
    assert not np.array_equal(other.sequences[0].body_pose[:10], body_corpus.sequences[0].body_pose[:10])


def test_body_corpus_files_manifest_and_splits(body_corpus):
    folder = body_corpus.folder
    manifest = read_manifest(folder)
    assert manifest == json.loads((folder / "manifest.json").read_text())
    assert manifest["config"]["num_signers"] == BODY_CFG.num_signers
    assert len(manifest["files"]) == len(body_corpus.sequences) == BODY_CFG.num_signers
    train, dev, test = (set(manifest["splits"][s]) for s in ("train", "dev", "test"))
    assert train and dev and test
    assert not (train & dev) and not (train & test) and not (dev & test)
    for entry, seq in zip(manifest["files"], body_corpus.sequences):
        loaded = load_amass_npz(folder / entry["file"])
        assert entry["split"] in entry["file"] and entry["signer"] in entry["file"]
        assert loaded.meta["signer"] == entry["signer"] and loaded.meta["split"] == entry["split"]
        assert len(loaded) == entry["frames"] == len(seq)
        np.testing.assert_array_equal(loaded.body_pose, seq.body_pose)
        np.testing.assert_array_equal(loaded.frame_data["corruption"], seq.frame_data["corruption"])
        np.testing.assert_array_equal(loaded.frame_data["clean_body_pose"], seq.frame_data["clean_body_pose"])
        assert entry["labels"] == {k: int(np.sum(seq.frame_data["corruption"] == k)) for k in CORRUPTION_KINDS}
    assert len(load_corpus(folder, "test")) == len(manifest["splits"]["test"])


def test_body_ik_reaches_wrist_targets_within_1cm(body_model, body_corpus):
    for seq in body_corpus.sequences:
        clean = seq.frame_data["corruption"] == ""
        idx = np.flatnonzero(clean)[::3]
        with torch.no_grad():
            out = body_model(body_pose=torch.as_tensor(seq.frame_data["clean_body_pose"][idx]),
                             betas=torch.as_tensor(seq.betas).expand(len(idx), -1),
                             left_hand_pose=torch.as_tensor(seq.left_hand_pose[idx]),
                             right_hand_pose=torch.as_tensor(seq.right_hand_pose[idx]))
        wrists = out.joints[:, [20, 21]].numpy()
        err = np.linalg.norm(wrists - seq.frame_data["wrist_target"][idx], axis=-1)
        assert err.max() < 0.01, f"{seq.source}: wrist misses its target by {err.max() * 1000:.1f} mm"
        # the posed (not only the clean) frames equal the clean ones where unlabelled
        np.testing.assert_array_equal(seq.body_pose[clean], seq.frame_data["clean_body_pose"][clean])


def test_body_corruptions_at_the_configured_rate_and_only_where_labelled(body_corpus):
    labels = np.concatenate([s.frame_data["corruption"] for s in body_corpus.sequences])
    rate = np.mean(labels != "")
    assert abs(rate - BODY_CFG.corruption_rate) < 0.02
    for seq in body_corpus.sequences:
        lab = seq.frame_data["corruption"]
        assert abs(np.mean(lab != "") - BODY_CFG.corruption_rate) <= 1.0 / len(seq) + 1e-9
        assert set(np.unique(lab)) <= {"", *CORRUPTION_KINDS}
        diff = np.any(seq.body_pose != seq.frame_data["clean_body_pose"], axis=(1, 2))
        np.testing.assert_array_equal(diff, lab != "")
        side, joint = seq.frame_data["corruption_side"], seq.frame_data["corruption_joint"]
        np.testing.assert_array_equal(side >= 0, lab != "")
        np.testing.assert_array_equal(joint >= 0, lab != "")
        # a corruption touches only arm joints (shoulder, elbow, wrist = body_pose 15..20)
        changed = np.any(seq.body_pose != seq.frame_data["clean_body_pose"], axis=2)
        assert not changed[:, :15].any()
    assert {k for k in CORRUPTION_KINDS if np.sum(labels == k) > 0} >= {"over_elevated", "behind_torso"}


def test_body_corruptions_break_the_released_bounds(body_model, body_corpus):
    from dexavatar.anatomy import body_frames, filter_body, load_body_limits

    frames, limits = body_frames(body_model), load_body_limits("released")
    pose = np.concatenate([s.body_pose for s in body_corpus.sequences])
    clean = np.concatenate([s.frame_data["clean_body_pose"] for s in body_corpus.sequences])
    labels = np.concatenate([s.frame_data["corruption"] for s in body_corpus.sequences])
    keep = filter_body(pose, frames, limits).keep
    for kind in ("over_elevated", "behind_torso", "outstretched"):
        sel = labels == kind
        if sel.any():
            assert not keep[sel].any(), f"{kind} frames pass the released bounds"
    clean_keep = filter_body(clean, frames, limits).keep
    assert clean_keep.mean() > 0.9  # clean signing stays (almost always) inside the bounds


def test_corpus_summary_counts(body_corpus):
    df = corpus_summary(body_corpus.folder)
    assert isinstance(df, pd.DataFrame)
    assert list(df.index) == ["train", "dev", "test", "total"]
    assert {"signers", "files", "frames", "clean", *CORRUPTION_KINDS, "labelled_share"} <= set(df.columns)
    total = sum(len(s) for s in body_corpus.sequences)
    assert df.loc["total", "frames"] == total
    assert df.loc["total", "clean"] + df.loc["total", list(CORRUPTION_KINDS)].sum() == total
    assert df.loc[["train", "dev", "test"], "frames"].sum() == total


# ------------------------------------------------------------------------------------------
# hand corpus
# ------------------------------------------------------------------------------------------
def test_word_list_and_alphabet_tables():
    assert len(WORDS) == 93 and len(set(WORDS)) == 93
    assert set("".join(WORDS)) == set("ABCDEFGHIJKLMNOPQRSTUVWXYZ")
    assert 15 < len(TWO_HANDED_WORDS) < 40
    for letter in "ABCDEFGHIJKLMNOPQRSTUVWXYZ":
        assert letter in HANDSHAPES
    for dom, nd, offset, _ in TWO_HANDED_LETTERS.values():
        assert dom in HANDSHAPES and nd in HANDSHAPES and len(offset) == 3


def test_handshape_profiles_give_finite_poses_inside_the_kit_bounds(body_model):
    from dexavatar.anatomy import hand_angles_to_pose, hand_frames, hand_pose_to_angles, load_hand_limits

    frames, lim = hand_frames(body_model), load_hand_limits("kit")
    names = sorted(HANDSHAPES)
    angles = np.stack([handshape_angles(n) for n in names])
    assert np.all((angles >= lim.lo) & (angles <= lim.hi)), "a handshape profile leaves the kit bounds"
    for side in ("left", "right"):
        pose = hand_angles_to_pose(torch.as_tensor(angles), side, frames)
        assert pose.shape == (len(names), 15, 3) and torch.isfinite(pose).all()
        back = hand_pose_to_angles(pose.double(), side, frames).numpy()
        assert np.abs(back - angles).max() < 1e-3
        out = body_model(**{f"{side}_hand_pose": pose.float()})
        assert torch.isfinite(out.vertices).all()
    # distinct letters are distinct handshapes (J and Z aside, traced by the wrist)
    flat = {n: handshape_angles(n).tobytes() for n in "ABCDEFGHIKLMNOQRSTUVWXY"}
    assert len(set(flat.values())) == len(flat)


def test_hand_corpus_is_deterministic(body_model, hand_corpus):
    again = generate_hand_corpus(HAND_CFG, None, model=body_model, progress=False)
    _assert_same_sequences(hand_corpus.sequences, again.sequences)


def test_hand_corpus_files_signers_and_splits(hand_corpus):
    manifest = read_manifest(hand_corpus.folder)
    assert len(manifest["signers"]) == 8
    assert {len(manifest["splits"][s]) for s in ("dev", "test")} == {1} and len(manifest["splits"]["train"]) == 6
    assert not set(manifest["splits"]["train"]) & (set(manifest["splits"]["dev"]) | set(manifest["splits"]["test"]))
    assert len(manifest["files"]) == 8 * HAND_CFG.num_words
    assert len({e["word"] for e in manifest["files"]}) == HAND_CFG.num_words
    for entry in manifest["files"][:4]:
        seq = load_amass_npz(hand_corpus.folder / entry["file"])
        assert seq.fps == 60.0 and seq.meta["word"] == entry["word"]
        assert seq.frame_data["artefact_right"].shape == (len(seq), 15)


def test_hand_artefacts_differ_exactly_where_labelled(hand_corpus):
    seen = set()
    for seq in hand_corpus.sequences:
        fd = seq.frame_data
        for side in ("left", "right"):
            codes = fd[f"artefact_{side}"]
            assert codes.dtype == np.int8 and set(np.unique(codes)) <= set(ARTEFACT_CODES.values())
            seen |= set(np.unique(codes).tolist())
            diff_angles = np.any(fd[f"angles_{side}"] != fd[f"clean_angles_{side}"], axis=-1)
            np.testing.assert_array_equal(diff_angles, codes != 0)
            pose = getattr(seq, f"{side}_hand_pose")
            diff_pose = np.any(pose != fd[f"clean_{side}_hand_pose"], axis=-1)
            np.testing.assert_array_equal(diff_pose, codes != 0)
    assert len(seen - {0}) >= 3  # several artefact kinds occur even in the tiny corpus


def test_hand_clean_angles_inside_bounds_and_letters_held(hand_corpus):
    from dexavatar.anatomy import load_hand_limits

    lim = load_hand_limits("kit")
    for seq in hand_corpus.sequences:
        for side in ("left", "right"):
            a = seq.frame_data[f"clean_angles_{side}"]
            assert np.all((a >= lim.lo - 1e-3) & (a <= lim.hi + 1e-3))
        letters = [c for c in seq.frame_data["letter"] if c]
        spelled = [k for i, k in enumerate(letters) if i == 0 or k != letters[i - 1]]
        word_keys = [k for i, k in enumerate(seq.meta["letters"]) if i == 0 or k != seq.meta["letters"][i - 1]]
        assert spelled == word_keys
        # each letter is held 0.2-0.35 s (scaled by the signer's speed)
        lab, idx = seq.frame_data["letter"], seq.frame_data["letter_index"]
        assert np.all(idx[lab == ""] == -1)


# ------------------------------------------------------------------------------------------
# generic corpus
# ------------------------------------------------------------------------------------------
def test_generic_corpus_deterministic_and_readable(body_model, generic_corpus):
    again = generate_generic_corpus(GENERIC_CFG, None, model=body_model, progress=False)
    _assert_same_sequences(generic_corpus.sequences, again.sequences)
    manifest = read_manifest(generic_corpus.folder)
    assert sum(e["frames"] for e in manifest["files"]) == generic_corpus.num_frames
    for entry in manifest["files"]:
        seq = load_amass_npz(generic_corpus.folder / entry["file"])
        assert np.isfinite(seq.body_pose).all()
    pose = np.concatenate([s.body_pose for s in generic_corpus.sequences])
    # every body joint moves (not a signing-only corpus)
    assert np.all(pose.std(axis=0).max(axis=-1) > 0.01)
    df = corpus_summary(generic_corpus.folder)
    assert df.loc["total", "frames"] == generic_corpus.num_frames


def test_facade_exports():
    assert corpora.generate_body_corpus is generate_body_corpus
    assert corpora.WORDS is WORDS
    with pytest.raises(AttributeError):
        corpora.no_such_thing  # noqa: B018
