"""The capture overlay: the right colours land on the right pixels; banner without a pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fishmocap.motion import FishPose
from fishmocap.render.overlay import COLORS, draw_overlay

BG = 90
POINTS = ("head", "tail", "l_fin", "r_fin", "jun_tl", "jun_tr", "jun_bl", "jun_br")


def fish(cx: float = 100, cy: float = 60, length: float = 120, *, extras: bool = True) -> FishPose:
    """A straight fish heading right (m_dir = +x), so its left side is up (-y)."""
    c = np.array([cx, cy], float)
    m = np.array([1.0, 0.0])
    left = np.array([0.0, -1.0])
    k = length / 120  # all offsets below are for a 120 px fish
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    contour = c + np.outer(60 * k * np.cos(t), m) + np.outer(14 * k * np.sin(t), left)
    return FishPose(
        center=c,
        m_dir=m,
        head=c + 60 * k * m,
        tail=c - 60 * k * m,
        l_fin=c + 20 * k * m + 30 * k * left,
        r_fin=c + 20 * k * m - 30 * k * left,
        jun_tl=c + 30 * k * m + 10 * k * left,
        jun_tr=c + 30 * k * m - 10 * k * left,
        jun_bl=c + 8 * k * m + 10 * k * left,
        jun_br=c + 8 * k * m - 10 * k * left,
        up_axis=c + np.outer([15 * k, 30 * k, 45 * k], m),
        low_axis=c - np.outer([10 * k, 20 * k, 30 * k, 40 * k, 50 * k], m),
        contour=contour,
        smooth_contour=(c + 1.25 * (contour - c)) if extras else None,
        medial_axis=(c + np.outer(np.linspace(60 * k, -60 * k, 121), m)) if extras else None,
    )


def px(img: np.ndarray, p: np.ndarray) -> np.ndarray:
    x, y = np.round(p).astype(int)
    return img[y, x].astype(int)


def close(a: np.ndarray, color: tuple[int, int, int], tol: int = 3) -> bool:
    return bool(np.all(np.abs(a - np.array(color)) <= tol))


@pytest.fixture
def frame() -> np.ndarray:
    return np.full((120, 200, 3), BG, np.uint8)


def test_every_table_point_in_its_own_colour(frame: np.ndarray) -> None:
    pose = fish()
    out = draw_overlay(frame, pose)
    assert out.shape == frame.shape and out.dtype == np.uint8
    assert np.all(frame == BG)  # input untouched
    for name in POINTS:
        assert close(px(out, pose.point(name)), COLORS[name]), name
    assert close(px(out, pose.center), COLORS["center"])
    assert len({COLORS[n] for n in POINTS}) == len(POINTS)  # distinct colours
    assert close(px(out, pose.up_axis[1]), COLORS["up_axis"])
    assert close(px(out, pose.low_axis[2]), COLORS["low_axis"])
    # the medial axis (red) between two low_axis samples, and the m_dir arrow toward the head
    r, g, b = px(out, (pose.low_axis[3] + pose.low_axis[4]) / 2)
    assert r > 200 and g < 80 and b < 80
    assert close(px(out, pose.center + [7, 0]), COLORS["m_dir"], tol=40)
    # the smoothed contour (green) and the raw contour (grey) at their tops (where labels
    # may also go, hence label=False)
    bare = draw_overlay(frame, pose, label=False)
    assert close(px(bare, pose.smooth_contour[50]), COLORS["smooth_contour"], tol=60)
    assert close(px(bare, pose.contour[50]), COLORS["contour"], tol=60)
    far = out[110:, :20]  # nothing drawn far from the fish
    assert np.all(far == BG)


def test_layers_can_be_switched_off(frame: np.ndarray) -> None:
    pose = fish()
    out = draw_overlay(
        frame,
        pose,
        label=False,
        contour=False,
        smooth_contour=False,
        medial_axis=False,
        axis_samples=False,
    )
    assert close(px(out, pose.smooth_contour[50]), (BG, BG, BG), tol=0)
    assert close(px(out, pose.contour[50]), (BG, BG, BG), tol=0)
    assert close(px(out, pose.low_axis[2]), (BG, BG, BG), tol=0)
    assert close(px(out, pose.head), COLORS["head"])  # the Table I points stay


def test_sampled_axis_is_drawn_without_a_dense_one(frame: np.ndarray) -> None:
    pose = fish(extras=False)
    out = draw_overlay(frame, pose)
    r, g, b = px(out, (pose.low_axis[3] + pose.low_axis[4]) / 2)
    assert r > 200 and g < 80 and b < 80


def test_labels_sit_beside_their_points(frame: np.ndarray) -> None:
    pose = fish()
    plain = draw_overlay(frame, pose, label=False)
    labelled = draw_overlay(frame, pose, label=True)
    changed = np.any(labelled != plain, axis=2)
    assert changed.any()
    # "head" is written ahead of the head (to the right, as m_dir points right) in its colour
    hx, hy = np.round(pose.head).astype(int)
    region = labelled[hy - 8 : hy + 9, hx + 3 :].reshape(-1, 3).astype(int)
    assert np.any(np.all(np.abs(region - COLORS["head"]) <= 40, axis=1))
    # "l_fin" above the left fin (the fish's left is up here), not below
    fx, fy = np.round(pose.l_fin).astype(int)
    above = labelled[: fy - 2, fx - 20 : fx + 20].reshape(-1, 3).astype(int)
    assert np.any(np.all(np.abs(above - COLORS["l_fin"]) <= 40, axis=1))


def test_sizes_follow_the_fish(frame: np.ndarray) -> None:
    small = draw_overlay(frame, fish())
    assert not close(px(small, fish().head + [7, 0]), COLORS["head"], tol=30)  # small marker
    big_frame = np.full((1080, 1920, 3), BG, np.uint8)
    pose = fish(960, 540, 900)
    big = draw_overlay(big_frame, pose)
    assert close(px(big, pose.head + [7, 0]), COLORS["head"])  # the marker grew with the fish
    assert close(px(big, pose.head + [0, -7]), COLORS["head"])


def test_scale_enlarges_frame_and_pose(frame: np.ndarray) -> None:
    pose = fish()
    out = draw_overlay(frame, pose, scale=3)
    assert out.shape == (360, 600, 3)
    for name in POINTS:
        assert close(px(out, 3 * pose.point(name)), COLORS[name]), name


def test_grey_and_rgba_frames(frame: np.ndarray) -> None:
    pose = fish()
    grey = draw_overlay(frame[:, :, 0], pose)
    rgba = draw_overlay(np.dstack([frame, np.full(frame.shape[:2], 7, np.uint8)]), pose)
    assert grey.shape == rgba.shape == frame.shape
    np.testing.assert_array_equal(grey, draw_overlay(frame, pose))
    np.testing.assert_array_equal(rgba, draw_overlay(frame, pose))


def test_untracked_frame_gets_a_banner(frame: np.ndarray) -> None:
    out = draw_overlay(frame, None)
    assert out.shape == frame.shape
    top = out[:8].reshape(-1, 3).astype(int)
    reddish = (top[:, 0] > top[:, 1] + 60) & (top[:, 0] > top[:, 2] + 60)
    assert reddish.mean() > 0.5
    assert np.any(np.all(out[:20] > 200, axis=2))  # white text in it
    np.testing.assert_array_equal(out[60:], frame[60:])  # the rest is the frame as it was
    tiny = draw_overlay(np.zeros((70, 148, 3), np.uint8), None)  # fits a 148x70 crop too
    assert tiny.shape == (70, 148, 3) and np.any(tiny[:15, :, 0] > 100)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="expected a uint8 array, got float64"):
        draw_overlay(np.zeros((10, 10, 3)), None)
    with pytest.raises(ValueError, match=r"got \(10, 10, 2\)"):
        draw_overlay(np.zeros((10, 10, 2), np.uint8), None)
    with pytest.raises(ValueError, match="scale"):
        draw_overlay(np.zeros((10, 10, 3), np.uint8), None, scale=0)


def test_real_frame(shared_data: Path, tmp_path: Path) -> None:
    """A real trout frame with a hand-placed pose: every point shows its colour."""
    from fishmocap.io.sources import open_source

    with open_source(shared_data / "video" / "trout.avi") as src:
        img = src.sample_frames(1)[0]
    pose = fish(320, 256, 400)
    out = draw_overlay(img, pose)
    for name in POINTS:
        assert close(px(out, pose.point(name)), COLORS[name]), name
