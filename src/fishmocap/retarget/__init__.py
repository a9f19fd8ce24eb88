"""Retargeting (paper §V): MLS deformation, the two-level scheme (Alg. 2–3), Eq. 11, smoothing."""

from .edits import PoseEdit, load_edits, save_edits
from .mls import MLSDeformer
from .twolevel import Retargeter, retarget_motion

__all__ = ["MLSDeformer", "PoseEdit", "Retargeter", "load_edits", "retarget_motion", "save_edits"]
