"""Opening, components, Otsu [26], shadow removal, holes and contours on analytic masks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fishmocap.capture.segment import (
    COLOUR_OBJECT,
    COLOUR_SHADOW,
    SegmentError,
    colour_classes,
    estimate_polarity,
    fill_holes,
    find_components,
    mask_contour,
    open_mask,
    otsu_threshold,
    segment_object,
)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a > 0, b > 0
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_opening_removes_salt_keeps_blob(rng: np.random.Generator) -> None:
    m = np.zeros((60, 80), np.uint8)
    m[20:35, 30:50] = 255
    salt = rng.random(m.shape) < 0.02
    noisy = m.copy()
    noisy[salt] = 255
    out = open_mask(noisy, radius=1)
    assert _iou(out, m) > 0.97
    near = cv2.dilate(m, np.ones((3, 3), np.uint8))
    assert not out[near == 0].any()  # only salt touching the blob may stay


def test_components_min_area_and_order() -> None:
    m = np.zeros((50, 50), np.uint8)
    m[5:15, 5:15] = 255  # 100 px
    m[30:36, 30:36] = 255  # 36 px
    m[45, 45] = 255  # 1 px
    labels, comps = find_components(m, min_area=20)
    assert [c.area for c in comps] == [100, 36]
    np.testing.assert_allclose(comps[0].centroid, [9.5, 9.5])
    assert comps[0].bbox == (5, 5, 10, 10)
    assert labels[45, 45] > 0 and labels[45, 45] not in {c.label for c in comps}
    with pytest.raises(SegmentError):
        find_components(m, min_area=0)


def test_otsu_matches_bimodal_truth_and_opencv(rng: np.random.Generator) -> None:
    v = np.concatenate([rng.normal(50, 8, 4000), rng.normal(180, 8, 2000)])
    v = np.clip(v, 0, 255).astype(np.uint8)
    t, eta = otsu_threshold(v)
    # Separated modes: every threshold in the gap is optimal; the middle is taken.
    assert 105 < t < 125 and eta > 0.9
    w = np.concatenate([rng.normal(90, 25, 4000), rng.normal(160, 25, 2000)])
    w = np.clip(w, 0, 255).astype(np.uint8)
    t_cv, _ = cv2.threshold(w.reshape(1, -1), 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    assert abs(otsu_threshold(w)[0] - t_cv) <= 1
    _, eta_one = otsu_threshold(np.clip(rng.normal(120, 10, 5000), 0, 255).astype(np.uint8))
    assert 0.55 < eta_one < 0.72  # one Gaussian: 2/pi


def _disc_scene(rng: np.random.Generator, *, shadow: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g = np.full((100, 120), 200.0)
    disc = np.zeros(g.shape, np.uint8)
    cv2.circle(disc, (55, 50), 18, 255, -1)
    shade = np.zeros(g.shape, np.uint8)
    if shadow:
        cv2.circle(shade, (65, 58), 18, 255, -1)
        g[shade > 0] = 120  # the lighter shadow, cast down-right
    g[disc > 0] = 40
    g += rng.normal(0, 4, g.shape)
    fg = cv2.bitwise_or(disc, shade)  # what background subtraction gives: fish + shadow
    return np.clip(g, 0, 255).astype(np.uint8), disc, fg


@pytest.mark.parametrize("shadow_opt", [True, "auto"])
def test_otsu_drops_a_lighter_shadow(rng: np.random.Generator, shadow_opt: bool | str) -> None:
    gray, disc, fg = _disc_scene(rng, shadow=True)
    assert _iou(fg, disc) < 0.75  # the shadow is a big part of the blob
    m, contrast = segment_object(gray, fg, polarity="dark", support=fg, shadow=shadow_opt)
    assert _iou(m, disc) > 0.95
    assert contrast > 100


def test_shadow_kept_when_removal_off(rng: np.random.Generator) -> None:
    gray, disc, fg = _disc_scene(rng, shadow=True)
    m, _ = segment_object(gray, fg, polarity="dark", support=fg, shadow=False)
    assert _iou(m, fg) > 0.9


def test_auto_keeps_a_small_lighter_fin(rng: np.random.Generator) -> None:
    gray, disc, _ = _disc_scene(rng, shadow=False)
    fin = np.zeros_like(disc)
    cv2.ellipse(fin, (80, 50), (10, 4), 0, 0, 360, 255, -1)
    fin[disc > 0] = 0
    gray[fin > 0] = 110
    fish = cv2.bitwise_or(disc, fin)
    m, _ = segment_object(gray, fish, polarity="dark", support=fish, shadow="auto")
    assert _iou(m, fish) > 0.9


def test_still_parts_recovered_from_a_partial_seed(rng: np.random.Generator) -> None:
    gray, disc, _ = _disc_scene(rng, shadow=False)
    part = np.zeros_like(disc)
    part[30:45, 40:60] = 255
    part &= disc  # only a patch of the fish moved
    m, _ = segment_object(gray, part, polarity="dark")
    assert _iou(m, disc) > 0.95


def test_bright_fish_and_polarity(rng: np.random.Generator) -> None:
    gray, disc, _ = _disc_scene(rng, shadow=False)
    inv = (255 - gray).astype(np.uint8)
    assert estimate_polarity(gray, disc) == "dark"
    assert estimate_polarity(inv, disc) == "bright"
    m, _ = segment_object(inv, disc, polarity="bright")
    assert _iou(m, disc) > 0.95
    with pytest.raises(SegmentError):
        segment_object(inv, disc, polarity="grey")  # type: ignore[arg-type]


def test_empty_seed_gives_empty_mask() -> None:
    m, c = segment_object(np.zeros((10, 10), np.uint8), np.zeros((10, 10), np.uint8), polarity="dark")
    assert not m.any() and c == 0.0


def test_fill_holes() -> None:
    ring = np.zeros((40, 40), np.uint8)
    cv2.circle(ring, (20, 20), 12, 255, -1)
    cv2.circle(ring, (20, 20), 5, 0, -1)
    full = np.zeros_like(ring)
    cv2.circle(full, (20, 20), 12, 255, -1)
    np.testing.assert_array_equal(fill_holes(ring), full)


def test_contour_is_every_boundary_pixel() -> None:
    m = np.zeros((30, 40), np.uint8)
    m[5:15, 10:30] = 255
    c = mask_contour(m)
    assert c is not None and c.dtype == np.float64 and c.shape == (2 * (19 + 9), 2)
    assert c[:, 0].min() == 10 and c[:, 0].max() == 29 and c[:, 1].min() == 5 and c[:, 1].max() == 14
    assert not np.array_equal(c[0], c[-1])
    assert mask_contour(np.zeros((5, 5), np.uint8)) is None


def test_colour_separates_shadow_from_fins() -> None:
    floor = np.zeros((4, 4, 3), np.uint8)
    floor[:] = (190, 176, 153)  # sand
    frame = floor.copy()
    frame[0, 0] = (np.array([190, 176, 153]) * 0.7).astype(np.uint8)  # shadow: same colour, darker
    frame[1, 1] = (110, 120, 135)  # a blue-grey fin over it, about as dark
    frame[2, 2] = (60, 62, 66)  # the body
    cls = colour_classes(frame, floor)
    assert cls[0, 0] == COLOUR_SHADOW and cls[1, 1] == COLOUR_OBJECT and cls[2, 2] == COLOUR_OBJECT
    assert cls[3, 3] == 0
