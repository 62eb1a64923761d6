"""Regressor outputs on disk: HaMeR-style hand results and SMPLer-X-style SMPL-X parameters.

Loaders return per-sign arrays ``(T, ...)``; a frame with no result (no file, no hand of that
side, NaN values) is never dropped: its rows are NaN, ``valid`` is False and it is listed in
``missing``. Every malformed file raises :class:`RegressorFormatError` (a ValueError) naming
the file and the problem. The writers are what :mod:`dexavatar.synthetic.eval_export` uses.

The kit's HaMeR-style file
--------------------------
One ``<frame:06d>.npz`` per frame in the sign's ``hamer/`` folder (the frame number is the
last integer in the file stem), holding one row per detected hand, H >= 0 rows, with the
names of the HaMeR demo's per-hand outputs (``out['pred_mano_params']`` etc., read through the
kit's search tool: geopavlakos/hamer ``demo.py``; HaMeR itself writes only meshes and renders,
so the file is the kit's choice):

===================================  =========  ==============================================
``is_right``                         (H,)       1 = right hand, 0 = left (the demo's ``right``)
``pred_mano_params.global_orient``   (H,1,3,3)  MANO root rotation, camera frame (OpenCV)
``pred_mano_params.hand_pose``       (H,15,3,3) MANO joint rotations (SMPL-X hand joint order)
``pred_mano_params.betas``           (H,10)     MANO shape
``pred_keypoints_3d``                (H,21,3)   metres, camera frame, relative to the wrist
``pred_keypoints_2d``                (H,21,2)   full-image pixels (HaMeR's own are crop-normalised;
                                                the kit stores them mapped back to the image)
``pred_cam_t_full``                  (H,3)      the wrist's camera-frame position (metres)
``scaled_focal_length``              ()         focal length (pixels) the camera used
``img_size``                         (2,)       image width, height
===================================  =========  ==============================================

Keypoints follow the OpenPose hand order (root, thumb 1-4, index, middle, ring, pinky).
**Left hands are stored as HaMeR predicts them**: HaMeR runs on a horizontally flipped crop and
predicts a right hand, so for ``is_right = 0`` the MANO parameters and ``pred_keypoints_3d``
are in that flipped (right-hand) convention: mirrored by M = diag(-1, 1, 1) (camera x negated).
The loader converts them back, R -> M R M, i.e. axis-angle (x, y, z) -> (x, -y, -z), which for
``hand_pose`` is the SMPL-X left-hand pose; ``pred_keypoints_2d`` and ``pred_cam_t_full`` are
never flipped. Several hands of one side in a frame: the first row is kept. A missing file or
a hand with a non-finite value -> that hand is missing in that frame.

The kit's SMPLer-X-style files
------------------------------
As SMPLer-X's ``main/inference.py`` writes them (read through the kit's search tool), per frame
and detected person ``<bbox_id>``, under the sign's ``smplerx/`` folder:

- ``smplx/<frame:05d>_<bbox_id>.npz``: ``global_orient`` (1, 3), ``body_pose`` (21, 3),
  ``left_hand_pose`` / ``right_hand_pose`` (15, 3), ``jaw_pose``, ``leye_pose``, ``reye_pose``
  (1, 3), ``betas`` (1, 10), ``expression`` (1, 10), ``transl`` (1, 3) (axis-angle; any shape
  with the right number of values is accepted);
- ``meta/<frame:05d>_<bbox_id>.json``: ``focal`` [fx, fy], ``princpt`` [cx, cy], ``bbox``
  [x, y, w, h], ``bbox_id``, ``img_path``.

SMPLer-X's own parameters are in the camera frame: its ``transl`` is the camera translation
``cam_trans``. The loader then takes camera rotation R = I, the per-frame camera translation
``t_f = transl`` and body translation 0 (the same projection). The kit adds three optional meta
keys, written by the synthetic export: ``cam_R`` (3x3, world-to-camera rotation) and ``cam_t``
(3,) -- when present, the npz parameters are in the world frame and ``x_cam = cam_R x + cam_t``
-- and ``img_size`` [W, H] (SMPLer-X records no image size; without it the loader uses the
``image_size`` argument, else 2 x the principal point, rounded). Several people in a frame: the
largest ``bbox`` is kept (without meta, the lowest bbox id). The sign's camera takes the median
focal length and principal point over the frames (SMPLer-X's vary with the person's box).
"""

from __future__ import annotations

import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dexavatar.body_model.skeleton import SIDES
from dexavatar.camera import PinholeCamera
from dexavatar.io.jsonio import read_json, write_json
from dexavatar.rotations import rotmat_to_rotvec, rotvec_to_rotmat

__all__ = [
    "RegressorFormatError",
    "HamerHands",
    "SmplerxParams",
    "load_hamer_folder",
    "write_hamer_frame",
    "load_smplerx_folder",
    "write_smplerx_frame",
    "mirror_axis_angle",
    "mirror_rotation",
    "fill_missing",
    "SMPLERX_KEYS",
    "HAMER_KEYS",
]

_M = np.diag([-1.0, 1.0, 1.0])
#: SMPLer-X npz keys -> per-frame shape in the loaded arrays
SMPLERX_KEYS = {
    "global_orient": (3,),
    "body_pose": (21, 3),
    "left_hand_pose": (15, 3),
    "right_hand_pose": (15, 3),
    "jaw_pose": (3,),
    "leye_pose": (3,),
    "reye_pose": (3,),
    "betas": (10,),
    "expression": (10,),
    "transl": (3,),
}
_SMPLERX_REQUIRED = ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "betas", "transl")
#: HaMeR-style npz keys -> per-hand shape
HAMER_KEYS = {
    "is_right": (),
    "pred_mano_params.global_orient": (1, 3, 3),
    "pred_mano_params.hand_pose": (15, 3, 3),
    "pred_mano_params.betas": (10,),
    "pred_keypoints_3d": (21, 3),
    "pred_keypoints_2d": (21, 2),
    "pred_cam_t_full": (3,),
}


class RegressorFormatError(ValueError):
    """A regressor output file that cannot be read; the message names the file and the problem."""


def _fail(path, problem) -> RegressorFormatError:
    return RegressorFormatError(f"{path}: {problem}")


# ------------------------------------------------------------------------------- rotations
def mirror_axis_angle(aa):
    """Axis-angle of the mirror image (x = -x plane): (x, y, z) -> (x, -y, -z)."""
    aa = np.array(aa, dtype=np.float64, copy=True)
    aa[..., 1:] *= -1.0
    return aa


def mirror_rotation(R):
    """M R M with M = diag(-1, 1, 1): the same rotation seen in the mirror."""
    return _M @ np.asarray(R, np.float64) @ _M


def fill_missing(values, valid):
    """Copy of ``values`` (T, ...) with invalid rows replaced by the nearest valid row (ties:
    the earlier one). All rows invalid -> ValueError."""
    values = np.array(values, copy=True)
    valid = np.asarray(valid, bool)
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        raise ValueError("no valid frame to fill from")
    for t in np.flatnonzero(~valid):
        values[t] = values[idx[np.argmin(np.abs(idx - t))]]
    return values


def _frame_number(stem: str, path) -> int:
    nums = re.findall(r"\d+", stem)
    if not nums:
        raise _fail(path, "no frame number in the file name")
    return int(nums[-1])


def _load_npz(path) -> dict:
    if Path(path).is_file() and not zipfile.is_zipfile(path):  # np.load would call it a pickle to load "unsafely"
        raise _fail(path, "not a readable .npz (not a zip archive of arrays)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as e:  # BadZipFile, ValueError (pickled objects), OSError
        raise _fail(path, f"not a readable .npz ({type(e).__name__}: {e})") from None


def _take(data, key, shape, path, n=None):
    if key not in data:
        raise _fail(path, f"missing key {key!r} (has {sorted(data)})")
    a = data[key]
    if not np.issubdtype(a.dtype, np.number) and a.dtype != bool:
        raise _fail(path, f"{key!r} is not numeric (dtype {a.dtype})")
    size = int(np.prod(shape)) if shape else 1
    if n is None:
        if a.size != size:
            raise _fail(path, f"{key!r} has {a.size} values, expected {size} (shape {shape})")
        return a.astype(np.float64).reshape(shape)
    if a.size != n * size:
        raise _fail(path, f"{key!r} has shape {a.shape}, expected ({n}, *{shape}) for {n} hands")
    return a.astype(np.float64).reshape((n, *shape))


# ---------------------------------------------------------------------------------- HaMeR
@dataclass
class HamerHands:
    """Per-frame HaMeR-style results, by side (``left`` / ``right``), SMPL-X conventions
    (left hands un-mirrored). NaN where ``valid`` is False."""

    frame_ids: list
    hand_pose: dict  # side -> (T, 15, 3) axis-angle
    global_orient: dict  # side -> (T, 3, 3) camera frame
    betas: dict  # side -> (T, 10)
    kp2d: dict  # side -> (T, 21, 2) pixels
    kp3d: dict  # side -> (T, 21, 3) camera frame, wrist-relative
    cam_t: dict  # side -> (T, 3)
    valid: dict  # side -> (T,) bool
    source: str = ""
    focal: float | None = None
    image_size: tuple | None = None

    @property
    def num_frames(self) -> int:
        return len(self.frame_ids)

    @property
    def missing(self) -> dict:
        """side -> frame ids with no (finite) hand of that side."""
        return {s: [f for f, v in zip(self.frame_ids, self.valid[s]) if not v] for s in SIDES}


def write_hamer_frame(path, hands, focal: float, image_size) -> Path:
    """Write one frame's HaMeR-style file (module doc). ``hands``: list of dicts with ``side``
    ("left" / "right"), ``hand_pose`` (15, 3) axis-angle in SMPL-X convention,
    ``global_orient`` (3, 3) camera frame, ``kp2d`` (21, 2), ``kp3d`` (21, 3) camera frame
    wrist-relative, ``cam_t`` (3,), optional ``betas`` (10,). Left hands are mirrored into
    HaMeR's flipped convention here."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[Any]] = {k: [] for k in HAMER_KEYS}
    for h in hands:
        if h["side"] not in SIDES:
            raise ValueError(f"side must be 'left' or 'right', got {h['side']!r}")
        right = h["side"] == "right"
        pose = np.asarray(h["hand_pose"], np.float64).reshape(15, 3)
        R = np.asarray(h["global_orient"], np.float64).reshape(3, 3)
        kp3d = np.asarray(h["kp3d"], np.float64).reshape(21, 3)
        if not right:
            pose, R = mirror_axis_angle(pose), mirror_rotation(R)
            kp3d = kp3d * np.array([-1.0, 1.0, 1.0])
        rows["is_right"].append(float(right))
        rows["pred_mano_params.global_orient"].append(R[None])
        rows["pred_mano_params.hand_pose"].append(rotvec_to_rotmat(pose))
        rows["pred_mano_params.betas"].append(np.asarray(h.get("betas", np.zeros(10)), np.float64).reshape(10))
        rows["pred_keypoints_3d"].append(kp3d)
        rows["pred_keypoints_2d"].append(np.asarray(h["kp2d"], np.float64).reshape(21, 2))
        rows["pred_cam_t_full"].append(np.asarray(h["cam_t"], np.float64).reshape(3))
    out: dict[str, Any] = {k: np.asarray(v, np.float32).reshape((len(hands), *HAMER_KEYS[k])) for k, v in rows.items()}
    out["scaled_focal_length"] = np.float32(focal)
    out["img_size"] = np.asarray(image_size, np.float32).reshape(2)
    with open(path, "wb") as f:
        np.savez_compressed(f, **out)
    return path


def load_hamer_folder(folder, frame_ids=None) -> HamerHands:
    """A folder of the kit's HaMeR-style files -> :class:`HamerHands` (module doc).

    ``frame_ids``: the frames wanted (e.g. the sign's central frames); files of other frames are
    ignored and wanted frames without a file are missing. Default: every frame from the
    smallest to the largest file number.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise _fail(folder, "not a folder")
    files: dict[int, Path] = {}
    for f in sorted(folder.glob("*.npz")):
        fid = _frame_number(f.stem, f)
        if fid in files:
            raise _fail(f, f"frame {fid} also in {files[fid].name}")
        files[fid] = f
    if frame_ids is None:
        if not files:
            raise _fail(folder, "no *.npz HaMeR-style files in folder")
        frame_ids = list(range(min(files), max(files) + 1))
    frame_ids = [int(f) for f in frame_ids]
    T = len(frame_ids)
    nan = lambda *s: np.full((T, *s), np.nan)  # noqa: E731
    pose = {s: nan(15, 3) for s in SIDES}
    orient = {s: nan(3, 3) for s in SIDES}
    betas = {s: nan(10) for s in SIDES}
    kp2d = {s: nan(21, 2) for s in SIDES}
    kp3d = {s: nan(21, 3) for s in SIDES}
    cam_t = {s: nan(3) for s in SIDES}
    focal, size = [], None
    for t, fid in enumerate(frame_ids):
        f = files.get(fid)
        if f is None:
            continue
        data = _load_npz(f)
        if "is_right" not in data:
            raise _fail(f, f"missing key 'is_right' (has {sorted(data)}); not a HaMeR-style file")
        right = np.asarray(data["is_right"], np.float64).reshape(-1)
        n = len(right)
        rows = {k: _take(data, k, shp, f, n) for k, shp in HAMER_KEYS.items() if k != "is_right"}
        if "scaled_focal_length" in data:
            focal.append(float(np.asarray(data["scaled_focal_length"]).reshape(-1)[0]))
        if "img_size" in data and size is None:
            size = tuple(int(round(v)) for v in np.asarray(data["img_size"]).reshape(-1)[:2])
        for side, want in (("left", 0.0), ("right", 1.0)):
            idx = np.flatnonzero(right == want)
            if len(idx) == 0:
                continue
            j = idx[0]
            vals = {k: v[j] for k, v in rows.items()}
            if not all(np.isfinite(v).all() for v in vals.values()):
                continue
            R = vals["pred_mano_params.global_orient"][0]
            Rp = vals["pred_mano_params.hand_pose"]
            k3 = vals["pred_keypoints_3d"]
            if side == "left":
                R, Rp, k3 = mirror_rotation(R), mirror_rotation(Rp), k3 * np.array([-1.0, 1.0, 1.0])
            pose[side][t] = rotmat_to_rotvec(Rp)
            orient[side][t] = R
            betas[side][t] = vals["pred_mano_params.betas"]
            kp2d[side][t] = vals["pred_keypoints_2d"]
            kp3d[side][t] = k3
            cam_t[side][t] = vals["pred_cam_t_full"]
    valid = {s: np.isfinite(pose[s]).all((1, 2)) for s in SIDES}
    return HamerHands(
        frame_ids,
        pose,
        orient,
        betas,
        kp2d,
        kp3d,
        cam_t,
        valid,
        str(folder),
        float(np.median(focal)) if focal else None,
        size,
    )


# ------------------------------------------------------------------------------- SMPLer-X
@dataclass
class SmplerxParams:
    """Per-frame SMPLer-X-style parameters (``params``: key -> (T, ...), NaN where not
    ``valid``), the per-frame camera translation ``cam_t`` (T, 3) and the sign's ``camera``."""

    frame_ids: list
    params: dict
    cam_t: np.ndarray
    valid: np.ndarray
    camera: PinholeCamera | None  # None when no frame has a result
    source: str = ""
    focal: np.ndarray | None = None  # (T, 2) per frame, NaN where missing
    princpt: np.ndarray | None = None  # (T, 2)

    @property
    def num_frames(self) -> int:
        return len(self.frame_ids)

    @property
    def missing(self) -> list:
        """Frame ids with no (finite) result."""
        return [f for f, v in zip(self.frame_ids, self.valid) if not v]

    def init(self, fill: bool = True) -> dict:
        """The fit's start (:class:`~dexavatar.fitting.observations.SignObservations` ``init``):
        the per-frame camera translation folded into the body translation (``transl_f +=
        Rᵀ (t_f − t_ref)`` with ``t_ref`` = the camera's ``t``, the median), betas the median
        over frames. ``fill``: missing frames take the nearest valid frame's values."""
        if not self.valid.any():
            raise ValueError(f"{self.source}: no frame has a SMPLer-X result")
        p = {k: (fill_missing(v, self.valid) if fill else v) for k, v in self.params.items()}
        cam_t = fill_missing(self.cam_t, self.valid) if fill else self.cam_t
        assert self.camera is not None  # set whenever a frame is valid
        R = np.asarray(self.camera.R, np.float64)
        transl = p["transl"] + (cam_t - np.asarray(self.camera.t)[None]) @ R
        return {
            "betas": np.median(self.params["betas"][self.valid], axis=0),
            "global_orient": p["global_orient"],
            "transl": transl,
            "body_pose": p["body_pose"],
            "left_hand_pose": p["left_hand_pose"],
            "right_hand_pose": p["right_hand_pose"],
        }


def write_smplerx_frame(
    folder,
    frame: int,
    params: dict,
    focal,
    princpt,
    bbox=None,
    bbox_id: int = 0,
    cam_R=None,
    cam_t=None,
    image_size=None,
    img_path: str = "",
) -> tuple[Path, Path]:
    """Write one frame's SMPLer-X-style ``smplx/<frame:05d>_<bbox_id>.npz`` and
    ``meta/<frame:05d>_<bbox_id>.json`` under ``folder`` (module doc). ``params``: the
    :data:`SMPLERX_KEYS` (missing ones written as zeros); ``cam_R`` / ``cam_t`` / ``image_size``:
    the kit's meta extensions (world-frame parameters)."""
    folder = Path(folder)
    stem = f"{int(frame):05d}_{int(bbox_id)}"
    npz = folder / "smplx" / f"{stem}.npz"
    meta = folder / "meta" / f"{stem}.json"
    npz.parent.mkdir(parents=True, exist_ok=True)
    meta.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {}
    for k, shp in SMPLERX_KEYS.items():
        v = np.asarray(params.get(k, np.zeros(shp)), np.float32)
        arrays[k] = v.reshape(1, -1) if len(shp) == 1 else v.reshape(shp)
    with open(npz, "wb") as f:
        np.savez(f, **arrays)
    m = {
        "focal": [float(v) for v in focal],
        "princpt": [float(v) for v in princpt],
        "bbox": [float(v) for v in (bbox if bbox is not None else (0, 0, 0, 0))],
        "bbox_id": int(bbox_id),
        "img_path": img_path,
    }
    if cam_R is not None:
        m["cam_R"] = np.asarray(cam_R, np.float64).reshape(3, 3).tolist()
    if cam_t is not None:
        m["cam_t"] = [float(v) for v in np.asarray(cam_t, np.float64).reshape(3)]
    if image_size is not None:
        m["img_size"] = [int(v) for v in image_size]
    write_json(meta, m, indent=1)
    return npz, meta


def _meta_vector(meta, key, n, path):
    v = meta.get(key)
    try:
        a = np.asarray(v, np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise _fail(path, f"{key!r} is not numeric: {v!r}") from None
    if a.size != n:
        raise _fail(path, f"{key!r} needs {n} numbers, got {v!r}")
    return a


def load_smplerx_folder(folder, frame_ids=None, image_size=None) -> SmplerxParams:
    """A SMPLer-X output folder (``smplx/`` + ``meta/``, or the npz and json files side by side)
    -> :class:`SmplerxParams` (module doc). ``frame_ids`` as in :func:`load_hamer_folder`;
    ``image_size`` (W, H) when the meta files do not record it."""
    folder = Path(folder)
    if not folder.is_dir():
        raise _fail(folder, "not a folder")
    pdir = folder / "smplx" if (folder / "smplx").is_dir() else folder
    mdir = folder / "meta" if (folder / "meta").is_dir() else pdir
    by_frame: dict[int, list] = {}
    for f in sorted(pdir.glob("*.npz")):
        m = re.fullmatch(r"(\d+)(?:_(\d+))?", f.stem)
        if m is None:
            raise _fail(f, "expected a name <frame>_<bbox_id>.npz (SMPLer-X inference output)")
        by_frame.setdefault(int(m.group(1)), []).append((int(m.group(2) or 0), f))
    if frame_ids is None:
        if not by_frame:
            raise _fail(folder, "no SMPLer-X *.npz files (looked in smplx/ and the folder itself)")
        frame_ids = list(range(min(by_frame), max(by_frame) + 1))
    frame_ids = [int(f) for f in frame_ids]
    T = len(frame_ids)
    params = {k: np.full((T, *shp), np.nan) for k, shp in SMPLERX_KEYS.items()}
    cam_t = np.full((T, 3), np.nan)
    focal = np.full((T, 2), np.nan)
    princpt = np.full((T, 2), np.nan)
    cam_R, size = None, None
    for t, fid in enumerate(frame_ids):
        cands = by_frame.get(fid)
        if not cands:
            continue
        best: tuple[Path, Path] | None = None
        best_area, best_meta = -1.0, None
        for _bid, f in sorted(cands):
            mpath = mdir / f"{f.stem}.json"
            meta = read_json(mpath, RegressorFormatError, "file") if mpath.is_file() else None
            if meta is not None and not isinstance(meta, dict):
                raise _fail(mpath, f"expected a JSON object, got {type(meta).__name__}")
            area = 0.0
            if meta is not None and "bbox" in meta:
                b = _meta_vector(meta, "bbox", 4, mpath)
                area = float(b[2] * b[3])
            if best is None or area > best_area:
                best, best_area, best_meta = (f, mpath), area, meta
        assert best is not None  # cands is not empty
        f, mpath = best
        data = _load_npz(f)
        for k in _SMPLERX_REQUIRED:
            if k not in data:
                raise _fail(f, f"missing key {k!r} (has {sorted(data)}); not a SMPLer-X SMPL-X file")
        row = {k: _take(data, k, shp, f) for k, shp in SMPLERX_KEYS.items() if k in data}
        for k in SMPLERX_KEYS:
            row.setdefault(k, np.zeros(SMPLERX_KEYS[k]))
        if best_meta is None:
            raise _fail(mpath, "no meta file: SMPLer-X's meta/<frame>_<bbox_id>.json gives the camera (focal, princpt)")
        for key in ("focal", "princpt"):
            if key not in best_meta:
                raise _fail(mpath, f"missing key {key!r}")
        fo, pp = _meta_vector(best_meta, "focal", 2, mpath), _meta_vector(best_meta, "princpt", 2, mpath)
        if "cam_t" in best_meta:
            ct = _meta_vector(best_meta, "cam_t", 3, mpath)
            if "cam_R" in best_meta:
                R = _meta_vector(best_meta, "cam_R", 9, mpath).reshape(3, 3)
                if cam_R is None:
                    cam_R = R
                elif not np.allclose(R, cam_R, atol=1e-6):
                    raise _fail(mpath, "cam_R differs from the sign's earlier frames (one camera per sign)")
        else:  # SMPLer-X's own output: camera frame, transl = the camera translation
            ct = row["transl"].copy()
            row["transl"] = np.zeros(3)
        if "img_size" in best_meta and size is None:
            size = tuple(int(v) for v in _meta_vector(best_meta, "img_size", 2, mpath))
        vals = [*row.values(), fo, pp, ct]
        if not all(np.isfinite(v).all() for v in vals):
            continue  # NaN result: missing
        for k, v in row.items():
            params[k][t] = v
        cam_t[t], focal[t], princpt[t] = ct, fo, pp
    valid = np.isfinite(cam_t).all(1)
    R = np.eye(3) if cam_R is None else cam_R
    if valid.any():
        fx, fy = np.median(focal[valid], axis=0)
        cx, cy = np.median(princpt[valid], axis=0)
        t_ref = np.median(cam_t[valid], axis=0)
        if size is None:
            size = tuple(image_size) if image_size is not None else (int(round(2 * cx)), int(round(2 * cy)))
        camera = PinholeCamera(fx, fy, cx, cy, size[0], size[1], R, t_ref)
    else:
        camera = None
    return SmplerxParams(frame_ids, params, cam_t, valid, camera, str(folder), focal, princpt)
