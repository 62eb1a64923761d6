"""2D keypoint detections from real detectors, in the kit's two layouts (docs/conventions.md, keypoints).

One in-memory representation, :class:`Keypoints2D`:

=============  ==========  ==================================================================
xy             (T, K, 2)   float32 pixels (x right, y down); 0 where a point is missing
conf           (T, K)      float32 in [0, 1]; 0 = missing (no person, NaN, unlabelled)
layout         str         ``"coco_wholebody"`` (K = 133) or ``"openpose"`` (K = 67)
image_size     (W, H)      or None when the file does not say
source         str         the file / folder it came from
frame_ids      list[int]   one per row (frame number, or annotation id for COCO files)
=============  ==========  ==================================================================

Layouts: ``coco_wholebody`` is the 133-point COCO-WholeBody order (0-16 body, 17-22 feet,
23-90 face, 91-111 left hand, 112-132 right hand), matching
:data:`dexavatar.body_model.joint_maps.COCO_WHOLEBODY`; ``openpose`` is BODY25 (25) + left
hand (21) + right hand (21) = 67 points, matching ``OPENPOSE_BODY25`` / ``OPENPOSE_LHAND`` /
``OPENPOSE_RHAND`` concatenated (the face is not kept).

Conventions shared by all loaders:

- A frame is never dropped: a frame with no person has conf 0 everywhere (xy 0).
- A NaN / inf coordinate or score gives conf 0 and xy 0 for that point.
- Scores are clipped to [0, 1] (MMPose heatmap scores can exceed 1: in the real SOUP
  predictions 1,506 of 5,453 scores are above 1, up to 1.06).
- ``image_size=(W, H)`` can be passed to the loaders whose files do not record it.
- Several people in a frame: the instance with the highest mean keypoint score is kept.
- Every malformed file raises :class:`DetectionFormatError` naming the file and the problem.

Formats:

- :func:`load_mmpose_wholebody`: MMPose ``--save-predictions`` JSON, a list of
  ``{frame_id, instances: [{keypoints (133, 2), keypoint_scores (133,), bbox, ...}]}``.
  One row per listed frame id, in frame order (stored sparsely: frames absent from the list
  have no row, so memory follows the file, not the id range; select frames by ``frame_ids``).
- :func:`load_coco_wholebody`: COCO-WholeBody annotations (``keypoints`` 17 body,
  ``foot_kpts`` 6, ``face_kpts`` 68, ``lefthand_kpts`` 21, ``righthand_kpts`` 21, each as flat
  x, y, v triples) -> one row per annotation; conf = 1 where v > 0 (labelled, visible or not),
  else 0. Human annotations carry no score, so visibility is the only confidence there is.
- :func:`load_sapiens_json`: Sapiens pose demo output. Source (read through the kit's search
  tool): facebookresearch/sapiens ``lite/demo/vis_pose.py``, ``img_save_and_viz`` writes, per
  input image, ``<image stem>.json`` = ``{"instance_info": [{"keypoints": [[x, y], ...],
  "keypoint_scores": [...]}, ...]}`` (one entry per detected box, original-image pixels, no
  image size). Only the 133-point (COCO-WholeBody) models are accepted here.
- :func:`load_openpose_folder`: OpenPose ``--write_json`` output, one ``*_keypoints.json`` per
  frame (sorted by file name) with ``people: [{pose_keypoints_2d (75), hand_left_keypoints_2d
  (63), hand_right_keypoints_2d (63), face_keypoints_2d}]`` as x, y, c triples. The frame id
  is the last integer in the file name before ``_keypoints``.

Folders of per-frame files (OpenPose, Sapiens; and the image folders of
:mod:`dexavatar.video.io`) are ordered by the frame number parsed from each name
(:func:`order_by_frame_number`: ``frame_2`` before ``frame_10``), never by the name's text; a
name without a number, or two files with one number, is an error naming them.

:func:`check_keypoint_range` rejects keypoints far outside the image (a generous band of four
image size on every side), naming the frame, or drops them to confidence 0 on request.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dexavatar.io.jsonio import read_json

__all__ = [
    "Keypoints2D",
    "DetectionFormatError",
    "LAYOUTS",
    "NUM_COCO_WHOLEBODY",
    "NUM_OPENPOSE",
    "COCO_WHOLEBODY_PARTS",
    "load_mmpose_wholebody",
    "load_coco_wholebody",
    "load_sapiens_json",
    "load_openpose_folder",
    "load_openpose_file",
    "is_openpose_json",
    "frame_number",
    "order_by_frame_number",
    "check_keypoint_range",
    "OFFIMAGE_BAND",
    "openpose_to_coco_wholebody",
]

NUM_COCO_WHOLEBODY = 133
NUM_OPENPOSE = 25 + 21 + 21
LAYOUTS = {"coco_wholebody": NUM_COCO_WHOLEBODY, "openpose": NUM_OPENPOSE}
# COCO-WholeBody annotation keys in layout order, with their point counts (checked against the
# ViTPose / COCO-WholeBody sample annotations).
COCO_WHOLEBODY_PARTS = [
    ("keypoints", 17),
    ("foot_kpts", 6),
    ("face_kpts", 68),
    ("lefthand_kpts", 21),
    ("righthand_kpts", 21),
]


class DetectionFormatError(ValueError):
    """A detection file that cannot be read; the message names the file and the problem."""


@dataclass
class Keypoints2D:
    """2D keypoints per frame; see the module docstring for the fields."""

    xy: np.ndarray
    conf: np.ndarray
    layout: str
    image_size: tuple[int, int] | None = None
    source: str = ""
    frame_ids: list[int] = field(default_factory=list)

    def __post_init__(self):
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {sorted(LAYOUTS)}, got {self.layout!r}")
        xy = np.asarray(self.xy, dtype=np.float32)
        conf = np.asarray(self.conf, dtype=np.float32)
        k = LAYOUTS[self.layout]
        if xy.ndim != 3 or xy.shape[1:] != (k, 2):
            raise ValueError(f"xy must be (T, {k}, 2) for layout {self.layout!r}, got {xy.shape}")
        if conf.shape != xy.shape[:2]:
            raise ValueError(f"conf must be {xy.shape[:2]}, got {conf.shape}")
        bad = ~np.isfinite(xy).all(-1) | ~np.isfinite(conf)
        conf = np.where(bad, 0.0, np.clip(conf, 0.0, 1.0)).astype(np.float32)
        xy = np.where(bad[..., None], 0.0, xy).astype(np.float32)
        self.xy, self.conf = xy, conf
        if not self.frame_ids:
            self.frame_ids = list(range(len(xy)))
        if len(self.frame_ids) != len(xy):
            raise ValueError(f"{len(self.frame_ids)} frame_ids for {len(xy)} frames")
        self.frame_ids = [int(f) for f in self.frame_ids]
        if self.image_size is not None:
            self.image_size = (int(self.image_size[0]), int(self.image_size[1]))

    @property
    def num_frames(self) -> int:
        return int(self.xy.shape[0])

    @property
    def num_keypoints(self) -> int:
        return int(self.xy.shape[1])

    def __len__(self) -> int:
        return self.num_frames

    def with_conf(self) -> np.ndarray:
        """(T, K, 3): x, y, confidence (the layout fitting code usually wants)."""
        return np.concatenate([self.xy, self.conf[..., None]], axis=-1)


# ----------------------------------------------------------------------------------- helpers
def _fail(path, problem) -> DetectionFormatError:
    return DetectionFormatError(f"{path}: {problem}")


def _as_float(values, shape, path, what):
    """Array of floats with ``shape``; None values become NaN."""
    try:
        arr = np.asarray(values, dtype=np.float64)  # fast path; None -> NaN
    except (TypeError, ValueError):
        try:  # ragged nesting: flatten by hand
            arr = np.array([np.nan if v is None else v for v in _flatten(values)], dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise _fail(path, f"{what} is not numeric ({e})") from None
    if arr.size != math.prod(shape):
        raise _fail(path, f"{what} has {arr.size} values, expected shape {shape} ({math.prod(shape)} values)")
    return arr.reshape(shape)


def _flatten(values):
    if isinstance(values, (list, tuple)):
        for v in values:
            yield from _flatten(v)
    else:
        yield values


def _best_instance(instances, path, where, k):
    """(xy (k, 2), score (k,)) of the instance with the highest mean score (NaN-safe), or None."""
    if instances is None:
        return None
    if not isinstance(instances, list):
        raise _fail(path, f"{where}: instances must be a list, got {type(instances).__name__}")
    best, best_mean = None, -np.inf
    for i, inst in enumerate(instances):
        if not isinstance(inst, dict) or "keypoints" not in inst or "keypoint_scores" not in inst:
            raise _fail(path, f"{where}, instance {i}: needs 'keypoints' and 'keypoint_scores'")
        xy = _as_float(inst["keypoints"], (k, 2), path, f"{where}, instance {i} keypoints")
        sc = _as_float(inst["keypoint_scores"], (k,), path, f"{where}, instance {i} keypoint_scores")
        finite = np.where(np.isfinite(sc), sc, 0.0)
        mean = float(finite.mean()) if k else 0.0
        if best is None or mean > best_mean:
            best, best_mean = (xy, sc), mean
    return best


# ----------------------------------------------------------------------------------- loaders
def load_mmpose_wholebody(path, image_size=None) -> Keypoints2D:
    """MMPose COCO-WholeBody predictions JSON -> :class:`Keypoints2D` (``coco_wholebody``).

    The file is a list of ``{frame_id, instances: [...]}`` (MMPose inferencer /
    ``demo/topdown_demo_with_mmdet.py --save-predictions``). One row per listed frame id, sorted
    by frame id (sparse: an id gap costs nothing); a listed frame with no instance gets conf 0.
    With several instances the one with the highest mean ``keypoint_scores`` is kept. A dict
    with ``instance_info`` (the MMPose demo's ``{meta_info, instance_info}`` wrapper) is also
    accepted.
    """
    path = Path(path)
    data = read_json(path, DetectionFormatError, "file")
    if isinstance(data, dict) and "instance_info" in data:
        data = data["instance_info"]
    if not isinstance(data, list):
        raise _fail(path, f"expected a list of {{frame_id, instances}}, got {type(data).__name__}")
    k = NUM_COCO_WHOLEBODY
    frames = {}
    for n, entry in enumerate(data):
        if not isinstance(entry, dict) or "frame_id" not in entry or "instances" not in entry:
            raise _fail(path, f"entry {n}: needs 'frame_id' and 'instances'")
        fid = entry["frame_id"]
        if isinstance(fid, bool) or not isinstance(fid, (int, float)) or int(fid) != fid:
            raise _fail(path, f"entry {n}: frame_id {fid!r} is not an integer")
        fid = int(fid)
        if fid in frames:
            raise _fail(path, f"frame_id {fid} appears twice")
        frames[fid] = _best_instance(entry["instances"], path, f"frame_id {fid}", k)
    ids = sorted(frames)  # listed frames only: memory follows the file, not the id range
    xy = np.zeros((len(ids), k, 2))
    conf = np.zeros((len(ids), k))
    for t, fid in enumerate(ids):
        got = frames[fid]
        if got is not None:
            xy[t], conf[t] = got
    return Keypoints2D(xy, conf, "coco_wholebody", image_size, str(path), ids)


def load_coco_wholebody(path, image_id=None) -> Keypoints2D:
    """COCO-WholeBody annotations JSON -> one row per person annotation (``coco_wholebody``).

    ``image_id``: keep only that image's annotations (error if it has none or is unknown).
    Confidence is 1 where the visibility flag v > 0 (labelled: 1 occluded, 2 visible), else 0.
    ``frame_ids`` are the annotation ids; ``image_size`` is set when all rows come from one image
    listed in ``images``.
    """
    path = Path(path)
    data = read_json(path, DetectionFormatError, "file")
    if not isinstance(data, dict) or not isinstance(data.get("annotations"), list):
        raise _fail(path, "expected a COCO dict with an 'annotations' list")
    images = {}
    for im in data.get("images", []) or []:
        if isinstance(im, dict) and "id" in im:
            images[im["id"]] = im
    anns = data["annotations"]
    if image_id is not None:
        if images and image_id not in images:
            raise _fail(path, f"image_id {image_id} is not in 'images'")
        anns = [a for a in anns if isinstance(a, dict) and a.get("image_id") == image_id]
        if not anns:
            raise _fail(path, f"image_id {image_id} has no annotations")
    k = NUM_COCO_WHOLEBODY
    xy = np.zeros((len(anns), k, 2))
    conf = np.zeros((len(anns), k))
    ids, img_ids = [], set()
    for t, ann in enumerate(anns):
        if not isinstance(ann, dict):
            raise _fail(path, f"annotation {t} is not an object")
        aid = ann.get("id", t)
        start = 0
        for key, n in COCO_WHOLEBODY_PARTS:
            if key not in ann:
                raise _fail(path, f"annotation {aid}: missing '{key}' (not a COCO-WholeBody file?)")
            trip = _as_float(ann[key], (n, 3), path, f"annotation {aid} '{key}'")
            xy[t, start : start + n] = trip[:, :2]
            conf[t, start : start + n] = np.where(np.isfinite(trip[:, 2]) & (trip[:, 2] > 0), 1.0, 0.0)
            start += n
        ids.append(int(aid))
        img_ids.add(ann.get("image_id"))
    size = None
    if len(img_ids) == 1:
        im = images.get(next(iter(img_ids)))
        if im is not None and "width" in im and "height" in im:
            size = (im["width"], im["height"])
    return Keypoints2D(xy, conf, "coco_wholebody", size, str(path), ids)


def frame_number(name: str) -> int | None:
    """The frame number of a file name: the last integer in it (``clip_000012`` -> 12), or None."""
    nums = re.findall(r"\d+", name)
    return int(nums[-1]) if nums else None


def order_by_frame_number(files, folder, strip: str = "", what: str = "frame files") -> tuple[list, list[int]]:
    """``files`` sorted by their parsed frame number (:func:`frame_number` of the name less the
    suffix ``strip``, or of the stem) -> ``(files, frame numbers)``. Raises
    :class:`DetectionFormatError` naming the folder and the files when a name has no number or
    two files have the same number."""
    numbered, nameless = [], []
    for f in files:
        stem = f.name[: -len(strip)] if strip and f.name.endswith(strip) else Path(f.name).stem
        n = frame_number(stem)
        (nameless.append(f.name) if n is None else numbered.append((n, f.name, f)))
    if nameless:
        raise _fail(
            folder,
            f"{what} without a frame number in the name: {', '.join(sorted(nameless)[:5])}"
            f"{' ...' if len(nameless) > 5 else ''}; name them by frame (e.g. frame_000001) so "
            "the order is known",
        )
    numbered.sort()
    dup = [(a[1], b[1]) for a, b in zip(numbered, numbered[1:]) if a[0] == b[0]]
    if dup:
        raise _fail(folder, f"{what} {dup[0][0]} and {dup[0][1]} have the same frame number; keep one file per frame")
    return [f for _n, _name, f in numbered], [n for n, _name, _f in numbered]


#: keypoints farther than this many image sizes outside the image are an input error (generous:
#: detectors place occluded or cropped-off joints, e.g. the feet below a cropped frame, well outside)
OFFIMAGE_BAND = 4.0


def check_keypoint_range(
    xy, conf, image_size, frame_ids=None, source: str = "keypoints", drop: bool = False, band: float = OFFIMAGE_BAND
):
    """Check that confident keypoints ``xy (T, K, 2)`` (``conf (T, K)`` > 0) lie within the image
    ``image_size = (W, H)`` widened by ``band`` image sizes on every side (a point may be a little
    outside the frame; one at 10^6 px is a broken file or the wrong units).

    Returns ``(conf, dropped)``: with ``drop=False`` (default) ``conf`` unchanged and no rows, or
    a :class:`DetectionFormatError` naming the source, the frame(s), one offending point and what
    to do; with ``drop=True`` a copy of ``conf`` with those points at 0 and the list of row
    indices that had any (to flag). ``frame_ids`` name the rows in the message.
    """
    xy = np.asarray(xy, np.float64)
    conf = np.asarray(conf)
    W, H = float(image_size[0]), float(image_size[1])
    x, y = xy[..., 0], xy[..., 1]
    with np.errstate(invalid="ignore"):
        out = (conf > 0) & ((x < -band * W) | (x > (1 + band) * W) | (y < -band * H) | (y > (1 + band) * H))
    rows = [int(t) for t in np.flatnonzero(out.any(axis=1))]
    if not rows:
        return conf, []
    if drop:
        return np.where(out, 0, conf).astype(conf.dtype), rows
    ids = list(frame_ids) if frame_ids is not None else list(range(len(xy)))
    t = rows[0]
    k = int(np.flatnonzero(out[t])[0])
    shown = ", ".join(str(int(ids[r])) for r in rows[:5]) + (" ..." if len(rows) > 5 else "")
    raise DetectionFormatError(
        f"{source}: keypoints far outside the {int(W)}x{int(H)} image in {len(rows)} frame(s) (frame {shown}; "
        f"e.g. frame {int(ids[t])} point {k} at ({xy[t, k, 0]:.4g}, {xy[t, k, 1]:.4g}) px); check that the file "
        "holds pixel coordinates of this image size, or drop such points (drop=True, "
        "--offimage-keypoints drop)"
    )


def load_sapiens_json(path_or_folder, image_size=None) -> Keypoints2D:
    """Sapiens 133-keypoint output: one JSON file, or a folder of per-image ``*.json``.

    The frame id is the last integer in the file stem; rows are in frame-number order
    (:func:`order_by_frame_number`; a name without a number is an error in a folder, a single
    file without one gets id 0). Highest-mean-score instance per image; an empty
    ``instance_info`` gives conf 0. No gap filling.
    """
    p = Path(path_or_folder)
    if p.is_dir():
        files = [f for f in p.glob("*.json") if f.is_file()]
        if not files:
            raise _fail(p, "no *.json files in folder")
        files, ids = order_by_frame_number(files, p, what="Sapiens files")
    elif p.is_file():
        files, ids = [p], [frame_number(p.stem) or 0]
    else:
        raise _fail(p, "no such file or folder")
    k = NUM_COCO_WHOLEBODY
    xy = np.zeros((len(files), k, 2))
    conf = np.zeros((len(files), k))
    for t, f in enumerate(files):
        data = read_json(f, DetectionFormatError, "file")
        if not isinstance(data, dict) or "instance_info" not in data:
            raise _fail(f, "expected a dict with 'instance_info' (Sapiens pose output)")
        got = _best_instance(data["instance_info"], f, "instance_info", k)
        if got is not None:
            xy[t], conf[t] = got
    return Keypoints2D(xy, conf, "coco_wholebody", image_size, str(p), ids)


_OPENPOSE_PARTS = [("pose_keypoints_2d", 25), ("hand_left_keypoints_2d", 21), ("hand_right_keypoints_2d", 21)]


def load_openpose_folder(folder, image_size=None) -> Keypoints2D:
    """OpenPose ``*_keypoints.json`` folder -> :class:`Keypoints2D` (``openpose``, 67 points).

    Frames in frame-number order (:func:`order_by_frame_number`); with several people the one with the highest mean confidence
    over the 67 points is kept; no person (or a missing hand array) -> conf 0 for those points.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise _fail(folder, "not a folder")
    files = [f for f in folder.glob("*_keypoints.json") if f.is_file()]
    if not files:
        raise _fail(folder, "no *_keypoints.json files in folder")
    files, ids = order_by_frame_number(files, folder, strip="_keypoints.json", what="OpenPose files")
    k = NUM_OPENPOSE
    xy = np.zeros((len(files), k, 2))
    conf = np.zeros((len(files), k))
    for t, f in enumerate(files):
        data = read_json(f, DetectionFormatError, "file")
        if not isinstance(data, dict) or not isinstance(data.get("people"), list):
            raise _fail(f, "expected a dict with a 'people' list (OpenPose --write_json)")
        best, best_mean = None, -np.inf
        for i, person in enumerate(data["people"]):
            trip = _openpose_person(person, f, i)
            c = np.where(np.isfinite(trip[:, 2]), trip[:, 2], 0.0)
            if best is None or c.mean() > best_mean:
                best, best_mean = trip, c.mean()
        if best is not None:
            xy[t], conf[t] = best[:, :2], best[:, 2]
    return Keypoints2D(xy, conf, "openpose", image_size, str(folder), ids)


def _openpose_person(person, f: Path, i: int) -> np.ndarray:
    """Person ``i`` of OpenPose file ``f``: its BODY25 + hands ``(NUM_OPENPOSE, 3)`` (x, y, conf)."""
    if not isinstance(person, dict) or "pose_keypoints_2d" not in person:
        raise _fail(f, f"person {i}: missing 'pose_keypoints_2d'")
    trip = np.zeros((NUM_OPENPOSE, 3))
    start = 0
    for key, n in _OPENPOSE_PARTS:
        vals = person.get(key) or []
        if len(vals):  # OpenPose writes [] for parts it did not run
            trip[start : start + n] = _as_float(vals, (n, 3), f, f"person {i} '{key}'")
        start += n
    return trip


def is_openpose_json(path) -> bool:
    """True when ``path`` is a JSON file of OpenPose's ``--write_json`` (a dict with a ``people`` list)."""
    p = Path(path)
    if not p.is_file() or p.suffix.lower() != ".json":
        return False
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(data, dict) and isinstance(data.get("people"), list)


# OpenPose BODY25 index of each COCO-WholeBody body / foot point (0-22)
_BODY25_TO_COCO = [0, 16, 15, 18, 17, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11, 19, 20, 21, 22, 23, 24]


def openpose_to_coco_wholebody(kp):
    """:class:`Keypoints2D` in the ``openpose`` layout (67 points) ->
    ``(xy (T, 133, 2), conf (T, 133))`` COCO-WholeBody; the 68 face points get confidence 0."""
    T = kp.num_frames
    xy = np.zeros((T, 133, 2), np.float32)
    conf = np.zeros((T, 133), np.float32)
    xy[:, :23], conf[:, :23] = kp.xy[:, _BODY25_TO_COCO], kp.conf[:, _BODY25_TO_COCO]
    xy[:, 91:133], conf[:, 91:133] = kp.xy[:, 25:67], kp.conf[:, 25:67]  # same hand order
    return xy, conf


def load_openpose_file(path, image_size=None) -> Keypoints2D:
    """One OpenPose ``*_keypoints.json`` (one image / frame) -> :class:`Keypoints2D` in
    ``coco_wholebody`` (133 points, one frame).

    BODY25 body and feet and both 21-point hands as :func:`load_openpose_folder` +
    :func:`openpose_to_coco_wholebody`; the face
    (``face_keypoints_2d``, 70 points: the 68 dlib points then two pupils) goes to COCO-WholeBody's
    68 face points 23-90 (the same 68-point order), the pupils dropped. With several people, the
    one with the highest mean confidence over body and hands; none: confidence 0 everywhere.
    """

    f = Path(path)
    data = read_json(f, DetectionFormatError, "file")
    if not isinstance(data, dict) or not isinstance(data.get("people"), list):
        raise _fail(f, "expected a dict with a 'people' list (OpenPose --write_json)")
    best, best_face, best_mean = np.zeros((NUM_OPENPOSE, 3)), np.zeros((68, 3)), -np.inf
    for i, person in enumerate(data["people"]):
        trip = _openpose_person(person, f, i)
        face = np.zeros((68, 3))
        vals = person.get("face_keypoints_2d") or []
        if len(vals):
            n = len(list(_flatten(vals))) // 3
            if n not in (68, 70):
                raise _fail(f, f"person {i} 'face_keypoints_2d': expected 68 or 70 points, got {n}")
            face = _as_float(vals, (n, 3), f, f"person {i} 'face_keypoints_2d'")[:68]
        c = np.where(np.isfinite(trip[:, 2]), trip[:, 2], 0.0)
        if c.mean() > best_mean:
            best, best_face, best_mean = trip, face, c.mean()
    op = Keypoints2D(
        best[None, :, :2],
        np.where(np.isfinite(best[None, :, 2]), best[None, :, 2], 0.0),
        "openpose",
        image_size,
        str(f),
        [frame_number(f.name.replace("_keypoints.json", "")) or 0],
    )
    xy, conf = openpose_to_coco_wholebody(op)
    xy[0, 23:91] = best_face[:, :2]
    conf[0, 23:91] = np.where(np.isfinite(best_face[:, 2]), best_face[:, 2], 0.0)
    conf[~np.isfinite(xy).all(-1)] = 0.0
    xy[conf <= 0] = 0.0
    return Keypoints2D(
        xy.astype(np.float32), conf.astype(np.float32), "coco_wholebody", image_size, str(f), op.frame_ids
    )
