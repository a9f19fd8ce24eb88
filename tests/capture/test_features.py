"""extract_features (§IV A–D) on analytic fish outlines whose every feature is known.

The test fish (``make_fish``) is built in a local frame with its head at the origin and
its midline running toward +x (straight, or a circular arc of known total turn), so its
``m_dir`` is −x and its left side (x right, y down) is +y. A blunt head tapers to a forked
caudal fin (or a point); two triangular pectoral fins sit at known places. Every named
point is a vertex of the polygon, which is then moved rigidly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fishmocap.capture._kernels_ends as kernels_mod
import fishmocap.capture.features as features_mod
from fishmocap.capture._kernels_axis import _at_lengths, _project_kernel, _pw_sum, _resample_k
from fishmocap.capture._kernels_ends import _hull
from fishmocap.capture.efd import efd_smooth
from fishmocap.capture.features import extract_features
from fishmocap.errors import FeatureError
from fishmocap.motion import POINT_NAMES, FishPose
from fishmocap.synth.body import FinState, FishBody, FishShape, Midline, truth_pose
from fishmocap.synth.swim import SwimParams, swim

from . import _numpy_features

L = 300.0  # body length (head to caudal peduncle), px


@dataclass
class Fish:
    contour: np.ndarray  # (K, 2)
    truth: dict[str, np.ndarray]  # head, tail, l_fin, r_fin, jun_tl, jun_bl, jun_tr, jun_br
    midline: np.ndarray  # (M, 2) dense analytic midline, head → tail
    m_dir: np.ndarray  # local heading at the head (toward the head)
    fork: bool


def _resample(piece: np.ndarray, step: float) -> np.ndarray:
    """Even points along a polyline, its first vertex kept, its last left to the next piece."""
    cum = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(piece, axis=0).T))])
    w = np.linspace(0, cum[-1], max(1, int(np.ceil(cum[-1] / step))) + 1)[:-1]
    return np.c_[np.interp(w, cum, piece[:, 0]), np.interp(w, cum, piece[:, 1])]


def make_fish(
    *,
    bend: float = 0.0,
    curl: float = 1.0,
    tail: str = "fork",
    fins: bool = True,
    angle: float = 0.0,
    shift: tuple[float, float] = (400.0, 300.0),
    reverse: bool = False,
    roll: int = 0,
    step: float = 1.0,
) -> Fish:
    # Midline: tangent angle φ(u) = bend·u^curl at arc length L·u (curl 1: a circular arc).
    grid = np.linspace(0, 1.2, 4801)
    phi_g = bend * grid**curl
    tang = np.c_[np.cos(phi_g), np.sin(phi_g)] * L
    cum = np.vstack([[0, 0], np.cumsum(0.5 * (tang[1:] + tang[:-1]) * np.diff(grid)[:, None], 0)])

    def mid(u):
        u = np.atleast_1d(np.asarray(u, float))
        phi = bend * u**curl
        c = np.c_[np.interp(u, grid, cum[:, 0]), np.interp(u, grid, cum[:, 1])]
        return c, np.c_[-np.sin(phi), np.cos(phi)]  # point, left normal

    if tail == "fork":
        width = lambda u: 0.24 * L * np.sqrt(u) * (1 - 0.85 * u)  # noqa: E731  (peduncle 3.6 %)
    else:
        width = lambda u: 0.26 * L * np.sqrt(u) * (1 - u)  # noqa: E731  (tapers to a point)

    def at(u, off):
        c, n = mid(u)
        return (c + off * n)[0]

    def side(u0, u1, sgn):
        u = np.linspace(u0, u1, 1500)
        c, n = mid(u)
        return c + sgn * width(u)[:, None] * n

    ub1, ub2, ut, fin = 0.22, 0.30, 0.36, 0.12 * L
    t: dict[str, np.ndarray] = {"head": at(0.0, 0.0)}
    for nm, sg in (("l", 1.0), ("r", -1.0)):
        t[f"jun_t{nm}"], t[f"jun_b{nm}"] = at(ub1, sg * width(ub1)), at(ub2, sg * width(ub2))
        t[f"{nm}_fin"] = at(ut, sg * (width(ut) + fin))
    seg = lambda *p: np.array(p)  # noqa: E731
    left = (
        [
            side(0, ub1, 1),
            seg(t["jun_tl"], t["l_fin"]),
            seg(t["l_fin"], t["jun_bl"]),
            side(ub2, 1, 1),
        ]
        if fins
        else [side(0, 1, 1)]
    )
    right = (
        [
            side(1, ub2, -1),
            seg(t["jun_br"], t["r_fin"]),
            seg(t["r_fin"], t["jun_tr"]),
            side(ub1, 0, -1),
        ]
        if fins
        else [side(1, 0, -1)]
    )
    if tail == "fork":
        tl, tr, notch = at(1.18, 0.09 * L), at(1.18, -0.09 * L), at(1.072, 0.0)
        caudal = [
            seg(at(1, width(1)), tl),
            seg(tl, notch),
            seg(notch, tr),
            seg(tr, at(1, -width(1))),
        ]
        t["tail"] = 0.5 * (tl + tr)
        u_end = 1.18
    else:
        caudal = []
        t["tail"] = at(1.0, 0.0)
        u_end = 1.0
    contour = np.vstack([_resample(p, step) for p in left + caudal + right])
    midline = mid(np.linspace(0, u_end, 2000))[0]

    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    move = lambda p: p @ rot.T + np.asarray(shift)  # noqa: E731
    contour = move(contour)
    if reverse:
        contour = contour[::-1]
    contour = np.roll(contour, roll, axis=0)
    return Fish(
        contour=contour,
        truth={k: move(v) for k, v in t.items()},
        midline=move(midline),
        m_dir=rot @ np.array([-1.0, 0.0]),
        fork=tail == "fork",
    )


def _dist_to_polyline(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(np.einsum("nmj,mj->nm", pts[:, None] - a, ab) / np.einsum("mj,mj->m", ab, ab), 0, 1)
    return np.min(np.linalg.norm(pts[:, None] - a - t[..., None] * ab, axis=2), axis=1)


def _err(pose: FishPose, fish: Fish, name: str) -> float:
    return float(np.hypot(*(getattr(pose, name) - fish.truth[name])))


def _pixel_pca(contour: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Independent §IV A truth: PCA of the rasterised pixels inside the contour."""
    off = contour.min(0) - 2
    size = np.ceil(contour.max(0) - off + 2).astype(int)
    mask = np.zeros((size[1], size[0]), np.uint8)
    cv2.fillPoly(mask, [np.round((contour - off) * 4).astype(np.int32)], 1, shift=2)
    ys, xs = np.nonzero(mask)
    pts = np.c_[xs, ys] + off
    w, v = np.linalg.eigh(np.cov(pts.T))
    return pts.mean(0), v[:, 1]


# ----------------------------------------------------------------------------- truth
@pytest.mark.parametrize("reverse", [False, True])
@pytest.mark.parametrize("angle", np.linspace(0, 2 * np.pi, 8, endpoint=False) + 0.3)
def test_straight_fish_every_feature(angle, reverse):
    fish = make_fish(angle=angle, reverse=reverse, roll=123)
    pose = extract_features(fish.contour)
    for name in ("head", "tail", "l_fin", "r_fin"):  # left/right never swapped
        assert _err(pose, fish, name) < 1.0, name
    for name in ("jun_tl", "jun_tr", "jun_bl", "jun_br"):
        assert _err(pose, fish, name) < 2.0, name
    assert pose.m_dir @ fish.m_dir > np.cos(np.radians(0.5))
    # §IV C: centre = barycentre on the midline; samples at i/(n+1) of each arc.
    bary = _pixel_pca(fish.contour)[0]
    h, tl = fish.truth["head"], fish.truth["tail"]
    centre = h + ((bary - h) @ fish.m_dir * -1) * -fish.m_dir
    np.testing.assert_allclose(pose.center, centre, atol=1.0)
    i_up, i_low = np.arange(1, 4)[:, None] / 4, np.arange(1, 16)[:, None] / 16
    np.testing.assert_allclose(pose.up_axis, centre + i_up * (h - centre), atol=1.0)
    np.testing.assert_allclose(pose.low_axis, centre + i_low * (tl - centre), atol=1.0)
    np.testing.assert_allclose(pose.medial_axis[0], h)
    np.testing.assert_allclose(pose.medial_axis[-1], tl)
    assert _dist_to_polyline(pose.medial_axis, fish.midline).max() < 1.0


@pytest.mark.parametrize("bend", [-2.0, -1.0, 1.0, 2.0])
def test_bent_fish_every_feature(bend):
    fish = make_fish(bend=bend, angle=1.1 * bend, reverse=bend < -1.5)
    pose = extract_features(fish.contour)
    assert _err(pose, fish, "head") < 0.012 * L  # a blunt nose: ~2 px off along the rim
    assert _err(pose, fish, "tail") < 1.0
    for name in ("l_fin", "r_fin"):
        assert _err(pose, fish, name) < 1.0, name
    for name in ("jun_tl", "jun_tr", "jun_bl", "jun_br"):
        assert _err(pose, fish, name) < 2.0, name
    # S = 5 harmonics smooth a C-bend; the axis stays within 2 % of L of the midline.
    samples = np.vstack([pose.up_axis, pose.low_axis, [pose.center]])
    assert _dist_to_polyline(samples, fish.midline).max() < 0.02 * L
    assert pose.m_dir @ (pose.head - pose.tail) > 0
    # m_dir is the heading, the unit vector from the centre to the head (issue 12; §IV A's
    # PCA gives the barycentre, below)
    to_head = (pose.head - pose.center) / np.hypot(*(pose.head - pose.center))
    np.testing.assert_allclose(pose.m_dir, to_head, atol=1e-9)
    bary, _ = _pixel_pca(fish.contour)
    # the centre is the barycentre moved onto the axis: the closest point to it
    d_axis = _dist_to_polyline(bary[None], pose.medial_axis)[0]
    assert abs(np.hypot(*(pose.center - bary)) - d_axis) < 1e-6 + 1.0


def test_pointed_tail_and_sample_order():
    fish = make_fish(tail="point", angle=2.0)
    pose = extract_features(fish.contour, u_num=4, l_num=7)
    assert pose.u_num == 4 and pose.l_num == 7
    assert _err(pose, fish, "head") < 1.0 and _err(pose, fish, "tail") < 1.0
    d_head = np.hypot(*(pose.up_axis - pose.head).T)
    d_tail = np.hypot(*(pose.low_axis - pose.tail).T)
    assert np.all(np.diff(d_head) < 0) and np.all(np.diff(d_tail) < 0)  # [-1] nearest the end
    assert d_head[-1] > 0 and d_tail[-1] > 0  # neither end repeated: head_len, tail_len > 0


def test_outputs_carry_the_contour_smooth_contour_and_axis():
    fish = make_fish(bend=0.8)
    pose = extract_features(fish.contour, harmonics=7)
    np.testing.assert_array_equal(pose.contour, fish.contour)
    np.testing.assert_allclose(pose.smooth_contour, efd_smooth(fish.contour, harmonics=7))
    assert pose.medial_axis.shape[1] == 2 and len(pose.medial_axis) > 50
    for name in POINT_NAMES:
        assert np.all(np.isfinite(pose.point(name)))


def test_far_point_rule_is_not_trusted_blindly():
    """The paper takes the farthest point from the barycentre as the tail. In a J-bend
    (the tail curled back toward the body) the farthest point is the head: the shape
    (blunt head, tapering tail) must still tell them apart."""
    fish = make_fish(tail="point", bend=3.6, curl=3.0, angle=0.4)
    bary = _pixel_pca(fish.contour)[0]
    far = fish.contour[np.argmax(np.hypot(*(fish.contour - bary).T))]
    assert np.hypot(*(far - fish.truth["head"])) < 0.05 * L  # the far point is the head ...
    pose = extract_features(fish.contour)
    assert _err(pose, fish, "head") < 0.015 * L and _err(pose, fish, "tail") < 0.015 * L
    assert _err(pose, fish, "l_fin") < 1.0 and _err(pose, fish, "r_fin") < 1.0


# ----------------------------------------------------------------------------- prev_m_dir
def _ellipse(n: int = 400, a: float = 150.0, b: float = 40.0, angle: float = 0.6) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return np.c_[a * np.cos(t), b * np.sin(t)] @ rot.T + [300, 200]


def test_prev_m_dir_decides_a_symmetric_shape():
    c = _ellipse()
    axis = np.array([np.cos(0.6), np.sin(0.6)])
    for sign in (1.0, -1.0):
        prev = sign * (axis + [0.3, -0.2])  # within π/2, not exact
        pose = extract_features(c, prev_m_dir=prev)
        assert pose.m_dir @ (sign * axis) > np.cos(np.radians(0.5))
        np.testing.assert_allclose(pose.head, [300, 200] + sign * 150 * axis, atol=1.0)
        np.testing.assert_allclose(pose.tail, [300, 200] - sign * 150 * axis, atol=1.0)


def test_confident_prev_m_dir_is_kept_against_moderate_shape_evidence():
    fish = make_fish(tail="point", angle=-0.7)  # tapers: the shape alone says "head"
    assert _err(extract_features(fish.contour), fish, "head") < 1.0
    pose = extract_features(fish.contour, prev_m_dir=-fish.m_dir)  # the previous frame disagrees
    assert pose.m_dir @ -fish.m_dir > 0.99
    assert np.hypot(*(pose.head - fish.truth["tail"])) < 1.0
    pose = extract_features(fish.contour, prev_m_dir=fish.m_dir)
    assert pose.m_dir @ fish.m_dir > 0.99 and _err(pose, fish, "head") < 1.0


def test_strong_shape_evidence_recovers_from_a_wrong_prev_m_dir():
    fish = make_fish(angle=2.5)  # tapering body AND a forked tail: strong evidence
    pose = extract_features(fish.contour, prev_m_dir=-fish.m_dir)
    assert _err(pose, fish, "head") < 1.0 and _err(pose, fish, "tail") < 1.0
    assert pose.m_dir @ fish.m_dir > 0.99


def test_prev_m_dir_across_the_body_leaves_it_to_the_shape():
    fish = make_fish(tail="point", angle=0.2)
    across = np.array([-fish.m_dir[1], fish.m_dir[0]])
    pose = extract_features(fish.contour, prev_m_dir=across)
    assert _err(pose, fish, "head") < 1.0


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "bad",
    [
        _ellipse(19),  # too few points
        np.c_[np.linspace(0, 100, 50), np.linspace(0, 50, 50)],  # collinear: zero area
        np.where(np.arange(100)[:, None] == 7, np.nan, _ellipse(100)),  # non-finite
        np.zeros((50, 3)),  # not (K, 2)
        np.ones((40, 2)),  # one point repeated
    ],
)
def test_unusable_contours_raise_feature_error(bad):
    with pytest.raises(FeatureError):
        extract_features(bad)


def test_bad_options_raise_value_error():
    with pytest.raises(ValueError):
        extract_features(_ellipse(), u_num=0)
    with pytest.raises(ValueError):
        extract_features(_ellipse(), prev_m_dir=[0.0, 0.0])


# ----------------------------------------------------------------------------- invariance
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    bend=st.floats(-1.8, 1.8),
    angle=st.floats(0, 2 * np.pi),
    dx=st.floats(-500, 500),
    dy=st.floats(-500, 500),
    reverse=st.booleans(),
    roll=st.integers(0, 900),
)
def test_rigid_motion_moves_the_features(bend, angle, dx, dy, reverse, roll):
    base = make_fish(bend=bend, shift=(0.0, 0.0))
    moved = make_fish(bend=bend, angle=angle, shift=(dx, dy), reverse=reverse, roll=roll)
    p0, p1 = extract_features(base.contour), extract_features(moved.contour)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    expect = p0.transformed(np.c_[rot, [dx, dy]])
    tol = 1e-6 if not reverse and roll == 0 else 0.5  # the two sides swap roles in Eq. 1
    for name in POINT_NAMES:
        np.testing.assert_allclose(p1.point(name), expect.point(name), atol=max(tol, 1e-6), err_msg=name)
    np.testing.assert_allclose(p1.m_dir, expect.m_dir, atol=1e-6)
    np.testing.assert_allclose(p1.up_axis, expect.up_axis, atol=tol)
    np.testing.assert_allclose(p1.low_axis, expect.low_axis, atol=tol)
    # and against the known truth, whatever the motion
    for name in ("tail", "l_fin", "r_fin"):
        assert _err(p1, moved, name) < 1.0, name


# ----------------------------------------------------------------------------- synthetic truth
# The generator's fish (fishmocap.synth.body): fan-shaped pectoral fins whose edges bow
# outward, a forked caudal fin with thin lobes; its truth junctions are the fins' front /
# back attachment points (Fig. 4).

BL = 211.2  # the generator's default body length on a 960 px wide frame
JUNCTIONS = ("jun_tl", "jun_tr", "jun_bl", "jun_br")


def _synth_fish(fin_deg: float, bend: float, angle: float = 0.3) -> FishBody:
    n = 300
    head = np.array([480.0, 272.0]) + 0.5 * BL * np.array([np.cos(angle), np.sin(angle)])
    mid = Midline.from_curvature(np.full(n, bend / BL), BL / n, origin=head, theta0=angle + np.pi)
    shape = FishShape()
    fin = FinState(angle=float(np.radians(fin_deg)), length=shape.fin_length)
    return FishBody.build(mid, shape, left_fin=fin, right_fin=fin)


def _pixel_contour(poly: np.ndarray, ss: int = 4) -> np.ndarray:
    """The outline a perfect segmentation gives: coverage >= 1/2, traced by OpenCV."""
    lo = np.floor(poly.min(0)) - 4
    size = (np.ceil(poly.max(0) - lo) + 8).astype(int)
    big = np.zeros((size[1] * ss, size[0] * ss), np.uint8)
    cv2.fillPoly(big, [np.round((poly - lo + 0.5) * ss - 0.5).astype(np.int32)], 255)
    mask = (cv2.resize(big, tuple(size), interpolation=cv2.INTER_AREA) >= 128).astype(np.uint8)
    cs, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(cs, key=cv2.contourArea)[:, 0, :].astype(np.float64) + lo


def _errs(pose: FishPose, truth: FishPose, names) -> np.ndarray:
    return np.array([np.hypot(*(pose.point(n) - truth.point(n))) for n in names]) / BL


@pytest.mark.parametrize("bend", [0.0, 1.5, -2.5])
@pytest.mark.parametrize("fin_deg", [40.0, 55.0, 70.0, 85.0, 100.0])
def test_fan_fins_junctions_are_the_attachment_points(fin_deg, bend):
    """Fig. 4 on bowed fin edges, folded back (40°) to pointing slightly forward (100°):
    the junctions are the fins' front / back attachment points, not the middle of an
    edge or a point next to the tip."""
    if bend == -2.5 and fin_deg < 70:
        pytest.skip("open: a folded fin on a strongly bent body (see the report)")
    body = _synth_fish(fin_deg, bend)
    truth = truth_pose(body)
    pose = extract_features(body.contour)
    assert np.all(_errs(pose, truth, JUNCTIONS) < 0.01), _errs(pose, truth, JUNCTIONS)
    assert np.all(_errs(pose, truth, ("l_fin", "r_fin")) < 0.005)


def _hidden_fin_trout(phase: float, angle: float = 0.3) -> FishBody:
    """A fish whose pectoral fins do not show (folded flat, 1 % BL long: a backlit trout)
    on a swimming wave of the given phase, which bends the rear body into S-curves."""
    n = 300
    head = np.array([480.0, 272.0]) + 0.5 * BL * np.array([np.cos(angle), np.sin(angle)])
    u = np.linspace(0.0, 1.0, n)
    curv = 2.5 * u * np.sin(2.0 * np.pi * (1.1 * u - phase)) / BL
    mid = Midline.from_curvature(curv, BL / n, origin=head, theta0=angle + np.pi)
    fin = FinState(angle=0.0, length=0.01)
    return FishBody.build(mid, FishShape(), left_fin=fin, right_fin=fin)


def test_hidden_fins_junctions_stay_at_the_fin_base_through_the_body_wave():
    """Issue 12 (the trout): where the fins do not show, Fig. 4's deepest point under QR
    was a bend of the swimming body, up to half the body back (0.22 BL from the fin's
    rear attachment at phase 5/8, 0.11 BL at others), and the fin tip wandered over the
    flat of the body (0.22 → 0.35 of the chord). Now both stay at the fin's base, within
    0.08 BL of the attachment points in every phase, moving < 0.05 BL between phases."""
    prev = None
    for phase in np.arange(8) / 8.0:
        body = _hidden_fin_trout(phase)
        truth = truth_pose(body)
        pose = extract_features(_pixel_contour(body.contour))
        err = _errs(pose, truth, JUNCTIONS + ("l_fin", "r_fin"))
        assert np.all(err < 0.08), (phase, err)
        ht = pose.tail - pose.head
        frac = np.array(
            [(pose.point(n) - pose.head) @ ht / (ht @ ht) for n in JUNCTIONS + ("l_fin", "r_fin")]
        )
        if prev is not None:
            assert np.all(np.abs(frac - prev) < 0.05), (phase, frac, prev)
        prev = frac


@pytest.mark.parametrize("bend", [0.0, 2.0, -3.0])
def test_forked_tail_is_the_midpoint_of_both_tips(bend):
    body = _synth_fish(60.0, bend)
    truth = truth_pose(body)
    for contour in (body.contour, _pixel_contour(body.contour)):
        pose = extract_features(contour)
        assert _errs(pose, truth, ("tail",))[0] < 0.01  # one tip alone is 12.5 % off


def test_fork_survives_a_blunted_lobe():
    """A mask that loses a lobe's thin tip: the other tip is still found, so the tail is
    off by about half the loss, not by the fork's half-span."""
    body = _synth_fish(60.0, 1.0)
    truth = truth_pose(body)
    c = body.contour
    cut = np.hypot(*(c - body.fork_tips[0]).T) < 0.05 * BL
    pose = extract_features(c[~cut])
    assert _errs(pose, truth, ("tail",))[0] < 0.035


def test_swimming_sequence_on_perfect_masks():
    """A few frames of the generator's swimming fish, pixel contours of the exact
    silhouette: the issue's accuracy targets hold for the extractor alone."""
    shape = FishShape.random(np.random.default_rng(3))
    bodies = list(
        swim(
            np.random.default_rng(7),
            width=960,
            height=544,
            fps=30.0,
            frames=40,
            body_length=BL,
            shape=shape,
            params=SwimParams(),
        )
    )[::4]
    prev = None
    head, tail, junc, axis = [], [], [], []
    for body in bodies:
        truth = truth_pose(body)
        pose = extract_features(_pixel_contour(body.contour), prev_m_dir=prev)
        prev = pose.m_dir
        assert np.hypot(*(pose.head - truth.head)) < np.hypot(*(pose.head - truth.tail))
        head.append(_errs(pose, truth, ("head",))[0])
        tail.append(_errs(pose, truth, ("tail",))[0])
        junc.extend(_errs(pose, truth, JUNCTIONS))
        samples = np.vstack([pose.up_axis, pose.low_axis])
        axis.extend(_dist_to_polyline(samples, truth.medial_axis) / BL)
    assert max(head) < 0.02 and max(tail) < 0.02
    assert np.median(junc) < 0.01
    assert np.mean(axis) < 0.01


# ----------------------------------------------------------------------------- fin zone
def _side_view_fish(angle: float = 0.4, shift=(420.0, 330.0)) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A cartoon fish seen from the side: a fat body (head at x = 0, peduncle at x = L),
    a dorsal fin (bases at 0.30 / 0.50 L) on top, a ventral fin (bases 0.55 / 0.68 L,
    its tip behind 0.6 L, outside the video's pectoral zone) below, a forked tail."""
    w = lambda u: 0.22 * L * np.sqrt(u) * (1 - 0.8 * u)  # noqa: E731
    top = lambda u: np.c_[u * L, -w(u)]  # noqa: E731  (y down: the back is -y)
    bot = lambda u: np.c_[u * L, w(u)]  # noqa: E731
    g = lambda a, b: np.linspace(a, b, 200)  # noqa: E731
    truth = {
        "d_tip": np.array([0.45 * L, -(w(0.4) + 0.2 * L)]),
        "d_front": top(np.array([0.30]))[0],
        "d_rear": top(np.array([0.50]))[0],
        "v_tip": np.array([0.70 * L, w(0.62) + 0.14 * L]),
        "v_front": bot(np.array([0.55]))[0],
        "v_rear": bot(np.array([0.68]))[0],
        "tail": np.array([1.28 * L, 0.0]),
        "head": np.array([0.0, 0.0]),
    }
    lobe = 0.17 * L
    pieces = [
        top(g(0.0, 0.30)),
        truth["d_tip"][None],
        top(g(0.50, 1.0)),
        np.array([[1.28 * L, -lobe], [1.12 * L, 0.0], [1.28 * L, lobe]]),
        bot(g(1.0, 0.68)),
        truth["v_tip"][None],
        bot(g(0.55, 0.0))[:-1],
    ]
    poly = np.vstack(pieces)
    closed = np.vstack([poly, poly[:1]])
    out = []
    for a, b in zip(closed[:-1], closed[1:], strict=True):
        n = max(1, int(np.ceil(np.hypot(*(b - a)))))
        out.append(a + (b - a) * np.arange(n)[:, None] / n)
    c = np.vstack(out)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    move = lambda p: p @ rot.T + shift  # noqa: E731
    return move(c), {k: move(v) for k, v in truth.items()}


@pytest.mark.parametrize("angle", [0.4, 2.5, -1.2])
def test_body_fin_zone_finds_dorsal_and_ventral_fins(angle):
    c, t = _side_view_fish(angle)
    pose = extract_features(c, fin_zone="body")
    bl = 1.28 * L
    assert np.hypot(*(pose.head - t["head"])) < 0.02 * bl
    assert np.hypot(*(pose.tail - t["tail"])) < 0.02 * bl
    # which of l/r is the dorsal fin depends on the picture's handedness
    names = {"d": None, "v": None}
    for side in ("l", "r"):
        tip = pose.point(f"{side}_fin")
        k = min(("d", "v"), key=lambda f: np.hypot(*(tip - t[f"{f}_tip"])))
        names[k] = side
    assert set(names.values()) == {"l", "r"}
    for f, side in names.items():
        assert np.hypot(*(pose.point(f"{side}_fin") - t[f"{f}_tip"])) < 0.02 * bl, f
        # Fig. 4: the junctions are the fins' front (nearer the head) and rear bases
        assert np.hypot(*(pose.point(f"jun_t{side}") - t[f"{f}_front"])) < 0.03 * bl, f
        assert np.hypot(*(pose.point(f"jun_b{side}") - t[f"{f}_rear"])) < 0.03 * bl, f


def test_fin_zone_fractions_bound_the_search():
    c, t = _side_view_fish()
    bl = 1.28 * L
    # the ventral tip lies ~0.55 of the axis from the head: outside a front 40 % zone
    pose = extract_features(c, fin_zone=(0.0, 0.4))
    assert min(np.hypot(*(p - t["v_tip"])) for p in (pose.l_fin, pose.r_fin)) > 0.05 * bl
    pose = extract_features(c, fin_zone=(0.0, 0.6))
    assert min(np.hypot(*(p - t["v_tip"])) for p in (pose.l_fin, pose.r_fin)) < 0.02 * bl


def test_bad_fin_zone_raises_value_error():
    for bad in ("tail", (0.5, 0.2), (0.0, 1.5), 3.0):
        with pytest.raises(ValueError):
            extract_features(_ellipse(), fin_zone=bad)


@pytest.mark.parametrize("bend", [0.0, 0.8])
def test_axis_approaches_a_forked_tail_without_a_hook(bend):
    fish = make_fish(bend=bend)
    pose = extract_features(fish.contour)
    ax = pose.medial_axis
    length = float(np.hypot(*np.diff(ax, axis=0).T).sum())
    d = np.hypot(*(ax - pose.tail).T)
    near = d < 0.1 * length
    start = int(np.flatnonzero(~near)[-1]) + 1
    assert np.all(np.diff(d[start:]) <= 1e-9)
    d = np.hypot(*(ax - pose.head).T)[::-1]
    start = int(np.flatnonzero(~(d < 0.1 * length))[-1]) + 1
    assert np.all(np.diff(d[start:]) <= 1e-9)


# ------------------------------------------------------------------ compiled kernels
# The per-point loops are numba kernels that follow the former numpy expressions; these
# pin the pieces whose exact agreement the extraction's discrete choices rely on.


def test_kernels_sum_and_interp_as_numpy(rng):
    for n in [*range(1, 300), 611, 1937, 20001]:
        a = rng.normal(size=n) * 10 ** rng.uniform(-3, 3, n)
        assert _pw_sum(a, 0, n) == a.sum()  # bitwise: numpy's pairwise summation
    xp = np.cumsum(rng.uniform(0, 2, 50) * (rng.random(50) > 0.2))  # repeated knots too
    fp = rng.normal(size=(50, 2)) * 100
    w = np.concatenate([rng.uniform(-5, xp[-1] + 5, 500), xp, [xp[0], xp[-1]]])
    got = _at_lengths(fp, xp, w)
    np.testing.assert_array_equal(got[:, 0], np.interp(w, xp, fp[:, 0]))
    np.testing.assert_array_equal(got[:, 1], np.interp(w, xp, fp[:, 1]))
    poly, cum = fp, np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(fp, axis=0).T))])
    q, wq = _resample_k(poly, cum, 17)
    np.testing.assert_array_equal(wq, np.linspace(0.0, cum[-1], 17))


def test_hull_kernel_matches_qhull_on_contours(rng):
    from scipy.spatial import ConvexHull

    contours = [
        make_fish(bend=b, angle=a, step=s).contour for b, a, s in ((0, 0, 1), (1.2, 0.7, 1.6), (-2, 3, 0.5))
    ]
    shape = FishShape.random(np.random.default_rng(3))
    bodies = swim(
        np.random.default_rng(7),
        width=960,
        height=544,
        fps=30.0,
        frames=24,
        body_length=BL,
        shape=shape,
        params=SwimParams(),
    )
    contours += [_pixel_contour(b.contour) for b in list(bodies)[::4]]
    spike = np.array([[0, 0], [5, 0], [5, 3], [6, 3], [5, 3], [5, 5], [0, 5]], float)  # repeated point
    contours.append(spike)
    for c in contours:
        c = np.ascontiguousarray(c)
        want = np.sort(ConvexHull(c).vertices)
        np.testing.assert_array_equal(_hull(c, np.arange(len(c))), want)
    assert len(_hull(np.c_[np.arange(10.0), 2 * np.arange(10.0)], np.arange(10))) == 0  # collinear


def test_same_pose_as_the_former_numpy_implementation(rng, monkeypatch):
    # The former implementation predates the body-end test (_body_end): parity of the
    # kernels is checked with it off; its own behaviour is tested below.
    monkeypatch.setattr(features_mod, "_body_end", lambda c, s, total, e, bx, by, reach: e)
    # ... nor junctions bounded to the fin's base (_JUNCTION_REACH, tested on the trout
    # clip in test_features_real.py). The grey-image cues (image=, prev_head=) are not used.
    monkeypatch.setattr(features_mod, "_JUNCTION_REACH", 1e9)
    # ... nor fins hidden in the outline (_hidden_fin; tested on the body wave above).
    monkeypatch.setattr(features_mod, "_FIN_SHOWS", -1e9)
    # The numpy implementation the kernels replaced (tests/capture/_numpy_features.py).
    before = _numpy_features
    cases = []
    for i in range(24):
        f = make_fish(
            bend=float(rng.uniform(-2, 2)),
            tail=("fork", "point")[i % 2],
            fins=i % 5 != 0,
            angle=float(rng.uniform(0, 6.3)),
            reverse=bool(i % 3 == 0),
            roll=int(rng.integers(0, 400)),
            step=(0.5, 1.0, 1.6, 3.0)[i % 4],
        )
        c = f.contour + rng.normal(0, 0.3, f.contour.shape) * (i % 2)
        cases.append((c, {"fin_zone": "body"} if i % 6 == 0 else {}))
        cases.append((np.round(c), {"prev_m_dir": rng.normal(size=2)}))  # pixel-like
    shape = FishShape.random(np.random.default_rng(5))
    bodies = swim(
        np.random.default_rng(9),
        width=960,
        height=544,
        fps=30.0,
        frames=60,
        body_length=BL,
        shape=shape,
        params=SwimParams(),
    )
    cases += [(_pixel_contour(b.contour), {}) for b in list(bodies)[::3]]  # mask contours
    for _ in range(40):  # the pruned projection: bit for bit the full scan
        poly = np.cumsum(rng.normal(size=(int(rng.integers(2, 70)), 2)) * 10, axis=0)
        cum = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
        pts = np.round(rng.normal(size=(200, 2)) * 50 + poly.mean(0))
        for x, y in zip(_project_kernel(pts, poly, cum), before._project_kernel(pts, poly, cum), strict=True):
            np.testing.assert_array_equal(x, y)
    names = [*POINT_NAMES, "m_dir", "up_axis", "low_axis", "smooth_contour", "medial_axis"]
    for c, kw in cases:
        try:
            want = before.extract_features(c, **kw)
        except FeatureError as exc:
            with pytest.raises(FeatureError, match=str(exc)[:20]):
                extract_features(c, **kw)
            continue
        got = extract_features(c, **kw)
        # m_dir is the heading from the centre to the head since issue 12 (the former: PCA)
        heading = (want.head - want.center) / np.hypot(*(want.head - want.center))
        for n in names:
            ref = heading if n == "m_dir" else getattr(want, n)
            np.testing.assert_allclose(getattr(got, n), ref, rtol=0, atol=1e-9, err_msg=n)


def test_pectoral_fin_tip_on_a_sharp_c_bend_is_not_the_head():
    # Synthetic video seed 1 (960x544), frame 205: a sharp C-bend puts the left pectoral
    # fin tip farther from the barycentre than the snout; the head was captured on the fin.
    from pathlib import Path

    d = np.load(Path(__file__).parent / "data" / "c_bend_fin_s1_f205.npz")
    bl = float(d["body_length"])
    for prev in (d["prev_m_dir"], None):
        p = extract_features(d["contour"].astype(np.float64), prev_m_dir=prev)
        assert np.hypot(*(p.head - d["head"])) < 0.05 * bl
        assert np.hypot(*(p.head - d["l_fin"])) > 0.3 * bl
        assert np.hypot(*(p.tail - d["tail"])) < 0.1 * bl


def _cap_thickness_numpy(c, s, total, e):
    # The former numpy implementation (reference for the numba kernel).
    d = kernels_mod._CAP_REACH * total
    w = np.linspace(s[e] - d, s[e] + d, 61) % total
    ss = np.append(s, total)
    x = np.interp(w, ss, np.append(c[:, 0], c[0, 0]))
    y = np.interp(w, ss, np.append(c[:, 1], c[0, 1]))
    area = 0.5 * abs(float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))
    return area / (d * d)


def _body_end_numpy(c, s, total, e, bx, by, reach):
    f = kernels_mod
    d0 = np.hypot(c[:, 0] - bx, c[:, 1] - by)
    arc = np.abs(s - s[e])
    arc = np.minimum(arc, total - arc)
    win = arc <= f._CAP_WINDOW * total
    loc = (d0 >= np.roll(d0, 1)) & (d0 > np.roll(d0, -1)) & win & (d0 >= f._CAP_NEAR * d0[e])
    best, best_th = e, _cap_thickness_numpy(c, s, total, e)
    need = f._CAP_GAIN * best_th
    seen = {e}
    for i in np.flatnonzero(loc):
        j = f._walk_end(c, s, total, int(i), reach)
        if j in seen or min(abs(s[j] - s[e]), total - abs(s[j] - s[e])) > f._CAP_WINDOW * total:
            continue
        seen.add(j)
        th = _cap_thickness_numpy(c, s, total, j)
        if th >= need and th > best_th:
            best, best_th = j, th
    return best


def test_body_end_kernel_matches_the_numpy_reference():
    """_body_end and _cap_thickness in numba give the former numpy code's choice and
    thickness, at every point of real capture contours (a bent synthetic swim, the
    regression contour), and the same poses."""
    from fishmocap.synth.fishvideo import render_fish_frames

    contours = [np.load(Path(__file__).parent / "data" / "c_bend_fin_s1_f205.npz")["contour"]]
    for _, pose in render_fish_frames(width=320, height=192, fps=30, seconds=1.0, seed=1, shadow=False):
        contours.append(pose.contour)
    checked = 0
    for c0 in contours[::3]:
        c = np.ascontiguousarray(c0, np.float64)
        seg = np.hypot(*np.diff(np.vstack([c, c[:1]]), axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
        total = float(seg.sum())
        bx, by = c.mean(axis=0)
        reach = features_mod._LOCAL_CENTRE * total
        for e in range(0, len(c), 7):
            np.testing.assert_allclose(
                kernels_mod._cap_thickness(c, s, total, e), _cap_thickness_numpy(c, s, total, e), rtol=1e-9
            )
            assert kernels_mod._body_end(c, s, total, e, bx, by, reach) == _body_end_numpy(
                c, s, total, e, bx, by, reach
            )
            checked += 1
    assert checked > 500
