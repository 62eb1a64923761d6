"""SignAvatars ``.pkl`` (a dict whose ``smplx`` is an (N, 182) array): :func:`load_signavatars_pkl`,
:func:`save_signavatars_pkl` and the column layout (sources in the :mod:`dexavatar.io.motion`
docstring)."""

from __future__ import annotations

import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from dexavatar.body_model.model_file import smplx_hands_mean
from dexavatar.io.motion._files import _meta_value, _read_pickle, _scalar
from dexavatar.io.motion.sequence import MotionSequence, _check_finite, _pad_cols, _to_numpy

__all__ = ["load_signavatars_pkl", "save_signavatars_pkl", "SIGNAVATARS_COLUMNS", "SIGNAVATARS_DEFAULT_FPS"]

# --- column layout (sources in the dexavatar.io.motion docstring) ----------------------

#: SignAvatars ``smplx`` (N, 182); the last block is SignAvatars' ``cam_trans``.
SIGNAVATARS_COLUMNS = {
    "global_orient": (0, 3),
    "body_pose": (3, 66),
    "left_hand_pose": (66, 111),
    "right_hand_pose": (111, 156),
    "jaw_pose": (156, 159),
    "betas": (159, 169),
    "expression": (169, 179),
    "transl": (179, 182),
}
SIGNAVATARS_WIDTH = 182
#: Frame rate assumed for SignAvatars files that carry none (SignAvatars' own viewer plays at
#: 25; the source videos are 24-30 fps). Pass ``fps=`` when you know it.
SIGNAVATARS_DEFAULT_FPS = 30.0


# --- SignAvatars --------------------------------------------------------------------------


def load_signavatars_pkl(
    path: str | Path, fps: float | None = None, hands_mean: tuple[np.ndarray, np.ndarray] | str | Path | None = None
) -> MotionSequence:
    """Read a SignAvatars ``.pkl`` (a dict whose ``smplx`` is an (N, 182) array) as a sequence.

    Columns (:data:`SIGNAVATARS_COLUMNS`), as sliced by SignAvatars' own viewer scripts
    (ZhengdiYu/SignAvatars ``visualizer/examples/vis_language2motion.py``):
    global_orient 0:3 | body_pose 3:66 | left hand 66:111 | right hand 111:156 | jaw 156:159 |
    betas 159:169 | expression 169:179 | translation 179:182. Betas are per frame (T, 10) as in
    the file. The translation is what SignAvatars calls ``cam_trans``: the body's translation
    in the camera frame of the source video (the viewer flips the mesh by 180° about x to
    show it upright), so ``transl`` here is camera-frame, not a y-up world frame
    (``meta["transl_frame"] = "camera"``). The file may also be written by joblib (the
    viewer loads it with ``joblib.load``) or hold torch tensors; both are read. Other keys in
    the dict go to ``meta``. Gender is ``"neutral"`` (the viewer's SMPL-X layer).

    Hands: SignAvatars' viewer uses ``flat_hand_mean=False``, i.e. the stored hand poses are
    relative to SMPL-X's ``hands_mean``. With ``hands_mean=None`` they are returned as stored
    (``meta["hand_pose_convention"] = "smplx_hands_mean_relative"``; with the open model,
    whose mean is zero, this is the only choice). Give ``hands_mean`` as ``(left45, right45)``
    or the path of a licensed SMPL-X ``.npz`` to add the means and get the kit's flat-hand
    convention (``"flat"``).

    Frame rate: ``fps=``, else an ``fps`` entry of the dict, else
    :data:`SIGNAVATARS_DEFAULT_FPS` (30, an assumption: the file has no frame rate; recorded
    as ``meta["fps_assumed"] = True``).
    """
    path = Path(path)
    data = _read_pickle(path)
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: holds a {type(data).__name__}; expected a dict with key 'smplx' (N, 182).")
    if "smplx" not in data:
        raise ValueError(
            f"{path}: no 'smplx' entry; found keys {sorted(map(str, data))}, expected 'smplx' "
            f"(N, {SIGNAVATARS_WIDTH}) = {_layout_text(SIGNAVATARS_COLUMNS)}."
        )
    try:
        arr = np.asarray(_to_numpy(data["smplx"]), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{path}: 'smplx' is not a numeric array ({exc}); expected (N, {SIGNAVATARS_WIDTH})."
        ) from None
    if arr.ndim != 2 or arr.shape[1] != SIGNAVATARS_WIDTH:
        raise ValueError(
            f"{path}: 'smplx' has shape {arr.shape}; expected (N, {SIGNAVATARS_WIDTH}) = "
            f"{_layout_text(SIGNAVATARS_COLUMNS)}."
        )
    if arr.shape[0] == 0:
        raise ValueError(f"{path}: 'smplx' has no frames (shape {arr.shape}).")
    _check_finite(arr, str(path), "'smplx'", columns=True)
    parts: dict[str, Any] = {name: arr[:, a:b].astype(np.float32) for name, (a, b) in SIGNAVATARS_COLUMNS.items()}
    meta = {str(k): _meta_value(v) for k, v in data.items() if k != "smplx"}
    meta["transl_frame"] = "camera"
    convention = "smplx_hands_mean_relative"
    if hands_mean is not None:
        lm, rm = _hands_mean(hands_mean)
        parts["left_hand_pose"] = parts["left_hand_pose"] + lm
        parts["right_hand_pose"] = parts["right_hand_pose"] + rm
        convention = "flat"
    meta["hand_pose_convention"] = convention
    if fps is None and "fps" in data:
        fps = _scalar(_to_numpy(data["fps"]), path, "fps")
    if fps is None:
        fps = SIGNAVATARS_DEFAULT_FPS
        meta["fps_assumed"] = True
    seq = MotionSequence(**parts, fps=fps, gender="neutral", source=str(path), layout="smplx", meta=meta)
    return seq.validate()


def save_signavatars_pkl(
    seq: MotionSequence, path: str | Path, hands_mean: tuple[np.ndarray, np.ndarray] | str | Path | None = None
) -> Path:
    """Write ``seq`` as a SignAvatars-style pickle: ``{"smplx": (T, 182) float32, "fps": fps, ...}``.

    The inverse of :func:`load_signavatars_pkl`: ``hands_mean`` (if given) is subtracted
    from the hands; betas and expression are written as 10 coefficients (zero-padded; more
    than 10 non-zero raise); ``meta`` entries are written as extra keys. ``transl`` goes into
    the ``cam_trans`` columns unchanged.
    """
    path = Path(path)
    seq.validate()
    T = len(seq)
    lh, rh = seq.left_hand_pose.reshape(T, 45), seq.right_hand_pose.reshape(T, 45)
    if hands_mean is not None:
        lm, rm = _hands_mean(hands_mean)
        lh, rh = lh - lm, rh - rm
    betas = np.broadcast_to(seq.betas, (T, seq.betas.shape[-1]))
    expr = seq.expression if seq.expression is not None else np.zeros((T, 10), np.float32)
    cols = {
        "global_orient": seq.global_orient,
        "body_pose": seq.body_pose.reshape(T, 63),
        "left_hand_pose": lh,
        "right_hand_pose": rh,
        "jaw_pose": seq.jaw_pose,
        "betas": _fit_width(betas, 10, seq.source, "betas"),
        "expression": _fit_width(expr, 10, seq.source, "expression"),
        "transl": seq.transl,
    }
    arr = np.zeros((T, SIGNAVATARS_WIDTH), np.float32)
    for name, (a, b) in SIGNAVATARS_COLUMNS.items():
        arr[:, a:b] = cols[name]
    skip = {"transl_frame", "hand_pose_convention", "fps_assumed", "file_fps"}
    out = {k: v for k, v in seq.meta.items() if k not in skip}
    out.update(smplx=arr, fps=float(seq.fps))
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        pickle.dump(out, fh, protocol=4)
    return path


# --- helpers -------------------------------------------------------------------------------


def _layout_text(columns: dict) -> str:
    return " | ".join(f"{name} {a}:{b}" for name, (a, b) in columns.items())


def _fit_width(a: np.ndarray, width: int, where: str, name: str) -> np.ndarray:
    if a.shape[1] > width and np.any(a[:, width:] != 0):
        raise ValueError(
            f"{where}: {name} has {a.shape[1]} coefficients with non-zero values beyond {width}; "
            f"the format holds {width}."
        )
    return _pad_cols(a[:, :width], a.shape[0], width)


def _hands_mean(hands_mean) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(hands_mean, (str, Path)):
        return smplx_hands_mean(hands_mean)
    try:
        lm, rm = hands_mean
        lm = np.asarray(_to_numpy(lm), np.float32).reshape(45)
        rm = np.asarray(_to_numpy(rm), np.float32).reshape(45)
    except (TypeError, ValueError):
        raise ValueError("hands_mean must be (left, right) with 45 values each, or an SMPL-X model path.") from None
    return lm, rm
