"""End to end on real footage (../shared/data; skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fishmocap.capture.pipeline import CaptureParams, capture_video

pytestmark = pytest.mark.slow


def _jumps(motion) -> float:
    c = np.array([f.pose.center for f in motion.frames if f.pose is not None])
    return float(np.linalg.norm(np.diff(c, axis=0), axis=1).max())


def test_trout_tracked_from_first_frame(shared_data: Path) -> None:
    # A dark backlit trout swimming left, in view (almost still) from the first frame.
    m = capture_video(shared_data / "video" / "trout.avi", CaptureParams(scale=0.5), progress=False)
    assert m.frames[0].pose is not None
    assert m.tracked_fraction > 0.9
    poses = [f.pose for f in m.frames if f.pose is not None]
    lengths = np.array([np.linalg.norm(p.head - p.tail) for p in poses])
    assert 350 < np.median(lengths) < 480  # about 420 source px, not a speck or the corner blob
    assert np.mean([p.head[0] < p.tail[0] for p in poses]) > 0.9  # head on the left
    assert _jumps(m) < 15


def test_larva_cstart_image_sequence(shared_data: Path) -> None:
    m = capture_video(shared_data / "video" / "larva-cstart", CaptureParams(), progress=False)
    assert len(m.frames) == 98 and m.tracked_fraction > 0.9
    lengths = [np.linalg.norm(f.pose.head - f.pose.tail) for f in m.frames if f.pose is not None]
    assert np.median(lengths) > 60  # the faint tail is part of the contour
    assert _jumps(m) < 30


def test_stytra_arena_with_debris(shared_data: Path) -> None:
    select = (146.0, 172.0)  # on the larva in frame 0 (debris elsewhere)
    m = capture_video(
        shared_data / "video" / "stytra-arena.mp4", CaptureParams(select=select), progress=False
    )
    assert m.tracked_fraction > 0.9
    first = m.frames[0].pose
    assert first is not None and np.linalg.norm(first.center - np.array([142, 168])) < 8
    assert _jumps(m) < 10
