"""Pose sequences in memory (:class:`MotionSequence`) and the real-data file formats.

One in-memory representation, SMPL-X parameters per frame, whatever the file held:

==================  ==========  ===============================================
global_orient       (T, 3)      root orientation, axis-angle
body_pose           (T, 21, 3)  joints 1-21 (SMPL-H and SMPL-X share them)
left_hand_pose      (T, 15, 3)  flat-hand mean (DESIGN §3), MANO finger order
right_hand_pose     (T, 15, 3)  index, middle, pinky, ring, thumb
jaw_pose            (T, 3)      zeros for SMPL-H files
transl              (T, 3)
betas               (Nb,)       or (T, Nb) when the file has per-frame shape
expression          (T, Ne)     or None
leye_pose/reye_pose (T, 3)      or None (kept so AMASS SMPL-X files round-trip)
==================  ==========  ===============================================

Formats (``load_motion`` picks one from the extension and the keys):

- **AMASS** ``.npz`` (:func:`load_amass_npz`, :func:`save_amass_npz`), SMPL-H or SMPL-X;
- **SignAvatars** ``.pkl`` (:func:`load_signavatars_pkl`, :func:`save_signavatars_pkl`);
- **plain SMPL-X parameters** ``.npz`` (:func:`load_smplx_params_npz`,
  :func:`save_smplx_params_npz`), the kit's own format (also what fitters commonly dump).

Where the layouts come from (public code, read through the kit's search tool; facts only):

- AMASS SMPL-H ``poses`` (T, 156) = root 0:3, body 3:66, hands 66:156 (left 15 joints then
  right 15), with ``trans``, ``betas`` (16,), ``gender``, ``mocap_framerate``, ``dmpls``:
  the AMASS tutorial notebook (nghorbani/amass ``notebooks/01-AMASS_Visualization.ipynb``)
  and human_body_prior's ``BodyModel.forward`` (nghorbani/human_body_prior
  ``src/human_body_prior/body_model/body_model.py``: SMPL-H full pose =
  root_orient | pose_body | pose_hand).
- AMASS SMPL-X (MoSh++ output, nghorbani/moshpp ``src/moshpp/mosh_head.py``,
  ``MoSh.load_as_amass_npz``): keys ``gender``, ``surface_model_type``, ``mocap_frame_rate``
  (with an underscore, unlike SMPL-H's ``mocap_framerate``), ``mocap_time_length``, ``trans``,
  ``poses`` (T, 165), ``betas``, ``num_betas``, optional ``expression``, and the split keys
  from ``turn_fullpose_into_parts`` (``src/moshpp/tools/run_tools.py``): ``root_orient``
  0:3, ``pose_body`` 3:66, ``pose_jaw`` 66:69, ``pose_eye`` 69:75 (left then right eye),
  ``pose_hand`` 75:165 (left 45 then right 45). human_body_prior's SMPL-X full pose is the
  same order (root, body, jaw, eyes, hands).
- SignAvatars ``smplx`` (N, 182): the dataset's own viewer scripts (ZhengdiYu/SignAvatars
  ``visualizer/examples/vis_language2motion.py`` and ``load_hamnosys2motion.py``) slice it as
  global_orient 0:3 | body 3:66 | left hand 66:111 | right hand 111:156 | jaw 156:159 |
  betas 159:169 | expression 169:179 | ``cam_trans`` 179:182, and load the file with joblib.

Hand convention. The kit's hand poses are absolute axis-angle with the flat hand as zero.
AMASS (SMPL-H and SMPL-X) already is: human_body_prior's ``BodyModel`` feeds ``pose_hand``
straight into the kinematic chain (no ``hands_mean`` is added anywhere) and MoSh++ loads its
models with ``use_hands_mean=False`` (``src/moshpp/models/bodymodel_loader.py``), so AMASS
hands are read and written unchanged. SignAvatars' viewer builds its SMPL-X layer with
``flat_hand_mean=False``, i.e. its hand values are relative to SMPL-X's ``hands_mean``
(the relaxed hand); see :func:`load_signavatars_pkl` for what the loader does about it.

World frame. AMASS is z-up (pelvis height is ``trans[:, 2]``); the kit is y-up (DESIGN §3);
SignAvatars' translation is in the camera frame. Loaders never rotate; they record
``meta["up_axis"]`` / ``meta["transl_frame"]``, and :meth:`MotionSequence.rotate_world` converts.

Body models. SMPL-H ``betas`` live in SMPL-H's shape space, not SMPL-X's: feeding them to an
SMPL-X layer gives *a* plausible body, not the captured subject. Body and hand joints are the
same joints in the same order in both models, so poses transfer directly.
"""
from __future__ import annotations

import json
import math
import pickle
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import roma
import torch

from dexavatar.body_model.model_file import smplx_hands_mean

__all__ = [
    "MotionSequence",
    "load_motion",
    "load_amass_npz",
    "save_amass_npz",
    "load_signavatars_pkl",
    "save_signavatars_pkl",
    "load_smplx_params_npz",
    "save_smplx_params_npz",
    "smplx_hands_mean",
    "AMASS_SMPLH_COLUMNS",
    "AMASS_SMPLX_COLUMNS",
    "SIGNAVATARS_COLUMNS",
    "SIGNAVATARS_DEFAULT_FPS",
    "SUPPORTED_FORMATS",
    "Z_UP_TO_Y_UP",
]

# --- column layouts (sources in the module docstring) -------------------------------------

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

#: World rotation from a z-up frame (AMASS) to the kit's y-up frame: (x, y, z) -> (x, z, -y).
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

SUPPORTED_FORMATS = (
    "AMASS .npz (SMPL-H: 'poses' (T,156); SMPL-X: 'poses' (T,165) and/or 'root_orient'/'pose_body'/...)",
    "SMPL-X parameter .npz ('body_pose', optional 'global_orient', 'left_hand_pose', ..., 'transl')",
    "SignAvatars .pkl (a dict with 'smplx' (N,182))",
)

_META_JSON_KEY = "dexavatar_meta_json"
_META_PREFIX = "meta__"
_FRAME_PREFIX = "frame__"
_LAYOUTS = ("smplh", "smplx")

# field -> trailing shape per frame (None: any width)
_FRAME_FIELDS: dict[str, tuple] = {
    "global_orient": (3,),
    "body_pose": (21, 3),
    "left_hand_pose": (15, 3),
    "right_hand_pose": (15, 3),
    "jaw_pose": (3,),
    "transl": (3,),
}
_OPTIONAL_FRAME_FIELDS: dict[str, tuple] = {
    "expression": (None,),
    "leye_pose": (3,),
    "reye_pose": (3,),
}


# --- the in-memory sequence ---------------------------------------------------------------


@dataclass(eq=False, repr=False)
class MotionSequence:
    """A pose sequence of T frames as SMPL-X parameters (numpy float32; shapes in the module doc).

    ``fps`` frames per second; ``gender`` of the body model the file was made for (or None);
    ``source`` the file it came from; ``layout`` what the file held (``"smplh"`` or
    ``"smplx"``); ``meta`` everything else in the file (not sliced or concatenated);
    ``frame_data`` extra per-frame arrays (leading dim T, e.g. labels), which travel with
    :meth:`slice`, :meth:`concat` and the kit's writers.

    ``(T, 63)`` body and ``(T, 45)`` hand arrays are reshaped on construction. Construction
    does not check values; loaders call :meth:`validate`, and so should generators.
    """

    global_orient: np.ndarray
    body_pose: np.ndarray
    left_hand_pose: np.ndarray
    right_hand_pose: np.ndarray
    jaw_pose: np.ndarray
    transl: np.ndarray
    betas: np.ndarray
    fps: float
    expression: np.ndarray | None = None
    gender: str | None = None
    source: str = "<memory>"
    layout: str = "smplx"
    meta: dict = field(default_factory=dict)
    frame_data: dict = field(default_factory=dict)
    leye_pose: np.ndarray | None = None
    reye_pose: np.ndarray | None = None

    def __post_init__(self):
        for name in (*_FRAME_FIELDS, *_OPTIONAL_FRAME_FIELDS, "betas"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(_to_numpy(value), dtype=np.float32)
            if name in ("body_pose", "left_hand_pose", "right_hand_pose"):
                count = _FRAME_FIELDS[name][0]
                if arr.ndim == 2 and arr.shape[1] == count * 3:
                    arr = arr.reshape(arr.shape[0], count, 3)
            setattr(self, name, arr)
        self.fps = float(self.fps)
        self.source = str(self.source)
        self.frame_data = {k: np.asarray(_to_numpy(v)) for k, v in self.frame_data.items()}

    # -- basic protocol --

    def __len__(self) -> int:
        return int(self.global_orient.shape[0])

    @property
    def num_frames(self) -> int:
        return len(self)

    @property
    def duration(self) -> float:
        """Length in seconds (T / fps)."""
        return len(self) / self.fps

    @property
    def per_frame_betas(self) -> bool:
        return self.betas.ndim == 2

    def __repr__(self) -> str:
        extra = f", expression={self.expression.shape[1]}" if self.expression is not None else ""
        return (f"MotionSequence(T={len(self)}, fps={self.fps:g}, layout={self.layout!r}, "
                f"gender={self.gender!r}, betas={tuple(self.betas.shape)}{extra}, source={self.source!r})")

    # -- checks --

    def validate(self) -> "MotionSequence":
        """Check shapes, frame counts and values; raise ValueError naming the source and field.

        Returns ``self`` so loaders can ``return seq.validate()``.
        """
        where = self.source
        T = None
        for name, trailing in {**_FRAME_FIELDS, **_OPTIONAL_FRAME_FIELDS}.items():
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(_to_numpy(value))
            if value is None:
                if name in _FRAME_FIELDS:
                    raise ValueError(f"{where}: field {name!r} is missing; expected an array of shape (T, {_fmt(trailing)}).")
                continue
            ok = value.ndim == 1 + len(trailing) and all(
                want is None or got == want for got, want in zip(value.shape[1:], trailing))
            if not ok:
                raise ValueError(f"{where}: field {name!r} has shape {tuple(value.shape)}; "
                                 f"expected (T, {_fmt(trailing)}).")
            if T is None:
                T = value.shape[0]
            elif value.shape[0] != T:
                raise ValueError(f"{where}: field {name!r} has {value.shape[0]} frames but "
                                 f"'global_orient' has {T}; every per-frame field needs the same T.")
            _check_finite(value, where, f"field {name!r}")
        if T == 0:
            raise ValueError(f"{where}: the sequence has no frames (T = 0).")
        b = np.asarray(_to_numpy(self.betas))
        if not (b.ndim == 1 or (b.ndim == 2 and b.shape[0] == T)):
            raise ValueError(f"{where}: field 'betas' has shape {tuple(b.shape)}; expected (Nb,) or (T={T}, Nb).")
        _check_finite(b, where, "field 'betas'")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"{where}: field 'fps' is {self.fps}; expected a positive frame rate.")
        if self.layout not in _LAYOUTS:
            raise ValueError(f"{where}: field 'layout' is {self.layout!r}; expected one of {_LAYOUTS}.")
        if self.gender is not None and not isinstance(self.gender, str):
            raise ValueError(f"{where}: field 'gender' is {self.gender!r}; expected a string or None.")
        for key, value in self.frame_data.items():
            if value.ndim == 0 or value.shape[0] != T:
                raise ValueError(f"{where}: frame_data[{key!r}] has shape {tuple(value.shape)}; "
                                 f"expected a leading dimension of T = {T}.")
        return self

    # -- views --

    def slice(self, start: int | None = None, stop: int | None = None, step: int = 1) -> "MotionSequence":
        """Frames ``start:stop:step`` (Python slice semantics) as a new sequence; fps / step."""
        if step is None:
            step = 1
        if step < 1:
            raise ValueError(f"{self.source}: slice step must be a positive integer, got {step}.")
        sl = slice(start, stop, step)
        kw = {name: (None if getattr(self, name) is None else getattr(self, name)[sl].copy())
              for name in (*_FRAME_FIELDS, *_OPTIONAL_FRAME_FIELDS)}
        betas = self.betas[sl].copy() if self.per_frame_betas else self.betas.copy()
        return MotionSequence(
            **kw, betas=betas, fps=self.fps / step, gender=self.gender, source=self.source,
            layout=self.layout, meta=dict(self.meta),
            frame_data={k: v[sl].copy() for k, v in self.frame_data.items()},
        )

    def take(self, index) -> "MotionSequence":
        """The frames picked by ``index`` (a boolean mask (T,) or integer indices) as a new
        sequence. The fps is kept; ``meta["frames_taken"]`` records that the frames may no
        longer be evenly spaced (filtered corpora)."""
        index = np.asarray(index)
        if index.dtype == bool and index.shape != (len(self),):
            raise ValueError(f"{self.source}: a frame mask must have shape ({len(self)},), got {index.shape}.")
        kw = {name: (None if getattr(self, name) is None else getattr(self, name)[index].copy())
              for name in (*_FRAME_FIELDS, *_OPTIONAL_FRAME_FIELDS)}
        betas = self.betas[index].copy() if self.per_frame_betas else self.betas.copy()
        return MotionSequence(
            **kw, betas=betas, fps=self.fps, gender=self.gender, source=self.source,
            layout=self.layout, meta=dict(self.meta, frames_taken=True),
            frame_data={k: v[index].copy() for k, v in self.frame_data.items()},
        )

    @classmethod
    def concat(cls, sequences: Iterable["MotionSequence"]) -> "MotionSequence":
        """Frames of several sequences one after another.

        All must have the same fps and the same ``frame_data`` keys. Betas stay per-sequence
        when all are equal, else become per-frame (T, Nb), zero-padded to the widest. A field
        that only some have (expression, eyes) is zero-filled for the others. Gender and
        layout are kept when all agree (else None / ``"smplx"``); ``meta`` is the first's,
        with ``meta["sources"]`` listing every source.
        """
        seqs = list(sequences)
        if not seqs:
            raise ValueError("MotionSequence.concat needs at least one sequence.")
        first = seqs[0]
        for s in seqs[1:]:
            if not math.isclose(s.fps, first.fps, rel_tol=1e-6):
                raise ValueError(f"cannot concatenate {s.source} at {s.fps:g} fps with {first.source} "
                                 f"at {first.fps:g} fps; resample first.")
            if set(s.frame_data) != set(first.frame_data):
                raise ValueError(f"cannot concatenate {s.source} (frame_data keys {sorted(s.frame_data)}) with "
                                 f"{first.source} (frame_data keys {sorted(first.frame_data)}).")
        kw = {name: np.concatenate([getattr(s, name) for s in seqs]) for name in _FRAME_FIELDS}
        for name in _OPTIONAL_FRAME_FIELDS:
            present = [getattr(s, name) for s in seqs if getattr(s, name) is not None]
            if not present:
                kw[name] = None
                continue
            width = max(p.shape[1] for p in present)
            kw[name] = np.concatenate([_pad_cols(getattr(s, name), len(s), width) for s in seqs])
        if all(not s.per_frame_betas for s in seqs) and all(
                s.betas.shape == first.betas.shape and np.array_equal(s.betas, first.betas) for s in seqs):
            betas = first.betas.copy()
        else:
            width = max(s.betas.shape[-1] for s in seqs)
            betas = np.concatenate([_pad_cols(np.broadcast_to(s.betas, (len(s), s.betas.shape[-1])), len(s), width)
                                    for s in seqs])
        genders = {s.gender for s in seqs}
        layouts = {s.layout for s in seqs}
        meta = dict(first.meta)
        meta["sources"] = [s.source for s in seqs]
        return cls(
            **kw, betas=betas, fps=first.fps,
            gender=genders.pop() if len(genders) == 1 else None,
            source=seqs[0].source if len(seqs) == 1 else "concat(" + ", ".join(s.source for s in seqs) + ")",
            layout=layouts.pop() if len(layouts) == 1 else "smplx",
            meta=meta,
            frame_data={k: np.concatenate([s.frame_data[k] for s in seqs]) for k in first.frame_data},
        )

    def rotate_world(self, R, root_rest) -> "MotionSequence":
        """The same motion seen in a world rotated by ``R`` (3, 3): every vertex v becomes R v.

        ``root_rest`` (3,) or (T, 3) is the rest-pose pelvis joint of this body (the body
        model's ``joints[..., 0, :]`` at zero pose and zero ``transl`` for these betas), which
        the root rotation pivots on: ``global_orient <- R·G`` and
        ``transl <- R (J0 + t) - J0``. E.g. ``seq.rotate_world(Z_UP_TO_Y_UP, j0)`` turns an
        AMASS (z-up) sequence into the kit's y-up frame.
        """
        R = torch.as_tensor(np.asarray(R, np.float64))
        if R.shape != (3, 3):
            raise ValueError(f"{self.source}: rotate_world needs a (3, 3) rotation, got shape {tuple(R.shape)}.")
        j0 = np.broadcast_to(np.asarray(_to_numpy(root_rest), np.float64), (len(self), 3))
        G = roma.rotvec_to_rotmat(torch.as_tensor(self.global_orient, dtype=torch.float64))
        out = self.slice()
        out.global_orient = roma.rotmat_to_rotvec(R @ G).numpy().astype(np.float32)
        out.transl = ((j0 + self.transl) @ R.numpy().T - j0).astype(np.float32)
        if np.allclose(R.numpy(), Z_UP_TO_Y_UP) and self.meta.get("up_axis") == "z":
            out.meta["up_axis"] = "y"
        else:
            out.meta.pop("up_axis", None)
        return out

    # -- to / from the body model --

    def to_params(self, device: str | torch.device | None = None, dtype: torch.dtype = torch.float32,
                  num_betas: int | None = None, num_expression: int | None = None) -> dict[str, torch.Tensor]:
        """Keyword arguments for :class:`dexavatar.body_model.BodyModel` (``model(**params)``).

        Every tensor has leading dim T; betas are broadcast to (T, Nb). ``num_betas`` /
        ``num_expression`` keep only the first coefficients (e.g. 10 of AMASS's 16 betas, for a
        10-beta model). Eye poses and expression are included only when the sequence has them.
        """
        T = len(self)

        def t(a):
            return torch.as_tensor(np.array(a), dtype=dtype, device=device)  # a copy: never aliases the sequence

        betas = np.broadcast_to(self.betas, (T, self.betas.shape[-1]))
        if num_betas is not None:
            betas = betas[:, :num_betas]
        params = {name: t(getattr(self, name)) for name in _FRAME_FIELDS}
        params["betas"] = t(betas)
        if self.expression is not None:
            expr = self.expression if num_expression is None else self.expression[:, :num_expression]
            params["expression"] = t(expr)
        for name in ("leye_pose", "reye_pose"):
            if getattr(self, name) is not None:
                params[name] = t(getattr(self, name))
        return params

    @classmethod
    def from_params(cls, params: Mapping[str, Any], fps: float, **kw) -> "MotionSequence":
        """A sequence from body-model keyword arguments (tensors or arrays, leading dim T).

        Missing poses and ``transl`` are zeros, missing betas zeros(10); other keyword
        arguments (``gender``, ``source``, ``layout``, ``meta``, ``frame_data``) pass through.
        """
        arrays = {k: np.asarray(_to_numpy(v), dtype=np.float32) for k, v in params.items() if v is not None}
        unknown = set(arrays) - set(_FRAME_FIELDS) - set(_OPTIONAL_FRAME_FIELDS) - {"betas"}
        if unknown:
            raise ValueError(f"from_params: unknown parameter(s) {sorted(unknown)}; expected body-model "
                             f"keywords {sorted([*_FRAME_FIELDS, *_OPTIONAL_FRAME_FIELDS, 'betas'])}.")
        T = _frames_of(arrays, "from_params")
        full = {name: arrays.get(name, np.zeros((T, *trailing), np.float32)) for name, trailing in _FRAME_FIELDS.items()}
        betas = arrays.get("betas", np.zeros(10, np.float32))
        return cls(**full, betas=betas, fps=fps, expression=arrays.get("expression"),
                   leye_pose=arrays.get("leye_pose"), reye_pose=arrays.get("reye_pose"), **kw)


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
    kit's flat-hand-mean convention (module docstring). Captures without finger markers are
    *not* zero-handed: they hold MANO's relaxed ``hands_mean`` as constant absolute values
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
    split_keys = {"root_orient", "pose_body"}
    if "poses" not in keys and not split_keys <= keys:
        raise ValueError(
            f"{path}: not an AMASS motion file; found keys {sorted(keys)}, expected 'poses' "
            "(T,156) SMPL-H or (T,165) SMPL-X, or the split keys 'root_orient' and 'pose_body' "
            "(+ 'pose_hand', 'pose_jaw', 'pose_eye'), together with 'trans' and a frame rate "
            "('mocap_framerate' / 'mocap_frame_rate')."
            + (" (A file with only shape parameters, like AMASS's shape.npz, holds no motion.)"
               if keys and keys <= {"betas", "gender", "num_betas", "surface_model_type", "v_template"} else ""))
    surface = _str_value(data.get("surface_model_type"), path, "surface_model_type")
    used = {"poses", "trans", "betas", "gender", "mocap_framerate", "mocap_frame_rate", "surface_model_type",
            "root_orient", "pose_body", "pose_hand", "pose_jaw", "pose_eye", "expression"}

    parts: dict[str, np.ndarray] = {}
    layout = None
    if "poses" in keys:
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
                + (" (72 columns is SMPL, which has no hands: not supported)." if width == 72 else "."))
        parts = {name: poses[:, a:b] for name, (a, b) in columns.items()}
    if split_keys <= keys:
        split = {"global_orient": _array(data, "root_orient", path, width=3),
                 "body_pose": _array(data, "pose_body", path, width=63)}
        if "pose_hand" in keys:
            hand = _array(data, "pose_hand", path, width=90)
            split["left_hand_pose"], split["right_hand_pose"] = hand[:, :45], hand[:, 45:]
        if "pose_jaw" in keys:
            split["jaw_pose"] = _array(data, "pose_jaw", path, width=3)
        if "pose_eye" in keys:
            eye = _array(data, "pose_eye", path, width=6)
            split["leye_pose"], split["reye_pose"] = eye[:, :3], eye[:, 3:]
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
                        "expected the same values (MoSh++ writes both from one full pose).")
    if surface in _LAYOUTS and surface != layout:
        raise ValueError(f"{path}: 'surface_model_type' says {surface!r} but the pose data has the {layout} layout.")

    trans = _array(data, "trans", path, width=3)
    T = _frames_of({**parts, "trans": trans}, path)
    betas = _array(data, "betas", path) if "betas" in keys else np.zeros(16, np.float32)
    if betas.ndim not in (1, 2) or (betas.ndim == 2 and betas.shape[0] not in (1, T)):
        raise ValueError(f"{path}: 'betas' has shape {betas.shape}; expected (Nb,) or (T={T}, Nb).")
    if betas.ndim == 2 and betas.shape[0] == 1:
        betas = betas[0]
    expression = _array(data, "expression", path, ndim=2) if "expression" in keys else None
    if expression is not None:
        _frames_of({"trans": trans, "expression": expression}, path)

    file_fps = None
    for key in ("mocap_framerate", "mocap_frame_rate"):
        if key in keys:
            file_fps = _scalar(data[key], path, key)
            break
    if fps is None and file_fps is None:
        raise ValueError(f"{path}: no frame rate in the file (expected 'mocap_framerate' for SMPL-H or "
                         "'mocap_frame_rate' for SMPL-X); pass fps= explicitly.")
    meta = _meta_from_npz(data, used)
    if fps is not None and file_fps is not None:
        meta["file_fps"] = file_fps
    meta.setdefault("hand_pose_convention", "flat")
    meta.setdefault("up_axis", "z")

    zeros3 = np.zeros((T, 3), np.float32)
    seq = MotionSequence(
        global_orient=parts["global_orient"], body_pose=parts["body_pose"],
        left_hand_pose=parts.get("left_hand_pose", np.zeros((T, 45), np.float32)),
        right_hand_pose=parts.get("right_hand_pose", np.zeros((T, 45), np.float32)),
        jaw_pose=parts.get("jaw_pose", zeros3), transl=trans, betas=betas,
        fps=fps if fps is not None else file_fps, expression=expression,
        gender=_str_value(data.get("gender"), path, "gender"), source=str(path), layout=layout,
        meta=meta, frame_data=_frame_data_from_npz(data),
        leye_pose=parts.get("leye_pose"), reye_pose=parts.get("reye_pose"),
    )
    return seq.validate()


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
        dropped = [name for name, v in (("jaw_pose", seq.jaw_pose), ("leye_pose", leye), ("reye_pose", reye),
                                        ("expression", seq.expression)) if v is not None and np.any(v != 0)]
        if dropped and not lossy:
            raise ValueError(f"{seq.source}: SMPL-H has no {', '.join(dropped)} but the sequence has non-zero "
                             "values there; write layout='smplx', or pass lossy=True to drop them.")
        out["poses"] = np.concatenate([seq.global_orient, body, lh, rh], axis=1)
        out["mocap_framerate"] = np.array(seq.fps)
    else:
        out["poses"] = np.concatenate([seq.global_orient, body, seq.jaw_pose, leye, reye, lh, rh], axis=1)
        out.update(root_orient=seq.global_orient, pose_body=body, pose_hand=np.concatenate([lh, rh], axis=1),
                   pose_jaw=seq.jaw_pose, pose_eye=np.concatenate([leye, reye], axis=1),
                   mocap_frame_rate=np.array(seq.fps), surface_model_type=np.array("smplx"),
                   mocap_time_length=np.array(T / seq.fps))
        if seq.expression is not None:
            out["expression"] = seq.expression
            out["num_expressions"] = np.array(seq.expression.shape[1])
    if seq.gender is not None:
        out["gender"] = np.array(seq.gender)
    meta = {k: v for k, v in seq.meta.items() if k not in ("file_fps",)}
    meta.setdefault("up_axis", "y")  # the kit's frame, unless the sequence says otherwise
    _write_npz(path, out, meta, seq.frame_data)
    return path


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
        raise ValueError(f"{path}: not an SMPL-X parameter file; found keys {sorted(data)}, expected "
                         "'body_pose' (T,63) and optionally 'global_orient', 'left_hand_pose', "
                         "'right_hand_pose', 'jaw_pose', 'leye_pose', 'reye_pose', 'betas', 'expression', 'transl'.")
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
    used = {"body_pose", "left_hand_pose", "right_hand_pose", "global_orient", "jaw_pose", "leye_pose",
            "reye_pose", "transl", "expression", "betas", "fps", "gender", "layout"}
    meta = _meta_from_npz(data, used)
    if fps is not None and file_fps is not None:
        meta["file_fps"] = file_fps
    zeros3 = np.zeros((T, 3), np.float32)
    seq = MotionSequence(
        global_orient=arrays.get("global_orient", zeros3), body_pose=arrays["body_pose"],
        left_hand_pose=arrays.get("left_hand_pose", np.zeros((T, 15, 3), np.float32)),
        right_hand_pose=arrays.get("right_hand_pose", np.zeros((T, 15, 3), np.float32)),
        jaw_pose=arrays.get("jaw_pose", zeros3), transl=arrays.get("transl", zeros3), betas=betas,
        fps=fps if fps is not None else file_fps, expression=arrays.get("expression"),
        gender=_str_value(data.get("gender"), path, "gender"), source=str(path), layout=layout, meta=meta,
        frame_data=_frame_data_from_npz(data), leye_pose=arrays.get("leye_pose"), reye_pose=arrays.get("reye_pose"),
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


# --- SignAvatars --------------------------------------------------------------------------


def load_signavatars_pkl(path: str | Path, fps: float | None = None,
                         hands_mean: tuple[np.ndarray, np.ndarray] | str | Path | None = None) -> MotionSequence:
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
        raise ValueError(f"{path}: no 'smplx' entry; found keys {sorted(map(str, data))}, expected 'smplx' "
                         f"(N, {SIGNAVATARS_WIDTH}) = {_layout_text(SIGNAVATARS_COLUMNS)}.")
    try:
        arr = np.asarray(_to_numpy(data["smplx"]), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: 'smplx' is not a numeric array ({exc}); expected (N, {SIGNAVATARS_WIDTH}).") from None
    if arr.ndim != 2 or arr.shape[1] != SIGNAVATARS_WIDTH:
        raise ValueError(f"{path}: 'smplx' has shape {arr.shape}; expected (N, {SIGNAVATARS_WIDTH}) = "
                         f"{_layout_text(SIGNAVATARS_COLUMNS)}.")
    if arr.shape[0] == 0:
        raise ValueError(f"{path}: 'smplx' has no frames (shape {arr.shape}).")
    _check_finite(arr, str(path), "'smplx'", columns=True)
    parts = {name: arr[:, a:b].astype(np.float32) for name, (a, b) in SIGNAVATARS_COLUMNS.items()}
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


def save_signavatars_pkl(seq: MotionSequence, path: str | Path,
                         hands_mean: tuple[np.ndarray, np.ndarray] | str | Path | None = None) -> Path:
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
    cols = {"global_orient": seq.global_orient, "body_pose": seq.body_pose.reshape(T, 63), "left_hand_pose": lh,
            "right_hand_pose": rh, "jaw_pose": seq.jaw_pose,
            "betas": _fit_width(betas, 10, seq.source, "betas"),
            "expression": _fit_width(expr, 10, seq.source, "expression"), "transl": seq.transl}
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


# --- dispatch ------------------------------------------------------------------------------


def load_motion(path: str | Path, **kw) -> MotionSequence:
    """Load any supported motion file (:data:`SUPPORTED_FORMATS`), picked by extension and keys.

    ``.npz`` with ``poses`` / ``pose_body`` / ``root_orient`` -> :func:`load_amass_npz`;
    ``.npz`` with ``body_pose`` -> :func:`load_smplx_params_npz`; ``.pkl`` / ``.pickle`` ->
    :func:`load_signavatars_pkl`. Keyword arguments go to that loader (e.g. ``fps=``).
    """
    path = Path(path)
    _require_file(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        keys = _npz_keys(path)
        if {"poses", "pose_body", "root_orient"} & keys:
            return load_amass_npz(path, **kw)
        if "body_pose" in keys:
            return load_smplx_params_npz(path, **kw)
        raise ValueError(f"{path}: an .npz with keys {sorted(keys)} is none of the supported motion formats: "
                         + "; ".join(SUPPORTED_FORMATS) + ".")
    if suffix in (".pkl", ".pickle"):
        return load_signavatars_pkl(path, **kw)
    raise ValueError(f"{path}: unsupported extension {suffix or '(none)'!r}; supported formats: "
                     + "; ".join(SUPPORTED_FORMATS) + ".")


# --- helpers -------------------------------------------------------------------------------


def _to_numpy(value):
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return value


def _fmt(trailing: tuple) -> str:
    return ", ".join("Ne" if t is None else str(t) for t in trailing)


def _layout_text(columns: dict) -> str:
    return " | ".join(f"{name} {a}:{b}" for name, (a, b) in columns.items())


def _pad_cols(a: np.ndarray | None, T: int, width: int) -> np.ndarray:
    out = np.zeros((T, width), np.float32)
    if a is not None:
        out[:, : a.shape[1]] = a
    return out


def _fit_width(a: np.ndarray, width: int, where: str, name: str) -> np.ndarray:
    if a.shape[1] > width and np.any(a[:, width:] != 0):
        raise ValueError(f"{where}: {name} has {a.shape[1]} coefficients with non-zero values beyond {width}; "
                         f"the format holds {width}.")
    return _pad_cols(a[:, :width], a.shape[0], width)


def _check_finite(a: np.ndarray, where: str, what: str, columns: bool = False) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.argwhere(bad)[0]
        loc = f"frame {idx[0]}" + (f", column {idx[1]}" if columns and len(idx) > 1 else "")
        raise ValueError(f"{where}: {what} has {int(bad.sum())} NaN/inf value(s) (first at {loc}); "
                         "expected finite numbers.")


def _frames_of(arrays: Mapping[str, np.ndarray], where) -> int:
    counts = {k: v.shape[0] for k, v in arrays.items() if v is not None and v.ndim >= 1 and k != "betas"}
    if not counts:
        raise ValueError(f"{where}: no per-frame arrays to take the frame count from.")
    T = max(counts.values())
    if len(set(counts.values())) > 1:
        listing = ", ".join(f"{k!r}: {n}" for k, n in counts.items())
        raise ValueError(f"{where}: inconsistent frame counts ({listing}); expected the same T everywhere.")
    if T == 0:
        raise ValueError(f"{where}: the sequence has no frames (T = 0).")
    return T


def _require_file(path: Path) -> None:
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such motion file.")
    if not path.is_file():
        raise ValueError(f"{path}: is not a file (a folder?); expected a motion file.")


def _npz_keys(path: Path) -> set[str]:
    try:
        loaded = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: cannot read as .npz ({type(exc).__name__}: {exc}).") from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):  # a .npy renamed .npz
        raise ValueError(f"{path}: is a single .npy array, not an .npz archive of named arrays.")
    with loaded:
        return set(loaded.files)


def _read_npz(path: Path, allow_pickle: bool) -> dict[str, np.ndarray]:
    _require_file(path)
    try:
        loaded = np.load(path, allow_pickle=allow_pickle)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, pickle.UnpicklingError) as exc:
        raise ValueError(f"{path}: cannot read as .npz ({type(exc).__name__}: {exc}).") from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: is a single .npy array, not an .npz archive of named arrays.")
    out = {}
    with loaded:
        for key in loaded.files:
            try:
                out[key] = loaded[key]
            except ValueError as exc:  # object arrays without allow_pickle
                raise ValueError(f"{path}: key {key!r} holds Python objects ({exc}); pass allow_pickle=True "
                                 "if you trust the file.") from None
            except (OSError, zipfile.BadZipFile, EOFError) as exc:
                raise ValueError(f"{path}: key {key!r} is unreadable ({type(exc).__name__}: {exc}).") from None
    return out


def _read_pickle(path: Path):
    _require_file(path)
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)
    except ModuleNotFoundError as exc:
        if exc.name == "joblib":
            try:
                import joblib
            except ImportError:
                raise ValueError(f"{path}: was written by joblib (as SignAvatars' files are); install joblib "
                                 "to read it.") from None
            try:
                return joblib.load(path)
            except Exception as exc2:  # noqa: BLE001 - report whatever joblib says
                raise ValueError(f"{path}: joblib cannot read it ({type(exc2).__name__}: {exc2}).") from None
        raise ValueError(f"{path}: the pickle needs module {exc.name!r}, which is not installed.") from None
    except Exception as exc:  # noqa: BLE001 - pickle raises many types; try torch's format next
        try:
            return torch.load(path, map_location="cpu", weights_only=False)
        except Exception:  # noqa: BLE001
            raise ValueError(f"{path}: cannot read as a pickle ({type(exc).__name__}: {exc}); expected a "
                             "SignAvatars .pkl (a dict with 'smplx' (N, 182)).") from None


def _array(data: Mapping, key: str, path: Path, width: int | None = None, ndim: int | None = None) -> np.ndarray:
    if key not in data:
        raise ValueError(f"{path}: missing key {key!r}; found keys {sorted(data)}.")
    raw = data[key]
    try:
        a = np.asarray(raw, dtype=np.float32)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: {key!r} is not numeric (dtype {getattr(raw, 'dtype', type(raw))}).") from None
    if width is not None:
        ndim = 2
    if ndim is not None and a.ndim != ndim:
        want = f"(T, {width})" if width is not None else f"{ndim} dimensions"
        raise ValueError(f"{path}: {key!r} has shape {a.shape}; expected {want}.")
    if width is not None and a.shape[1] != width:
        raise ValueError(f"{path}: {key!r} has shape {a.shape}; expected (T, {width}).")
    _check_finite(a, str(path), repr(key), columns=a.ndim == 2)
    return a


def _pose_array(data: Mapping, key: str, path: Path, count: int) -> np.ndarray:
    a = _array(data, key, path)
    if a.ndim == 3 and a.shape[1:] == (count, 3):
        return a
    if a.ndim == 2 and a.shape[1] == count * 3:
        return a.reshape(a.shape[0], count, 3)
    raise ValueError(f"{path}: {key!r} has shape {a.shape}; expected (T, {count * 3}) or (T, {count}, 3).")


def _scalar(value, path: Path, key: str) -> float:
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: {key!r} is {value!r}; expected a number (frames per second).") from None
    if a.size != 1 or not np.isfinite(a[0]) or a[0] <= 0:
        raise ValueError(f"{path}: {key!r} is {value!r}; expected one positive number (frames per second).")
    return float(a[0])


def _str_value(value, path: Path, key: str) -> str | None:
    if value is None:
        return None
    v = value.item() if isinstance(value, np.ndarray) and value.size == 1 else value
    if isinstance(v, bytes):
        v = v.decode("utf-8", errors="replace")
    if not isinstance(v, str):
        raise ValueError(f"{path}: {key!r} is {value!r}; expected a string.")
    return v.strip() or None


def _meta_value(value):
    value = _to_numpy(value)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value.item()
    return value


def _meta_from_npz(data: Mapping[str, np.ndarray], used: set[str]) -> dict:
    meta: dict = {}
    if _META_JSON_KEY in data:
        try:
            meta.update(json.loads(str(data[_META_JSON_KEY])))
        except json.JSONDecodeError:
            meta[_META_JSON_KEY] = str(data[_META_JSON_KEY])
    for key, value in data.items():
        if key in used or key == _META_JSON_KEY or key.startswith(_FRAME_PREFIX):
            continue
        name = key[len(_META_PREFIX):] if key.startswith(_META_PREFIX) else key
        meta[name] = _meta_value(value)
    return meta


def _frame_data_from_npz(data: Mapping[str, np.ndarray]) -> dict:
    return {k[len(_FRAME_PREFIX):]: v for k, v in data.items() if k.startswith(_FRAME_PREFIX)}


def _write_npz(path: Path, arrays: dict, meta: dict, frame_data: dict) -> None:
    out = dict(arrays)
    plain = {}
    for key, value in meta.items():
        value = _to_numpy(value)
        if isinstance(value, np.ndarray):
            out[_META_PREFIX + str(key)] = value
        else:
            plain[str(key)] = value
    if plain:
        try:
            out[_META_JSON_KEY] = np.array(json.dumps(plain, default=_json_default))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: meta entries {sorted(plain)} cannot be written ({exc}); use JSON-"
                             "serialisable values or numpy arrays.") from None
    for key, value in frame_data.items():
        out[_FRAME_PREFIX + str(key)] = np.asarray(value)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:  # a file handle: numpy would otherwise append ".npz"
        np.savez(fh, **out)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, (set, tuple)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def _sequence_betas(seq: MotionSequence, fmt: str) -> np.ndarray:
    if not seq.per_frame_betas:
        return seq.betas
    if not np.allclose(seq.betas, seq.betas[:1], atol=1e-6):
        raise ValueError(f"{seq.source}: per-frame betas that change over time cannot be written to {fmt} "
                         "(one shape per sequence); average or pick one first.")
    return seq.betas[0]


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
