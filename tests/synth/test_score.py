"""The capture score against known perturbations of the truth."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.motion import Motion, MotionFrame, SourceInfo
from fishmocap.synth import FishShape, SwimParams
from fishmocap.synth.body import truth_pose
from fishmocap.synth.score import score_capture
from fishmocap.synth.swim import swim

BL = 200.0


@pytest.fixture(scope="module")
def truth() -> Motion:
    rng = np.random.default_rng(0)
    bodies = swim(
        rng,
        width=960,
        height=544,
        fps=30.0,
        frames=60,
        body_length=BL,
        shape=FishShape(),
        params=SwimParams(),
    )
    frames = [MotionFrame(i, i / 30.0, truth_pose(b)) for i, b in enumerate(bodies)]
    return Motion(SourceInfo("synthetic", 960, 544, 30.0, 60), {"u_num": 3, "l_num": 15}, frames)


def _map(truth: Motion, fn) -> Motion:
    return Motion(
        truth.source, truth.params, [MotionFrame(f.index, f.time, fn(f)) for f in truth.frames]
    )


def test_truth_scores_perfectly(truth: Motion) -> None:
    s = score_capture(truth, truth, body_length=BL)
    assert s.frames == 30 and s.tracked_fraction == 1.0
    assert s.head_median == s.tail_p95 == s.fin_median == s.junction_median == 0.0
    assert s.axis_mean < 1e-9 and s.m_dir_median_deg < 1e-5
    assert s.head_tail_swaps == s.fin_swaps == 0 and s.failures() == []


def test_known_shift_and_swaps_are_measured(truth: Motion) -> None:
    shift = np.array([[1.0, 0.0, 3.0], [0.0, 1.0, 4.0]])  # 5 px = 2.5 % BL
    s = score_capture(_map(truth, lambda f: f.pose.transformed(shift)), truth, body_length=BL)
    assert s.head_median == pytest.approx(0.025) and s.fin_p95 == pytest.approx(0.025)
    assert "head_median = 0.025 (target <= 0.015)" in s.failures()

    def swap(f: MotionFrame):
        p = f.pose
        return p.with_points(head=p.tail, tail=p.head, l_fin=p.r_fin, r_fin=p.l_fin)

    s = score_capture(_map(truth, swap), truth, body_length=BL)
    assert s.head_tail_swaps == 30 and s.fin_swaps == 30


def test_untracked_frames_lower_the_fraction(truth: Motion) -> None:
    cap = _map(truth, lambda f: None if f.index % 10 == 0 else f.pose)
    s = score_capture(cap, truth, body_length=BL)
    assert s.tracked_fraction == pytest.approx(27 / 30)
    with pytest.raises(ValueError, match="warm-up"):
        score_capture(truth, truth, body_length=BL, skip_seconds=5.0)
