"""Frames whose fit lost the torso: found after the fit and fitted again with the hands weaker.

A hand detected where the fitted arm cannot reach (at the lower edge of a head-and-shoulders
frame, say) can pull harder on the body latent than the head and shoulders hold it: the prior's
decoder bends the spine and the neck, and the fitted head ends hundreds of pixels from a head the
detector found with confidence 1, while the orientation and the translation are held. The
joint limits of the paper constrain only the arms, so nothing in the objective stops it.

:func:`torso_lost` finds such frames: the torso points (COCO-WholeBody 0-6: nose, eyes, ears,
shoulders) fitted much worse than the initialisation placed them. :func:`refit_lost_frames`
fits each run of them again from the initialisation, with the hands' keypoint weights scaled by
:data:`REFIT_HAND_SCALE`, and keeps a frame's refit where its torso error is lower; the frames
are flagged ``refit_torso_lost`` (``fit-video``'s report.json lists them under ``refit``).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
from dexavatar.camera import project
from dexavatar.fitting.fit import FitResult, fit_signs, fit_vertices

__all__ = ["TORSO_POINTS_LOST", "TORSO_LOST_SHARE", "TORSO_LOST_RATIO", "REFIT_HAND_SCALE", "torso_errors",
           "torso_lost", "refit_lost_frames"]

#: COCO-WholeBody torso points whose fit is checked: nose, eyes, ears, shoulders
TORSO_POINTS_LOST = (0, 1, 2, 3, 4, 5, 6)
#: a frame lost its torso when the fitted torso points are this share of the image height off on
#: average and :data:`TORSO_LOST_RATIO` times further off than the initialisation put them
TORSO_LOST_SHARE = 0.08
TORSO_LOST_RATIO = 2.0
#: the refit's hand keypoint weights, a share of the preset's
REFIT_HAND_SCALE = 0.2
_MIN_CONF = 0.3


def torso_errors(params: dict, observations, body_model, min_conf: float = _MIN_CONF) -> np.ndarray:
    """Per frame, the mean pixel distance of the torso points (:data:`TORSO_POINTS_LOST`, those
    with confidence > ``min_conf``) of the model posed by ``params`` to the detections; ``(T,)``,
    NaN where a frame has none."""
    res = FitResult("torso", "", {k: np.asarray(v) for k, v in params.items()})
    _, kp = fit_vertices(res, body_model, keypoints=True)
    uv, _ = select(project(kp.astype(np.float64), observations.camera), COCO_WHOLEBODY)
    idx = list(TORSO_POINTS_LOST)
    err = np.linalg.norm(uv[:, idx] - observations.kp2d[:, idx], axis=-1)
    ok = observations.conf[:, idx] > min_conf
    n = ok.sum(1)
    return np.where(n > 0, (err * ok).sum(1) / np.maximum(n, 1), np.nan)


def torso_lost(result: FitResult, observations, body_model, image_height: float) -> dict:
    """Frames whose fitted torso is far from its detections and from where the initialisation
    (``observations.init``) put it: ``{"frames": [t, ...], "fit_px": (T,), "init_px": (T,)}``."""
    fit_px = torso_errors(result.params, observations, body_model)
    init_px = torso_errors(observations.init, observations, body_model)
    lost = (fit_px > TORSO_LOST_SHARE * float(image_height)) & (fit_px > TORSO_LOST_RATIO * init_px)
    return {"frames": [int(t) for t in np.flatnonzero(lost)], "fit_px": fit_px, "init_px": init_px}


def _runs(frames) -> list[np.ndarray]:
    frames = np.asarray(sorted(frames), int)
    if not len(frames):
        return []
    return np.split(frames, np.flatnonzero(np.diff(frames) > 1) + 1)


def _sub_observations(obs, idx: np.ndarray, name: str):
    init = {k: (v if k == "betas" else np.asarray(v)[idx]) for k, v in obs.init.items()}
    hands = None if obs.hands is None else {k: np.asarray(v)[idx] for k, v in obs.hands.items()}
    ids = None if obs.frame_ids is None else np.asarray(obs.frame_ids)[idx]
    return dataclasses.replace(obs, name=name, kp2d=obs.kp2d[idx], conf=obs.conf[idx], init=init, hands=hands,
                               frame_ids=ids, gt=None, decision_track=None, nonfinite=None, swapped=None)


def refit_lost_frames(result: FitResult, observations, method, body_model, priors: dict, image_height: float,
                      progress: bool = False) -> tuple[FitResult, dict]:
    """Fit the frames :func:`torso_lost` finds again (module doc); returns the result with the
    better frames swapped in (``params``, ``latents``, ``flags``) and a report: ``frames`` (lost),
    ``kept`` (refit kept), ``torso_px_before`` / ``torso_px_after`` (per lost frame), ``hand_scale``."""
    lost = torso_lost(result, observations, body_model, image_height)
    info = {"frames": lost["frames"], "kept": [], "hand_scale": REFIT_HAND_SCALE,
            "threshold_share": TORSO_LOST_SHARE, "torso_px_before": [], "torso_px_after": []}
    if not lost["frames"]:
        return result, info
    stages = tuple({**st, "hand_joints": float(st["hand_joints"]) * REFIT_HAND_SCALE} for st in method.stages)
    refit_method = dataclasses.replace(method, stages=stages)
    # one-handed or not, the refit fits the hands the main fit chose (its decision stays)
    runs = _runs(lost["frames"])
    subs = [_sub_observations(observations, idx, f"{observations.name}_refit{i}") for i, idx in enumerate(runs)]
    refits = fit_signs(subs, refit_method, body_model, priors=priors, progress=progress)
    params = {k: np.array(v, copy=True) for k, v in result.params.items()}
    latents = {k: np.array(v, copy=True) for k, v in result.latents.items()}
    flags = [list(f) for f in result.flags]
    for idx, sub, ref in zip(runs, subs, refits):
        after = torso_errors(ref.params, sub, body_model)
        for j, t in enumerate(idx):
            info["torso_px_before"].append(round(float(lost["fit_px"][t]), 2))
            info["torso_px_after"].append(round(float(after[j]), 2))
            if not after[j] < lost["fit_px"][t]:
                continue
            for k, v in ref.params.items():
                if k != "betas" and k in params:
                    params[k][t] = v[j]
            for k, v in ref.latents.items():
                if k in latents:
                    latents[k][t] = v[j]
            flags[t] = sorted(set(flags[t]) | {"refit_torso_lost"})
            info["kept"].append(int(t))
    return dataclasses.replace(result, params=params, latents=latents, flags=flags), info
