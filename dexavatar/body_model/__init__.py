"""SMPL-X body model: the stateless layer, model files (licensed or open), regions, joint maps.

>>> from dexavatar.body_model import load_body_model
>>> model = load_body_model()          # open model unless body_model.path / $DEXAVATAR_SMPLX_MODEL
"""

from dexavatar.body_model.layer import BodyModel, BodyOutput, load_body_model
from dexavatar.body_model.model_file import read_model_file, resolve_model_path
from dexavatar.body_model.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, joint_index

__all__ = [
    "BodyModel",
    "BodyOutput",
    "load_body_model",
    "read_model_file",
    "resolve_model_path",
    "JOINT_NAMES",
    "NUM_JOINTS",
    "PARENTS",
    "joint_index",
]
