"""One body shape for a whole clip: the signer's proportions, fitted jointly over every frame.

The paper's fit keeps the shape (``betas``) at the regressor's estimate and its presets never free
it; the regressor-free video path would otherwise keep it at the mean. :func:`fit_clip_shape`
estimates one ``betas`` (10,) for the clip, jointly with each frame's translation (the camera
depth: the torso initialisation puts the body at the depth where a mean-shaped body's shoulders
have the detected width) and the body pose (held near the initialisation), on the body keypoints
(COCO-WholeBody 0-16: head points, shoulders, elbows, wrists, hips, knees, ankles; those with
confidence > ``min_conf``, the hips and legs also >= ``hip_conf`` as in the initialisation, since
detectors guess them below a cropped image: the real ASL clip's hips, 10 px below it, at 0.31-0.54),
all frames in one LBFGS problem, a maximum a posteriori estimate:

    E = n_eff / T * [ sum_{t,j} conf_tj * rho(|proj(X_tj) - x_tj|) / (2 noise_px^2)
                      + sum_t |theta_t - theta_t^init|^2 / (2 pose_sigma^2) ]  +  |betas|^2 / 2

    n_eff = T / (1 + (T - 1) * frame_correlation)

with ``rho`` the Geman-McClure function of scale ``sigma_px`` (r^2 near 0), ``noise_px`` a
keypoint's scatter about the model's joint (:data:`NOISE_SHARE` of the image height, measured),
``pose_sigma`` the spread allowed about the initial pose (rad per axis-angle component) and
``|betas|^2 / 2`` the shape prior the open model's betas are built for (N(0, 1) over its sampled
population, :mod:`dexavatar.body_model.open_model`). A detector's points are not the model's
joints, and most of that offset repeats in every frame (:data:`FRAME_CORRELATION`), so T frames
count as ``n_eff`` independent ones (Kish's design effect): the evidence for the clip's shape
grows with the frames, but towards ``1 / frame_correlation`` frames, not without bound.

Height: a monocular view fixes proportions, not absolute size (a body twice as large twice as
far projects the same); the open model's shape space ties size to proportions, so the height comes
from the proportions the keypoints show: barely in the upper-body framing, better with the legs in
view. The estimate is shrunk towards the mean by the prior, so it ranks signers by height more than
it measures it (figures in docs/decisions.md). The fit then starts from the stage's pose and
translation (the translation was fitted with that pose).

Used by :func:`dexavatar.video.fit_video.fit_video` (``fit_shape``) between the initialisation and
the fit; the fit then holds these ``betas`` (none of the method presets frees them).
"""
from __future__ import annotations

import time

import numpy as np
import torch

from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
from dexavatar.camera import project

__all__ = ["fit_clip_shape", "SHAPE_POINTS", "NOISE_SHARE", "FRAME_CORRELATION", "model_height"]

#: COCO-WholeBody body points used for the shape (0-16)
SHAPE_POINTS = tuple(range(17))
#: default ``noise_px`` as a share of the image height: MediaPipe's body points on the rendered
#: signers of tests/test_real_footage.py (as mp4) lie 4.2-4.5 px per axis (1.5-1.6 % of 288) from
#: the true model's keypoints in the upper-body framing, 3.2-3.6 px (0.8-0.9 % of 384) in the
#: whole-body one
NOISE_SHARE = 0.015
#: default ``frame_correlation``: of that scatter, the part that every frame repeats (the
#: detector's landmarks are not the model's joints: MediaPipe's shoulders sit 13 % inside the mean
#: model's) against the frame-to-frame part, measured 3.3-3.6 vs 2.6-2.7 px (upper body) and
#: 2.7-3.1 vs 1.6-1.9 px (whole body): variance shares 0.61-0.74
FRAME_CORRELATION = 0.7


def model_height(body_model, betas) -> float:
    """Height (m) of the model in the rest pose with ``betas`` (top to bottom vertex)."""
    ref = body_model.v_template
    b = torch.as_tensor(np.asarray(betas, np.float64).reshape(1, -1), dtype=ref.dtype)
    with torch.no_grad():
        v = body_model(body_pose=torch.zeros(1, 21, 3, dtype=ref.dtype), betas=b).vertices[0, :, 1]
    return float(v.max() - v.min())


def fit_clip_shape(keypoints, init: dict, camera, body_model, iterations: int = 300, min_conf: float = 0.3,
                   hip_conf: float = 0.6, sigma_px: float = 100.0, noise_px: float | None = None,
                   frame_correlation: float = FRAME_CORRELATION, pose_sigma: float = 0.13,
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
        LBFGS iterations at most (one problem over all frames; it stops earlier when converged).
    min_conf : float
        Points used: confidence above it.
    hip_conf : float
        Hips, knees and ankles need at least this confidence too (detectors guess them below
        a cropped image; fit_video passes the initialisation's ``hip_conf``).
    sigma_px : float
        The robust function's scale.
    noise_px : float, optional
        A keypoint's scatter (px) about the model's joint; default :data:`NOISE_SHARE` of the
        image height.
    frame_correlation : float
        Share of that scatter's variance common to all frames (module doc).
    pose_sigma : float
        Spread (rad per axis-angle component) of the body pose about the initialisation (module doc).

    Returns
    -------
    betas : (10,) float32
    updated : dict
        ``transl`` (T, 3) and ``body_pose`` (T, 21, 3) after the joint fit.
    info : dict
        ``error_px_before`` / ``error_px_after`` (mean over the points used), ``error_px_mean_shape``
        (the same joint fit with ``betas`` held at the start: what the fitted shape gains), ``height_m``
        of the mean shape and of the fitted one, ``betas``, ``noise_px``, ``frame_correlation``,
        ``effective_frames``, ``pose_sigma``, ``points`` (used, all frames), ``iterations`` (the
        limit) and ``iterations_run``, ``seconds``.
    """
    t0 = time.perf_counter()
    dtype = body_model.v_template.dtype
    H = float(camera.height)
    noise_px = NOISE_SHARE * H if noise_px is None else float(noise_px)
    idx = list(SHAPE_POINTS)
    kp = torch.as_tensor(np.nan_to_num(keypoints.xy[:, idx]), dtype=dtype)
    conf = torch.as_tensor(keypoints.conf[:, idx], dtype=dtype)
    _, valid = select(torch.zeros(1, 76, 3), COCO_WHOLEBODY)
    legs = torch.as_tensor([j >= 11 for j in idx])  # hips, knees, ankles
    seen = (conf > min_conf) & (~legs | (conf >= hip_conf))
    w = conf * seen * torch.as_tensor(valid[idx], dtype=dtype)[None]
    if float(w.sum()) <= 0:
        raise ValueError(f"fit_clip_shape: no body keypoint above the confidence threshold (min_conf {min_conf}; "
                         f"hips and legs hip_conf {hip_conf})")
    T = kp.shape[0]
    orient = torch.as_tensor(np.asarray(init["global_orient"]), dtype=dtype)
    pose0 = torch.as_tensor(np.asarray(init["body_pose"]), dtype=dtype).reshape(T, 21, 3)
    hands = {k: torch.as_tensor(np.asarray(init[k]), dtype=dtype) for k in ("left_hand_pose", "right_hand_pose")}
    b0 = np.zeros(num_betas, np.float64)
    start = np.asarray(init.get("betas", b0), np.float64).reshape(-1)[:num_betas]
    b0[:len(start)] = start
    s2 = float(sigma_px) ** 2
    n_eff = T / (1.0 + (T - 1) * float(frame_correlation))  # frames' worth of independent evidence
    data_w, pose_w = n_eff / T / (2 * noise_px ** 2), n_eff / T / (2 * float(pose_sigma) ** 2)

    def data_err(b, tr, th):
        out = body_model(global_orient=orient, body_pose=th, betas=b[None].expand(T, -1), transl=tr,
                         vertices=False, **hands)
        uv, _ = select(project(out.keypoints, camera), COCO_WHOLEBODY)
        return (uv[:, idx] - kp).norm(dim=-1)

    def mean_err(b, tr, th) -> float:
        with torch.no_grad():
            return float((w * data_err(b, tr, th)).sum() / w.sum())

    def solve(free_betas: bool):
        betas = torch.as_tensor(b0, dtype=dtype).clone().requires_grad_(free_betas)
        transl = torch.as_tensor(np.asarray(init["transl"]), dtype=dtype).clone().requires_grad_(True)
        pose = pose0.clone().requires_grad_(True)

        def closure():
            opt.zero_grad()
            r = data_err(betas, transl, pose)
            rho = s2 * r.square() / (r.square() + s2)
            loss = data_w * (w * rho).sum() + pose_w * (pose - pose0).square().sum() + 0.5 * betas.square().sum()
            loss.backward()
            return loss

        opt = torch.optim.LBFGS([betas, transl, pose] if free_betas else [transl, pose], lr=1.0,
                                max_iter=int(iterations), line_search_fn="strong_wolfe",
                                tolerance_grad=1e-7, tolerance_change=1e-10)
        try:
            opt.step(closure)
        except (RuntimeError, ValueError):
            pass
        runs = int(opt.state[opt.param_groups[0]["params"][0]].get("n_iter", 0))
        ok = bool(torch.isfinite(betas).all() and torch.isfinite(transl).all() and torch.isfinite(pose).all())
        if not ok:  # keep the start
            betas, transl = torch.as_tensor(b0, dtype=dtype), torch.as_tensor(np.asarray(init["transl"]), dtype=dtype)
            pose = pose0
        return betas.detach(), transl.detach(), pose.detach(), runs, ok

    before = mean_err(torch.as_tensor(b0, dtype=dtype), torch.as_tensor(np.asarray(init["transl"]), dtype=dtype), pose0)
    held = mean_err(*solve(False)[:3])  # the same fit with the shape held at the start
    betas, transl, pose, runs, ok = solve(True)
    after = mean_err(betas, transl, pose)
    out_betas = betas.detach().numpy().astype(np.float32)
    info = {"error_px_before": round(before, 3), "error_px_after": round(after, 3),
            "error_px_mean_shape": round(held, 3),
            "height_m_mean_shape": round(model_height(body_model, np.zeros(num_betas)), 4),
            "height_m": round(model_height(body_model, out_betas), 4),
            "betas": [round(float(x), 4) for x in out_betas], "noise_px": round(noise_px, 3),
            "frame_correlation": float(frame_correlation), "effective_frames": round(n_eff, 3),
            "pose_sigma": float(pose_sigma), "sigma_px": float(sigma_px), "points": int((w > 0).sum()),
            "iterations": int(iterations), "iterations_run": runs, "finite": ok,
            "seconds": round(time.perf_counter() - t0, 3)}
    updated = {"transl": transl.detach().numpy().astype(np.float32),
               "body_pose": pose.detach().numpy().astype(np.float32)}
    return out_betas, updated, info
