"""Fit your own video on a CPU: one call from a clip (or its keypoints) to fitted SMPL-X meshes.

:func:`fit_video` chains the pieces of :mod:`dexavatar.video` with the DexAvatar fit
(DESIGN §4.6), replacing the learned regressors (SMPLer-X, HaMeR) the paper starts from by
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
   - body: the body prior's mean pose (``prior.decode(z = 0)``) refined on the 2D torso and arm
     keypoints by one short LBFGS stage, the DexAvatar preset with the overrides of
     :data:`BODY_INIT_OVERRIDES`: only the data term (body joints: shoulders, elbows, wrists;
     face points: nose, eyes, ears; hands and lower body off) and the body latent prior,
     free = body latent + translation (the orientation held), frames independent;
   - hands: the hand prior's mean pose (``prior.decode_hand(z = 0, side)``), which is also the
     hand "regressor" target of the init supervision (the ``hands`` of the observations).

3. **Fit**: :func:`~dexavatar.fitting.fit.fit_signs` with the DexAvatar preset (or another
   ``method``): three LBFGS stages over the body and hand latents, frame after frame with the
   temporal term. The global orientation stays where the initialisation put it, also for a
   preset that frees it (``free_orientation=True`` lets the preset decide); ``report.json``
   records how far the fitted trunk leans from the image's vertical in every frame
   (``orientation``, :func:`~dexavatar.video.upright.body_tilt`). ``one_handed=True`` lets the Hand Decision Maker (released rule) pick the
   dominant hand from the wrists' motion; ``None`` / ``False`` fits both hands.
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
   ``report.json``       see :func:`fit_video`
   ====================  =====================================================================

:func:`demo_clip` renders a short clip of the open model signing (both hands up, fingers
spread, the arms moving), so that everything runs on a fresh machine with nothing downloaded.
"""
from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from dexavatar.anatomy import hand_angles_to_pose, hand_frames
from dexavatar.anatomy.poses import axis_rotations
from dexavatar.body_model import load_body_model
from dexavatar.body_model.skeleton import joint_index
from dexavatar.camera import front_camera, project
from dexavatar.fitting.fit import fit_signs, fit_vertices, load_priors, reprojection_errors
from dexavatar.fitting.methods import load_method
from dexavatar.fitting.observations import SignObservations
from dexavatar.fitting.outputs import save_fit
from dexavatar.io.detections import (
    Keypoints2D,
    is_openpose_json,
    load_mmpose_wholebody,
    load_openpose_file,
    load_openpose_folder,
    load_sapiens_json,
    openpose_to_coco_wholebody,
)
from dexavatar.io.jsonio import write_json
from dexavatar.io.meshes import export_gltf, export_obj_sequence
from dexavatar.render import render_mesh, rendering_available, save_video, side_by_side
from dexavatar.staging import check_target, file_hashes, staged_output
from dexavatar.video.detect import DetectorUnavailable, detect_holistic
from dexavatar.video.hands import recover_hands
from dexavatar.video.initialise import _running_median, camera_from_torso
from dexavatar.video.io import IMAGE_SUFFIXES, _check_args, read_frames
from dexavatar.video.overlay import overlay_frames, side_by_side_video
from dexavatar.video.pose_file import _read, load_pose_file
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

__all__ = ["VideoFit", "fit_video", "load_video_input", "fit_quality", "BAD_FIT_SHARE", "FIT_SHAPE_DEFAULT",
           "plot_hand_detection", "initialise", "demo_clip", "per_frame_reprojection",
           "BODY_INIT_OVERRIDES", "KEYPOINT_SUFFIXES", "VIDEO_SCHEDULE_DEFAULT", "overlay_strip", "plot_reprojection", "plot_losses"]

#: Overrides of the DexAvatar preset for the body initialisation (one stage: data on the torso /
#: arm / face points + the body latent prior; body latent and translation free, the global
#: orientation held where the torso stage (:func:`~dexavatar.video.upright.fit_orientation`) put
#: it: freeing it here let the arm points turn the whole body, -81 degrees on the demo clip).
BODY_INIT_OVERRIDES = {
    "label": "body init",
    "free": ["body", "transl"],
    "temporal": False,
    "warm_start": False,
    "latent_init": "zero",
    "one_handed": "off",
    "hand_target": "regressor",
    "batch_size": 256,
    "lbfgs": {"iterations": 40},
    "weights": {"data": [1.0], "init_body_core": [0.0], "init_body_rest": [0.0], "init_lhand": [0.0],
                "init_rhand": [0.0], "body_prior": [4.78], "hand_prior": [0.0], "body_joints": [1.0],
                "hand_joints": [0.0], "face_joints": [1.0], "collision": [0.0], "shape": [0.0],
                "temporal": [0.0], "body_biomech": [0.0], "hand_biomech": [0.0]},
}
KEYPOINT_SUFFIXES = (".pose", ".json")
_MIN_CONF = 0.3
#: a fit whose mean reprojection error (all points, confidence > 0.3) exceeds this share of the
#: image height is flagged ``bad_fit`` in report.json and warned about on the command line. 5 %:
#: the fits of the rendered test clips with the fit-budget priors reach 1.6 % (4.5 px of 288);
#: a photo read on its side (EXIF ignored) gave 30 % (issue 19).
BAD_FIT_SHARE = 0.05
#: fit_video's default for the clip shape fit (``fit_shape=None``). Off, from measurement (issue 19):
#: on the 6-frame demo clip (mean shape, fit-budget priors, 10 iterations) it lowered the error a
#: little (all 3.74 -> 3.49 px, body 7.44 -> 6.79, hands 2.77 -> 2.62; height 1.705 m, true 1.690);
#: on a real 41-frame ASL clip (4 iterations) it raised it (all 10.2 -> 13.2 px, hands 7.8 -> 12.0;
#: body 18.0 -> 17.2); on a rendered signer 20 % taller (tiny priors) the shape stage's own error fell
#: 39.5 -> 7.5 px but the fitted height stayed at the mean (1.685 m): the pose and depth absorb it.
FIT_SHAPE_DEFAULT = False
#: fit_video's schedule for temporal presets when ``schedule=None`` (preset keys ``schedule`` /
#: ``window``, :mod:`dexavatar.fitting.methods`), with ``iterations``: LBFGS iterations a stage of
#: the sequence windows (used unless the call overrides ``lbfgs.iterations``). Measured (issue 13,
#: tests/benchmarks/measure_sequence_schedule.py, quick set 16 signs x 16 frames, paired bootstrap
#: over signs, sequence - frame, mm): windows of 16 at the preset's 30 iterations were worse on the
#: hands (one window per batch: LHand +0.88 [+0.19, +1.52], RHand +0.25 [-0.27, +0.71], UBody(-F)
#: -4.20 [-9.73, +0.57]); at 60 iterations no worse anywhere (UBody(-F) -5.85 [-11.49, -1.10],
#: LHand +0.54 [-0.10, +1.16], RHand -0.41 [-0.92, +0.05]), so that is the default. fit-video's fit
#: on a rendered 40-frame clip (tests/benchmarks/bm_video_speed.py, 2 cores, one thread, machine
#: otherwise idle): this default 2.31 s/frame (reprojection all / body / hands 3.07 / 8.02 / 1.78 px),
#: frame after frame 3.12 s/frame (3.11 / 7.75 / 1.90 px), windows of 16 at 30 iterations 1.31
#: s/frame (3.61 / 8.59 / 2.30 px).
VIDEO_SCHEDULE_DEFAULT = {"schedule": "sequence", "window": 16, "iterations": 60}


@dataclass
class VideoFit:
    """What :func:`fit_video` returns.

    ``result`` (:class:`~dexavatar.fitting.fit.FitResult`), ``observations`` (the
    :class:`~dexavatar.fitting.observations.SignObservations` fitted), ``keypoints``
    (:class:`~dexavatar.io.detections.Keypoints2D`, COCO-WholeBody), ``frames``
    ((T, H, W, 3) uint8, or None for keypoint-only inputs), ``fps``, ``vertices`` (T, V, 3),
    ``faces``, ``report`` (the dict of ``report.json``), ``files`` (name -> path, empty when
    ``out`` was None), ``overlay_frames`` ((T, H, W, 3) uint8 when rendered, else None).
    """

    name: str
    source: str
    result: object
    observations: object
    keypoints: object
    frames: np.ndarray | None
    fps: float
    vertices: np.ndarray
    faces: np.ndarray
    report: dict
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
                "shape_fitted": r["shape"]["enabled"], "body_parts": r.get("body_parts")}

    def background(self) -> np.ndarray:
        """The input frames, or white frames of the image size for keypoint-only inputs."""
        if self.frames is not None:
            return self.frames
        W, H = self.keypoints.image_size
        return np.full((self.num_frames, H, W, 3), 255, np.uint8)


# ------------------------------------------------------------------------------- the demo clip
def _signing_pose(body_model, T: int) -> dict:
    """T frames of a two-handed signing motion: both hands in front of the chest, palms to the
    camera, fingers spread, the forearms swinging in and out in opposite phase."""
    body = torch.zeros(T, 21, 3)
    for t in range(T):
        phase = np.sin(2 * np.pi * t / max(T, 1))
        for joint, rot in (("left_shoulder", (("z", 25.0 + 10 * phase),)),
                           ("left_elbow", (("z", 80.0 - 15 * phase),)),
                           ("left_wrist", (("x", -90.0),)),
                           ("right_shoulder", (("z", -25.0 + 10 * phase),)),
                           ("right_elbow", (("z", -80.0 - 15 * phase),)),
                           ("right_wrist", (("x", -90.0),))):
            body[t, joint_index(joint) - 1] = torch.as_tensor(axis_rotations(*rot), dtype=torch.float32)
    splay = {"index": -12.0, "middle": 0.0, "pinky": 20.0, "ring": 10.0, "thumb": -20.0}
    angles = np.zeros((15, 3))
    for i, finger in enumerate(("index", "middle", "pinky", "ring", "thumb")):
        angles[3 * i, 1] = splay[finger]
    frames = hand_frames(body_model)
    hands = {s: hand_angles_to_pose(torch.as_tensor(angles), s, frames).float()[None].expand(T, 15, 3)
             for s in ("left", "right")}
    return {"body_pose": body, "left_hand_pose": hands["left"], "right_hand_pose": hands["right"]}


def demo_clip(path, body_model=None, frames: int = 8, size=(384, 288), fps: float = 10.0,
              background=(70, 90, 110), return_truth: bool = False, tilt_deg: float = 0.0,
              tilt_axis=(0.0, 0.0, 1.0), betas=None):
    """Render a short clip of the body model signing and write it as a video (.mp4 / .gif).

    The model faces the camera, both hands raised in front of the chest (palms to the camera,
    fingers spread), the forearms swinging in opposite phase and the body swaying a little.
    ``tilt_deg`` leans the whole body (global orientation, about the pelvis) by that angle about
    ``tilt_axis`` (world; the default, the camera's viewing axis, leans it sideways in the image,
    a positive angle to the image left; ``(1, 0, 0)`` pitches it toward the camera).
    Needs off-screen rendering (OSMesa); nothing is downloaded.

    Parameters
    ----------
    path : str or Path
        Output video.
    body_model : BodyModel, optional
        Default: :func:`dexavatar.body_model.load_body_model` (the open model).
    frames : int
        Number of frames.
    size : (W, H)
        Image size in pixels.
    fps : float
    background : RGB
    return_truth : bool
        Also return ``{"camera", "vertices" (T, V, 3), "keypoints" (T, 76, 3), "uv" (T, 76, 2),
        "params"}`` (``params`` holds ``global_orient`` (T, 3) too).
    tilt_deg : float
        Lean of the whole body from upright, degrees (0: upright, facing the camera).
    tilt_axis : (3,) array-like
        World axis of the lean (normalised here).
    betas : (10,) array-like, optional
        Body shape of the signer (default: the mean shape).

    Returns
    -------
    Path, or ``(Path, truth)``.
    """
    if body_model is None:
        body_model = load_body_model()
    T = int(frames)
    if T < 1:
        raise ValueError(f"demo_clip: frames must be >= 1, got {frames!r}")
    W, H = int(size[0]), int(size[1])
    camera = front_camera(W, H, target=(0.0, 0.3, 0.0), extent=1.3)
    pose = _signing_pose(body_model, T)
    transl = torch.tensor([[0.03 * np.sin(2 * np.pi * t / max(T, 1)), 0.0, 0.0] for t in range(T)],
                          dtype=torch.float32)
    axis = np.asarray(tilt_axis, np.float64).reshape(3)
    if not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-9 or not np.isfinite(float(tilt_deg)):
        raise ValueError(f"demo_clip: tilt_axis must be a non-zero 3-vector and tilt_deg finite, got {tilt_axis!r}, {tilt_deg!r}")
    orient = torch.as_tensor(np.radians(float(tilt_deg)) * axis / np.linalg.norm(axis), dtype=torch.float32)
    global_orient = orient[None].expand(T, 3).contiguous()
    shape = {}
    if betas is not None:
        shape["betas"] = torch.as_tensor(np.asarray(betas, np.float32).reshape(1, -1)).expand(T, -1).contiguous()
    with torch.no_grad():
        out = body_model(**pose, global_orient=global_orient, transl=transl, **shape)
    vertices = out.vertices.numpy()
    images = np.stack([render_mesh(v, body_model.faces_np, camera, background=background)[..., :3] for v in vertices])
    path = Path(path)
    save_video(images, path, fps=fps)
    if not return_truth:
        return path
    kp = out.keypoints.numpy()
    return path, {"camera": camera, "vertices": vertices, "keypoints": kp, "uv": project(kp, camera),
                  "params": {k: v.numpy() for k, v in pose.items()} | {"transl": transl.numpy(),
                                                                        "global_orient": global_orient.numpy(),
                                                                        "betas": (np.zeros(10, np.float32) if betas is None
                                                                                  else np.asarray(betas, np.float32))}}


# ------------------------------------------------------------------------------------- input
def _keypoints_only(path: Path) -> bool:
    if path.is_file():
        return path.suffix.lower() in KEYPOINT_SUFFIXES
    if path.is_dir():
        has_json = any(p.suffix.lower() == ".json" for p in path.iterdir() if p.is_file())
        has_images = any(p.suffix.lower() in IMAGE_SUFFIXES for p in path.iterdir() if p.is_file())
        return has_json and not has_images
    return False


def _load_keypoint_file(path: Path, image_size):
    if path.suffix.lower() == ".pose":
        kp = load_pose_file(path, image_size=image_size)
        fps = None
        try:
            fps = float(_read(path).body.fps) or None
        except Exception:
            pass
        return kp, fps
    if path.is_dir() and any(path.glob("*_keypoints.json")):
        op = load_openpose_folder(path, image_size=image_size)
        xy, conf = openpose_to_coco_wholebody(op)
        return Keypoints2D(xy, conf, "coco_wholebody", op.image_size, str(path), op.frame_ids), None
    if path.is_file():
        if is_openpose_json(path):
            return load_openpose_file(path, image_size=image_size), None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"{path}: not a readable JSON file ({type(e).__name__}: {e})") from None
        if isinstance(data, list) or (isinstance(data, dict) and "instance_info" in data and
                                      isinstance(data["instance_info"], list) and data["instance_info"]
                                      and "frame_id" in data["instance_info"][0]):
            return load_mmpose_wholebody(path, image_size=image_size), None
    return load_sapiens_json(path, image_size=image_size), None


def load_video_input(source, max_frames: int | None = None, stride: int = 1, image_size=None,
                     fps: float | None = None, progress: bool = True, keypoints=None,
                     hand_fallback: bool = True) -> dict:
    """Read ``source`` and detect (or load) its COCO-WholeBody keypoints.

    ``source`` may be one image (.jpg, .png, ...: a one-frame video, its EXIF orientation
    applied; MediaPipe runs in its still-image mode), and ``keypoints`` a keypoint file for the
    frames instead of MediaPipe (an OpenPose ``*_keypoints.json`` for one image, or any keypoint
    input fit_video reads, with as many frames). ``hand_fallback``: MediaPipe Hands where
    Holistic found no hand (:func:`dexavatar.video.hands.recover_hands`).

    Returns ``{"frames": (T, H, W, 3) uint8 or None, "keypoints": Keypoints2D (image_size set),
    "fps", "kind": "video" | "frames" | "image" | "keypoints" | "image+keypoints",
    "seconds_read", "seconds_detect", "orientation" (the input's orientation metadata, or None),
    "hands" (the fallback's report, or None)}``.
    Raises ValueError / FileNotFoundError with a one-line message for every input problem
    (missing path, corrupt file, no image size for keypoints, mediapipe missing).
    """
    _check_args(max_frames, stride)
    path = Path(source).expanduser()
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file or folder; pass a video file (.mp4, .mov, ...), a folder "
                                f"of frames, a .pose file or a folder of keypoint JSON files")
    if image_size is not None:
        image_size = (int(image_size[0]), int(image_size[1]))
    t0 = time.perf_counter()
    if keypoints is None and _keypoints_only(path):
        kp, file_fps = _load_keypoint_file(path, image_size)
        if image_size is not None:
            kp.image_size = image_size
        if kp.image_size is None:
            raise ValueError(f"{path}: the keypoint file does not record the image size; give it "
                             f"(fit_video(..., image_size=(W, H)) or --image-size WxH)")
        keep = np.arange(kp.num_frames)[::stride]
        if max_frames is not None:
            keep = keep[:max_frames]
        kp = Keypoints2D(kp.xy[keep], kp.conf[keep], kp.layout, kp.image_size, kp.source,
                         [kp.frame_ids[i] for i in keep])
        rate = float(fps or file_fps or 25.0) / (1 if fps else stride)
        return {"frames": None, "keypoints": kp, "fps": rate, "kind": "keypoints",
                "seconds_read": time.perf_counter() - t0, "seconds_detect": 0.0, "orientation": None, "hands": None}
    frames, rate, info = read_frames(path, max_frames=max_frames, stride=stride, progress=progress, return_info=True)
    kind = info["kind"]
    t1 = time.perf_counter()
    H, W = frames.shape[1:3]
    if keypoints is not None:
        kpath = Path(keypoints).expanduser()
        if not kpath.exists():
            raise FileNotFoundError(f"{kpath}: no such keypoint file")

        if is_openpose_json(kpath):
            kp = load_openpose_file(kpath, image_size=(W, H))
        else:
            kp, _ = _load_keypoint_file(kpath, (W, H))
        if kp.image_size is not None and tuple(kp.image_size) != (W, H):
            raise ValueError(f"{kpath}: the keypoints are for a {kp.image_size[0]}x{kp.image_size[1]} image, "
                             f"{path} is {W}x{H} (after its orientation metadata); pass the matching image")
        kp.image_size = (W, H)
        if kp.num_frames != len(frames):
            raise ValueError(f"{kpath}: {kp.num_frames} keypoint frames for the {len(frames)} frames of {path}")
        kp.source = str(kpath)
        return {"frames": frames, "keypoints": kp, "fps": float(fps or rate), "kind": f"{kind}+keypoints",
                "seconds_read": t1 - t0, "seconds_detect": 0.0, "orientation": info.get("orientation"),
                "hands": None}

    try:
        kp, raw = detect_holistic(frames, progress=progress, return_raw=True, static_image_mode=len(frames) == 1)
        hands = None
        if hand_fallback:
            kp, hands = recover_hands(frames, kp, raw, progress=progress)
    except DetectorUnavailable as e:
        raise ValueError(str(e)) from None
    kp.source = str(path)
    return {"frames": frames, "keypoints": kp, "fps": float(fps or rate), "kind": kind,
            "seconds_read": t1 - t0, "seconds_detect": time.perf_counter() - t1,
            "orientation": info.get("orientation"), "hands": hands}


# ------------------------------------------------------------------------------ initialisation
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
            body_mean = body_prior.decode(torch.zeros(1, body_prior.latent_dim))["pose"][0].float().numpy()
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
    body_method = load_method(base, **BODY_INIT_OVERRIDES, **prior_override)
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
#: what marks a folder as an earlier fit-video output (replaced whole by the next run)
_VIDEO_OUTPUT = ("run.json", "report.json")


def _check_out(out) -> Path | None:
    """``out`` as a Path (None stays None), refused early when it is a file or a folder holding
    files that are not an earlier fit-video run (:func:`dexavatar.staging.check_target`)."""
    if out is None:
        return None
    out = Path(out).expanduser()
    check_target(out, True, "--out", recognise=_VIDEO_OUTPUT)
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
                                            keypoints=kp, progress=False)
        Image.fromarray(fit.overlay_frames[0]).save(folder / "overlay.png")
        files["overlay"] = folder / "overlay.png"
    elif videos:
        camera = fit.observations.camera
        fit.overlay_frames = overlay_frames(fit.background(), fit.vertices, fit.faces, camera, keypoints=kp,
                                            progress=progress)
        files["overlay"] = save_video(fit.overlay_frames, folder / "overlay.mp4", fps=fit.fps)
        files["side_by_side"] = side_by_side_video(fit.background(), fit.vertices, fit.faces, camera,
                                                   folder / "side_by_side.mp4", fps=fit.fps, keypoints=kp,
                                                   progress=progress)
    return files


# ----------------------------------------------------------------------------------- the call
def fit_video(source, out=None, method="dexavatar", body_model=None, max_frames: int | None = None, stride: int = 1,
              one_handed: bool | None = None, progress: bool = True, export: bool = True, videos: bool = True,
              image_size=None, fps: float | None = None, priors: dict | None = None,
              train_if_missing: str | None = "quick", name: str | None = None,
              method_overrides: dict | None = None, free_orientation: bool = False,
              orientation_sigma_deg: dict | None = None, hip_conf: float = 0.6, keypoints=None,
              hand_fallback: bool = True, fit_shape: bool | None = None,
              bad_fit_share: float = BAD_FIT_SHARE, whole_body: str | bool | None = "auto",
              schedule: str | None = None, window: int | None = None, shipped_priors: bool = True) -> VideoFit:
    """Fit SMPL-X to a video (or its keypoints) on a CPU; see the module doc for the steps.

    Parameters
    ----------
    source : str or Path
        A video file, a folder of frames, a ``.pose`` file, an MMPose ``.json``, or a folder of
        Sapiens / OpenPose keypoint JSON files.
    out : str or Path, optional
        Output folder (module doc); None: nothing is written.
    method : str or Method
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
    keypoints : str or Path, optional
        Keypoints for the frames of ``source`` instead of MediaPipe: an OpenPose
        ``*_keypoints.json`` (BODY25 + hands + face) for one image, or another keypoint input
        with as many frames (:func:`load_video_input`).
    hand_fallback : bool
        True (default): MediaPipe Hands on the frames / sides where Holistic found no hand, on the
        frame and on a wrist crop, and short gaps bridged (:mod:`dexavatar.video.hands`).
    fit_shape : bool, optional
        Fit one body shape (betas) for the whole clip with the camera depth, between the
        initialisation and the fit (:func:`dexavatar.video.shape.fit_clip_shape`); the fit holds it.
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

    Returns
    -------
    VideoFit
        Its ``report`` (also ``out/report.json``) holds ``frames``, ``fps``, ``image_size``,
        ``seconds`` (read, detect, init, fit, outputs), ``seconds_per_frame`` (``detection``,
        ``init``, ``fit``), ``reprojection_px`` (``all`` / ``body`` / ``hands``, confidence >
        0.3), ``per_frame_reprojection_px``, ``frames_without_person``, ``flagged_frames``
        (frame -> flags), ``decision`` (Hand Decision Maker), ``files`` and ``orientation``:
        how the fitted body leans (:func:`~dexavatar.video.upright.body_tilt`; per frame
        ``tilt_deg``, the trunk's angle to the image's vertical, with ``roll_deg``,
        ``pitch_deg``, ``yaw_deg``, ``orient_tilt_deg``; ``tilt_median_deg``, ``tilt_max_deg``,
        ``yaw_abs_median_deg``, ``yaw_abs_max_deg``; ``hips_used`` per frame; ``held`` whether the
        fit held the torso stage's orientation; the prior's ``sigma_deg``); ``input_orientation``:
        the orientation metadata of the input (EXIF orientation of an image, rotation tag of a
        video; :func:`~dexavatar.video.io.read_frames`), None for keypoint-only inputs; ``hands``:
        the hand fallback's report (per-hand detection rate of Holistic, after the fallback and
        after bridging, share of frames with the wrist in view; :func:`~dexavatar.video.hands.recover_hands`),
        None where it did not run; ``shape``: the clip shape fit (``enabled``, betas, heights,
        errors) or ``{"enabled": False}``; ``fit_quality``: ``reprojection_share_of_height``
        (mean error all / body / hands over the image height), ``threshold``, ``bad_fit`` (bool),
        ``bad_frames`` (frames whose own error exceeds the threshold), ``warning`` (text or None);
        ``body_parts`` (``["upper"]`` or ``["upper", "legs"]``), ``body_parts_reason`` (why), and
        ``whole_body`` (the decision's details, the body prior used and the camera depths).

    Raises
    ------
    FileNotFoundError, ValueError
        Missing or unreadable input, no person in any frame, mediapipe not installed,
        rendering unavailable with ``videos=True``, an unknown method; nothing is written then.
    """
    out = _check_out(out)
    if videos and out is not None:
        if not rendering_available():
            raise ValueError("rendering the overlay videos needs off-screen OpenGL (OSMesa), which is not "
                             "available here; install the render extra, or pass videos=False (--no-videos)")
    if isinstance(method, (str, Path)):
        method = load_method(method, **(method_overrides or {}))
    elif method_overrides:
        method = load_method(method.source or method.name, **method_overrides)
    user_iterations = "iterations" in ((method_overrides or {}).get("lbfgs") or {})
    method = _with_schedule(method, schedule, window, keep_iterations=user_iterations)
    held = not free_orientation
    if held and "global_orient" in method.free:
        method = dataclasses.replace(method, options={**method.options,
                                                      "free": [k for k in method.free if k != "global_orient"]})
    t_start = time.perf_counter()
    inp = load_video_input(source, max_frames=max_frames, stride=stride, image_size=image_size, fps=fps,
                           progress=progress, keypoints=keypoints, hand_fallback=hand_fallback)
    kp, T = inp["keypoints"], inp["keypoints"].num_frames
    person = (kp.conf > _MIN_CONF).any(axis=1)
    if not person.any():
        raise ValueError(f"{source}: no person found in any of the {T} frames (no keypoint with confidence > "
                         f"{_MIN_CONF}); check that the signer is visible (upper body and hands in the image)")
    shoulders = (kp.conf[:, [5, 6]] >= _MIN_CONF).any(axis=1)
    if not shoulders.any():
        raise ValueError(f"{source}: no frame of {T} shows a shoulder confidently (confidence >= {_MIN_CONF}); "
                         f"the camera is placed from the torso, so the upper body must be in the image")

    parts = plan_body_parts(kp, whole_body)
    prior_note, own_prior = None, method.body_prior
    if parts["legs"]:
        method, prior_note = whole_body_method(method)
    if body_model is None:
        body_model = load_body_model()
    if priors is None:
        priors = load_priors(method, body_model, train_if_missing=train_if_missing, progress=progress,
                             shipped=shipped_priors)
    elif method.body_prior != own_prior:
        priors = whole_body_priors(method, priors, body_model, train_if_missing, progress)
    t_init = time.perf_counter()
    init, camera, info = initialise(kp, body_model, priors, method=method, progress=progress,
                                    orientation_sigma_deg=orientation_sigma_deg, hip_conf=hip_conf,
                                    lower_body=parts["legs"])
    shape_info = {"enabled": False}
    if FIT_SHAPE_DEFAULT if fit_shape is None else fit_shape:
        betas, updated, shape_info = fit_clip_shape(kp, init, camera, body_model, min_conf=_MIN_CONF)
        shape_info = {"enabled": True, **shape_info}
        init = dict(init, betas=betas, transl=updated["transl"])
    name = name or Path(str(source)).stem or "video"
    obs = SignObservations(name, kp.xy, kp.conf, camera, init, one_handed=one_handed,
                           hands=info["hands"], frame_ids=np.asarray(kp.frame_ids), lower_body=parts["legs"])
    t_fit = time.perf_counter()
    result = fit_signs([obs], method, body_model, priors=priors, progress=progress)[0]
    seconds_fit = time.perf_counter() - t_fit
    vertices = fit_vertices(result, body_model)
    rep = per_frame_reprojection(result, obs, body_model)
    tilt = tilt_summary(body_tilt(result.params["global_orient"], result.params["body_pose"], camera))
    tilt.update(hips_used=[bool(x) for x in info["hips_used"]], held=held, hip_conf=info["hip_conf"],
                sigma_deg=info["orientation_sigma_deg"])
    flagged = {int(t): f for t, f in result.flagged_frames().items()}
    counts: dict[str, int] = {}
    for f in flagged.values():
        for x in f:
            counts[x] = counts.get(x, 0) + 1
    report = {
        "source": str(source), "input": inp["kind"], "method": method.name, "frames": T, "fps": inp["fps"],
        "schedule": {"schedule": method.schedule if method.temporal else "independent",
                     "window": int(method.window) if method.temporal and method.schedule == "sequence" else None,
                     "iterations": int(method.lbfgs["iterations"])},
        "image_size": list(kp.image_size), "one_handed": one_handed,
        "seconds": {"read": round(inp["seconds_read"], 3), "detect": round(inp["seconds_detect"], 3),
                    "init": round(t_fit - t_init, 3), "fit": round(seconds_fit, 3)},
        "seconds_per_frame": {"detection": round(inp["seconds_detect"] / T, 4),
                              "init": round((t_fit - t_init) / T, 4), "fit": round(seconds_fit / T, 4)},
        "reprojection_px": {k: _nan_none(rep[f"mean_{k}"]) for k in ("all", "body", "hands")},
        "reprojection_min_conf": _MIN_CONF,
        "per_frame_reprojection_px": {k: [_nan_none(x) for x in rep[k]] for k in ("all", "body", "hands")},
        "frames_without_person": [int(t) for t in np.flatnonzero(~person)],
        "flagged_frames": flagged, "flag_counts": counts,
        "decision": result.decision,
        "orientation": tilt,
        "input_orientation": inp.get("orientation"),
        "hands": inp.get("hands"),
        "shape": shape_info,
        "fit_quality": fit_quality(rep, kp.image_size, bad_fit_share),
        "body_parts": parts["body_parts"], "body_parts_reason": parts["reason"],
        "whole_body": {**{k: v for k, v in parts.items() if k not in ("body_parts", "reason")},
                       "body_prior": method.body_prior or None, "prior_note": prior_note, "camera": info.get("camera")},
    }
    fit = VideoFit(name, str(source), result, obs, kp, inp["frames"], float(inp["fps"]), vertices,
                   np.asarray(body_model.faces_np), report, init=init)
    if out is None:
        if videos:
            fit.overlay_frames = overlay_frames(fit.background(), vertices, fit.faces, camera, keypoints=kp,
                                                progress=progress)
        report["seconds"]["total"] = round(time.perf_counter() - t_start, 3)
        return fit

    # built in a staging folder beside out, swapped in whole on success (an earlier run's files
    # never survive beside the new ones); out is untouched when anything fails
    with staged_output(out, overwrite=True, what="--out", kind="fit-video", recognise=_VIDEO_OUTPUT) as staging:
        t_out = time.perf_counter()
        files = _write_outputs(fit, staging, body_model, export, videos, progress)
        report["seconds"]["outputs"] = round(time.perf_counter() - t_out, 3)
        report["seconds"]["total"] = round(time.perf_counter() - t_start, 3)
        report["files"] = sorted([p.name for p in files.values()] + ["report.json"])
        report["file_hashes"] = file_hashes(staging)  # every file of the run (run.json aside) with its SHA-256
        write_json(staging / "report.json", report, indent=1)
    fit.out = out
    fit.files = {k: out / Path(p).name for k, p in files.items()} | {"report": out / "report.json"}
    return fit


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
    if chosen["schedule"] == "sequence" and method.lbfgs.get("optimizer") != "torch":
        raise ValueError(f"schedule 'sequence' needs lbfgs.optimizer 'torch'; the preset {method.name!r} has "
                         f"{method.lbfgs.get('optimizer')!r} (independent per-frame problems)")
    options = {**method.options, **chosen}
    iters = VIDEO_SCHEDULE_DEFAULT.get("iterations")
    if chosen["schedule"] == "sequence" and not own and not keep_iterations and iters:
        options["lbfgs"] = {**method.lbfgs, "iterations": int(iters)}
    return dataclasses.replace(method, options=options)


# ---------------------------------------------------------------------------- notebook views
def overlay_strip(fit: VideoFit, n: int = 6, height: int | None = None) -> np.ndarray:
    """``n`` evenly spaced overlay frames side by side (titled with the frame number), uint8."""
    images = fit.overlay_frames
    if images is None:
        images = fit.overlay_frames = overlay_frames(fit.background(), fit.vertices, fit.faces,
                                                     fit.observations.camera, keypoints=fit.keypoints,
                                                     progress=False)
    idx = np.unique(np.linspace(0, len(images) - 1, max(1, min(n, len(images)))).round().astype(int))
    picks = [images[i] for i in idx]
    if height is not None and picks[0].shape[0] != height:
        from PIL import Image

        w = int(round(picks[0].shape[1] * height / picks[0].shape[0]))
        picks = [np.asarray(Image.fromarray(p).resize((w, height))) for p in picks]
    return side_by_side(picks, titles=[f"frame {i}" for i in idx])


def plot_reprojection(fit: VideoFit):
    """Per-frame mean reprojection error (px; body, hands, all) with the flagged frames marked."""
    import matplotlib.pyplot as plt

    rep = fit.report["per_frame_reprojection_px"]
    fig, ax = plt.subplots(figsize=(7, 3))
    t = np.arange(fit.num_frames)
    for key, style in (("all", "-k"), ("body", "-r"), ("hands", "-b")):
        ax.plot(t, [np.nan if v is None else v for v in rep[key]], style, marker=".", label=key)
    for f in fit.report["frames_without_person"]:
        ax.axvspan(f - 0.5, f + 0.5, color="0.85", lw=0)
    ax.set_xlabel("frame")
    ax.set_ylabel("reprojection error (px)")
    ax.set_title("mean distance to the detected keypoints (conf > 0.3); grey: no person")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_hand_detection(fit: VideoFit):
    """Per hand, which step found it in each frame (Holistic, MediaPipe Hands on the frame or on
    the wrist crop, bridged, missing), with the detection rates before / after the fallback."""
    import matplotlib.pyplot as plt

    hands = fit.report.get("hands")
    fig, ax = plt.subplots(figsize=(7, 1.9))
    if not hands:
        ax.text(0.5, 0.5, "no hand fallback in this fit (keypoint input, or hand_fallback=False)", ha="center")
        ax.set_axis_off()
        return fig
    colours = {"holistic": "tab:green", "hands_full": "tab:blue", "hands_crop": "tab:purple", "bridged": "tab:orange",
               None: "0.85"}
    for row, side in enumerate(("left", "right")):
        for t, by in enumerate(hands["found_by"][side]):
            ax.barh(row, 1, left=t - 0.5, color=colours[by], edgecolor="none")
    rate = hands["detection_rate"]
    ax.set_yticks([0, 1], [f"{s} hand: {100 * rate['holistic'][s]:.0f} % -> {100 * rate['after_bridging'][s]:.0f} %"
                           for s in ("left", "right")])
    ax.set_xlabel("frame")
    ax.set_xlim(-0.5, hands["frames"] - 0.5)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colours.values()]
    ax.legend(handles, ["Holistic", "Hands (frame)", "Hands (wrist crop)", "bridged", "missing"], fontsize=7,
              ncol=5, loc="upper center", bbox_to_anchor=(0.5, 1.45), frameon=False)
    fig.tight_layout()
    return fig


def plot_losses(fit: VideoFit, terms=("total", "data", "init", "body_prior", "hand_prior", "temporal", "collision")):
    """Loss curves of the fit: each term over the LBFGS evaluations, summed over frames per
    (stage, step), log scale."""
    import matplotlib.pyplot as plt

    h = fit.result.history
    fig, ax = plt.subplots(figsize=(7, 3.2))
    if h is None or h.empty:
        ax.text(0.5, 0.5, "no loss history", ha="center")
        return fig
    g = h.groupby(["stage", "step"], sort=True)[[c for c in terms if c in h.columns]].mean().reset_index()
    x = np.arange(len(g))
    for term in terms:
        if term in g and (g[term] > 0).any():
            ax.plot(x, g[term].clip(lower=1e-6), label=term)
    for s in g["stage"].unique()[1:]:
        ax.axvline(int(np.flatnonzero(g["stage"].to_numpy() == s)[0]), color="0.7", ls="--", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("LBFGS evaluation (stages split by dashes; mean over frames)")
    ax.set_ylabel("weighted loss")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig
