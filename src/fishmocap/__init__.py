"""fishmocap: markerless fish motion capture from one top-view camera, and retargeting.

Pipeline (one subpackage per stage): ``capture`` → ``target`` → ``retarget`` → ``render``;
``io`` holds frame sources and file formats; ``motion`` and ``model`` hold the data types
that cross stage boundaries.
"""

from ._jit import configure_cache

configure_cache()  # before any kernel module: a read-only install caches elsewhere

from .errors import FishmocapError  # noqa: E402
from .model import Skeleton, TargetModel, compute_skeleton  # noqa: E402
from .motion import FishPose, Motion, MotionFrame, SourceInfo  # noqa: E402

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
