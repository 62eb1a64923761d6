"""Terms of the fitting objective (paper eq. 9-12; docs/conventions.md, "Fitting") as pure, batched torch functions.

``L = L_joint + λ1 L_bprior + λ2 L_hprior + λ3 L_pen + λ4 L_temp + λ5 L_bbiomech + λ6 L_hbiomech``

L_pen lives in :mod:`dexavatar.fitting.collision`. Every term here returns one value per frame,
shape ``(B,)`` (B = batch of frames); the caller weights and sums them. All are differentiable
in every float argument and keep the inputs' dtype and device.

Conventions:

- Robust function ρ (:func:`gmof`): Geman-McClure ``σ² r² / (r² + σ²)`` applied **per
  coordinate** (as SMPLify-X's ``GMoF``), then summed over the coordinates: a 2D keypoint residual
  ``(du, dv)`` costs ``ρ(du) + ρ(dv)``, a pose residual ``(J, 3)`` costs the sum over its
  ``3 J`` axis-angle components. ρ(0) = 0, ρ grows monotonically in |r| and saturates at σ².
- Joint term: ``L_joint = (1/|J|) Σ_i γ_i ω_i ρ(P(D_i) − K_i)``, γ = the per-joint weights of
  :func:`joint_weights` (times the model's ``valid`` mask), ω = detector confidence, and |J| =
  the number of joints whose weight γ_i (times ``valid``) is non-zero, counted per frame when the
  weights are per frame (at least 1). Confidences do not change |J|: a joint the detector
  missed (ω = 0) still counts, as in a fixed normalisation by the layout's joints.
- Pose priors and the temporal term use radians (axis-angle components), σ in radians.
- COCO-WholeBody sides are the signer's: "left" = the signer's left (COCO 5/7/9, 91-111).
"""
from __future__ import annotations

from functools import cache

import torch

from dexavatar.anatomy import (
    BodyFrames,
    HandFrames,
    biomech_penalty,
    body_pose_to_angles,
    body_rotmat_to_angles,
    hand_pose_to_angles,
    hands_pose_to_angles,
    hands_rotmat_to_angles,
    load_body_limits,
    load_hand_limits,
)
from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
from dexavatar.camera import project
from dexavatar.io.detections import NUM_COCO_WHOLEBODY

__all__ = [
    "NUM_COCO_WHOLEBODY", "COCO_LOWER_BODY", "COCO_FACE", "COCO_LEFT_HAND", "COCO_RIGHT_HAND",
    "COCO_LEFT_ARM", "COCO_RIGHT_ARM", "gmof", "joint_weights", "joint_loss", "latent_prior_loss",
    "temporal_loss", "previous_frames", "body_biomech_loss", "hand_biomech_loss", "hands_biomech_loss",
    "model_keypoints_2d",
]

#: COCO-WholeBody indices of the lower body: hips, knees, ankles (11-16) and feet (17-22)
COCO_LOWER_BODY = tuple(range(11, 23))
#: the 68 face landmarks (the model keypoints cannot provide them: ``valid`` is False there)
COCO_FACE = tuple(range(23, 91))
COCO_LEFT_HAND = tuple(range(91, 112))
COCO_RIGHT_HAND = tuple(range(112, 133))
#: shoulder, elbow, wrist of each side
COCO_LEFT_ARM = (5, 7, 9)
COCO_RIGHT_ARM = (6, 8, 10)
_COCO_BODY = tuple(range(0, 23))


def gmof(residual: torch.Tensor, sigma: float) -> torch.Tensor:
    """Geman-McClure robust function ``σ² r² / (r² + σ²)``, elementwise.

    Parameters
    ----------
    residual : (...) tensor
        Residuals, each entry one coordinate (SMPLify-X's per-coordinate use); sum the result
        over the coordinates yourself.
    sigma : float
        Scale (same unit as ``residual``), > 0. ρ ≈ r² for |r| << σ and → σ² for |r| >> σ.

    Returns
    -------
    (...) tensor, same shape and dtype, in ``[0, σ²)``.
    """
    if not sigma > 0:
        raise ValueError(f"gmof: sigma must be positive, got {sigma}")
    sq = residual.square()
    s2 = float(sigma) ** 2
    return s2 * sq / (sq + s2)


def joint_weights(num: int = NUM_COCO_WHOLEBODY, lower_body_off: bool = True, one_handed: str | None = None,
                  body: float = 1.0, hands: float = 1.0, face: float = 1.0,
                  dtype: torch.dtype = torch.float32, device=None) -> torch.Tensor:
    """Per-joint weights γ ``(133,)`` of the COCO-WholeBody layout.

    ``body`` weights COCO 0-22 (body and feet), ``face`` 23-90, ``hands`` 91-132. Then:

    - ``lower_body_off`` (default, as the paper always does): 0 for COCO 11-22 (hips, knees,
      ankles, feet), :data:`COCO_LOWER_BODY`.
    - ``one_handed`` = the DOMINANT hand, ``"left"`` or ``"right"`` (the signer's side), for
      one-handed signs: the non-dominant arm (shoulder, elbow, wrist) and hand get 0, i.e.
      ``"left"`` zeroes 6, 8, 10 and 112-132; ``"right"`` zeroes 5, 7, 9 and 91-111. None (two
      handed): nothing more.
    """
    if num != NUM_COCO_WHOLEBODY:
        raise ValueError(f"joint_weights: only the COCO-WholeBody layout ({NUM_COCO_WHOLEBODY}) is supported, got {num}")
    if one_handed not in (None, "left", "right"):
        raise ValueError(f"one_handed must be None, 'left' or 'right' (the dominant hand), got {one_handed!r}")
    w = torch.empty(num, dtype=dtype, device=device)
    w[list(_COCO_BODY)] = body
    w[list(COCO_FACE)] = face
    w[list(COCO_LEFT_HAND + COCO_RIGHT_HAND)] = hands
    if lower_body_off:
        w[list(COCO_LOWER_BODY)] = 0.0
    if one_handed == "left":
        w[list(COCO_RIGHT_ARM + COCO_RIGHT_HAND)] = 0.0
    elif one_handed == "right":
        w[list(COCO_LEFT_ARM + COCO_LEFT_HAND)] = 0.0
    return w


def joint_loss(projected: torch.Tensor, detected: torch.Tensor, conf: torch.Tensor, weights: torch.Tensor,
               sigma: float = 100.0, valid=None) -> torch.Tensor:
    """2D keypoint term ``(1/|J|) Σ_i γ_i ω_i ρ(P(D_i) − K_i)`` per frame.

    Parameters
    ----------
    projected : (B, K, 2) tensor
        Model keypoints projected to pixels, ``P(D_i)`` (e.g. :func:`model_keypoints_2d`).
    detected : (B, K, 2) tensor
        Detected keypoints ``K_i`` in pixels. Entries whose total weight γ ω is 0 are ignored
        (they, and the matching ``projected`` entries, may be NaN).
    conf : (B, K) tensor
        Detector confidences ω (>= 0).
    weights : (K,) or (B, K) tensor
        Per-joint weights γ (:func:`joint_weights`).
    sigma : float
        Geman-McClure scale in pixels (paper: 100).
    valid : (K,) bool array or tensor, optional
        Joints the model provides (``model_keypoints_2d``'s second output); the others get γ = 0.

    Returns
    -------
    (B,) tensor. ρ is per coordinate (``ρ(du) + ρ(dv)``); |J| = the number of joints with
    non-zero γ (after ``valid``), per frame for ``(B, K)`` weights, at least 1.
    """
    if projected.shape != detected.shape or projected.ndim != 3 or projected.shape[-1] != 2:
        raise ValueError(f"joint_loss: projected and detected must both be (B, K, 2), got "
                         f"{tuple(projected.shape)} and {tuple(detected.shape)}")
    B, K, _ = projected.shape
    if conf.shape != (B, K):
        raise ValueError(f"joint_loss: conf must be (B, K) = {(B, K)}, got {tuple(conf.shape)}")
    weights = torch.as_tensor(weights, dtype=projected.dtype, device=projected.device)
    if weights.shape not in ((K,), (B, K)):
        raise ValueError(f"joint_loss: weights must be (K,) or (B, K), got {tuple(weights.shape)}")
    if valid is not None:
        valid = torch.as_tensor(valid, device=projected.device).to(torch.bool)
        weights = weights * valid.to(weights.dtype)
    gamma = weights.expand(B, K)
    w = gamma * conf.to(projected.dtype)
    active = w != 0
    # inactive joints: residual 0 (a NaN detection or projection there gives no NaN value or gradient)
    residual = projected - detected.to(projected.dtype)
    residual = torch.where(active[..., None], residual, torch.zeros_like(residual))
    per_joint = gmof(residual, sigma).sum(-1)  # (B, K)
    count = (gamma != 0).sum(-1).clamp(min=1).to(projected.dtype)
    return (w * per_joint).sum(-1) / count


def _check_pair(a: torch.Tensor, b: torch.Tensor, what: str) -> None:
    if a.shape != b.shape or a.ndim < 1:
        raise ValueError(f"{what}: expected two tensors of the same shape (B, ...), got {tuple(a.shape)} and {tuple(b.shape)}")


def latent_prior_loss(z, pose: torch.Tensor, regressor_pose: torch.Tensor, lam_z: float, sigma: float) -> torch.Tensor:
    """Latent prior ``ρ(θ − θ̂) + λ_ζ ‖ζ‖²`` per frame (L_bprior / L_hprior).

    Parameters
    ----------
    z : (B, L) tensor or None
        The prior's latent code (ζ body, ε per hand); None drops the latent part.
    pose : (B, J, 3) tensor
        Decoded pose θ, axis-angle radians (any trailing shape is summed over).
    regressor_pose : (B, J, 3) tensor
        The regressor's pose θ̂ (the init supervision).
    lam_z : float
        λ_ζ, weight of the squared latent norm.
    sigma : float
        Geman-McClure scale in radians (per axis-angle component).

    Returns
    -------
    (B,) tensor: Σ over components of ρ(θ − θ̂), plus λ_ζ Σ_l z_l². For both hands call once
    per hand and add, or concatenate the hands' poses and latents.
    """
    _check_pair(pose, regressor_pose, "latent_prior_loss")
    loss = gmof(pose - regressor_pose.to(pose.dtype), sigma).flatten(1).sum(-1)
    if z is not None:
        if z.ndim != 2 or z.shape[0] != pose.shape[0]:
            raise ValueError(f"latent_prior_loss: z must be (B, L) with B = {pose.shape[0]}, got {tuple(z.shape)}")
        loss = loss + lam_z * z.to(loss.dtype).square().sum(-1)
    return loss


def temporal_loss(pose: torch.Tensor, previous: torch.Tensor, sigma: float) -> torch.Tensor:
    """Temporal term ``ρ(θ − θ_prev)`` per frame (L_temp).

    Parameters
    ----------
    pose : (B, J, 3) tensor
        Current poses θ (axis-angle radians; any trailing shape is summed over).
    previous : (B, J, 3) tensor
        The reference θ_prev of each frame (e.g. :func:`previous_frames`). Gradients flow into it
        too; pass ``previous.detach()`` for a fixed reference (the released code's sequential fit).
    sigma : float
        Geman-McClure scale in radians (per component).

    Returns
    -------
    (B,) tensor.
    """
    _check_pair(pose, previous, "temporal_loss")
    return gmof(pose - previous.to(pose.dtype), sigma).flatten(1).sum(-1)


def previous_frames(pose: torch.Tensor, first: torch.Tensor) -> torch.Tensor:
    """The previous-frame reference of a clip: ``(T, ...)`` poses -> ``(T, ...)`` with row 0 =
    ``first`` (the regressor's pose of frame 0) and row t = ``pose[t - 1]``."""
    if first.shape != pose.shape[1:]:
        raise ValueError(f"previous_frames: first must have shape {tuple(pose.shape[1:])}, got {tuple(first.shape)}")
    return torch.cat([first.to(pose)[None], pose[:-1]], dim=0)


@cache
def _default_limits(kind: str):
    return load_body_limits() if kind == "body" else load_hand_limits()


def body_biomech_loss(body_pose: torch.Tensor | None, frames: BodyFrames, limits=None, mode: str = "squared",
                      rotmat: torch.Tensor | None = None) -> torch.Tensor:
    """Body bio-mechanical term (paper eq. 8) per frame: ``body_pose (B, 21, 3)`` -> ``(B,)``.

    The six arm joints' angles (:func:`~dexavatar.anatomy.body_pose_to_angles` in ``frames``)
    against ``limits`` (default: the released table); ``mode`` "squared" (paper) or
    "linear_mean" (released code), see :func:`~dexavatar.anatomy.biomech_penalty`. Radians.
    ``rotmat (B, 21, 3, 3)``: the pose's rotation matrices, when the caller holds them (the fit):
    the angles are then read off them (:func:`~dexavatar.anatomy.body_rotmat_to_angles`; the
    same angles, cheaper) and ``body_pose`` is not used.
    """
    limits = _default_limits("body") if limits is None else limits
    angles = body_pose_to_angles(body_pose, frames) if rotmat is None else body_rotmat_to_angles(rotmat, frames)
    return biomech_penalty(angles, limits, mode=mode, reduce="none")


def hand_biomech_loss(hand_pose: torch.Tensor, side: str, frames: HandFrames, limits=None,
                      mode: str = "squared") -> torch.Tensor:
    """Hand bio-mechanical term per frame: one hand's pose ``(B, 15, 3)`` -> ``(B,)``.

    ``side`` "left" / "right"; angles from :func:`~dexavatar.anatomy.hand_pose_to_angles`,
    ``limits`` default: the kit table. Call once per hand and add.
    """
    limits = _default_limits("hand") if limits is None else limits
    return biomech_penalty(hand_pose_to_angles(hand_pose, side, frames), limits, mode=mode, reduce="none")


def hands_biomech_loss(left_pose: torch.Tensor | None, right_pose: torch.Tensor | None, frames: HandFrames,
                       limits=None, mode: str = "squared", rotmats: tuple | None = None) -> torch.Tensor:
    """Both hands' bio-mechanical terms summed, ``(B, 15, 3)`` each -> ``(B,)``: the same numbers
    as ``hand_biomech_loss(left, "left", ...) + hand_biomech_loss(right, "right", ...)``, in one
    pass (:func:`~dexavatar.anatomy.frames.hands_pose_to_angles`). ``rotmats``: the two poses'
    rotation matrices ``(left, right)``, ``(B, 15, 3, 3)`` each, when the caller holds them (as
    :func:`body_biomech_loss`'s ``rotmat``; the poses are then not used)."""
    limits = _default_limits("hand") if limits is None else limits
    angles = (hands_pose_to_angles(left_pose, right_pose, frames) if rotmats is None
              else hands_rotmat_to_angles(*rotmats, frames))
    per_side = biomech_penalty(angles, limits, mode=mode, reduce="none")
    return per_side[0] + per_side[1]


def model_keypoints_2d(keypoints: torch.Tensor, camera) -> tuple[torch.Tensor, torch.Tensor]:
    """Project the model's keypoints into the COCO-WholeBody layout.

    Parameters
    ----------
    keypoints : (B, 76, 3) tensor
        ``BodyOutput.keypoints``, world metres.
    camera : PinholeCamera

    Returns
    -------
    projected : (B, 133, 2) tensor
        Pixels; the 68 face entries (23-90), which the model does not provide, are 0.
    valid : (133,) bool tensor
        False for the entries the model does not provide (pass it to :func:`joint_loss`).
    """
    if keypoints.ndim != 3 or keypoints.shape[-2:] != (76, 3):
        raise ValueError(f"model_keypoints_2d: keypoints must be (B, 76, 3), got {tuple(keypoints.shape)}")
    pixels = project(keypoints, camera)  # project all 76, then gather: no division at dummy points
    out, valid = select(pixels, COCO_WHOLEBODY)
    return out, torch.as_tensor(valid, device=keypoints.device)
