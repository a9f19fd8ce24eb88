"""The tracker keeps one fish's identity: selection, a bigger mover, loss, re-entry, stops."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fishmocap.capture.track import FishTracker
from fishmocap.errors import NoFishError

H, W = 80, 120


def _frame(rng: np.random.Generator, blobs: list[tuple[float, float, int, int]]) -> tuple:
    """Grey frame and its exact foreground: dark ellipses (cx, cy, a, b) on a noisy floor."""
    g = np.full((H, W), 200.0) + rng.normal(0, 3, (H, W))
    fg = np.zeros((H, W), np.uint8)
    for cx, cy, a, b in blobs:
        cv2.ellipse(fg, (int(round(cx)), int(round(cy))), (a, b), 0, 0, 360, 255, -1)
    g[fg > 0] = 50
    return np.clip(g, 0, 255).astype(np.uint8), fg


def _centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])


def test_selected_small_fish_kept_while_bigger_one_moves(rng: np.random.Generator) -> None:
    tr = FishTracker(min_area=10, select=(30, 40))
    for t in range(20):
        small = (30 + 0.5 * t, 40, 8, 4)
        big = (95, 10 + 3 * t, 14, 7)  # larger, faster, passing nearby
        g, fg = _frame(rng, [small, big])
        res = tr.update(g, fg, t)
        assert res.mask is not None
        np.testing.assert_allclose(_centroid(res.mask), small[:2], atol=1.0)


def test_without_select_the_largest_mover_is_taken(rng: np.random.Generator) -> None:
    tr = FishTracker(min_area=10)
    g, fg = _frame(rng, [(30, 40, 6, 3), (80, 40, 14, 7)])
    res = tr.update(g, fg, 0)
    np.testing.assert_allclose(_centroid(res.mask), [80, 40], atol=1.0)
    assert res.state == "acquired"


def test_select_on_empty_background_names_point_and_frame(rng: np.random.Generator) -> None:
    tr = FishTracker(min_area=10, select=(10, 70))
    g, fg = _frame(rng, [(80, 30, 10, 5)])
    with pytest.raises(NoFishError, match=r"\(10, 70\) in frame 7"):
        tr.update(g, fg, 7)


def test_select_finds_a_still_fish_missing_from_the_foreground(rng: np.random.Generator) -> None:
    tr = FishTracker(min_area=10, select=(60, 40))
    g, _ = _frame(rng, [(60, 40, 12, 5)])
    res = tr.update(g, np.zeros((H, W), np.uint8), 0)  # the background absorbed it
    assert res.mask is not None
    np.testing.assert_allclose(_centroid(res.mask), [60, 40], atol=1.0)


def test_fish_leaves_and_is_reacquired(rng: np.random.Generator) -> None:
    tr = FishTracker(min_area=10)
    states = []
    for t in range(40):
        x = 60 + 6 * t if t < 20 else 180 - 6 * (t - 20)  # right, out of frame, back
        visible = x < W + 10
        blobs = [(x, 40, 9, 4)] if visible else []
        g, fg = _frame(rng, blobs)
        res = tr.update(g, fg, t)
        states.append(res.state)
        if res.mask is not None and 15 < x < W - 15:
            np.testing.assert_allclose(_centroid(res.mask), [x, 40], atol=1.0)
        if x > W + 12:
            assert res.mask is None
    assert "lost" in states
    assert states[-1] == "tracked" and "acquired" in states[1:]


def test_stopped_fish_is_held_without_motion(rng: np.random.Generator) -> None:
    tr = FishTracker(min_area=10)
    for t in range(5):
        g, fg = _frame(rng, [(40 + 2 * t, 40, 10, 5)])
        tr.update(g, fg, t)
    for t in range(5, 30):  # stopped, and the background has absorbed it
        g, _ = _frame(rng, [(48, 40, 10, 5)])
        res = tr.update(g, np.zeros((H, W), np.uint8), t)
        assert res.state == "held" and res.mask is not None
        np.testing.assert_allclose(_centroid(res.mask), [48, 40], atol=1.0)
        assert res.freeze is not None and res.freeze[40, 48] > 0


def test_touching_debris_is_cut_off(rng: np.random.Generator) -> None:
    tr = FishTracker(min_area=10)
    areas = []
    for t in range(12):
        fish = (40 + t, 40, 12, 5)
        blobs = [fish] + ([(62 + t, 40, 9, 9)] if t >= 6 else [])  # debris touching its head
        g, fg = _frame(rng, blobs)
        res = tr.update(g, fg, t)
        assert res.mask is not None
        areas.append(int((res.mask > 0).sum()))
        assert abs(_centroid(res.mask)[0] - fish[0]) < 4.0
    assert max(areas[6:]) < 1.6 * areas[5]


@pytest.mark.parametrize("axes", [(50, 4), (40, 12)])
def test_fast_move_after_acquisition_stays_inside_the_gate(axes: tuple[int, int]) -> None:
    """The next frame's gate is the committed freeze region moved on: it must be the mask
    dilated by the margin of the next frame (after this frame's update), whole. A thin or
    long fish that moves by most of its margin right after acquisition is still tracked,
    and the freeze region is the full dilation of the mask (regression: it was cut to a
    crop sized by the margin before the update)."""
    h, w = 240, 400

    def frame(cy: int) -> tuple[np.ndarray, np.ndarray]:
        g = np.full((h, w), 180, np.uint8)
        cv2.ellipse(g, (150, cy), axes, 0, 0, 360, 40, -1)
        return g, np.where(g < 110, 255, 0).astype(np.uint8)

    move = {(50, 4): 11, (40, 12): 21}[axes]
    tr = FishTracker(min_area=30, shadow=False)
    g, fg = frame(100)
    first = tr.update(g, fg, 0)
    assert first.state == "acquired" and first.freeze is not None
    margin = tr._margin()
    want = cv2.dilate(first.mask, cv2.getStructuringElement(cv2.MORPH_RECT, (2 * margin + 1,) * 2))
    if margin <= 3:
        want = cv2.dilate(first.mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1,) * 2))
    np.testing.assert_array_equal(first.freeze, want)
    g, fg = frame(100 + move)
    res = tr.update(g, fg, 1)
    assert res.state == "tracked" and res.mask is not None
    assert abs(_centroid(res.mask)[1] - (100 + move)) < 1.0


def test_fish_resting_against_a_splash_is_held_where_it_lies(rng: np.random.Generator) -> None:
    # Issue 12 (the tracktor clip, frames 158-177): a fish swims right, then stops against
    # a splash as dark as itself. While the two touch, the tracker holds the fish's last
    # clean shape; moved on at the fish's last velocity for every merged frame, that shape
    # slides off the resting fish (2 px a frame: 69 % of it in the mask at frame 16, 27 %
    # at 19) and the fish was lost in frames 20-29. Where the moved-on shape gives no fish,
    # it is now placed where the cut-back fish lay: never lost, 85 % of it in the mask
    # from frame 20 until the splash goes.
    tr = FishTracker(min_area=10)
    for t in range(34):
        x = 30 + 2 * min(t, 10)
        blobs = [(x, 40, 9, 4)]
        if 10 <= t < 30:
            blobs.append((x + 4, 40 - 4 - 9, 11, 10))  # the splash, touching the fish's side
        g, fg = _frame(rng, blobs)
        res = tr.update(g, fg, t)
        assert res.mask is not None, f"frame {t}: fish lost ({res.state})"
        fish = np.zeros((H, W), np.uint8)
        cv2.ellipse(fish, (x, 40), (9, 4), 0, 0, 360, 255, -1)
        inside = np.count_nonzero(res.mask & fish) / np.count_nonzero(fish)
        assert inside > (0.2 if 15 <= t < 20 else 0.8), f"frame {t}: {inside:.0%} of the fish in the mask"
        assert res.merged == (10 <= t < 30) or t in (10, 30), (t, res.merged)
