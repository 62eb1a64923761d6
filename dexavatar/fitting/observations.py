"""What a fit sees of one sign: 2D keypoints, a camera and the regressors' initial estimate.

:class:`SignObservations` is the one input type of the optimiser (:mod:`dexavatar.fitting.fit`);
constructors turn the synthetic evaluation set (:func:`from_eval_set`) and real detector outputs
into it (:func:`load_sign_folder`, :func:`load_observations`: an SGNify-layout folder with MMPose /
Sapiens / OpenPose keypoints, SMPLer-X and HaMeR files; the layout is described above them). Every array is per frame, T frames:

=============================  ===================================================================
``kp2d`` (T, 133, 2)           COCO-WholeBody keypoints, pixels (Sapiens / MMPose-like)
``conf`` (T, 133)              confidences in [0, 1]; NaN / missing points arrive as 0 here
``camera``                     :class:`~dexavatar.camera.PinholeCamera` (one per sign, fixed)
``init``                       the regressor's start (SMPLer-X-like), world frame:
                               ``betas (10,)``, ``global_orient (T, 3)``, ``transl (T, 3)``,
                               ``body_pose (T, 21, 3)``, ``left_hand_pose`` / ``right_hand_pose``
                               ``(T, 15, 3)`` (axis-angle, radians)
``hands``                      optional hand-regressor (HaMeR-like) poses:
                               ``{"left": (T, 15, 3), "right": (T, 15, 3)}``
``one_handed``                 the sign's class when known (``signs.txt``), else None
``dominant``                   the TRUE dominant hand when known (evaluation only; the fit
                               never reads it, the Hand Decision Maker decides)
``gt``                         optional ground-truth parameters (evaluation only)
``decision_track``             optional: the whole detected 2D track of the sign, for the Hand
                               Decision Maker only (the fit never reads it): ``{"kp2d": (N, 133,
                               2), "conf": (N, 133), "frame_ids": (N,)}``, N >= T frames (the
                               SGNify folder's whole keypoint sequence, of which ``kp2d`` is the
                               central segment; the synthetic set's ``track_kp2d``). None: the
                               decider sees only ``kp2d`` / ``conf``
``lower_body``                 False (default, the paper's rule): the lower-body keypoints (COCO
                               11-22) get weight 0 in the data term; True: they are fitted
                               (whole-body input, :mod:`dexavatar.video.whole_body`)
=============================  ===================================================================

Hands that the detector gave to the wrong side (a hand's root at the other body wrist,
:func:`hand_swaps`) are put back on construction, for every method alike, and those frames carry
the input flag ``hands_swapped``: one such frame at the start of a sign otherwise drags the
dominant arm across the body, and the frame-after-frame fits carry it to the sign's end
(docs/decisions.md, "Swapped hands put back").

A per-sign camera with per-frame regressor camera translations is folded into the body
translation: with ``x_cam = R x + t_f`` and the fixed camera ``t_ref`` (the median over frames),
``transl_f = Rᵀ (t_f − t_ref)`` gives the same projection.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dexavatar.camera import PinholeCamera
from dexavatar.io.detections import (
    DetectionFormatError,
    load_mmpose_wholebody,
    load_openpose_folder,
    load_sapiens_json,
    openpose_to_coco_wholebody,
    order_by_frame_number,
)
from dexavatar.io.jsonio import read_json
from dexavatar.io.regressors import load_hamer_folder, load_smplerx_folder
from dexavatar.io.sgnify import SgnifyEvalSet, read_signs

__all__ = ["SignObservations", "from_eval_set", "eval_set_observations", "INPUT_FLAGS", "load_sign_folder",
           "load_observations", "load_keypoints_folder", "ObservationFormatError",
           "hand_swaps", "unswap_hands",
           "MissingInputWarning"]

#: per-frame input flags (see :meth:`SignObservations.input_flags`)
INPUT_FLAGS = ("no_keypoints", "no_left_hand", "no_right_hand", "nonfinite_input", "hands_swapped")

#: COCO-WholeBody: the body's wrists and the hands' roots (hand point 0 is the wrist)
_BODY_WRIST = {"left": 9, "right": 10}
_HAND_ROOT = {"left": 91, "right": 112}
_HAND_SLICE = {"left": slice(91, 112), "right": slice(112, 133)}
SWAP_MIN_CONF = 0.3     # hand roots that take part in the left/right check
SWAP_WRIST_CONF = 0.1   # body wrists that do (a weakly seen wrist is still where it is)


def hand_swaps(kp2d, conf, min_conf: float = SWAP_MIN_CONF) -> np.ndarray:
    """Frames ``(T,)`` bool whose two hands' 21 points were given to the wrong side.

    Whole-body detectors sometimes exchange the hands (the left hand's points returned as the
    right's). A hand's root (its point 0, the wrist) then sits at the *other* body wrist (COCO 9 /
    10). Per hand slot with a confident root: it points to a swap when it lies within a quarter of
    the shoulder width (the person's scale in the image; 40 px without confident shoulders) of
    the other body wrist and its own body wrist is missing or at least that much farther away;
    it points against one when it lies nearer its own wrist than the other. A frame is swapped
    when some slot points to a swap and none against. Hand roots take part above ``min_conf``,
    body wrists and shoulders above :data:`SWAP_WRIST_CONF`."""
    kp = np.asarray(kp2d, np.float64)
    c = np.asarray(conf, np.float64)
    sw = np.linalg.norm(kp[:, 5] - kp[:, 6], axis=-1)
    wc = SWAP_WRIST_CONF
    scale = 0.25 * np.where((c[:, 5] > wc) & (c[:, 6] > wc) & (sw > 1), sw, 160.0)
    T = kp.shape[0]
    pro, con = np.zeros(T, bool), np.zeros(T, bool)
    for s, o in (("left", "right"), ("right", "left")):
        root = kp[:, _HAND_ROOT[s]]
        ok = c[:, _HAND_ROOT[s]] > min_conf
        own_ok, oth_ok = c[:, _BODY_WRIST[s]] > wc, c[:, _BODY_WRIST[o]] > wc
        d_own = np.where(own_ok, np.linalg.norm(root - kp[:, _BODY_WRIST[s]], axis=-1), np.inf)
        d_oth = np.where(oth_ok, np.linalg.norm(root - kp[:, _BODY_WRIST[o]], axis=-1), np.inf)
        with np.errstate(invalid="ignore"):  # inf - inf where both wrists are missing: no evidence
            pro |= ok & (d_oth < scale) & (d_own - d_oth > scale)
        con |= ok & (d_own <= d_oth)
    return pro & ~con


def unswap_hands(kp2d, conf, min_conf: float = SWAP_MIN_CONF):
    """``(kp2d, conf, swapped)``: the hands' points put back on their sides in the frames
    :func:`hand_swaps` finds (copies; ``swapped`` (T,) bool)."""
    kp, c = np.array(kp2d, copy=True), np.array(conf, copy=True)
    swapped = hand_swaps(kp, c, min_conf)
    if swapped.any():
        L, R = _HAND_SLICE["left"], _HAND_SLICE["right"]
        for a in (kp, c):
            left = a[swapped, L].copy()
            a[swapped, L] = a[swapped, R]
            a[swapped, R] = left
    return kp, c, swapped

_POSE_SHAPES = {"global_orient": (3,), "transl": (3,), "body_pose": (21, 3), "left_hand_pose": (15, 3),
                "right_hand_pose": (15, 3)}


@dataclass
class SignObservations:
    """The inputs of one sign's fit (see the module doc for the fields and shapes)."""

    name: str
    kp2d: np.ndarray
    conf: np.ndarray
    camera: object
    init: dict
    one_handed: bool | None = None
    dominant: str | None = None
    hands: dict | None = None
    gt: dict | None = None
    frame_ids: np.ndarray | None = None
    decision_track: dict | None = field(default=None, repr=False)
    nonfinite: np.ndarray = field(default=None, repr=False)
    swapped: np.ndarray = field(default=None, repr=False)
    lower_body: bool = False

    def __post_init__(self):
        kp = np.asarray(self.kp2d, np.float64)
        conf = np.asarray(self.conf, np.float64)
        if kp.ndim != 3 or kp.shape[1:] != (133, 2):
            raise ValueError(f"{self.name}: kp2d must be (T, 133, 2) COCO-WholeBody pixels, got {kp.shape}")
        if conf.shape != kp.shape[:2]:
            raise ValueError(f"{self.name}: conf must be {kp.shape[:2]}, got {conf.shape}")
        T = kp.shape[0]
        if T < 1:
            raise ValueError(f"{self.name}: no frames")
        bad = ~np.isfinite(kp).all(-1) | ~np.isfinite(conf)
        self.nonfinite = bad.any(-1)
        conf = np.where(bad, 0.0, np.clip(conf, 0.0, 1.0))
        kp = np.where(bad[..., None], 0.0, kp)
        # hands given to the wrong side by the detector are put back (and the frames flagged)
        kp, conf, self.swapped = unswap_hands(kp, conf)
        self.conf = conf.astype(np.float32)
        self.kp2d = kp.astype(np.float32)
        init = {k: np.asarray(v, np.float32) for k, v in self.init.items()}
        if "betas" not in init:
            raise ValueError(f"{self.name}: init needs 'betas'")
        init["betas"] = init["betas"].reshape(-1)
        for key, shape in _POSE_SHAPES.items():
            if key not in init:
                init[key] = np.zeros((T, *shape), np.float32)
            if init[key].shape != (T, *shape):
                raise ValueError(f"{self.name}: init[{key!r}] must be {(T, *shape)}, got {init[key].shape}")
            if not np.isfinite(init[key]).all():
                raise ValueError(f"{self.name}: init[{key!r}] has non-finite values; give the regressor's "
                                 f"output for every frame (interpolate its gaps first)")
        self.init = init
        if self.hands is not None:
            self.hands = {s: np.asarray(self.hands[s], np.float32) for s in ("left", "right")}
            for s, v in self.hands.items():
                if v.shape != (T, 15, 3):
                    raise ValueError(f"{self.name}: hands[{s!r}] must be {(T, 15, 3)}, got {v.shape}")
        if self.dominant not in (None, "left", "right"):
            raise ValueError(f"{self.name}: dominant must be None, 'left' or 'right', got {self.dominant!r}")
        self.frame_ids = np.arange(T) if self.frame_ids is None else np.asarray(self.frame_ids)
        if self.decision_track is not None:
            self.decision_track = _check_track(self.name, self.decision_track)

    def decision_input(self) -> tuple[np.ndarray, np.ndarray]:
        """What the Hand Decision Maker may see: ``(xy (N, 133, 2), conf (N, 133))``, the whole
        :attr:`decision_track` when there is one, else this sign's ``kp2d`` / ``conf``."""
        if self.decision_track is not None:
            return self.decision_track["kp2d"], self.decision_track["conf"]
        return self.kp2d, self.conf

    @property
    def num_frames(self) -> int:
        return int(self.kp2d.shape[0])

    @property
    def image_size(self) -> tuple[int, int]:
        return int(self.camera.width), int(self.camera.height)

    def input_flags(self, min_conf: float = 0.05) -> list[list[str]]:
        """Per frame, the :data:`INPUT_FLAGS` that apply: no confident keypoint at all, a hand
        with no confident point, or non-finite values in the input (set to confidence 0)."""
        ok = self.conf > min_conf
        out = []
        for t in range(self.num_frames):
            f = []
            if not ok[t].any():
                f.append("no_keypoints")
            if not ok[t, 91:112].any():
                f.append("no_left_hand")
            if not ok[t, 112:133].any():
                f.append("no_right_hand")
            if self.nonfinite[t]:
                f.append("nonfinite_input")
            if self.swapped[t]:
                f.append("hands_swapped")
            out.append(f)
        return out

    def take(self, frames) -> SignObservations:
        """A copy restricted to ``frames`` (indices into this sign's frames)."""
        idx = np.asarray(frames, dtype=int)
        init = {k: (v if k == "betas" else v[idx]) for k, v in self.init.items()}
        hands = None if self.hands is None else {s: v[idx] for s, v in self.hands.items()}
        gt = None
        if self.gt is not None:
            gt = {k: (v if np.ndim(v) < 2 or k == "betas" else np.asarray(v)[idx]) for k, v in self.gt.items()}
        kp = self.kp2d[idx].copy()
        conf = self.conf[idx].copy()
        kp[self.nonfinite[idx]] = np.nan  # keep the flag
        return SignObservations(self.name, kp, conf, self.camera, init, self.one_handed, self.dominant, hands,
                                gt, self.frame_ids[idx], decision_track=self.decision_track)


def _check_track(name: str, track) -> dict:
    """A ``decision_track`` mapping checked and cleaned like the keypoints (non-finite -> conf 0)."""
    if not isinstance(track, dict) or not {"kp2d", "conf"} <= set(track):
        raise ValueError(f"{name}: decision_track must be a dict with 'kp2d' (N, 133, 2) and 'conf' (N, 133) "
                         f"(and optionally 'frame_ids' (N,)), got {type(track).__name__}"
                         + (f" with keys {sorted(track)}" if isinstance(track, dict) else ""))
    kp = np.asarray(track["kp2d"], np.float64)
    conf = np.asarray(track["conf"], np.float64)
    if kp.ndim != 3 or kp.shape[1:] != (133, 2) or kp.shape[0] < 1:
        raise ValueError(f"{name}: decision_track['kp2d'] must be (N, 133, 2) COCO-WholeBody pixels with N >= 1, "
                         f"got {kp.shape}")
    if conf.shape != kp.shape[:2]:
        raise ValueError(f"{name}: decision_track['conf'] must be {kp.shape[:2]}, got {conf.shape}")
    ids = np.arange(len(kp)) if track.get("frame_ids") is None else np.asarray(track["frame_ids"])
    if ids.shape != (len(kp),):
        raise ValueError(f"{name}: decision_track['frame_ids'] must be ({len(kp)},), got {ids.shape}")
    bad = ~np.isfinite(kp).all(-1) | ~np.isfinite(conf)
    kp, conf, _ = unswap_hands(np.where(bad[..., None], 0.0, kp), np.where(bad, 0.0, np.clip(conf, 0.0, 1.0)))
    return {"kp2d": kp.astype(np.float32), "conf": conf.astype(np.float32), "frame_ids": ids}


def from_eval_set(eval_set, i: int, hands_from: str = "hamer") -> SignObservations:
    """Sign ``i`` of a :class:`~dexavatar.synthetic.eval_set.EvalSet` as fitting input.

    The camera's intrinsics and rotation are the set's; its translation is the median of the
    SMPLer-X-like per-frame camera translations (``init_cam_t``), and each frame's deviation from
    it becomes the initial body translation (module doc). ``hands_from``: "hamer" attaches the
    HaMeR-like hand poses as ``hands``; "none" leaves them out.
    """
    a, s = eval_set.sign(i), eval_set.signs[i]
    cam = eval_set.camera(i)
    t_frames = np.asarray(a["init_cam_t"], np.float64)
    t_ref = np.median(t_frames, axis=0)
    R = np.asarray(cam.R, np.float64)
    transl = (t_frames - t_ref) @ R  # rows: R^T (t_f - t_ref)
    camera = PinholeCamera(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, R, t_ref)
    T = len(a["kp2d"])
    init = {"betas": a["init_betas"], "global_orient": np.zeros((T, 3)), "transl": transl,
            "body_pose": a["init_body_pose"], "left_hand_pose": a["init_left_hand_pose"],
            "right_hand_pose": a["init_right_hand_pose"]}
    hands = None
    if hands_from == "hamer":
        hands = {side: a[f"hamer_{side}_hand_pose"] for side in ("left", "right")}
    elif hands_from != "none":
        raise ValueError(f"hands_from must be 'hamer' or 'none', got {hands_from!r}")
    gt = {k: a[k] for k in ("betas", "global_orient", "transl", "body_pose", "left_hand_pose", "right_hand_pose")}
    track = None
    if "track_kp2d" in a:
        track = {"kp2d": a["track_kp2d"], "conf": a["track_conf"], "frame_ids": np.arange(len(a["track_kp2d"]))}
    return SignObservations(s["name"], a["kp2d"], a["kp_conf"], camera, init, one_handed=bool(s["one_handed"]),
                            dominant=s["dominant"], hands=hands, gt=gt, frame_ids=a.get("frame_ids"),
                            decision_track=track)


def eval_set_observations(eval_set, hands_from: str = "hamer") -> list[SignObservations]:
    """Every sign of an evaluation set (:func:`from_eval_set`)."""
    return [from_eval_set(eval_set, i, hands_from) for i in range(len(eval_set))]


# ------------------------------------------------------------------------------------------
# Real-input folders: an SGNify-layout root whose sign folders hold keypoints/, smplerx/ and an
# optional hamer/ (the layout dexavatar.synthetic.eval_export writes).
#
#   <root>/signs.txt, <root>/segment.json      as dexavatar.io.sgnify reads them
#   <root>/labels.json                         optional {sign: {dominant, ...}} (evaluation only)
#   <root>/<sign>/keypoints/                   one MMPose predictions JSON (list of {frame_id,
#                                              instances}), or Sapiens per-image JSONs
#                                              ({instance_info: [...]}), or OpenPose
#                                              *_keypoints.json files (67 points, mapped to 133)
#   <root>/<sign>/smplerx/                     SMPLer-X smplx/*.npz + meta/*.json (the camera)
#   <root>/<sign>/hamer/                       optional HaMeR-style *.npz (dexavatar.io.regressors)
#
# Frames: the sign's central frames from segment.json when loading a root (each source's other
# frames are ignored), else the keypoints' frames (then every source must have as many frames).
# A frame with no keypoints has confidence 0 (flag "no_keypoints"); frames without a SMPLer-X
# result take the nearest frame's parameters, hands without a HaMeR result take the SMPLer-X
# hand pose; both are reported with a MissingInputWarning naming the sign and the frames.
# ------------------------------------------------------------------------------------------
class ObservationFormatError(ValueError):
    """A sign folder that cannot be turned into fitting input; the message names the sign."""


class MissingInputWarning(UserWarning):
    """Some frames of a sign lack a regressor result and were filled (the message says which)."""


def _has_nonfinite(obj) -> bool:
    if isinstance(obj, float):
        return not np.isfinite(obj)
    if isinstance(obj, dict):
        return any(_has_nonfinite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return any(_has_nonfinite(v) for v in obj)
    return False


def _mark_nonfinite(xy, conf, frames_bad):
    """Points the detection loaders zeroed (conf 0 at (0, 0)) in frames whose file held NaN /
    inf values become NaN again, so SignObservations flags those frames ("nonfinite_input")."""
    xy = np.array(xy, np.float32, copy=True)
    for t in np.flatnonzero(frames_bad):
        zeroed = (conf[t] == 0) & (xy[t] == 0).all(-1)
        xy[t, zeroed] = np.nan
    return xy


def load_keypoints_folder(folder):
    """``<sign>/keypoints/`` -> ``(xy (T, 133, 2), conf (T, 133), frame_ids, kind)``; kind is
    "mmpose", "sapiens" or "openpose", detected from the files. Points that were NaN / inf in
    the files have confidence 0 and xy NaN (SignObservations then flags the frame)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DetectionFormatError(f"{folder}: no keypoints folder")
    if any(folder.glob("*_keypoints.json")):
        kp = load_openpose_folder(folder)
        xy, conf = openpose_to_coco_wholebody(kp)
        files, _ = order_by_frame_number([f for f in folder.glob("*_keypoints.json") if f.is_file()], folder,
                                         strip="_keypoints.json", what="OpenPose files")  # the loader's row order
        bad = np.array([_has_nonfinite(read_json(f, DetectionFormatError, "file").get("people")) for f in files])
        return _mark_nonfinite(xy, conf, bad), conf, kp.frame_ids, "openpose"
    files = sorted(f for f in folder.glob("*.json") if f.is_file())
    if not files:
        raise DetectionFormatError(f"{folder}: no keypoint files (*.json: MMPose, Sapiens or OpenPose)")
    if len(files) == 1:
        data = read_json(files[0], DetectionFormatError, "file")
        entries = data.get("instance_info") if isinstance(data, dict) else data
        mmpose = isinstance(entries, list) and (not entries or (isinstance(entries[0], dict)
                                                               and "frame_id" in entries[0]))
        if mmpose:
            kp = load_mmpose_wholebody(files[0])
            bad_ids = {e["frame_id"] for e in entries if _has_nonfinite(e.get("instances"))}
            bad = np.array([f in bad_ids for f in kp.frame_ids], bool)
            return _mark_nonfinite(kp.xy, kp.conf, bad), kp.conf, kp.frame_ids, "mmpose"
    kp = load_sapiens_json(folder)
    files, _ = order_by_frame_number(files, folder, what="Sapiens files")  # the loader's row order
    bad = np.array([_has_nonfinite(read_json(f, DetectionFormatError, "file").get("instance_info")) for f in files], bool)
    return _mark_nonfinite(kp.xy, kp.conf, bad), kp.conf, kp.frame_ids, "sapiens"


def _select(values, have_ids, want_ids, fill):
    """Rows of ``values`` (one per ``have_ids``) at ``want_ids``; absent ids get ``fill``."""
    pos = {f: k for k, f in enumerate(have_ids)}
    out = np.full((len(want_ids), *values.shape[1:]), fill, values.dtype)
    for t, f in enumerate(want_ids):
        if f in pos:
            out[t] = values[pos[f]]
    return out


def _read_labels(root: Path) -> dict:
    import json

    p = root / "labels.json"
    if not p.is_file():
        return {}
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ObservationFormatError(f"{p}: not valid JSON ({e})") from None
    if not isinstance(data, dict):
        raise ObservationFormatError(f"{p}: expected {{sign: {{dominant, ...}}}}")
    return data


def load_sign_folder(sign_dir, name: str | None = None, one_handed: bool | None = None, frames=None,
                     dominant: str | None = None, image_size=None) -> SignObservations:
    """One sign folder (keypoints/, smplerx/, optional hamer/) -> :class:`SignObservations`.

    ``name``: default the folder name. ``one_handed``: default from ``../signs.txt`` when
    present. ``frames``: the frame numbers to load (default: the keypoints' frames; then a
    source with another number of frames is an error). The camera comes from the SMPLer-X
    files (median focal length and principal point; per-frame translations folded into the body
    translation as the module doc says). ``dominant`` is evaluation-only (``labels.json``).
    Every frame of ``keypoints/`` (not only ``frames``) becomes the ``decision_track``: the Hand
    Decision Maker decides on the sign's whole detected sequence.
    """
    import warnings


    sign_dir = Path(sign_dir)
    name = name or sign_dir.name
    if not sign_dir.is_dir():
        raise ObservationFormatError(f"sign {name!r}: {sign_dir} is not a folder")
    if not (sign_dir / "smplerx").is_dir():
        raise ObservationFormatError(f"sign {name!r}: no smplerx/ folder in {sign_dir} (the camera and the "
                                     f"initial parameters come from SMPLer-X)")
    xy, conf, kp_ids, _ = load_keypoints_folder(sign_dir / "keypoints")
    track = {"kp2d": xy, "conf": conf, "frame_ids": np.asarray(kp_ids)}  # the whole sequence on disk
    if frames is None and len(kp_ids) and max(kp_ids) - min(kp_ids) + 1 > len(kp_ids):
        # frames absent from a sparse keypoint file (MMPose lists only the frames it has): when the
        # regressors' outputs cover the whole range, load the range, the absent frames at
        # confidence 0 (flagged, not dropped)
        n_smpl = load_smplerx_folder(sign_dir / "smplerx", image_size=image_size).num_frames
        if n_smpl == max(kp_ids) - min(kp_ids) + 1:
            frames = list(range(min(kp_ids), max(kp_ids) + 1))
    if frames is None:
        want = list(kp_ids)
        smpl = load_smplerx_folder(sign_dir / "smplerx", image_size=image_size)
        counts = {"keypoints": len(want), "smplerx": smpl.num_frames}
        hamer = None
        if (sign_dir / "hamer").is_dir():
            hamer = load_hamer_folder(sign_dir / "hamer")
            counts["hamer"] = hamer.num_frames
        if len(set(counts.values())) != 1:
            raise ObservationFormatError(f"sign {name!r}: the sources disagree on the number of frames: "
                                         + ", ".join(f"{k} {v}" for k, v in counts.items()))
        if smpl.frame_ids != want:  # same count, other numbering (e.g. 1-based): by position
            smpl.frame_ids = want
        if hamer is not None and hamer.frame_ids != want:
            hamer.frame_ids = want
    else:
        want = [int(f) for f in frames]
        xy = _select(xy, kp_ids, want, 0.0)
        conf = _select(conf, kp_ids, want, 0.0)
        smpl = load_smplerx_folder(sign_dir / "smplerx", frame_ids=want, image_size=image_size)
        hamer = load_hamer_folder(sign_dir / "hamer", frame_ids=want) if (sign_dir / "hamer").is_dir() else None
    if not smpl.valid.any():
        raise ObservationFormatError(f"sign {name!r}: no SMPLer-X result for any of its {len(want)} frames")
    if smpl.missing:
        warnings.warn(f"sign {name!r}: no SMPLer-X result for frames {smpl.missing}; using the nearest "
                      f"frame's parameters", MissingInputWarning, stacklevel=2)
    init = smpl.init(fill=True)
    hands = None
    if hamer is not None:
        hands = {}
        for side in ("left", "right"):
            ok = hamer.valid[side]
            hands[side] = np.where(ok[:, None, None], np.nan_to_num(hamer.hand_pose[side]),
                                   init[f"{side}_hand_pose"])
            if not ok.all():
                warnings.warn(f"sign {name!r}: no HaMeR {side} hand in frames {hamer.missing[side]}; using "
                              f"SMPLer-X's {side} hand pose there", MissingInputWarning, stacklevel=2)
    if one_handed is None and (sign_dir.parent / "signs.txt").is_file():
        one_handed = dict(read_signs(sign_dir.parent / "signs.txt")).get(name)
    try:
        return SignObservations(name, xy, conf, smpl.camera, init, one_handed=one_handed, dominant=dominant,
                                hands=hands, frame_ids=np.asarray(want), decision_track=track)
    except ValueError as e:
        raise ObservationFormatError(f"sign {name!r} ({sign_dir}): {e}") from None


def load_observations(root, signs=None) -> list[SignObservations]:
    """Every sign of an SGNify-layout root (``signs.txt`` order; ``signs``: a subset by name)
    -> fitting inputs; central frames from ``segment.json``, one_handed from ``signs.txt``,
    the evaluation-only dominant hand from ``labels.json`` when present; no ground truth."""
    ev = SgnifyEvalSet(root)
    labels = _read_labels(ev.root)
    out = []
    for sign, one in ev.signs:
        if signs is not None and sign not in signs:
            continue
        frames = ev.central_frames(sign) if sign in ev.segments else None
        dom = (labels.get(sign) or {}).get("dominant")
        out.append(load_sign_folder(ev.root / sign, name=sign, one_handed=one,
                                    frames=None if frames is None else list(frames), dominant=dom))
    return out
