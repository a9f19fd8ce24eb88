"""Output frame rate (issue 14): a video lasts as long as its source, whatever its rate.

A 30 fps source of 7 frames (0.233 s) retargeted with interp 5 is an animation at 180 fps
(37 frames). Written with the defaults it must not be a 180 fps file (GIF players show
its 0/10 ms frames for 100 ms: slow motion): MP4 at 60 fps, GIF at 50, each lasting the
source's 7/30 s; ``fps=24`` gives 24 fps over the same duration. The resampled frames
are the animation's own at their times (linear between its frames).
"""

from __future__ import annotations

from dataclasses import replace

import av
import numpy as np
import pytest
from PIL import Image

from fishmocap.render.animate import render_animation
from tests.render.test_gl import grid_picture_model, quadrant_texture
from tests.render.test_gltf import swim

SOURCE_FRAMES, SOURCE_FPS, INTERP = 7, 30.0, 5


@pytest.fixture(scope="module")
def case():
    model = grid_picture_model(quadrant_texture(), n=6)
    n = (SOURCE_FRAMES - 1) * (INTERP + 1) + 1
    anim = swim(model, n, fps=SOURCE_FPS * (INTERP + 1))
    return model, replace(anim, meta={"interp": INTERP})


def _mp4(path) -> tuple[int, float]:
    with av.open(str(path)) as c:
        st = c.streams.video[0]
        n = sum(1 for _ in c.decode(st))
        return n, float(st.average_rate)


@pytest.mark.parametrize(("fps", "want_fps"), [(None, 60.0), (24.0, 24.0), (180.0, 180.0)])
def test_mp4_lasts_as_long_as_the_source(tmp_path, case, fps, want_fps) -> None:
    model, anim = case
    out = tmp_path / "a.mp4"
    info = render_animation(model, anim, out, size=(96, 64), progress=False, fps=fps)
    n, rate = _mp4(out)
    assert rate == pytest.approx(want_fps, rel=1e-3) and info["fps"] == pytest.approx(want_fps)
    assert n == info["frames"]
    assert n / rate == pytest.approx(SOURCE_FRAMES / SOURCE_FPS, abs=0.5 / rate)


def test_gif_default_is_playable_and_lasts_as_long_as_the_source(tmp_path, case) -> None:
    model, anim = case
    out = tmp_path / "a.gif"
    info = render_animation(model, anim, out, size=(96, 64), progress=False)
    assert info["fps"] == 50.0
    with Image.open(out) as im:
        durations = []
        for i in range(im.n_frames):
            im.seek(i)
            durations.append(im.info["duration"])
    assert min(durations) >= 20  # no frame a browser would slow down
    assert sum(durations) / 1000 == pytest.approx(SOURCE_FRAMES / SOURCE_FPS, abs=0.011)


def test_resampled_frames_are_the_animation_at_their_times(case) -> None:
    _, anim = case
    r = anim.resampled(60.0)
    assert r.fps == 60.0 and r.n_frames == round(SOURCE_FRAMES / SOURCE_FPS * 60)
    # 60 fps: every third 180 fps frame; past the last one the last is held
    for k in range(r.n_frames):
        i = min(3 * k, anim.n_frames - 1)
        np.testing.assert_allclose(r.vertices[k], anim.vertices[i], atol=1e-4)
        assert r.source_index[k] == pytest.approx(anim.source_index[i])
    # a rate that falls between frames: linear between the two nearest
    r = anim.resampled(24.0)
    k = 3  # 0.125 s = 22.5 animation frames
    np.testing.assert_allclose(r.vertices[k], 0.5 * (anim.vertices[22] + anim.vertices[23]), atol=1e-4)
    assert anim.resampled(anim.fps).n_frames == anim.n_frames + INTERP  # the last source frame's own time
    with pytest.raises(ValueError, match="fps"):
        anim.resampled(0.0)
