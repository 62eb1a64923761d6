"""Data: pose sequences and their real-data loaders / writers, 2D detections (MMPose / COCO /
Sapiens / OpenPose), the SGNify evaluation layout; corpora and cleaning live in submodules.

>>> from dexavatar.io import load_motion
>>> seq = load_motion("walk_poses.npz")            # AMASS, SMPL-X params or SignAvatars
>>> out = model(**seq.slice(0, 8).to_params(num_betas=10))   # vertices (8, V, 3)
"""

from dexavatar.io.detections import (
    Keypoints2D,
    load_coco_wholebody,
    load_mmpose_wholebody,
    load_openpose_folder,
    load_sapiens_json,
)
from dexavatar.io.motion import (
    AMASS_SMPLH_COLUMNS,
    AMASS_SMPLX_COLUMNS,
    SIGNAVATARS_COLUMNS,
    SIGNAVATARS_DEFAULT_FPS,
    SUPPORTED_FORMATS,
    Z_UP_TO_Y_UP,
    MotionSequence,
    load_amass_npz,
    load_motion,
    load_signavatars_pkl,
    load_smplx_params_npz,
    save_amass_npz,
    save_signavatars_pkl,
    save_smplx_params_npz,
    smplx_hands_mean,
)
from dexavatar.io.sgnify import SgnifyEvalSet, read_segments, read_signs

__all__ = [
    "Keypoints2D",
    "load_mmpose_wholebody",
    "load_coco_wholebody",
    "load_sapiens_json",
    "load_openpose_folder",
    "SgnifyEvalSet",
    "read_signs",
    "read_segments",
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
