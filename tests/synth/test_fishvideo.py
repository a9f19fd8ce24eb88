"""The synthetic fish: geometry rules, truth definitions, rendering, video output."""

from __future__ import annotations

from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from fishmocap.motion import FishPose
from fishmocap.synth import (
    FishShape,
    SwimParams,
    generate_fish_video,
    render_fish_frames,
    render_fish_picture,
)
from fishmocap.synth.body import FinState, FishBody, Midline, polygon_moments, truth_pose
from fishmocap.synth.fishvideo import _render
from fishmocap.synth.swim import swim

SMALL = {"width": 384, "height": 224, "fps": 30.0}


def _swim(seed: int, frames: int, **kw: object) -> list[FishBody]:
    rng = np.random.default_rng(seed)
    return list(
        swim(
            rng,
            width=960,
            height=544,
            fps=30.0,
            frames=frames,
            body_length=211.2,
            shape=FishShape.random(rng),
            params=SwimParams(**kw),  # type: ignore[arg-type]
        )
    )


def _polyline_length(p: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def _dist_to_polyline(p: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point (N, 2) to a polyline (M, 2)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    d = p[:, None, :] - a[None]
    t = np.clip(np.einsum("nmk,mk->nm", d, ab) / np.einsum("mk,mk->m", ab, ab), 0.0, 1.0)
    q = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(p[:, None, :] - q, axis=2), axis=1)


@pytest.fixture(scope="module")
def clip() -> list[tuple[np.ndarray, FishPose, np.ndarray, FishBody]]:
    """45 small frames (noise and shadow on), with coverage masks and bodies."""
    return list(_render(**SMALL, seconds=1.5, seed=7))


# --- geometry ------------------------------------------------------------------------


def test_polygon_moments_of_rectangle_are_analytic() -> None:
    rect = np.array([[1.0, 2.0], [7.0, 2.0], [7.0, 4.0], [1.0, 4.0]])
    area, c, cov = polygon_moments(rect[::-1])  # either orientation
    assert area == pytest.approx(12.0)
    np.testing.assert_allclose(c, [4.0, 3.0])
    np.testing.assert_allclose(cov, [[36.0 / 12.0, 0.0], [0.0, 4.0 / 12.0]], atol=1e-12)


def test_midline_is_inextensible_across_frames_and_really_bends() -> None:
    bodies = _swim(3, 240)
    bl = bodies[0].body_length
    lengths = np.array([b.midline.length for b in bodies])
    np.testing.assert_allclose(lengths, bl, rtol=1e-6)
    # The chord head→tail is shorter than the arc in some frames: the body bends.
    chords = np.array([np.linalg.norm(b.midline.nodes[-1] - b.midline.nodes[0]) for b in bodies])
    assert chords.min() < 0.97 * bl
    assert np.all(chords <= bl + 1e-9)


def test_truth_medial_axis_length_is_body_length(clip) -> None:
    bl = clip[0][3].body_length
    lengths = [_polyline_length(p.medial_axis) for _, p, _, _ in clip]
    np.testing.assert_allclose(lengths, bl, rtol=1e-6)
    assert bl == pytest.approx(0.22 * SMALL["width"])


def test_tail_beat_frequency_is_between_2_and_4_hz() -> None:
    bodies = _swim(5, 300)  # 10 s
    sig = []
    for b in bodies:
        n = b.midline.nodes
        hd = n[0] - n[len(n) // 3]
        tl = n[-1] - n[len(n) // 3]
        sig.append(np.arctan2(hd[0] * tl[1] - hd[1] * tl[0], -(hd @ tl)))
    sig = np.asarray(sig) - np.convolve(sig, np.ones(31) / 31, mode="same")
    crossings = np.sum(np.diff(np.sign(sig[15:-15])) != 0)
    hz = crossings / 2.0 / ((len(sig) - 30) / 30.0)
    assert 1.8 <= hz <= 4.2


def test_fish_stays_inside_the_frame_and_travels() -> None:
    for seed in (0, 1, 2):
        bodies = _swim(seed, 600)
        lo = np.min([b.contour.min(axis=0) for b in bodies], axis=0)
        hi = np.max([b.contour.max(axis=0) for b in bodies], axis=0)
        assert lo.min() >= 0.0 and hi[0] <= 959.0 and hi[1] <= 543.0
        heads = np.array([b.midline.nodes[0] for b in bodies])
        # It swims: the head covers several body lengths over 20 s, without jumps.
        assert _polyline_length(heads) > 5 * bodies[0].body_length
        assert np.max(np.linalg.norm(np.diff(heads, axis=0), axis=1)) < 0.15 * 211.2


def test_contour_is_a_simple_polygon_matching_its_parts() -> None:
    """The union outline's shoelace area equals the rasterised union of the parts."""
    ss = 4
    for b in _swim(11, 60)[::6]:
        lo = np.floor(b.contour.min(axis=0)) - 4
        size = (np.ceil(b.contour.max(axis=0) - lo) + 8).astype(int)
        m_union = np.zeros((size[1] * ss, size[0] * ss), np.uint8)
        m_parts = np.zeros_like(m_union)

        def fx(p: np.ndarray, lo: np.ndarray = lo) -> np.ndarray:
            return np.round(((p - lo) * ss) * 16).astype(np.int32)

        cv2.fillPoly(m_union, [fx(b.contour)], 1, cv2.LINE_8, 4)
        for poly in (b.trunk, b.caudal, b.fins["l"], b.fins["r"]):
            cv2.fillPoly(m_parts, [fx(poly)], 1, cv2.LINE_8, 4)
        area, _, _ = polygon_moments(b.contour)
        assert m_union.sum() / ss**2 == pytest.approx(area, rel=0.02)
        inter = np.logical_and(m_union, m_parts).sum()
        union = np.logical_or(m_union, m_parts).sum()
        assert inter / union > 0.99


# --- truth definitions ---------------------------------------------------------------


def test_truth_points_lie_in_the_rendered_silhouette(clip) -> None:
    for image, pose, alpha, body in clip[::5]:
        sil = alpha > 0.3
        # Midline samples before the caudal notch are inside; those behind it lie in the
        # notch (the midline ends at the fork tips' midpoint, outside the fin).
        before_notch = (1.0 - body.shape.notch_depth - 0.01) * body.body_length
        low = [q for q in pose.low_axis if _arc_of(pose.medial_axis, q) < before_notch]
        assert len(low) >= 12
        inner = [pose.center, *pose.up_axis, *low]
        edge = [pose.head, pose.l_fin, pose.r_fin, pose.jun_tl, pose.jun_tr]
        edge += [pose.jun_bl, pose.jun_br, *body.fork_tips]
        for p in inner:
            x, y = np.round(p).astype(int)
            assert sil[y, x], p
        # On the outline (sharp fork tips render faintly): within a pixel of any coverage.
        touched = cv2.dilate((alpha > 0.05).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        for p in edge:
            x, y = np.round(p).astype(int)
            assert touched[y, x], p
        # The tail is the fork tips' midpoint, in the notch; the fork tips are on it.
        np.testing.assert_allclose(pose.tail, body.fork_tips.mean(axis=0))
        # The analytic contour matches the rendered coverage.
        truth = np.zeros(sil.shape, np.uint8)
        cv2.fillPoly(truth, [np.round(pose.contour * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
        iou = np.logical_and(truth, sil).sum() / np.logical_or(truth, sil).sum()
        assert iou > 0.9
        # In the video pixels themselves the fish is darker than the floor around it.
        grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(float)
        ring = (cv2.dilate(truth, np.ones((25, 25), np.uint8)) > 0) & ~(
            cv2.dilate(truth, np.ones((13, 13), np.uint8)) > 0
        )
        assert grey[truth > 0].mean() < 0.7 * grey[ring].mean()


def test_fins_stand_out_of_the_body() -> None:
    for b in _swim(2, 90)[::3]:
        for key in ("l", "r"):
            tip = b.fin_tips[key]
            s, q = b.midline.project(tip)
            half = b.shape.body_half_width(np.array([s / b.body_length]))[0] * b.body_length
            assert np.linalg.norm(tip - q) > 1.4 * half
        pose = truth_pose(b)
        ml = pose.medial_axis
        d = _dist_to_polyline(np.vstack([pose.l_fin, pose.r_fin, pose.jun_tl, pose.jun_br]), ml)
        assert d[0] > 1.25 * d[2] and d[1] > 1.25 * d[3]


def test_left_right_front_back_conventions(clip) -> None:
    for _, p, _, _ in clip:
        left = np.array([p.m_dir[1], -p.m_dir[0]])
        # Fin tips stand out far enough to be on their side of the whole fish.
        assert np.dot(p.l_fin - p.center, left) > 0 > np.dot(p.r_fin - p.center, left)
        # m_dir is the spine's heading: centre -> snout (a bent tail may lie ahead of
        # the centre along it, so only the head's side is a convention).
        np.testing.assert_allclose(p.m_dir, (p.head - p.center) / np.linalg.norm(p.head - p.center))
        # Junctions: on their side of the midline where they attach (local head direction).
        for name, sign in (("jun_tl", 1), ("jun_bl", 1), ("jun_tr", -1), ("jun_br", -1)):
            assert sign * _local_side(p.medial_axis, getattr(p, name)) > 0, name
        # Front junctions are nearer the head than back ones (along the midline).
        ml = p.medial_axis
        s = [_arc_of(ml, q) for q in (p.jun_tl, p.jun_bl, p.jun_tr, p.jun_br)]
        assert s[0] < s[1] and s[2] < s[3]


def _local_side(line: np.ndarray, p: np.ndarray) -> float:
    """Signed offset of ``p`` toward the fish's left at the nearest midline node."""
    k = int(np.clip(np.argmin(np.linalg.norm(line - p, axis=1)), 0, len(line) - 2))
    head_dir = line[k] - line[k + 1]
    left = np.array([head_dir[1], -head_dir[0]]) / np.linalg.norm(head_dir)
    return float(np.dot(p - line[k], left))


def _arc_of(line: np.ndarray, p: np.ndarray) -> float:
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    k = int(np.argmin(np.linalg.norm(line - p, axis=1)))
    return float(np.sum(seg[:k]))


def test_picture_head_up_has_left_fin_on_image_left() -> None:
    pic, pose = render_fish_picture(size=256, seed=1, angle=-90.0)
    assert pose.head[1] < pose.tail[1]  # head up
    assert pose.l_fin[0] < pose.center[0] < pose.r_fin[0]
    np.testing.assert_allclose(pose.m_dir, [0.0, -1.0], atol=1e-9)  # straight: along the spine


def test_axis_samples_are_spaced_along_the_midline(clip) -> None:
    _, p, _, _ = clip[10]
    ml = p.medial_axis
    s_c = _arc_of(ml, p.center)
    s_up = np.array([_arc_of(ml, q) for q in p.up_axis])
    s_low = np.array([_arc_of(ml, q) for q in p.low_axis])
    bl = _polyline_length(ml)
    ds = bl / (len(ml) - 1)
    np.testing.assert_allclose(s_up, s_c * (1 - np.arange(1, 4) / 4), atol=1.5 * ds)
    np.testing.assert_allclose(s_low, s_c + (bl - s_c) * np.arange(1, 16) / 16, atol=1.5 * ds)
    assert np.all(_dist_to_polyline(np.vstack([p.up_axis, p.low_axis, p.center[None]]), ml) < 1e-6)


def test_center_is_the_silhouette_barycentre_on_the_midline(clip) -> None:
    _, p, alpha, _ = clip[20]
    ys, xs = np.nonzero(alpha > 0.5)
    bary = np.array([xs.mean(), ys.mean()])
    # Projected onto the midline, the pixel barycentre lands on the truth centre.
    ml = p.medial_axis
    d = np.linalg.norm(ml - bary, axis=1)
    assert np.linalg.norm(ml[np.argmin(d)] - p.center) < 1.5
    # m_dir is the heading from the spine (centre -> snout), not the pixels' major axis
    # (the capture's computation): the two agree for a nearly straight fish only.
    np.testing.assert_allclose(p.m_dir, (p.head - p.center) / np.linalg.norm(p.head - p.center))
    angles = []
    for _, q, a, _ in clip:
        ys, xs = np.nonzero(a > 0.5)
        w, v = np.linalg.eigh(np.cov(np.vstack([xs, ys])))
        angles.append(np.degrees(np.arccos(min(1.0, abs(float(v[:, np.argmax(w)] @ q.m_dir))))))
    # The swimming wave yaws the head: the two differ by ~28 deg in the median here.
    assert max(angles) > 5.0


# --- determinism and output ----------------------------------------------------------


def test_same_seed_same_frames_and_truth() -> None:
    a = list(render_fish_frames(**SMALL, seconds=0.2, seed=4))
    b = list(render_fish_frames(**SMALL, seconds=0.2, seed=4))
    c = list(render_fish_frames(**SMALL, seconds=0.2, seed=5))
    for (ia, pa), (ib, pb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(ia, ib)
        np.testing.assert_array_equal(pa.contour, pb.contour)
    assert not np.array_equal(a[0][0], c[0][0])


def test_picture_is_rgba_with_transparent_background() -> None:
    pic, pose = render_fish_picture(size=200, seed=3, angle=30.0, bend=1.0)
    assert pic.shape == (200, 200, 4) and pic.dtype == np.uint8
    assert pic[0, 0, 3] == 0 and pic[-1, -1, 3] == 0
    x, y = np.round(pose.center).astype(int)
    assert pic[y, x, 3] == 255
    assert _polyline_length(pose.medial_axis) == pytest.approx(0.7 * 200, rel=1e-6)
    with pytest.raises(ValueError, match="body_length"):
        render_fish_picture(size=100, body_length=99.0)


def test_video_file_decodes_with_right_count_size_and_truth(tmp_path: Path) -> None:
    out = tmp_path / "fish.mp4"
    video = generate_fish_video(out, **SMALL, seconds=1.0, seed=2)
    assert video.path == out and out.is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["fish.mp4"]  # no temp files left
    with av.open(str(out)) as c:
        s = c.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(s)]
        assert s.codec_context.name == "h264"
        assert s.codec_context.pix_fmt == "yuv420p"
    assert len(frames) == 30 and frames[0].shape == (224, 384, 3)
    t = video.truth
    assert len(t.frames) == 30 and t.source.frame_count == 30
    assert [f.index for f in t.frames] == list(range(30))
    np.testing.assert_allclose([f.time for f in t.frames], np.arange(30) / 30.0)
    assert t.tracked_fraction == 1.0 and video.body_length == pytest.approx(0.22 * 384)
    # The encoded frame matches the rendered one (lossy, but close).
    first, _ = next(render_fish_frames(**SMALL, seconds=1.0, seed=2))
    assert np.abs(frames[0].astype(float) - first).mean() < 4.0


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"width": 385}, "width"),
        ({"fps": 0.0}, "fps"),
        ({"seconds": -1.0}, "seconds"),
        ({"body_length": 500.0}, "body_length"),
        ({"u_num": 0}, "u_num"),
    ],
)
def test_bad_options_raise_one_line_errors(kw: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match) as e:
        next(render_fish_frames(**{**SMALL, **kw}))
    assert "\n" not in str(e.value)


def test_missing_output_folder(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        generate_fish_video(tmp_path / "nope" / "f.mp4", **SMALL, seconds=0.1)


def test_fin_state_moves_the_tip() -> None:
    ml = Midline.from_curvature(np.zeros(100), 2.0, origin=np.zeros(2), theta0=0.0)
    a = FishBody.build(ml, FishShape(), left_fin=FinState(0.7, 0.15), right_fin=FinState(0.7, 0.15))
    b = FishBody.build(ml, FishShape(), left_fin=FinState(1.3, 0.15), right_fin=FinState(0.7, 0.15))
    # Straight fish along +x (head at x=0, tail toward +x): left normal is +y.
    assert a.fin_tips["l"][1] > 0 > a.fin_tips["r"][1]
    assert b.fin_tips["l"][1] > a.fin_tips["l"][1]  # opened wider: further out
    np.testing.assert_allclose(a.fin_tips["r"], b.fin_tips["r"])
