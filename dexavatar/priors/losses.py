"""The six-term training loss of the priors (paper §3.3; docs/conventions.md, "Priors").

``L = c1 KL + c2 recon + c3 mesh + c4 orth + c5 L2(weights) + c6 biomech``
(the biomech term only when ``config.use_biomech``, i.e. the f+bio variant; it is still
computed, without gradient, for the training logs of the other variants).

Every term is a scalar averaged over the batch (B). Definitions and the kit's choices where the
paper gives only the name:

===========  ================================================================================
KL           ``KL(q(z|x) || N(0, I))`` summed over the latent dims, mean over the batch.
recon        axis-angle ``|| θ̂ - θ ||²`` summed over joints and components, mean over the batch.
             Targets are canonical axis-angle (norm <= π, :func:`canonical_rotvec`), as the
             decoder's output is.
mesh         squared vertex distance through the body model, **in cm²** (metres x 100),
             mean over the vertex subset and the batch. The unit is the kit's choice: per-vertex
             errors of ~1 cm then weigh like the recon term, which the paper's equal weights
             c2 = c3 = 0.999 suggest. The subset (:func:`mesh_vertex_ids`): body / generic prior,
             a seeded sample of ``mesh_vertices`` (600) of all vertices; hand prior, the
             right-hand region (``vertex_regions(model)["RHand"]``; hands are in the right-hand
             convention), seeded-subsampled to ``mesh_vertices`` when larger (the open model's hand
             has 1603 vertices, MANO's 778). Only the prior's own joints move (body_pose for the
             body, right_hand_pose for the hand); everything else stays at rest, so hand
             vertices are wrist-relative automatically.
orth         on the decoder's *raw* 6D output (a1, a2 per joint, before Gram-Schmidt):
             ``M = [a1, a2, a1 x a2]`` (columns), ``|| M^T M - I ||_F²`` summed over joints, mean
             over the batch. After Gram-Schmidt ``R̂ R̂^T = I`` holds by construction, so the term
             must read the raw output to mean anything. ``M^T M`` has entries ``|a1|², |a2|²,
             a1·a2`` and ``|a1 x a2|²``, so the term is zero exactly when a1, a2 are orthonormal
             and positive otherwise. Gram-Schmidt ignores the scale of a1 and the a1-component of
             a2, so recon / mesh leave those directions free; this term pins them, keeping the
             6D output away from the ill-conditioned |a1| -> 0, a1 ∥ a2 region.
L2           sum of squares of every Linear layer's weight matrix (not biases, not batch-norm).
biomech      paper eq. 8 (:func:`~dexavatar.anatomy.biomech_penalty`, squared hinge in rad²,
             summed over joints and axes, mean over the batch) on the decoded pose's anatomical
             angles: body prior, the six arm joints (:func:`~dexavatar.anatomy.body_pose_to_angles`,
             ``load_body_limits(config.limits)``); hand prior, the 15 joints as (twist, splay,
             bend) of a right hand (``load_hand_limits(config.limits)``).
===========  ================================================================================
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import roma
import torch
from torch import nn

from dexavatar.anatomy import (
    biomech_penalty,
    body_frames,
    body_pose_to_angles,
    hand_frames,
    hand_pose_to_angles,
    load_body_limits,
    load_hand_limits,
)
from dexavatar.body_model.regions import vertex_regions
from dexavatar.priors.models import PriorConfig

__all__ = [
    "PRIOR_TERMS", "MESH_UNIT", "LossContext", "loss_context", "mesh_vertex_ids", "pose_key", "skin",
    "canonical_rotvec", "kl_term", "recon_term", "mesh_term", "orth_term", "weight_l2_term",
    "biomech_term", "prior_loss",
]

PRIOR_TERMS = ("kl", "recon", "mesh", "orth", "l2", "biomech")  # in the order of c1..c6
MESH_UNIT = 100.0  # metres -> centimetres for the mesh term


# ------------------------------------------------------------------------------------------
# what the loss needs from the body model (built once per training run)
# ------------------------------------------------------------------------------------------
@dataclass
class LossContext:
    """Body-model data the loss needs: the pose parameter the prior drives, the mesh vertex
    subset ``vertex_ids (K,)``, the anatomical frames and the limit table of the biomech term."""

    kind: str
    pose_key: str
    vertex_ids: torch.Tensor
    frames: object
    limits: object
    biomech_mode: str = "squared"


def pose_key(kind: str) -> str:
    """The body-model parameter a prior's pose is: ``body_pose`` or ``right_hand_pose``."""
    return "right_hand_pose" if kind == "hand" else "body_pose"


def mesh_vertex_ids(body_model, kind: str, num: int = 600, seed: int = 0) -> torch.Tensor:
    """Vertex ids ``(K,)`` (sorted) of the mesh term: a seeded sample of ``num`` vertices of the
    whole body (body / generic) or of the right-hand region (hand); ``num = 0`` or a region no
    larger than ``num``: the whole region."""
    if kind == "hand":
        region = np.flatnonzero(vertex_regions(body_model)["RHand"])
    else:
        region = np.arange(body_model.num_vertices)
    if 0 < num < len(region):
        region = np.sort(np.random.default_rng(seed).choice(region, size=num, replace=False))
    return torch.as_tensor(region, dtype=torch.long)


def loss_context(config: PriorConfig, body_model) -> LossContext:
    """The :class:`LossContext` of ``config`` on ``body_model``."""
    if config.kind == "hand":
        frames, limits = hand_frames(body_model), load_hand_limits(config.limits)
    else:
        frames, limits = body_frames(body_model), load_body_limits(config.limits)
    return LossContext(config.kind, pose_key(config.kind),
                       mesh_vertex_ids(body_model, config.kind, config.mesh_vertices, config.mesh_seed),
                       frames, limits, config.biomech_mode)


def skin(body_model, pose: torch.Tensor, context: LossContext) -> torch.Tensor:
    """Vertices ``(B, K, 3)`` (metres) of the subset for ``pose (B, J, 3)`` driving ``context.pose_key``."""
    pose = pose.to(body_model.v_template.dtype)
    return body_model(**{context.pose_key: pose}, vertices=context.vertex_ids).vertices


def canonical_rotvec(pose) -> torch.Tensor:
    """Axis-angle ``(..., 3)`` with norm <= π (the same rotation; what the decoder emits)."""
    pose = torch.as_tensor(pose)
    return roma.rotmat_to_rotvec(roma.rotvec_to_rotmat(pose.double())).to(pose.dtype)


# ------------------------------------------------------------------------------------------
# the terms
# ------------------------------------------------------------------------------------------
def kl_term(q_z: torch.distributions.Normal) -> torch.Tensor:
    """``KL(q || N(0, I))`` for a diagonal Normal ``(B, L)``: sum over L, mean over B."""
    mean, scale = q_z.loc, q_z.scale
    kl = 0.5 * (mean.square() + scale.square() - 1.0) - torch.log(scale)
    return kl.sum(-1).mean()


def recon_term(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``pred, target (B, J, 3)`` axis-angle -> squared L2 summed over (J, 3), mean over B."""
    return (pred - target.to(pred)).square().sum(dim=(-1, -2)).mean()


def mesh_term(pred_vertices: torch.Tensor, target_vertices: torch.Tensor) -> torch.Tensor:
    """``(B, K, 3)`` metres -> squared vertex distance in cm², mean over K and B."""
    d = (pred_vertices - target_vertices.to(pred_vertices)) * MESH_UNIT
    return d.square().sum(-1).mean()


def orth_term(raw6d: torch.Tensor) -> torch.Tensor:
    """``raw6d (B, J, 3, 2)`` -> ``|| M^T M - I ||_F²`` with ``M = [a1, a2, a1 x a2]``, summed over
    J, mean over B (zero exactly for orthonormal a1, a2; see the module doc)."""
    a1, a2 = raw6d[..., 0], raw6d[..., 1]
    M = torch.stack([a1, a2, torch.linalg.cross(a1, a2, dim=-1)], dim=-1)  # (B, J, 3, 3)
    eye = torch.eye(3, dtype=M.dtype, device=M.device)
    G = M.transpose(-1, -2) @ M
    return (G - eye).square().sum(dim=(-1, -2)).sum(-1).mean()


def weight_l2_term(model: nn.Module) -> torch.Tensor:
    """Sum of squares of the weight matrices of every ``nn.Linear`` of ``model``."""
    total = None
    for m in model.modules():
        if isinstance(m, nn.Linear):
            s = m.weight.square().sum()
            total = s if total is None else total + s
    if total is None:
        return torch.zeros(())
    return total


def biomech_term(pose: torch.Tensor, context: LossContext) -> torch.Tensor:
    """Paper eq. 8 on the anatomical angles of ``pose (B, J, 3)``, mean over B (see the module doc)."""
    if context.kind == "hand":
        angles = hand_pose_to_angles(pose, "right", context.frames)
    else:
        angles = body_pose_to_angles(pose, context.frames)
    return biomech_penalty(angles, context.limits, mode=context.biomech_mode, reduce="mean")


def prior_loss(model, batch: torch.Tensor, config: PriorConfig, body_model, context: LossContext | None = None,
               target_vertices: torch.Tensor | None = None, sample: bool = True) -> tuple[torch.Tensor, dict]:
    """The weighted loss of ``model`` on ``batch (B, J, 3)`` (canonical axis-angle).

    ``context``: :func:`loss_context` (built when None; build it once per run). ``target_vertices
    (B, K, 3)``: the batch's subset vertices (skinned here, without gradient, when None).
    ``sample``: reparameterised z (training) or the posterior mean (deterministic evaluation).
    Returns ``(total, terms)``: ``terms`` holds the six unweighted terms (:data:`PRIOR_TERMS`) and
    ``total`` as detached scalars.
    """
    if context is None:
        context = loss_context(config, body_model)
    batch = torch.as_tensor(batch, dtype=next(model.parameters()).dtype)
    out = model(batch, sample=sample)
    if target_vertices is None:
        with torch.no_grad():
            target_vertices = skin(body_model, batch, context)
    pred_vertices = skin(body_model, out["pose"], context)
    terms = {
        "kl": kl_term(out["q_z"]),
        "recon": recon_term(out["pose"], batch),
        "mesh": mesh_term(pred_vertices, target_vertices),
        "orth": orth_term(out["raw6d"]),
        "l2": weight_l2_term(model),
    }
    if config.use_biomech:
        terms["biomech"] = biomech_term(out["pose"], context)
    else:
        with torch.no_grad():
            terms["biomech"] = biomech_term(out["pose"].detach(), context)
    c = dict(zip(PRIOR_TERMS, config.weights))
    total = sum(c[k] * terms[k] for k in PRIOR_TERMS if k != "biomech")
    if config.use_biomech:
        total = total + c["biomech"] * terms["biomech"]
    logged = {k: v.detach() for k, v in terms.items()}
    logged["total"] = total.detach()
    return total, logged
