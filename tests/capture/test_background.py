"""Background subtractors against scenes with known foreground."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fishmocap.capture.background import (
    BACKGROUND_METHODS,
    BackgroundError,
    MedianBackground,
    ViBeBackground,
    make_background,
    median_image,
    seed_image,
    stack_median,
)

H, W, SIDE = 72, 96, 14


def _scene(rng: np.random.Generator, n: int = 24, *, speed: int = 3) -> tuple[list, list]:
    """A static noisy background with one dark square moving right; frames and truths."""
    base = 150 + 20 * np.sin(np.arange(W) / 9.0)[None, :] * np.ones((H, 1))
    frames, truths = [], []
    for t in range(n):
        f = base + rng.normal(0, 4, (H, W))
        x = 5 + speed * t
        f[30 : 30 + SIDE, x : x + SIDE] = 60 + rng.normal(0, 4, (SIDE, SIDE))
        m = np.zeros((H, W), bool)
        m[30 : 30 + SIDE, x : x + SIDE] = True
        frames.append(np.clip(f, 0, 255).astype(np.uint8))
        truths.append(m)
    return frames, truths


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


@pytest.mark.parametrize("name", sorted(BACKGROUND_METHODS))
def test_moving_square_found_and_background_quiet(name: str, rng: np.random.Generator) -> None:
    frames, truths = _scene(rng)
    bg = make_background(name)
    bg.seed(frames[::3])  # median of frames spread through the "file"
    ious, false = [], []
    for f, t in zip(frames, truths, strict=True):
        fg = bg.apply(f)
        assert fg.dtype == np.uint8 and set(np.unique(fg)) <= {0, 255}
        ious.append(_iou(fg > 0, t))
        false.append(float(((fg > 0) & ~t).mean()))
    assert np.median(ious) > (0.85 if name == "mog2" else 0.95)
    assert np.median(false) < 0.01  # raw mask, before any opening


def test_vibe_seeded_by_median_has_no_ghost(rng: np.random.Generator) -> None:
    frames, truths = _scene(rng)
    ghost_zone = truths[0] & ~truths[-1]
    seeded = ViBeBackground()
    seeded.seed(frames[::3])
    first_only = ViBeBackground()
    first_only.seed(frames[:1])  # the square is in the model: a ghost where it started
    for f in frames:
        a, b = seeded.apply(f), first_only.apply(f)
    assert (a[ghost_zone] > 0).mean() < 0.05
    assert (b[ghost_zone] > 0).mean() > 0.5  # the failure the median seed avoids


def test_vibe_absorbs_a_ghost_by_propagation(rng: np.random.Generator) -> None:
    # [23]: a ghost is eaten from its border by spatial propagation.
    frames, _ = _scene(rng, n=2, speed=40)
    vibe = ViBeBackground(subsampling=2)
    vibe.seed(frames[:1])
    clean = frames[1].copy()
    clean[30 : 30 + SIDE, 45 : 45 + SIDE] = frames[1][30 : 30 + SIDE, 0:SIDE]  # no square
    start = int((vibe.apply(clean) > 0).sum())
    for _ in range(60):
        end = int((vibe.apply(clean) > 0).sum())
    assert start > 0.8 * SIDE * SIDE
    assert end < 0.3 * start


@pytest.mark.parametrize("name", ["vibe", "median"])
def test_freeze_keeps_a_stopped_object(name: str, rng: np.random.Generator) -> None:
    frames, truths = _scene(rng)
    empty = median_image(frames[::3])  # the moving square is not in the median
    opts = {"subsampling": 1} if name == "vibe" else {"rate": 10}
    kept, free = make_background(name, **opts), make_background(name, **opts)
    kept.seed([empty])
    free.seed([empty])
    freeze = truths[0].astype(np.uint8) * 255
    # Real edges are soft; ViBe absorbs a stopped object from its blurred border inward.
    still = cv2.GaussianBlur(frames[0], (0, 0), 3)
    for _ in range(60):
        a = kept.apply(still, freeze=freeze)
        b = free.apply(still)
    assert _iou(a > 0, truths[0]) > 0.9
    assert (b[truths[0]] > 0).mean() < 0.6  # absorbed without the freeze


def test_vibe_is_reproducible(rng: np.random.Generator) -> None:
    frames, _ = _scene(rng)
    out = []
    for _ in range(2):
        v = ViBeBackground(random_seed=7)
        v.seed(frames[::3])
        out.append([v.apply(f) for f in frames])
    assert all(np.array_equal(a, b) for a, b in zip(*out, strict=True))


def test_unseeded_model_seeds_from_first_frame(rng: np.random.Generator) -> None:
    frames, _ = _scene(rng, n=1)
    for name in BACKGROUND_METHODS:
        bg = make_background(name)
        assert not bg.seeded
        fg = bg.apply(frames[0])
        assert bg.seeded and (fg > 0).mean() < 0.02


def test_bad_input_and_options() -> None:
    with pytest.raises(BackgroundError, match="unknown method 'nope'"):
        make_background("nope")
    with pytest.raises(BackgroundError, match="radius"):
        make_background("vibe", radius=0)
    with pytest.raises(BackgroundError, match="invalid options"):
        make_background("median", bogus=1)
    bg = make_background("median")
    with pytest.raises(BackgroundError, match="grey"):
        bg.apply(np.zeros((4, 4, 3), np.uint8))
    bg.seed([np.zeros((8, 8), np.uint8)])
    with pytest.raises(BackgroundError, match="shape"):
        bg.apply(np.zeros((9, 8), np.uint8))
    with pytest.raises(BackgroundError, match="at least one frame"):
        median_image([])


def test_stack_median_matches_numpy(rng: np.random.Generator) -> None:
    for n in (1, 2, 3, 4, 7, 15, 16, 32):
        for shape in ((5, 7), (4, 6, 3)):
            frames = [rng.integers(0, 256, shape).astype(np.uint8) for _ in range(n)]
            want = np.median(np.stack(frames), axis=0).round().astype(np.uint8)
            np.testing.assert_array_equal(stack_median(frames), want)


def test_median_update_steps_toward_the_frame() -> None:
    bg = np.full((4, 5), 100, np.uint8)
    m = MedianBackground(threshold=25, rate=3)
    m.seed([bg])
    frame = np.array([[100, 101, 90, 200, 0]] * 4, np.uint8)
    freeze = np.zeros_like(bg)
    freeze[0] = 255
    fg = m.apply(frame, freeze=freeze)
    np.testing.assert_array_equal(fg[1], [0, 0, 0, 255, 255])
    np.testing.assert_array_equal(m.background_image()[1], [100, 101, 97, 103, 97])
    np.testing.assert_array_equal(m.background_image()[0], bg[0])  # frozen: not updated


def _slow_fish(
    rng: np.random.Generator, *, fish: float, floor: float, n: int = 15
) -> tuple[list, np.ndarray, np.ndarray]:
    """A textured floor with a fish-like bar (body and a paler fin beside it) that covers
    its middle in most of the seed frames (a slow fish in a short clip): frames, the
    floor, and where the plain median holds the fish while the floor shows in at least a
    quarter of the frames (where it never shows, nothing can tell it)."""
    yy, xx = np.mgrid[0:H, 0:W]
    ground = floor + 18 * np.sin(xx / 5.0) * np.cos(yy / 7.0)  # pebble-like texture, +-18
    frames, covered = [], np.zeros((H, W), int)
    for t in range(n):
        f = ground + rng.normal(0, 2, (H, W))
        x = 4 + 3 * t  # 3 px a frame: a 30 px bar covers its middle in up to 10 frames
        body = (yy >= 28) & (yy < 40) & (xx >= x) & (xx < x + 30)
        fin = (yy >= 40) & (yy < 46) & (xx >= x + 6) & (xx < x + 24)
        f[body] = fish + rng.normal(0, 3, body.sum())
        f[fin] = 0.5 * (fish + floor)
        covered += body | fin
        frames.append(np.clip(f, 0, 255).astype(np.uint8))
    return frames, ground, (covered > n // 2) & (covered <= n - 4)


@pytest.mark.parametrize(("fish", "floor"), [(50.0, 170.0), (210.0, 40.0)])  # dark fish / bright larva
def test_seed_image_has_no_ghost_where_the_fish_covered_most_frames(
    rng: np.random.Generator, fish: float, floor: float
) -> None:
    frames, ground, ghost = _slow_fish(rng, fish=fish, floor=floor)
    assert ghost.sum() > 250
    med = median_image(frames)
    # The plain median holds the fish there (the failure seed_image removes) ...
    assert np.median(np.abs(med[ghost] - ground[ghost])) > 50
    got, _ = seed_image(frames)
    # ... the seed has the floor, texture and all, whatever the fish's polarity.
    assert np.percentile(np.abs(got[ghost].astype(float) - ground[ghost]), 95) < 8
    # Elsewhere it is the median, untouched.
    clean = ~ghost & (np.abs(med - ground) < 8)
    np.testing.assert_array_equal(got[clean], med[clean])


def test_seed_image_colour_follows_the_grey_decision(rng: np.random.Generator) -> None:
    frames, ground, ghost = _slow_fish(rng, fish=50.0, floor=170.0)
    tint = np.array([1.0, 0.8, 0.6])
    colour = [np.clip(f[..., None] * tint, 0, 255).astype(np.uint8) for f in frames]
    grey, rgb = seed_image(frames, colour=colour)
    assert rgb is not None and rgb.shape == (H, W, 3)
    want = ground[..., None] * tint
    assert np.percentile(np.abs(rgb[ghost].astype(float) - want[ghost]), 95) < 8
    np.testing.assert_array_equal(seed_image(frames[:2], colour=colour[:2])[0], median_image(frames[:2]))
    with pytest.raises(BackgroundError, match="as many colour frames"):
        seed_image(frames, colour=colour[:3])
