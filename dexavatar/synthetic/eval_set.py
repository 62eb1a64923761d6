"""Synthetic evaluation set (docs/conventions.md, evaluation protocol and synthetic world): stands in for the SGNify mocap set.

57 signs (15 one-handed, 42 two-handed), each by a held-out synthetic signer (its own betas, not
drawn from the corpora's streams), of one sign's motion from the body corpus generator
(:func:`dexavatar.synthetic.body_corpus.sign_sequence` with one sign; one-handed signs keep the other arm at
rest; hands from the manual-alphabet handshapes). The central segment of ``frames_per_sign``
frames around the sign is kept (edge frames repeated if the sequence is shorter), and a camera
frames the upper body (pelvis to above the head) at 514 x 300, as SGNify's crops.

Per sign (``EvalSet.sign(i)``, and ``folder/signs/<name>.npz`` when ``folder`` is given):

=========================  ====================================================================
``betas`` (10,)            the signer's shape
``global_orient``, ``transl`` (T, 3)  zeros (the body stands at the origin)
``body_pose`` (T, 21, 3)   ground truth; ``left_hand_pose`` / ``right_hand_pose`` (T, 15, 3)
``joints3d`` (T, 76, 3)    ground-truth model keypoints (world, metres)
``gt_kp2d`` (T, 133, 2)    ground-truth COCO-WholeBody projections; ``kp_valid`` (133,) bool
``kp2d`` (T, 133, 2)       Sapiens-like detections; ``kp_conf`` (T, 133) in [0, 1]
``occluded`` (T, 133)      bool, from the rendered depth (all False when occlusion is off)
``in_frame`` (T, 133)      bool: the true projection is inside the image (else confidence x 0.1)
``swapped`` (T,)           bool: the two hands' 21 points were exchanged in this frame
``hamer_{left,right}_kp2d`` (T, 21, 2), ``hamer_{left,right}_kp3d`` (T, 21, 3) (wrist-relative),
``hamer_{left,right}_hand_pose`` (T, 15, 3)  HaMeR-like per-hand outputs (truth + noise)
``init_*``                 SMPLer-X-like start: ``init_betas``, ``init_body_pose``,
                           ``init_{left,right}_hand_pose`` (truth blended toward the mean pose
                           by ``regressor_bias`` + noise; the mean is the arms-down standing pose
                           (:func:`~dexavatar.anatomy.poses.demo_pose` "arms_down", the
                           average of the everyday poses a regressor learns from) and
                           the relaxed handshape), ``init_cam_t`` (T, 3) (camera
                           translation + noise)
``camera_K`` (3, 3), ``camera_R``, ``camera_t``  the camera (OpenCV convention)
``frame_ids`` (T,)         indices of the kept frames in the generated sequence
``track_kp2d`` (N, 133, 2), ``track_conf`` (N, 133)
                           the whole detected track of a one-handed sign: Sapiens-like
                           detections of every frame of the generated sequence (N >= T: rest,
                           approach, the sign, retreat, rest), as a real SGNify folder holds the
                           whole keypoint sequence of a sign beside its central segment. Frames
                           ``frame_ids`` carry exactly ``kp2d`` / ``kp_conf``; the other frames
                           get the same detector model (occlusion from the rendered depth of
                           every 3rd of them) from a random stream of their own, so the kept
                           frames' arrays are unchanged by the track. The Hand Decision Maker
                           reads it (:class:`~dexavatar.fitting.observations.SignObservations`
                           ``decision_track``); the fits never do. Two-handed signs have none
                           (the decider only decides one-handed signs, and the depth renders
                           are the slow part of the set)
=========================  ====================================================================

Labels (``EvalSet.signs``): name, one_handed, dominant, frames, signer betas.

Detector error model: Gaussian pixel noise ``kp_noise_px`` (hands: ``hand_noise_px``), plus a blur
error along each point's image velocity, ``blur_factor`` x speed (px / frame) x N(0, 1);
occluded points (camera depth behind the rendered depth map by more than how deep the point sits
under the skin, `_DEPTH_TOL`: 1.5 cm for finger joints to 10-14 cm for shoulders and hips) get
confidence x ``occluded_conf`` and noise x ``occluded_noise_scale``, and are missed (confidence
0) with probability ``occluded_miss``; any point's confidence is dropped (x U(0, 0.5)) with
probability ``conf_drop``; the hands' points are exchanged with probability ``swap_prob`` per frame.
Fast points also lose confidence, x exp(-``blur_conf`` x speed) (0 by default), and the occlusion
tolerances are ``_DEPTH_TOL`` x ``occlusion_tol_scale`` (1 by default).

Corruptions for the robustness study (notebook 09): :func:`corrupted_config` ``(base, kind, level)``
returns ``base`` with one corruption's severity applied; the ground truth (signers, motion, GT
parameters, meshes, camera) is identical at every level for the same seed, because every random
draw before the detector model is unchanged and the detector model draws the same numbers at
every setting: only the detector outputs (``kp2d``, ``kp_conf``, ``occluded``) change, plus the
frames that :func:`dexavatar.synthetic.eval_export.render_sign_frames` renders (``render_blur_frames``,
``image_noise_std``). Level 0 is ``base`` itself; level L adds ``table[L] - table[0]`` to each
parameter (``occlusion_tol_scale`` and the render settings are set, not added; ``occlusion`` is
switched on for every occlusion level > 0); fractional levels interpolate linearly;
probabilities are clipped to [0, 1]. :data:`CORRUPTION_LEVELS`:

=========  ========================  =======  ======  ======  ======
kind       parameter                 0        1       2       3
=========  ========================  =======  ======  ======  ======
blur       ``blur_factor``           0.15     0.40    0.80    1.20
blur       ``blur_conf`` (/ px/frm)  0        0.010   0.020   0.040
blur       ``render_blur_frames``    0        0.5     1.0     1.5
occlusion  ``occluded_conf``         0.35     0.25    0.15    0.05
occlusion  ``occluded_miss``         0.20     0.35    0.50    0.70
occlusion  ``occluded_noise_scale``  3.0      4.0     6.0     8.0
occlusion  ``occlusion_tol_scale``   1.0      0.8     0.6     0.4
noise      ``image_noise_std``       0        10      20      40
noise      ``kp_noise_px``           2.0      3.0     4.5     7.0
noise      ``hand_noise_px``         1.5      2.5     4.0     6.0
noise      ``conf_drop``             0.03     0.06    0.10    0.15
=========  ========================  =======  ======  ======  ======

``blur`` = motion blur: a larger velocity-dependent error along each point's image motion and
lower confidence on fast points; rendered frames average the mesh over ``render_blur_frames``
frames of motion. ``occlusion`` = self-occlusion severity: occluded points keep less confidence,
are missed more often and get more noise, and thinner depth margins make more points count as
hidden. ``noise`` = Gaussian image noise (sigma ``image_noise_std`` grey levels in the rendered
frames): larger keypoint noise everywhere and more confidence drops.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from dexavatar.anatomy import body_frames, hand_angles_to_pose, hand_frames
from dexavatar.anatomy.poses import demo_pose
from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, OPENPOSE_LHAND, OPENPOSE_RHAND, select
from dexavatar.camera import PinholeCamera, front_camera, project, world_to_camera
from dexavatar.config import ProfiledConfig
from dexavatar.io.jsonio import dumps_json
from dexavatar.render import render_depth
from dexavatar.synthetic.body_corpus import BodyCorpusConfig, sign_sequence
from dexavatar.synthetic.handshapes import HANDSHAPES, handshape_angles
from dexavatar.synthetic.signing_space import rest_joints

__all__ = ["EvalSetConfig", "EvalSet", "generate_eval_set", "occluded_points", "in_frame", "LHAND", "RHAND",
           "corrupted_config", "CORRUPTION_LEVELS", "ROBUSTNESS_KINDS"]

LHAND = slice(91, 112)
RHAND = slice(112, 133)
_STREAM = 77  # a stream apart from the corpora's (common._STREAMS): held-out signers and signs


# The evaluation profiles' sizes are ``eval_set`` of :data:`dexavatar.config.PROFILES`. ``quick``
# is sized for its question: enough signs for a bootstrap over signs to give intervals narrower
# than the differences the paper's tables report between methods, and at least 4 one-handed signs
# for the Hand Decision Maker and the one-handed rule; ``full`` is the released set's size.


@dataclass(frozen=True)
class EvalSetConfig(ProfiledConfig):
    """Sizes and error levels. Defaults: the full-size set (57 signs x 50 frames).

    Profiles (``eval_set`` of :data:`dexavatar.config.PROFILES`):
    :meth:`tiny` (3 x 4, occlusion off, for tests), :meth:`quick` (16 x 16) and :meth:`full`
    (57 x 50 = 2,850 frames, the real set's 2,872).
    """

    PROFILE_ENTRY = "eval_set"

    num_signs: int = 57
    one_handed: int = 15
    frames_per_sign: int = 50
    frames_spread: float = 0.0         # central segment length ~ frames_per_sign x U(1 -+ spread)
    fps: float = 30.0
    width: int = 514
    height: int = 300
    seed: int = 0
    betas_std: float = 0.8
    num_betas: int = 10
    left_handed_share: float = 0.10
    kp_noise_px: float = 2.0
    hand_noise_px: float = 1.5
    conf_drop: float = 0.03
    swap_prob: float = 0.02
    blur_factor: float = 0.15
    regressor_bias: float = 0.1        # calibrated: init-only UBody(-F) ~ 52 mm, between OSX (47) and SGNify (56), Table 1
    param_noise: float = 0.03          # rad, SMPLer-X-like body / hand parameters
    hamer_pose_noise: float = 0.04     # rad, HaMeR-like hand pose
    hamer_kp3d_noise: float = 0.004    # m
    cam_t_noise: float = 0.03          # m
    occlusion: bool = True
    occluded_conf: float = 0.35
    occluded_noise_scale: float = 3.0
    occluded_miss: float = 0.2
    blur_conf: float = 0.0             # confidence x exp(-blur_conf x speed (px / frame))
    occlusion_tol_scale: float = 1.0   # x _DEPTH_TOL (smaller: more points count as hidden)
    render_blur_frames: float = 0.0    # rendered frames: motion blur over this many frames
    image_noise_std: float = 0.0       # rendered frames: Gaussian noise sigma, grey levels (0-255)

    def __post_init__(self):
        if not 0 <= self.one_handed <= self.num_signs:
            raise ValueError(f"one_handed must be in [0, num_signs], got {self.one_handed}")
        if self.frames_per_sign < 1:
            raise ValueError("frames_per_sign must be positive")
        if not 0.0 <= self.frames_spread < 1.0:
            raise ValueError("frames_spread must be in [0, 1)")
        for name in ("conf_drop", "swap_prob", "occluded_miss", "regressor_bias"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1]")
        for name in ("blur_conf", "render_blur_frames", "image_noise_std"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if self.occlusion_tol_scale <= 0:
            raise ValueError("occlusion_tol_scale must be positive")


@dataclass
class EvalSet:
    """The generated set: ``signs`` (labels per sign), ``arrays`` (one dict per sign)."""

    config: EvalSetConfig
    signs: list[dict]
    arrays: list[dict]
    folder: Path | None = None
    seconds: float = 0.0
    files: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.signs)

    def sign(self, i: int) -> dict:
        return self.arrays[i]

    def camera(self, i: int):
        a = self.arrays[i]
        K = a["camera_K"]
        return PinholeCamera(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                             self.config.width, self.config.height, a["camera_R"], a["camera_t"])

    def summary(self) -> pd.DataFrame:
        rows = []
        for s, a in zip(self.signs, self.arrays):
            valid = a["kp_valid"]
            err = np.linalg.norm(a["kp2d"] - a["gt_kp2d"], axis=-1)[:, valid]
            rows.append({"name": s["name"], "one_handed": s["one_handed"], "dominant": s["dominant"],
                         "frames": s["frames"], "mean_kp_err_px": float(err.mean()),
                         "mean_conf": float(a["kp_conf"][:, valid].mean()),
                         "occluded_share": float(a["occluded"][:, valid].mean()),
                         "swapped_frames": int(a["swapped"].sum())})
        return pd.DataFrame(rows)


# ------------------------------------------------------------------------------------------
def _central(frames_sign: np.ndarray, T: int, L: int) -> np.ndarray:
    """Indices of the L frames centred on the sign (edge frames repeated when T < L)."""
    idx = np.flatnonzero(frames_sign >= 0)
    centre = 0.5 * (idx[0] + idx[-1]) if len(idx) else 0.5 * (T - 1)
    start = int(round(centre - (L - 1) / 2))
    start = min(max(start, 0), max(T - L, 0))
    return np.clip(np.arange(start, start + L), 0, T - 1)


def _upper_body_camera(joints: np.ndarray, width: int, height: int):
    """A front camera framing pelvis to above the head (the SGNify crop above the pelvis)."""
    pelvis, head = joints[:, 0].mean(0), joints[:, 15].mean(0)
    top, bottom = head[1] + 0.15, pelvis[1] - 0.02
    target = (float(pelvis[0]), float(0.5 * (top + bottom)), float(pelvis[2]))
    return front_camera(width, height, target=target, extent=float(1.1 * (top - bottom)))


def _detections(cfg: EvalSetConfig, rng, gt_uv, valid, occluded):
    """Sapiens-like COCO-WholeBody detections from the true projections (T, 133, 2)."""
    T, K, _ = gt_uv.shape
    vel = np.gradient(gt_uv, axis=0) if T > 1 else np.zeros_like(gt_uv)
    speed = np.linalg.norm(vel, axis=-1)
    direction = vel / np.maximum(speed, 1e-9)[..., None]
    sigma = np.full(K, cfg.kp_noise_px)
    sigma[91:] = cfg.hand_noise_px
    sigma = np.broadcast_to(sigma, (T, K)) * np.where(occluded, cfg.occluded_noise_scale, 1.0)
    noise = rng.normal(size=(T, K, 2)) * sigma[..., None]
    blur = (cfg.blur_factor * speed * rng.normal(size=(T, K)))[..., None] * direction
    xy = gt_uv + noise + blur
    err = np.linalg.norm(noise + blur, axis=-1)
    conf = np.clip(rng.normal(0.92, 0.03, (T, K)), 0.0, 1.0) * np.exp(-err / 40.0)
    if cfg.blur_conf > 0:
        conf = conf * np.exp(-cfg.blur_conf * speed)
    conf = np.where(occluded, conf * cfg.occluded_conf, conf)
    conf = np.where(occluded & (rng.random((T, K)) < cfg.occluded_miss), 0.0, conf)
    conf = np.where(rng.random((T, K)) < cfg.conf_drop, conf * rng.uniform(0, 0.5, (T, K)), conf)
    conf = np.where(valid[None], conf, 0.0)
    xy = np.where(valid[None, :, None], xy, 0.0)
    swapped = rng.random(T) < cfg.swap_prob
    for a in (xy, conf):
        left = a[swapped, LHAND].copy()
        a[swapped, LHAND] = a[swapped, RHAND]
        a[swapped, RHAND] = left
    return xy.astype(np.float32), np.clip(conf, 0, 1).astype(np.float32), swapped


# how deep (m) a COCO-WholeBody keypoint lies under the skin: joints sit inside the limbs
_DEPTH_TOL = np.full(133, 0.02)
_DEPTH_TOL[5:7] = 0.10   # shoulders
_DEPTH_TOL[7:9] = 0.07   # elbows
_DEPTH_TOL[9:11] = 0.04  # wrists
_DEPTH_TOL[11:17] = 0.14  # hips, knees, ankles
_DEPTH_TOL[91:] = 0.015  # finger joints
_DEPTH_TOL[[91, 112]] = 0.03  # hand roots (the wrists)


#: kind -> parameter -> values at levels 0, 1, 2, 3 (see the module doc's table)
CORRUPTION_LEVELS = {
    "blur": {"blur_factor": (0.15, 0.40, 0.80, 1.20), "blur_conf": (0.0, 0.01, 0.02, 0.04),
             "render_blur_frames": (0.0, 0.5, 1.0, 1.5)},
    "occlusion": {"occluded_conf": (0.35, 0.25, 0.15, 0.05), "occluded_miss": (0.20, 0.35, 0.50, 0.70),
                  "occluded_noise_scale": (3.0, 4.0, 6.0, 8.0), "occlusion_tol_scale": (1.0, 0.8, 0.6, 0.4)},
    "noise": {"image_noise_std": (0.0, 10.0, 20.0, 40.0), "kp_noise_px": (2.0, 3.0, 4.5, 7.0),
              "hand_noise_px": (1.5, 2.5, 4.0, 6.0), "conf_drop": (0.03, 0.06, 0.10, 0.15)},
}
ROBUSTNESS_KINDS = tuple(CORRUPTION_LEVELS)
_SET_NOT_ADDED = {"occlusion_tol_scale", "render_blur_frames", "image_noise_std"}
_PROBABILITIES = {"occluded_conf", "occluded_miss", "conf_drop"}


def corrupted_config(base: EvalSetConfig, kind: str, level: int | float) -> EvalSetConfig:
    """``base`` with the ``kind`` corruption ("blur", "occlusion", "noise") at severity ``level``
    (0 = ``base``; up to 3; fractions interpolate). Only detector outputs and rendered frames
    change; the ground truth stays the same (module doc, table :data:`CORRUPTION_LEVELS`)."""
    from dataclasses import replace

    if kind not in CORRUPTION_LEVELS:
        raise ValueError(f"unknown corruption kind {kind!r}; expected one of {ROBUSTNESS_KINDS}")
    top = len(next(iter(CORRUPTION_LEVELS[kind].values()))) - 1
    level = float(level)
    if not 0.0 <= level <= top:
        raise ValueError(f"corruption level must be in [0, {top}], got {level}")
    if level == 0:
        return base
    grid = np.arange(top + 1)
    changes = {}
    for name, values in CORRUPTION_LEVELS[kind].items():
        value = float(np.interp(level, grid, values))
        if name not in _SET_NOT_ADDED:
            value = getattr(base, name) + value - values[0]
        if name in _PROBABILITIES:
            value = min(max(value, 0.0), 1.0)
        changes[name] = max(value, 0.0) if name != "occlusion_tol_scale" else value
    if kind == "occlusion":
        changes["occlusion"] = True
    return replace(base, **changes)


def in_frame(uv, width: int, height: int) -> np.ndarray:
    """(..., K) bool: the projection lies inside the image."""
    return (uv[..., 0] >= 0) & (uv[..., 0] < width) & (uv[..., 1] >= 0) & (uv[..., 1] < height)


def occluded_points(vertices, faces, points, camera, tolerance=_DEPTH_TOL) -> np.ndarray:
    """(T, K) bool: points inside the image that lie behind the rendered surface by more than
    ``tolerance`` (per point, metres: how deep the keypoint sits under the skin)."""
    out = []
    tol = np.broadcast_to(np.asarray(tolerance, np.float64), (points.shape[1],))
    for v, p in zip(vertices, points):
        depth = render_depth(v, faces, camera)
        cam = world_to_camera(np.asarray(p, np.float64), camera)
        z = cam[:, 2]
        u = np.round(camera.fx * cam[:, 0] / np.maximum(z, 1e-6) + camera.cx)
        r = np.round(camera.fy * cam[:, 1] / np.maximum(z, 1e-6) + camera.cy)
        inside = (z > 0) & (u >= 0) & (u < camera.width) & (r >= 0) & (r < camera.height)
        surface = np.zeros(len(p))
        surface[inside] = depth[r[inside].astype(int), u[inside].astype(int)]
        out.append(inside & (surface > 0) & (z > surface + tol))
    return np.stack(out)


_TRACK_STRIDE = 3  # frames of the track outside the kept ones: occlusion from every 3rd frame's depth


def _track_detections(cfg: EvalSetConfig, i: int, model, seq: dict, betas, keep, camera, valid, occluded_keep,
                      xy_keep, conf_keep):
    """The whole detected track of sign ``i`` (module doc, ``track_kp2d`` / ``track_conf``):
    ``(xy (N, 133, 2), conf (N, 133))`` over the N frames of the generated sequence ``seq``.

    The kept frames ``keep`` (T,) take ``xy_keep`` (T, 133, 2) / ``conf_keep`` (T, 133) as they
    are; the other frames are posed, projected with ``camera``, tested for occlusion (when the
    config has it; the depth is rendered on every ``_TRACK_STRIDE``-th of them, 1/10 s apart at
    30 fps, and each frame takes the nearest rendered frame's occlusion) and detected with
    :func:`_detections` drawing from the stream ``[seed, _STREAM, 2, i]``, which no other array of
    the set uses."""
    N = len(seq["body_pose"])
    dtype = model.v_template.dtype
    with torch.no_grad():
        res = model(betas=torch.as_tensor(np.tile(betas, (N, 1)), dtype=dtype),
                    **{k: torch.as_tensor(seq[k], dtype=dtype) for k in ("body_pose", "left_hand_pose",
                                                                          "right_hand_pose")})
    coco3d, _ = select(res.keypoints.double().numpy(), COCO_WHOLEBODY)
    gt_uv = np.where(valid[:, None], project(coco3d, camera), 0.0)
    kept = np.zeros(N, bool)
    kept[keep] = True
    occluded = np.zeros((N, 133), bool)
    occluded[keep] = occluded_keep
    rest = np.flatnonzero(~kept)
    if cfg.occlusion and len(rest):  # depth rendered every _TRACK_STRIDE-th frame, held to its neighbours
        probe = rest[::_TRACK_STRIDE]
        verts = res.vertices.double().numpy()[probe]
        occ = occluded_points(verts, model.faces_np, coco3d[probe], camera,
                              _DEPTH_TOL * cfg.occlusion_tol_scale) & valid[None]
        nearest = np.abs(rest[:, None] - probe[None]).argmin(1)
        occluded[rest] = occ[nearest]
    rng = np.random.default_rng([cfg.seed, _STREAM, 2, i])
    xy, conf, _ = _detections(cfg, rng, gt_uv, valid, occluded)
    inside = in_frame(gt_uv, cfg.width, cfg.height) & valid[None]
    conf = np.where(inside, conf, conf * 0.1).astype(np.float32)
    xy[keep], conf[keep] = xy_keep, conf_keep
    return xy.astype(np.float32), conf.astype(np.float32)


def generate_eval_set(config: EvalSetConfig | None = None, model=None, folder: str | Path | None = None,
                      progress: bool = False) -> EvalSet:
    """Generate the evaluation set (see the module doc); write it to ``folder`` when given."""
    from tqdm.auto import tqdm


    if model is None:
        raise ValueError("generate_eval_set needs the body model")
    cfg = config or EvalSetConfig()
    t0 = time.perf_counter()
    fb, fh = body_frames(model), hand_frames(model)
    shapes = sorted(HANDSHAPES)
    faces = model.faces_np
    order = np.random.default_rng([cfg.seed, _STREAM, 0]).permutation(cfg.num_signs)
    one_mask = np.zeros(cfg.num_signs, bool)
    one_mask[order[:cfg.one_handed]] = True
    dtype = model.v_template.dtype

    mean_body = demo_pose("arms_down", model)["body_pose"][0].double().numpy()
    mean_hand = {s: hand_angles_to_pose(torch.as_tensor(handshape_angles("relaxed")), s, fh).double().numpy()
                 for s in ("left", "right")}
    signs, arrays, files = [], [], []
    folder = Path(folder) if folder is not None else None
    for i in tqdm(range(cfg.num_signs), desc="eval set", disable=not progress):
        rng = np.random.default_rng([cfg.seed, _STREAM, 1, i])
        one = bool(one_mask[i])
        betas = rng.normal(0.0, cfg.betas_std, cfg.num_betas)
        dominant = "left" if rng.random() < cfg.left_handed_share else "right"
        speed = float(rng.uniform(0.8, 1.25))
        J0 = rest_joints(model, betas[None])[0]
        bcfg = BodyCorpusConfig(signs_per_sequence=1, two_handed_share=0.0 if one else 1.0, fps=cfg.fps)
        out = sign_sequence(bcfg, rng, J0, dominant, speed, fb, fh, shapes)
        L = cfg.frames_per_sign
        if cfg.frames_spread > 0:
            L = max(1, int(round(L * rng.uniform(1 - cfg.frames_spread, 1 + cfg.frames_spread))))
        keep = _central(out["sign"], len(out["body_pose"]), L)
        T = len(keep)
        gt = {"body_pose": out["body_pose"][keep], "left_hand_pose": out["left_hand_pose"][keep],
              "right_hand_pose": out["right_hand_pose"][keep]}
        with torch.no_grad():
            res = model(betas=torch.as_tensor(np.tile(betas, (T, 1)), dtype=dtype),
                        **{k: torch.as_tensor(v, dtype=dtype) for k, v in gt.items()})
        verts = res.vertices.double().numpy()
        kp3d = res.keypoints.double().numpy()
        camera = _upper_body_camera(kp3d, cfg.width, cfg.height)
        coco3d, valid = select(kp3d, COCO_WHOLEBODY)
        gt_uv = np.where(valid[:, None], project(coco3d, camera), 0.0)  # the 68 face points: 0, invalid
        occluded = (occluded_points(verts, faces, coco3d, camera, _DEPTH_TOL * cfg.occlusion_tol_scale)
                    if cfg.occlusion else np.zeros((T, 133), bool))
        occluded &= valid[None]
        xy, conf, swapped = _detections(cfg, rng, gt_uv, valid, occluded)
        inside = in_frame(gt_uv, cfg.width, cfg.height) & valid[None]
        conf = np.where(inside, conf, conf * 0.1).astype(np.float32)  # detectors barely see out-of-frame points
        track = {}
        if one:  # the Hand Decision Maker's input; it only decides one-handed signs (module doc)
            track_xy, track_conf = _track_detections(cfg, i, model, out, betas, keep, camera, valid, occluded, xy, conf)
            track = {"track_kp2d": track_xy, "track_conf": track_conf}
        a = {"betas": betas.astype(np.float32), "global_orient": np.zeros((T, 3), np.float32),
             "transl": np.zeros((T, 3), np.float32),
             **{k: v.astype(np.float32) for k, v in gt.items()},
             "joints3d": kp3d.astype(np.float32), "gt_kp2d": gt_uv.astype(np.float32), "kp_valid": valid,
             "kp2d": xy, "kp_conf": conf, "occluded": occluded, "in_frame": inside, "swapped": swapped,
             "frame_ids": keep.astype(np.int32), **track,
             "camera_K": camera.K.astype(np.float64), "camera_R": np.asarray(camera.R, np.float64),
             "camera_t": np.asarray(camera.t, np.float64)}
        for side, idx in (("left", OPENPOSE_LHAND), ("right", OPENPOSE_RHAND)):
            h3 = kp3d[:, idx]
            h2 = project(h3, camera) + rng.normal(0, cfg.hand_noise_px, (T, 21, 2))
            rel = h3 - h3[:, :1] + rng.normal(0, cfg.hamer_kp3d_noise, (T, 21, 3))
            a[f"hamer_{side}_kp2d"] = h2.astype(np.float32)
            a[f"hamer_{side}_kp3d"] = rel.astype(np.float32)
            pose = gt[f"{side}_hand_pose"]
            a[f"hamer_{side}_hand_pose"] = (pose + rng.normal(0, cfg.hamer_pose_noise, pose.shape)).astype(np.float32)
            init = (1 - cfg.regressor_bias) * pose + cfg.regressor_bias * mean_hand[side]
            a[f"init_{side}_hand_pose"] = (init + rng.normal(0, cfg.param_noise, pose.shape)).astype(np.float32)
        bp = gt["body_pose"]
        a["init_body_pose"] = ((1 - cfg.regressor_bias) * bp + cfg.regressor_bias * mean_body
                               + rng.normal(0, cfg.param_noise, bp.shape)).astype(np.float32)
        a["init_betas"] = ((1 - cfg.regressor_bias) * betas + rng.normal(0, 0.1, betas.shape)).astype(np.float32)
        a["init_cam_t"] = (np.asarray(camera.t)[None] + rng.normal(0, cfg.cam_t_noise, (T, 3))).astype(np.float32)
        shape = out["script"][0]["shape"]
        name = f"E{i:03d}_{'one' if one else out['script'][0]['kind']}_{shape}"
        label = {"index": i, "name": name, "one_handed": one, "dominant": dominant, "frames": T,
                 "kind": out["script"][0]["kind"], "handshape": shape, "speed": round(speed, 6),
                 "betas": np.round(betas, 6).tolist()}
        signs.append(label)
        arrays.append(a)
        if folder is not None:
            path = folder / "signs" / f"{name}.npz"
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(path, **a)
            files.append(path)
    result = EvalSet(cfg, signs, arrays, folder, time.perf_counter() - t0, files)
    if folder is not None:
        manifest = {"set": "eval", "config": asdict(cfg), "signs": [
            {**s, "file": f"signs/{s['name']}.npz"} for s in signs],
            "total_frames": int(sum(s["frames"] for s in signs)), "seconds": round(result.seconds, 3)}
        (folder / "manifest.json").write_text(dumps_json(manifest, indent=1))
    return result
