"""float32 and float64 runs of the body layer and of the objective terms: each runs in the dtype it
is given (no silent up- or down-cast, no dtype-mixing error), and the two precisions agree."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from dexavatar.anatomy import body_frames, hand_frames
from dexavatar.camera import front_camera
from dexavatar.fitting.collision import find_collisions, penetration_loss
from dexavatar.fitting.objective import (
    body_biomech_loss,
    gmof,
    hand_biomech_loss,
    joint_loss,
    joint_weights,
    latent_prior_loss,
    model_keypoints_2d,
    previous_frames,
    temporal_loss,
)

DTYPES = (torch.float32, torch.float64)


def _pose(B=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {"global_orient": 0.2 * torch.randn(B, 3, generator=g, dtype=torch.float64),
            "body_pose": 0.4 * torch.randn(B, 21, 3, generator=g, dtype=torch.float64),
            "left_hand_pose": 0.3 * torch.randn(B, 15, 3, generator=g, dtype=torch.float64),
            "right_hand_pose": 0.3 * torch.randn(B, 15, 3, generator=g, dtype=torch.float64),
            "betas": torch.randn(B, 10, generator=g, dtype=torch.float64),
            "transl": 0.1 * torch.randn(B, 3, generator=g, dtype=torch.float64)}


@pytest.fixture(scope="module")
def models(body_model, body_model64):
    return {torch.float32: body_model, torch.float64: body_model64}


@pytest.mark.parametrize("dtype", DTYPES)
def test_body_layer_runs_in_its_dtype_with_gradients(models, dtype):
    params = {k: v.to(dtype).requires_grad_(True) for k, v in _pose().items()}
    out = models[dtype](**params)
    for name in ("vertices", "joints", "keypoints"):
        assert getattr(out, name).dtype == dtype, name
    out.vertices.square().sum().backward()
    for k, v in params.items():
        assert v.grad is not None and v.grad.dtype == dtype and torch.isfinite(v.grad).all() and v.grad.abs().sum() > 0, k


def test_body_layer_float32_matches_float64(models):
    p = _pose()
    v32 = models[torch.float32](**{k: v.float() for k, v in p.items()}).vertices.double()
    v64 = models[torch.float64](**p).vertices
    err = (v32 - v64).norm(dim=-1).max().item()
    assert err < 2e-5, f"float32 vs float64 vertices differ by {err * 1e3:.4f} mm"  # metres; ~1e-6 measured


def _terms(models, dtype):
    """Every objective term on the same inputs, in ``dtype``: name -> (B,) loss."""
    model = models[dtype]
    p = {k: v.to(dtype) for k, v in _pose().items()}
    out = model(**p)
    camera = front_camera(514, 300)
    uv, valid = model_keypoints_2d(out.keypoints, camera)
    detected = uv.detach() + 3.0
    conf = torch.full(uv.shape[:2], 0.8, dtype=dtype)
    w = joint_weights(uv.shape[1]).to(dtype)
    hf = hand_frames(model)
    body = p["body_pose"]
    pairs = find_collisions(out.vertices[0].detach().numpy(), model.faces_np)
    return {
        "gmof": gmof(torch.linspace(-50, 50, 7, dtype=dtype)[None], 10.0).sum(-1),
        "joint": joint_loss(uv, detected, conf, w, valid=valid),
        "latent_prior": latent_prior_loss(torch.ones(3, 32, dtype=dtype), body, torch.zeros_like(body), 1e-3, 0.5),
        "temporal": temporal_loss(body, previous_frames(body, torch.zeros(21, 3, dtype=dtype)), 0.5),
        "body_biomech": body_biomech_loss(body, body_frames(model)),
        "hand_biomech": hand_biomech_loss(p["right_hand_pose"], "right", hf),
        "penetration": penetration_loss(out.vertices[:1], model.faces_np, pairs),
    }


@pytest.mark.parametrize("dtype", DTYPES)
def test_objective_terms_run_in_their_dtype(models, dtype):
    for name, loss in _terms(models, dtype).items():
        assert loss.dtype == dtype, f"{name}: {loss.dtype}"
        assert torch.isfinite(loss).all(), name


def test_objective_terms_float32_match_float64(models):
    a, b = _terms(models, torch.float32), _terms(models, torch.float64)
    for name in a:
        x, y = a[name].double().detach().numpy(), b[name].detach().numpy()
        assert np.allclose(x, y, rtol=1e-3, atol=1e-6), f"{name}: float32 {x} vs float64 {y}"
        if name != "penetration":  # the random pose may have no collision (both exactly 0)
            assert np.abs(y).max() > 0, f"{name} is zero on the test pose: the comparison shows nothing"
