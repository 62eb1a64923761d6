"""Image corruptions for the robustness study (notebook 09, robustness from images).

The robustness study of notebook 09 corrupts the **rendered frames** of the synthetic evaluation
set and detects the keypoints on them with the kit's MediaPipe path
(:mod:`dexavatar.experiments.robustness`). This module holds the corruptions themselves, pure
numpy / OpenCV functions on ``(H, W, 3) uint8`` images, and the one table that maps a severity
level to their parameters:

- :func:`motion_blur` ``(image, direction_px, length_px)``: a linear motion-blur kernel of
  ``length_px`` pixels along ``direction_px`` (a 2D image vector; only its direction counts).
  :func:`image_motion` gives a frame's direction: the principal axis of the ground-truth hand
  points' image velocities (the fastest parts of a signing body), so the blur follows the
  sign's motion while its length is set by the level alone (the synthetic motion moves the
  hands ~1-3 px a frame, so a length proportional to it would change almost nothing).
- :func:`occlude` ``(image, centres, size_px, rng)``: square patches of ``size_px`` pixels of a
  flat random grey at ``centres`` (the ground-truth 2D hand centres and the face), each shifted
  by up to a quarter of its size. The shift is a fixed fraction of the size, so for the same
  random draws a larger patch contains the smaller one: the covered area grows with the level.
- :func:`sensor_noise` ``(image, sigma, rng)``: Gaussian sensor noise of ``sigma`` grey levels
  (per pixel and channel), clipped to 0-255. The same draws are scaled by ``sigma``.

:data:`IMAGE_LEVELS` (level 0 = the clean frame; the random draws of a frame depend on the
seed, the sign, the frame and the kind, never on the level):

=========  ============  =====  =====  =====  =====
kind       parameter     0      1      2      3
=========  ============  =====  =====  =====  =====
blur       ``length_px`` 0      4      8      14
occlusion  ``size_px``   0      14     24     36
noise      ``sigma``     0      6      12     24
=========  ============  =====  =====  =====  =====

The images are 514 x 300 (the set's upper-body crop): a hand spans ~30-45 px, the head ~45 px.

The simulated regressors degrade with the same level (:data:`REGRESSOR_LEVELS`, one row for
every kind): the SMPLer-X-like start's parameter, camera and shape noise and the HaMeR-like
hand pose / 3D noise are multiplied by ``noise_scale``, and the SMPLer-X-like start is pulled
further to the mean pose by ``bias_add`` (a regressor regresses to its prior when it sees less).
Beside that, a HaMeR-like hand estimate is dropped (the fit gets SMPLer-X's hand pose there, as
:func:`~dexavatar.fitting.observations.load_sign_folder` does for a missing HaMeR file) in every
frame where MediaPipe did not find that hand on the corrupted image.

=================  =====  =====  =====  =====
parameter          0      1      2      3
=================  =====  =====  =====  =====
``noise_scale``    1.0    1.5    2.25   3.5
``bias_add``       0.0    0.05   0.10   0.20
=================  =====  =====  =====  =====
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

__all__ = ["IMAGE_LEVELS", "REGRESSOR_LEVELS", "IMAGE_KINDS", "MAX_LEVEL", "motion_blur", "occlude",
           "sensor_noise", "image_motion", "corruption_centres", "corrupt_frame", "corrupt_frames",
           "level_parameters", "degraded_config", "blur_kernel"]

#: kind -> parameter -> values at levels 0, 1, 2, 3 (module doc)
IMAGE_LEVELS = {
    "blur": {"length_px": (0.0, 4.0, 8.0, 14.0)},
    "occlusion": {"size_px": (0.0, 14.0, 24.0, 36.0)},
    "noise": {"sigma": (0.0, 6.0, 12.0, 24.0)},
}
IMAGE_KINDS = tuple(IMAGE_LEVELS)
MAX_LEVEL = 3
#: the simulated regressors' degradation per level, the same for every kind (module doc)
REGRESSOR_LEVELS = {"noise_scale": (1.0, 1.5, 2.25, 3.5), "bias_add": (0.0, 0.05, 0.10, 0.20)}
_KIND_STREAM = {"blur": 1, "occlusion": 2, "noise": 3}
_STREAM = 78  # apart from the eval set's stream (77)
_HANDS = (slice(91, 112), slice(112, 133))
_FACE = [0, 1, 2, 3, 4]  # nose, eyes, ears (the set's 68 face points are not modelled)


def _level(level) -> float:
    level = float(level)
    if not 0.0 <= level <= MAX_LEVEL:
        raise ValueError(f"corruption level must be in [0, {MAX_LEVEL}], got {level}")
    return level


def level_parameters(kind: str, level) -> dict:
    """The image parameters of ``kind`` at ``level`` (fractions interpolate linearly)."""
    if kind not in IMAGE_LEVELS:
        raise ValueError(f"unknown image corruption {kind!r}; expected one of {IMAGE_KINDS}")
    lv = _level(level)
    grid = np.arange(MAX_LEVEL + 1)
    return {k: float(np.interp(lv, grid, v)) for k, v in IMAGE_LEVELS[kind].items()}


def degraded_config(base, level):
    """``base`` (an :class:`~dexavatar.synthetic.eval_set.EvalSetConfig`) with the simulated regressors
    degraded to ``level`` (:data:`REGRESSOR_LEVELS`). Only noise amplitudes and the blend to the
    mean change, so the ground truth and every random draw stay those of ``base``."""
    lv = _level(level)
    if lv == 0:
        return base
    grid = np.arange(MAX_LEVEL + 1)
    s = float(np.interp(lv, grid, REGRESSOR_LEVELS["noise_scale"]))
    b = float(np.interp(lv, grid, REGRESSOR_LEVELS["bias_add"]))
    return replace(base, param_noise=base.param_noise * s, hamer_pose_noise=base.hamer_pose_noise * s,
                   hamer_kp3d_noise=base.hamer_kp3d_noise * s, cam_t_noise=base.cam_t_noise * s,
                   regressor_bias=min(1.0, base.regressor_bias + b))


def _check_image(image) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image: expected an (H, W, 3) uint8 RGB image, got {image.shape} {image.dtype}")
    return image


def blur_kernel(direction_px, length_px: float) -> np.ndarray:
    """A normalised linear motion-blur kernel: a segment of ``length_px`` pixels along
    ``direction_px`` (sampled finely and splatted bilinearly, so any angle and length work)."""
    d = np.asarray(direction_px, np.float64).reshape(2)
    n = np.linalg.norm(d)
    d = d / n if n > 1e-9 else np.array([1.0, 0.0])
    L = float(length_px)
    half = int(np.ceil(L / 2)) + 1
    size = 2 * half + 1
    k = np.zeros((size, size))
    for s in np.linspace(-L / 2, L / 2, max(2, int(np.ceil(4 * L)) + 1)):
        x, y = half + s * d[0], half + s * d[1]
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
            k[y0 + dy, x0 + dx] += w
    return k / k.sum()


def motion_blur(image, direction_px, length_px: float) -> np.ndarray:
    """``image`` blurred along ``direction_px`` over ``length_px`` pixels (<= 1: a copy)."""
    import cv2

    image = _check_image(image)
    if float(length_px) <= 1.0:
        return image.copy()
    k = blur_kernel(direction_px, length_px).astype(np.float32)
    out = cv2.filter2D(image.astype(np.float32), -1, k, borderType=cv2.BORDER_REFLECT)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def occlude(image, centres, size_px: float, rng, return_mask: bool = False):
    """Square patches of ``size_px`` pixels over ``centres`` ((N, 2) pixels; NaN rows skipped),
    each of a flat grey drawn from ``rng`` and shifted by up to ``size_px / 4`` (a fraction of
    the size drawn from ``rng``: nested patches for the same draws). ``return_mask``: also the
    (H, W) bool mask of the covered pixels."""
    image = _check_image(image)
    centres = np.asarray(centres, np.float64).reshape(-1, 2)
    H, W = image.shape[:2]
    out = image.copy()
    mask = np.zeros((H, W), bool)
    # draw for every centre, even when the size is 0, so the stream does not depend on the level
    shift = rng.uniform(-0.25, 0.25, (len(centres), 2))
    grey = rng.uniform(40, 200, len(centres))
    s = float(size_px)
    if s > 0:
        for c, o, g in zip(centres, shift, grey):
            if not np.isfinite(c).all():
                continue
            cx, cy = c + o * s
            x0, x1 = int(np.clip(round(cx - s / 2), 0, W)), int(np.clip(round(cx + s / 2), 0, W))
            y0, y1 = int(np.clip(round(cy - s / 2), 0, H)), int(np.clip(round(cy + s / 2), 0, H))
            out[y0:y1, x0:x1] = np.uint8(round(g))
            mask[y0:y1, x0:x1] = True
    return (out, mask) if return_mask else out


def sensor_noise(image, sigma: float, rng) -> np.ndarray:
    """``image`` + N(0, ``sigma``) grey levels per pixel and channel, rounded and clipped."""
    image = _check_image(image)
    noise = rng.standard_normal(image.shape)  # drawn at every sigma: the same draws scale with it
    if float(sigma) <= 0:
        return image.copy()
    return np.clip(np.round(image + float(sigma) * noise), 0, 255).astype(np.uint8)


def _in_frame(uv, width, height):
    return (uv[..., 0] >= 0) & (uv[..., 0] < width) & (uv[..., 1] >= 0) & (uv[..., 1] < height)


def image_motion(gt_kp2d, valid=None, width: int | None = None, height: int | None = None) -> np.ndarray:
    """(T, 2) unit image-motion directions: per frame, the principal axis of the ground-truth
    hand points' velocities (central differences over neighbouring frames; in-frame valid
    points only). A frame without motion (or a single frame) gets the horizontal (1, 0)."""
    uv = np.asarray(gt_kp2d, np.float64)
    T = len(uv)
    out = np.tile([1.0, 0.0], (T, 1))
    if T < 2:
        return out
    vel = np.gradient(uv, axis=0)[:, 91:133]
    ok = np.ones(vel.shape[:2], bool)
    if valid is not None:
        ok &= np.asarray(valid, bool)[None, 91:133]
    if width is not None and height is not None:
        ok &= _in_frame(uv[:, 91:133], width, height)
    for t in range(T):
        v = vel[t][ok[t]]
        if len(v) == 0:
            continue
        M = v.T @ v
        w, e = np.linalg.eigh(M)
        if w[-1] > 1e-6:
            out[t] = e[:, -1]
    return out


def corruption_centres(gt_kp2d_frame, valid=None) -> np.ndarray:
    """(3, 2) occluder centres of one frame: the left hand, the right hand and the face (means
    of their ground-truth 2D points; NaN where the part has no valid point)."""
    uv = np.asarray(gt_kp2d_frame, np.float64)
    ok = np.ones(len(uv), bool) if valid is None else np.asarray(valid, bool)
    out = []
    for part in (*_HANDS, _FACE):
        idx = np.arange(len(uv))[part]
        idx = idx[ok[idx]]
        out.append(uv[idx].mean(0) if len(idx) else (np.nan, np.nan))
    return np.asarray(out, np.float64)


def corrupt_frame(image, kind: str, level, *, direction=(1.0, 0.0), centres=None, rng=None,
                  return_mask: bool = False):
    """One frame with ``kind`` at ``level`` (:data:`IMAGE_LEVELS`): ``direction`` for blur,
    ``centres`` for occlusion, ``rng`` for occlusion and noise (default: seed 0).
    ``return_mask``: also the occluded pixels (all False for the other kinds)."""
    p = level_parameters(kind, level)
    rng = np.random.default_rng(0) if rng is None else rng
    image = _check_image(image)
    mask = np.zeros(image.shape[:2], bool)
    if kind == "blur":
        out = motion_blur(image, direction, p["length_px"])
    elif kind == "occlusion":
        out, mask = occlude(image, np.zeros((0, 2)) if centres is None else centres, p["size_px"], rng, True)
    else:
        out = sensor_noise(image, p["sigma"], rng)
    return (out, mask) if return_mask else out


def corrupt_frames(frames, gt_kp2d, valid, kind: str, level, seed: int = 0, sign: int = 0) -> np.ndarray:
    """(T, H, W, 3) uint8: every frame of one sign corrupted (the blur along :func:`image_motion`,
    the occluders at :func:`corruption_centres`). The random draws depend on ``seed``, ``sign``,
    the frame and the kind only, so every level reuses the same draws."""
    frames = np.asarray(frames)
    T, H, W = frames.shape[:3]
    directions = image_motion(gt_kp2d, valid, W, H)
    out = np.empty_like(frames)
    for t in range(T):
        rng = np.random.default_rng([int(seed), _STREAM, _KIND_STREAM[kind], int(sign), t])
        out[t] = corrupt_frame(frames[t], kind, level, direction=directions[t],
                               centres=corruption_centres(gt_kp2d[t], valid), rng=rng)
    return out
