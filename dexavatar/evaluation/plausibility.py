"""Plausibility beside accuracy: what the paper claims besides TR-V2V (bio-mechanically valid arms
and hands, no interpenetration, smooth motion), measured on fitted sequences.

Per sign (:func:`sign_plausibility`; the frame-level rules below), then pooled over signs with
the tables' bootstrap (:func:`plausibility_cells`):

- **body violation**: share of frames with an arm joint (shoulders, elbows, wrists) more than
  ``tolerance`` degrees outside the released body bounds (the body filter's joint rules,
  :func:`~dexavatar.anatomy.filter_body`; the signer-space rules are not joint limits);
- **hand violation**: share of frames with a finger joint more than ``tolerance`` degrees outside
  the hand table (the rectifier's judgement), over the hands the evaluation protocol scores (a
  one-handed sign: its dominant hand only);
- **penetration**: share of frames with a colliding triangle pair between non-adjacent body parts
  (the pairs L_pen detects, :class:`~dexavatar.fitting.collision.PenetrationTerm`), and the mean
  share of the mesh's vertices on such triangles (**penetrating vertices**);
- **jitter**: mean acceleration of the 55 joints, ``|j[t+1] - 2 j[t] + j[t-1]|`` in mm per
  frame², over the sign's inner frames (the ground truth's own is the reference: signing moves).

``tolerance`` (default 1 degree) keeps fits resting on a bound (the biomech term's optimum) from
counting as violations through rounding.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import torch

from dexavatar.anatomy import (
    body_frames,
    closest_euler,
    filter_body,
    hand_frames,
    hand_pose_to_angles,
    load_body_limits,
    load_hand_limits,
    violations,
)
from dexavatar.evaluation.bootstrap import bootstrap_seeds_signs
from dexavatar.fitting.collision import PenetrationTerm

__all__ = ["PLAUSIBILITY_METRICS", "PLAUSIBILITY_TOLERANCE_DEG", "body_violation_frames", "hand_violation_frames",
           "penetration_frames", "joint_acceleration", "sign_plausibility", "plausibility_cells", "Plausibility"]

#: metric -> (per-sign column, its count column, what it is)
PLAUSIBILITY_METRICS = {
    "body_violation": ("frames", "share of frames with an arm joint outside the released body bounds"),
    "hand_violation": ("frames", "share of frames with a scored hand's joint outside the hand table"),
    "penetration": ("frames", "share of frames with a colliding triangle pair of non-adjacent parts"),
    "penetrating_vertices": ("frames", "mean share of vertices on colliding triangles"),
    "jitter": ("accel_frames", "mean joint acceleration (mm / frame^2)"),
}
PLAUSIBILITY_TOLERANCE_DEG = 1.0


def body_violation_frames(body_pose, frames, limits, tolerance: float = PLAUSIBILITY_TOLERANCE_DEG) -> np.ndarray:
    """``(T,)`` bool: frames of ``body_pose (T, 21, 3)`` with an arm joint more than ``tolerance``
    degrees outside ``limits`` (the filter's ``<joint>.<axis>`` rules)."""
    res = filter_body(torch.as_tensor(np.asarray(body_pose, np.float64)), frames, limits)
    excess = violations(torch.as_tensor(res.angles), limits, tolerance=tolerance).numpy() != 0.0
    return excess.any(axis=(-1, -2))


def hand_violation_frames(hand_pose, side: str, frames, limits,
                          tolerance: float = PLAUSIBILITY_TOLERANCE_DEG) -> np.ndarray:
    """``(T,)`` bool: frames of one hand's ``(T, 15, 3)`` pose with a joint more than ``tolerance``
    degrees outside the hand table ``limits`` (of its two Euler triples the closer one)."""
    angles = hand_pose_to_angles(torch.as_tensor(np.asarray(hand_pose, np.float64)), side, frames)
    excess = violations(closest_euler(angles.double(), limits), limits, tolerance=tolerance).numpy() != 0.0
    return excess.any(axis=(-1, -2))


def penetration_frames(vertices, term: PenetrationTerm) -> tuple[np.ndarray, np.ndarray]:
    """Per frame of ``vertices (T, V, 3)``: whether a colliding triangle pair of the term's part
    pairs exists, and the share of the ``V`` vertices on colliding triangles."""
    v = np.asarray(vertices, np.float64)
    any_pair, share = np.zeros(len(v), bool), np.zeros(len(v))
    for t, pairs in enumerate(term.detect(v)):
        if len(pairs):
            any_pair[t] = True
            share[t] = len(np.unique(term.faces[np.asarray(pairs).reshape(-1)])) / v.shape[1]
    return any_pair, share


def joint_acceleration(joints) -> np.ndarray:
    """``(T - 2,)`` mean over joints of ``|j[t+1] - 2 j[t] + j[t-1]|`` in mm per frame² of
    ``joints (T, J, 3)`` in metres (empty for fewer than 3 frames)."""
    j = np.asarray(joints, np.float64)
    if len(j) < 3:
        return np.zeros(0)
    return 1000.0 * np.linalg.norm(j[2:] - 2.0 * j[1:-1] + j[:-2], axis=-1).mean(axis=-1)


class Plausibility:
    """The frames, tables and collision term of one body model, reused for every sign:
    ``Plausibility(model)(params, one_handed, dominant)`` -> :func:`sign_plausibility`'s dict."""

    def __init__(self, body_model, body_limits: str = "released", hand_limits: str = "kit",
                 tolerance: float = PLAUSIBILITY_TOLERANCE_DEG):
        self.model = body_model
        self.bf, self.hf = body_frames(body_model), hand_frames(body_model)
        self.bl, self.hl = load_body_limits(body_limits), load_hand_limits(hand_limits)
        self.term = PenetrationTerm(body_model, max_pairs=None)
        self.tolerance = float(tolerance)

    @torch.no_grad()
    def __call__(self, params: dict, one_handed: bool = False, dominant: str = "right") -> dict:
        return sign_plausibility(params, self, one_handed, dominant)


def _forward(params: dict, model) -> tuple[np.ndarray, np.ndarray]:
    dtype = model.v_template.dtype
    T = int(np.asarray(params["body_pose"]).shape[0])
    p = {k: torch.as_tensor(np.asarray(params[k]), dtype=dtype).reshape(T, -1, 3) if k.endswith("pose") else
         torch.as_tensor(np.asarray(params[k]), dtype=dtype).reshape(T, 3)
         for k in ("global_orient", "transl", "body_pose", "left_hand_pose", "right_hand_pose") if k in params}
    betas = np.asarray(params["betas"])
    p["betas"] = torch.as_tensor(np.broadcast_to(betas, (T, betas.shape[-1])).copy(), dtype=dtype)
    out = model(**p)
    return out.vertices.numpy(), out.joints.numpy()


def sign_plausibility(params: dict, ctx: Plausibility, one_handed: bool = False, dominant: str = "right") -> dict:
    """The plausibility of one fitted (or true) sign: ``params`` as
    :attr:`~dexavatar.fitting.fit.FitResult.params`; ``ctx`` a :class:`Plausibility`. Returns the
    per-sign values of :data:`PLAUSIBILITY_METRICS` and their counts ``frames`` / ``accel_frames``."""
    body = np.asarray(params["body_pose"], np.float64).reshape(-1, 21, 3)
    T = len(body)
    bv = body_violation_frames(body, ctx.bf, ctx.bl, ctx.tolerance)
    sides = [dominant] if one_handed else ["left", "right"]
    hv = np.zeros(T, bool)
    for side in sides:
        hp = params.get(f"{side}_hand_pose")
        if hp is not None:
            hv |= hand_violation_frames(np.asarray(hp).reshape(T, 15, 3), side, ctx.hf, ctx.hl, ctx.tolerance)
    verts, joints = _forward(params, ctx.model)
    pen, share = penetration_frames(verts, ctx.term)
    acc = joint_acceleration(joints)
    return {"body_violation": float(bv.mean()), "hand_violation": float(hv.mean()), "penetration": float(pen.mean()),
            "penetrating_vertices": float(share.mean()), "jitter": float(acc.mean()) if len(acc) else math.nan,
            "frames": T, "accel_frames": int(len(acc))}


def plausibility_cells(per_sign: pd.DataFrame, **kw) -> dict:
    """``{metric: (pooled, lo, hi)}`` of a per-sign plausibility table of one method (rows: signs,
    or (seed, sign) with a ``seed`` column): frame-weighted pooled values and the bootstrap
    interval over signs (two-level over seeds and signs where there are several seeds)."""
    d = per_sign if "seed" in per_sign else per_sign.assign(seed=0)
    seeds = sorted({int(k) for k in d["seed"]})
    out = {}
    for metric, (count, _) in PLAUSIBILITY_METRICS.items():
        m = np.stack([d[d["seed"].astype(int) == k][metric].to_numpy(np.float64) for k in seeds])
        n = np.stack([d[d["seed"].astype(int) == k][count].to_numpy(np.float64) for k in seeds])
        out[metric] = bootstrap_seeds_signs(m, n, **kw)
    return out
