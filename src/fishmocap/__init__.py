"""fishmocap: markerless fish motion capture from one top-view camera, and retargeting.

Pipeline (one subpackage per stage): ``capture`` → ``target`` → ``retarget`` → ``render``;
``io`` holds frame sources and file formats; ``motion`` and ``model`` hold the data types
that cross stage boundaries.
"""

from .errors import FishmocapError
from .model import Skeleton, TargetModel, compute_skeleton
from .motion import FishPose, Motion, MotionFrame, SourceInfo

__version__ = "0.1.0"

__all__ = [
    "FishPose",
    "FishmocapError",
    "Motion",
    "MotionFrame",
    "Skeleton",
    "SourceInfo",
    "TargetModel",
    "__version__",
    "compute_skeleton",
]
