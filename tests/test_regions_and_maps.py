"""Evaluation regions and keypoint maps."""
from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from dexavatar.body_model import joint_index, joint_maps
from dexavatar.body_model.regions import REGION_NAMES, region_labels, vertex_regions


@pytest.fixture(scope="module")
def regions(body_model):
    return vertex_regions(body_model)


def subset(a, b):
    return not np.any(a & ~b)


def test_regions_are_nested_as_named(regions):
    assert set(regions) == set(REGION_NAMES)
    assert regions["FBody"].all()
    assert subset(regions["UBody"], regions["FBody"])
    assert subset(regions["face"], regions["head"])
    assert subset(regions["UBody(-H)"], regions["UBody(-F)"])
    assert subset(regions["UBody(-F)"], regions["UBody"])
    assert not np.any(regions["UBody(-H)"] & regions["head"])
    assert not np.any(regions["UBody(-F)"] & regions["face"])
    for hand in ("LHand", "RHand"):
        assert subset(regions[hand], regions["UBody(-H)"])
    assert not np.any(regions["LHand"] & regions["RHand"])
    assert regions["face"].sum() > 0.2 * regions["head"].sum()


@pytest.mark.parametrize("side", ["left", "right"])
def test_hand_region_is_the_whole_hand_and_nothing_of_the_forearm(body_model, regions, side):
    W = body_model.lbs_weights.numpy()
    v = body_model.v_template.numpy()
    J = (body_model.J_regressor @ body_model.v_template).numpy()
    hand = regions["LHand" if side == "left" else "RHand"]
    first = 25 if side == "left" else 40
    fingers = W[:, first:first + 15].sum(1) > 0.5
    assert subset(fingers, hand), "every finger vertex belongs to the hand region"
    wrist, middle = J[joint_index(f"{side}_wrist")], J[joint_index(f"{side}_middle1")]
    axis = (middle - wrist) / np.linalg.norm(middle - wrist)
    along = (v - wrist) @ axis
    assert along[hand].min() >= 0.0, "no hand vertex lies on the forearm side of the wrist"
    # every vertex of this arm beyond the wrist (the palm included) is in the hand
    arm = W[:, [joint_index(f"{side}_elbow"), joint_index(f"{side}_wrist")] + list(range(first, first + 15))].sum(1) > 0.5
    assert subset(arm & (along > 0.002), hand)
    # and the forearm just behind the wrist is not
    assert not np.any(hand & (along < -0.005))


def test_region_labels_cover_every_vertex(regions):
    labels, names = region_labels(regions)
    assert labels.shape == regions["FBody"].shape and labels.max() < len(names)
    assert np.all(labels[regions["LHand"]] == names.index("LHand"))


def test_official_hand_vertex_file(body_model, tmp_path):
    ids = {"left_hand": np.arange(0, 50), "right_hand": np.arange(50, 120)}
    path = tmp_path / "MANO_SMPLX_vertex_ids.pkl"
    path.write_bytes(pickle.dumps(ids))
    regions = vertex_regions(body_model, hand_vertex_file=path)
    assert regions["LHand"].sum() == 50 and regions["RHand"].sum() == 70
    with pytest.raises(FileNotFoundError, match="MANO_SMPLX_vertex_ids"):
        vertex_regions(body_model, hand_vertex_file=tmp_path / "missing.pkl")
    path.write_bytes(pickle.dumps({"left": [1]}))
    with pytest.raises(ValueError, match="left_hand"):
        vertex_regions(body_model, hand_vertex_file=path)


def test_joint_maps_pick_the_right_points(body_model):
    kp = body_model().keypoints[0]
    coco, valid = joint_maps.to_coco_wholebody(kp)
    assert coco.shape == (133, 3) and valid.sum() == 133 - 68
    assert not valid[23:91].any()
    lm = body_model.landmarks
    v = body_model().vertices[0]
    assert torch.equal(coco[0], v[lm["nose"]])
    assert torch.equal(coco[1], v[lm["leye"]]) and torch.equal(coco[2], v[lm["reye"]])
    J = body_model().joints[0]
    assert torch.equal(coco[5], J[joint_index("left_shoulder")])
    assert torch.equal(coco[91], J[joint_index("left_wrist")])
    assert torch.equal(coco[95], v[lm["lthumb"]])  # left thumb tip
    assert torch.equal(coco[132], v[lm["rpinky"]])  # right pinky tip
    op = joint_maps.to_openpose(kp)
    assert op["body"].shape == (25, 3) and op["lhand"].shape == (21, 3)
    assert torch.equal(op["body"][1], J[joint_index("neck")])
    assert torch.equal(op["body"][8], J[joint_index("pelvis")])
    # left/right consistent: COCO's left points lie on the body's left (+x)
    assert coco[5, 0] > 0 > coco[6, 0] and coco[9, 0] > 0 > coco[10, 0]
    # numpy and batched inputs
    batched, _ = joint_maps.to_coco_wholebody(np.zeros((2, 4, 76, 2)))
    assert batched.shape == (2, 4, 133, 2)
