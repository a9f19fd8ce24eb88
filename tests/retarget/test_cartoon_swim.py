"""Issue 4 (a), (b) with the defaults: the bundled cartoon fish on the synthetic truth swim.

``retarget_motion`` defaults (interp 5, Kalman, rigid, α 1.25, fin limits only where a
frame would fold, FoldGuard): no triangle of any output frame turns over (signed area
ratio > 0), every bone length is kept and every segment angle — body and fins — is the
one the solver was given for that output frame (the captured angle after Kalman
filtering and interpolation) to within 0.5°.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fishmocap
from fishmocap.geometry import wrap_angle
from fishmocap.retarget import motionparams, twolevel

from ._fish import signed_areas
from .test_twolevel import _ang, _angdiff_deg, _bone, _segments

synth = pytest.importorskip("fishmocap.synth")
build = pytest.importorskip("fishmocap.target.build")

CARTOON = Path(fishmocap.__file__).parent / "data" / "cartoon_fish.png"



@pytest.fixture(scope="module")
def cartoon():
    return build.build_model(CARTOON)  # the demo's model, as the extractor builds it


def _truth(tmp_path_factory, seed):
    out = tmp_path_factory.mktemp("swim") / "fish.mp4"
    return synth.generate_fish_video(out, width=320, height=192, seconds=4, seed=seed).truth


@pytest.fixture(scope="module")
def swim(tmp_path_factory, cartoon):
    return _truth(tmp_path_factory, 3), cartoon


def _solved(monkeypatch, motion, model):
    """retarget_motion with its defaults, recording the parameters of every output frame."""
    seen: list[np.ndarray] = []
    solve = twolevel.Retargeter.solve

    def spy(self, params, **kw):
        seen.append(np.array(params, copy=True))
        return solve(self, params, **kw)

    monkeypatch.setattr(twolevel.Retargeter, "solve", spy)
    anim = twolevel.retarget_motion(motion, model, progress=False)
    return anim, np.array(seen)


# Seeds 7 and 1 press the belly fin (r_fin) onto the body: the exact solve folds the
# outline over the layer inside it. FoldGuard's stage 2 untangles that with the control
# points untouched; before, 36 / 32 frames there fell back to the fin limits (up to
# 42.9° / 27.8° off the captured fin angle) and seed 7 still kept a fold in 1.3 %.
@pytest.mark.parametrize("seed", [3, 7, 1])
def test_cartoon_truth_swim_defaults_no_fold_exact_angles(seed, cartoon, tmp_path_factory, monkeypatch):
    truth, model = _truth(tmp_path_factory, seed), cartoon
    anim, params = _solved(monkeypatch, truth, model)
    assert len(params) == anim.n_frames == (len(truth.frames) - 1) * 6 + 1
    # (b) no triangle turns over in any output frame
    a0 = signed_areas(model.vertices, model.triangles)
    ratios = np.array([signed_areas(v, model.triangles) / a0 for v in anim.vertices])
    folded = (ratios <= 0).any(axis=1)
    # (a) bones exact, every segment angle (body and fins) as given, in every frame
    rt = twolevel.Retargeter(model, init_len=anim.meta["init_len"])
    sk, u, lo = model.skeleton, model.rest.u_num, model.rest.l_num
    worst = 0.0
    for j in range(anim.n_frames):
        got = _segments(anim.frame_controls(j), u, lo)
        th = params[j, 2]
        want = np.r_[params[j, 3:]] + th  # absolute angles of the segments (pose_parameters)
        refs = np.r_[np.zeros(u), np.full(lo, np.pi), 0.0, np.pi, -np.pi / 2, np.pi / 2]
        for k, (name, a, b) in enumerate(got):
            assert np.linalg.norm(b - a) == pytest.approx(_bone(sk, name), rel=1e-6), name
            worst = max(worst, _angdiff_deg(_ang(b - a), want[k] + refs[k]))
    print(
        f"\ncartoon / truth swim (320x192, 4 s, seed {seed}), defaults: worst area ratio "
        f"{ratios.min():+.4f}, frames with a fold {folded.mean():.1%}, worst angle error "
        f"{worst:.2e}°, fin-clamped frames {anim.meta['fin_clamped_frames']} (max "
        f"{anim.meta['fin_clamp_max_deg']:.1f}°), frames untangled {anim.meta['frames_untangled']}"
    )
    assert rt.fin_clamp == "on_fold"
    assert not folded.any(), f"{folded.sum()} frames fold, worst ratio {ratios.min():.4f}"
    assert anim.meta["fin_clamped_frames"] == 0 and anim.meta["fin_limited"] == 0
    assert worst < 0.5


# Seed 7 (640x384), output frame 180: the right fin turned into the belly. Local motion
# parameters (centre and heading do not matter), init_len of that swim.
_PRESSED_FIN = [
    304.70491, 277.304386, 2.698794, 0.52738, 0.870221, 1.1799, 0.271007, 0.134488, 0.000205,
    -0.129665, -0.252334, -0.365082, -0.465229, -0.550352, -0.618513, -0.668807, -0.701772,
    -0.719377, -0.725057, -0.723561, -0.72068, 1.457026, -0.722823, 0.215055, 1.911578,
]


def test_fin_pressed_onto_the_body_is_untangled_with_exact_angles(cartoon):
    params = np.array(_PRESSED_FIN)
    rt = twolevel.Retargeter(cartoon, init_len=140.77294006898086)
    raw = twolevel.Retargeter(cartoon, init_len=140.77294006898086, untangle=False)
    a0 = signed_areas(cartoon.vertices, cartoon.triangles)
    v_mls, _ = raw.solve(params)
    assert (signed_areas(v_mls, cartoon.triangles) / a0 <= 0).sum() > 10  # MLS folds here
    v, c = rt.solve(params)
    r = signed_areas(v, cartoon.triangles) / a0
    assert r.min() > 0.001  # a margin that float32 vertices keep
    assert rt.fin_clamped_frames == 0 and rt.frames_folded == 0 and rt.guard.last_left == 0
    np.testing.assert_allclose(c, rt.world_controls(params), atol=1e-9)  # controls untouched
    u, lo = rt.u_num, rt.l_num
    got = motionparams.local_angles((c - rt.world_transform(params)[1]) @ rt.world_transform(params)[0], u, lo)
    np.testing.assert_allclose(wrap_angle(got - params[3:]), 0.0, atol=1e-9)  # fins too
    snapped = rt._explicit_mls.snapped
    np.testing.assert_array_equal(v[snapped], v_mls[snapped])  # junction vertices held


def test_fin_clamp_always_is_the_former_behaviour(swim):
    truth, model = swim
    motion = type(truth)(source=truth.source, params=truth.params, frames=truth.frames[:40])
    anim = twolevel.retarget_motion(motion, model, progress=False, interp=0, fin_clamp="always")
    assert anim.meta["fin_clamp"] == "always"
    assert anim.meta["fin_clamped_frames"] == 0  # "always" limits every frame, none re-solved
    with pytest.raises(twolevel.RetargetError):
        twolevel.Retargeter(model, init_len=100.0, fin_clamp="sometimes")


# Frames of *captured* swims (640x384, 4 s, capture_video defaults) where the exact solve
# kept a fold with stage 2's former budget (30 sweeps, 1 000 vertex moves), so
# fin_clamp="on_fold" fell back to the fin limits. Seed 1, output frame 546: the right fin
# turned 124° from its reference, its tip deep in the belly (MLS turns 140 triangles over,
# 95 vertices); seed 7, frame 594: the left fin turned back over jun_bl (32 triangles).
# Stage 2 untangles both given enough moves; local motion parameters, init_len of the swim.
_CAPTURED_FOLDS = {
    "seed1-frame546": (137.25194547611164, [
        102.806081013, 124.292300073, -0.48088738, 0.343519262, 0.532115741, 0.510260719,
        0.24655237, 0.233727274, 0.198454314, 0.135532116, 0.034512696, -0.112500933,
        -0.300377521, -0.503555611, -0.70214181, -0.881653768, -1.034262625, -1.161831078,
        -1.268598578, -0.72767992, -1.045817296, 0.75277307, -1.918280645, -0.582396996,
        2.17429971,
    ], 100),
    "seed7-frame594": (144.20394472433998, [
        97.086501828, 140.455178633, 2.132249541, -0.261296373, -0.712263052, -0.42297,
        -0.105864342, -0.09863214, -0.080940152, -0.048743401, 0.024232305, 0.175703131,
        0.355283291, 0.584960301, 0.889886927, 1.020892361, 0.794259389, 0.56449053,
        0.482511073, 0.467267573, 0.638374849, -0.789117228, -0.195606079, -2.101171133,
        0.435645456,
    ], 20),
}


@pytest.mark.parametrize("case", sorted(_CAPTURED_FOLDS))
def test_captured_fin_folds_are_untangled_with_exact_angles(case, cartoon):
    init_len, params, n_mls = _CAPTURED_FOLDS[case]
    params = np.array(params)
    rt = twolevel.Retargeter(cartoon, init_len=init_len)
    # the exact solve without the post-check (no fin limits either: the fin angles as given)
    raw = twolevel.Retargeter(cartoon, init_len=init_len, untangle=False, fin_limit=None, fin_margin=None)
    a0 = signed_areas(cartoon.vertices, cartoon.triangles)
    v_mls, _ = raw.solve(params)
    assert (signed_areas(v_mls, cartoon.triangles) / a0 <= 0).sum() > n_mls  # MLS folds here
    v, c = rt.solve(params)
    r = signed_areas(v.astype(np.float32), cartoon.triangles) / a0  # as Animation stores it
    assert r.min() > 0.0005
    assert rt.fin_clamped_frames == 0 and rt.fin_limited == 0 and rt.frames_folded == 0
    assert rt.guard.last_left == 0
    np.testing.assert_allclose(c, rt.world_controls(params), atol=1e-9)  # controls untouched
    rot, t = rt.world_transform(params)
    got = motionparams.local_angles((c - t) @ rot, rt.u_num, rt.l_num)
    np.testing.assert_allclose(wrap_angle(got - params[3:]), 0.0, atol=1e-9)  # fins too
    snapped = rt._explicit_mls.snapped
    np.testing.assert_array_equal(v[snapped], v_mls[snapped])  # junction vertices held
