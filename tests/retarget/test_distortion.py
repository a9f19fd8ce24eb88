"""The distortion report (issue 14): per-triangle area and angle change against the rest mesh."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.animation import Animation
from fishmocap.retarget.distortion import distortion_report
from tests.render.test_gl import grid_picture_model, quadrant_texture


def _anim(frames: list[np.ndarray]) -> Animation:
    n = len(frames)
    t = np.arange(n) / 30.0
    return Animation(
        fps=30.0,
        times=t,
        source_index=t * 30,
        vertices=np.stack(frames).astype(np.float32),
        controls={},
        tracked=np.ones(n, bool),
        world_size=(400.0, 300.0),
        scale_k=1.0,
    )


@pytest.fixture(scope="module")
def model():
    return grid_picture_model(quadrant_texture(60, 90), n=6)


def test_rigid_motion_is_no_distortion(model) -> None:
    v = model.vertices
    frames = []
    for th in np.linspace(0, 3, 5):
        r = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        frames.append(v @ r.T + (100.0, 50.0))
    d = distortion_report(model, _anim(frames))
    assert d.median_area_change < 1e-5 and d.median_angle_change_deg < 1e-3
    assert d.folded_triangles == 0 and d.frames == 5


def test_scale_stretch_and_fold_are_measured(model) -> None:
    v = model.vertices
    grown = v * 1.1  # every area × 1.21, angles kept
    stretched = v * (1.2, 1.0)  # areas × 1.2, angles change
    folded = v.copy()
    i = int(np.argmin(np.linalg.norm(v - v.mean(axis=0), axis=1)))  # an inner vertex
    folded[i] += (0.0, 80.0)  # pulled far across its neighbours: some triangles turn over
    d = distortion_report(model, _anim([grown]))
    assert d.median_area_change == pytest.approx(0.21, abs=1e-5) and d.median_angle_change_deg < 1e-3
    d = distortion_report(model, _anim([stretched]))
    assert d.median_area_change == pytest.approx(0.2, abs=1e-5) and d.median_angle_change_deg > 1.0
    d = distortion_report(model, _anim([v, folded]))
    assert d.folded_triangles > 0 and d.folded_frames == 1
