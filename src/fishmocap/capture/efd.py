"""Elliptic Fourier descriptors of a closed contour (paper §IV C, Eqs. 2–6).

The contour is the closed polygon through its points (the last point joins the first);
it is parametrised by arc length ``t`` in ``[0, T)``, ``T`` the perimeter (Kuhl &
Giardina, paper ref. [4]). Then::

    x(t) = a0 + sum_k a_k cos(2 k pi t / T) + b_k sin(2 k pi t / T)      # Eq. 2
    y(t) = c0 + sum_k c_k cos(2 k pi t / T) + d_k sin(2 k pi t / T)

The paper writes ``t = 2 pi l / T`` but then uses ``2 k pi t / T`` in every formula, which
only makes sense with ``t = l`` (arc length); we follow Kuhl & Giardina's original.

Two remarks worth knowing:

* Eq. 3 as printed gives the mean of ``x(t) - x_1`` (Kuhl & Giardina's ``A0`` is relative
  to the first point); we add the first point back, so ``a0, c0`` are the contour's
  centroid of arc length.
* Only a *circle* has a single harmonic under the arc-length parametrisation. An
  eccentric ellipse's arc length is not uniform in its angle parameter, so its odd
  harmonics 3, 5, … are not zero (the third is about 7 % of the first for a 2:1
  ellipse, 2 % for 1.2:1); even harmonics vanish by symmetry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import FeatureError

__all__ = ["EllipticFourier", "efd_coefficients", "efd_reconstruct", "efd_smooth"]


@dataclass(frozen=True, eq=False)
class EllipticFourier:
    """Elliptic Fourier coefficients of one closed contour.

    Attributes
    ----------
    a0, c0 : float
        Constant terms (pixels): the contour's centroid of arc length.
    coeffs : (S, 4) float64
        Row ``k - 1`` holds ``a_k, b_k, c_k, d_k`` (pixels), ``k = 1..S``.
    perimeter : float
        ``T``, the length of the closed polygon (pixels).
    t : (K,) float64
        Arc-length parameter of each input point (pixels), ``t[0] = 0``, increasing.
    """

    a0: float
    c0: float
    coeffs: np.ndarray
    perimeter: float
    t: np.ndarray

    @property
    def harmonics(self) -> int:
        return int(self.coeffs.shape[0])

    def amplitudes(self) -> np.ndarray:
        """``(S,)`` root-sum-square of each harmonic's four coefficients (start-point free)."""
        return np.sqrt(np.sum(self.coeffs**2, axis=1))


def _check_contour(contour: np.ndarray) -> np.ndarray:
    c = np.asarray(contour, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] < 3:
        raise FeatureError(f"contour: expected a (K, 2) array with K >= 3, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise FeatureError("contour: contains non-finite coordinates")
    return c


def efd_coefficients(contour: np.ndarray, *, harmonics: int = 5) -> EllipticFourier:
    """Elliptic Fourier coefficients ``a_k, b_k, c_k, d_k`` (k = 1..S), ``a0, c0``.

    Parameters
    ----------
    contour : (K, 2) float array
        Closed contour, (x, y) pixels, the last point *not* repeated (a repeated or any
        other duplicate consecutive point is a zero-length segment and is harmless).
    harmonics : int
        ``S``, the number of harmonics, >= 1.

    Returns
    -------
    EllipticFourier

    Raises
    ------
    FeatureError
        If the contour is not (K, 2) finite with K >= 3, or has zero perimeter.
    """
    if int(harmonics) < 1:
        raise ValueError(f"harmonics: expected an integer >= 1, got {harmonics!r}")
    c = _check_contour(contour)
    d = np.diff(c, axis=0, append=c[:1])  # segment p joins point p-1 to p (p = 1..K)
    dt = np.hypot(d[:, 0], d[:, 1])  # Δt_p
    t_end = np.cumsum(dt)  # t_p
    T = float(t_end[-1])
    if not T > 0.0:
        raise FeatureError("contour: has zero perimeter (all points coincide)")
    t_start = t_end - dt  # t_{p-1}
    # Δx_p / Δt_p, zero on zero-length segments (their Δx_p is zero too).
    safe = dt > 0.0
    ratio = np.zeros_like(d)
    ratio[safe] = d[safe] / dt[safe, None]

    k = np.arange(1, int(harmonics) + 1, dtype=np.float64)
    w = 2.0 * np.pi / T
    ph_end = np.outer(t_end, k) * w  # (K, S)
    ph_start = np.outer(t_start, k) * w
    dcos = np.cos(ph_end) - np.cos(ph_start)
    dsin = np.sin(ph_end) - np.sin(ph_start)
    scale = T / (2.0 * k**2 * np.pi**2)
    ab = (ratio[:, 0] @ dcos, ratio[:, 0] @ dsin)  # Eqs. 4, 5
    cd = (ratio[:, 1] @ dcos, ratio[:, 1] @ dsin)
    coeffs = np.column_stack([ab[0] * scale, ab[1] * scale, cd[0] * scale, cd[1] * scale])

    # Eq. 6: ζ_p = Σ_{j<p} Δx_j − (Δx_p/Δt_p) Σ_{j<p} Δt_j   (Σ_{j<p} Δt_j = t_{p-1})
    cum = np.cumsum(d, axis=0) - d
    zeta = cum - ratio * t_start[:, None]
    # Eq. 3, then + first point (see module doc).
    a0c0 = (ratio / 2.0 * (t_end**2 - t_start**2)[:, None] + zeta * dt[:, None]).sum(axis=0) / T + c[0]
    return EllipticFourier(
        a0=float(a0c0[0]),
        c0=float(a0c0[1]),
        coeffs=coeffs,
        perimeter=T,
        t=np.concatenate([[0.0], t_end[:-1]]),
    )


def efd_reconstruct(
    efd: EllipticFourier, *, harmonics: int | None = None, t: np.ndarray | None = None
) -> np.ndarray:
    """Evaluate Eq. 2 with the first ``harmonics`` harmonics.

    Parameters
    ----------
    efd : EllipticFourier
    harmonics : int, optional
        How many harmonics to use (default: all of ``efd``); at most ``efd.harmonics``.
    t : (N,) float array, optional
        Arc-length parameters (pixels) to evaluate at; default ``efd.t``, the original
        points' own parameters, so point ``i`` of the result corresponds to point ``i`` of
        the contour.

    Returns
    -------
    (N, 2) float64
        Reconstructed (x, y) pixels.
    """
    s = efd.harmonics if harmonics is None else int(harmonics)
    if not 1 <= s <= efd.harmonics:
        raise ValueError(f"harmonics: expected 1..{efd.harmonics}, got {harmonics!r}")
    tt = efd.t if t is None else np.asarray(t, dtype=np.float64).reshape(-1)
    ph = np.outer(tt, np.arange(1, s + 1, dtype=np.float64)) * (2.0 * np.pi / efd.perimeter)
    cs, sn = np.cos(ph), np.sin(ph)
    cf = efd.coeffs[:s]
    x = efd.a0 + cs @ cf[:, 0] + sn @ cf[:, 1]  # Eq. 2
    y = efd.c0 + cs @ cf[:, 2] + sn @ cf[:, 3]
    return np.column_stack([x, y])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _smooth_kernel(c: np.ndarray, harmonics: int) -> np.ndarray:  # pragma: no cover - compiled
    """:func:`efd_coefficients` then :func:`efd_reconstruct` at the points' own parameters,
    in one pass. ``c`` (K, 2) finite with a positive perimeter.

    The phases at the segment ends are the reconstruction's phases too (point ``p`` sits
    at ``t_{p-1}``), so one table of ``cos/sin(k ω t_p)`` serves Eqs. 4-5 and Eq. 2; only
    the first harmonic calls cos/sin, ``k > 1`` follow by the angle-addition recurrence
    (a few ulps from direct evaluation for the handful of harmonics used).
    """
    k_pts = c.shape[0]
    s = harmonics
    dx = np.empty(k_pts)
    dy = np.empty(k_pts)
    dt = np.empty(k_pts)
    t_end = np.empty(k_pts)
    acc = 0.0
    # np.diff(c, append=c[:1]): segment p joins point p to p+1 (p = 0..K-1), p = K-1 closes
    for p in range(k_pts):
        q = p + 1 if p + 1 < k_pts else 0
        dx[p] = c[q, 0] - c[p, 0]
        dy[p] = c[q, 1] - c[p, 1]
        dt[p] = math.hypot(dx[p], dy[p])
        acc += dt[p]
        t_end[p] = acc
    T = t_end[k_pts - 1]
    if not T > 0.0:
        return np.full((k_pts, 2), np.nan)
    w = 2.0 * np.pi / T
    # cos/sin(k ω t) at t = 0, t_end[0], ..., t_end[K-1]; row 0 is t = 0.
    cs = np.empty((k_pts + 1, s))
    sn = np.empty((k_pts + 1, s))
    for p in range(k_pts + 1):
        ph = 0.0 if p == 0 else t_end[p - 1] * w
        c1, s1 = math.cos(ph), math.sin(ph)
        cs[p, 0], sn[p, 0] = c1, s1
        for j in range(1, s):
            cs[p, j] = cs[p, j - 1] * c1 - sn[p, j - 1] * s1
            sn[p, j] = sn[p, j - 1] * c1 + cs[p, j - 1] * s1
    sa = np.zeros(s)
    sb = np.zeros(s)
    sc = np.zeros(s)
    sd = np.zeros(s)
    a0 = 0.0
    c0 = 0.0
    cumx = 0.0
    cumy = 0.0
    for p in range(k_pts):
        t1 = t_end[p]
        t0 = t1 - dt[p]
        if dt[p] > 0.0:
            rx, ry = dx[p] / dt[p], dy[p] / dt[p]
        else:
            rx, ry = 0.0, 0.0
        for j in range(s):
            dc = cs[p + 1, j] - cs[p, j]
            ds = sn[p + 1, j] - sn[p, j]
            sa[j] += rx * dc
            sb[j] += rx * ds
            sc[j] += ry * dc
            sd[j] += ry * ds
        # Eq. 6 (ζ) and Eq. 3
        zx = cumx - rx * t0
        zy = cumy - ry * t0
        a0 += rx / 2.0 * (t1 * t1 - t0 * t0) + zx * dt[p]
        c0 += ry / 2.0 * (t1 * t1 - t0 * t0) + zy * dt[p]
        cumx += dx[p]
        cumy += dy[p]
    a0 = a0 / T + c[0, 0]
    c0 = c0 / T + c[0, 1]
    for j in range(s):
        kk = j + 1.0
        scale = T / (2.0 * kk * kk * np.pi * np.pi)  # Eqs. 4, 5
        sa[j] *= scale
        sb[j] *= scale
        sc[j] *= scale
        sd[j] *= scale
    out = np.empty((k_pts, 2))
    for p in range(k_pts):  # Eq. 2 at t_p (row p of the table: t_0 = 0, t_p = t_end[p-1])
        x, y = 0.0, 0.0
        for j in range(s):
            x += cs[p, j] * sa[j] + sn[p, j] * sb[j]
            y += cs[p, j] * sc[j] + sn[p, j] * sd[j]
        out[p, 0] = a0 + x
        out[p, 1] = c0 + y
    return out


def efd_smooth(contour: np.ndarray, *, harmonics: int = 5) -> np.ndarray:
    """The smooth contour of §IV C: the first ``harmonics`` harmonics at the original points.

    Parameters
    ----------
    contour : (K, 2) float array
        Closed contour, (x, y) pixels, not repeated.
    harmonics : int
        ``S`` (the paper uses 5).

    Returns
    -------
    (K, 2) float64
        Point ``i`` is the reconstruction at point ``i``'s arc-length parameter; equal to
        ``efd_reconstruct(efd_coefficients(contour, harmonics=S))`` to rounding (one
        compiled pass, see :func:`_smooth_kernel`).
    """
    if int(harmonics) < 1:
        raise ValueError(f"harmonics: expected an integer >= 1, got {harmonics!r}")
    c = np.ascontiguousarray(_check_contour(contour))
    out = _smooth_kernel(c, int(harmonics))
    if not np.isfinite(out[0, 0]):  # zero perimeter: T = 0
        raise FeatureError("contour: has zero perimeter (all points coincide)")
    return out
