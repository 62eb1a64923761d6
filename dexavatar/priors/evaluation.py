"""Prior quality (paper §4, Supp Tables S1 / S2): MPJPE / MPVPE of reconstructions on DEV and TEST,
and how often samples from the prior break the joint limits.

Reconstruction uses the posterior MEAN (``decode(encode(x).mean)``), the deterministic
reconstruction. Errors are measured through the body model with everything but the prior's own
joints at rest (zero global orientation, shape and translation):

- body / generic prior (``body_pose``): MPJPE over the 22 SMPL body joints 0-21 (pelvis to
  wrists, the skeleton VPoser's evaluation uses), MPVPE over all vertices;
- hand prior (``right_hand_pose``, hands in the right-hand convention): MPJPE over the hand's
  15 joints (40-54), MPVPE over the right-hand region's vertices
  (``vertex_regions(model)["RHand"]``). The wrist stays put, so both are wrist-relative.

Millimetres. :func:`skin_targets` computes the ground-truth side once, so sweeps over many
priors on the same data pay for it once (pass ``targets=``).
"""
from __future__ import annotations

import numpy as np
import torch

from dexavatar.anatomy import (
    body_frames,
    body_pose_to_angles,
    closest_euler,
    hand_frames,
    hand_pose_to_angles,
    load_body_limits,
    load_hand_limits,
    violations,
)
from dexavatar.body_model.regions import vertex_regions
from dexavatar.priors.data import prior_dataset
from dexavatar.priors.losses import pose_key

__all__ = ["BODY_EVAL_JOINTS", "HAND_EVAL_JOINTS", "eval_vertex_ids", "skin_targets", "reconstruction_errors",
           "sample_violation_rate", "evaluate_prior", "eval_targets", "latent_sq_norm", "mean_pose",
           "decode_zero_distance", "latent_calibration"]

BODY_EVAL_JOINTS = tuple(range(22))
HAND_EVAL_JOINTS = tuple(range(40, 55))


def _joints(kind: str) -> list[int]:
    return list(HAND_EVAL_JOINTS if kind == "hand" else BODY_EVAL_JOINTS)


def eval_vertex_ids(body_model, kind: str) -> torch.Tensor | None:
    """The MPVPE vertices: the right-hand region (hand), None = all vertices (body / generic)."""
    if kind != "hand":
        return None

    return torch.as_tensor(np.flatnonzero(vertex_regions(body_model)["RHand"]), dtype=torch.long)


def _skin(body_model, poses: torch.Tensor, kind: str, ids, batch_size: int) -> dict:
    joints, verts = [], []
    sel = _joints(kind)
    with torch.no_grad():
        for a in range(0, len(poses), batch_size):
            p = poses[a:a + batch_size].to(body_model.v_template.dtype)
            out = body_model(**{pose_key(kind): p}, vertices=True if ids is None else ids)
            joints.append(out.joints[:, sel])
            verts.append(out.vertices)
    if not joints:
        nv = body_model.num_vertices if ids is None else len(ids)
        z = body_model.v_template.new_zeros
        return {"joints": z(0, len(sel), 3), "vertices": z(0, nv, 3)}
    return {"joints": torch.cat(joints), "vertices": torch.cat(verts)}


def skin_targets(poses, kind: str, body_model, batch_size: int = 256) -> dict:
    """Ground-truth ``joints (N, Je, 3)`` and ``vertices (N, Ve, 3)`` (metres) of ``poses (N, J, 3)``."""
    poses = torch.as_tensor(poses, dtype=torch.float32)
    return _skin(body_model, poses, kind, eval_vertex_ids(body_model, kind), batch_size)


def eval_targets(data: dict, kind: str, body_model, splits=("dev", "test"), batch_size: int = 256) -> dict:
    """:func:`skin_targets` of each split of a :func:`~dexavatar.priors.data.prior_dataset` dict, for
    ``evaluate_prior(..., targets=...)`` (compute once, reuse for every prior trained on the data)."""
    return {s: skin_targets(data[s], kind, body_model, batch_size) for s in splits}


def reconstruction_errors(model, poses, kind: str, body_model, batch_size: int = 256,
                          targets: dict | None = None) -> dict:
    """MPJPE / MPVPE (mm) of ``model``'s posterior-mean reconstructions of ``poses (N, J, 3)``.

    ``kind``: body / generic / hand (what the poses drive; see the module doc). ``targets``:
    :func:`skin_targets` of the same poses (computed when None). Returns
    ``dict(mpjpe_mm, mpvpe_mm, frames)``; NaN errors for zero poses.
    """
    poses = torch.as_tensor(poses, dtype=torch.float32)
    if len(poses) == 0:
        return {"mpjpe_mm": float("nan"), "mpvpe_mm": float("nan"), "frames": 0}
    ids = eval_vertex_ids(body_model, kind)
    if targets is None:
        targets = _skin(body_model, poses, kind, ids, batch_size)
    if len(targets["joints"]) != len(poses):
        raise ValueError(f"targets hold {len(targets['joints'])} frames for {len(poses)} poses")
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            rec = torch.cat([model.reconstruct(poses[a:a + batch_size]) for a in range(0, len(poses), batch_size)])
    finally:
        model.train(was_training)
    pred = _skin(body_model, rec, kind, ids, batch_size)
    mpjpe = (pred["joints"] - targets["joints"]).norm(dim=-1).mean()
    mpvpe = (pred["vertices"] - targets["vertices"]).norm(dim=-1).mean()
    return {"mpjpe_mm": 1000.0 * float(mpjpe), "mpvpe_mm": 1000.0 * float(mpvpe), "frames": int(len(poses))}


def _frames_limits(kind: str, body_model, frames, limits):
    if frames is None:
        frames = hand_frames(body_model) if kind == "hand" else body_frames(body_model)
    if limits is None:
        limits = load_hand_limits() if kind == "hand" else load_body_limits()
    return frames, limits


def sample_violation_rate(model, kind: str, n: int, frames, limits, generator: torch.Generator | None = None,
                          tolerance: float = 0.0) -> float:
    """Share of ``n`` prior samples (z ~ N(0, I)) with any joint out of ``limits`` by more than
    ``tolerance`` degrees (of the two Euler triples of a joint the closer one is judged).

    Body / generic: the six arm joints (``frames`` = :func:`~dexavatar.anatomy.body_frames`, a
    body table); hand: the 15 joints of a right hand (``frames`` = hand frames, a hand table).
    Compares how much of each prior's latent space decodes to anatomically impossible poses.
    """
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            pose = model.sample(int(n), generator=generator)["pose"].double()
    finally:
        model.train(was_training)
    if kind == "hand":
        angles = hand_pose_to_angles(pose, "right", frames)
    else:
        angles = body_pose_to_angles(pose, frames)
    ex = violations(closest_euler(angles, limits), limits, tolerance=tolerance)
    return float((ex != 0).any(dim=-1).any(dim=-1).double().mean())


def evaluate_prior(model, data: dict, kind: str, body_model, splits=("dev", "test"), frames=None, limits=None,
                   n_samples: int = 1000, seed: int = 0, targets: dict | None = None,
                   batch_size: int = 256) -> dict:
    """MPJPE / MPVPE per split and the sample violation rate, as one flat dict:
    ``dev_mpjpe_mm, dev_mpvpe_mm, dev_frames, test_..., sample_violation_rate, samples``.

    ``data``: a :func:`~dexavatar.priors.data.prior_dataset` dict (its DEV / TEST are clean poses);
    ``targets``: per split, :func:`skin_targets` (reused across priors); ``frames`` / ``limits``:
    default to the body model's frames and the default table of the kind.
    """
    out: dict = {}
    for s in splits:
        r = reconstruction_errors(model, data[s], kind, body_model, batch_size=batch_size,
                                  targets=None if targets is None else targets.get(s))
        out |= {f"{s}_{k}": v for k, v in r.items()}
    if n_samples:
        frames, limits = _frames_limits(kind, body_model, frames, limits)
        out["sample_violation_rate"] = sample_violation_rate(
            model, kind, n_samples, frames, limits, generator=torch.Generator().manual_seed(seed))
        out["samples"] = int(n_samples)
    return out


def evaluate_for_report(model, kind: str, data: dict, body_model, profile: str = "quick", corpus_path: str = "",
                        data_profile: dict | None = None, seed: int = 0) -> dict:
    """:func:`evaluate_prior` on the prior's own DEV / TEST, and — for the generic prior — also
    on the sign-language body corpus's clean DEV / TEST (keys prefixed ``sign_``), so that the
    baseline is scored on the same poses as SignBPoser."""
    out = evaluate_prior(model, data, kind, body_model, seed=seed)
    if kind == "generic":
        sign = prior_dataset("body", "f", body_model, profile=profile, corpus_path=corpus_path, **(data_profile or {}))
        out |= {f"sign_{k}": v for k, v in evaluate_prior(model, sign, "generic", body_model, seed=seed).items()}
    return out


# ------------------------------------------------------------------------------------------
# latent calibration (what the fitting weights assume)
# ------------------------------------------------------------------------------------------
@torch.no_grad()
def latent_sq_norm(model, poses, batch_size: int = 1024) -> float:
    """Mean squared norm ``E |μ|²`` of the posterior means of ``poses (N, J, 3)`` (axis-angle).

    SMPLify-X's latent-prior weights (404² in its first stage) assume a latent ~N(0, I), whose
    posterior means have ``E |μ|²`` at most about the latent size ``L`` (``E|μ|² + E Σσ² = L`` when
    the aggregate posterior is N(0, I)). Far above ``L``, ``w² |z|²`` swamps the data term."""
    poses = torch.as_tensor(np.asarray(poses), dtype=next(model.parameters()).dtype)
    if poses.ndim != 3 or poses.shape[-1] != 3 or len(poses) == 0:
        raise ValueError(f"latent_sq_norm: poses must be (N, J, 3) axis-angle with N >= 1, got {tuple(poses.shape)}")
    was = model.training
    model.eval()
    total = 0.0
    for a in range(0, len(poses), batch_size):
        total += float(model.encode(poses[a:a + batch_size]).mean.square().sum())
    model.train(was)
    return total / len(poses)


def mean_pose(poses) -> torch.Tensor:
    """The rotation mean per joint of ``poses (N, J, 3)`` (axis-angle): the mean rotation matrix
    projected onto SO(3) (chordal L2 mean, roma.special_procrustes) -> ``(J, 3)`` axis-angle."""
    import roma

    poses = torch.as_tensor(np.asarray(poses), dtype=torch.float64)
    if poses.ndim != 3 or poses.shape[-1] != 3 or len(poses) == 0:
        raise ValueError(f"mean_pose: poses must be (N, J, 3) axis-angle with N >= 1, got {tuple(poses.shape)}")
    R = roma.rotvec_to_rotmat(poses).mean(0)
    return roma.rotmat_to_rotvec(roma.special_procrustes(R)).float()


@torch.no_grad()
def decode_zero_distance(model, poses, joints=None) -> float:
    """Mean geodesic angle (degrees) between ``decode(0)`` and :func:`mean_pose` of ``poses (N, J, 3)``,
    over ``joints`` (body_pose indices; default all). A latent centred on the data decodes its
    origin near the data's mean pose."""
    import roma

    ref = mean_pose(poses).double()
    was = model.training
    model.eval()
    z0 = torch.zeros(1, model.latent_dim, dtype=next(model.parameters()).dtype)
    dec = model.decode(z0)["pose"][0].double()
    model.train(was)
    d = torch.rad2deg(roma.rotmat_geodesic_distance(roma.rotvec_to_rotmat(dec), roma.rotvec_to_rotmat(ref)))
    idx = list(range(d.shape[0])) if joints is None else list(joints)
    return float(d[idx].mean())


def latent_calibration(model, data: dict, splits=("train", "dev")) -> dict:
    """``mu_sq_<split>`` (:func:`latent_sq_norm`) for each split of ``data`` present,
    ``latent_dim``, and ``decode0_deg`` / ``decode0_shoulders_deg`` (:func:`decode_zero_distance`
    to the TRAIN mean pose; shoulders = body_pose 15, 16) for body-pose priors."""
    out = {"latent_dim": int(model.latent_dim)}
    for s in splits:
        if data.get(s) is not None and len(data[s]):
            out[f"mu_sq_{s}"] = latent_sq_norm(model, data[s])
    train = data.get("train")
    if train is not None and len(train) and np.asarray(train).shape[1] == 21:
        out["decode0_deg"] = decode_zero_distance(model, train)
        out["decode0_shoulders_deg"] = decode_zero_distance(model, train, joints=(15, 16))
    return out
