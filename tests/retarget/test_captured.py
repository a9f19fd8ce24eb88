"""Retarget a *captured* motion: synthetic video → capture → bundled cartoon model → animation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fishmocap
from fishmocap.model import compute_skeleton

from ._fish import signed_areas
from .test_twolevel import _check_bones_and_angles

synth = pytest.importorskip("fishmocap.synth")
pipeline = pytest.importorskip("fishmocap.capture.pipeline")
videocapture = pytest.importorskip("fishmocap.io.videocapture")
build = pytest.importorskip("fishmocap.target.build")

CARTOON = Path(fishmocap.__file__).parent / "data" / "cartoon_fish.png"


@pytest.fixture(scope="module")
def captured(tmp_path_factory):
    out = tmp_path_factory.mktemp("cap") / "fish.mp4"
    video = synth.generate_fish_video(out, width=320, height=192, seconds=1.5, seed=3)
    motion = videocapture.capture_video(str(video.path), pipeline.CaptureParams(), progress=False)
    model = build.build_model(CARTOON, density=0.3)
    return video, motion, model


def test_captured_motion_retargets_with_exact_bones_and_angles(captured):
    from fishmocap.retarget.twolevel import retarget_motion

    video, motion, model = captured
    assert motion.tracked_fraction > 0.9
    anim = retarget_motion(
        motion, model, interp=0, smooth="none", progress=False, fin_margin=None, fin_limit=None
    )  # Alg. 3 as published
    held = retarget_motion(motion, model, interp=0, smooth="none", progress=False)  # defaults
    worst_angle = 0.0
    for i, f in enumerate(motion.frames):
        if f.pose is not None:
            worst_angle = max(worst_angle, _check_bones_and_angles(anim.frame_controls(i), f.pose, model))
            _check_bones_and_angles(held.frame_controls(i), f.pose, model, fins=False)
    # Eq. 11: the model's centre is k times the captured centre
    k = model.skeleton.body_len / compute_skeleton(motion.tracked_frames[0].pose).body_len
    assert anim.scale_k == pytest.approx(k)
    cap_c = np.array([f.pose.center for f in motion.frames if f.pose is not None])
    tracked = np.array([f.pose is not None for f in motion.frames])
    np.testing.assert_allclose(anim.controls["center"][tracked], k * cap_c, atol=1e-9)
    # and it follows the *true* centre to within the capture's accuracy (15 % of a body)
    true_c = np.array([f.pose.center for f in video.truth.frames])[: len(motion.frames)]
    err = np.linalg.norm(anim.controls["center"][tracked] / k - true_c[tracked], axis=1)
    assert err.max() < 0.15 * video.body_length
    print(
        f"\ncaptured: worst angle error {worst_angle:.2e}°, centre error vs truth "
        f"{err.max() / video.body_length:.3f} BL"
    )


@pytest.mark.parametrize("which", ["truth", "captured"])
def test_synthetic_swim_does_not_fold(captured, which):
    # Regression (docs/retargeting.md, "Folds"): with the paper's Alg. 3 and α = 1 up to
    # ~1 % of the triangles fold in 60–80 % of these frames (fin bent onto the body, fin
    # and head tips pinched). The defaults (α = 1.5, fin limits, FoldGuard) fold none.
    from fishmocap.retarget.twolevel import retarget_motion

    from ._fish import fish_model

    video, motion, _ = captured
    source = video.truth if which == "truth" else motion
    model = fish_model(n_vertices=1200)
    anim = retarget_motion(source, model, progress=False)  # interp=5, Kalman, rigid
    assert anim.n_frames == (len(source.frames) - 1) * 6 + 1
    a0 = signed_areas(model.vertices, model.triangles)
    ratios = np.array([signed_areas(v, model.triangles) / a0 for v in anim.vertices])
    folded = (ratios < 0).mean(axis=1)
    print(
        f"\n{which} → analytic fish: worst signed-area ratio {ratios.min():.3f}, folded "
        f"triangles max {folded.max():.2%}, fin angles held {anim.meta['fin_limited']}, "
        f"frames untangled {anim.meta['frames_untangled']}"
    )
    if which == "truth":
        assert ratios.min() > 0.0
    else:  # capture glitches (a wrong medial axis for a few frames) may still fold
        assert np.quantile(folded, 0.9) < 0.005


def test_coincident_control_points_are_noted(captured):
    from fishmocap.retarget.twolevel import Retargeter

    _, _, model = captured
    rest = model.rest.with_points(jun_br=model.rest.r_fin + [0.3, 0.0])
    crowded = type(model)(
        kind=model.kind,
        vertices=model.vertices,
        triangles=model.triangles,
        rest=rest,
        skeleton=compute_skeleton(rest),
    )
    notes = Retargeter(crowded, init_len=50.0).notes
    assert any("jun_br and r_fin" in n for n in notes), notes
