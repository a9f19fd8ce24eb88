"""Synthetic top-view fish videos and pictures with exact ground truth.

See :mod:`fishmocap.synth.fishvideo` for the public functions; :mod:`.body` holds the
fish's geometry and the truth definitions, :mod:`.swim` the kinematics and
:mod:`.raster` the rendering.
"""

from .body import FishShape
from .fishvideo import (
    SyntheticVideo,
    generate_fish_video,
    render_fish_frames,
    render_fish_picture,
)
from .scene import SCENES, Scene
from .swim import SwimParams

__all__ = [
    "SCENES",
    "FishShape",
    "Scene",
    "SwimParams",
    "SyntheticVideo",
    "generate_fish_video",
    "render_fish_frames",
    "render_fish_picture",
]
