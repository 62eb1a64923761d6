"""Plausibility metrics beside accuracy (dexavatar.evaluation.plausibility): a known violation,
penetration and jitter give the known values."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import torch

from dexavatar.anatomy import body_angles_to_pose, hand_angles_to_pose
from dexavatar.evaluation.plausibility import (
    Plausibility,
    joint_acceleration,
    penetration_frames,
    plausibility_cells,
)
from dexavatar.fitting.collision import PenetrationTerm


@pytest.fixture(scope="module")
def ctx(body_model):
    return Plausibility(body_model)


def _inside(limits):
    return torch.as_tensor((limits.lo + limits.hi) / 2.0, dtype=torch.float64)


def test_violations_count_the_frames_outside_the_bounds(ctx, body_model):
    T = 4
    body = _inside(ctx.bl).expand(T, -1, -1).clone()
    j = list(ctx.bl.joints).index("right_elbow")
    body[1:3, j, 1] = float(ctx.bl.hi[j, 1]) + 20.0          # 2 of 4 frames: the elbow 20 degrees past its bound
    hand = _inside(ctx.hl).expand(T, -1, -1).clone()
    hand_bad = hand.clone()
    hand_bad[0, 0, 2] = float(ctx.hl.hi[0, 2]) + 25.0        # 1 of 4 frames: a finger bent 25 degrees too far
    params = {"betas": np.zeros(10, np.float32), "global_orient": np.zeros((T, 3), np.float32),
              "transl": np.zeros((T, 3), np.float32),
              "body_pose": body_angles_to_pose(body, ctx.bf).numpy(),
              "left_hand_pose": hand_angles_to_pose(hand, "left", ctx.hf).numpy(),
              "right_hand_pose": hand_angles_to_pose(hand_bad, "right", ctx.hf).numpy()}
    got = ctx(params)
    assert got["body_violation"] == pytest.approx(0.5)
    assert got["hand_violation"] == pytest.approx(0.25)
    assert got["frames"] == T and got["accel_frames"] == T - 2
    # a one-handed sign scores its dominant hand only
    assert ctx(params, one_handed=True, dominant="left")["hand_violation"] == 0.0
    assert ctx(params, one_handed=True, dominant="right")["hand_violation"] == pytest.approx(0.25)
    # within the tolerance (1 degree) a pose resting on its bound is not a violation
    body[1:3, j, 1] = float(ctx.bl.hi[j, 1]) + 0.5
    assert ctx({**params, "body_pose": body_angles_to_pose(body, ctx.bf).numpy()})["body_violation"] == 0.0
    # the rest pose held still: no penetration, no jitter (float32 skinning: below 1e-3 mm / frame^2)
    rest = ctx({k: np.zeros_like(v) for k, v in params.items()})
    assert rest["penetration"] == 0.0 and rest["penetrating_vertices"] == 0.0 and rest["jitter"] < 1e-3
    assert got["jitter"] > 10.0  # the elbow's jump in frames 1-2


def test_penetration_of_two_crossing_squares():
    # part 0: a square in z = 0 (2 triangles) and a far triangle; part 1: a square in x = 0.3 crossing it
    a = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
    b = [[0.3, -1, -1], [0.3, 1, -1], [0.3, 1, 1], [0.3, -1, 1]]
    far = [[10, 10, 10], [11, 10, 10], [10, 11, 10]]
    v = np.array(a + b + far, np.float64)
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [8, 9, 10]])
    term = PenetrationTerm(SimpleNamespace(faces=faces), parts=(np.array([0, 0, 1, 1, 0]), [(0, 1)]), max_pairs=None)
    apart = v.copy()
    apart[4:8, 0] += 5.0                                      # frame 1: the squares no longer meet
    pen, share = penetration_frames(np.stack([v, apart]), term)
    assert pen.tolist() == [True, False]
    assert share == pytest.approx([8 / 11, 0.0])             # the two squares' 8 of the 11 vertices


def test_jitter_is_the_joints_acceleration():
    t = np.arange(6, dtype=np.float64)
    joints = np.zeros((6, 3, 3))
    joints[:, :, 0] = 0.5 * 0.002 * t[:, None] ** 2           # 2 mm / frame^2 along x, every joint
    assert joint_acceleration(joints) == pytest.approx(np.full(4, 2.0))
    joints[:, :, 1] = 0.01 * t[:, None]                       # a constant velocity adds nothing
    assert joint_acceleration(joints) == pytest.approx(np.full(4, 2.0))
    assert joint_acceleration(joints[:2]).size == 0


def test_cells_pool_over_frames_and_seeds():
    d = pd.DataFrame({"sign": ["a", "b"], "body_violation": [0.5, 0.0], "hand_violation": [0.0, 0.0],
                      "penetration": [0.0, 1.0], "penetrating_vertices": [0.0, 0.1], "jitter": [1.0, 3.0],
                      "frames": [4, 12], "accel_frames": [2, 10]})
    c = plausibility_cells(d)
    assert c["body_violation"][0] == pytest.approx(2 / 16) and c["jitter"][0] == pytest.approx(32 / 12)
    assert c["penetration"][1] <= c["penetration"][0] <= c["penetration"][2]
    two = pd.concat([d.assign(seed=0), d.assign(seed=1)])
    assert plausibility_cells(two)["jitter"] == pytest.approx(c["jitter"])   # seeds that agree: the same cell
