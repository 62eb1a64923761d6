"""Upright video fits: how far a fitted body leans, an orientation prior, and a torso-only
orientation stage for the regressor-free initialisation.

Why: with only 2D arm and head keypoints, a fit that frees global orientation can turn the
whole body to put the prior's arms onto the detected wrists (on the kit's rendered demo clip,
whose true orientation is 0, the old initialisation ended pitched by -81 degrees). A signer
filmed by a phone sits upright and faces the camera, so the video initialisation estimates the
orientation from the torso alone (shoulders, hips where the detector is confident, nose, eyes,
ears; never the arms) under a prior that is weak for what the torso shows well and strong for
what it barely shows, and the fit keeps that orientation (:func:`~dexavatar.video.fit_video.fit_video`).

Conventions (docs/conventions.md, :mod:`dexavatar.video.initialise`): the body's up axis is +y, its
forward axis +z, its left +x. The *camera's* axes in world coordinates come from its rotation
``R`` (world-to-camera): image right = ``R[0]``, image up = ``-R[1]`` (pixel rows go down),
toward the camera = ``-R[2]``. For the video camera (``R = diag(1, -1, -1)``) these are world
+x, +y, +z, so an axis-angle ``global_orient`` ``(rx, ry, rz)`` is, for small angles, a pitch
toward the camera (``rx``), a yaw (``ry``) and a roll in the image plane (``rz``).

- :func:`trunk_rotation`: the world rotation of the upper trunk (global orientation composed
  with the three spine joints), ``(T, 3, 3)``.
- :func:`body_tilt`: per frame, the angle between the trunk's up axis and the image's vertical
  (``tilt_deg``), its image-plane and toward-camera parts (``roll_deg``, ``pitch_deg``), the
  turn away from facing the camera (``yaw_deg``), and the same tilt for the global orientation
  alone (``orient_tilt_deg``).
- :func:`orientation_prior`: a Gaussian prior on the camera-aligned axis-angle components.
- :func:`fit_orientation`: the torso stage (LBFGS over orientation and translation per frame,
  the body pose held).
"""
from __future__ import annotations

import numpy as np
import roma
import torch

from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
from dexavatar.fitting.objective import gmof

__all__ = ["trunk_rotation", "body_tilt", "tilt_summary", "orientation_prior", "fit_orientation",
           "ORIENT_SIGMA_DEG", "TORSO_POINTS", "HIP_POINTS"]

#: Prior standard deviations (degrees) of the camera-aligned axis-angle components of the global
#: orientation: pitch toward / away from the camera (barely visible in 2D: a 15-degree pitch moves
#: the nose ~0.1 shoulder widths, as much as a bent neck does), yaw (seen in the shoulder width
#: and the nose's offset), roll in the image plane (seen directly in the shoulder line).
ORIENT_SIGMA_DEG = {"pitch": 10.0, "yaw": 25.0, "roll": 30.0}
#: COCO-WholeBody points the orientation stage fits: nose, eyes, ears, shoulders
TORSO_POINTS = (0, 1, 2, 3, 4, 5, 6)
#: COCO-WholeBody hips, used only where the detector is confident (``hip_conf``)
HIP_POINTS = (11, 12)
# body_pose indices of spine1, spine2, spine3 (joints 3, 6, 9)
_SPINE = (2, 5, 8)


def _camera_axes(camera) -> np.ndarray:
    """Rows: image right, image up, toward the camera, in world coordinates (3, 3)."""
    R = np.asarray(camera.R, np.float64) if camera is not None else np.diag([1.0, -1.0, -1.0])
    return np.stack([R[0], -R[1], -R[2]])


def trunk_rotation(global_orient, body_pose=None) -> np.ndarray:
    """World rotation of the upper trunk: ``R(global_orient) · R(spine1) · R(spine2) · R(spine3)``.

    Parameters
    ----------
    global_orient : (T, 3) axis-angle
    body_pose : (T, 21, 3) or (T, 63) axis-angle, optional
        None: the global orientation alone.

    Returns
    -------
    (T, 3, 3) float64 rotation matrices.
    """
    g = torch.as_tensor(np.asarray(global_orient, np.float64)).reshape(-1, 3)
    R = roma.rotvec_to_rotmat(g)
    if body_pose is not None:
        bp = torch.as_tensor(np.asarray(body_pose, np.float64)).reshape(len(g), 21, 3)
        for j in _SPINE:
            R = R @ roma.rotvec_to_rotmat(bp[:, j])
    return R.numpy()


def body_tilt(global_orient, body_pose=None, camera=None) -> dict[str, np.ndarray]:
    """How far the fitted body leans from upright and turns from the camera, per frame (degrees).

    Parameters
    ----------
    global_orient : (T, 3) axis-angle
    body_pose : (T, 21, 3) axis-angle, optional
        The spine joints bend the trunk on top of the global orientation; None: orientation only.
    camera : PinholeCamera, optional
        Whose image axes define "vertical" and "toward the camera" (default: the video camera,
        world +y up, +z toward the camera).

    Returns
    -------
    dict of (T,) float64 arrays
        ``tilt_deg``: angle between the trunk's up axis and the image's vertical (unsigned,
        0 = upright); ``roll_deg``: its part in the image plane (positive = the head toward the
        image left); ``pitch_deg``: its part toward the camera (positive = the head toward the
        camera); ``yaw_deg``: angle between the trunk's forward axis, projected on the
        horizontal plane of the camera, and the direction to the camera (positive = turned to
        the body's left); ``orient_tilt_deg``: ``tilt_deg`` of the global orientation alone.
    """
    axes = _camera_axes(camera)  # right, up, toward
    R = trunk_rotation(global_orient, body_pose)
    up = R[:, :, 1] @ axes.T  # (T, 3) in (right, up, toward) coordinates
    fwd = R[:, :, 2] @ axes.T
    deg = np.degrees
    out = {"tilt_deg": deg(np.arccos(np.clip(up[:, 1], -1.0, 1.0))),
           "roll_deg": deg(np.arctan2(-up[:, 0], up[:, 1])),
           "pitch_deg": deg(np.arctan2(up[:, 2], up[:, 1])),
           "yaw_deg": deg(np.arctan2(fwd[:, 0], fwd[:, 2]))}
    R0 = trunk_rotation(global_orient)
    out["orient_tilt_deg"] = deg(np.arccos(np.clip((R0[:, :, 1] @ axes.T)[:, 1], -1.0, 1.0)))
    return out


def tilt_summary(tilt: dict[str, np.ndarray], digits: int = 2) -> dict:
    """``body_tilt`` output -> a JSON-ready dict: per-frame lists plus ``median`` / ``max`` of
    ``tilt_deg`` and of ``|yaw_deg|`` (``tilt_median_deg``, ``tilt_max_deg``, ...)."""
    out = {k: [round(float(x), digits) for x in v] for k, v in tilt.items()}
    t, y = np.asarray(tilt["tilt_deg"]), np.abs(np.asarray(tilt["yaw_deg"]))
    out.update(tilt_median_deg=round(float(np.median(t)), digits), tilt_max_deg=round(float(t.max()), digits),
               yaw_abs_median_deg=round(float(np.median(y)), digits), yaw_abs_max_deg=round(float(y.max()), digits))
    return out


def orientation_prior(global_orient: torch.Tensor, sigma_deg: dict | None = None, camera=None,
                      reference: torch.Tensor | None = None) -> torch.Tensor:
    """Gaussian prior on the global orientation's deviation from upright-facing-the-camera.

    ``Σ_k (a_k / σ_k)²`` with ``a`` the axis-angle of ``R(global_orient)`` (relative to
    ``reference`` when given) written in the camera's axes (pitch about image right, yaw about
    image up, roll about the viewing axis) and ``σ`` in radians from ``sigma_deg`` (default
    :data:`ORIENT_SIGMA_DEG`). The orientation that faces the camera upright is the identity
    for the video camera (body +z toward it, +y up).

    Parameters
    ----------
    global_orient : (B, 3) tensor, axis-angle
    sigma_deg : dict with ``pitch``, ``yaw``, ``roll`` (degrees, > 0), optional
    camera : PinholeCamera, optional
        Default: the video camera (``R = diag(1, -1, -1)``).
    reference : (B, 3) tensor, optional
        Axis-angle of the prior's centre (default: upright, facing the camera).

    Returns
    -------
    (B,) tensor.
    """
    s = dict(ORIENT_SIGMA_DEG if sigma_deg is None else sigma_deg)
    missing = {"pitch", "yaw", "roll"} - set(s)
    if missing or any(float(s[k]) <= 0 for k in ("pitch", "yaw", "roll")):
        raise ValueError(f"orientation_prior: sigma_deg needs positive pitch, yaw and roll, got {s}")
    axes = torch.as_tensor(_camera_axes(camera), dtype=global_orient.dtype)
    # upright facing the camera: the body's left (+x) on the image right, +y up, +z toward the
    # camera, i.e. the rotation whose columns are (right, up, toward); the identity for the video camera
    upright = axes.T
    R = roma.rotvec_to_rotmat(global_orient)
    base = upright if reference is None else roma.rotvec_to_rotmat(reference)
    rel = roma.rotmat_to_rotvec(R @ base.transpose(-1, -2))  # world-frame deviation
    a = rel @ axes.T  # components along (right, up, toward) = (pitch, yaw, roll)
    sig = torch.as_tensor(np.radians([float(s["pitch"]), float(s["yaw"]), float(s["roll"])]), dtype=a.dtype)
    return (a / sig).square().sum(-1)


def fit_orientation(keypoints, conf, camera, body_model, transl, body_pose=None, global_orient=None,
                    betas=None, min_conf: float = 0.3, hip_conf: float = 0.6, sigma_deg: dict | None = None,
                    robust_scale: float = 0.5, noise_scale: float = 0.05, iterations: int = 30) -> dict:
    """The torso orientation stage: global orientation and translation per frame from the torso.

    Minimises, per frame and independently, ``data + orientation_prior`` over ``global_orient``
    and ``transl`` with the body pose held, where ``data = Σ_i c_i ρ(r_i / (ν s)) / 2`` sums over
    the confident torso points (:data:`TORSO_POINTS`: nose, eyes, ears, shoulders; the hips,
    :data:`HIP_POINTS`, only with confidence >= ``hip_conf``), ``r_i`` is the pixel residual,
    ``s`` the frame's detected shoulder width (pixels; the image height / 4 when a shoulder is
    missing), ``ν = noise_scale`` the keypoint noise as a fraction of it and ρ the Geman-McClure
    function with scale ``robust_scale / noise_scale`` (so a point off by more than about half a
    shoulder width stops pulling). In this unit one noise-sized residual costs as much as one
    prior standard deviation, so the prior gives way where the torso shows the orientation (a
    lean in the image plane tilts the shoulder line) and holds where it does not (a pitch).
    The arms are never used: they are what turned the body in the old initialisation.

    Parameters
    ----------
    keypoints : (T, 133, 2) array
        COCO-WholeBody pixels.
    conf : (T, 133) array
    camera : PinholeCamera
    body_model : BodyModel
    transl : (T, 3) array
        Starting translation (e.g. :func:`~dexavatar.video.initialise.camera_from_torso`).
    body_pose : (T, 21, 3) array, optional
        Held pose (default zeros).
    global_orient : (T, 3) array, optional
        Starting orientation (default: upright, facing the camera).
    betas : (10,) array, optional
    min_conf, hip_conf : float
        Confidence a torso point / a hip needs to count.
    sigma_deg : dict, optional
        :func:`orientation_prior` standard deviations (default :data:`ORIENT_SIGMA_DEG`).
    robust_scale, noise_scale : float
        Fractions of the shoulder width (see above).
    iterations : int
        LBFGS iterations (strong-Wolfe line search).

    Returns
    -------
    dict
        ``global_orient`` (T, 3) and ``transl`` (T, 3) float32, ``used`` (T, 133) bool (the points
        fitted), ``hips_used`` (T,) bool, ``loss`` (T,) final per-frame loss.

    Raises
    ------
    ValueError
        Inconsistent shapes.
    """
    xy = np.asarray(keypoints, np.float64)
    cf = np.asarray(conf, np.float64)
    if xy.ndim != 3 or xy.shape[1:] != (133, 2) or cf.shape != xy.shape[:2]:
        raise ValueError(f"fit_orientation: expected keypoints (T, 133, 2) and conf (T, 133), got {xy.shape} and {cf.shape}")
    T = len(xy)
    tr = np.asarray(transl, np.float64).reshape(T, 3)
    dtype = body_model.v_template.dtype
    used = np.zeros((T, 133), bool)
    used[:, list(TORSO_POINTS)] = cf[:, list(TORSO_POINTS)] >= min_conf
    used[:, list(HIP_POINTS)] = cf[:, list(HIP_POINTS)] >= hip_conf
    used &= np.isfinite(xy).all(-1)
    both = used[:, 5] & used[:, 6]
    width = np.where(both, np.linalg.norm(xy[:, 5] - xy[:, 6], axis=-1), float(camera.height) / 4.0)
    width = np.maximum(width, 1.0)
    w = torch.as_tensor(np.where(used, cf, 0.0), dtype=dtype)
    kp = torch.as_tensor(np.nan_to_num(xy), dtype=dtype)
    unit = torch.as_tensor(noise_scale * width, dtype=dtype)[:, None, None]
    _, valid = select(torch.zeros(1, 76, 2), COCO_WHOLEBODY)
    w = w * torch.as_tensor(valid, dtype=dtype)

    R = torch.as_tensor(np.array(camera.R, np.float64), dtype=dtype)
    t = torch.as_tensor(np.array(camera.t, np.float64), dtype=dtype)
    f = torch.as_tensor([camera.fx, camera.fy], dtype=dtype)
    c = torch.as_tensor([camera.cx, camera.cy], dtype=dtype)
    bp = torch.zeros(T, 21, 3, dtype=dtype) if body_pose is None else torch.as_tensor(np.asarray(body_pose), dtype=dtype).reshape(T, 21, 3)
    kw = {}
    if betas is not None:
        kw["betas"] = torch.as_tensor(np.asarray(betas), dtype=dtype).reshape(1, -1).expand(T, -1)
    go = (torch.zeros(T, 3, dtype=dtype) if global_orient is None
          else torch.as_tensor(np.asarray(global_orient), dtype=dtype).reshape(T, 3).clone())
    go.requires_grad_(True)
    tt = torch.as_tensor(tr, dtype=dtype).clone().requires_grad_(True)
    rho_scale = robust_scale / noise_scale

    def losses():
        out = body_model(global_orient=go, body_pose=bp, transl=tt, vertices=False, **kw)
        cam = out.keypoints @ R.T + t
        uv = cam[..., :2] / cam[..., 2:3].clamp(min=1e-3) * f + c
        proj, _ = select(uv, COCO_WHOLEBODY)
        res = (proj - kp) / unit
        data = 0.5 * (w * gmof(res, rho_scale).sum(-1)).sum(-1)
        return data + orientation_prior(go, sigma_deg, camera)

    opt = torch.optim.LBFGS([go, tt], lr=1.0, max_iter=int(iterations), line_search_fn="strong_wolfe",
                            tolerance_grad=1e-9, tolerance_change=1e-12)

    def closure():
        opt.zero_grad()
        loss = losses().sum()
        loss.backward()
        return loss

    if used.any():
        opt.step(closure)
    with torch.no_grad():
        final = losses()
    return {"global_orient": go.detach().numpy().astype(np.float32), "transl": tt.detach().numpy().astype(np.float32),
            "used": used, "hips_used": used[:, list(HIP_POINTS)].any(-1), "loss": final.numpy()}
