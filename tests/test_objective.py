"""Terms of the fitting objective (dexavatar.fitting.objective): ideals, monotonicity, gradients, masks."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from conftest import assert_close
from dexavatar.anatomy import HAND_JOINTS, BodyFrames, HandFrames, load_body_limits, load_hand_limits
from dexavatar.body_model.joint_maps import COCO_WHOLEBODY
from dexavatar.camera import front_camera, project
from dexavatar.fitting.objective import (
    body_biomech_loss,
    gmof,
    hand_biomech_loss,
    hands_biomech_loss,
    joint_loss,
    joint_weights,
    latent_prior_loss,
    model_keypoints_2d,
    previous_frames,
    temporal_loss,
)

D = torch.float64


def _gen(seed=0):
    return torch.Generator().manual_seed(seed)


# identity ("raw") frames: angles are the XYZ Euler angles of the local rotation; no model needed
BF = BodyFrames(torch.eye(3, dtype=D).expand(6, 3, 3).clone(), "raw")
HF = HandFrames(torch.eye(3, dtype=D).expand(2, 15, 3, 3).clone())


# ---------------------------------------------------------------------------------------------
# GMoF
# ---------------------------------------------------------------------------------------------
def test_gmof_zero_monotone_saturating_and_quadratic_near_zero():
    sigma = 100.0
    r = torch.linspace(0, 1e4, 2001, dtype=D)
    rho = gmof(r, sigma)
    assert rho[0].item() == 0.0
    assert torch.all(rho[1:] > rho[:-1]), "rho must grow with |r|"
    assert torch.all(rho < sigma ** 2)
    assert gmof(torch.tensor(1e7, dtype=D), sigma).item() == pytest.approx(sigma ** 2, rel=1e-9)
    assert_close(gmof(-r, sigma), rho, atol=0)  # symmetric
    assert gmof(torch.tensor(0.01, dtype=D), sigma).item() == pytest.approx(1e-4, rel=1e-7)
    assert gmof(torch.tensor(sigma, dtype=D), sigma).item() == pytest.approx(sigma ** 2 / 2)
    with pytest.raises(ValueError):
        gmof(r, 0.0)


def test_gmof_gradcheck():
    r = torch.randn(3, 4, 2, dtype=D, generator=_gen()).mul(3).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: gmof(x, 2.0), (r,))


# ---------------------------------------------------------------------------------------------
# joint weights
# ---------------------------------------------------------------------------------------------
def _zeros(w):
    return set(torch.nonzero(w == 0).flatten().tolist())


def test_joint_weights_lower_body_and_one_handed_indices():
    lower = set(range(11, 23))
    w = joint_weights()
    assert w.shape == (133,) and _zeros(w) == lower
    assert torch.all(joint_weights(lower_body_off=False) == 1)
    # dominant left: the right arm (6, 8, 10) and right hand (112-132) are off
    assert _zeros(joint_weights(one_handed="left")) == lower | {6, 8, 10} | set(range(112, 133))
    assert _zeros(joint_weights(one_handed="right")) == lower | {5, 7, 9} | set(range(91, 112))
    w = joint_weights(body=0.5, hands=2.5, face=2.0)
    assert torch.all(w[[0, 1, 4, 5, 10]] == 0.5) and torch.all(w[23:91] == 2.0) and torch.all(w[91:] == 2.5)
    assert torch.all(w[11:23] == 0)
    with pytest.raises(ValueError):
        joint_weights(one_handed="both")
    with pytest.raises(ValueError):
        joint_weights(num=25)


# ---------------------------------------------------------------------------------------------
# joint loss
# ---------------------------------------------------------------------------------------------
def _keypoints(B=2, K=133, seed=0):
    g = _gen(seed)
    det = torch.rand(B, K, 2, dtype=D, generator=g) * 500
    conf = torch.rand(B, K, dtype=D, generator=g) * 0.5 + 0.5
    return det, conf


def test_joint_loss_zero_at_ideal_and_monotone():
    det, conf = _keypoints()
    w = joint_weights(dtype=D)
    assert torch.all(joint_loss(det.clone(), det, conf, w) == 0)
    prev = torch.zeros(2, dtype=D)
    for step in [1.0, 10.0, 50.0, 200.0, 1000.0]:
        proj = det + step
        loss = joint_loss(proj, det, conf, w)
        assert loss.shape == (2,) and torch.all(loss > prev)
        prev = loss


def test_joint_loss_value_and_normalisation():
    K, sigma = 5, 100.0
    det = torch.zeros(1, K, 2, dtype=D)
    proj = det.clone()
    proj[0, 1] = torch.tensor([30.0, -40.0], dtype=D)
    conf = torch.full((1, K), 0.8, dtype=D)
    w = torch.tensor([1.0, 2.0, 1.0, 0.0, 1.0], dtype=D)  # |J| = 4
    def rho(x):
        return sigma ** 2 * x ** 2 / (x ** 2 + sigma ** 2)

    expected = 2.0 * 0.8 * (rho(30.0) + rho(40.0)) / 4
    assert joint_loss(proj, det, conf, w, sigma=sigma).item() == pytest.approx(expected, rel=1e-12)
    # a zero confidence does not change |J|
    conf2 = conf.clone()
    conf2[0, 0] = 0.0
    assert joint_loss(proj, det, conf2, w, sigma=sigma).item() == pytest.approx(expected, rel=1e-12)
    # per-frame weights (B, K): |J| per frame
    w2 = torch.stack([w, torch.tensor([0.0, 2.0, 0.0, 0.0, 0.0], dtype=D)])
    loss = joint_loss(proj.expand(2, K, 2), det.expand(2, K, 2), conf.expand(2, K), w2, sigma=sigma)
    assert loss[0].item() == pytest.approx(expected, rel=1e-12)
    assert loss[1].item() == pytest.approx(expected * 4, rel=1e-12)


def test_joint_loss_confidence_weights_and_valid_zero_out_joints():
    det, conf = _keypoints(B=1)
    w = joint_weights(dtype=D)
    base = det + 5.0
    ref = joint_loss(base, det, conf, w)
    off = base.clone()
    off[0, 11:23] += 1e3  # lower body: weight 0
    off[0, 40] = float("nan")  # face point marked invalid below
    det2 = det.clone()
    det2[0, 100] = float("nan")  # confidence 0: even a NaN detection is ignored
    conf2 = conf.clone()
    conf2[0, 100] = 0.0
    valid = torch.ones(133, dtype=torch.bool)
    valid[40] = False
    proj = off.clone().requires_grad_(True)
    loss = joint_loss(proj, det2, conf2, w, valid=valid)
    loss.sum().backward()
    assert torch.isfinite(loss).all() and torch.isfinite(proj.grad).all()
    assert torch.all(proj.grad[0, 11:23] == 0) and torch.all(proj.grad[0, [40, 100]] == 0)
    # removing those joints' contributions from the reference reproduces the value
    conf3 = conf.clone()
    conf3[0, 100] = 0.0
    w3 = w.clone()
    w3[40] = 0.0
    assert loss.item() == pytest.approx(joint_loss(base, det, conf3, w3).item(), rel=1e-12)
    assert loss.item() < ref.item() * 1.01


def test_joint_loss_gradcheck():
    det, conf = _keypoints(B=2, K=6)
    w = torch.tensor([1.0, 0.0, 2.0, 1.0, 0.5, 1.0], dtype=D)
    proj = (det + torch.randn(2, 6, 2, dtype=D, generator=_gen(1)) * 80).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: joint_loss(p, det, conf, w, sigma=100.0), (proj,))


def test_joint_loss_rejects_bad_shapes():
    det, conf = _keypoints(B=2, K=6)
    with pytest.raises(ValueError):
        joint_loss(det, det[:, :5], conf, torch.ones(6, dtype=D))
    with pytest.raises(ValueError):
        joint_loss(det, det, conf, torch.ones(5, dtype=D))


# ---------------------------------------------------------------------------------------------
# latent prior and temporal terms
# ---------------------------------------------------------------------------------------------
def test_latent_prior_zero_at_ideal_monotone_and_gradcheck():
    g = _gen(2)
    theta_hat = torch.randn(3, 21, 3, dtype=D, generator=g) * 0.3
    z0 = torch.zeros(3, 33, dtype=D)
    assert torch.all(latent_prior_loss(z0, theta_hat.clone(), theta_hat, 1.0, 0.5) == 0)
    direction = torch.randn(3, 21, 3, dtype=D, generator=g)
    zdir = torch.randn(3, 33, dtype=D, generator=g)
    prev = torch.zeros(3, dtype=D)
    for s in [0.01, 0.1, 0.5, 1.0, 3.0]:
        loss = latent_prior_loss(s * zdir, theta_hat + s * direction, theta_hat, 0.1, 0.5)
        assert loss.shape == (3,) and torch.all(loss > prev)
        prev = loss
    # the latent part is exactly lam * |z|^2
    loss = latent_prior_loss(zdir, theta_hat, theta_hat, 0.25, 0.5)
    assert_close(loss, 0.25 * zdir.square().sum(-1), atol=1e-12)
    assert torch.all(latent_prior_loss(None, theta_hat, theta_hat, 1.0, 0.5) == 0)
    z = (torch.randn(2, 4, dtype=D, generator=g)).requires_grad_(True)
    pose = (torch.randn(2, 5, 3, dtype=D, generator=g)).requires_grad_(True)
    ref = torch.randn(2, 5, 3, dtype=D, generator=g)
    assert torch.autograd.gradcheck(lambda a, b: latent_prior_loss(a, b, ref, 0.3, 0.7), (z, pose))


def test_temporal_zero_at_ideal_monotone_and_gradcheck():
    g = _gen(3)
    prev_pose = torch.randn(4, 21, 3, dtype=D, generator=g) * 0.3
    assert torch.all(temporal_loss(prev_pose.clone(), prev_pose, 0.5) == 0)
    direction = torch.randn(4, 21, 3, dtype=D, generator=g)
    last = torch.zeros(4, dtype=D)
    for s in [0.01, 0.1, 0.5, 1.0, 3.0]:
        loss = temporal_loss(prev_pose + s * direction, prev_pose, 0.5)
        assert loss.shape == (4,) and torch.all(loss > last)
        last = loss
    a = torch.randn(2, 5, 3, dtype=D, generator=g).requires_grad_(True)
    b = torch.randn(2, 5, 3, dtype=D, generator=g).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x, y: temporal_loss(x, y, 0.7), (a, b))


def test_previous_frames():
    pose = torch.arange(12, dtype=D).reshape(4, 1, 3)
    first = torch.full((1, 3), -1.0, dtype=D)
    prev = previous_frames(pose, first)
    assert_close(prev[0], first, atol=0)
    assert_close(prev[1:], pose[:-1], atol=0)
    assert temporal_loss(pose, prev, 1.0).shape == (4,)


# ---------------------------------------------------------------------------------------------
# biomech wrappers
# ---------------------------------------------------------------------------------------------
def test_body_biomech_zero_inside_and_grows_outside():
    limits = load_body_limits()
    pose = torch.zeros(2, 21, 3, dtype=D)
    assert torch.all(body_biomech_loss(pose, BF, limits) == 0)
    assert torch.all(body_biomech_loss(pose, BF) == 0)  # default table
    # left elbow (body_pose index 17) flexed inside the bound (y in [-160, 0]) is free
    inside = pose.clone()
    inside[:, 17, 1] = -math.radians(60)
    assert torch.all(body_biomech_loss(inside, BF, limits) == 0)
    # left shoulder (index 15) rotated about x beyond its +90 bound: grows with the excess
    last = 0.0
    for deg in [100.0, 110.0, 130.0]:
        bad = pose.clone()
        bad[:, 15, 0] = math.radians(deg)
        loss = body_biomech_loss(bad, BF, limits)
        assert loss.shape == (2,)
        assert loss[0].item() == pytest.approx(math.radians(deg - 90) ** 2, rel=1e-6)
        assert loss[0].item() > last
        last = loss[0].item()
    lin = body_biomech_loss(bad, BF, limits, mode="linear_mean")
    assert lin[0].item() == pytest.approx(math.radians(40) / 18, rel=1e-6)


@pytest.mark.parametrize("side", ["left", "right"])
def test_hand_biomech_zero_inside_grows_outside_and_gradcheck(side):
    limits = load_hand_limits()
    pose = torch.zeros(2, 15, 3, dtype=D)
    assert torch.all(hand_biomech_loss(pose, side, HF, limits) == 0)
    j = HAND_JOINTS.index("index2")
    last = 0.0
    for deg in [10.0, 20.0, 40.0]:
        bad = pose.clone()
        bad[:, j, 2] = -math.radians(deg)  # identity frame: z = bend; PIP hyperextension
        loss = hand_biomech_loss(bad, side, HF, limits)
        assert loss.shape == (2,) and loss[0].item() > last
        last = loss[0].item()
    assert last == pytest.approx(math.radians(40) ** 2, rel=1e-6)
    x = bad[:1].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: hand_biomech_loss(p, side, HF, limits), (x,))


@pytest.mark.parametrize("mode", ["squared", "linear_mean"])
def test_both_hands_in_one_pass_equal_the_two_sides(body_model, mode):
    """hands_biomech_loss (the fit's one pass) is the sum of the two one-hand terms, in real
    (model) frames where the left hand's mirroring matters, values and gradients."""
    from dexavatar.anatomy import hand_frames

    frames, limits = hand_frames(body_model), load_hand_limits()
    g = _gen(4)
    left = (0.8 * torch.randn(5, 15, 3, generator=g)).requires_grad_()
    right = (0.8 * torch.randn(5, 15, 3, generator=g)).requires_grad_()
    two = hand_biomech_loss(left, "left", frames, limits, mode) + hand_biomech_loss(right, "right", frames, limits, mode)
    one = hands_biomech_loss(left, right, frames, limits, mode)
    assert one.shape == (5,) and bool((two > 0).all())
    assert_close(one, two, atol=1e-6, what="loss")
    for a, b in zip(torch.autograd.grad(one.sum(), [left, right]), torch.autograd.grad(two.sum(), [left, right])):
        assert_close(a, b, atol=1e-6, what="gradient")


# ---------------------------------------------------------------------------------------------
# projection into COCO-WholeBody
# ---------------------------------------------------------------------------------------------
def test_model_keypoints_2d_layout_and_zero_joint_loss_at_ideal():
    cam = front_camera()
    kp = torch.randn(2, 76, 3, dtype=D, generator=_gen(4)) * 0.3
    proj, valid = model_keypoints_2d(kp, cam)
    assert proj.shape == (2, 133, 2) and valid.shape == (133,) and valid.dtype == torch.bool
    assert valid.sum().item() == 133 - 68 and not valid[23:91].any()
    assert torch.all(proj[:, 23:91] == 0)
    expected = project(kp, cam)[:, np.asarray(COCO_WHOLEBODY)[valid.numpy()]]
    assert_close(proj[:, valid], expected, atol=1e-9)
    # COCO 9 (left wrist) is SMPL-X joint 20
    assert_close(proj[:, 9], project(kp[:, 20], cam), atol=1e-9)
    conf = torch.ones(2, 133, dtype=D)
    w = joint_weights(dtype=D)
    det = proj.detach().clone()
    det[:, 23:91] = 1e4  # would cost a lot if the invalid face entries were not masked
    assert torch.all(joint_loss(proj, det, conf, w, valid=valid) == 0)


def test_model_keypoints_2d_gradcheck():
    cam = front_camera()
    kp = (torch.randn(1, 76, 3, dtype=D, generator=_gen(5)) * 0.3).requires_grad_(True)
    det = torch.rand(1, 133, 2, dtype=D, generator=_gen(6)) * 300
    conf = torch.ones(1, 133, dtype=D)
    w = joint_weights(dtype=D)

    def f(k):
        proj, valid = model_keypoints_2d(k, cam)
        return joint_loss(proj, det, conf, w, valid=valid)

    assert torch.autograd.gradcheck(f, (kp,))
