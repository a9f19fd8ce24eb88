"""Framing (issue 14): ``--fit`` and the follow camera.

Truth: a small character (96 × 64 world units in a 960 × 544 world, as the twemoji shark
is drawn today) swims across the whole tank with a tail beat, a turn and per-frame
jitter of a captured pose. The follow camera must keep its bounding box inside the frame
on every frame, make its length 0.6 of the width, and move smoothly: its acceleration a
small fraction of the character's own (the jitter and the beat are not followed).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fishmocap.animation import Animation
from fishmocap.errors import FishmocapError
from fishmocap.render.animate import render_animation
from fishmocap.render.camera import MARGIN, FitSpec, _principal_length, frame_camera, parse_fit
from tests.render.test_gl import grid_picture_model, quadrant_texture

WORLD = (960.0, 544.0)
FPS = 60.0


def crossing(model, seconds: float = 8.0, seed: int = 0) -> Animation:
    """The character crosses the tank left to right, turns and swims back up-left."""
    rng = np.random.default_rng(seed)
    rest = model.vertices[:, :2].astype(np.float64)
    c = rest.mean(axis=0)
    length = float(np.ptp(rest[:, 0]))
    u = (rest[:, 0] - rest[:, 0].min()) / length
    n = int(seconds * FPS)
    t = np.arange(n) / FPS
    # path: x from 60 to 900 in the first 5 s, then a turn and back to the upper left
    s = np.clip(t / 5.0, 0, 1)
    x = 60 + 840 * (3 * s**2 - 2 * s**3)
    y = 300 + 150 * np.sin(np.pi * s)
    back = np.clip((t - 5.0) / 3.0, 0, 1)
    x = x - 500 * back
    y = y - 200 * back
    heading = np.unwrap(np.arctan2(np.gradient(y), np.gradient(x) + 1e-9))
    out = np.empty((n, rest.shape[0], 2), np.float32)
    for k in range(n):
        p = rest - c
        p[:, 1] += 0.15 * length * (1 - u) ** 2 * np.sin(2 * np.pi * (1.2 * u - 3.0 * t[k]))
        th = heading[k] + np.pi  # the head is the model's +x; it swims along -x locally
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        jitter = rng.normal(0, 2.0, 2)  # a captured pose's per-frame noise, world px
        out[k] = p @ rot.T + (x[k], y[k]) + jitter
    return Animation(
        fps=FPS,
        times=t,
        source_index=t * 30.0,
        vertices=out,
        controls={},
        tracked=np.ones(n, bool),
        world_size=WORLD,
        scale_k=1.0,
    )


@pytest.fixture(scope="module")
def case():
    model = grid_picture_model(quadrant_texture(h=32, w=96), n=6)  # a fish's 3:1
    return model, crossing(model)


def _view_boxes(anim: Animation, cam) -> tuple[np.ndarray, np.ndarray]:
    v = np.stack([cam.apply(i, anim.vertices[i]) for i in range(anim.n_frames)])
    return v.min(axis=1), v.max(axis=1)


def test_follow_keeps_the_character_in_the_frame_at_the_chosen_size(case) -> None:
    _, anim = case
    cam = frame_camera(anim.vertices, world_size=WORLD, fps=FPS, fit="follow")
    lo, hi = _view_boxes(anim, cam)
    m = MARGIN * np.asarray(WORLD)
    assert np.all(lo >= m - 1e-3) and np.all(hi <= np.asarray(WORLD) - m + 1e-3)
    # its length ≈ 0.6 of the width (in frames where it swims along x it spans that much)
    # its length is 0.6 of the width, except while it heads up or down, where the camera
    # zooms out just enough; it never zooms in past that
    length = _principal_length(anim.vertices)
    assert 96 < length < 110  # the beat bends it a little
    assert np.median(cam.zoom) * length == pytest.approx(0.6 * WORLD[0], rel=0.06)
    assert cam.zoom.max() * length <= 0.6 * WORLD[0] * (1 + 1e-9)
    assert cam.zoom.min() * length > 0.4 * WORLD[0]


def test_follow_camera_is_smooth(case) -> None:
    _, anim = case
    cam = frame_camera(anim.vertices, world_size=WORLD, fps=FPS, fit="follow")
    raw = (anim.vertices.min(axis=1) + anim.vertices.max(axis=1)) / 2.0
    acc_cam = np.linalg.norm(np.diff(cam.centre, 2, axis=0), axis=1) * cam.zoom[1:-1]
    acc_raw = np.linalg.norm(np.diff(raw, 2, axis=0), axis=1) * cam.zoom[1:-1]
    # on screen: the camera's jerk is a small share of what following the box would give
    assert np.percentile(acc_cam, 95) < 0.05 * np.percentile(acc_raw, 95)
    assert acc_cam.max() < 0.15 * acc_raw.max()
    assert acc_cam.max() < 1.0  # view px per frame², at 60 fps: no visible jolt
    # the zoom changes slowly: a point at the frame's edge (480 px out) moves < 2.5 px a
    # frame from the zoom, and < 0.5 px/frame² of acceleration
    dz = np.diff(np.log(cam.zoom))
    assert 480 * np.abs(dz).max() < 2.5 and 480 * np.abs(np.diff(dz)).max() < 0.5


def test_fit_all_and_none(case) -> None:
    _, anim = case
    none = frame_camera(anim.vertices, world_size=WORLD, fps=FPS, fit="none")
    assert none.is_identity and np.array_equal(none.apply(3, anim.vertices[3]), anim.vertices[3])
    still = frame_camera(anim.vertices, world_size=WORLD, fps=FPS, fit="all")
    assert np.ptp(still.centre, axis=0).max() == 0.0 and np.ptp(still.zoom) == 0.0
    lo, hi = _view_boxes(anim, still)
    m = MARGIN * np.asarray(WORLD)
    assert np.all(lo.min(axis=0) >= m - 1e-3) and np.all(hi.max(axis=0) <= np.asarray(WORLD) - m + 1e-3)
    # the path fills the frame on its tighter side
    span = (hi.max(axis=0) - lo.min(axis=0)) / (np.asarray(WORLD) * (1 - 2 * MARGIN))
    assert span.max() == pytest.approx(1.0, abs=1e-6)


def test_parse_fit() -> None:
    assert parse_fit(None) == FitSpec("follow", 0.6)
    assert parse_fit("follow:0.4") == FitSpec("follow", 0.4) == parse_fit("0.4")
    assert parse_fit("ALL").mode == "all" and parse_fit("none").mode == "none"
    for bad in ("zoom", "1.5", "0", "follow:x"):
        with pytest.raises(FishmocapError, match="--fit"):
            parse_fit(bad)


def test_rendered_character_fills_the_chosen_share(tmp_path, case) -> None:
    """A rendered video's frame: the opaque pixels' extent, default against ``none``."""
    model, anim = case
    widths = {}
    for fit in (None, "none"):
        out = tmp_path / f"{fit}"
        render_animation(
            model, anim, out, size=(480, 272), background="none", progress=False, fps=10, fit=fit
        )
        frame = cv2.imread(str(out / "frame_00025.png"), cv2.IMREAD_UNCHANGED)  # at 2.5 s: heading along x
        ys, xs = np.nonzero(frame[:, :, 3] > 0)
        widths[fit] = xs.max() - xs.min()
        assert xs.min() > 0 and ys.min() > 0 and xs.max() < 479 and ys.max() < 271
    assert widths["none"] < 0.12 * 480  # the character is lost in the frame today
    assert widths[None] > 0.45 * 480


def test_a_vertex_torn_away_for_a_frame_is_not_followed(case) -> None:
    """One output frame with a vertex flung across the tank (the fold guard's spikes,
    docs/animators.md) must not zoom the whole clip out."""
    _, anim = case
    torn = anim.vertices.copy()
    torn[100, 7] += (700.0, 400.0)
    clean = frame_camera(anim.vertices, world_size=WORLD, fps=FPS)
    cam = frame_camera(torn, world_size=WORLD, fps=FPS)
    # (the clip's length, a median over frames, moves by a hair)
    np.testing.assert_allclose(cam.zoom, clean.zoom, rtol=5e-3)
    np.testing.assert_allclose(cam.centre, clean.centre, atol=0.5)
