"""The fold guard: find triangles a deformation turned over, and untangle them.

MLS (ref. [25]) cannot stop a triangle from inverting where the requested shape overlaps
itself; :class:`FoldGuard` is the cheap post-check after each deformation of a 2D model
(:class:`~fishmocap.retarget.twolevel.Retargeter` runs it) and its numba kernels: a
Gauss-Seidel relaxation of the interior around a fold, then a per-vertex max-min
projection for what is still turned over. Mesh repair, not part of Alg. 2–3: only mesh
vertices move, never the control points (bone lengths and angles are untouched).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from ..geometry import triangle_signed_areas

__all__ = ["FOLD_MAX_MOVE", "FoldGuard"]

#: FoldGuard's default ``max_move``, in a vertex's mean edge lengths. Stage 2's moves
#: add up over its sweeps and could carry one vertex far from its neighbours: 1,243 world
#: px on the mirrored mermaid (6 s generated swim, output frame 94: a spike across the
#: whole frame, which also zoomed the follow camera out). At 100 edges that spike is cut
#: to a few hundred px and a fin pressed deep into the belly (test_cartoon_swim's captured
#: folds, which need over 70) is still untangled with its exact angles; tighter bounds
#: trade spikes for folds (docs/animators.md, ``benchmarks/bench_gltf.py --rig
#: --fold-max-move 3``). None: unbounded, as before.
FOLD_MAX_MOVE: float | None = 100.0


class _Adjacency(NamedTuple):
    """The mesh's precomputed CSR adjacency, as the relaxation kernel reads it."""

    adj_ptr: np.ndarray  # vertex -> neighbours: adj_idx[adj_ptr[v]:adj_ptr[v + 1]]
    adj_idx: np.ndarray
    vt_ptr: np.ndarray  # vertex -> incident triangles: vt_idx[vt_ptr[v]:vt_ptr[v + 1]]
    vt_idx: np.ndarray
    interior: np.ndarray  # (V,) bool: not on the outline (may move in stage 1)
    inv_deg: np.ndarray  # (V,) 1 / neighbour count


class _Relaxation(NamedTuple):
    """Stage 1's schedule (see :class:`FoldGuard`'s parameters of the same names)."""

    rings: int
    max_iter: int
    grows: int
    check_every: int
    patience: int
    budget: int
    omega: float


class FoldGuard:
    """Cheap post-check of a deformed 2D mesh: find inverted triangles and untangle them.

    MLS (ref. [25]) cannot stop a triangle from inverting where the requested shape
    overlaps itself (a fat model bent as hard as a thin fish, a fin pressed onto the
    body). After each deformation the signed areas are compared with the rest pose's
    (one numba pass over the triangles, ~10 µs at 6 k triangles: all it costs when
    nothing is folded); where a triangle has turned over (or shrunk below ``min_ratio``
    of its rest area), the interior vertices within ``rings`` rings of it are relaxed
    toward the mean of their neighbours (Gauss-Seidel sweeps, ``omega`` > 1 over-relaxes;
    precomputed CSR adjacency; outline vertices stay) until no triangle there is
    folded. The region grows by two rings when that is not enough (``grows`` stages).
    Control points are not vertices, so bone lengths and angles are untouched.

    Bounded cost: every ``check_every`` sweeps the folded triangles around the region
    are counted; relaxing stops when the count has not improved for ``patience`` checks
    (a fold whose outline itself crosses cannot be untangled with the outline held) or
    when ``budget`` neighbour reads have been spent, and the region is left at the
    state with the fewest folded triangles seen, never worse than MLS gave. 100 k reads
    are about 0.2 ms; on the models of docs/retargeting.md the frames left with a fold
    are the same as when relaxing without limits (the earlier Jacobi version, 4–9 ms
    per folded frame), the folded triangles left 0–20 % more (``omega`` 1.5: fewer
    on the tropical fish, but more hibiscus frames keep a fold).

    Stage 2 (``project``): what is still turned over, outline included (a fin pressed
    onto the body folds the outline over the layer inside it), is untangled one vertex
    at a time: each vertex of such a triangle (not the ``fixed`` ones) goes to the
    nearest point where all its triangles keep ``min_ratio``, or, where no point does,
    to where the smallest of their ratios is largest (a 2-variable max-min problem
    solved exactly; at most about one rest edge per move); sweeps until every triangle
    touched keeps ``project_settle``, at most ``project_sweeps`` sweeps and
    ``project_budget`` moves, kept only if fewer triangles are turned over and none
    worse. Only mesh vertices move: the control points, and with them every bone length
    and angle, are untouched. The default budget (300 sweeps, 30 000 moves) is what a
    captured fin turned deep into the belly needs (up to ~30 000 moves, 10–18 ms; 1 000
    left such frames folded); it is spent only in frames that fold.

    Note ``min_ratio`` compares areas in the units of ``rest`` and of the points checked:
    :class:`Retargeter` checks world points against the local rest pose, so its effective
    threshold is ``min_ratio / scale_k**2``.

    Parameters
    ----------
    rest : (V, 2) float array
        Rest positions (any orientation; each triangle's rest sign is its reference).
    triangles : (T, 3) int array
    max_move : float or None
        Stage 2 moves a vertex at most this many of its mean edge lengths (scaled by the
        frame's median stretch); None: unbounded; negative (default): :data:`FOLD_MAX_MOVE`.
    """

    def __init__(
        self,
        rest: np.ndarray,
        triangles: np.ndarray,
        *,
        min_ratio: float = 0.02,
        rings: int = 2,
        max_iter: int = 60,
        grows: int = 3,
        check_every: int = 5,
        patience: int = 1,
        budget: int = 100_000,
        omega: float = 1.0,
        project: bool = True,
        project_sweeps: int = 300,
        project_budget: int = 30_000,
        project_settle: float = 0.005,
        fixed: np.ndarray | None = None,
        max_move: float | None = -1.0,
    ) -> None:
        self.tris = np.ascontiguousarray(triangles, dtype=np.int64)
        rest = np.asarray(rest, dtype=np.float64)[:, :2]
        n = len(rest)
        area = triangle_signed_areas(rest, self.tris)
        # Degenerate rest triangles have no orientation to keep: never count them.
        tiny = np.abs(area) <= 1e-12 * max(float(np.abs(area).max(initial=0.0)), 1e-300)
        self.rest_area = np.where(tiny, np.inf, area)
        self._inv_rest = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, area))  # 0: never folded
        self.min_ratio, self.rings, self.max_iter = float(min_ratio), int(rings), int(max_iter)
        self.grows, self.check_every, self.patience = int(grows), int(check_every), int(patience)
        self.budget = int(budget)
        self.omega = float(omega)
        self.last_left = 0  # inverted triangles fix() left in its last call
        self.project, self.project_sweeps = bool(project), int(project_sweeps)
        self.project_budget = int(project_budget)
        self.project_settle = float(project_settle)
        self.max_move = FOLD_MAX_MOVE if max_move is not None and max_move < 0 else max_move
        self._fixed = np.zeros(n, dtype=np.bool_)
        if fixed is not None:
            self._fixed[np.asarray(fixed, dtype=np.int64)] = True
        # Precomputed adjacency (CSR): vertex → neighbours, vertex → incident triangles.
        e = np.vstack([self.tris[:, [0, 1]], self.tris[:, [1, 2]], self.tris[:, [2, 0]]])
        key = np.sort(e, axis=1)
        uniq, count = np.unique(key, axis=0, return_counts=True)
        on_outline = np.zeros(n, dtype=bool)
        on_outline[uniq[count == 1].ravel()] = True
        self._on_outline = on_outline
        self._interior = ~on_outline
        both = np.vstack([uniq, uniq[:, ::-1]])
        self._adj_ptr, self._adj_idx = _csr(both[:, 0], both[:, 1], n)
        self._inv_deg = 1.0 / np.maximum(np.diff(self._adj_ptr), 1).astype(np.float64)
        self._vt_ptr, self._vt_idx = _csr(
            self.tris.ravel(), np.repeat(np.arange(len(self.tris), dtype=np.int64), 3), n
        )
        self._adjacency = _Adjacency(
            self._adj_ptr, self._adj_idx, self._vt_ptr, self._vt_idx, self._interior, self._inv_deg
        )
        # for the bound on stage 2's moves: the edges, their rest lengths, each vertex's mean
        self._edges = uniq
        self._edge_len = np.maximum(np.hypot(*(rest[uniq[:, 0]] - rest[uniq[:, 1]]).T), 1e-300)
        self._vertex_edge = np.bincount(uniq.ravel(), np.repeat(self._edge_len, 2), n) / np.maximum(
            np.bincount(uniq.ravel(), minlength=n), 1
        )

    def ratios(self, xy: np.ndarray) -> np.ndarray:
        """Signed area / rest signed area per triangle, ``(T,)`` (< 0: inverted)."""
        return triangle_signed_areas(xy, self.tris) / self.rest_area

    @property
    def usable(self) -> np.ndarray:
        return np.abs(self.rest_area) < np.inf

    def count(self, xy: np.ndarray) -> int:
        """Triangles (with a rest orientation) turned over or below ``min_ratio``."""
        return int(_count_folded(_as_f64_xy(xy), self.tris, self._inv_rest, self.min_ratio))

    def _bound_moves(self, out: np.ndarray, before: np.ndarray) -> bool:
        """Shorten stage 2's moves to at most ``max_move`` of a vertex's mean edge (rest
        length × the frame's median edge stretch); True if any was (see
        :data:`FOLD_MAX_MOVE`)."""
        d = out - before
        moved = np.hypot(d[:, 0], d[:, 1])
        e = self._edges
        stretch = np.hypot(*(before[e[:, 0]] - before[e[:, 1]]).T) / self._edge_len
        limit = float(self.max_move or 0.0) * self._vertex_edge * float(np.median(stretch))
        far = moved > limit
        if not far.any():
            return False
        out[far] = before[far] + d[far] * (limit[far] / moved[far])[:, None]
        return True

    def fix(self, xy: np.ndarray, *, inplace: bool = False) -> tuple[np.ndarray, int]:
        """Untangle ``xy`` (V, 2); returns (fixed copy, or ``xy`` itself when nothing is
        folded or ``inplace``; folded triangles found)."""
        v = _as_f64_xy(xy)
        n_bad = int(_count_folded(v, self.tris, self._inv_rest, self.min_ratio))
        self.last_left = 0
        if not n_bad:
            return xy, 0
        out = v if inplace and v is xy else np.array(v, dtype=np.float64, copy=True)
        # from the attributes on each call: callers may tune them (the live loop does)
        schedule = _Relaxation(self.rings, self.max_iter, self.grows, self.check_every,
                               self.patience, self.budget, self.omega)
        self.last_left = int(_untangle(
            out, self.tris, self._inv_rest, self.min_ratio, self._adjacency, schedule
        ))
        if self.project:
            # Stage 2: what the relaxation left turned over (ratio <= 0), outline included.
            before = out.copy() if self.max_move is not None else out
            self.last_left = int(
                _project_untangle(
                    out,
                    self.tris,
                    self._inv_rest,
                    self.min_ratio,
                    self._vt_ptr,
                    self._vt_idx,
                    self._fixed,
                    self.project_sweeps,
                    self.project_budget,
                    self.project_settle,
                )
            )
            if self.max_move is not None and self._bound_moves(out, before):
                self.last_left = int(_count_folded(out, self.tris, self._inv_rest, 0.0))
        else:
            self.last_left = int(_count_folded(out, self.tris, self._inv_rest, 0.0))
        if inplace and out is not xy:
            xy[:, :2] = out
            return xy, n_bad
        return out, n_bad


def _as_f64_xy(xy: np.ndarray) -> np.ndarray:
    """``xy`` itself when it is already a float64 (V, 2) array, else a float64 copy."""
    v = np.asarray(xy)
    if v.dtype != np.float64 or v.ndim != 2 or v.shape[1] != 2:
        v = np.ascontiguousarray(np.asarray(v, dtype=np.float64)[:, :2])
    return v


def _csr(rows: np.ndarray, cols: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Compressed rows: ``cols[ptr[i]:ptr[i + 1]]`` are the entries of row i."""
    order = np.argsort(rows, kind="stable")
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=ptr[1:])
    return ptr, np.ascontiguousarray(cols[order], dtype=np.int64)


@numba.njit(cache=True, nogil=True, inline="always")
def _is_folded(xy, tris, inv_rest, min_ratio, t):  # pragma: no cover - numba
    inv = inv_rest[t]
    if inv == 0.0:
        return False
    a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
    ax, ay = xy[a, 0], xy[a, 1]
    area = 0.5 * ((xy[b, 0] - ax) * (xy[c, 1] - ay) - (xy[b, 1] - ay) * (xy[c, 0] - ax))
    return area * inv < min_ratio


@numba.njit(cache=True, nogil=True)
def _count_folded(xy, tris, inv_rest, min_ratio):  # pragma: no cover - numba
    n = 0
    for t in range(tris.shape[0]):
        if _is_folded(xy, tris, inv_rest, min_ratio, t):
            n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _count_folded_in(xy, tris, inv_rest, min_ratio, tlist, nt):  # pragma: no cover - numba
    n = 0
    for k in range(nt):
        if _is_folded(xy, tris, inv_rest, min_ratio, tlist[k]):
            n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _untangle(out, tris, inv_rest, min_ratio, adjacency, schedule):  # pragma: no cover - numba
    """FoldGuard's relaxation in place on ``out`` (``adjacency``: an :class:`_Adjacency`,
    ``schedule``: a :class:`_Relaxation`); returns the folded triangles left."""
    adj_ptr, adj_idx, vt_ptr, vt_idx, interior, inv_deg = adjacency
    rings, max_iter, grows, check_every, patience, budget, omega = schedule
    nv, nt_all = out.shape[0], tris.shape[0]
    bad = np.empty(nt_all, np.int64)
    nb = 0
    for t in range(nt_all):
        if _is_folded(out, tris, inv_rest, min_ratio, t):
            bad[nb] = t
            nb += 1
    region = np.zeros(nv, np.bool_)
    tmark = np.zeros(nt_all, np.bool_)
    level = np.empty(nv, np.int64)
    nxt = np.empty(nv, np.int64)
    idx = np.empty(nv, np.int64)
    near = np.empty(nt_all, np.int64)
    best = np.empty((nv, 2))
    work = 0
    for stage in range(grows):
        if nb == 0 or work >= budget:
            break
        region[:] = False
        nl = 0
        for k in range(nb):
            for c in range(3):
                v = tris[bad[k], c]
                if not region[v]:
                    region[v] = True
                    level[nl] = v
                    nl += 1
        for _ in range(rings + 2 * stage):  # a stubborn fold: relax a wider region
            nn = 0
            for k in range(nl):
                v = level[k]
                for e in range(adj_ptr[v], adj_ptr[v + 1]):
                    u = adj_idx[e]
                    if not region[u]:
                        region[u] = True
                        nxt[nn] = u
                        nn += 1
            level, nxt = nxt, level
            nl = nn
        ni = 0
        sweep = 0
        for v in range(nv):
            if region[v] and interior[v]:
                idx[ni] = v
                ni += 1
                sweep += adj_ptr[v + 1] - adj_ptr[v]
        if ni == 0:
            break
        tmark[:] = False
        nt = 0
        for k in range(ni):
            v = idx[k]
            for e in range(vt_ptr[v], vt_ptr[v + 1]):
                t = vt_idx[e]
                if not tmark[t]:
                    tmark[t] = True
                    near[nt] = t
                    nt += 1
        best_n = _count_folded_in(out, tris, inv_rest, min_ratio, near, nt)
        for k in range(ni):
            best[k, 0] = out[idx[k], 0]
            best[k, 1] = out[idx[k], 1]
        stale = 0
        for it in range(max_iter):
            for k in range(ni):  # Gauss-Seidel sweep, over-relaxed toward the neighbours' mean
                v = idx[k]
                sx = 0.0
                sy = 0.0
                for e in range(adj_ptr[v], adj_ptr[v + 1]):
                    u = adj_idx[e]
                    sx += out[u, 0]
                    sy += out[u, 1]
                out[v, 0] += omega * (sx * inv_deg[v] - out[v, 0])
                out[v, 1] += omega * (sy * inv_deg[v] - out[v, 1])
            work += sweep
            if (it + 1) % check_every == 0 or it == max_iter - 1 or work >= budget:
                n_here = _count_folded_in(out, tris, inv_rest, min_ratio, near, nt)
                if n_here < best_n:
                    best_n = n_here
                    stale = 0
                    for k in range(ni):
                        best[k, 0] = out[idx[k], 0]
                        best[k, 1] = out[idx[k], 1]
                else:
                    stale += 1
                if n_here == 0 or stale >= patience or work >= budget:
                    break
        for k in range(ni):  # the best state seen (never worse than the input)
            out[idx[k], 0] = best[k, 0]
            out[idx[k], 1] = best[k, 1]
        nb = 0
        for t in range(nt_all):
            if _is_folded(out, tris, inv_rest, min_ratio, t):
                bad[nb] = t
                nb += 1
    return nb


@numba.njit(cache=True, nogil=True, inline="always")
def _others(tris, t, v):  # pragma: no cover - numba
    """The two other vertices of triangle ``t`` after ``v``, in its winding order."""
    if tris[t, 0] == v:
        return tris[t, 1], tris[t, 2]
    if tris[t, 1] == v:
        return tris[t, 2], tris[t, 0]
    return tris[t, 0], tris[t, 1]


@numba.njit(cache=True, nogil=True)
def _project_vertex(out, v, tris, inv_rest, beta, vt_ptr, vt_idx, passes):  # pragma: no cover - numba
    """Move vertex ``v`` into the half-planes where each incident triangle keeps at least
    ``beta`` of its rest area (cyclic projections, each step at most 0.3 × the rest
    triangle's size)."""
    x0 = out[v, 0]
    x1 = out[v, 1]
    for _ in range(passes):
        moved = False
        for e in range(vt_ptr[v], vt_ptr[v + 1]):
            t = vt_idx[e]
            inv = inv_rest[t]
            if inv == 0.0:
                continue
            b, c = _others(tris, t, v)
            sg = 1.0 if inv > 0.0 else -1.0
            bx, by, cx, cy = out[b, 0], out[b, 1], out[c, 0], out[c, 1]
            # signed area of (x, b, c) = ½ (b × c) + ½ x × (b − c): linear in x
            nx = 0.5 * sg * (by - cy)
            ny = -0.5 * sg * (bx - cx)
            ra = 1.0 / abs(inv)  # |rest area|
            h = beta * ra - sg * 0.5 * (bx * cy - by * cx)
            val = nx * x0 + ny * x1
            nn = nx * nx + ny * ny
            if val < h and nn > 0.0:
                f = (h - val) / nn * 1.0001
                step = f * np.sqrt(nn)
                cap = 0.3 * np.sqrt(ra)
                if step > cap:
                    f *= cap / step
                x0 += f * nx
                x1 += f * ny
                moved = True
        if not moved:
            break
    out[v, 0] = x0
    out[v, 1] = x1


@numba.njit(cache=True, nogil=True)
def _untangle_vertex(out, v, tris, inv_rest, beta, vt_ptr, vt_idx, g, e):  # pragma: no cover
    """Move vertex ``v`` to the nearest point where each incident triangle keeps at least
    ``beta`` of its rest area (exact projection onto that polygon); where there is no
    such point, to where the smallest of their area ratios is largest (a small linear
    program, solved by enumerating its vertices). ``g``, ``e``: scratch, (k, 2), (k,).
    Each triangle's ratio is linear in the vertex: ``g[t] · x + e[t]``."""
    k = 0
    for q in range(vt_ptr[v], vt_ptr[v + 1]):
        t = vt_idx[q]
        inv = inv_rest[t]
        if inv == 0.0:
            continue
        b, c = _others(tris, t, v)
        bx, by, cx, cy = out[b, 0], out[b, 1], out[c, 0], out[c, 1]
        # ratio = inv · ½ (b − x) × (c − x) = inv · ½ (b × c + x × (b − c)): linear in x
        g[k, 0] = 0.5 * inv * (by - cy)
        g[k, 1] = -0.5 * inv * (bx - cx)
        e[k] = 0.5 * inv * (bx * cy - by * cx)
        k += 1
    if k == 0:
        return
    x0, y0 = out[v, 0], out[v, 1]
    cap = 0.0  # each move at most about one rest edge
    for q in range(vt_ptr[v], vt_ptr[v + 1]):
        if inv_rest[vt_idx[q]] != 0.0:
            cap = max(cap, 2.0 / abs(inv_rest[vt_idx[q]]))
    cap = np.sqrt(cap)
    lo = np.inf
    for i in range(k):
        lo = min(lo, g[i, 0] * x0 + g[i, 1] * y0 + e[i])
    if lo >= beta:
        return
    tol = 1e-12
    target = beta * 1.01
    best_d = np.inf
    bx_, by_ = x0, y0
    for i in range(k):  # nearest point on one constraint line
        nn = g[i, 0] * g[i, 0] + g[i, 1] * g[i, 1]
        if nn <= 0.0:
            continue
        f = (target - (g[i, 0] * x0 + g[i, 1] * y0 + e[i])) / nn
        if f <= 0.0:
            continue
        px, py = x0 + f * g[i, 0], y0 + f * g[i, 1]
        ok = True
        for j in range(k):
            if g[j, 0] * px + g[j, 1] * py + e[j] < beta - tol:
                ok = False
                break
        if ok:
            d = (px - x0) ** 2 + (py - y0) ** 2
            if d < best_d:
                best_d, bx_, by_ = d, px, py
    if best_d == np.inf:
        for i in range(k):  # corners of the polygon: two constraint lines meet
            for j in range(i + 1, k):
                det = g[i, 0] * g[j, 1] - g[i, 1] * g[j, 0]
                if abs(det) <= 1e-300:
                    continue
                ri, rj = target - e[i], target - e[j]
                px = (ri * g[j, 1] - rj * g[i, 1]) / det
                py = (g[i, 0] * rj - g[j, 0] * ri) / det
                ok = True
                for m in range(k):
                    if g[m, 0] * px + g[m, 1] * py + e[m] < beta - tol:
                        ok = False
                        break
                if ok:
                    d = (px - x0) ** 2 + (py - y0) ** 2
                    if d < best_d:
                        best_d, bx_, by_ = d, px, py
    if best_d == np.inf:
        # empty: maximise the smallest ratio (three constraints active at the optimum)
        best_s = lo
        for i in range(k):
            for j in range(i + 1, k):
                for m in range(j + 1, k):
                    # g·x − s = −e for i, j, m
                    a11, a12, a21, a22, a31, a32 = g[i, 0], g[i, 1], g[j, 0], g[j, 1], g[m, 0], g[m, 1]
                    # subtract row i from j and m to eliminate s
                    c11, c12, d1 = a21 - a11, a22 - a12, e[i] - e[j]
                    c21, c22, d2 = a31 - a11, a32 - a12, e[i] - e[m]
                    det = c11 * c22 - c12 * c21
                    if abs(det) <= 1e-300:
                        continue
                    px = (d1 * c22 - d2 * c12) / det
                    py = (c11 * d2 - c21 * d1) / det
                    sv = np.inf
                    for q in range(k):
                        sv = min(sv, g[q, 0] * px + g[q, 1] * py + e[q])
                    if sv > best_s + tol:
                        best_s, bx_, by_ = sv, px, py
    d = np.sqrt((bx_ - x0) ** 2 + (by_ - y0) ** 2)
    f = 1.0 if d <= cap else cap / d
    out[v, 0] = x0 + f * (bx_ - x0)
    out[v, 1] = y0 + f * (by_ - y0)


@numba.njit(cache=True, nogil=True)
def _project_untangle(
    out, tris, inv_rest, beta, vt_ptr, vt_idx, fixed, max_sweeps, budget, settle
):  # numba
    """FoldGuard stage 2, in place: each vertex of a turned-over triangle (outline ones
    too, ``fixed`` ones not) is moved to the nearest point where its triangles keep
    ``beta`` of their rest area, or where none is empty, to where the smallest of their
    ratios is largest (:func:`_untangle_vertex`; local max-min untangling); Gauss-Seidel
    sweeps over the triangles touched until none is below ``settle`` (a margin that
    float32 vertices keep), or ``max_sweeps`` / ``budget`` vertex moves. Kept only if
    fewer triangles are turned over and none is worse than before; returns how many
    are turned over."""
    nt_all = tris.shape[0]
    cand = np.empty(nt_all, np.int64)
    tmark = np.zeros(nt_all, np.bool_)
    nc = 0
    for t in range(nt_all):
        if inv_rest[t] != 0.0 and _area_ratio(out, tris, inv_rest, t) <= 0.0:
            cand[nc] = t
            tmark[t] = True
            nc += 1
    n0 = nc
    if n0 == 0:
        return 0
    worst0 = 0.0
    for k in range(nc):
        worst0 = min(worst0, _area_ratio(out, tris, inv_rest, cand[k]))
    vmark = np.zeros(out.shape[0], np.bool_)
    vlist = np.empty(out.shape[0], np.int64)
    saved = np.empty((out.shape[0], 2))
    nv = 0
    bad = np.empty(nt_all, np.int64)
    gs = np.empty((64, 2))
    es = np.empty(64)
    work = 0
    for _ in range(max_sweeps):
        if work >= budget:
            break
        nb = 0
        for k in range(nc):
            t = cand[k]
            if inv_rest[t] != 0.0 and _area_ratio(out, tris, inv_rest, t) < settle:
                bad[nb] = t
                nb += 1
        if nb == 0:
            break
        for k in range(nb):
            for cc in range(3):
                v = tris[bad[k], cc]
                if fixed[v]:
                    continue
                if not vmark[v]:
                    vmark[v] = True
                    vlist[nv] = v
                    saved[nv, 0] = out[v, 0]
                    saved[nv, 1] = out[v, 1]
                    nv += 1
                if vt_ptr[v + 1] - vt_ptr[v] > 64:
                    _project_vertex(out, v, tris, inv_rest, beta, vt_ptr, vt_idx, 20)
                else:
                    _untangle_vertex(out, v, tris, inv_rest, beta, vt_ptr, vt_idx, gs, es)
                work += 1
                for e in range(vt_ptr[v], vt_ptr[v + 1]):
                    u = vt_idx[e]
                    if not tmark[u]:
                        tmark[u] = True
                        cand[nc] = u
                        nc += 1
    n1 = 0
    worst1 = 0.0
    for k in range(nc):
        t = cand[k]
        if inv_rest[t] != 0.0:
            r = _area_ratio(out, tris, inv_rest, t)
            worst1 = min(worst1, r)
            if r <= 0.0:
                n1 += 1
    if n1 >= n0 or worst1 < worst0:  # no better (fewer turned over, none worse): restore
        for k in range(nv):
            out[vlist[k], 0] = saved[k, 0]
            out[vlist[k], 1] = saved[k, 1]
        return n0
    return n1


@numba.njit(cache=True, nogil=True, inline="always")
def _area_ratio(xy, tris, inv_rest, t):  # pragma: no cover - numba
    a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
    ax, ay = xy[a, 0], xy[a, 1]
    area = 0.5 * ((xy[b, 0] - ax) * (xy[c, 1] - ay) - (xy[b, 1] - ay) * (xy[c, 0] - ax))
    return area * inv_rest[t]
