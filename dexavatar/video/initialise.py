"""Initialise a video fit without learned regressors: one camera, a body translation per frame.

Conventions (:mod:`dexavatar.camera`, docs/conventions.md):

- The camera sits at the world origin and looks along world -z, image up = world +y (the
  :func:`~dexavatar.camera.front_camera` orientation, ``R = diag(1, -1, -1)``, ``t = 0``); the
  body (``global_orient`` = 0, facing +z) stands in front of it at negative z, its left side on
  the image right. Camera motion in the video is absorbed by the per-frame translation.
- Focal length (:func:`default_focal`): ``f = max(W, H)`` pixels, a field of view of
  2·atan(1/2) ≈ 53° across the longer image side (a typical phone / webcam lens; SMPLify-X's
  fixed 5000 px suits cropped 'weak perspective' images, not whole frames). Principal point
  at the image centre ``((W-1)/2, (H-1)/2)``.
- Depth by similar triangles from the model's rest pose (with ``betas``): primarily the
  shoulder width, ``Z = f · S / s_px`` (both shoulders at the same depth, so this is exact for
  a body facing the camera); the shoulder-to-nose distance (frontal plane) is the fallback when
  a shoulder is missing, and takes over when the shoulders look more than 30 % too narrow
  compared to it (a body turned by more than ~40°, whose shoulder width is foreshortened).
  Hips are not used: the kit's videos are cropped above the pelvis and detectors invent hips.
- Translation: the model's shoulders' midpoint (the confident shoulders) is placed on the ray
  through the detected midpoint at depth Z.
- Per-frame estimates are smoothed with a running median over the frames that have enough
  confident torso points (window ``window``); frames with none take the values of their
  neighbours (linear between the nearest good frames, constant at the ends).
"""
from __future__ import annotations

import numpy as np
import torch

from dexavatar.camera import PinholeCamera

__all__ = ["default_focal", "video_camera", "model_torso", "camera_from_torso", "CAMERA_ROTATION"]

#: World-to-camera rotation of the video camera: at the origin looking along -z, image up = +y.
CAMERA_ROTATION = np.diag([1.0, -1.0, -1.0])
# COCO-WholeBody indices
_NOSE, _LSH, _RSH = 0, 5, 6
# model keypoint indices (76-point layout): nose landmark, L / R shoulder joints
_M_NOSE, _M_LSH, _M_RSH = 55, 16, 17


def default_focal(image_size) -> float:
    """``max(W, H)`` pixels (≈ 53° field of view across the longer side)."""
    W, H = int(image_size[0]), int(image_size[1])
    return float(max(W, H))


def video_camera(image_size, focal: float | None = None) -> PinholeCamera:
    """The fixed video camera: origin, looking along world -z, ``f = focal or max(W, H)``."""
    W, H = int(image_size[0]), int(image_size[1])
    f = default_focal((W, H)) if focal is None else float(focal)
    return PinholeCamera(fx=f, fy=f, cx=(W - 1) / 2.0, cy=(H - 1) / 2.0, width=W, height=H,
                         R=CAMERA_ROTATION, t=np.zeros(3))


def model_torso(body_model, betas=None) -> dict[str, np.ndarray]:
    """Rest-pose nose and shoulders of the model (world, metres, zero translation)."""
    param = next(body_model.parameters(), None)
    buffers = next(body_model.buffers(), None)
    ref = param if param is not None else buffers
    kw = {}
    if betas is not None:
        b = torch.as_tensor(np.asarray(betas), dtype=ref.dtype, device=ref.device).reshape(1, -1)
        kw["betas"] = b
    with torch.no_grad():
        kp = body_model(body_pose=torch.zeros(1, 21, 3, dtype=ref.dtype, device=ref.device), vertices=False,
                        **kw).keypoints[0].double().cpu().numpy()
    return {"nose": kp[_M_NOSE], "left_shoulder": kp[_M_LSH], "right_shoulder": kp[_M_RSH]}


def _fill(values: np.ndarray, good: np.ndarray) -> np.ndarray:
    """Replace rows where ``good`` is False by linear interpolation between good neighbours."""
    t = np.arange(len(values))
    out = values.copy()
    for k in range(values.shape[1]):
        out[:, k] = np.interp(t, t[good], values[good, k])
    return out


def _running_median(values: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or len(values) < 2:
        return values
    half = window // 2
    out = np.empty_like(values)
    for i in range(len(values)):
        out[i] = np.median(values[max(0, i - half): i + half + 1], axis=0)
    return out


def camera_from_torso(kp2d, conf=None, image_size=None, body_model=None, betas=None, focal: float | None = None,
                      min_conf: float = 0.3, window: int = 5) -> tuple[PinholeCamera, np.ndarray]:
    """A camera and per-frame body translations from detected shoulders (and nose).

    Parameters
    ----------
    kp2d : (T, 133, 2) array, or a :class:`~dexavatar.io.detections.Keypoints2D`
        COCO-WholeBody pixel coordinates (a Keypoints2D also supplies ``conf`` and
        ``image_size``).
    conf : (T, 133) array
        Confidences (ignored for a Keypoints2D).
    image_size : (W, H)
        Image size in pixels (needed unless the Keypoints2D carries it).
    body_model : BodyModel
        The model whose rest-pose shoulder width and nose height set the scale.
    betas : (n,) array, optional
        Shape coefficients (default: zeros, the mean shape).
    focal : float, optional
        Focal length in pixels (default :func:`default_focal`).
    min_conf : float
        A point counts when its confidence is at least this.
    window : int
        Running-median window (frames) over the frames with usable estimates.

    Returns
    -------
    camera : PinholeCamera
        :func:`video_camera` (origin, looking along -z).
    transl : (T, 3) float32
        World translation (SMPL-X ``transl``) per frame, with ``global_orient`` = 0.

    Raises
    ------
    ValueError
        No frame has a confident shoulder with a second torso point (the other shoulder or
        the nose), or inconsistent shapes.
    """
    if hasattr(kp2d, "xy") and hasattr(kp2d, "conf"):
        if image_size is None:
            image_size = kp2d.image_size
        xy, conf = kp2d.xy, kp2d.conf
    else:
        xy = kp2d
    if body_model is None:
        raise ValueError("camera_from_torso: body_model is needed (its rest shoulder width sets the scale)")
    if image_size is None:
        raise ValueError("camera_from_torso: image_size (W, H) is needed")
    xy = np.asarray(xy, dtype=np.float64)
    conf = np.asarray(conf, dtype=np.float64)
    if xy.ndim != 3 or xy.shape[1:] != (133, 2) or conf.shape != xy.shape[:2]:
        raise ValueError(f"camera_from_torso: expected kp2d (T, 133, 2) and conf (T, 133), got {xy.shape} and {conf.shape}")
    camera = video_camera(image_size, focal)
    f, cx, cy = camera.fx, camera.cx, camera.cy
    torso = model_torso(body_model, betas)
    m_l, m_r, m_n = torso["left_shoulder"], torso["right_shoulder"], torso["nose"]
    S = float(np.linalg.norm((m_l - m_r)[:2]))

    T = len(xy)
    ok = (conf >= min_conf) & np.isfinite(xy).all(-1)
    depth = np.full(T, np.nan)
    anchor_px = np.full((T, 2), np.nan)
    anchor_model = np.full((T, 3), np.nan)
    for t in range(T):
        sh = [(i, m) for i, m in ((_LSH, m_l), (_RSH, m_r)) if ok[t, i]]
        if not sh:
            continue
        mid_px = np.mean([xy[t, i] for i, _ in sh], axis=0)
        mid_model = np.mean([m for _, m in sh], axis=0)
        z_width = z_nose = np.nan
        if len(sh) == 2:
            width_px = float(np.linalg.norm(xy[t, _LSH] - xy[t, _RSH]))
            if width_px > 1e-6:
                z_width = f * S / width_px
        if ok[t, _NOSE]:
            h_model = float(np.linalg.norm((m_n - mid_model)[:2]))
            h_px = float(np.linalg.norm(xy[t, _NOSE] - mid_px))
            if h_px > 1e-6:
                z_nose = f * h_model / h_px
        if np.isfinite(z_width) and (not np.isfinite(z_nose) or z_width <= 1.3 * z_nose):
            z = z_width
        elif np.isfinite(z_nose):
            z = z_nose
        else:
            continue
        depth[t], anchor_px[t], anchor_model[t] = z, mid_px, mid_model
    good = np.isfinite(depth)
    if not good.any():
        raise ValueError(f"camera_from_torso: no frame of {T} has a confident shoulder (conf >= {min_conf}) "
                         f"plus the other shoulder or the nose; check the detections (or lower min_conf)")
    # translation per good frame: anchor on the ray through its pixel at depth z
    z = depth[good]
    ray = np.stack([(anchor_px[good, 0] - cx) / f, -(anchor_px[good, 1] - cy) / f, -np.ones(good.sum())], axis=1)
    transl_good = ray * z[:, None] - anchor_model[good]
    transl_good = _running_median(transl_good, int(window))
    transl = np.zeros((T, 3))
    transl[good] = transl_good
    transl = _fill(transl, good)
    return camera, transl.astype(np.float32)
