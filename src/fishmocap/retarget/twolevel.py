"""Two-level motion retargeting (paper §V A–C): Alg. 2, Alg. 3, global motion, Eq. 11.

A captured pose M is reduced to its *motion parameters* (:func:`pose_parameters`): the
centre, the heading (angle of ``M.m_dir``) and the angle of every segment the
retargeting uses, measured relative to the heading (local motion, §I). The model is
rebuilt from those angles with its own bone lengths L (Alg. 1), so bone lengths are kept
exactly and every captured segment angle is reproduced exactly, whatever is done to the
parameters in between (interpolation, Kalman filtering, bridging untracked frames).

Local frame of the model: origin at the rest centre, the rest ``m_dir`` along +x; image
orientation (x right, y down), so the fish's left is -y. 3D models (PCA-aligned, y up,
§V) are mirrored into image orientation first (``y_img = -y_model``); their z is kept.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numba
import numpy as np

from ..animation import Animation
from ..errors import FishmocapError, NoFishError
from ..model import TargetModel, compute_skeleton
from ..motion import FishPose, Motion
from . import edits as edits_mod
from . import smoothing
from .mls import DEFORM_KINDS, DeformKind, MLSDeformer

__all__ = [
    "MotionModelMismatchError",
    "RetargetError",
    "Retargeter",
    "control_names",
    "kalman_noise",
    "param_size",
    "pose_parameters",
    "retarget_motion",
]


class RetargetError(FishmocapError, ValueError):
    """Retargeting inputs that do not fit together (bad option, bad override, bad frame)."""


class MotionModelMismatchError(RetargetError):
    """The motion's medial-axis sampling (u_num, l_num) differs from the model's rest pose."""


# Reference directions (relative to the heading) the segment angles are measured from, so
# that a straight fish has all-zero parameters and no angle sits on the ±π seam:
# toward the head 0, toward the tail π, the left fin -π/2 (left = (m.y, -m.x)), right +π/2.
_REF_UP, _REF_LOW, _REF_L, _REF_R = 0.0, np.pi, -np.pi / 2, np.pi / 2


#: MLS steps in which a curled 2D model's rest is unrolled onto the straight fish
#: (:attr:`Retargeter.straightened`): each small enough for FoldGuard to leave no fold.
STRAIGHTEN_STEPS = 6


def control_names(u_num: int, l_num: int) -> tuple[str, ...]:
    """Names of E.C (Eq. 8) in the order the retargeter stores them (motion-file names)."""
    return (
        "center",
        *(f"up_axis[{i}]" for i in range(u_num)),
        *(f"low_axis[{i}]" for i in range(l_num)),
        "head",
        "tail",
        "jun_tl",
        "jun_tr",
        "jun_bl",
        "jun_br",
        "l_fin",
        "r_fin",
    )


AngleMode = Literal["absolute", "relative"]
ANGLE_MODES = ("absolute", "relative")
FinClampMode = Literal["on_fold", "always"]
FIN_CLAMP_MODES = ("on_fold", "always")


def param_size(u_num: int, l_num: int) -> int:
    """Length of a motion-parameter vector: centre (2), heading, u + l + 4 segment angles."""
    return 3 + u_num + l_num + 4


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _angle(d: np.ndarray) -> np.ndarray:
    return np.arctan2(d[..., 1], d[..., 0])


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def pose_parameters(pose: FishPose) -> np.ndarray:
    """The motion parameters of a captured pose M (Alg. 2 lines 1–6, Alg. 3 lines 3–4).

    Parameters
    ----------
    pose : FishPose
        Captured pose, source pixels.

    Returns
    -------
    (3 + u_num + l_num + 4,) float64
        ``[center_x, center_y, heading, up_angle[0..u-1], low_angle[0..l-1], head_angle,
        tail_angle, l_fin_angle, r_fin_angle]``: the centre in source px, the heading
        ``angle(M.m_dir)`` and each segment's angle in radians *relative to the heading*
        and to its reference direction (toward head 0, toward tail π, left fin -π/2,
        right fin +π/2), wrapped to [-π, π).
    """
    th = float(np.arctan2(pose.m_dir[1], pose.m_dir[0]))
    up_prev = np.vstack([pose.center, pose.up_axis[:-1]])  # Alg. 2, line 3
    low_prev = np.vstack([pose.center, pose.low_axis[:-1]])  # line 4
    up = _angle(pose.up_axis - up_prev) - _REF_UP  # line 5
    low = _angle(pose.low_axis - low_prev) - _REF_LOW  # line 6
    head = _angle(pose.head - pose.up_axis[-1]) - _REF_UP  # line 1
    tail = _angle(pose.tail - pose.low_axis[-1]) - _REF_LOW  # line 2
    lf = _angle(pose.l_fin - pose.jun_tl) - _REF_L  # Alg. 3, line 3
    rf = _angle(pose.r_fin - pose.jun_tr) - _REF_R  # line 4
    rel = np.concatenate([up, low, [head, tail, lf, rf]]) - th  # local motion (§I)
    return np.concatenate([pose.center, [th], _wrap(rel)])


def _local_angles(c: np.ndarray, u_num: int, l_num: int) -> np.ndarray:
    """Segment angles of control points ``c`` (E.C order, local frame: heading 0), as
    :func:`pose_parameters` measures them (without the centre and heading)."""
    n = 1 + u_num + l_num
    centre, up, low = c[0], c[1 : 1 + u_num], c[1 + u_num : n]
    head, tail, jtl, jtr, lf, rf = c[n], c[n + 1], c[n + 2], c[n + 3], c[n + 6], c[n + 7]
    a_up = _angle(up - np.vstack([centre, up[:-1]])) - _REF_UP
    a_low = _angle(low - np.vstack([centre, low[:-1]])) - _REF_LOW
    rest = [
        _angle(head - up[-1]) - _REF_UP,
        _angle(tail - low[-1]) - _REF_LOW,
        _angle(lf - jtl) - _REF_L,
        _angle(rf - jtr) - _REF_R,
    ]
    return _wrap(np.concatenate([a_up, a_low, rest]))


#: FoldGuard's default ``max_move``, in a vertex's mean edge lengths. Stage 2's moves
#: add up over its sweeps and could carry one vertex far from its neighbours: 1,243 world
#: px on the mirrored mermaid (6 s generated swim, output frame 94: a spike across the
#: whole frame, which also zoomed the follow camera out). At 100 edges that spike is cut
#: to a few hundred px and a fin pressed deep into the belly (test_cartoon_swim's captured
#: folds, which need over 70) is still untangled with its exact angles; tighter bounds
#: trade spikes for folds (docs/animators.md, ``benchmarks/bench_gltf.py --rig
#: --fold-max-move 3``). None: unbounded, as before.
FOLD_MAX_MOVE: float | None = 100.0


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
        area = _signed_areas(rest, self.tris)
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
        # for the bound on stage 2's moves: the edges, their rest lengths, each vertex's mean
        self._edges = uniq
        self._edge_len = np.maximum(np.hypot(*(rest[uniq[:, 0]] - rest[uniq[:, 1]]).T), 1e-300)
        self._vertex_edge = np.bincount(uniq.ravel(), np.repeat(self._edge_len, 2), n) / np.maximum(
            np.bincount(uniq.ravel(), minlength=n), 1
        )

    def ratios(self, xy: np.ndarray) -> np.ndarray:
        """Signed area / rest signed area per triangle, ``(T,)`` (< 0: inverted)."""
        return _signed_areas(xy, self.tris) / self.rest_area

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
        self.last_left = int(_untangle(
            out,
            self.tris,
            self._inv_rest,
            self.min_ratio,
            self._adj_ptr,
            self._adj_idx,
            self._vt_ptr,
            self._vt_idx,
            self._interior,
            self._inv_deg,
            self.rings,
            self.max_iter,
            self.grows,
            self.check_every,
            self.patience,
            self.budget,
            self.omega,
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


def _signed_areas(v: np.ndarray, tris: np.ndarray) -> np.ndarray:
    a, b, c = v[tris[:, 0], :2], v[tris[:, 1], :2], v[tris[:, 2], :2]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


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
def _untangle(
    out,
    tris,
    inv_rest,
    min_ratio,
    adj_ptr,
    adj_idx,
    vt_ptr,
    vt_idx,
    interior,
    inv_deg,
    rings,
    max_iter,
    grows,
    check_every,
    patience,
    budget,
    omega,
):  # pragma: no cover - numba
    """FoldGuard's relaxation in place on ``out``; returns the folded triangles left."""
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


class Retargeter:
    """Retarget captured poses onto one target model (paper §V A–C).

    Parameters
    ----------
    model : TargetModel
        The explicit model E with rest control points and skeleton L (model units).
    deform : {"rigid", "similarity", "affine"}
        The MLS variant (ref. [25]) used for both levels. With ``"affine"`` the implicit
        level falls back to ``"similarity"`` when the body control points are (nearly)
        collinear, as for any straight fish (see :attr:`implicit_kind`).
    init_len : float
        The captured fish's medial-axis length in the first tracking frame, source px
        (Eq. 11); ``compute_skeleton(pose).body_len`` of that frame's pose.
    alpha : float
        MLS weight exponent (ref. [25]: 1). 1.5 keeps each control point's influence more
        local: fewer folds where neighbouring controls disagree (measured, docs).
    fin_margin : float or None
        Degrees: a fin bone is kept at least this far from its base chord (jun_t → jun_b,
        deformed by the body), so that it never lies on the body (see :meth:`_limit_fin`).
    fin_limit : float or None
        Degrees: a fin turns at most this far from its rest angle to its base chord.
        Within these limits the captured fin angle is reproduced exactly; beyond, it is
        held at the limit (:attr:`fin_limited` counts it). ``None`` for both: the paper's
        unconstrained Alg. 3.
    fin_clamp : {"on_fold", "always"}
        When the fin limits apply. ``"on_fold"`` (default): the captured fin angles are
        used as they are (Alg. 3) and a frame is solved again with the limits only where
        that leaves a folded triangle after the post-check and the limits fold less
        (:attr:`fin_clamped_frames`, :attr:`fin_clamp_max_deg`); 3D models, which have no
        fold check, keep the captured angles. ``"always"``: every frame is limited.
    untangle : bool
        2D models: run :class:`FoldGuard` after every deformation.
    angles : {"absolute", "relative"}
        ``"absolute"`` (paper, Alg. 2–3): each model segment takes the captured angle
        (relative to ``M.m_dir``), so a model whose rest pose is bent is straightened to
        the fish's axis. ``"relative"``: each segment takes its *rest* angle plus the
        captured angle's change since ``reference``, so a curled model keeps its curl and
        the motion is transferred as deviations; bone lengths stay exact either way.
    reference : FishPose, optional
        ``angles="relative"`` only (required there): the first tracking frame's pose, the
        one whose medial-axis length is ``init_len`` (Eq. 11). See :meth:`set_reference`.
    straighten : bool
        2D models with ``angles="absolute"`` whose rest pose is curled (the straight
        fish's pose, deformed straight from the rest, folds triangles): deform every frame
        from a *straightened rest* made once here instead (see :attr:`straightened`), so
        that a frame costs what it costs for a straight model. Models whose straight pose
        does not fold are deformed from their rest as in Alg. 3, unchanged.

    Attributes
    ----------
    scale_k : float
        ``L.body_len / init_len`` of Eq. 11 (model units per source pixel).
    names : tuple of str
        Control-point names, see :func:`control_names`.
    implicit_kind : str
        The MLS variant actually used for the implicit model I.
    rest_angles : (u_num + l_num + 4,) float
        The model's segment angles at rest, ordered and measured as in
        :func:`pose_parameters` (local frame, heading 0).
    notes : list of str
        Warnings about the model, e.g. control points that (nearly) coincide at rest.
    straightened : bool
        The final MLS (Alg. 3, line 7) deforms from the straightened rest: the mesh
        unrolled onto the straight fish (every body angle 0, the fins at their rest angle
        to their base chord) in :data:`STRAIGHTEN_STEPS` small MLS steps, each untangled
        by :class:`FoldGuard` with its offline budgets. MLS of a curled rest onto a swimming
        fish turned hundreds of triangles over in most frames (a curled shark: FoldGuard
        10-20 ms in one frame of five, 12x the cartoon fish's retarget in the live loop);
        from the straightened rest the deformation per frame is as small as for a straight
        model. Control points, bone lengths and angles are the same either way.

    Raises
    ------
    RetargetError
        Bad ``deform`` or ``init_len``, or a model whose skeleton does not match its rest pose.
    """

    def __init__(
        self,
        model: TargetModel,
        *,
        deform: DeformKind = "rigid",
        init_len: float,
        alpha: float = 1.25,
        fin_margin: float | None = 20.0,
        fin_limit: float | None = 30.0,
        untangle: bool = True,
        angles: AngleMode = "absolute",
        reference: FishPose | None = None,
        fin_clamp: FinClampMode = "on_fold",
        straighten: bool = True,
    ) -> None:
        if angles not in ANGLE_MODES:
            raise RetargetError(f"angles: expected 'absolute' or 'relative', got {angles!r}")
        if angles == "relative" and reference is None:
            raise RetargetError(
                "reference: angles='relative' needs the first tracking frame's pose (the one "
                "that sets init_len, Eq. 11)"
            )
        if deform not in DEFORM_KINDS:
            raise RetargetError(f"deform: expected one of {DEFORM_KINDS}, got {deform!r}")
        if not (isinstance(init_len, int | float) and np.isfinite(init_len) and init_len > 0):
            raise RetargetError(f"init_len: expected a positive length in pixels, got {init_len!r}")
        rest, sk = model.rest, model.skeleton
        self.u_num, self.l_num = rest.u_num, rest.l_num
        if len(sk.up_len) != self.u_num or len(sk.low_len) != self.l_num:
            raise RetargetError(
                f"model: skeleton has {len(sk.up_len)}/{len(sk.low_len)} up/low bones but the "
                f"rest pose has u_num={self.u_num}, l_num={self.l_num}"
            )
        self.model = model
        self.deform_kind: DeformKind = deform
        self.init_len = float(init_len)
        self.scale_k = float(sk.body_len) / self.init_len  # Eq. 11
        self.names = control_names(self.u_num, self.l_num)
        self._index = {n: i for i, n in enumerate(self.names)}
        self._skeleton = sk
        self._up_len = np.asarray(sk.up_len, dtype=np.float64)
        self._low_len = np.asarray(sk.low_len, dtype=np.float64)

        # Model → image orientation → local frame (rest centre at 0, rest m_dir = +x).
        flip = np.array([1.0, -1.0]) if model.kind == "mesh3d" else np.array([1.0, 1.0])
        self._flip = flip
        m_dir = rest.m_dir * flip
        centre = rest.center * flip
        r0 = _rot(-float(np.arctan2(m_dir[1], m_dir[0])))

        def local(p: np.ndarray) -> np.ndarray:
            return (np.atleast_2d(p) * flip - centre) @ r0.T

        pts = {
            n: local(rest.point(n))[0]
            for n in (
                "center",
                "head",
                "tail",
                "jun_tl",
                "jun_tr",
                "jun_bl",
                "jun_br",
                "l_fin",
                "r_fin",
            )
        }
        rest_c = np.vstack(
            [
                pts["center"],
                local(rest.up_axis),
                local(rest.low_axis),
                pts["head"],
                pts["tail"],
                *(pts[n] for n in ("jun_tl", "jun_tr", "jun_bl", "jun_br", "l_fin", "r_fin")),
            ]
        )
        self.rest_controls_local = rest_c  # (C, 2) E.C at rest, local frame
        # The model's own segment angles at rest (local frame: heading 0), in the order of
        # pose_parameters(): the base 'relative' mode adds the captured change to.
        self.rest_angles = _local_angles(rest_c, self.u_num, self.l_num)
        self.angles: AngleMode = angles
        self._angle_offset: np.ndarray | None = None  # added to the captured angles
        if angles == "relative":
            self.set_reference(reference)  # type: ignore[arg-type]
        self.rest_vertices_local = local(model.vertices[:, :2])  # (V, 2) E.V
        self._z = model.vertices[:, 2].copy() if model.is_3d else None
        n_body = 1 + self.u_num + self.l_num + 2
        self._n_body = n_body
        body, junctions = rest_c[:n_body], rest_c[n_body : n_body + 4]

        # Implicit model I (Eq. 7): the junctions are ordinary vertices of I; only they are
        # needed by Alg. 3, so the fast path deforms just them (Alg. 2, line 12).
        self.implicit_kind: DeformKind = deform
        if deform == "affine":
            try:
                jd = MLSDeformer(junctions, body, kind="affine", alpha=alpha)
                if jd.affine_conditioning < 1e-3:
                    raise ValueError
            except (ValueError, FishmocapError):
                self.implicit_kind = "similarity"
        self._alpha = alpha
        self._junction_mls = MLSDeformer(junctions, body, kind=self.implicit_kind, alpha=alpha)
        self._implicit_mls: MLSDeformer | None = None  # built on demand (previews, Fig. 5c)
        self._explicit_mls = MLSDeformer(  # Alg. 3, line 7
            self.rest_vertices_local, rest_c, kind=deform, alpha=alpha
        )
        # Post-check (2D models): untangle triangles MLS turned over. A 3D mesh's top-view
        # projection overlaps itself at rest, so its projected areas say nothing.
        # Vertices that are control points (the junctions, Eq. 7) stay where MLS put them.
        on_control = np.flatnonzero(self._explicit_mls.snapped)
        self._checker = (
            None if model.is_3d else FoldGuard(self.rest_vertices_local, model.triangles, fixed=on_control)
        )
        self.guard = self._checker if untangle else None
        self.straightened = False
        self.folds_found = 0  # folded triangles met (and untangled) so far
        self.frames_untangled = 0
        self.frames_folded = 0  # frames left with a folded triangle (2D)
        # Fin limits (see _limit_fin): which side of its base chord each fin lies at rest.
        if fin_clamp not in FIN_CLAMP_MODES:
            raise RetargetError(f"fin_clamp: expected 'on_fold' or 'always', got {fin_clamp!r}")
        self.fin_clamp: FinClampMode = fin_clamp
        self.fin_limited = 0  # how many fin angles were limited so far
        self.fin_clamped_frames = 0  # on_fold: frames solved again with the fin limits
        self.fin_clamp_max_deg = 0.0  # ... and the largest change of a fin angle there
        self._fin_lim: list[tuple[float, float, float]] | None = None
        if fin_margin is not None or fin_limit is not None:
            m = float(np.deg2rad(fin_margin or 0.0))
            self._fin_lim = []
            for t, b, f in ((0, 2, 4), (1, 3, 5)):
                jt, jb, tip = junctions[t], junctions[b], rest_c[n_body + f]
                c = float(np.arctan2(*(jb - jt)[::-1]))
                beta = float(_wrap(np.array(float(np.arctan2(*(tip - jt)[::-1])) - c)))
                sign = 1.0 if beta >= 0 else -1.0
                beta *= sign
                lim = np.inf if fin_limit is None else float(np.deg2rad(fin_limit))
                lo = max(min(m, beta), beta - lim)
                hi = min(max(np.pi - m, beta), beta + lim)
                self._fin_lim.append((sign, lo, hi))
        if straighten and untangle and self._checker is not None and angles == "absolute":
            self._straighten(model.triangles, on_control)
        # Control points (nearly) on top of each other at rest get different targets from
        # different bones; MLS then folds the mesh between them. Say so, once.
        self.notes: list[str] = []
        d = np.linalg.norm(rest_c[:, None] - rest_c[None], axis=-1)
        close = np.argwhere(np.triu(d < 0.01 * sk.body_len, k=1))
        for i, j in close:
            self.notes.append(
                f"model: control points {self.names[i]} and {self.names[j]} are only "
                f"{d[i, j]:.2g} units apart at rest; the mesh may fold between them"
            )

    def _straight_angles(self, t: float) -> np.ndarray:
        """Segment angles a fraction ``t`` of the way from the rest pose to the straight
        fish (body angles 0; each fin at its rest angle to its base chord)."""
        u, lo = self.u_num, self.l_num
        rest = self.rest_angles
        a = rest.copy()
        a[: u + lo + 2] = rest[: u + lo + 2] + t * _wrap(-rest[: u + lo + 2])
        body = self._body_local(np.zeros(3), a)
        jun = self._junction_mls.deform(body)
        n = self._n_body
        rj = self.rest_controls_local[n : n + 4]
        for k, (it, ib) in enumerate(((0, 2), (1, 3))):  # left fin, right fin
            chord0 = float(np.arctan2(*(rj[ib] - rj[it])[::-1]))
            chord = float(np.arctan2(*(jun[ib] - jun[it])[::-1]))
            a[u + lo + 2 + k] = rest[u + lo + 2 + k] + (chord - chord0)  # turned with its base
        return a

    def _straighten(self, triangles: np.ndarray, fixed: np.ndarray) -> None:
        """The straightened rest (see :attr:`straightened`), where the straight pose folds."""
        def controls(t: float) -> np.ndarray:
            a = self._straight_angles(t)
            return self._assemble(*self._local_parts_from(a))

        target = controls(1.0)
        if self._checker.count(self._explicit_mls.deform(target)) == 0:
            return  # a straight (or gently bent) model: Alg. 3 from its rest, as it is
        guard = FoldGuard(self.rest_vertices_local, triangles, fixed=fixed)  # offline budgets
        verts, ctrl = self.rest_vertices_local, controls(0.0)
        for step in range(1, STRAIGHTEN_STEPS + 1):
            c = controls(step / STRAIGHTEN_STEPS)
            mls = MLSDeformer(verts, ctrl, kind=self.deform_kind, alpha=self._alpha)
            verts, _ = guard.fix(mls.deform(c), inplace=True)
            ctrl = c
        self._explicit_mls = MLSDeformer(verts, ctrl, kind=self.deform_kind, alpha=self._alpha)
        self._checker = FoldGuard(verts, triangles, fixed=np.flatnonzero(self._explicit_mls.snapped))
        self.guard = self._checker
        self.straightened = True

    def _local_parts_from(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """:meth:`_local_parts` for segment angles ``a`` as :meth:`segment_angles` gives them."""
        body = self._body_local(np.zeros(3), a)
        jun = self._junction_mls.deform(body)
        u, lo = self.u_num, self.l_num
        return body, jun, float(a[u + lo + 2] + _REF_L), float(a[u + lo + 3] + _REF_R)

    def set_init_len(self, init_len: float) -> None:
        """Eq. 11 for another first tracking frame: only ``scale_k`` depends on ``init_len``
        (the MLS weights and the fold check depend on the rest pose alone), so the live
        loop builds the retargeter before the first frame and sets this when it comes."""
        if not (isinstance(init_len, int | float) and np.isfinite(init_len) and init_len > 0):
            raise RetargetError(f"init_len: expected a positive length in pixels, got {init_len!r}")
        self.init_len = float(init_len)
        self.scale_k = float(self._skeleton.body_len) / self.init_len  # Eq. 11

    # -- parameters → local control points ------------------------------------------------

    def check_pose(self, pose: FishPose, *, where: str = "pose") -> None:
        """Raise :class:`MotionModelMismatchError` if ``pose`` is sampled unlike the model."""
        if pose.u_num != self.u_num or pose.l_num != self.l_num:
            raise MotionModelMismatchError(
                f"{where}: captured with u_num={pose.u_num}, l_num={pose.l_num} but the model's "
                f"rest pose has u_num={self.u_num}, l_num={self.l_num}; capture again or rebuild "
                "the model with the same numbers"
            )

    def set_reference(self, pose: FishPose) -> None:
        """``angles='relative'``: measure the captured angles' change from ``pose``.

        Each model segment is then set to its rest angle plus (captured angle − the angle
        of the same segment in ``pose``), so ``pose`` itself gives the rest shape, turned
        and moved by the global transform (§V C) only.
        """
        self.check_pose(pose, where="reference")
        ref = pose_parameters(pose)[3:]
        self._angle_offset = _wrap(self.rest_angles - ref)

    def segment_angles(self, params: np.ndarray) -> np.ndarray:
        """The angles the model's segments are set to (local frame, before the fin limits).

        ``params[3:]`` (absolute, paper Alg. 2–3) or ``rest_angles + params[3:] −
        reference`` (``angles='relative'``).
        """
        a = params[3:]
        return a if self._angle_offset is None else a + self._angle_offset

    def _body_local(self, params: np.ndarray, a: np.ndarray | None = None) -> np.ndarray:
        """Alg. 2 lines 7–11: I.C in the local frame from bone lengths L and the angles."""
        u, lo = self.u_num, self.l_num
        if a is None:
            a = self.segment_angles(params)
        up_dir = a[:u] + _REF_UP
        low_dir = a[u : u + lo] + _REF_LOW
        up = np.cumsum(self._up_len[:, None] * np.stack([np.cos(up_dir), np.sin(up_dir)], 1), 0)
        low = np.cumsum(
            self._low_len[:, None] * np.stack([np.cos(low_dir), np.sin(low_dir)], 1), 0
        )  # lines 8–9: sequential construction from I.C.center = 0 (line 7)
        hd, td = a[u + lo] + _REF_UP, a[u + lo + 1] + _REF_LOW
        head = up[-1] + self._skeleton.head_len * np.array([np.cos(hd), np.sin(hd)])  # line 10
        tail = low[-1] + self._skeleton.tail_len * np.array([np.cos(td), np.sin(td)])  # line 11
        return np.vstack([np.zeros((1, 2)), up, low, head, tail])

    def local_controls(self, params: np.ndarray, *, clamp: bool | None = None) -> np.ndarray:
        """E.C in the local frame (Alg. 2, then Alg. 3 lines 1–6), ``(C, 2)`` model units.

        ``clamp``: apply the fin limits (:meth:`_limit_fin`); default: only with
        ``fin_clamp="always"`` (with ``"on_fold"`` :meth:`solve` decides per frame).
        """
        body, jun, lf, rf = self._local_parts(params)
        if clamp is None:
            clamp = self.fin_clamp == "always"
        if clamp:
            lf, _ = self._limit_fin(lf, jun[0], jun[2], 0)
            rf, _ = self._limit_fin(rf, jun[1], jun[3], 1)
        return self._assemble(body, jun, lf, rf)

    def _local_parts(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Body control points I.C, deformed junctions and the two requested fin angles."""
        a = self.segment_angles(params)
        body = self._body_local(params, a)
        jun = self._junction_mls.deform(body)  # Alg. 2, line 12: deformed junctions of I.V
        u, lo = self.u_num, self.l_num
        lf, rf = a[u + lo + 2] + _REF_L, a[u + lo + 3] + _REF_R  # Alg. 3, lines 3–4
        return body, jun, float(lf), float(rf)

    def _assemble(self, body: np.ndarray, jun: np.ndarray, lf: float, rf: float) -> np.ndarray:
        sk = self._skeleton
        l_fin = jun[0] + sk.l_fin_len * np.array([np.cos(lf), np.sin(lf)])  # Alg. 3, line 5
        r_fin = jun[1] + sk.r_fin_len * np.array([np.cos(rf), np.sin(rf)])  # line 6
        return np.vstack([body, jun, l_fin, r_fin])  # lines 1–2: body from I.C, jun from I.V

    def _limit_fin(
        self, angle: float, jun_t: np.ndarray, jun_b: np.ndarray, side: int
    ) -> tuple[float, bool]:
        """Keep a fin bone out of the body: its angle from its base chord within limits.

        The base chord runs from the fin's front junction to its rear one (deformed by the
        body, Alg. 2 line 12). A fin bone turned across that line lies on the body and
        the mesh must fold at the fin's base; ``fin_margin`` keeps it that far off the
        chord on both ends (the rest angle is always allowed). Returns ``(angle, held)``.
        """
        if self._fin_lim is None:
            return angle, False
        sign, lo, hi = self._fin_lim[side]
        c = float(np.arctan2(jun_b[1] - jun_t[1], jun_b[0] - jun_t[0]))
        b = sign * float(_wrap(np.array(angle - c)))  # > 0: outside the body
        if lo <= b <= hi:
            return angle, False
        below = (lo - b) % (2 * np.pi)
        above = (b - hi) % (2 * np.pi)
        return c + sign * (lo if below <= above else hi), True

    def world_transform(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """§V C: rotation (rest forward → M.m_dir) and translation k·M.center (Eq. 11).

        Returns ``(R (2, 2), t (2,))`` with ``world = local @ R.T + t``.
        """
        return _rot(float(params[2])), self.scale_k * params[:2]  # Eq. 11

    def world_controls(self, params: np.ndarray) -> np.ndarray:
        """E.C in world units, ``(C, 2)``: source px × ``scale_k``, x right, y down."""
        r, t = self.world_transform(params)
        return self.local_controls(params) @ r.T + t

    def _override_index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise RetargetError(
                f"overrides: unknown control point {name!r}; expected one of "
                f"center, head, tail, l_fin, r_fin, jun_*, up_axis[0..{self.u_num - 1}], "
                f"low_axis[0..{self.l_num - 1}]"
            ) from None

    def solve(
        self, params: np.ndarray, *, overrides: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Deform E from motion parameters; ``(vertices (V, 2|3), controls (C, 2))``, world.

        With ``fin_clamp="on_fold"`` (default) the captured fin angles are used exactly;
        only when the result keeps a folded triangle after :class:`FoldGuard` is the frame
        solved again with the fin limits, and that result is kept if it folds less
        (:attr:`fin_clamped_frames`, :attr:`fin_clamp_max_deg` record it).
        """
        body, jun, lf, rf = self._local_parts(params)
        r, t = self.world_transform(params)
        always = self.fin_clamp == "always"
        lf0, rf0 = lf, rf
        held = 0
        if always:
            lf, hl = self._limit_fin(lf, jun[0], jun[2], 0)
            rf, hr = self._limit_fin(rf, jun[1], jun[3], 1)
            held = int(hl) + int(hr)
        targets = self._apply_overrides(self._assemble(body, jun, lf, rf) @ r.T + t, overrides)
        # MLS commutes with rigid motions of the targets, so deforming the local rest pose
        # straight onto world targets is Alg. 3 line 7 followed by §V C in one product.
        if self._z is not None:  # 3D: x, y from MLS written next to the kept z
            verts = np.empty((len(self._z), 3))
            verts[:, 2] = self._z
            self.fin_limited += held
            return self._explicit_mls.deform(targets, out=verts), targets
        xy, left = self._deform_checked(targets)
        if left and not always and self._fin_lim is not None:
            # Alg. 3 with the captured fin angles folds here: try the fin limits instead.
            lf, hl = self._limit_fin(lf0, jun[0], jun[2], 0)
            rf, hr = self._limit_fin(rf0, jun[1], jun[3], 1)
            if hl or hr:
                t2 = self._apply_overrides(self._assemble(body, jun, lf, rf) @ r.T + t, overrides)
                xy2, left2 = self._deform_checked(t2)
                if left2 < left:
                    xy, targets, held, left = xy2, t2, int(hl) + int(hr), left2
                    self.fin_clamped_frames += 1
                    dev = max(abs(float(_wrap(np.array(lf - lf0)))), abs(float(_wrap(np.array(rf - rf0)))))
                    self.fin_clamp_max_deg = max(self.fin_clamp_max_deg, float(np.rad2deg(dev)))
        self.fin_limited += held
        if left:
            self.frames_folded += 1
        return xy, targets

    def _apply_overrides(self, targets: np.ndarray, overrides: Mapping[str, Any] | None) -> np.ndarray:
        if overrides:
            for name, value in overrides.items():
                p = np.asarray(value, dtype=np.float64)
                if p.shape != (2,) or not np.all(np.isfinite(p)):
                    raise RetargetError(f"overrides[{name!r}]: expected a finite (x, y) pair, got {value!r}")
                targets[self._override_index(name)] = p
        return targets

    def _deform_checked(self, targets: np.ndarray) -> tuple[np.ndarray, int]:
        """2D: the final MLS, then FoldGuard; ``(vertices, folded triangles left)``."""
        xy = self._explicit_mls.deform(targets)
        if self.guard is not None:
            xy, n_bad = self.guard.fix(xy, inplace=True)
            if n_bad:
                self.folds_found += n_bad
                self.frames_untangled += 1
            return xy, self.guard.last_left
        return xy, (self._checker.count(xy) if self._checker is not None else 0)

    def controls_dict(self, controls: np.ndarray) -> dict[str, np.ndarray]:
        """``(C, 2)`` control array → ``{name: (2,)}`` in motion-file names."""
        return {n: controls[i].copy() for i, n in enumerate(self.names)}

    def retarget_pose(
        self, pose: FishPose, *, overrides: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Retarget one captured pose (Alg. 2, Alg. 3, §V C).

        Parameters
        ----------
        pose : FishPose
            Captured pose in source pixels; its u_num/l_num must match the model's.
        overrides : dict of str to (2,) float, optional
            World-space targets for named control points (``'l_fin'``, ``'up_axis[2]'`` …),
            applied to E.C before the final MLS (interactive editing).

        Returns
        -------
        vertices : (V, 2) or (V, 3) float64
            World positions of E.V (3D models keep their z, toward the viewer).
        controls : dict of str to (2,) float64
            World positions of E.C, motion-file names (see :func:`control_names`).
        """
        self.check_pose(pose)
        verts, ctrl = self.solve(pose_parameters(pose), overrides=overrides)
        return verts, self.controls_dict(ctrl)

    def implicit_vertices(self, pose: FishPose) -> np.ndarray:
        """The deformed implicit model I.V in world units (Fig. 5c), ``(V + 4, 2)``.

        The mesh vertices deformed with the body control points only, followed by the four
        junctions; the fins keep their rest shape relative to the body. For previews only:
        :meth:`retarget_pose` deforms just the junctions at this level.
        """
        self.check_pose(pose)
        params = pose_parameters(pose)
        if self._implicit_mls is None:
            n = self._n_body
            pts = np.vstack([self.rest_vertices_local, self.rest_controls_local[n : n + 4]])
            self._implicit_mls = MLSDeformer(
                pts, self.rest_controls_local[:n], kind=self.implicit_kind, alpha=self._alpha
            )
        r, t = self.world_transform(params)
        return self._implicit_mls.deform(self._body_local(params) @ r.T + t)


def kalman_noise(
    pose0: FishPose, init_len: float, params: smoothing.KalmanParams | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Process / measurement noise of the Kalman filter on the motion parameters (§V C).

    From the segment lengths of the first tracking frame's pose (source px) and Eq. 11's
    ``init_len``; :func:`retarget_motion` and the live loop both use it.
    """
    sk0 = compute_skeleton(pose0)
    seg = np.r_[sk0.up_len, sk0.low_len, sk0.head_len, sk0.tail_len, sk0.l_fin_len, sk0.r_fin_len]
    return smoothing.kalman_noise(seg, init_len, params)  # parameter order


def _first_tracked(motion: Motion, first_frame: int | None) -> FishPose:
    if first_frame is None:
        return motion.tracked_frames[0].pose  # type: ignore[return-value]
    for f in motion.frames:
        if f.index == first_frame:
            if f.pose is None:
                raise RetargetError(
                    f"first_frame: frame {first_frame} has no tracked fish; pick a tracked frame"
                )
            return f.pose
    lo, hi = motion.frames[0].index, motion.frames[-1].index
    raise RetargetError(f"first_frame: expected a frame index in {lo}..{hi}, got {first_frame}")


def retarget_motion(
    motion: Motion,
    model: TargetModel,
    *,
    interp: int = 5,
    smooth: str = "kalman",
    deform: DeformKind = "rigid",
    first_frame: int | None = None,
    edits: Sequence[Any] | None = None,
    progress: bool = True,
    max_gap: int = 15,
    kalman: smoothing.KalmanParams | None = None,
    alpha: float = 1.25,
    fin_margin: float | None = 20.0,
    fin_limit: float | None = 30.0,
    untangle: bool = True,
    angles: AngleMode = "absolute",
    fin_clamp: FinClampMode = "on_fold",
) -> Animation:
    """Retarget a whole captured motion onto a model (paper §V, Alg. 2–3, Eq. 11).

    Parameters
    ----------
    motion : Motion
        Captured motion (source px); untracked frames are allowed.
    model : TargetModel
        The target; its rest pose must have the motion's u_num and l_num.
    interp : int
        Linearly interpolated frames between consecutive source frames (paper: 5); 0 = off.
    smooth : {"kalman", "rts", "none"}
        ``"kalman"``: causal constant-velocity Kalman filter per motion parameter (§V C);
        ``"rts"``: the same filter followed by a Rauch–Tung–Striebel backward pass (no lag,
        offline only); ``"none"``.
    deform : {"rigid", "similarity", "affine"}
        MLS variant (ref. [25]).
    first_frame : int, optional
        ``MotionFrame.index`` of the user-selected first tracking frame whose medial-axis
        length is Eq. 11's ``init_len``; default the first tracked frame. It must be tracked.
        All frames are retargeted either way.
    edits : sequence of :class:`~fishmocap.retarget.edits.PoseEdit` (or their dicts), optional
        User edits, applied as described in :mod:`fishmocap.retarget.edits`.
    progress : bool
        Show a tqdm progress bar.
    max_gap : int
        Untracked runs of at most this many source frames are bridged by interpolation;
        longer runs hold the last tracked pose.
    kalman : KalmanParams, optional
        Filter noise settings; default :class:`~fishmocap.retarget.smoothing.KalmanParams`.
    alpha, fin_margin, fin_limit, untangle, fin_clamp
        See :class:`Retargeter`.
    angles : {"absolute", "relative"}
        ``"absolute"``: the paper's Alg. 2–3 (captured angles). ``"relative"``: the model's
        rest angles plus each captured angle's change since the first tracking frame
        (``first_frame``, the frame of ``init_len``): a bent model keeps its shape.

    Returns
    -------
    Animation
        ``(len(frames) - 1) * (interp + 1) + 1`` output frames at ``fps * (interp + 1)``.

    Raises
    ------
    NoFishError
        The motion has no tracked frame.
    MotionModelMismatchError
        A pose's u_num/l_num differ from the model's rest pose.
    RetargetError
        A bad option, ``first_frame`` or edit.
    """
    from tqdm import tqdm

    if not isinstance(interp, int | np.integer) or isinstance(interp, bool) or interp < 0:
        raise RetargetError(f"interp: expected a whole number >= 0, got {interp!r}")
    if smooth not in ("kalman", "rts", "none"):
        raise RetargetError(f"smooth: expected 'kalman', 'rts' or 'none', got {smooth!r}")
    if not isinstance(max_gap, int | np.integer) or max_gap < 0:
        raise RetargetError(f"max_gap: expected a whole number >= 0, got {max_gap!r}")
    if not motion.frames or not motion.tracked_frames:
        raise NoFishError(
            f"motion: no tracked frame ({len(motion.tracked_frames)} of {len(motion.frames)} "
            "frames has a pose); nothing to retarget"
        )
    edit_list = edits_mod.coerce_edits(edits or [])
    motion = edits_mod.apply_capture_edits(motion, edit_list)
    if angles not in ANGLE_MODES:
        raise RetargetError(f"angles: expected 'absolute' or 'relative', got {angles!r}")
    pose0 = _first_tracked(motion, first_frame)
    init_len = compute_skeleton(pose0).body_len  # Eq. 11
    if progress:  # before the bar: a first run says it compiles (MLS, the fold check)
        from .._jit import warm_up

        warm_up(deform=deform)
    rt = Retargeter(
        model,
        deform=deform,
        init_len=init_len,
        alpha=alpha,
        fin_margin=fin_margin,
        untangle=untangle,
        fin_limit=fin_limit,
        angles=angles,
        reference=pose0,
        fin_clamp=fin_clamp,
    )
    for f in motion.tracked_frames:
        rt.check_pose(f.pose, where=f"motion frame {f.index}")  # type: ignore[arg-type]

    # Motion parameters per source frame; angles unwrapped through time so that
    # interpolation and filtering never cross the ±π seam.
    n_src = len(motion.frames)
    tracked = np.array([f.pose is not None for f in motion.frames])
    params = np.zeros((n_src, param_size(rt.u_num, rt.l_num)))
    for i, f in enumerate(motion.frames):
        if f.pose is not None:
            params[i] = pose_parameters(f.pose)
    params[tracked, 2:] = np.unwrap(params[tracked, 2:], axis=0)
    params = smoothing.bridge_untracked(params, tracked, max_gap=max_gap)
    fps = float(motion.source.fps)
    if smooth != "none":
        proc, meas = kalman_noise(pose0, init_len, kalman)
        params = smoothing.kalman_smooth(  # §V C: Kalman filters on each frame's parameters
            params,
            dt=1.0 / fps,
            process_noise=proc,
            measurement_noise=meas,
            backward=(smooth == "rts"),
        )

    # §V C: interpolated frames between consecutive video frames. Interpolating the motion
    # parameters (not the retargeted points) keeps every bone length exact.
    out_params, pos = smoothing.interpolate_frames(params, interp)
    src_index = np.array([f.index for f in motion.frames], dtype=np.float64)
    src_time = np.array([f.time for f in motion.frames], dtype=np.float64)
    rows = np.arange(n_src, dtype=np.float64)
    out_index = np.interp(pos, rows, src_index)
    out_time = np.interp(pos, rows, src_time)
    lo = np.floor(pos + 1e-9).astype(np.int64)
    hi = np.minimum(np.ceil(pos - 1e-9).astype(np.int64), n_src - 1)
    out_tracked = tracked[lo] & tracked[hi]

    model_edits = [e for e in edit_list if e.space == "model"]
    keys = _model_edit_keys(rt, model_edits, params, src_index)

    n_out = len(out_params)
    n_cols = 3 if model.is_3d else 2
    verts = np.empty((n_out, model.n_vertices, n_cols), dtype=np.float32)
    ctrls = np.empty((n_out, len(rt.names), 2))
    for j in tqdm(range(n_out), desc="retarget", unit="frame", disable=not progress):
        overrides = None
        if keys:
            overrides = _model_overrides(rt, keys, out_params[j], out_index[j])
        v, c = rt.solve(out_params[j], overrides=overrides)
        verts[j] = v
        ctrls[j] = c
    return Animation(
        fps=fps * (interp + 1),
        times=out_time,
        source_index=out_index,
        vertices=verts,
        controls={n: ctrls[:, i].copy() for i, n in enumerate(rt.names)},
        tracked=out_tracked,
        world_size=(motion.source.width * rt.scale_k, motion.source.height * rt.scale_k),
        scale_k=rt.scale_k,
        meta={
            "deform": deform,
            "implicit_deform": rt.implicit_kind,
            "interp": int(interp),
            "smooth": smooth,
            "init_len": init_len,
            "first_frame": first_frame,
            "max_gap": int(max_gap),
            "n_edits": len(edit_list),
            "notes": list(rt.notes),
            "alpha": float(alpha),
            "fin_margin": fin_margin,
            "fin_limit": fin_limit,
            "angles": angles,
            "fin_clamp": fin_clamp,
            # fin angles held at a limit (2 per output frame), frames where "on_fold" used
            # the limits (and the largest fin-angle change there, degrees), frames untangled
            "fin_limited": int(rt.fin_limited),
            "fin_clamped_frames": int(rt.fin_clamped_frames),
            "fin_clamp_max_deg": float(rt.fin_clamp_max_deg),
            "frames_folded": int(rt.frames_folded),
            "frames_untangled": int(rt.frames_untangled),
            "folds_untangled": int(rt.folds_found),
        },
    )


def _model_edit_keys(
    rt: Retargeter, model_edits: list[Any], params: np.ndarray, src_index: np.ndarray
) -> list[tuple[Any, np.ndarray]]:
    """Each model-space edit with its offset in the fish's local frame at its key frame."""
    keys = []
    seg = np.arange(len(src_index), dtype=np.float64)
    for e in model_edits:
        if not src_index[0] <= e.frame <= src_index[-1]:
            raise RetargetError(
                f"edits: key frame {e.frame} is outside the motion's frames "
                f"{int(src_index[0])}..{int(src_index[-1])}"
            )
        rt._override_index(e.point)
        x = np.interp(e.frame, src_index, seg)
        p = np.array([np.interp(x, seg, params[:, k]) for k in range(params.shape[1])])
        r, _ = rt.world_transform(p)
        base = rt.world_controls(p)[rt._override_index(e.point)]
        keys.append((e, (np.asarray(e.target) - base) @ r))  # world offset → local frame
    return keys


def _model_overrides(
    rt: Retargeter, keys: list[tuple[Any, np.ndarray]], params: np.ndarray, index: float
) -> dict[str, np.ndarray] | None:
    """World-space overrides at one output frame: base point + blended, rotated offsets."""
    offsets: dict[str, np.ndarray] = {}
    for e, d_local in keys:
        w = edits_mod.edit_weight(e, index)
        if w > 0.0:
            offsets[e.point] = offsets.get(e.point, 0.0) + w * d_local
    if not offsets:
        return None
    r, _ = rt.world_transform(params)
    base = rt.world_controls(params)
    return {n: base[rt._override_index(n)] + d @ r.T for n, d in offsets.items()}
