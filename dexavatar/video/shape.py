"""One body shape for a whole clip: the signer's proportions, fitted jointly over every frame.

The paper's fit keeps the shape (``betas``) at the regressor's estimate and its presets never free
it; the regressor-free video path would otherwise keep it at the mean. :func:`fit_clip_shape`
estimates one ``betas`` (10,) for the clip, jointly with each frame's translation (the camera
depth: the torso initialisation puts the body at the depth where a mean-shaped body's shoulders
have the detected width) and the body pose (held near the initialisation), on the body keypoints
(COCO-WholeBody 0-16: head points, shoulders, elbows, wrists, hips, knees, ankles; those with
confidence > ``min_conf``), all frames in one LBFGS problem:

    E = mean_j conf_j * rho(|proj(X_j) - x_j|)  +  shape_weight * |betas|^2
        + pose_weight * mean_t |theta_t - theta_t^init|^2

with ``rho`` the Geman-McClure function of scale ``sigma_px`` (in px^2 near 0), ``shape_weight``
in px^2 per unit beta^2 and ``pose_weight`` in px^2 per rad^2, both scaled with the image
height (defaults: a beta of 1 costs what a mean error of 1 % of the image height costs; an
axis-angle change of 1 rad what 3 % costs). A monocular view fixes proportions, not absolute
size: a body twice as large twice as far projects the same, so "taller" here means taller for the
same shoulder width, which is how the torso initialisation fixes the depth.

Used by :func:`dexavatar.video.fit_video.fit_video` (``fit_shape``) between the initialisation and
the fit; the fit then holds these ``betas`` (none of the method presets frees them).
"""
from __future__ import annotations

import time

import numpy as np
import torch

from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
from dexavatar.camera import project

__all__ = ["fit_clip_shape", "SHAPE_POINTS", "model_height"]

#: COCO-WholeBody body points used for the shape (0-16)
SHAPE_POINTS = tuple(range(17))


def model_height(body_model, betas) -> float:
    """Height (m) of the model in the rest pose with ``betas`` (top to bottom vertex)."""
    ref = body_model.v_template
    b = torch.as_tensor(np.asarray(betas, np.float64).reshape(1, -1), dtype=ref.dtype)
    with torch.no_grad():
        v = body_model(body_pose=torch.zeros(1, 21, 3, dtype=ref.dtype), betas=b).vertices[0, :, 1]
    return float(v.max() - v.min())


def fit_clip_shape(keypoints, init: dict, camera, body_model, iterations: int = 60, min_conf: float = 0.3,
                   sigma_px: float = 100.0, shape_weight: float | None = None, pose_weight: float | None = None,
                   num_betas: int = 10) -> tuple[np.ndarray, dict, dict]:
    """Fit one ``betas`` for the clip with per-frame translation and body pose (module doc).

    Parameters
    ----------
    keypoints : Keypoints2D
        COCO-WholeBody detections (T frames).
    init : dict
        The initialisation (``global_orient`` (T, 3) held, ``transl`` (T, 3), ``body_pose``
        (T, 21, 3), hand poses, ``betas`` the start).
    camera : PinholeCamera
    body_model : BodyModel
    iterations : int
        LBFGS iterations (one problem over all frames).
    min_conf, sigma_px : float
        Points used, and the robust function's scale.
    shape_weight, pose_weight : float, optional
        px^2 per unit beta^2 / per rad^2; default ``(0.01 H)^2`` and ``(0.03 H)^2``.

    Returns
    -------
    betas : (10,) float32
    updated : dict
        ``transl`` (T, 3) and ``body_pose`` (T, 21, 3) after the joint fit.
    info : dict
        ``error_px_before`` / ``error_px_after`` (mean over the points used), ``height_m`` of the
        mean shape and of the fitted one, ``betas``, the weights, ``iterations``, ``seconds``.
    """
    t0 = time.perf_counter()
    dtype = body_model.v_template.dtype
    H = float(camera.height)
    shape_weight = (0.01 * H) ** 2 if shape_weight is None else float(shape_weight)
    pose_weight = (0.03 * H) ** 2 if pose_weight is None else float(pose_weight)
    idx = list(SHAPE_POINTS)
    kp = torch.as_tensor(np.nan_to_num(keypoints.xy[:, idx]), dtype=dtype)
    conf = torch.as_tensor(keypoints.conf[:, idx], dtype=dtype)
    _, valid = select(torch.zeros(1, 76, 3), COCO_WHOLEBODY)
    w = conf * (conf > min_conf) * torch.as_tensor(valid[idx], dtype=dtype)[None]
    if float(w.sum()) <= 0:
        raise ValueError("fit_clip_shape: no body keypoint above the confidence threshold")
    T = kp.shape[0]
    orient = torch.as_tensor(np.asarray(init["global_orient"]), dtype=dtype)
    pose0 = torch.as_tensor(np.asarray(init["body_pose"]), dtype=dtype).reshape(T, 21, 3)
    hands = {k: torch.as_tensor(np.asarray(init[k]), dtype=dtype) for k in ("left_hand_pose", "right_hand_pose")}
    b0 = np.zeros(num_betas, np.float64)
    start = np.asarray(init.get("betas", b0), np.float64).reshape(-1)[:num_betas]
    b0[:len(start)] = start
    betas = torch.as_tensor(b0, dtype=dtype).clone().requires_grad_(True)
    transl = torch.as_tensor(np.asarray(init["transl"]), dtype=dtype).clone().requires_grad_(True)
    pose = pose0.clone().requires_grad_(True)
    s2 = float(sigma_px) ** 2

    def data_err(b, tr, th):
        out = body_model(global_orient=orient, body_pose=th, betas=b[None].expand(T, -1), transl=tr,
                         vertices=False, **hands)
        uv, _ = select(project(out.keypoints, camera), COCO_WHOLEBODY)
        return (uv[:, idx] - kp).norm(dim=-1)

    def closure():
        opt.zero_grad()
        r = data_err(betas, transl, pose)
        rho = s2 * r.square() / (r.square() + s2)
        loss = (w * rho).sum() / w.sum() + shape_weight * betas.square().sum() \
            + pose_weight * (pose - pose0).square().sum(dim=(1, 2)).mean()
        loss.backward()
        return loss

    with torch.no_grad():
        before = float((w * data_err(betas, transl, pose)).sum() / w.sum())
    opt = torch.optim.LBFGS([betas, transl, pose], lr=1.0, max_iter=int(iterations), line_search_fn="strong_wolfe",
                            tolerance_grad=1e-9, tolerance_change=1e-12)
    try:
        opt.step(closure)
    except (RuntimeError, ValueError):
        pass
    ok = bool(torch.isfinite(betas).all() and torch.isfinite(transl).all() and torch.isfinite(pose).all())
    if not ok:  # keep the start
        betas, transl, pose = torch.as_tensor(b0, dtype=dtype), torch.as_tensor(np.asarray(init["transl"]), dtype=dtype), pose0
    with torch.no_grad():
        after = float((w * data_err(betas, transl, pose)).sum() / w.sum())
    out_betas = betas.detach().numpy().astype(np.float32)
    info = {"error_px_before": round(before, 3), "error_px_after": round(after, 3),
            "height_m_mean_shape": round(model_height(body_model, np.zeros(num_betas)), 4),
            "height_m": round(model_height(body_model, out_betas), 4),
            "betas": [round(float(x), 4) for x in out_betas], "shape_weight": shape_weight, "pose_weight": pose_weight,
            "sigma_px": float(sigma_px), "iterations": int(iterations), "finite": ok,
            "seconds": round(time.perf_counter() - t0, 3)}
    updated = {"transl": transl.detach().numpy().astype(np.float32),
               "body_pose": pose.detach().numpy().astype(np.float32)}
    return out_betas, updated, info
