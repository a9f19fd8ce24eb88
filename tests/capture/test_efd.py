"""Elliptic Fourier descriptors (Eqs. 2–6) against analytic and independently computed truth."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.capture.efd import efd_coefficients, efd_reconstruct, efd_smooth
from fishmocap.errors import FeatureError


def _rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def _random_angles(rng: np.random.Generator, n: int) -> np.ndarray:
    """n sorted angles in [0, 2π), deliberately uneven (gaps differ by up to 5x)."""
    gaps = rng.uniform(0.2, 1.0, n)
    return np.cumsum(gaps) / gaps.sum() * 2 * np.pi - gaps[0] / gaps.sum() * 2 * np.pi


@pytest.mark.parametrize("sense", [1.0, -1.0])
def test_circle_has_one_harmonic_with_analytic_coefficients(rng, sense):
    r, centre, theta0 = 37.0, np.array([120.0, -45.0]), 0.7
    phi = theta0 + sense * _random_angles(rng, 3000)
    pts = centre + r * np.c_[np.cos(phi), np.sin(phi)]
    e = efd_coefficients(pts, harmonics=8)
    a1, b1, c1, d1 = e.coeffs[0]
    # x = cx + r cos(θ0 + σωt), y = cy + r sin(θ0 + σωt)
    np.testing.assert_allclose(
        [a1, b1, c1, d1],
        [
            r * np.cos(theta0),
            -sense * r * np.sin(theta0),
            r * np.sin(theta0),
            sense * r * np.cos(theta0),
        ],
        atol=1e-3 * r,
    )
    assert np.all(np.abs(e.coeffs[1:]) < 1e-3 * r)
    np.testing.assert_allclose([e.a0, e.c0], centre, atol=1e-6 * r)
    np.testing.assert_allclose(e.perimeter, 2 * np.pi * r, rtol=1e-5)


def _fourier_by_fft(curve, harmonics: int, n: int = 1 << 16) -> np.ndarray:
    """Reference: resample a dense closed curve uniformly in arc length and take its FFT."""
    closed = np.vstack([curve, curve[:1]])
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    u = np.arange(n) * cum[-1] / n
    x, y = np.interp(u, cum, closed[:, 0]), np.interp(u, cum, closed[:, 1])
    fx, fy = np.fft.rfft(x) * 2 / n, np.fft.rfft(y) * 2 / n
    k = slice(1, harmonics + 1)
    return np.column_stack([fx[k].real, -fx[k].imag, fy[k].real, -fy[k].imag])


def test_ellipse_matches_independent_fourier_series(rng):
    # Under the arc-length parametrisation only a circle is a single harmonic: an
    # ellipse has small odd harmonics, zero even ones (module doc). Truth here is an
    # FFT of a very dense, uniformly resampled ellipse.
    A, B, rot, centre = 50.0, 25.0, 0.9, np.array([300.0, 200.0])
    dense_t = np.linspace(0, 2 * np.pi, 200_000, endpoint=False)
    ell = lambda t: centre + np.c_[A * np.cos(t), B * np.sin(t)] @ _rot(rot).T  # noqa: E731
    ref = _fourier_by_fft(ell(dense_t), 7)
    e = efd_coefficients(ell(_random_angles(rng, 4000)), harmonics=7)
    np.testing.assert_allclose(e.coeffs, ref, atol=2e-3 * A)
    amp = e.amplitudes()
    assert np.all(amp[1::2] < 1e-3 * A)  # even harmonics vanish
    assert amp[0] > 10 * amp[2] > 0.1 * A * 0.1  # one dominant harmonic, 3rd clearly present
    np.testing.assert_allclose([e.a0, e.c0], centre, atol=1e-6 * A)


def test_a0_c0_are_the_arc_length_centroid(rng):
    pts = rng.uniform(0, 100, (50, 2))
    pts = pts[np.argsort(np.arctan2(*(pts - pts.mean(0)).T[::-1]))]  # a star polygon
    seg_mid = 0.5 * (pts + np.roll(pts, -1, axis=0))
    seg_len = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    expected = (seg_mid * seg_len[:, None]).sum(0) / seg_len.sum()
    e = efd_coefficients(pts, harmonics=3)
    np.testing.assert_allclose([e.a0, e.c0], expected, rtol=1e-12)
    np.testing.assert_allclose(e.perimeter, seg_len.sum(), rtol=1e-12)
    np.testing.assert_allclose(e.t, np.concatenate([[0], np.cumsum(seg_len)[:-1]]), rtol=1e-12)


def _blob(n: int, rng: np.random.Generator) -> np.ndarray:
    phi = _random_angles(rng, n)
    rad = 60 + 15 * np.cos(3 * phi) + 6 * np.sin(5 * phi + 1)
    return np.c_[rad * np.cos(phi), rad * np.sin(phi)] + [200, 150]


def _square(n: int) -> np.ndarray:
    u = np.arange(n) / n * 4
    side, f = np.floor(u).astype(int), u % 1
    corners = np.array([[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]], float)
    return corners[side] + f[:, None] * (corners[side + 1] - corners[side])


def test_reconstruction_returns_the_contour_with_many_harmonics(rng):
    blob = _blob(400, rng)
    err = [np.abs(efd_smooth(blob, harmonics=s) - blob).max() for s in (3, 10, 50, 200)]
    assert all(a > b for a, b in zip(err, err[1:], strict=False))
    assert err[0] > 1.0 and err[3] < 0.02  # a 150 px blob, 400 points: 1e-4 of its size
    sq = _square(400)
    err = [np.abs(efd_smooth(sq, harmonics=s) - sq).max() for s in (5, 50, 200, 400)]
    assert all(a > b for a, b in zip(err, err[1:], strict=False))  # converges at corners too
    assert err[-1] < 0.5  # 100 px square, 400 points
    assert efd_smooth(sq, harmonics=5).shape == sq.shape


def test_start_point_only_shifts_the_phase(rng):
    blob = _blob(300, rng)
    shift = 77
    e0 = efd_coefficients(blob, harmonics=6)
    e1 = efd_coefficients(np.roll(blob, -shift, axis=0), harmonics=6)
    np.testing.assert_allclose(e1.amplitudes(), e0.amplitudes(), rtol=1e-9)
    np.testing.assert_allclose([e1.a0, e1.c0], [e0.a0, e0.c0], rtol=1e-12)
    # x(t + τ): [a', b'] = [[cos kθ, sin kθ], [−sin kθ, cos kθ]] [a, b], θ = 2πτ/T
    th = 2 * np.pi * e0.t[shift] / e0.perimeter * np.arange(1, 7)
    co, si = np.cos(th), np.sin(th)
    a, b, c, d = e0.coeffs.T
    np.testing.assert_allclose(
        e1.coeffs,
        np.c_[a * co + b * si, -a * si + b * co, c * co + d * si, -c * si + d * co],
        atol=1e-9 * 60,
    )
    np.testing.assert_allclose(
        efd_smooth(np.roll(blob, -shift, axis=0)),
        np.roll(efd_smooth(blob), -shift, axis=0),
        atol=1e-9 * 60,
    )
    rev = blob[::-1]
    np.testing.assert_allclose(efd_smooth(rev), efd_smooth(blob)[::-1], atol=1e-9 * 60)


def test_duplicate_points_are_harmless(rng):
    blob = _blob(200, rng)
    dup = np.insert(blob, [10, 10, 50, 200], blob[[9, 9, 49, 0]], axis=0)  # incl. a repeated first
    e0, e1 = efd_coefficients(blob, harmonics=5), efd_coefficients(dup, harmonics=5)
    np.testing.assert_allclose(e1.coeffs, e0.coeffs, rtol=1e-12, atol=1e-12)
    sm = efd_smooth(dup)
    assert np.all(np.isfinite(sm)) and sm.shape == dup.shape
    np.testing.assert_allclose(sm[10], sm[9])  # duplicates map to the same smooth point


def test_reconstruct_at_other_parameters_and_harmonic_subsets(rng):
    blob = _blob(250, rng)
    e = efd_coefficients(blob, harmonics=12)
    full = efd_reconstruct(e)
    np.testing.assert_allclose(efd_reconstruct(e, t=e.t), full)
    np.testing.assert_allclose(efd_reconstruct(e, t=e.t + e.perimeter), full, atol=1e-9)
    np.testing.assert_allclose(efd_reconstruct(e, harmonics=4), efd_smooth(blob, harmonics=4))
    with pytest.raises(ValueError):
        efd_reconstruct(e, harmonics=13)


def test_bad_input_raises():
    with pytest.raises(FeatureError):
        efd_coefficients(np.ones((10, 2)), harmonics=3)  # zero perimeter
    with pytest.raises(FeatureError):
        efd_coefficients(np.array([[0, 0], [1, np.nan], [1, 1.0]]), harmonics=3)
    with pytest.raises(FeatureError):
        efd_coefficients(np.zeros((5, 3)), harmonics=3)
    with pytest.raises(ValueError):
        efd_coefficients(_square(20), harmonics=0)


@pytest.mark.parametrize("harmonics", [1, 5, 12])
def test_smooth_kernel_equals_coefficients_then_reconstruction(rng, harmonics):
    # efd_smooth is one compiled pass (shared cos/sin table, angle-addition recurrence);
    # it must equal the two documented steps to rounding, uneven spacing and repeats too.
    phi = _random_angles(rng, 700)
    r = 80.0 + 25.0 * np.cos(3 * phi) + rng.normal(0, 2.0, phi.shape)
    pts = np.c_[400 + r * np.cos(phi), 300 + r * np.sin(phi)]
    pts = np.insert(pts, [10, 10, 300], pts[[10, 10, 300]], axis=0)  # zero-length segments
    for c in (pts, np.round(pts)):
        ref = efd_reconstruct(efd_coefficients(c, harmonics=harmonics))
        np.testing.assert_allclose(efd_smooth(c, harmonics=harmonics), ref, rtol=0, atol=1e-9)


def test_smooth_bad_input_raises():
    with pytest.raises(FeatureError):
        efd_smooth(np.ones((10, 2)))
    with pytest.raises(FeatureError):
        efd_smooth(np.array([[0, 0], [1, np.inf], [1, 1.0]]))
    with pytest.raises(ValueError):
        efd_smooth(_square(20), harmonics=0)
