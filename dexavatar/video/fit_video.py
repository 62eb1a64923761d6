"""Fit your own video on a CPU: one call from a clip (or its keypoints) to fitted SMPL-X meshes.

:func:`fit_video` chains the pieces of :mod:`dexavatar.video` with the DexAvatar fit
(docs/architecture.md), replacing the learned regressors (SMPLer-X, HaMeR) the paper starts from by
what a CPU can do without them:

1. **Input** (:func:`load_video_input`): a video file or a folder of frames (read with
   :func:`~dexavatar.video.io.read_frames`, then MediaPipe Holistic,
   :func:`~dexavatar.video.detect.detect_holistic`), or keypoints only: a pose-format ``.pose``
   file, an MMPose COCO-WholeBody predictions ``.json``, or a folder of Sapiens (COCO-WholeBody)
   or OpenPose ``*_keypoints.json`` files. Keypoint-only inputs have no frames: the overlays are
   drawn over a white background of the image size, which the file must record or
   ``image_size`` must give. Frames without a person keep confidence 0 (never dropped) and are
   flagged by the fit (``no_keypoints``); a clip where no frame has a person is an error.
2. **Initialisation without regressors** (:func:`initialise`):

   - camera and per-frame translation from the torso (:func:`~dexavatar.video.initialise.camera_from_torso`:
     the fixed video camera at the origin, depth from the shoulder width by similar triangles);
   - orientation: upright and facing the camera, refined per frame on the torso alone (nose,
     eyes, ears, shoulders, and the hips where the detector is confident) under an orientation
     prior, the body at the prior's mean pose (:func:`~dexavatar.video.upright.fit_orientation`;
     weak where the torso shows the orientation, as a sideways lean, strong where it does not,
     as a pitch toward the camera), then a running median over 5 frames;
   - whole-body input (hips, knees and ankles detected with confidence; ``whole_body``,
     :mod:`dexavatar.video.whole_body`): depth from the torso height as well as the shoulder
     width, the orientation started from hips and shoulders, the leg points in the data terms of
     the body step and the fit, and the generic full-body prior in place of SignBPoser;
   - body: the body prior's mean pose (:func:`prior_mean_pose`, in rotation space) refined on the 2D torso and arm
     keypoints by one short LBFGS stage, the DexAvatar preset with the overrides of
     :data:`BODY_INIT_OVERRIDES`: only the data term (body joints: shoulders, elbows, wrists;
     face points: nose, eyes, ears; hands and lower body off; robust scale
     :data:`BODY_INIT_SIGMA_HEIGHTS` image heights, nearly least squares) and the body latent
     prior, free = the body latent only (orientation and translation held), frames independent;
   - points outside the image (beyond 2 % of its size) have their confidence scaled by 0.1
     first (:func:`~dexavatar.video.detect.weaken_offimage`): a detector's guesses for joints
     the frame cuts off;
   - hands: the hand prior's mean pose (``prior.decode_hand(z = 0, side)``), which is also the
     hand "regressor" target of the init supervision (the ``hands`` of the observations).

3. **Fit**: :func:`~dexavatar.fitting.fit.fit_signs` with the DexAvatar preset (or another
   ``method``): three LBFGS stages over the body and hand latents, frame after frame with the
   temporal term. The global orientation stays where the initialisation put it, also for a
   preset that frees it (``free_orientation=True`` lets the preset decide); ``report.json``
   records how far the fitted trunk leans from the image's vertical in every frame
   (``orientation``, :func:`~dexavatar.video.upright.body_tilt`). ``one_handed=True`` lets the Hand Decision Maker (released rule) pick the
   dominant hand from the wrists' motion; ``None`` / ``False`` fits both hands. Frames whose
   fitted torso points ended far from their detections and from the initialisation (a hand the
   arm could not reach pulled the spine over) are fitted again with the hands weaker
   (:func:`~dexavatar.video.refit.refit_lost_frames`; ``report.json``'s ``refit``, flag
   ``refit_torso_lost``).
4. **Outputs** in ``out/``, written only after the fit succeeded (built in a temporary folder
   next to ``out`` and moved into place):

   ====================  =====================================================================
   ``params.npz``        per-frame SMPL-X parameters, latents, camera (:func:`~dexavatar.fitting.outputs.save_fit`)
   ``fit.json``          method, Hand Decision Maker verdict, per-frame flags
   ``losses.csv``        per-term loss history
   ``keypoints.npz``     the 2D keypoints fitted to (``xy`` (T, 133, 2), ``conf``, ``image_size``, ``fps``)
   ``init.npz``          the regressor-free initialisation (``body_pose``, hands, ``global_orient``, ``transl``)
   ``meshes/``           ``frame_000000.obj`` ... (:func:`~dexavatar.io.meshes.export_obj_sequence`; ``export``)
   ``avatar.glb``        the animated mesh sequence (:func:`~dexavatar.io.meshes.export_gltf`; ``export``)
   ``overlay.mp4``       the fit over the input, detected keypoints drawn (``videos``)
   ``side_by_side.mp4``  the overlay beside a turning 3D view (``videos``)
   ``report.json``       see :class:`~dexavatar.video.report.VideoReport`
   ====================  =====================================================================

:func:`demo_clip` renders a short clip of the open model signing (both hands up, fingers
spread, the arms moving), so that everything runs on a fresh machine with nothing downloaded.
"""
from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from dexavatar.body_model import BodyModel, load_body_model
from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
from dexavatar.camera import project
from dexavatar.fitting.fit import FitResult, fit_signs, fit_vertices, load_priors, reprojection_errors
from dexavatar.fitting.methods import Method, load_method
from dexavatar.fitting.observations import SignObservations
from dexavatar.fitting.outputs import save_fit
from dexavatar.io.detections import Keypoints2D
from dexavatar.io.jsonio import write_json
from dexavatar.io.meshes import export_gltf, export_obj_sequence
from dexavatar.render import rendering_available, save_video
from dexavatar.staging import check_target, file_hashes, staged_output
from dexavatar.video.detect import OFFIMAGE_CONF_SCALE, OFFIMAGE_MARGIN, weaken_offimage
from dexavatar.video.initialise import _running_median, camera_from_torso
from dexavatar.video.inputs import VideoInput, load_video_input
from dexavatar.video.overlay import overlay_frames, side_by_side_video
from dexavatar.video.refit import refit_lost_frames
from dexavatar.video.report import (
    FitQuality,
    FitSchedule,
    HandsFar,
    OutsideImage,
    PartErrors,
    PartErrorsPerFrame,
    SecondsPerFrame,
    StepSeconds,
    VideoReport,
)
from dexavatar.video.shape import fit_clip_shape
from dexavatar.video.upright import ORIENT_SIGMA_DEG, body_tilt, fit_orientation, tilt_summary
from dexavatar.video.whole_body import (
    LEG_CONF,
    camera_from_body,
    orientation_from_torso,
    plan_body_parts,
    whole_body_method,
    whole_body_priors,
)

__all__ = ["VideoFit", "VideoFitOptions", "video_fit_options", "fit_video", "fit_quality", "BAD_FIT_SHARE", "FIT_SHAPE_DEFAULT", "initialise",
           "per_frame_reprojection", "prior_mean_pose", "BODY_INIT_OVERRIDES", "VIDEO_SCHEDULE_DEFAULT",
           "HAND_FAR_SHARE", "hands_far"]

#: Overrides of the DexAvatar preset for the body initialisation (one stage: data on the torso /
#: arm / face points + the body latent prior + the pull to the starting pose of the joints outside
#: the core, so that an arm the detector does not see stays at the prior's mean; only the body
#: latent free). The global orientation and the translation stay where the torso stage
#: (:func:`~dexavatar.video.upright.fit_orientation`) put them: a free orientation let the arm points turn the whole body over, and a free
#: translation let them push the body away from the camera (a smaller body explains a hand at the
#: face with the arm down), which the fit, holding the translation, could not undo.
BODY_INIT_OVERRIDES = {
    "label": "body init",
    "free": ["body"],
    "temporal": False,
    "warm_start": False,
    "latent_init": "encode",
    "one_handed": "off",
    "hand_target": "regressor",
    "batch_size": 256,
    "lbfgs": {"iterations": 40},
    "weights": {"data": [1.0], "init_body_core": [0.0], "init_body_rest": [1200.0], "init_lhand": [0.0],
                "init_rhand": [0.0], "body_prior": [4.78], "hand_prior": [0.0], "body_joints": [1.0],
                "hand_joints": [0.0], "face_joints": [1.0], "collision": [0.0], "shape": [0.0],
                "temporal": [0.0], "body_biomech": [0.0], "hand_biomech": [0.0]},
}
#: robust scale of the body init's keypoint term, in image heights (nearly least squares)
BODY_INIT_SIGMA_HEIGHTS = 10.0
_MIN_CONF = 0.3
#: a fit whose mean reprojection error (all points, confidence > 0.3) exceeds this share of the
#: image height is flagged ``bad_fit`` in report.json and warned about on the command line: well
#: above what good fits of rendered clips reach, well below a photo read on its side
#: (docs/decisions.md)
BAD_FIT_SHARE = 0.05
#: fit_video's default for the clip shape fit (``fit_shape=None``): off, since it lowers the
#: reprojection error but not the 3D error, and the height is observable only with the legs in
#: view (docs/decisions.md)
FIT_SHAPE_DEFAULT = False
#: fit_video's schedule for temporal presets when ``schedule=None`` (preset keys ``schedule`` /
#: ``window``, :mod:`dexavatar.fitting.methods`), with ``iterations``: LBFGS iterations a stage of
#: the sequence windows (used unless the call overrides ``lbfgs.iterations``). Windows of 16 at 60
#: iterations fit no worse than frame after frame, about 5x faster (docs/decisions.md).
VIDEO_SCHEDULE_DEFAULT = {"schedule": "sequence", "window": 16, "iterations": 60}


@dataclass
class VideoFit:
    """What :func:`fit_video` returns.

    ``result`` (:class:`~dexavatar.fitting.fit.FitResult`), ``observations`` (the
    :class:`~dexavatar.fitting.observations.SignObservations` fitted), ``keypoints``
    (:class:`~dexavatar.io.detections.Keypoints2D`, COCO-WholeBody), ``frames``
    ((T, H, W, 3) uint8, or None for keypoint-only inputs), ``fps``, ``vertices`` (T, V, 3),
    ``faces``, ``report`` (:class:`~dexavatar.video.report.VideoReport`, ``report.json``), ``files`` (name -> path, empty when
    ``out`` was None), ``overlay_frames`` ((T, H, W, 3) uint8 when rendered, else None).
    """

    name: str
    source: str
    result: FitResult
    observations: SignObservations
    keypoints: Keypoints2D
    frames: np.ndarray | None
    fps: float
    vertices: np.ndarray
    faces: np.ndarray
    report: VideoReport
    init: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)
    overlay_frames: np.ndarray | None = None
    out: Path | None = None

    @property
    def num_frames(self) -> int:
        return int(self.vertices.shape[0])

    def metrics(self) -> dict:
        """Flat summary for ``record_metrics``: frames, seconds per frame (detection, init, fit),
        mean reprojection error (px; all, body, hands), flagged frames, the dominant hand used,
        the body's tilt from upright (median and max over frames, degrees)."""
        r = self.report
        return {"frames": r["frames"], "input": r["input"],
                "detection_s_per_frame": r["seconds_per_frame"]["detection"],
                "init_s_per_frame": r["seconds_per_frame"]["init"],
                "fit_s_per_frame": r["seconds_per_frame"]["fit"],
                "reprojection_px": r["reprojection_px"],
                "reprojection_px_all": r["reprojection_px"]["all"],
                "frames_flagged": len(r["flagged_frames"]), "flag_counts": r["flag_counts"],
                "frames_without_person": len(r["frames_without_person"]),
                "dominant_hand": r["decision"].get("used"),
                "tilt_median_deg": r["orientation"]["tilt_median_deg"],
                "tilt_max_deg": r["orientation"]["tilt_max_deg"],
                "bad_fit": r["fit_quality"]["bad_fit"],
                "reprojection_share_of_height": r["fit_quality"]["reprojection_share_of_height"]["all"],
                "hand_detection_rate": (r["hands"] or {}).get("detection_rate"),
                "shape_fitted": r["shape"]["enabled"], "body_parts": r.get("body_parts"),
                "hands_far_frames": len((r.get("hands_far") or {}).get("frames", [])), "threads": r.get("threads")}

    def far_frames(self) -> np.ndarray:
        """(T,) bool: frames whose fitted hand is far from a confident detection (``report["hands_far"]``)."""
        out = np.zeros(self.num_frames, bool)
        out[list((self.report.get("hands_far") or {}).get("frames", []))] = True
        return out

    def background(self) -> np.ndarray:
        """The input frames, or white frames of the image size for keypoint-only inputs."""
        if self.frames is not None:
            return self.frames
        W, H = self.keypoints.image_size
        return np.full((self.num_frames, H, W, 3), 255, np.uint8)


# ------------------------------------------------------------------------------- the demo clip
#: decoded samples of the body prior whose rotation mean starts the body init (:func:`prior_mean_pose`)
PRIOR_MEAN_SAMPLES = 1024


def prior_mean_pose(prior, samples: int = PRIOR_MEAN_SAMPLES, seed: int = 0) -> np.ndarray:
    """The body prior's mean pose in rotation space, ``(21, 3)`` axis-angle float32: per joint,
    the rotation nearest the mean of the rotation matrices of ``samples`` decoded draws
    ``z ~ N(0, I)`` (fixed ``seed``). Not ``decode(z = 0)``: a decoder maps the latent mean to
    a blend that need not look like its poses (the shipped SignBPoser's puts the wrists 0.36 m
    out to the sides, its samples' median wrist is in front of the belly), and an arm the
    detector does not see stays where the init starts it."""
    import roma

    with torch.no_grad():
        z = torch.randn(int(samples), prior.latent_dim, generator=torch.Generator().manual_seed(int(seed)))
        R = roma.rotvec_to_rotmat(prior.decode(z)["pose"].double())
        return roma.rotmat_to_rotvec(roma.special_procrustes(R.mean(0))).float().numpy()


def initialise(keypoints, body_model, priors: dict, method=None, progress: bool = False,
               orientation_sigma_deg: dict | None = None, hip_conf: float = 0.6,
               orientation_window: int = 5, lower_body: bool = False) -> tuple[dict, object, dict]:
    """The regressor-free initialisation (module doc, step 2).

    1. camera and translation from the shoulders (:func:`~dexavatar.video.initialise.camera_from_torso`);
    2. orientation and translation from the torso alone, the body at the prior's mean pose
       (:func:`~dexavatar.video.upright.fit_orientation`: nose, eyes, ears, shoulders, hips
       where their confidence is >= ``hip_conf``, under the orientation prior
       ``orientation_sigma_deg``), then a running median over ``orientation_window`` frames;
    3. the body pose (and translation) refined on the torso / arm / face points with the
       orientation held (:data:`BODY_INIT_OVERRIDES`).

    Returns ``(init, camera, info)``: ``init`` the SignObservations ``init`` dict (``betas``
    zeros, ``global_orient`` (T, 3) from step 2, ``transl`` (T, 3), ``body_pose`` (T, 21, 3)
    from step 3, hands = the hand prior's mean), ``camera`` the video camera, ``info`` with the
    torso-only translation, the mean poses, ``hips_used`` (T,) bool, ``orientation_sigma_deg``
    and the body fit's seconds.

    ``lower_body=True`` (whole-body input, :mod:`dexavatar.video.whole_body`): the camera depth
    and translation come from the shoulders and hips (:func:`~dexavatar.video.whole_body.camera_from_body`),
    the orientation stage starts from the hips and shoulders
    (:func:`~dexavatar.video.whole_body.orientation_from_torso`) and counts hips from
    ``min(hip_conf, LEG_CONF)``, and the body step fits the leg points too; ``info["camera"]``
    says where each frame's depth came from.
    """
    T = keypoints.num_frames
    start_orient, camera_info = None, None
    if lower_body:
        hip_conf = min(float(hip_conf), LEG_CONF)
        camera, transl, camera_info = camera_from_body(keypoints, body_model, min_conf=_MIN_CONF, hip_conf=hip_conf)
        start_orient = orientation_from_torso(keypoints, min_conf=_MIN_CONF, hip_conf=hip_conf)
    else:
        camera, transl = camera_from_torso(keypoints, body_model=body_model, min_conf=_MIN_CONF)
    body_prior, hand_prior = priors.get("body"), priors.get("hand")
    with torch.no_grad():
        if body_prior is not None:
            body_mean = prior_mean_pose(body_prior)
        else:
            body_mean = np.zeros((21, 3), np.float32)
        hand_mean = {}
        for side in ("left", "right"):
            if hand_prior is not None:
                hand_mean[side] = hand_prior.decode_hand(torch.zeros(1, hand_prior.latent_dim), side)["pose"][0].float().numpy()
            else:
                hand_mean[side] = np.zeros((15, 3), np.float32)
    hands = {s: np.broadcast_to(hand_mean[s], (T, 15, 3)).copy() for s in ("left", "right")}
    body_init = np.broadcast_to(body_mean, (T, 21, 3)).copy()
    sigma = dict(ORIENT_SIGMA_DEG if orientation_sigma_deg is None else orientation_sigma_deg)
    t0 = time.perf_counter()
    orient = fit_orientation(keypoints.xy, keypoints.conf, camera, body_model, transl, body_pose=body_init,
                             global_orient=start_orient, min_conf=_MIN_CONF, hip_conf=hip_conf, sigma_deg=sigma)
    global_orient = _running_median(orient["global_orient"].astype(np.float64), int(orientation_window)).astype(np.float32)
    seconds_orient = time.perf_counter() - t0
    init = {"betas": np.zeros(10, np.float32), "global_orient": global_orient, "transl": orient["transl"],
            "body_pose": body_init, "left_hand_pose": hands["left"], "right_hand_pose": hands["right"]}
    base = method if method is not None else "dexavatar"
    prior_override = {}
    if not isinstance(base, str):
        prior_override = {"body_prior": base.body_prior}  # a whole-body fit swaps the preset's prior
        base = base.source or base.name
    # the keypoint term nearly quadratic across the image (robust scale 10 image heights): a hand at
    # the face with the arm still at the prior's mean is hundreds of pixels off in a close-up, where
    # the paper's 100 px saturates and leaves the arm down
    body_method = load_method(base, **BODY_INIT_OVERRIDES, **prior_override,
                              sigma_px=BODY_INIT_SIGMA_HEIGHTS * float(keypoints.image_size[1]))
    obs = SignObservations("body_init", keypoints.xy, keypoints.conf, camera, init, lower_body=bool(lower_body))
    t0 = time.perf_counter()
    res = fit_signs([obs], body_method, body_model, priors=priors, progress=progress)[0]
    seconds = time.perf_counter() - t0
    refined = dict(init)
    for k in ("global_orient", "transl", "body_pose"):
        refined[k] = np.asarray(res.params[k], np.float32)
    info = {"torso_transl": transl, "body_mean": body_mean, "hand_mean": hand_mean, "seconds": seconds,
            "seconds_orientation": seconds_orient, "hands": hands, "hips_used": orient["hips_used"],
            "orientation_sigma_deg": sigma, "hip_conf": float(hip_conf), "camera": camera_info}
    return refined, camera, info


# ------------------------------------------------------------------------------------ metrics
def per_frame_reprojection(result, observations, body_model, min_conf: float = _MIN_CONF) -> dict:
    """Per-frame and clip-mean pixel errors to the detections with confidence > ``min_conf``
    (:func:`~dexavatar.fitting.fit.reprojection_errors`)."""
    return reprojection_errors(result, observations, body_model, min_conf)


#: a fitted hand whose mean distance to a confident detection of it exceeds this share of the
#: image height is flagged ``hand_far_from_detection`` (the arm left down while the hand is up)
HAND_FAR_SHARE = 0.1
_HAND_CONF, _HAND_MIN_POINTS = 0.5, 10
_HAND_SLICES = {"left": slice(91, 112), "right": slice(112, 133)}


def hands_far(result, observations, body_model, image_size, share: float = HAND_FAR_SHARE) -> dict:
    """Per frame and hand, the mean pixel distance between the fitted hand's points and a
    confident detection of that hand (at least 10 of its 21 points at confidence > 0.5; NaN
    where there is none), and the frames where it exceeds ``share`` of the image height.

    Returns ``{"threshold_px", "per_frame_px": {"left": (T,), "right": (T,)}, "frames": [t, ...]}``.
    """
    _, kp = fit_vertices(result, body_model, keypoints=True)
    uv, _ = select(project(kp.astype(np.float64), observations.camera), COCO_WHOLEBODY)
    err = np.linalg.norm(uv - observations.kp2d, axis=-1)
    threshold = float(share) * float(image_size[1])
    per, far = {}, np.zeros(len(err), bool)
    for side, sl in _HAND_SLICES.items():
        ok = observations.conf[:, sl] > _HAND_CONF
        n = ok.sum(1)
        e = np.where(n >= _HAND_MIN_POINTS, (err[:, sl] * ok).sum(1) / np.maximum(n, 1), np.nan)
        per[side] = e
        far |= np.isfinite(e) & (e > threshold)
    return {"threshold_px": round(threshold, 2), "per_frame_px": per, "frames": [int(t) for t in np.flatnonzero(far)]}


def fit_quality(rep: dict, image_size, threshold: float = BAD_FIT_SHARE) -> dict:
    """``report["fit_quality"]`` from :func:`per_frame_reprojection`'s dict: the mean errors as a
    share of the image height, and whether the fit is a bad one (``all`` over ``threshold``)."""
    H = float(image_size[1])
    share = {k: (round(float(rep[f"mean_{k}"]) / H, 4) if np.isfinite(rep[f"mean_{k}"]) else None)
             for k in ("all", "body", "hands")}
    per = np.asarray(rep["all"], np.float64) / H
    bad_frames = [int(t) for t in np.flatnonzero(np.isfinite(per) & (per > threshold))]
    bad = share["all"] is not None and share["all"] > threshold
    warning = None
    if bad:
        warning = (f"bad fit: the mean reprojection error is {100 * share['all']:.1f} % of the image height "
                   f"(threshold {100 * threshold:.0f} %); check the input's orientation, that the whole signer is "
                   f"detected (overlay), or fit more iterations")
    return {"reprojection_share_of_height": share, "threshold": float(threshold), "bad_fit": bool(bad),
            "bad_frames": bad_frames, "warning": warning}


def _nan_none(x):
    x = float(x)
    return round(x, 3) if np.isfinite(x) else None


# ------------------------------------------------------------------------------------ outputs
#: what marks a folder as an earlier fit-video output (replaced whole by the next run with
#: ``overwrite``): its report.json. Not run.json alone: every fit output and notebook results
#: folder holds one, and fit-video never deletes what it did not write.
_VIDEO_OUTPUT = ("report.json",)


def _check_out(out, overwrite: bool = False) -> Path | None:
    """``out`` as a Path (None stays None), refused early when it is a file, a folder holding
    files that are not an earlier fit-video run, or (without ``overwrite``) an earlier fit-video
    run (:func:`dexavatar.staging.check_target`)."""
    if out is None:
        return None
    out = Path(out).expanduser()
    check_target(out, overwrite, "--out", recognise=_VIDEO_OUTPUT)
    return out


def _write_outputs(fit: VideoFit, folder: Path, body_model, export: bool, videos: bool, progress: bool) -> dict:
    files = {}
    res = fit.result
    sign_dir = save_fit(res, folder, body_model)  # folder/<name>/params.npz, fit.json, losses.csv
    for item in list(sign_dir.iterdir()):
        os.replace(item, folder / item.name)
    sign_dir.rmdir()
    files.update({k: folder / f for k, f in (("params", "params.npz"), ("fit", "fit.json"), ("losses", "losses.csv"))})
    kp = fit.keypoints
    np.savez_compressed(folder / "keypoints.npz", xy=kp.xy, conf=kp.conf, image_size=np.array(kp.image_size),
                        fps=np.array(fit.fps), frame_ids=np.array(kp.frame_ids))
    files["keypoints"] = folder / "keypoints.npz"
    np.savez_compressed(folder / "init.npz", **{k: np.asarray(v) for k, v in fit.init.items()})
    files["init"] = folder / "init.npz"
    if export:
        export_obj_sequence(fit.vertices, fit.faces, folder / "meshes", progress=progress)
        files["meshes"] = folder / "meshes"
        files["glb"] = export_gltf(fit.vertices, fit.faces, folder / "avatar.glb", fps=fit.fps)
    if videos and fit.num_frames == 1:  # one image: a PNG overlay instead of the videos
        from PIL import Image

        fit.overlay_frames = overlay_frames(fit.background(), fit.vertices, fit.faces, fit.observations.camera,
                                            keypoints=kp, progress=False, marked=fit.far_frames())
        Image.fromarray(fit.overlay_frames[0]).save(folder / "overlay.png")
        files["overlay"] = folder / "overlay.png"
    elif videos:
        camera = fit.observations.camera
        fit.overlay_frames = overlay_frames(fit.background(), fit.vertices, fit.faces, camera, keypoints=kp,
                                            progress=progress, marked=fit.far_frames())
        files["overlay"] = save_video(fit.overlay_frames, folder / "overlay.mp4", fps=fit.fps)
        files["side_by_side"] = side_by_side_video(fit.background(), fit.vertices, fit.faces, camera,
                                                   folder / "side_by_side.mp4", fps=fit.fps, keypoints=kp,
                                                   progress=progress)
    return files


# ----------------------------------------------------------------------------------- the call
@dataclass(frozen=True, kw_only=True)
class VideoFitOptions:
    """How :func:`fit_video` fits a clip; ``fit_video(source, out, **fields)`` takes the same
    names as keywords, each replacing the field of the options given (or of the defaults).

    Attributes
    ----------
    method : str, Path or Method
        Fitting preset (``params/methods``), default ``dexavatar``.
    body_model : BodyModel, optional
        Default: the open model (or ``$DEXAVATAR_SMPLX_MODEL``).
    max_frames, stride : int
        Keep every ``stride``-th frame, at most ``max_frames`` of them.
    one_handed : bool, optional
        True: a one-handed sign, the Hand Decision Maker picks the dominant hand (the other
        arm and hand get no data term). None / False: two-handed.
    progress : bool
        Progress bars (reading, detection, fit, rendering).
    export : bool
        Write ``meshes/`` (OBJ per frame) and ``avatar.glb``.
    videos : bool
        Render ``overlay.mp4`` and ``side_by_side.mp4`` (needs OSMesa).
    image_size : (W, H), optional
        Image size for keypoint-only inputs whose files do not record it.
    fps : float, optional
        Frame rate for the outputs (default: the video's / the ``.pose`` header's / 25).
    priors : dict, optional
        ``{"body": prior, "hand": prior}`` already loaded (default: :func:`~dexavatar.fitting.fit.load_priors`).
    train_if_missing : str or None
        Budget to train a prior checkpoint that is missing or was trained with a smaller budget
        (``tiny`` < ``quick`` < ``fit`` < ``full``; :func:`~dexavatar.fitting.fit.load_priors`),
        or None for an error when missing.
    name : str, optional
        Name of the fit (default: the source's stem).
    method_overrides : dict, optional
        Merged over the preset (:func:`~dexavatar.fitting.methods.load_method`), e.g.
        ``{"lbfgs": {"iterations": 10}}`` for a faster, rougher fit.
    free_orientation : bool
        False (default): the fit holds the global orientation where the initialisation's torso
        stage put it, even for a preset that frees it (SMPLify-X, ``dexavatar_free_global``;
        the DexAvatar preset never frees it): 2D arm and head points cannot pin the
        orientation, and a free one turns the body over. True: the preset decides.
    orientation_sigma_deg : dict, optional
        ``{"pitch", "yaw", "roll"}`` standard deviations (degrees) of the orientation prior of
        the torso stage (default :data:`dexavatar.video.upright.ORIENT_SIGMA_DEG`).
    hip_conf : float
        Confidence a detected hip needs for the torso stage to use it (cropped videos: the
        detector guesses hips out of the image at low confidence).
    keypoints : str, Path or Keypoints2D, optional
        Keypoints for the frames of ``source`` instead of MediaPipe: an OpenPose
        ``*_keypoints.json`` (BODY25 + hands + face) for one image, another keypoint input
        with as many frames (:func:`load_video_input`), or detections already in memory.
    hand_fallback : bool
        True (default): MediaPipe Hands on the frames / sides where Holistic found no hand, on the
        frame and on a wrist crop, and short gaps bridged (:mod:`dexavatar.video.hands`).
    fit_shape : bool, optional
        Fit one body shape (betas) for the whole clip with the camera depth, between the
        initialisation and the fit (:func:`dexavatar.video.shape.fit_clip_shape`); the fit holds it
        and starts from the stage's pose and translation.
        None: :data:`FIT_SHAPE_DEFAULT`. No method preset frees the shape, so the paper-protocol
        runs (``fit_signs`` on the evaluation sets) never do this.
    bad_fit_share : float
        A fit whose mean reprojection error exceeds this share of the image height is flagged
        (``fit_quality``).
    whole_body : ``"auto"`` (default), ``"on"`` or ``"off"`` (True / False / None also taken)
        Whether the hips and legs are fitted (:mod:`dexavatar.video.whole_body`): ``auto`` when
        hips, knees and ankles are detected with confidence (:func:`~dexavatar.video.whole_body.plan_body_parts`).
        Then the camera depth and translation come from the torso's width and height, the
        orientation starts from hips and shoulders, the leg points enter the data term and a
        sign-language body prior is replaced by the generic full-body one
        (:func:`~dexavatar.video.whole_body.whole_body_method`; ``priors["whole_body"]``, when
        given, is used as that prior).
    schedule, window : str, int, optional
        The fit's schedule for a temporal preset: ``"frame"`` (frame after frame, the paper
        protocol) or ``"sequence"`` (windows of ``window`` frames fitted jointly, the temporal
        term inside the window; :func:`~dexavatar.fitting.fit.fit_signs`). None: the preset's own
        ``schedule`` if it sets ``sequence``, else :data:`VIDEO_SCHEDULE_DEFAULT` (windows of 16
        frames at 60 LBFGS iterations a stage, chosen by measurement; ``"frame"`` gives the
        paper protocol).
    shipped_priors : bool
        True (default): a prior missing from ``results/checkpoints`` (or trained with a weaker
        budget than ``train_if_missing``) is taken from the checkpoints shipped with the kit
        (:mod:`dexavatar.priors.ready`) instead of being trained; False: trained.
    overwrite : bool
        Replace an earlier fit-video output in ``out`` (one with report.json) whole; without it a
        used ``out`` is refused. Any other folder (a ``fit`` output, a notebook's results) never is.
    offimage_keypoints : ``"error"`` (default) or ``"drop"``
        Keypoints far outside the image, as ``dexavatar fit --offimage-keypoints``: fail naming
        the frame, or give them confidence 0 (:func:`load_video_input`).
    """

    method: str | Path | Method = "dexavatar"
    body_model: BodyModel | None = None
    max_frames: int | None = None
    stride: int = 1
    one_handed: bool | None = None
    progress: bool = True
    export: bool = True
    videos: bool = True
    image_size: tuple[int, int] | None = None
    fps: float | None = None
    priors: dict | None = None
    train_if_missing: str | None = "quick"
    name: str | None = None
    method_overrides: dict | None = None
    free_orientation: bool = False
    orientation_sigma_deg: dict | None = None
    hip_conf: float = 0.6
    keypoints: str | Path | Keypoints2D | None = None
    hand_fallback: bool = True
    fit_shape: bool | None = None
    bad_fit_share: float = BAD_FIT_SHARE
    whole_body: str | bool | None = "auto"
    schedule: str | None = None
    window: int | None = None
    shipped_priors: bool = True
    overwrite: bool = False
    offimage_keypoints: str = "error"


def video_fit_options(options: VideoFitOptions | None = None, overrides: dict | None = None) -> VideoFitOptions:
    """``options`` (default: all defaults) with the fields in ``overrides`` replaced; a name that
    is no field raises TypeError naming it and the valid ones."""
    if options is not None and not isinstance(options, VideoFitOptions):
        raise TypeError(f"fit_video(options=...) expects a VideoFitOptions, got {type(options).__name__}")
    options = options or VideoFitOptions()
    valid = [f.name for f in dataclasses.fields(VideoFitOptions)]
    unknown = sorted(set(overrides or {}) - set(valid))
    if unknown:
        raise TypeError(f"fit_video() got unexpected keyword argument(s) {', '.join(map(repr, unknown))}; "
                        f"valid: source, out, options, {', '.join(valid)}")
    return dataclasses.replace(options, **overrides) if overrides else options


def fit_video(source, out=None, options: VideoFitOptions | None = None, **overrides) -> VideoFit:
    """Fit SMPL-X to a video (or its keypoints) on a CPU; see the module doc for the steps.

    ``source`` is a video file, a folder of frames, a ``.pose`` file, an MMPose ``.json``, or a
    folder of Sapiens / OpenPose keypoint JSON files; ``out`` the output folder (module doc;
    None: nothing is written). ``options`` (:class:`VideoFitOptions`) says how to fit, and any of
    its fields may be given as keywords instead (``fit_video(clip, out, max_frames=10)``),
    replacing the field of ``options``.

    Returns a :class:`VideoFit` whose ``report`` (:class:`~dexavatar.video.report.VideoReport`)
    is also ``out/report.json``.

    Raises FileNotFoundError or ValueError for a missing or unreadable input, no person in any
    frame, mediapipe not installed, rendering unavailable with ``videos=True``, an unknown
    method (nothing is written then), and TypeError for a keyword that is no option.
    """
    opts = video_fit_options(options, overrides)
    out = _check_out(out, opts.overwrite)
    if opts.videos and out is not None and not rendering_available():
        raise ValueError("rendering the overlay videos needs off-screen OpenGL (OSMesa), which is not "
                         "available here; install the render extra, or pass videos=False (--no-videos)")
    method = _video_method(opts)
    t_start = time.perf_counter()
    inp, kp, offimage = _read_keypoints(source, opts)
    parts = plan_body_parts(kp, opts.whole_body)
    method, prior_note, body_model, priors = _model_and_priors(method, parts["legs"], opts)
    t_init = time.perf_counter()
    init, camera, info, shape_info = _initialise_clip(kp, body_model, priors, method, parts["legs"], opts)
    name = opts.name or Path(str(source)).stem or "video"
    obs = SignObservations(name, kp.xy, kp.conf, camera, init, one_handed=opts.one_handed,
                           hands=info["hands"], frame_ids=np.asarray(kp.frame_ids), lower_body=parts["legs"])
    t_fit = time.perf_counter()
    result = fit_signs([obs], method, body_model, priors=priors, progress=opts.progress)[0]
    # frames where a hand pulled the head and shoulders away are fitted again with the hands weaker
    result, refit = refit_lost_frames(result, obs, method, body_model, priors, kp.image_size[1])
    seconds = {"init": t_fit - t_init, "fit": time.perf_counter() - t_fit}
    vertices = fit_vertices(result, body_model)
    report = _video_report(source, inp, kp, offimage, method, opts, result, obs, body_model, info, parts,
                           prior_note, shape_info, refit, seconds)
    fit = VideoFit(name, str(source), result, obs, kp, inp.frames, float(inp.fps), vertices,
                   np.asarray(body_model.faces_np), report, init=init)
    if out is None:
        if opts.videos:
            fit.overlay_frames = overlay_frames(fit.background(), vertices, fit.faces, camera, keypoints=kp,
                                                progress=opts.progress, marked=fit.far_frames())
        report.seconds.total = round(time.perf_counter() - t_start, 3)
        return fit
    _write_fit(fit, out, body_model, opts, t_start)
    return fit


def _video_method(opts: VideoFitOptions) -> Method:
    """The preset of ``opts`` with its overrides and the video schedule, its global orientation
    held unless ``opts.free_orientation``."""
    method, overrides = opts.method, opts.method_overrides or {}
    if isinstance(method, (str, Path)):
        method = load_method(method, **overrides)
    elif overrides:
        method = load_method(method.source or method.name, **overrides)
    user_iterations = "iterations" in (overrides.get("lbfgs") or {})
    method = _with_schedule(method, opts.schedule, opts.window, keep_iterations=user_iterations)
    if not opts.free_orientation and "global_orient" in method.free:
        method = dataclasses.replace(method, options={**method.options,
                                                      "free": [k for k in method.free if k != "global_orient"]})
    return method


def _read_keypoints(source, opts: VideoFitOptions) -> tuple[VideoInput, Keypoints2D, np.ndarray]:
    """Read and detect the input (:func:`load_video_input`), weaken the points outside the image;
    returns the input, the keypoints fitted to and the (T,) count of points outside the image.
    A clip without a confident person or shoulder in any frame is refused."""
    inp = load_video_input(source, max_frames=opts.max_frames, stride=opts.stride, image_size=opts.image_size,
                           fps=opts.fps, progress=opts.progress, keypoints=opts.keypoints,
                           hand_fallback=opts.hand_fallback, offimage_keypoints=opts.offimage_keypoints)
    kp, offimage = weaken_offimage(inp.keypoints)
    T = kp.num_frames
    if not (kp.conf > _MIN_CONF).any():
        raise ValueError(f"{source}: no person found in any of the {T} frames (no keypoint with confidence > "
                         f"{_MIN_CONF}); check that the signer is visible (upper body and hands in the image)")
    if not (kp.conf[:, [5, 6]] >= _MIN_CONF).any():
        raise ValueError(f"{source}: no frame of {T} shows a shoulder confidently (confidence >= {_MIN_CONF}); "
                         f"the camera is placed from the torso, so the upper body must be in the image")
    return inp, kp, offimage


def _model_and_priors(method: Method, legs: bool, opts: VideoFitOptions) -> tuple[Method, str | None, BodyModel, dict]:
    """The preset for the body parts in view (the generic prior's for whole-body input), the body
    model and the priors; returns ``(method, prior_note, body_model, priors)``."""
    prior_note, own_prior = None, method.body_prior
    if legs:
        method, prior_note = whole_body_method(method)
    body_model = opts.body_model if opts.body_model is not None else load_body_model()
    priors = opts.priors
    if priors is None:
        priors = load_priors(method, body_model, train_if_missing=opts.train_if_missing, progress=opts.progress,
                             shipped=opts.shipped_priors)
    elif method.body_prior != own_prior:
        priors = whole_body_priors(method, priors, body_model, opts.train_if_missing, opts.progress,
                                   shipped=opts.shipped_priors)
    return method, prior_note, body_model, priors


def _initialise_clip(kp: Keypoints2D, body_model, priors: dict, method: Method, legs: bool,
                     opts: VideoFitOptions) -> tuple[dict, object, dict, dict]:
    """:func:`initialise`, then the clip shape fit where asked (``opts.fit_shape``); returns
    ``(init, camera, info, shape_info)``, ``shape_info`` ``{"enabled": False}`` without it."""
    init, camera, info = initialise(kp, body_model, priors, method=method, progress=opts.progress,
                                    orientation_sigma_deg=opts.orientation_sigma_deg, hip_conf=opts.hip_conf,
                                    lower_body=legs)
    shape_info: dict = {"enabled": False}
    if FIT_SHAPE_DEFAULT if opts.fit_shape is None else opts.fit_shape:
        betas, updated, shape_info = fit_clip_shape(kp, init, camera, body_model, min_conf=_MIN_CONF,
                                                    hip_conf=info["hip_conf"])
        shape_info = {"enabled": True, **shape_info}
        init = dict(init, betas=betas, transl=updated["transl"], body_pose=updated["body_pose"])
    return init, camera, info, shape_info


def _flagged_frames(result: FitResult, far: dict, inp: VideoInput, kp: Keypoints2D) -> dict[int, list[str]]:
    """Frame -> flags: the fit's, ``hand_far_from_detection`` and ``offimage_keypoints`` (points
    far off the image, dropped by ``offimage_keypoints="drop"``)."""
    flagged = {int(t): f for t, f in result.flagged_frames().items()}
    for t in far["frames"]:
        flagged[t] = sorted(set(flagged.get(t, [])) | {"hand_far_from_detection"})
    row_of = {int(f): t for t, f in enumerate(kp.frame_ids)}
    for f in inp.offimage_frames or []:
        t = row_of.get(int(f))
        if t is not None:
            flagged[t] = sorted(set(flagged.get(t, [])) | {"offimage_keypoints"})
    return flagged


def _video_report(source, inp: VideoInput, kp: Keypoints2D, offimage: np.ndarray, method: Method,
                  opts: VideoFitOptions, result: FitResult, obs: SignObservations, body_model, info: dict,
                  parts: dict, prior_note: str | None, shape_info: dict, refit: dict,
                  seconds: dict) -> VideoReport:
    """The report of a finished fit (module doc; :class:`~dexavatar.video.report.VideoReport`);
    ``seconds`` the wall seconds of the ``init`` and ``fit`` steps."""
    T = kp.num_frames
    rep = per_frame_reprojection(result, obs, body_model)
    tilt = tilt_summary(body_tilt(result.params["global_orient"], result.params["body_pose"], obs.camera))
    tilt.update(hips_used=[bool(x) for x in info["hips_used"]], held=not opts.free_orientation,
                hip_conf=info["hip_conf"], sigma_deg=info["orientation_sigma_deg"])
    far = hands_far(result, obs, body_model, kp.image_size)
    flagged = _flagged_frames(result, far, inp, kp)
    counts: dict[str, int] = {}
    for flags in flagged.values():
        for x in flags:
            counts[x] = counts.get(x, 0) + 1
    sequence = method.temporal and method.schedule == "sequence"
    quality = fit_quality(rep, kp.image_size, opts.bad_fit_share)
    return VideoReport(
        source=str(source), input=inp.kind, method=method.name, frames=T, fps=inp.fps,
        schedule=FitSchedule(method.schedule if method.temporal else "independent",
                             int(method.window) if sequence else None, int(method.lbfgs["iterations"])),
        image_size=list(kp.image_size), one_handed=opts.one_handed, threads=torch.get_num_threads(),
        outside_image=OutsideImage(int(offimage.sum()), int((offimage > 0).sum()), OFFIMAGE_CONF_SCALE,
                                   OFFIMAGE_MARGIN),
        seconds=StepSeconds(round(inp.seconds_read, 3), round(inp.seconds_detect, 3), round(seconds["init"], 3),
                            round(seconds["fit"], 3)),
        seconds_per_frame=SecondsPerFrame(round(inp.seconds_detect / T, 4), round(seconds["init"] / T, 4),
                                          round(seconds["fit"] / T, 4)),
        reprojection_px=PartErrors(*(_nan_none(rep[f"mean_{k}"]) for k in ("all", "body", "hands"))),
        reprojection_min_conf=_MIN_CONF,
        per_frame_reprojection_px=PartErrorsPerFrame(*([_nan_none(x) for x in rep[k]] for k in ("all", "body", "hands"))),
        frames_without_person=[int(t) for t in np.flatnonzero(~(kp.conf > _MIN_CONF).any(axis=1))],
        flagged_frames=flagged, flag_counts=counts, decision=result.decision, orientation=tilt,
        input_orientation=inp.orientation, hands=inp.hands, shape=shape_info,
        fit_quality=FitQuality(**{**quality, "reprojection_share_of_height":
                                  PartErrors(**quality["reprojection_share_of_height"])}),
        refit=refit,
        hands_far=HandsFar(far["threshold_px"], HAND_FAR_SHARE, far["frames"],
                           {k: [_nan_none(x) for x in v] for k, v in far["per_frame_px"].items()}),
        body_parts=parts["body_parts"], body_parts_reason=parts["reason"],
        whole_body={**{k: v for k, v in parts.items() if k not in ("body_parts", "reason")},
                    "body_prior": method.body_prior or None, "prior_note": prior_note, "camera": info.get("camera")},
    )


def _write_fit(fit: VideoFit, out: Path, body_model, opts: VideoFitOptions, t_start: float) -> None:
    """Write the outputs and report.json into ``out``: built in a staging folder beside it and
    swapped in whole on success (an earlier run's files never survive beside the new ones; ``out``
    is untouched when anything fails). Sets the report's output seconds, files and hashes."""
    report = fit.report
    with staged_output(out, overwrite=opts.overwrite, what="--out", kind="fit-video",
                       recognise=_VIDEO_OUTPUT) as staging:
        t_out = time.perf_counter()
        files = _write_outputs(fit, staging, body_model, opts.export, opts.videos, opts.progress)
        report.seconds.outputs = round(time.perf_counter() - t_out, 3)
        report.seconds.total = round(time.perf_counter() - t_start, 3)
        report.files = sorted([p.name for p in files.values()] + ["report.json"])
        report.file_hashes = file_hashes(staging)  # every file of the run (run.json aside) with its SHA-256
        write_json(staging / "report.json", report.to_dict(), indent=1)
    fit.out = out
    fit.files = {k: out / Path(p).name for k, p in files.items()} | {"report": out / "report.json"}


def _with_schedule(method, schedule: str | None, window: int | None, keep_iterations: bool = False):
    """``method`` with the fit schedule of :func:`fit_video` (its ``schedule`` / ``window``
    arguments, else a sequence the preset names, else :data:`VIDEO_SCHEDULE_DEFAULT`, whose
    ``iterations`` apply to a sequence schedule the preset does not name itself unless
    ``keep_iterations``); presets without the temporal term fit frames independently and are
    returned unchanged."""
    if not method.temporal:
        if schedule == "sequence":
            raise ValueError(f"schedule 'sequence' needs a temporal preset; {method.name!r} fits frames independently")
        return method
    default = {k: v for k, v in VIDEO_SCHEDULE_DEFAULT.items() if k != "iterations"}
    own = method.schedule == "sequence"  # the preset names its sequence schedule (and its iterations)
    if schedule is None:
        chosen = dict(schedule=method.schedule, window=method.window) if own else dict(default)
    else:
        chosen = {"schedule": schedule, "window": method.window if own else default["window"]}
    if window is not None:
        chosen["window"] = window
    if chosen["schedule"] not in ("frame", "sequence"):
        raise ValueError(f"schedule must be 'frame' or 'sequence', got {chosen['schedule']!r}")
    if not isinstance(chosen["window"], int) or chosen["window"] < 0:
        raise ValueError(f"window must be a whole number of frames >= 1 (0: the whole clip), got {chosen['window']!r}")
    options = {**method.options, **chosen}
    iters = VIDEO_SCHEDULE_DEFAULT.get("iterations")
    if chosen["schedule"] == "sequence" and not own and not keep_iterations and iters:
        options["lbfgs"] = {**method.lbfgs, "iterations": int(iters)}
    return dataclasses.replace(method, options=options)


# ---------------------------------------------------------------------------- notebook views
