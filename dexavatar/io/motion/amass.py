"""AMASS ``.npz`` (SMPL-H and SMPL-X releases): :func:`load_amass_npz`, :func:`save_amass_npz`
and the ``poses`` column layouts (sources in the :mod:`dexavatar.io.motion` docstring)."""

from __future__ import annotations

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
from dexavatar.io.motion.sequence import _LAYOUTS, MotionSequence, _frames_of

__all__ = ["load_amass_npz", "save_amass_npz", "AMASS_SMPLH_COLUMNS", "AMASS_SMPLX_COLUMNS"]

# --- column layout (sources in the dexavatar.io.motion docstring) ----------------------

#: AMASS SMPL-H ``poses`` (T, 156): field -> (first column, end column).
AMASS_SMPLH_COLUMNS = {
    "global_orient": (0, 3),
    "body_pose": (3, 66),
    "left_hand_pose": (66, 111),
    "right_hand_pose": (111, 156),
}
#: AMASS SMPL-X ``poses`` (T, 165).
AMASS_SMPLX_COLUMNS = {
    "global_orient": (0, 3),
    "body_pose": (3, 66),
    "jaw_pose": (66, 69),
    "leye_pose": (69, 72),
    "reye_pose": (72, 75),
    "left_hand_pose": (75, 120),
    "right_hand_pose": (120, 165),
}


# --- AMASS ---------------------------------------------------------------------------------


def load_amass_npz(path: str | Path, fps: float | None = None, allow_pickle: bool = False) -> MotionSequence:
    """Read an AMASS ``.npz`` (SMPL-H or SMPL-X release) as a :class:`MotionSequence`.

    Layout from the data: ``poses`` (T, 156) is SMPL-H, (T, 165) SMPL-X (columns in
    :data:`AMASS_SMPLH_COLUMNS` / :data:`AMASS_SMPLX_COLUMNS`); without ``poses`` the split
    keys ``root_orient`` (T,3), ``pose_body`` (T,63), ``pose_hand`` (T,90, left then right),
    ``pose_jaw`` (T,3), ``pose_eye`` (T,6, left then right) are read (SMPL-X if jaw/eye keys
    or ``surface_model_type == "smplx"``). When both are present they must agree. ``trans``
    is required; missing hands/jaw/eyes are zeros, missing ``betas`` zeros(16).

    Frame rate: ``mocap_framerate`` (SMPL-H) or ``mocap_frame_rate`` (SMPL-X); a file with
    neither needs ``fps=``. An explicit ``fps=`` wins over the file's (kept in
    ``meta["file_fps"]``). Hand poses are stored unchanged: AMASS hands already use the
    kit's flat-hand-mean convention (the :mod:`dexavatar.io.motion` docstring). Captures
    without finger markers are *not* zero-handed: they hold MANO's relaxed ``hands_mean`` as constant absolute values
    (human_body_prior's ``amass_sample.npz``: every frame's right hand equals MANO's right
    hands_mean, 0.1117, -0.0429, 0.4164, ...; the left is its mirror). Other keys (``dmpls``, markers,
    ``mocap_time_length`` ...) go to ``meta``.

    AMASS's world frame is z-up (the kit's is y-up). The loader does not rotate, since the
    root pivot depends on the body model and betas; it records ``meta["up_axis"] = "z"``
    (files written by :func:`save_amass_npz` record the sequence's own, ``"y"`` by default).
    Use :meth:`MotionSequence.rotate_world` with :data:`Z_UP_TO_Y_UP` to convert.

    Raises FileNotFoundError for a missing file and ValueError, naming the file, for anything
    unreadable, missing, the wrong width, inconsistent in T, or non-finite.
    """
    path = Path(path)
    data = _read_npz(path, allow_pickle)
    keys = set(data)
    _check_motion_keys(keys, path)
    surface = _str_value(data.get("surface_model_type"), path, "surface_model_type")
    used = {
        "poses",
        "trans",
        "betas",
        "gender",
        "mocap_framerate",
        "mocap_frame_rate",
        "surface_model_type",
        "root_orient",
        "pose_body",
        "pose_hand",
        "pose_jaw",
        "pose_eye",
        "expression",
    }
    layout, parts = _pose_parts(data, keys, surface, path)
    trans = _array(data, "trans", path, width=3)
    T = _frames_of({**parts, "trans": trans}, path)
    betas = _betas(data, keys, T, path)
    expression = _array(data, "expression", path, ndim=2) if "expression" in keys else None
    if expression is not None:
        _frames_of({"trans": trans, "expression": expression}, path)
    file_fps = _file_fps(data, keys, fps, path)
    meta = _meta_from_npz(data, used)
    if fps is not None and file_fps is not None:
        meta["file_fps"] = file_fps
    meta.setdefault("hand_pose_convention", "flat")
    meta.setdefault("up_axis", "z")

    rate = fps if fps is not None else file_fps
    assert rate is not None  # a file without a frame rate needs fps= (refused above)
    zeros3 = np.zeros((T, 3), np.float32)
    seq = MotionSequence(
        global_orient=parts["global_orient"],
        body_pose=parts["body_pose"],
        left_hand_pose=parts.get("left_hand_pose", np.zeros((T, 45), np.float32)),
        right_hand_pose=parts.get("right_hand_pose", np.zeros((T, 45), np.float32)),
        jaw_pose=parts.get("jaw_pose", zeros3),
        transl=trans,
        betas=betas,
        fps=rate,
        expression=expression,
        gender=_str_value(data.get("gender"), path, "gender"),
        source=str(path),
        layout=layout,
        meta=meta,
        frame_data=_frame_data_from_npz(data),
        leye_pose=parts.get("leye_pose"),
        reye_pose=parts.get("reye_pose"),
    )
    return seq.validate()


#: the split pose keys of an AMASS file that make it one without ``poses``
_SPLIT_KEYS = {"root_orient", "pose_body"}


def _check_motion_keys(keys: set, path: Path) -> None:
    """Refuse a file with neither ``poses`` nor the split pose keys, naming what it holds."""
    if "poses" not in keys and not _SPLIT_KEYS <= keys:
        raise ValueError(
            f"{path}: not an AMASS motion file; found keys {sorted(keys)}, expected 'poses' "
            "(T,156) SMPL-H or (T,165) SMPL-X, or the split keys 'root_orient' and 'pose_body' "
            "(+ 'pose_hand', 'pose_jaw', 'pose_eye'), together with 'trans' and a frame rate "
            "('mocap_framerate' / 'mocap_frame_rate')."
            + (
                " (A file with only shape parameters, like AMASS's shape.npz, holds no motion.)"
                if keys and keys <= {"betas", "gender", "num_betas", "surface_model_type", "v_template"}
                else ""
            )
        )


def _pose_parts(data, keys: set, surface: str | None, path: Path) -> tuple[str, dict[str, np.ndarray]]:
    """The layout (``"smplh"`` / ``"smplx"``) and the pose fields (name -> (T, 3k)) from
    ``poses`` and / or the split keys; where both are present they must agree, and the layout
    must be the one ``surface_model_type`` names."""
    layout, parts = _poses_columns(data, path) if "poses" in keys else (None, {})
    if _SPLIT_KEYS <= keys:
        split = _split_pose_keys(data, keys, path)
        if layout is None:
            layout = "smplx" if (surface == "smplx" or {"pose_jaw", "pose_eye"} & keys) else "smplh"
            parts = split
        else:
            for name, value in split.items():
                ref = parts.get(name)
                if ref is None:  # e.g. split eyes next to SMPL-H poses: keep them
                    parts[name] = value
                    continue
                if value.shape != ref.shape or not np.allclose(value, ref, atol=1e-5):
                    raise ValueError(
                        f"{path}: the split key for {name!r} disagrees with its columns of 'poses' "
                        f"({layout} layout{'' if value.shape == ref.shape else f', shapes {value.shape} vs {ref.shape}'}); "
                        "expected the same values (MoSh++ writes both from one full pose)."
                    )
    assert layout is not None  # _check_motion_keys: poses or the split keys
    if surface in _LAYOUTS and surface != layout:
        raise ValueError(f"{path}: 'surface_model_type' says {surface!r} but the pose data has the {layout} layout.")
    return layout, parts


def _poses_columns(data, path: Path) -> tuple[str, dict[str, np.ndarray]]:
    """The layout and pose fields of ``poses``: (T, 156) SMPL-H, (T, 165) SMPL-X."""
    poses = _array(data, "poses", path, ndim=2)
    width = poses.shape[1]
    if width == 156:
        layout, columns = "smplh", AMASS_SMPLH_COLUMNS
    elif width == 165:
        layout, columns = "smplx", AMASS_SMPLX_COLUMNS
    else:
        raise ValueError(
            f"{path}: 'poses' has shape {poses.shape}; expected (T, 156) for SMPL-H (root 3 + body 63 "
            "+ hands 90) or (T, 165) for SMPL-X (root 3 + body 63 + jaw 3 + eyes 6 + hands 90)"
            + (" (72 columns is SMPL, which has no hands: not supported)." if width == 72 else ".")
        )
    return layout, {name: poses[:, a:b] for name, (a, b) in columns.items()}


def _split_pose_keys(data, keys: set, path: Path) -> dict[str, np.ndarray]:
    """The pose fields of the split keys: ``root_orient``, ``pose_body``, and where present
    ``pose_hand`` (left then right), ``pose_jaw``, ``pose_eye`` (left then right)."""
    split = {
        "global_orient": _array(data, "root_orient", path, width=3),
        "body_pose": _array(data, "pose_body", path, width=63),
    }
    if "pose_hand" in keys:
        hand = _array(data, "pose_hand", path, width=90)
        split["left_hand_pose"], split["right_hand_pose"] = hand[:, :45], hand[:, 45:]
    if "pose_jaw" in keys:
        split["jaw_pose"] = _array(data, "pose_jaw", path, width=3)
    if "pose_eye" in keys:
        eye = _array(data, "pose_eye", path, width=6)
        split["leye_pose"], split["reye_pose"] = eye[:, :3], eye[:, 3:]
    return split


def _betas(data, keys: set, T: int, path: Path) -> np.ndarray:
    """``betas`` as (Nb,) or (T, Nb) (one row of (1, Nb) becomes (Nb,)); zeros(16) when absent."""
    betas = _array(data, "betas", path) if "betas" in keys else np.zeros(16, np.float32)
    if betas.ndim not in (1, 2) or (betas.ndim == 2 and betas.shape[0] not in (1, T)):
        raise ValueError(f"{path}: 'betas' has shape {betas.shape}; expected (Nb,) or (T={T}, Nb).")
    if betas.ndim == 2 and betas.shape[0] == 1:
        betas = betas[0]
    return betas


def _file_fps(data, keys: set, fps: float | None, path: Path) -> float | None:
    """The file's frame rate (``mocap_framerate`` or ``mocap_frame_rate``); a file with neither
    needs ``fps``."""
    file_fps = None
    for key in ("mocap_framerate", "mocap_frame_rate"):
        if key in keys:
            file_fps = _scalar(data[key], path, key)
            break
    if fps is None and file_fps is None:
        raise ValueError(
            f"{path}: no frame rate in the file (expected 'mocap_framerate' for SMPL-H or "
            "'mocap_frame_rate' for SMPL-X); pass fps= explicitly."
        )
    return file_fps


def save_amass_npz(seq: MotionSequence, path: str | Path, layout: str = "smplx", lossy: bool = False) -> Path:
    """Write ``seq`` as an AMASS ``.npz`` that :func:`load_amass_npz` (and AMASS tools) read.

    ``layout="smplx"``: ``poses`` (T,165) + the MoSh++ split keys, ``mocap_frame_rate``,
    ``surface_model_type``; ``"smplh"``: ``poses`` (T,156), ``mocap_framerate``. Both write
    ``trans``, ``betas`` and ``gender`` (when known), ``expression`` (SMPL-X, when present),
    plus the kit's ``frame_data`` (``frame__*`` keys) and ``meta`` (arrays as ``meta__*``,
    the rest as JSON; ``up_axis`` defaults to ``"y"``, the kit's frame). AMASS betas are per sequence: per-frame betas must be constant.
    SMPL-H has no jaw, eyes or expression: non-zero values there raise unless ``lossy=True``.
    Returns the path written (exactly ``path``; parent folders are created).
    """
    path = Path(path)
    seq.validate()
    if layout not in _LAYOUTS:
        raise ValueError(f"save_amass_npz: layout {layout!r}; expected one of {_LAYOUTS}.")
    T = len(seq)
    betas = _sequence_betas(seq, "AMASS")
    zeros3 = np.zeros((T, 3), np.float32)
    leye = seq.leye_pose if seq.leye_pose is not None else zeros3
    reye = seq.reye_pose if seq.reye_pose is not None else zeros3
    lh, rh = seq.left_hand_pose.reshape(T, 45), seq.right_hand_pose.reshape(T, 45)
    body = seq.body_pose.reshape(T, 63)
    out: dict[str, np.ndarray] = {"trans": seq.transl, "betas": betas, "num_betas": np.array(betas.shape[0])}
    if layout == "smplh":
        dropped = [
            name
            for name, v in (
                ("jaw_pose", seq.jaw_pose),
                ("leye_pose", leye),
                ("reye_pose", reye),
                ("expression", seq.expression),
            )
            if v is not None and np.any(v != 0)
        ]
        if dropped and not lossy:
            raise ValueError(
                f"{seq.source}: SMPL-H has no {', '.join(dropped)} but the sequence has non-zero "
                "values there; write layout='smplx', or pass lossy=True to drop them."
            )
        out["poses"] = np.concatenate([seq.global_orient, body, lh, rh], axis=1)
        out["mocap_framerate"] = np.array(seq.fps)
    else:
        out["poses"] = np.concatenate([seq.global_orient, body, seq.jaw_pose, leye, reye, lh, rh], axis=1)
        out.update(
            root_orient=seq.global_orient,
            pose_body=body,
            pose_hand=np.concatenate([lh, rh], axis=1),
            pose_jaw=seq.jaw_pose,
            pose_eye=np.concatenate([leye, reye], axis=1),
            mocap_frame_rate=np.array(seq.fps),
            surface_model_type=np.array("smplx"),
            mocap_time_length=np.array(T / seq.fps),
        )
        if seq.expression is not None:
            out["expression"] = seq.expression
            out["num_expressions"] = np.array(seq.expression.shape[1])
    if seq.gender is not None:
        out["gender"] = np.array(seq.gender)
    meta = {k: v for k, v in seq.meta.items() if k not in ("file_fps",)}
    meta.setdefault("up_axis", "y")  # the kit's frame, unless the sequence says otherwise
    _write_npz(path, out, meta, seq.frame_data)
    return path


# --- helpers -------------------------------------------------------------------------------


def _sequence_betas(seq: MotionSequence, fmt: str) -> np.ndarray:
    if not seq.per_frame_betas:
        return seq.betas
    if not np.allclose(seq.betas, seq.betas[:1], atol=1e-6):
        raise ValueError(
            f"{seq.source}: per-frame betas that change over time cannot be written to {fmt} "
            "(one shape per sequence); average or pick one first."
        )
    return seq.betas[0]
