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
from fishmocap.retarget import twolevel

from ._fish import signed_areas
from .test_twolevel import _ang, _angdiff_deg, _bone, _segments

synth = pytest.importorskip("fishmocap.synth")
build = pytest.importorskip("fishmocap.target.build")

CARTOON = Path(fishmocap.__file__).parent / "data" / "cartoon_fish.png"



@pytest.fixture(scope="module")
def swim(tmp_path_factory):
    out = tmp_path_factory.mktemp("swim") / "fish.mp4"
    video = synth.generate_fish_video(out, width=320, height=192, seconds=4, seed=3)
    model = build.build_model(CARTOON)  # the demo's model, as the extractor builds it
    return video.truth, model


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


def test_cartoon_truth_swim_defaults_no_fold_exact_angles(swim, monkeypatch):
    truth, model = swim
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
        f"\ncartoon / truth swim (320x192, 4 s, seed 3), defaults: worst area ratio "
        f"{ratios.min():+.4f}, frames with a fold {folded.mean():.1%}, worst angle error "
        f"{worst:.2e}°, fin-clamped frames {anim.meta['fin_clamped_frames']} (max "
        f"{anim.meta['fin_clamp_max_deg']:.1f}°), frames untangled {anim.meta['frames_untangled']}"
    )
    assert rt.fin_clamp == "on_fold"
    assert not folded.any(), f"{folded.sum()} frames fold, worst ratio {ratios.min():.4f}"
    assert anim.meta["fin_clamped_frames"] == 0 and anim.meta["fin_limited"] == 0
    assert worst < 0.5


def test_fin_clamp_always_is_the_former_behaviour(swim):
    truth, model = swim
    motion = type(truth)(source=truth.source, params=truth.params, frames=truth.frames[:40])
    anim = twolevel.retarget_motion(motion, model, progress=False, interp=0, fin_clamp="always")
    assert anim.meta["fin_clamp"] == "always"
    assert anim.meta["fin_clamped_frames"] == 0  # "always" limits every frame, none re-solved
    with pytest.raises(twolevel.RetargetError):
        twolevel.Retargeter(model, init_len=100.0, fin_clamp="sometimes")
