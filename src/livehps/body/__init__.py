"""SMPL-format body model: the embedded open model or real SMPL files, one code path."""

from livehps.body.io import BodyModelData, BodyModelFileError, load_body_model_data
from livehps.body.model import BodyModel, BodyOutput, posed
from livehps.body.skeleton import JOINT_NAMES, N_JOINTS, PARENTS

__all__ = [
    "JOINT_NAMES",
    "N_JOINTS",
    "PARENTS",
    "BodyModel",
    "BodyModelData",
    "BodyModelFileError",
    "BodyOutput",
    "load_body_model_data",
    "posed",
]
