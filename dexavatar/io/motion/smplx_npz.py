"""The plain SMPL-X parameter ``.npz`` (the kit's own format; also what fitters commonly dump):
:func:`load_smplx_params_npz`, :func:`save_smplx_params_npz`."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from dexavatar.io.motion._files import (
    _array,
    _frame_data_from_npz,
    _meta_from_npz,
    _read_npz,
    _scalar,
    _str_value,
    _write_npz,
)
from dexavatar.io.motion.sequence import _FRAME_FIELDS, _LAYOUTS, _OPTIONAL_FRAME_FIELDS, MotionSequence, _frames_of

__all__ = ["load_smplx_params_npz", "save_smplx_params_npz"]


# --- plain SMPL-X parameter npz ----------------------------------------------------------


def load_smplx_params_npz(path: str | Path, fps: float | None = None, allow_pickle: bool = False) -> MotionSequence:
    """Read a ``.npz`` of SMPL-X parameter arrays (the kit's format; also common fitter output).

    Keys: ``body_pose`` (T,63) or (T,21,3) required; optional (zeros when missing):
    ``global_orient`` (T,3), ``left_hand_pose`` / ``right_hand_pose`` (T,45) or (T,15,3),
    ``jaw_pose``, ``leye_pose``, ``reye_pose`` (T,3), ``transl`` (T,3), ``betas`` (Nb,),
    (1,Nb) or (T,Nb) (zeros(10) when missing), ``expression`` (T,Ne). Hands are taken as
    flat-hand-mean relative. ``fps`` from ``fps=`` or the file's ``fps`` key (error if
    neither); ``gender`` and ``layout`` keys are read when present.
    """
    path = Path(path)
    data = _read_npz(path, allow_pickle)
    if "body_pose" not in data:
        raise ValueError(
            f"{path}: not an SMPL-X parameter file; found keys {sorted(data)}, expected "
            "'body_pose' (T,63) and optionally 'global_orient', 'left_hand_pose', "
            "'right_hand_pose', 'jaw_pose', 'leye_pose', 'reye_pose', 'betas', 'expression', 'transl'."
        )
    arrays: dict[str, np.ndarray] = {}
    arrays["body_pose"] = _pose_array(data, "body_pose", path, 21)
    for name in ("left_hand_pose", "right_hand_pose"):
        if name in data:
            arrays[name] = _pose_array(data, name, path, 15)
    for name in ("global_orient", "jaw_pose", "leye_pose", "reye_pose", "transl"):
        if name in data:
            arrays[name] = _array(data, name, path, width=3)
    if "expression" in data:
        arrays["expression"] = _array(data, "expression", path, ndim=2)
    T = _frames_of(arrays, path)
    if "betas" in data:
        betas = _array(data, "betas", path)
        if betas.ndim == 2 and betas.shape[0] == 1:
            betas = betas[0]
        if not (betas.ndim == 1 or (betas.ndim == 2 and betas.shape[0] == T)):
            raise ValueError(f"{path}: 'betas' has shape {betas.shape}; expected (Nb,), (1, Nb) or (T={T}, Nb).")
    else:
        betas = np.zeros(10, np.float32)
    file_fps = _scalar(data["fps"], path, "fps") if "fps" in data else None
    if fps is None and file_fps is None:
        raise ValueError(f"{path}: no frame rate in the file (no 'fps' key); pass fps= explicitly.")
    layout = _str_value(data.get("layout"), path, "layout") or "smplx"
    if layout not in _LAYOUTS:
        raise ValueError(f"{path}: 'layout' is {layout!r}; expected one of {_LAYOUTS}.")
    used = {
        "body_pose",
        "left_hand_pose",
        "right_hand_pose",
        "global_orient",
        "jaw_pose",
        "leye_pose",
        "reye_pose",
        "transl",
        "expression",
        "betas",
        "fps",
        "gender",
        "layout",
    }
    meta = _meta_from_npz(data, used)
    if fps is not None and file_fps is not None:
        meta["file_fps"] = file_fps
    rate = fps if fps is not None else file_fps
    assert rate is not None  # a file without a frame rate needs fps= (refused above)
    zeros3 = np.zeros((T, 3), np.float32)
    seq = MotionSequence(
        global_orient=arrays.get("global_orient", zeros3),
        body_pose=arrays["body_pose"],
        left_hand_pose=arrays.get("left_hand_pose", np.zeros((T, 15, 3), np.float32)),
        right_hand_pose=arrays.get("right_hand_pose", np.zeros((T, 15, 3), np.float32)),
        jaw_pose=arrays.get("jaw_pose", zeros3),
        transl=arrays.get("transl", zeros3),
        betas=betas,
        fps=rate,
        expression=arrays.get("expression"),
        gender=_str_value(data.get("gender"), path, "gender"),
        source=str(path),
        layout=layout,
        meta=meta,
        frame_data=_frame_data_from_npz(data),
        leye_pose=arrays.get("leye_pose"),
        reye_pose=arrays.get("reye_pose"),
    )
    return seq.validate()


def save_smplx_params_npz(seq: MotionSequence, path: str | Path) -> Path:
    """Write ``seq`` in the format :func:`load_smplx_params_npz` reads (lossless round trip).

    Keys: the body-model parameter names with their in-memory shapes, ``fps``, ``layout``,
    ``gender`` (when known), ``frame__*`` per-frame data and the ``meta`` (arrays as
    ``meta__*``, the rest as JSON). Returns the path written.
    """
    path = Path(path)
    seq.validate()
    out = {name: getattr(seq, name) for name in _FRAME_FIELDS}
    out["betas"] = seq.betas
    for name in _OPTIONAL_FRAME_FIELDS:
        if getattr(seq, name) is not None:
            out[name] = getattr(seq, name)
    out["fps"] = np.array(seq.fps)
    out["layout"] = np.array(seq.layout)
    if seq.gender is not None:
        out["gender"] = np.array(seq.gender)
    meta = {k: v for k, v in seq.meta.items() if k not in ("file_fps",)}
    _write_npz(path, out, meta, seq.frame_data)
    return path


# --- helpers -------------------------------------------------------------------------------


def _pose_array(data: Mapping, key: str, path: Path, count: int) -> np.ndarray:
    a = _array(data, key, path)
    if a.ndim == 3 and a.shape[1:] == (count, 3):
        return a
    if a.ndim == 2 and a.shape[1] == count * 3:
        return a.reshape(a.shape[0], count, 3)
    raise ValueError(f"{path}: {key!r} has shape {a.shape}; expected (T, {count * 3}) or (T, {count}, 3).")
