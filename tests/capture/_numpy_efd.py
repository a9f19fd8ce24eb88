"""The numpy reference of ``capture/efd.py``'s kernels (tests only): the elliptic Fourier
smoothing (paper Eqs. 2–6) as it was before its numba kernel; used by
:mod:`._numpy_features`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fishmocap.errors import FeatureError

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
        Point ``i`` is the reconstruction at point ``i``'s arc-length parameter.
    """
    return efd_reconstruct(efd_coefficients(contour, harmonics=harmonics))
