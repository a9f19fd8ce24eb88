"""The numpy reference of ``capture/efd.py``'s kernel (tests only): the elliptic Fourier
smoothing (paper Eqs. 2–6) composed from the package's own numpy coefficients and
reconstruction (:func:`~fishmocap.capture.efd.efd_coefficients`, ``efd_reconstruct``),
as it was before ``efd._smooth_kernel`` fused them in numba; used by
:mod:`._numpy_features`."""

from __future__ import annotations

import numpy as np

from fishmocap.capture.efd import EllipticFourier, efd_coefficients, efd_reconstruct

__all__ = ["EllipticFourier", "efd_coefficients", "efd_reconstruct", "efd_smooth"]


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
