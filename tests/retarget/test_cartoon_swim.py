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

# The control points the feature extractor gave the bundled picture before commit 722d8b9
# (features: body-end test), which now takes the dorsal fin's tip for the head on this
# picture; pinned here so that these tests check the retargeting, not the extractor.
CARTOON_POINTS = {
    "center": [249.343, 320.505], "head": [2.0, 333.0], "tail": [484.0, 337.0],
    "jun_tl": [225.0, 484.5], "jun_tr": [128.5, 189.0], "jun_bl": [294.636, 464.136],
    "jun_br": [380.0, 261.5], "l_fin": [296.0, 507.0], "r_fin": [167.0, 118.0],
    "up_axis": [[187.979, 309.58], [125.633, 315.115], [63.696, 324.501]],
    "low_axis": [
        [263.565, 325.284], [277.953, 329.524], [292.681, 332.346], [307.61, 333.809],
        [322.568, 334.977], [337.508, 336.35], [352.443, 337.783], [367.397, 338.999],
        [382.378, 339.803], [397.378, 340.101], [412.379, 339.877], [427.365, 339.161],
        [442.323, 338.004], [457.249, 336.482], [472.179, 335.038],
    ],
    "m_dir": [-0.997202, -0.074753],
}  # fmt: skip


@pytest.fixture(scope="module")
def swim(tmp_path_factory):
    out = tmp_path_factory.mktemp("swim") / "fish.mp4"
    video = synth.generate_fish_video(out, width=320, height=192, seconds=4, seed=3)
    model = build.build_model(CARTOON, points=CARTOON_POINTS)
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
