"""Pose sequences in memory (:class:`MotionSequence`) and the real-data file formats.

One in-memory representation, SMPL-X parameters per frame, whatever the file held:

==================  ==========  ===============================================
global_orient       (T, 3)      root orientation, axis-angle
body_pose           (T, 21, 3)  joints 1-21 (SMPL-H and SMPL-X share them)
left_hand_pose      (T, 15, 3)  flat-hand mean (docs/conventions.md), MANO finger order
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

World frame. AMASS is z-up (pelvis height is ``trans[:, 2]``); the kit is y-up (docs/conventions.md);
SignAvatars' translation is in the camera frame. Loaders never rotate; they record
``meta["up_axis"]`` / ``meta["transl_frame"]``, and :meth:`MotionSequence.rotate_world` converts.

Body models. SMPL-H ``betas`` live in SMPL-H's shape space, not SMPL-X's: feeding them to an
SMPL-X layer gives *a* plausible body, not the captured subject. Body and hand joints are the
same joints in the same order in both models, so poses transfer directly.

Modules: :mod:`~dexavatar.io.motion.sequence` (:class:`MotionSequence`, :data:`Z_UP_TO_Y_UP`);
one reader / writer pair per format, each with its column layout, in
:mod:`~dexavatar.io.motion.amass`, :mod:`~dexavatar.io.motion.smplx_npz` and
:mod:`~dexavatar.io.motion.signavatars`; ``_files`` holds their shared file helpers (npz /
pickle reading, array checks, the npz meta JSON). :func:`load_motion` is defined here.
"""

from __future__ import annotations

from pathlib import Path

from dexavatar.body_model.model_file import smplx_hands_mean
from dexavatar.io.motion._files import _npz_keys, _require_file
from dexavatar.io.motion.amass import AMASS_SMPLH_COLUMNS, AMASS_SMPLX_COLUMNS, load_amass_npz, save_amass_npz
from dexavatar.io.motion.sequence import Z_UP_TO_Y_UP, MotionSequence
from dexavatar.io.motion.signavatars import (
    SIGNAVATARS_COLUMNS,
    SIGNAVATARS_DEFAULT_FPS,
    load_signavatars_pkl,
    save_signavatars_pkl,
)
from dexavatar.io.motion.smplx_npz import load_smplx_params_npz, save_smplx_params_npz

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

SUPPORTED_FORMATS = (
    "AMASS .npz (SMPL-H: 'poses' (T,156); SMPL-X: 'poses' (T,165) and/or 'root_orient'/'pose_body'/...)",
    "SMPL-X parameter .npz ('body_pose', optional 'global_orient', 'left_hand_pose', ..., 'transl')",
    "SignAvatars .pkl (a dict with 'smplx' (N,182))",
)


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
        raise ValueError(
            f"{path}: an .npz with keys {sorted(keys)} is none of the supported motion formats: "
            + "; ".join(SUPPORTED_FORMATS)
            + "."
        )
    if suffix in (".pkl", ".pickle"):
        return load_signavatars_pkl(path, **kw)
    raise ValueError(
        f"{path}: unsupported extension {suffix or '(none)'!r}; supported formats: "
        + "; ".join(SUPPORTED_FORMATS)
        + "."
    )
