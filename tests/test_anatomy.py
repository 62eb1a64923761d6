"""Anatomical frames, conversions, limits, the biomech penalty, the body filter, the hand rectifier."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import assert_close
from dexavatar.anatomy import (
    ARM_JOINT_NAMES,
    HAND_JOINTS,
    alternative_euler,
    biomech_penalty,
    body_angles_to_pose,
    body_frames,
    body_pose_to_angles,
    filter_body,
    filter_precision_recall,
    hand_angles_to_pose,
    hand_frames,
    hand_pose_to_angles,
    limit_tables,
    load_body_limits,
    load_hand_limits,
    mirror_hand_pose,
    rectify_hands,
    violations,
)
from dexavatar.anatomy.poses import demo_handshape_angles, demo_pose
from dexavatar.body_model import joint_index


@pytest.fixture(scope="module")
def hf(body_model64):
    return hand_frames(body_model64)


@pytest.fixture(scope="module")
def bf(body_model64):
    return body_frames(body_model64)


def random_angles(n, scale=(40.0, 40.0, 80.0), seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(n, 15, 3, generator=g, dtype=torch.float64) * 2 - 1) * torch.tensor(scale, dtype=torch.float64)


# ---------------------------------------------------------------------------------------------
# frames and conversions
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("side", ["left", "right"])
def test_hand_angles_round_trip(hf, side):
    angles = random_angles(200)
    back = hand_pose_to_angles(hand_angles_to_pose(angles, side, hf), side, hf)
    assert_close(back, angles, atol=1e-8, what=f"{side} (twist, splay, bend)")
    pose = torch.randn(50, 15, 3, dtype=torch.float64) * 0.5
    again = hand_angles_to_pose(hand_pose_to_angles(pose, side, hf), side, hf)
    assert_close(torch.cos(again.norm(dim=-1)), torch.cos(pose.norm(dim=-1)), atol=1e-8)


def test_body_angles_round_trip(bf):
    g = torch.Generator().manual_seed(1)
    angles = (torch.rand(100, 6, 3, generator=g, dtype=torch.float64) * 2 - 1) * torch.tensor([150.0, 80.0, 150.0], dtype=torch.float64)
    pose = body_angles_to_pose(angles, bf)
    assert pose.shape == (100, 21, 3)
    assert_close(body_pose_to_angles(pose, bf), angles, atol=1e-8, what="XYZ Euler")


def test_euler_convention_is_intrinsic_xyz(bf):
    angles = torch.tensor([[[20.0, 30.0, 40.0]] * 6], dtype=torch.float64)
    pose = body_angles_to_pose(angles, bf)[0, joint_index("left_shoulder") - 1]
    import roma

    R = roma.rotvec_to_rotmat(pose)
    Rx, Ry, Rz = (roma.rotvec_to_rotmat(torch.tensor(v, dtype=torch.float64)) for v in
                  ([np.radians(20), 0, 0], [0, np.radians(30), 0], [0, 0, np.radians(40)]))
    assert_close(R, Rx @ Ry @ Rz, atol=1e-3, what="R = Rx Ry Rz (the open model's frame is the T-pose frame)")


def test_alternative_euler_is_the_same_rotation():
    import roma

    angles = torch.tensor([[10.0, 70.0, -30.0], [-150.0, -20.0, 100.0]], dtype=torch.float64)
    R1 = roma.euler_to_rotmat("XYZ", angles, degrees=True)
    R2 = roma.euler_to_rotmat("XYZ", alternative_euler(angles), degrees=True)
    assert_close(R1, R2, atol=1e-10)


@pytest.mark.parametrize("side", ["left", "right"])
def test_positive_bend_curls_towards_the_palm(body_model64, hf, side):
    """Numerical check on the model: +bend moves every fingertip to the palm side (-y in the T-pose)."""
    rest = body_model64()
    tips = [body_model64.landmarks[f"{side[0]}{f}"] for f in ("thumb", "index", "middle", "ring", "pinky")]
    a = torch.zeros(15, 3, dtype=torch.float64)
    a[:, 2] = 30.0
    out = body_model64(**{f"{side}_hand_pose": hand_angles_to_pose(a, side, hf)[None]})
    dy = (out.vertices[0, tips, 1] - rest.vertices[0, tips, 1]).numpy()
    assert np.all(dy < -0.02), f"{side}: fingertips must move towards the palm, dy={dy}"


@pytest.mark.parametrize("side", ["left", "right"])
def test_positive_splay_moves_towards_the_little_finger(body_model64, hf, side):
    """The KNOWN-Hand splay sign check: +splay of the index MCP brings it towards the middle finger,
    +splay of the pinky MCP takes it away from the ring finger."""
    s = side[0]
    lm = body_model64.landmarks
    rest = body_model64().vertices[0]

    def gap(v, a, b):
        return float((v[lm[f"{s}{a}"]] - v[lm[f"{s}{b}"]]).norm())

    for finger, other, closer in (("index", "middle", True), ("pinky", "ring", False)):
        a = torch.zeros(15, 3, dtype=torch.float64)
        a[HAND_JOINTS.index(f"{finger}1"), 1] = 15.0
        v = body_model64(**{f"{side}_hand_pose": hand_angles_to_pose(a, side, hf)[None]}).vertices[0]
        assert (gap(v, finger, other) < gap(rest, finger, other)) == closer, f"{side} {finger}"


def test_left_and_right_give_mirrored_answers(hf):
    pose = torch.randn(30, 15, 3, dtype=torch.float64) * 0.4
    right = hand_pose_to_angles(pose, "right", hf)
    left = hand_pose_to_angles(mirror_hand_pose(pose), "left", hf)
    assert_close(left, right, atol=1e-3, what="mirrored hands, same anatomical angles")
    limits = load_hand_limits()
    bad = torch.zeros(1, 15, 3, dtype=torch.float64)
    bad[0, HAND_JOINTS.index("index2"), 2] = -40.0
    r = rectify_hands(hand_angles_to_pose(bad, "right", hf), "right", hf, limits)
    l_ = rectify_hands(hand_angles_to_pose(bad, "left", hf), "left", hf, limits)
    assert_close(r.angles_after, l_.angles_after, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# limits and penalty
# ---------------------------------------------------------------------------------------------
def test_limit_tables_load_with_sources():
    tables = limit_tables()
    assert {"released", "clinical"} <= set(tables["body"])
    assert {"kit", "manotorch", "known", "clinical"} <= set(tables["hand"])
    for name in tables["body"]:
        t = load_body_limits(name)
        assert t.source and np.all(t.lo <= t.hi) and t.joints == ARM_JOINT_NAMES
    for name in tables["hand"]:
        t = load_hand_limits(name)
        assert t.source and np.all(t.lo <= t.hi) and t.joints == HAND_JOINTS
    released = load_body_limits()
    assert released.lo[ARM_JOINT_NAMES.index("left_elbow")].tolist() == [-120, -160, -140]  # params/limits/body_released.yaml
    with pytest.raises(FileNotFoundError, match="available"):
        load_body_limits("nonexistent")


def test_clinical_body_table_obeys_the_mirror_rule():
    t = load_body_limits("clinical")
    for part in ("shoulder", "elbow", "wrist"):
        L, R = ARM_JOINT_NAMES.index(f"left_{part}"), ARM_JOINT_NAMES.index(f"right_{part}")
        assert t.lo[L, 0] == t.lo[R, 0] and t.hi[L, 0] == t.hi[R, 0]
        assert np.all(t.lo[L, 1:] == -t.hi[R, 1:]) and np.all(t.hi[L, 1:] == -t.lo[R, 1:])


def test_biomech_penalty_zero_inside_positive_outside_and_differentiable():
    limits = load_hand_limits()
    inside = torch.zeros(4, 15, 3, dtype=torch.float64, requires_grad=True)
    assert biomech_penalty(inside, limits).item() == 0.0
    outside = torch.zeros(4, 15, 3, dtype=torch.float64)
    outside[:, HAND_JOINTS.index("index2"), 2] = -20.0  # PIP hyperextended by 20 degrees
    outside.requires_grad_(True)
    loss = biomech_penalty(outside, limits)
    assert loss.item() == pytest.approx(4 * np.radians(20.0) ** 2, rel=1e-6)
    loss.backward()
    g = outside.grad[:, HAND_JOINTS.index("index2"), 2]
    assert torch.all(g < 0), "the gradient must push the bend back up into the bounds"
    lin = biomech_penalty(outside.detach(), limits, mode="linear_mean", reduce="none")
    assert lin.shape == (4,) and torch.allclose(lin, torch.full((4,), np.radians(20.0) / 45, dtype=torch.float64))


# ---------------------------------------------------------------------------------------------
# body filter
# ---------------------------------------------------------------------------------------------
def test_body_filter_keeps_t_pose_and_signing_rest_pose(body_model64, bf):
    limits = load_body_limits()
    poses = torch.cat([demo_pose(n, body_model64, dtype=torch.float64)["body_pose"]
                       for n in ("t_pose", "signer_space", "arms_down")])
    result = filter_body(poses, bf, limits)
    assert result.keep.all(), result.reasons


def _arm(bf, joint, angles):
    a = torch.zeros(1, 6, 3, dtype=torch.float64)
    a[0, ARM_JOINT_NAMES.index(joint)] = torch.tensor(angles, dtype=torch.float64)
    return body_angles_to_pose(a, bf)


def test_body_filter_rejects_with_the_right_reason(bf):
    limits = load_body_limits()
    behind = _arm(bf, "left_shoulder", [0.0, 40.0, -30.0])  # upper arm swung back behind the torso
    raised = _arm(bf, "right_shoulder", [0.0, 0.0, -110.0])  # outstretched arm raised overhead
    twisted = _arm(bf, "left_elbow", [150.0, -40.0, 0.0])
    nan = torch.full((1, 21, 3), float("nan"), dtype=torch.float64)
    result = filter_body(torch.cat([behind, raised, twisted, nan]), bf, limits)
    assert not result.keep.any()
    reasons = result.reasons
    assert "signer_space.left_behind_torso" in reasons[0] and "right" not in reasons[0]
    assert reasons[1] == "right_shoulder.Z"
    assert reasons[2].startswith("left_elbow.")  # which axis depends on the Euler branch judged
    assert reasons[3] == "invalid"
    summary = result.summary()
    assert summary.loc["invalid", "frames"] == 1


def test_body_filter_adduction_rule(bf):
    limits = load_body_limits("clinical")  # the clinical table allows 135 of adduction; the rule caps 130
    across = _arm(bf, "right_shoulder", [0.0, 133.0, 0.0])
    result = filter_body(across, bf, limits)
    assert result.reasons[0] == "signer_space.right_adduction"


def test_precision_recall():
    keep = np.array([True, False, False, True, True])
    corrupted = np.array([False, True, False, True, False])
    pr = filter_precision_recall(keep, corrupted)
    assert pr["precision"] == 0.5 and pr["recall"] == 0.5 and pr["clean_kept"] == pytest.approx(2 / 3)


# ---------------------------------------------------------------------------------------------
# hand rectifier
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("side", ["left", "right"])
def test_flat_hand_and_fist_lie_inside_the_hand_limits(hf, side):
    limits = load_hand_limits()
    flat = torch.zeros(1, 15, 3, dtype=torch.float64)
    fist = hand_angles_to_pose(torch.as_tensor(demo_handshape_angles("fist"))[None], side, hf)
    for name, pose in (("flat", flat), ("fist", fist)):
        excess = violations(hand_pose_to_angles(pose, side, hf), limits, tolerance=1e-6)
        assert torch.all(excess == 0), f"{side} {name}: {[HAND_JOINTS[i] for i in torch.nonzero(excess.abs().sum(-1)[0]).flatten()]}"


@pytest.mark.parametrize("side", ["left", "right"])
def test_hyperextended_pip_and_twisted_finger_are_flagged_and_rectified(hf, side):
    limits = load_hand_limits()
    angles = torch.zeros(2, 15, 3, dtype=torch.float64)
    angles[:, :, 2] = 20.0  # a relaxed, slightly bent hand
    pip, mcp = HAND_JOINTS.index("middle2"), HAND_JOINTS.index("ring1")
    angles[0, pip, 2] = -40.0  # PIP hyperextended by 40 degrees
    angles[1, mcp, 0] = 30.0  # finger twisted by 30 degrees
    result = rectify_hands(hand_angles_to_pose(angles, side, hf), side, hf, limits)
    assert result.excess_before[0, pip, 2] < 0 and result.excess_before[1, mcp, 0] > 0
    flagged = np.argwhere(np.any(result.excess_before != 0, axis=-1))
    assert flagged.tolist() == [[0, pip], [1, mcp]]
    assert np.abs(result.excess_after).max() < 1e-6
    assert result.angles_after[0, pip, 2] == pytest.approx(0.0, abs=1e-6)
    assert result.angles_after[1, mcp, 0] == pytest.approx(10.0, abs=1e-6)
    assert result.correction_deg[0, pip] == pytest.approx(40.0, abs=1e-4)
    assert result.correction_deg[1, mcp] == pytest.approx(20.0, abs=1e-4)
    untouched = np.ones((2, 15), bool)
    untouched[0, pip] = untouched[1, mcp] = False
    assert np.all(result.correction_deg[untouched] < 1e-6), "joints inside the bounds are left alone"


def test_rectifier_with_splay_scaling(hf):
    limits = load_hand_limits("known")
    angles = torch.zeros(1, 15, 3, dtype=torch.float64)
    i = HAND_JOINTS.index("index1")
    angles[0, i] = torch.tensor([0.0, -30.0, 70.0], dtype=torch.float64)  # spread while fully bent
    result = rectify_hands(hand_angles_to_pose(angles, "right", hf), "right", hf, limits)
    assert result.angles_after[0, i, 1] == pytest.approx(0.0, abs=1e-6)
    assert np.abs(result.excess_after).max() < 1e-6
    with pytest.raises(ValueError, match="NaN"):
        rectify_hands(torch.full((1, 15, 3), float("nan")), "right", hf, limits)


# ---------------------------------------------------------------------------------------------
# hand frames for MANO-convention poses (hand_frames(convention="mano" / "mano_finger"))
# ---------------------------------------------------------------------------------------------
def _axis_rotation(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = np.radians(deg)
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


@pytest.fixture(scope="module")
def other_hand(hf):
    """A stand-in for MANO's hand: the model's frames turned per joint about the palm normal
    (another finger direction in the palm plane) and about the bone (a tilted flexion axis), by up
    to 20 degrees; its relaxed mean hand is a pure flexion about those frames' bend axes."""
    from dexavatar.anatomy import HandFrames

    rng = np.random.default_rng(3)
    F = hf.rotations.numpy().copy()
    for s in range(2):
        for j in range(15):
            t, n = F[s, j, :, 0], F[s, j, :, 1]
            R = _axis_rotation(n, rng.uniform(-20, 20)) @ _axis_rotation(t, rng.uniform(-20, 20))
            F[s, j] = R @ F[s, j]
    frames = HandFrames(torch.as_tensor(F))
    bends = torch.as_tensor(rng.uniform(10, 45, 15))
    relaxed_angles = torch.zeros(15, 3, dtype=torch.float64)
    relaxed_angles[:, 2] = bends
    relaxed = {side: hand_angles_to_pose(relaxed_angles, side, frames) for side in ("left", "right")}
    return frames, relaxed


def test_mano_frames_recover_the_flexion_axes_of_another_hand(body_model64, hf, other_hand):
    frames, relaxed = other_hand
    mano = hand_frames(body_model64, "mano", relaxed=relaxed)
    # the flexion (bend) axes are the other hand's; the frames stay rotations
    assert_close(mano.rotations[..., 2], frames.rotations[..., 2], atol=1e-6)
    R = mano.rotations
    assert_close(R.transpose(-1, -2) @ R, torch.eye(3, dtype=R.dtype).expand_as(R), atol=1e-9)
    assert_close(torch.linalg.det(R), torch.ones(2, 15, dtype=R.dtype), atol=1e-9)
    # read in the model's own frames, the other hand's relaxed pose looks twisted / splayed
    limits = load_hand_limits()
    seen = sum(int((violations(hand_pose_to_angles(relaxed[s], s, hf), limits).abs().sum(-1) > 0).sum())
               for s in ("left", "right"))
    assert seen > 0


@pytest.mark.parametrize("side", ["left", "right"])
def test_flat_relaxed_and_fist_pass_the_hand_table_in_mano_frames(body_model64, other_hand, side):
    frames, relaxed = other_hand
    mano = hand_frames(body_model64, "mano", relaxed=relaxed)
    limits = load_hand_limits()
    flat = torch.zeros(1, 15, 3, dtype=torch.float64)
    fist = hand_angles_to_pose(torch.as_tensor(demo_handshape_angles("fist"))[None], side, frames)
    for name, pose in (("flat", flat), ("relaxed", relaxed[side][None]), ("fist", fist)):
        angles = hand_pose_to_angles(pose, side, mano)
        excess = violations(angles, limits, tolerance=1e-6)
        assert torch.all(excess == 0), f"{side} {name}: {[HAND_JOINTS[i] for i in torch.nonzero(excess.abs().sum(-1)[0]).flatten()]}"
    # the relaxed hand is pure flexion there, and a fist still bends (flexion > 0) at every finger MCP
    r = hand_pose_to_angles(relaxed[side], side, mano)
    assert_close(r[:, :2], torch.zeros(15, 2, dtype=r.dtype), atol=1e-6)
    assert torch.all(r[:, 2] > 0)
    f = hand_pose_to_angles(fist[0], side, mano)
    assert torch.all(f[[0, 3, 6, 9], 2] > 45)


def test_mano_frames_need_a_relaxed_hand(body_model64):
    with pytest.raises(ValueError, match="relaxed"):
        hand_frames(body_model64, "mano")  # the open model's hands_mean is zero
    with pytest.raises(ValueError, match="convention"):
        hand_frames(body_model64, "smplx")
    with pytest.raises(ValueError, match="relaxed"):
        hand_frames(body_model64, "mano_finger")
    with pytest.raises(ValueError, match=r"\(15, 3\)"):
        hand_frames(body_model64, "mano", relaxed=np.zeros((4, 3)))


@pytest.fixture(scope="module")
def finger_hand(hf):
    """A stand-in for MANO's hand with straight fingers: one flexion axis b per finger (the thumb's
    MCP and IP share one, its CMC has its own), the model's first-joint axis turned about the palm
    normal and the bone by up to 15 degrees; each joint's t is its model bone made orthogonal to b.
    Its relaxed hand flexes each joint about b."""
    from dexavatar.anatomy import HandFrames

    rng = np.random.default_rng(7)
    F0 = hf.rotations.numpy().astype(np.float64)
    F = F0.copy()
    rays = [(0, 1, 2), (3, 4, 5), (6, 7, 8), (9, 10, 11), (12,), (13, 14)]
    for s in range(2):
        for ray in rays:
            t, n, b = F0[s, ray[0]].T
            b = _axis_rotation(n, rng.uniform(-15, 15)) @ _axis_rotation(t, rng.uniform(-15, 15)) @ b
            for j in ray:
                tj = F0[s, j, :, 0] - np.dot(F0[s, j, :, 0], b) * b
                tj /= np.linalg.norm(tj)
                F[s, j] = np.stack([tj, np.cross(b, tj), b], axis=-1)
    frames = HandFrames(torch.as_tensor(F))
    relaxed_angles = torch.zeros(15, 3, dtype=torch.float64)
    relaxed_angles[:, 2] = torch.as_tensor(rng.uniform(10, 45, 15))
    relaxed = {side: hand_angles_to_pose(relaxed_angles, side, frames) for side in ("left", "right")}
    return frames, relaxed


def test_model_hand_frames_are_the_rest_bones_and_untouched_by_the_mano_conventions(body_model, hf, finger_hand):
    """The default frames (the synthetic world's and the fit's) stay the model's rest geometry, bit for bit."""
    before = hand_frames(body_model).rotations.clone()
    hand_frames(body_model, "mano_finger", relaxed=finger_hand[1])
    hand_frames(body_model, "mano", relaxed=finger_hand[1])
    after, named = hand_frames(body_model).rotations, hand_frames(body_model, "model").rotations
    assert after.dtype == torch.float32 and torch.equal(after, before) and torch.equal(named, before)
    out = body_model()
    J = out.joints[0].detach().double().numpy()
    for side in ("left", "right"):
        s = 0 if side == "left" else 1
        for j, name in enumerate(HAND_JOINTS):
            if name.endswith("3"):
                continue
            d = J[joint_index(f"{side}_{name[:-1]}{int(name[-1]) + 1}")] - J[joint_index(f"{side}_{name}")]
            t = torch.as_tensor(d / np.linalg.norm(d), dtype=torch.float32)
            assert torch.equal(before[s, j, :, 0], t), f"{side} {name}: t is the rest bone direction"


@pytest.mark.parametrize("side", ["left", "right"])
def test_mano_finger_reads_back_the_angles_of_a_straight_fingered_hand(body_model64, finger_hand, side):
    frames, relaxed = finger_hand
    ours = hand_frames(body_model64, "mano_finger", relaxed=relaxed)
    assert_close(ours.rotations[..., 2], frames.rotations[..., 2], atol=1e-9, what="one flexion axis per finger")
    angles = random_angles(100)
    pose = hand_angles_to_pose(angles, side, frames)  # made in the stand-in's (MANO's) convention
    assert_close(hand_pose_to_angles(pose, side, ours), angles, atol=1e-6, what=f"{side} (twist, splay, bend)")
    zero = hand_pose_to_angles(torch.zeros(1, 15, 3, dtype=torch.float64), side, ours)
    assert torch.all(zero == 0), "the flat hand (MANO's zero pose) reads as zero"
    fist = hand_angles_to_pose(torch.as_tensor(demo_handshape_angles("fist"))[None], side, frames)
    limits = load_hand_limits()
    for name, p in (("relaxed", relaxed[side][None]), ("fist", fist)):
        assert torch.all(violations(hand_pose_to_angles(p, side, ours), limits, tolerance=1e-6) == 0), f"{side} {name}"


def test_mano_finger_keeps_a_rolled_dip_from_tilting_the_flexion_axis(body_model64, finger_hand):
    """A relaxed DIP with a roll about its bone: "mano" takes the rolled axis for the DIP's flexion
    axis, so a plain DIP flexion reads as twist; "mano_finger" keeps the finger's axis, so the
    flexion reads as bend and the relaxed roll as twist."""
    frames, relaxed = finger_hand
    side, dip = "right", HAND_JOINTS.index("pinky3")
    rel_angles = hand_pose_to_angles(relaxed[side], side, frames)
    rel_angles[dip] = torch.tensor([15.0, 0.0, 12.0], dtype=torch.float64)  # 12 of flexion, rolled 15
    rolled = {side: hand_angles_to_pose(rel_angles, side, frames), "left": relaxed["left"]}
    flex = torch.zeros(1, 15, 3, dtype=torch.float64)
    flex[0, dip, 2] = 60.0
    pose = hand_angles_to_pose(flex, side, frames)
    mano = hand_pose_to_angles(pose, side, hand_frames(body_model64, "mano", relaxed=rolled))[0, dip]
    ours_frames = hand_frames(body_model64, "mano_finger", relaxed=rolled)
    ours = hand_pose_to_angles(pose, side, ours_frames)[0, dip]
    assert abs(float(mano[0])) > 30 and abs(float(ours[0])) < 3 and float(ours[2]) > 55, (mano, ours)
    back = hand_pose_to_angles(rolled[side], side, ours_frames)[dip]
    assert float(back[0]) > 10, "the relaxed roll stays visible as twist"


def test_angles_from_matrices_match_the_axis_angle_route(body_model):
    """body_rotmat_to_angles / hands_rotmat_to_angles (the fit's route, angles read off the
    matrices) give the angles of body_pose_to_angles / hands_pose_to_angles (roma's route) on
    random poses, and the biomech losses agree whichever route they take."""
    import roma

    from dexavatar.anatomy import (
        body_frames,
        body_pose_to_angles,
        body_rotmat_to_angles,
        hand_frames,
        hands_pose_to_angles,
        hands_rotmat_to_angles,
    )
    from dexavatar.fitting.objective import body_biomech_loss, hands_biomech_loss

    g = torch.Generator().manual_seed(11)
    fb, fh = body_frames(body_model), hand_frames(body_model)
    body = (0.8 * torch.randn(64, 21, 3, generator=g)).double()
    left, right = (0.6 * torch.randn(2, 64, 15, 3, generator=g)).double()
    # 1e-4 degrees: the frames are float32 (orthonormal to ~1e-7), so F^T R F is a rotation only to
    # that precision, and the two routes read such a matrix differently in the last digits
    a = body_rotmat_to_angles(roma.rotvec_to_rotmat(body), fb)
    assert a.shape == (64, 6, 3) and (a - body_pose_to_angles(body, fb)).abs().max() < 1e-4
    h = hands_rotmat_to_angles(roma.rotvec_to_rotmat(left), roma.rotvec_to_rotmat(right), fh)
    assert h.shape == (2, 64, 15, 3) and (h - hands_pose_to_angles(left, right, fh)).abs().max() < 1e-4
    for mode in ("squared", "linear_mean"):
        lb = body_biomech_loss(body, fb, mode=mode)
        assert float(lb.sum()) > 0
        assert torch.allclose(lb, body_biomech_loss(None, fb, mode=mode, rotmat=roma.rotvec_to_rotmat(body)), atol=1e-6)
        lh = hands_biomech_loss(left, right, fh, mode=mode)
        R = (roma.rotvec_to_rotmat(left), roma.rotvec_to_rotmat(right))
        assert torch.allclose(lh, hands_biomech_loss(None, None, fh, mode=mode, rotmats=R), atol=1e-6)
    with pytest.raises(ValueError, match="21, 3, 3"):
        body_rotmat_to_angles(torch.eye(3).expand(2, 20, 3, 3), fb)
