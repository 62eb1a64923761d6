"""Whole-body input for the video / image path: use the hips and legs when they are visible.

The paper's fitting treats every input as an upper-body sign-language frame (cropped above the
pelvis): the lower-body keypoints get weight 0 (docs/conventions.md, Fitting) and the video camera's depth comes
from the shoulder width alone (:func:`~dexavatar.video.initialise.camera_from_torso`). A person
filmed or photographed whole shows more: the hips, knees and ankles pin the scale, the trunk's
orientation and the legs' pose. This module decides when an input is such a whole-body one and
supplies the pieces :func:`~dexavatar.video.fit_video.fit_video` swaps in then:

- :func:`plan_body_parts`: which body parts a clip's fit uses, ``["upper"]`` or
  ``["upper", "legs"]``, and why (the report's ``body_parts`` / ``body_parts_reason``). Legs are
  used when both hips, both knees and both ankles (COCO-WholeBody 11-16) have confidence >=
  :data:`LEG_CONF` in at least :data:`LEG_SHARE` of the frames with a person (``mode="auto"``),
  or always / never (``"on"`` / ``"off"``).
- :func:`whole_body_method`: the preset with its body prior replaced by the generic, full-body
  one (:data:`GENERIC_BODY_PRIOR`, the VPoser-like prior trained on the generic corpus of
  everyday full-body poses) when the preset's own body prior is a sign-language one
  (SignBPoser: trained on upper-body signing, its legs barely move). Presets without a body
  prior, or with the generic one, are kept.
- :func:`camera_from_body`: the camera and per-frame translation from the torso's width *and*
  height: depth ``Z_w = f S / s`` from the shoulder width and ``Z_h = f D / d`` from the torso
  height (shoulder midpoint to hip midpoint), both by similar triangles against the model's
  rest pose; the smaller of the two is kept. Foreshortening only ever shortens a detected
  segment (a turned body narrows the shoulders, a pitched or bent one shortens the torso), so the
  less foreshortened segment gives the smaller, truer depth. The torso centre (mean of the
  confident shoulders and hips) is placed on the ray through its detected pixel at that depth.
  Frames without confident hips fall back to :func:`~dexavatar.video.initialise.camera_from_torso`'s
  estimate.
- :func:`orientation_from_torso`: a closed-form start for the orientation stage from the hips and
  shoulders: the roll in the image plane from the hip-to-shoulder direction, and a half turn
  (yaw 180 degrees) where the body's left appears on the image left (seen from behind).

- :func:`standing_keypoints` / :func:`write_openpose_json`: a synthetic whole-body input (the
  open model standing in a known pose a few metres from the video camera, its keypoints projected,
  written as an OpenPose BODY25 + hands JSON), for the tests and for trying the path by hand.

The paper-protocol fits (``fit_signs`` on the evaluation sets, notebooks 05-09) never come here:
their observations keep ``lower_body=False`` (:class:`~dexavatar.fitting.observations.SignObservations`).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from dexavatar.anatomy.poses import axis_rotations
from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select, to_openpose
from dexavatar.body_model.skeleton import joint_index
from dexavatar.camera import project
from dexavatar.fitting.fit import load_priors
from dexavatar.io.detections import Keypoints2D
from dexavatar.io.jsonio import write_json
from dexavatar.rotations import rotvec_composition
from dexavatar.video.initialise import _fill, _running_median, camera_from_torso, video_camera

__all__ = ["LEG_POINTS", "LEG_CONF", "LEG_SHARE", "GENERIC_BODY_PRIOR", "MODES", "plan_body_parts",
           "whole_body_method", "whole_body_priors", "camera_from_body", "orientation_from_torso",
           "model_torso_points", "standing_pose", "standing_keypoints", "write_openpose_json"]

#: COCO-WholeBody hips, knees, ankles (left / right)
LEG_POINTS = (11, 12, 13, 14, 15, 16)
#: confidence every point of :data:`LEG_POINTS` needs in a frame for the frame to show the legs.
#: 0.5: detectors (MediaPipe, OpenPose) guess hips and knees outside a cropped image with
#: confidences mostly below it; human annotations (COCO) give 1 to labelled points.
LEG_CONF = 0.5
#: share of the frames with a person that must show the legs for ``mode="auto"`` to use them
LEG_SHARE = 0.5
#: the body prior of the whole-body fits: the generic (VPoser-like) prior of the generic corpus
GENERIC_BODY_PRIOR = "vposer_like_u_z32"
#: prefixes of body priors trained on upper-body signing only (replaced for whole-body input)
_SIGNING_PRIORS = ("signbposer",)
MODES = ("auto", "on", "off")
_LSH, _RSH, _LHIP, _RHIP = 5, 6, 11, 12
# model keypoints (76-point layout) of the COCO shoulders and hips
_M_LSH, _M_RSH, _M_LHIP, _M_RHIP = 16, 17, 1, 2


def plan_body_parts(keypoints, mode: str = "auto", min_conf: float = LEG_CONF, min_share: float = LEG_SHARE) -> dict:
    """Which body parts the fit uses.

    Parameters
    ----------
    keypoints : Keypoints2D or (T, 133) array of confidences
        COCO-WholeBody detections (only the confidences are read).
    mode : ``"auto"``, ``"on"`` or ``"off"``
        ``auto``: legs when they are seen (module doc); ``on``: always (frames whose leg points
        are below ``min_conf`` simply contribute nothing for those points); ``off``: never (the
        paper's upper-body treatment).
    min_conf, min_share : float
        See :data:`LEG_CONF`, :data:`LEG_SHARE`.

    Returns
    -------
    dict
        ``body_parts`` (``["upper"]`` or ``["upper", "legs"]``), ``legs`` (bool), ``mode``,
        ``reason`` (one sentence), ``frames_with_legs`` (int), ``frames_with_person`` (int),
        ``legs_per_frame`` ((T,) list of bool), ``min_conf``, ``min_share``.

    Raises
    ------
    ValueError
        An unknown ``mode`` or confidences that are not (T, 133).
    """
    if mode is None:
        mode = "auto"
    if isinstance(mode, bool):
        mode = "on" if mode else "off"
    if mode not in MODES:
        raise ValueError(f"whole_body must be one of {MODES} (or True / False / None), got {mode!r}")
    conf = np.asarray(getattr(keypoints, "conf", keypoints), np.float64)
    if conf.ndim != 2 or conf.shape[1] != 133:
        raise ValueError(f"plan_body_parts: expected COCO-WholeBody confidences (T, 133), got {conf.shape}")
    conf = np.nan_to_num(conf)
    person = (conf > 0.3).any(axis=1)
    legs_t = (conf[:, list(LEG_POINTS)] >= float(min_conf)).all(axis=1) & person
    n_person, n_legs = int(person.sum()), int(legs_t.sum())
    seen = n_person > 0 and n_legs >= float(min_share) * n_person
    what = (f"hips, knees and ankles (COCO 11-16) all at confidence >= {min_conf:g} in {n_legs} of the "
            f"{n_person} frames with a person")
    if mode == "off":
        legs, reason = False, f"whole_body='off': lower body not fitted (the paper's upper-body treatment; {what})"
    elif mode == "on":
        legs, reason = True, f"whole_body='on': lower body fitted wherever detected ({what})"
    elif seen:
        legs, reason = True, f"legs visible: {what} (auto needs {100 * min_share:.0f} %)"
    else:
        legs, reason = False, (f"upper body only: {what}, fewer than the {100 * min_share:.0f} % auto needs "
                               f"(cropped above the pelvis, or the legs not detected with confidence)")
    return {"body_parts": ["upper", "legs"] if legs else ["upper"], "legs": bool(legs), "mode": mode,
            "reason": reason, "frames_with_legs": n_legs, "frames_with_person": n_person,
            "legs_per_frame": [bool(x) for x in legs_t], "min_conf": float(min_conf), "min_share": float(min_share)}


def whole_body_method(method, body_prior: str = GENERIC_BODY_PRIOR):
    """``method`` (a :class:`~dexavatar.fitting.methods.Method`) for a whole-body fit: a
    sign-language body prior (SignBPoser) is replaced by ``body_prior`` (default the generic
    VPoser-like prior); other presets come back unchanged. Returns ``(method, note)`` with
    ``note`` saying what was done (for the report)."""
    name = str(method.body_prior or "")
    if not name:
        return method, "the preset has no body prior (direct axis-angle body pose), kept"
    if not name.startswith(_SIGNING_PRIORS):
        return method, f"the preset's body prior {name} kept (not an upper-body signing prior)"
    opts = {**method.options, "body_prior": body_prior}
    return (dataclasses.replace(method, options=opts),
            f"body prior {name} (upper-body signing corpus) replaced by {body_prior} (generic full-body corpus)")


def model_torso_points(body_model, betas=None) -> dict[str, np.ndarray]:
    """Rest-pose shoulders and hips of the model (world, metres, zero translation): ``left_shoulder``,
    ``right_shoulder``, ``left_hip``, ``right_hip`` (3,) each, the model keypoints of COCO 5, 6, 11, 12."""
    import torch

    ref = next(body_model.buffers())
    kw = {}
    if betas is not None:
        kw["betas"] = torch.as_tensor(np.asarray(betas), dtype=ref.dtype).reshape(1, -1)
    with torch.no_grad():
        kp = body_model(body_pose=torch.zeros(1, 21, 3, dtype=ref.dtype), vertices=False,
                        **kw).keypoints[0].double().cpu().numpy()
    return {"left_shoulder": kp[_M_LSH], "right_shoulder": kp[_M_RSH], "left_hip": kp[_M_LHIP],
            "right_hip": kp[_M_RHIP]}


def camera_from_body(keypoints, body_model, betas=None, min_conf: float = 0.3, hip_conf: float = LEG_CONF,
                     window: int = 5):
    """Camera and per-frame translation from the shoulders and hips (module doc).

    Parameters
    ----------
    keypoints : Keypoints2D
        COCO-WholeBody detections with ``image_size`` set (``xy`` (T, 133, 2), ``conf`` (T, 133)).
    body_model : BodyModel
    betas : (10,) array, optional
    min_conf : float
        Confidence a shoulder needs.
    hip_conf : float
        Confidence a hip needs.
    window : int
        Running-median window over the frames with a whole-body estimate.

    Returns
    -------
    camera : PinholeCamera
        The video camera (:func:`~dexavatar.video.initialise.video_camera`).
    transl : (T, 3) float32
        SMPL-X translation per frame (``global_orient`` = 0).
    info : dict
        ``depth_m`` (T,) list (None where the frame fell back), ``depth_from`` (T,) list of
        ``"torso height"`` / ``"shoulder width"`` / ``"upper body"`` (the fallback).

    Raises
    ------
    ValueError
        From :func:`~dexavatar.video.initialise.camera_from_torso` when no frame has usable
        shoulders.
    """
    camera, transl_upper = camera_from_torso(keypoints, body_model=body_model, betas=betas, min_conf=min_conf,
                                             window=window)
    xy = np.asarray(keypoints.xy, np.float64)
    conf = np.nan_to_num(np.asarray(keypoints.conf, np.float64))
    ok = np.isfinite(xy).all(-1)
    T = len(xy)
    m = model_torso_points(body_model, betas)
    m_sh = (m["left_shoulder"] + m["right_shoulder"]) / 2
    m_hip = (m["left_hip"] + m["right_hip"]) / 2
    S = float(np.linalg.norm((m["left_shoulder"] - m["right_shoulder"])[:2]))
    D = float(np.linalg.norm((m_sh - m_hip)[:2]))
    f, cx, cy = camera.fx, camera.cx, camera.cy
    depth = np.full(T, np.nan)
    anchor = np.full((T, 3), np.nan)  # the torso centre's translation
    source = ["upper body"] * T
    for t in range(T):
        sh = all(ok[t, i] and conf[t, i] >= min_conf for i in (_LSH, _RSH))
        hp = all(ok[t, i] and conf[t, i] >= hip_conf for i in (_LHIP, _RHIP))
        if not (sh and hp):
            continue
        sh_px = (xy[t, _LSH] + xy[t, _RSH]) / 2
        hip_px = (xy[t, _LHIP] + xy[t, _RHIP]) / 2
        w_px = float(np.linalg.norm(xy[t, _LSH] - xy[t, _RSH]))
        h_px = float(np.linalg.norm(sh_px - hip_px))
        z_w = f * S / w_px if w_px > 1e-6 else np.inf
        z_h = f * D / h_px if h_px > 1e-6 else np.inf
        z = min(z_w, z_h)
        if not np.isfinite(z):
            continue
        source[t] = "torso height" if z_h <= z_w else "shoulder width"
        c_px = (sh_px + hip_px) / 2
        ray = np.array([(c_px[0] - cx) / f, -(c_px[1] - cy) / f, -1.0])
        depth[t] = z
        anchor[t] = ray * z - (m_sh + m_hip) / 2
    good = np.isfinite(depth)
    transl = np.asarray(transl_upper, np.float64).copy()
    if good.any():
        transl_good = _running_median(anchor[good], int(window))
        filled = np.zeros((T, 3))
        filled[good] = transl_good
        transl = np.where(good[:, None], _fill(filled, good), transl)
    info = {"depth_m": [round(float(z), 4) if np.isfinite(z) else None for z in depth], "depth_from": source}
    return camera, transl.astype(np.float32), info


def orientation_from_torso(keypoints, min_conf: float = 0.3, hip_conf: float = LEG_CONF) -> np.ndarray:
    """A start for the orientation stage from the hips and shoulders, ``(T, 3)`` axis-angle float32.

    For the video camera (image right = world +x, image up = world +y): the trunk's up direction
    is the detected hip-midpoint-to-shoulder-midpoint vector ``u`` (pixels, rows down), and the
    roll about the viewing axis that turns +y onto it is ``atan2(-u_x, -u_y)``. Where the body's
    left (left shoulder and hip, COCO 5 and 11) appears to the image left of its right, the body is
    seen from behind: a half turn about the (rolled) up axis is added. Frames without both
    shoulders and both hips get 0 (upright, facing the camera).
    """
    xy = np.asarray(keypoints.xy, np.float64)
    conf = np.nan_to_num(np.asarray(keypoints.conf, np.float64))
    T = len(xy)
    out = np.zeros((T, 3))
    for t in range(T):
        need = [(_LSH, min_conf), (_RSH, min_conf), (_LHIP, hip_conf), (_RHIP, hip_conf)]
        if not all(conf[t, i] >= c and np.isfinite(xy[t, i]).all() for i, c in need):
            continue
        u = (xy[t, _LSH] + xy[t, _RSH]) / 2 - (xy[t, _LHIP] + xy[t, _RHIP]) / 2
        if np.linalg.norm(u) < 1e-6:
            continue
        roll = np.arctan2(-u[0], -u[1])
        # the body's left-right axis in the image, unrolled: + means the left on the image right
        lr = (xy[t, _LSH] - xy[t, _RSH]) + (xy[t, _LHIP] - xy[t, _RHIP])
        c, s = np.cos(-roll), np.sin(-roll)
        lr_x = c * lr[0] + s * lr[1]  # rotation by -roll in image coordinates (rows down)
        turn = [[0.0, 0.0, roll]] + ([[0.0, np.pi, 0.0]] if lr_x < 0 else [])
        out[t] = rotvec_composition(turn)
    return out.astype(np.float32)


def whole_body_priors(method, priors: dict | None, body_model, train_if_missing: str | None = "quick",
                      progress: bool = False, shipped: bool = True) -> dict | None:
    """The priors of a whole-body fit whose preset :func:`whole_body_method` changed.

    ``priors`` None: None (the caller loads the preset's priors as usual). Given: its ``"hand"``
    kept, its ``"body"`` replaced by ``priors["whole_body"]`` when the dict carries one (tests,
    notebooks that loaded it already), else by the preset's body prior loaded (or trained with
    ``train_if_missing``; :func:`~dexavatar.fitting.fit.load_priors`; ``shipped``: the one shipped
    with the kit counts as found)."""
    if priors is None:
        return None
    if priors.get("whole_body") is not None:
        body = priors["whole_body"]
    elif not method.body_prior:
        body = None
    else:
        body = load_priors(dataclasses.replace(method, options={**method.options, "hand_prior": ""}), body_model,
                           train_if_missing=train_if_missing, progress=progress, shipped=shipped)["body"]
    return {**priors, "body": body}


# ------------------------------------------------------------------ a synthetic whole-body input
def standing_pose() -> dict:
    """A standing pose with the legs and arms off the rest pose, ``{"body_pose": (21, 3)}``
    float32 axis-angle: arms lowered 55 degrees from the T-pose with the elbows bent 30, the left
    knee bent 25 degrees with its hip flexed 15 (one foot a little forward), the right hip
    abducted 8 degrees. The frames' conventions are docs/conventions.md's (x = the body's left, y = up)."""
    body = np.zeros((21, 3), np.float32)
    for joint, rot in (("left_shoulder", (("z", -55.0),)), ("right_shoulder", (("z", 55.0),)),
                       ("left_elbow", (("y", -30.0),)), ("right_elbow", (("y", 30.0),)),
                       ("left_hip", (("x", -15.0),)), ("left_knee", (("x", 25.0),)),
                       ("right_hip", (("z", -8.0),))):
        body[joint_index(joint) - 1] = np.asarray(axis_rotations(*rot), np.float32)
    return {"body_pose": body}


def standing_keypoints(body_model, image_size=(600, 800), distance_m: float = 3.0, yaw_deg: float = 15.0,
                       roll_deg: float = 0.0, body_pose=None) -> dict:
    """The body model standing ``distance_m`` in front of the video camera, its keypoints projected.

    The pelvis is placed on the optical axis at ``distance_m``; the body turned by ``yaw_deg``
    about its vertical and rolled by ``roll_deg`` in the image plane. Keypoints are exact
    (confidence 1 where the model provides the COCO-WholeBody point, 0 for the 68 face points).

    Returns ``{"keypoints": Keypoints2D (coco_wholebody, (1, 133, 2)), "openpose": {"body" (25, 3),
    "lhand" (21, 3), "rhand" (21, 3)} (x, y, confidence rows of OpenPose BODY25 + hands),
    "camera": PinholeCamera, "params": {"global_orient" (1, 3), "body_pose" (1, 21, 3),
    "transl" (1, 3)}, "uv": (1, 76, 2) model keypoints in pixels}``.
    """
    import torch

    W, H = int(image_size[0]), int(image_size[1])
    camera = video_camera((W, H))
    pose = standing_pose()["body_pose"] if body_pose is None else np.asarray(body_pose, np.float32)
    turn = [[0.0, 0.0, np.radians(roll_deg)], [0.0, np.radians(yaw_deg), 0.0]]  # roll after yaw
    orient = rotvec_composition(turn).astype(np.float32)[None]
    dtype = body_model.v_template.dtype
    with torch.no_grad():
        rest = body_model(body_pose=torch.zeros(1, 21, 3, dtype=dtype), vertices=False).keypoints[0, 0].double().numpy()
        kw = dict(body_pose=torch.as_tensor(pose[None], dtype=dtype), global_orient=torch.as_tensor(orient, dtype=dtype))
        transl = np.array([[0.0, 0.0, -float(distance_m)]]) - rest[None]
        kp3 = body_model(**kw, transl=torch.as_tensor(transl, dtype=dtype), vertices=False).keypoints.double().numpy()
    uv = project(kp3, camera)
    xy, valid = select(uv, COCO_WHOLEBODY)
    conf = np.broadcast_to(valid.astype(np.float32), xy.shape[:2]).copy()
    op = {k: np.concatenate([v[0], np.ones((len(v[0]), 1))], axis=1) for k, v in to_openpose(uv).items()}
    return {"keypoints": Keypoints2D(xy.astype(np.float32), conf, "coco_wholebody", (W, H), "standing", [0]),
            "openpose": op, "camera": camera, "uv": uv,
            "params": {"global_orient": orient, "body_pose": pose[None], "transl": transl.astype(np.float32)}}


def write_openpose_json(path, openpose: dict, keep=None) -> Path:
    """Write one OpenPose ``*_keypoints.json`` (one person: BODY25 + both hands, ``(N, 3)`` rows of
    x, y, confidence) as :func:`standing_keypoints` returns them; ``keep`` (optional dict part ->
    (N,) bool) zeroes the points not kept (x = y = confidence = 0, OpenPose's 'not detected')."""
    from pathlib import Path

    person = {}
    for part, key in (("body", "pose_keypoints_2d"), ("lhand", "hand_left_keypoints_2d"),
                      ("rhand", "hand_right_keypoints_2d")):
        rows = np.asarray(openpose[part], np.float64).copy()
        if keep is not None and part in keep:
            rows[~np.asarray(keep[part], bool)] = 0.0
        person[key] = [round(float(x), 3) for x in rows.reshape(-1)]
    person["face_keypoints_2d"] = []
    path = Path(path)
    write_json(path, {"version": 1.3, "people": [person]}, indent=None)
    return path
