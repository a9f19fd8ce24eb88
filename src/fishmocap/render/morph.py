"""The exact layout's morph targets (:func:`.gltf.export_glb`): the rigid part of each
frame taken out (2D Procrustes about the view axis), a PCA basis of what is left, and the
rank that gives the smallest file within the tolerance (with residual joints)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: frames used to build the PCA basis (all frames are projected and checked)
_PCA_FRAMES = 2000


def _kabsch_z(ref: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the rotation about z and translation best mapping ``ref`` onto ``pts``.

    ref : (V, 3) centred; pts : (N, V, 3). Returns angles (N,) and translations (N, 3).
    """
    t = pts.mean(axis=1)
    q = pts - t[:, None, :]
    dot = np.einsum("vi,nvi->n", ref[:, :2], q[:, :, :2])
    cross = np.einsum("v,nv->n", ref[:, 0], q[:, :, 1]) - np.einsum("v,nv->n", ref[:, 1], q[:, :, 0])
    return np.arctan2(cross, dot), t


def _rotate_z(p: np.ndarray, angle: np.ndarray, *, inverse: bool = False) -> np.ndarray:
    """Rotate (N, V, 3) points about z by per-frame angles (N,)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    if inverse:
        s = -s
    out = p.copy()
    out[:, :, 0] = c * p[:, :, 0] - s * p[:, :, 1]
    out[:, :, 1] = s * p[:, :, 0] + c * p[:, :, 1]
    return out


def _orthonormal_columns(y: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the span of ``y``'s columns (Cholesky-QR style, twice).

    From the small Gram matrix instead of a Householder QR, which OpenBLAS runs slowly on
    tall, thin blocks; directions below 1e-7 of the largest (relative) are dropped.
    """
    y = y / np.maximum(np.linalg.norm(y, axis=0), 1e-300)
    for _ in range(2):
        w, u = np.linalg.eigh(y.T @ y)
        ok = w > max(w[-1], 0.0) * 1e-14
        y = y @ (u[:, ok] / np.sqrt(w[ok]))
    return y


def _top_eigh(a: np.ndarray, k: int, *, iters: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest eigenpairs of the symmetric PSD ``a`` (n, n), largest first.

    Block subspace iteration (seeded, so exports are reproducible) with 16 extra
    vectors and a Rayleigh–Ritz step: (n, n) × (n, k + 16) products instead of a full
    O(n³) eigendecomposition (3–5 s for 1,800 frames). Dense below 300 frames.
    """
    n = len(a)
    if n <= 300 or k + 16 >= n // 2:
        evals, evecs = np.linalg.eigh(a)
        return evals[::-1][:k], evecs[:, ::-1][:, :k]
    q = np.random.default_rng(0).standard_normal((n, k + 16))
    for i in range(iters + 1):
        q = _orthonormal_columns(a @ q if i < iters else q)
    evals, u = np.linalg.eigh(q.T @ a @ q)
    return evals[::-1][:k], (q @ u)[:, ::-1][:, :k]


def _pca_basis(d: np.ndarray, k_max: int) -> np.ndarray:
    """Orthonormal rows spanning the main directions of the rows of ``d`` (N, D).

    The Gram matrix of (at most ``_PCA_FRAMES``) frames is formed in float32 (the cost),
    its eigenvectors in float64; rows are re-orthonormalised, so float32 noise in the
    smallest components only makes them slightly less optimal (every frame is projected
    and its residual measured exactly afterwards).
    """
    n = d.shape[0]
    if k_max <= 0 or n == 0:
        return np.zeros((0, d.shape[1]))
    sub = d if n <= _PCA_FRAMES else d[np.linspace(0, n - 1, _PCA_FRAMES).round().astype(int)]
    s32 = sub.astype(np.float32)
    gram = (s32 @ s32.T).astype(np.float64)  # (n, n): cheap when frames ≪ coordinates
    evals, evecs = _top_eigh(gram, min(k_max, len(gram)))
    keep = evals > max(evals[0], 0.0) * 1e-9
    k = int(keep.sum())
    if k == 0:
        return np.zeros((0, d.shape[1]))
    rows = (evecs[:, :k].T @ sub) / np.sqrt(evals[:k])[:, None]
    # symmetric re-orthonormalisation, (R Rᵀ)^(-1/2) R: k × k work, keeps the order
    ev, u = np.linalg.eigh(rows @ rows.T)
    return (u / np.sqrt(np.maximum(ev, 1e-30))) @ u.T @ rows


def _dilate(mask: np.ndarray) -> np.ndarray:
    """``mask`` (N, …) grown by one frame before and after every True."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    return out


@dataclass(frozen=True)
class _Costs:
    """Bytes the file spends per morph target, residual joint, residual key, for the skin."""

    target: float
    joint: float
    key: float
    skin: float


def _choose_rank(
    d: np.ndarray,
    basis: np.ndarray,
    n_vertices: int,
    tol: float,
    costs: _Costs | None,
    *,
    step: int = 8,
) -> tuple[int, np.ndarray]:
    """How many leading basis rows to keep. Returns (k, weights (N, k_all)).

    ``costs`` None (no residual joints): the fewest rows that keep every vertex of every
    frame within ``tol`` (all of them if none does). Otherwise the count, on a grid of
    ``step`` (refined to 1 where PCA alone meets the tolerance), whose file is smallest:
    k targets plus one residual joint per vertex that is ever further than ``tol`` off and
    one key for each such vertex-frame and its two neighbours (zero keys). The residual
    shrinks as rows are added; float32 is plenty for choosing (the exported file's error
    is measured exactly afterwards).
    """
    w = d @ basis.T
    n, k_all = len(d), len(basis)
    w32, b32 = w.astype(np.float32), basis.astype(np.float32)
    r = d.astype(np.float32)
    tol2 = float(tol) ** 2

    def over() -> np.ndarray:
        rv = r.reshape(n, n_vertices, 3)
        return np.einsum("nvi,nvi->nv", rv, rv) > tol2

    def fit_at(k_from: int, k_to: int) -> None:
        if k_to > k_from:
            r[:] -= w32[:, k_from:k_to] @ b32[k_from:k_to]
        elif k_to < k_from:
            r[:] += w32[:, k_to:k_from] @ b32[k_to:k_from]

    if costs is None:
        fit_at(0, k_all)
        if over().any():
            return k_all, w
        lo, hi, at = 0, k_all, k_all  # invariant: hi meets the tolerance
        while lo < hi:
            mid = (lo + hi) // 2
            fit_at(at, mid)
            at = mid
            if over().any():
                lo = mid + 1
            else:
                hi = mid
        return hi, w

    best_k, best_cost = k_all, float("inf")
    prev, at = -1, 0
    grid = sorted({*range(0, k_all + 1, max(1, step)), k_all})
    for k in grid:
        if k * costs.target >= best_cost:
            break  # more targets only cost more
        fit_at(at, k)
        at = k
        m = over()
        if not m.any():
            # PCA alone suffices from k on: the fewest in (prev, k], no joints
            k0 = k
            for j in range(k - 1, prev, -1):
                fit_at(at, j)
                at = j
                if over().any():
                    break
                k0 = j
            if k0 * costs.target < best_cost:
                best_k, best_cost = k0, k0 * costs.target
            break
        cost = (
            k * costs.target
            + costs.skin
            + int(m.any(axis=0).sum()) * costs.joint
            + int(_dilate(m).sum()) * costs.key
        )
        if cost < best_cost:
            best_k, best_cost = k, cost
        prev = k
    return best_k, w
