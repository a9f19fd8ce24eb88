"""Moving-least-squares deformation of 2D points (Schaefer, McPhail, Warren 2006; ref. [25]).

For a point ``v`` and control points ``p_i`` moved to ``q_i`` MLS finds the transform
``l_v`` (affine, similarity or rigid) minimising ``sum_i w_i |l_v(p_i) - q_i|^2`` with
``w_i = 1 / |p_i - v|^(2 alpha)`` and returns ``l_v(v)``. Control points need not be
vertices (§V A of the paper relies on that for the medial-axis samples).

Everything that depends only on the rest pose (weights, weighted centroids, the
per-point moment matrices) is folded into a few per-point matrices in
:class:`MLSDeformer.__init__`, so :meth:`MLSDeformer.deform` is one matrix product
(affine, similarity) or one matrix product plus a normalisation (rigid):

* affine and similarity MLS are *linear* in the targets ``q``: ``f(v) = sum_j B_vj q_j``.
  For the similarity case we write 2D points as complex numbers, where the similarity
  ``x -> s x`` is a complex multiplication, so ``B`` is a complex ``(V, C)`` matrix;
* rigid MLS is the similarity result's direction rescaled to ``|v - p*|``
  (Schaefer et al., §2.3): ``f_r(v) = |v - p*| f_vec / |f_vec| + q*``.

The per-frame product is one fused numba pass per point (``_deform_*``): the per-point
coefficients are stored as one contiguous row ``[Re B | Im B | wn]`` and the targets as
two contiguous coordinate vectors, so the inner loop over the controls vectorises; no
temporaries besides the result (2.5x faster than the BLAS product plus the normalisation
at 3 k points, measured in benchmarks/bench_retarget.py).
"""

from __future__ import annotations

import numba
import numpy as np

from ..errors import FishmocapError
from .params import DEFORM_KINDS, DeformKind  # the option, defined with every retarget option

__all__ = ["DeformKind", "DeformationError", "MLSDeformer", "mls_deform", "DEFORM_KINDS"]


# Points closer than this (relative to the control points' extent) to a control point are
# snapped onto it: the limit of MLS as v -> p_k is q_k (interpolation property).
_SNAP_REL = 1e-9
# Affine MLS needs a non-singular weighted moment matrix at every point.
_AFFINE_MIN_RATIO = 1e-12


# Reassociation lets LLVM vectorise the sums over the controls (results differ from the
# sequential sum by round-off only); no "nnan"/"ninf": the kernels test norm > 0.
_FAST = {"reassoc", "contract", "nsz"}


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def _deform_rigid(coef, length, qx, qy, out):  # pragma: no cover - numba
    """f_r(v) = |v - p*| f_vec / |f_vec| + q*, coef rows [Re B | Im B | wn] (Schaefer §2.3)."""
    c = qx.shape[0]
    for v in range(coef.shape[0]):
        fx = 0.0
        fy = 0.0
        sx = 0.0
        sy = 0.0
        for j in range(c):
            a = coef[v, j]
            b = coef[v, c + j]
            w = coef[v, 2 * c + j]
            fx += a * qx[j] - b * qy[j]  # complex (a + ib)(qx + i qy)
            fy += a * qy[j] + b * qx[j]
            sx += w * qx[j]  # q* = wn @ q
            sy += w * qy[j]
        n = np.sqrt(fx * fx + fy * fy)
        s = length[v] / n if n > 0.0 else 0.0
        out[v, 0] = fx * s + sx
        out[v, 1] = fy * s + sy


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def _deform_similarity(coef, qx, qy, out):  # pragma: no cover - numba
    """f_s(v) = sum_j B_vj q_j, complex B stored as rows [Re B | Im B] (q* folded in)."""
    c = qx.shape[0]
    for v in range(coef.shape[0]):
        fx = 0.0
        fy = 0.0
        for j in range(c):
            a = coef[v, j]
            b = coef[v, c + j]
            fx += a * qx[j] - b * qy[j]
            fy += a * qy[j] + b * qx[j]
        out[v, 0] = fx
        out[v, 1] = fy


@numba.njit(cache=True, nogil=True, fastmath=_FAST)
def _deform_affine(coef, qx, qy, out):  # pragma: no cover - numba
    """f_a(v) = sum_j B_vj q_j, real B (q* folded in)."""
    c = qx.shape[0]
    for v in range(coef.shape[0]):
        fx = 0.0
        fy = 0.0
        for j in range(c):
            fx += coef[v, j] * qx[j]
            fy += coef[v, j] * qy[j]
        out[v, 0] = fx
        out[v, 1] = fy


class DeformationError(FishmocapError, ValueError):
    """Control points or targets that MLS cannot use (wrong shape, degenerate, non-finite)."""


def _as_xy(name: str, value: object, *, min_len: int = 1) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < min_len:
        raise DeformationError(f"{name}: expected an (N, 2) array with N >= {min_len}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DeformationError(f"{name}: contains non-finite coordinates")
    return arr


class MLSDeformer:
    """MLS deformation of fixed rest points by moving control points (ref. [25]).

    Parameters
    ----------
    rest_points : (V, 2) float array
        Points to deform (mesh vertices, junctions …), any units, at rest.
    rest_controls : (C, 2) float array
        Control points at rest, same units; they need not coincide with points.
    kind : {"rigid", "similarity", "affine"}
        The class of local transform (Schaefer et al. §2.1–2.3). ``"rigid"`` has the
        least distortion; ``"affine"`` needs control points that are not collinear.
    alpha : float
        Weight exponent, ``w_i = 1 / |p_i - v|^(2 alpha)``; must be > 0.

    Attributes
    ----------
    n_points, n_controls : int
    affine_conditioning : float
        For ``kind="affine"``: the smallest ratio of eigenvalues (min/max) of the weighted
        moment matrix over all points (1 = isotropic, -> 0 = collinear controls); ``1.0``
        for the other kinds.

    Raises
    ------
    DeformationError
        Bad shapes, non-finite values, ``alpha <= 0``, fewer than 2 distinct control
        points (1 for ``affine``: 3 non-collinear ones) or an unknown ``kind``.
    """

    def __init__(
        self,
        rest_points: np.ndarray,
        rest_controls: np.ndarray,
        *,
        kind: DeformKind = "rigid",
        alpha: float = 1.0,
    ) -> None:
        if kind not in DEFORM_KINDS:
            raise DeformationError(f"kind: expected one of {DEFORM_KINDS}, got {kind!r}")
        if not (np.isfinite(alpha) and alpha > 0):
            raise DeformationError(f"alpha: expected a positive number, got {alpha!r}")
        v = _as_xy("rest_points", rest_points, min_len=0)
        p = _as_xy("rest_controls", rest_controls, min_len=1)
        self.kind: DeformKind = kind
        self.alpha = float(alpha)
        self.n_points = int(v.shape[0])
        self.n_controls = int(p.shape[0])
        self.affine_conditioning = 1.0

        extent = float(np.ptp(p, axis=0).max()) if len(p) > 1 else 0.0
        if extent <= 0.0:
            raise DeformationError(
                f"rest_controls: expected at least 2 distinct control points, got {len(p)} coinciding ones"
            )
        # Squared distances in units of the control extent: weights are scale-free and
        # stay far from overflow for any alpha used in practice.
        d2 = ((v[:, None, :] - p[None, :, :]) ** 2).sum(-1) / extent**2  # (V, C)
        nearest = np.argmin(d2, axis=1) if self.n_points else np.zeros(0, np.int64)
        snapped = d2[np.arange(self.n_points), nearest] <= _SNAP_REL**2
        d2[snapped] = 1.0  # any finite value; these rows are overwritten below
        w = d2 ** (-self.alpha)  # w_i = 1 / |p_i - v|^(2 alpha)
        wn = w / w.sum(axis=1, keepdims=True)  # normalised weights: p* = wn @ p
        p_star = wn @ p  # (V, 2)
        p_hat = p[None, :, :] - p_star[:, None, :]  # (V, C, 2)
        v_hat = v - p_star  # (V, 2)

        if kind == "affine":
            # Schaefer et al. §2.1:
            #   f_a(v) = (v - p*) (sum_i w_i p̂_i^T p̂_i)^-1 sum_j w_j p̂_j^T q̂_j + q*
            m = np.einsum("vc,vca,vcb->vab", w, p_hat, p_hat)
            eig = np.linalg.eigvalsh(m)
            ratio = eig[:, 0] / np.maximum(eig[:, 1], np.finfo(float).tiny)
            ratio = np.where(snapped, 1.0, ratio)
            self.affine_conditioning = float(ratio.min()) if self.n_points else 1.0
            if self.affine_conditioning < _AFFINE_MIN_RATIO:
                raise DeformationError(
                    "rest_controls: affine MLS needs control points that are not collinear "
                    f"(moment-matrix eigenvalue ratio {self.affine_conditioning:.1e})"
                )
            minv = np.linalg.inv(np.where(snapped[:, None, None], np.eye(2), m))
            a = np.einsum("va,vab,vcb->vc", v_hat, minv, p_hat) * w  # A_j (Schaefer et al. §2.1)
            # sum_j A_j (q_j - q*) + q*  with q* = wn @ q: fold q* into one matrix.
            b = a + (1.0 - a.sum(axis=1, keepdims=True)) * wn
            self._matrix: np.ndarray = b
        else:
            # Complex form: conj(p̂_i) v̂ = p̂_i·v̂ + i (p̂_i × v̂), i.e. Schaefer's A_i
            # (§2.2) written as the complex number of its similarity 2x2 block.
            pc = p_hat[..., 0] + 1j * p_hat[..., 1]  # (V, C)
            vc = v_hat[:, 0] + 1j * v_hat[:, 1]  # (V,)
            c = w * np.conj(pc) * vc[:, None]  # w_i A_i
            if kind == "similarity":
                mu_s = (w * (pc.real**2 + pc.imag**2)).sum(axis=1, keepdims=True)  # μ_s
                c = c / mu_s
                # f_s(v) = sum_i q̂_i A_i / μ_s + q*, with q* folded in: one linear map.
                c = c + (1.0 - c.sum(axis=1, keepdims=True)) * wn
            else:
                # f_vec(v) = sum_i q̂_i A_i = sum_i (c_i - (sum_k c_k) wn_i) q_i; the
                # correction vanishes in exact arithmetic but keeps round-off unbiased.
                c = c - c.sum(axis=1, keepdims=True) * wn
                self._wn = wn
                self._len = np.abs(vc)  # |v - p*|
            # Complex coefficients as real and imaginary halves (the kernels compute
            # z q = (Re z q_x - Im z q_y, Re z q_y + Im z q_x)).
            self._matrix = np.hstack([c.real, c.imag])
        if snapped.any():
            rows = np.nonzero(snapped)[0]
            one_hot = np.zeros((len(rows), self.n_controls))
            one_hot[np.arange(len(rows)), nearest[rows]] = 1.0
            if kind == "rigid":
                self._matrix[rows] = 0.0
                self._wn[rows] = one_hot
                self._len[rows] = 0.0
            elif kind == "similarity":
                self._matrix[rows] = np.hstack([one_hot, np.zeros_like(one_hot)])
            else:
                self._matrix[rows] = one_hot
        if kind == "rigid":
            # One row per point: [Re B | Im B | wn] gives f_vec and q* in one pass.
            self._matrix = np.hstack([self._matrix, self._wn])
            del self._wn
        self._coef = np.ascontiguousarray(self._matrix, dtype=np.float64)
        del self._matrix
        self.snapped = snapped

    def deform(self, targets: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
        """Deformed positions of the rest points when the controls move to ``targets``.

        Parameters
        ----------
        targets : (C, 2) float array
            Target positions ``q_i`` of the control points, same units as the rest pose.
        out : (V, k) float64 array with k >= 2, optional
            Written in place (its first two columns; e.g. a 3D vertex array whose z is
            already set) and returned; default a new ``(V, 2)`` array.

        Returns
        -------
        (V, 2) float64 array, or ``out``
        """
        q = np.asarray(targets, dtype=np.float64)
        if q.shape != (self.n_controls, 2):
            raise DeformationError(f"targets: expected shape ({self.n_controls}, 2), got {q.shape}")
        if out is None:
            out = np.empty((self.n_points, 2))
        elif out.dtype != np.float64 or out.ndim != 2 or out.shape[0] != self.n_points or out.shape[1] < 2:
            raise DeformationError(
                f"out: expected a float64 ({self.n_points}, >=2) array, got {out.dtype} {out.shape}"
            )
        qx = np.ascontiguousarray(q[:, 0])
        qy = np.ascontiguousarray(q[:, 1])
        if self.kind == "rigid":
            _deform_rigid(self._coef, self._len, qx, qy, out)  # Schaefer et al. §2.3
        elif self.kind == "similarity":
            _deform_similarity(self._coef, qx, qy, out)
        else:
            _deform_affine(self._coef, qx, qy, out)
        return out


def mls_deform(
    points: np.ndarray,
    controls: np.ndarray,
    targets: np.ndarray,
    *,
    kind: DeformKind = "rigid",
    alpha: float = 1.0,
) -> np.ndarray:
    """One-shot MLS: ``MLSDeformer(points, controls, kind=kind, alpha=alpha).deform(targets)``.

    Parameters
    ----------
    points : (V, 2) float array
    controls, targets : (C, 2) float array

    Returns
    -------
    (V, 2) float64 array
    """
    return MLSDeformer(points, controls, kind=kind, alpha=alpha).deform(targets)
