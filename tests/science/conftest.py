"""Generated motions with exact truth (the synthetic swimmer's poses, no video rendered)."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.io.motionfile import load_motion, save_motion
from fishmocap.motion import Motion, MotionFrame, SourceInfo
from fishmocap.synth.body import FishShape, truth_pose
from fishmocap.synth.swim import SwimParams, swim


def truth_motion(
    tmp_path,
    *,
    n: int = 36,
    fps: float = 30.0,
    seed: int = 3,
    untracked: tuple[int, ...] = (5, 17),
    start: int = 0,
    u_num: int = 3,
    l_num: int = 15,
) -> Motion:
    """The swimmer's exact poses over ``n`` frames (frame ``start + i``), some untracked and
    confidences that vary, read back from a motion file (so coordinates are the file's)."""
    bodies = swim(
        np.random.default_rng(seed),
        width=320,
        height=240,
        fps=fps,
        frames=start + n,
        body_length=80.0,
        shape=FishShape(),
        params=SwimParams(),
    )
    frames = []
    for i, body in enumerate(bodies):
        if i < start:
            continue
        pose = None if (i - start) in untracked else truth_pose(body, u_num=u_num, l_num=l_num)
        conf = None if pose is None else round(0.55 + 0.45 * np.cos(0.7 * i) ** 2, 4)
        frames.append(MotionFrame(i, i / fps, pose, conf))
    motion = Motion(
        source=SourceInfo("clips/truth.mp4", 320, 240, fps, start + n),
        params={"u_num": u_num, "l_num": l_num},
        frames=frames,
    )
    path = tmp_path / f"truth-{seed}-{start}.motion.json"
    save_motion(motion, path)
    return load_motion(path)


@pytest.fixture
def motion(tmp_path) -> Motion:
    return truth_motion(tmp_path)
