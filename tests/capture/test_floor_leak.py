"""Issue 12: the tracked region must not grow into a textured floor as dark as the fish.

An orange fish (grey level inside the floor's range) swims over a grey floor with soft
dark blotches (±40 grey levels), a vignette and a ±3 % flicker at 0.7 Hz
(tests/capture/_scenes.py). Before the fix the region grew into the floor's patches and
the capture followed the floor (head error median 57–110 % BL, 40–55 head/tail swaps on
these seeds); a pixel now joins the fish only where it differs from the background model
(in colour), so errors stay small. Seed 3 then kept 8 swaps in its last 9 frames: the
grey-image end contrast, 0.95 as the tail crossed a dark patch, overruled continuity;
now a swap against continuity needs evidence the body's travel does not oppose
(ends.decide_ends). Truth from the generator, errors in body lengths.
"""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.capture.segment import differs_from_background

from ._scenes import blotchy_floor, capture_scene, errors, render_scene, turning


@pytest.mark.parametrize(
    ("seed", "turn"),
    [
        (3, False),  # was 8 swaps: the end contrast over a dark patch against continuity
        (0, True),
    ],
)
def test_orange_fish_over_a_blotchy_floor_is_followed(seed: int, turn: bool) -> None:
    scene = render_scene(seed=seed, seconds=4.0, swim_params=turning() if turn else None)
    e = errors(capture_scene(scene), scene, skip=5)
    assert e["tracked"] >= 0.95
    assert e["swaps"] == 0
    assert e["head50"] < 0.06 and e["tail50"] < 0.02  # was 57-110 % and 11-65 % BL
    assert e["head95"] < 0.15 and e["tail95"] < 0.15


def test_differs_from_background_ignores_the_floor_whatever_its_grey_level() -> None:
    rng = np.random.default_rng(1)
    floor = (blotchy_floor(rng, 160, 120) * 255).astype(np.uint8)
    frame = floor.copy()
    frame[40:60, 50:110] = (219, 107, 26)  # an orange patch, grey ≈ 134: inside the floor's range
    flick = np.clip(frame.astype(np.float32) * 1.03, 0, 255).astype(np.uint8)  # +3 % flicker
    import cv2

    gray = cv2.cvtColor(flick, cv2.COLOR_RGB2GRAY)
    d = differs_from_background(gray, cv2.cvtColor(floor, cv2.COLOR_RGB2GRAY), flick, floor)
    assert d[40:60, 50:110].all()
    outside = np.ones(d.shape, bool)
    outside[40:60, 50:110] = False
    assert d[outside].mean() < 0.01
    # In grey the same floor's dark patches are as dark as the fish: only the model helps.
    g_floor = cv2.cvtColor(floor, cv2.COLOR_RGB2GRAY)
    assert (g_floor < 134).mean() > 0.1
