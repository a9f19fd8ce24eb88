"""The scene matrix: each cell renders what its name says (fishmocap.synth.SCENES)."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np
import pytest

from fishmocap.synth import SCENES, Scene, generate_fish_video
from fishmocap.synth.fishvideo import _render

SMALL = {"width": 384, "height": 224, "fps": 30.0}


_REF: dict[str, np.ndarray] = {}


def _frames(scene: str, seconds: float = 0.4, seed: int = 3, **kw):
    sc = SCENES[scene]
    size = dict(SMALL) if sc.size is None else {"width": sc.size[0], "height": sc.size[1]}
    return list(_render(**size, seconds=seconds, seed=seed, scene=sc, body_length=sc.body_length, **kw))


def test_default_scene_is_the_original_video() -> None:
    a = _frames("default")
    b = list(_render(**SMALL, seconds=0.4, seed=3))
    assert all(np.array_equal(x[0], y[0]) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("name", [n for n in SCENES if n not in ("default", "keyframes-250")])
def test_every_cell_changes_the_picture(name: str) -> None:
    img = _frames(name, seconds=0.3)[-1][0]
    if "default" not in _REF:
        _REF["default"] = _frames("default", seconds=0.3)[-1][0]
    ref = _REF["default"]
    assert img.shape != ref.shape or np.abs(img.astype(int) - ref).mean() > 0.02


def test_unknown_scene_is_refused() -> None:
    with pytest.raises(ValueError, match="scene: expected one of"):
        _render(**SMALL, seconds=0.1, scene="seabed").__next__()
    with pytest.raises(ValueError, match="floor"):
        Scene(floor="carpet")


def test_c_bend_reaches_head_to_tail_0_4_bl() -> None:
    bodies = [b for *_, b in _frames("larva-c-bend", seconds=1.0)]
    chord = [np.linalg.norm(b.midline.nodes[0] - b.midline.nodes[-1]) / b.body_length for b in bodies]
    # The C-start's peak (0.7 s): a uniform curl whose head-to-tail distance is 0.4 BL.
    assert min(chord) == pytest.approx(0.4, abs=0.01)
    assert chord[0] > 0.9 and sum(c < 0.5 for c in chord) >= 2


def test_larva_is_thin_with_a_faint_last_third() -> None:
    img, pose, alpha, body = _frames("larva", seconds=0.1)[0]
    grey = img.astype(float).mean(axis=2)
    bg = np.median(grey)
    assert body.body_length == 56.0 and bg < 40  # a 56 px larva on a dark dish
    s = np.linspace(0.72, 0.95, 12) * body.body_length
    p = np.round(body.midline.point(s)).astype(int)
    above = grey[p[:, 1], p[:, 0]] - bg
    head = grey[tuple(np.round(body.midline.point(np.array([0.2 * body.body_length]))[0][::-1]).astype(int))]
    assert np.median(above) < 45 and np.median(above) > 8  # faint (thin, partly covered)
    assert head - bg > 100  # while the body is bright


def test_mottled_floor_is_as_dark_as_the_fish_in_places() -> None:
    img, pose, alpha, _ = _frames("mottled", seconds=0.1)[0]
    grey = img.astype(float).mean(axis=2)
    fish = np.median(grey[alpha > 0.99])
    floor = grey[alpha < 0.01]
    assert np.percentile(floor, 0.5) < fish + 25 and np.median(floor) > fish + 80


def test_dark_shadow_is_darker_than_the_fish() -> None:
    img, pose, alpha, _ = _frames("shadow-dark", seconds=0.1, noise_sigma=0.0)[0]
    ref, *_ = _frames("shadow-dark", seconds=0.1, noise_sigma=0.0, shadow=False)[0]
    grey, grey0 = img.astype(float).mean(axis=2), ref.astype(float).mean(axis=2)
    shadow = (grey0 - grey > 40) & (alpha < 0.01)
    assert shadow.sum() > 50
    assert np.percentile(grey[shadow], 10) < np.median(grey[alpha > 0.99])  # the umbra


def test_keyframe_interval_250(tmp_path: Path) -> None:
    v = generate_fish_video(tmp_path / "k.mp4", **SMALL, seconds=2.0, seed=1, keyframes=250)
    w = generate_fish_video(tmp_path / "d.mp4", **SMALL, seconds=2.0, seed=1)

    def keys(p: Path) -> int:
        with av.open(str(p)) as c:
            return sum(pk.is_keyframe for pk in c.demux(video=0) if pk.size)

    assert keys(v.path) == 1 and keys(w.path) == 2


def test_truth_heading_is_the_spine_not_the_mask() -> None:
    for _, p, _, _ in _frames("turning", seconds=0.3):
        np.testing.assert_allclose(p.m_dir, (p.head - p.center) / np.linalg.norm(p.head - p.center))
