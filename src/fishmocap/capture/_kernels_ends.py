"""Numba kernels of the feature extraction, §IV B and D (:mod:`~.features`): the two
ends of the body (head and tail candidates, the caudal fork, the snout) and the fins with
their junctions (Fig. 4). The decisions between the candidates stay in features.py.

* :func:`_far_points`, :func:`_local_centre_k`, :func:`_refine_end_k`,
  :func:`_walk_end` — B: the far points and each end walked to its local tip;
  :func:`_body_end` (with :func:`_cap_thickness`) — a fin tip beside the snout is no end;
* :func:`_fork_kernel` — B: "another local max-distance point near tail", a :class:`Fork`;
* :func:`_shape_score_k` — B: the width cue for head vs tail;
  :func:`_ray_hit_k` — the snout on the midline;
* :func:`_fin_k` — D: a fin tip, the point farthest from the axis in its zone;
* :func:`_hull_depth_k` (with :func:`_hull`) and :func:`_junction_k` — D: the junctions
  of Fig. 4, from the concavities of the outline.

Each kernel follows the numpy expression it replaced operation for operation;
tests/capture/test_features.py compares them with that numpy code
(tests/capture/_numpy_features.py, and the tests' own references of the later ones).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from ._kernels_axis import _pw_sum

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

# Constants the kernels read (numba freezes them when it compiles); features.py has the
# others. Fractions of the medial-axis length L or perimeter T.
_REFINE_PASSES = 8  # at most; it stops when the end stays put
_END_WINDOW = 0.5  # an end is refined within ±this× that distance of contour arc length
_FORK_WINDOW = 0.16  # the second caudal tip lies within this×T of contour arc of the first
_FORK_TIP_RATIO = 0.4  # ... stands out beyond the notch at least this fraction of the first
_FORK_NOTCH = 0.04  # ... and a notch at least this×L deep separates the two tips
_FORK_LOBE = 0.04  # ... each tip is the farthest from the notch over this×T of arc past it
_FORK_LOBE_TOL = 1.05  # ... give or take this factor (a blunted tip is flat)
_WIDTH_ZONES = ((0.1, 0.4), (0.6, 0.9))  # body zones compared for head vs tail
_CAP_REACH = 0.06  # an end's cap: the outline this×T of arc either side of it, closed by its chord
_CAP_WINDOW = 0.2  # other end candidates lie within this×T of contour arc of the far point
_CAP_NEAR = 0.85  # ... at least this fraction of its distance from the barycentre
_CAP_GAIN = 1.15  # ... and one replaces it when its cap is this many times as thick
_ANGLE_TOL_PX = 0.75  # Fig. 4: angles within this many pixels (at the distance) are ties
_JUNCTION_REACH = 0.25  # Fig. 4: P→Q paths end this×L along the axis from the fin tip (its base)


class Fork(NamedTuple):
    """:func:`_fork_kernel`'s result: whether a caudal fork was ``found`` at the end, the
    contour indices of its two tips and of the notch between them (-1: none), and whether
    it is ``axial`` (both tips stand out beyond the notch along the body: a caudal fork,
    not a pectoral fin beside the snout)."""

    found: bool
    tip0: int
    tip1: int
    notch: int
    axial: bool


@numba.njit(**_JIT)
def _local_centre_k(
    c: np.ndarray, s: np.ndarray, total: float, e: int, reach: float
) -> tuple[float, float]:  # pragma: no cover
    """Eq. 1 locally on the original contour: midpoint of the two points ``reach`` of arc
    length either side of point ``e`` (on the body's sides, a point of the local midline).

    ``s`` is each point's arc length along the closed contour of perimeter ``total``.
    """
    k = c.shape[0]
    w0 = (s[e] - reach) % total
    w1 = (s[e] + reach) % total
    sx = 0.0
    sy = 0.0
    for it in range(2):
        w = w0 if it == 0 else w1
        # np.interp over the closed contour (K + 1 knots, the last = point 0 at ``total``)
        if w < s[0]:
            px, py = c[0, 0], c[0, 1]
        elif w > total:
            px, py = c[0, 0], c[0, 1]
        else:
            lo, hi = 0, k + 1
            while hi - lo > 1:
                mid = (lo + hi) >> 1
                xm = s[mid] if mid < k else total
                if xm <= w:
                    lo = mid
                else:
                    hi = mid
            if lo == k:
                px, py = c[0, 0], c[0, 1]
            elif s[lo] == w:
                px, py = c[lo, 0], c[lo, 1]
            else:
                nx = lo + 1
                x1 = s[nx] if nx < k else total
                j1 = nx if nx < k else 0
                d = x1 - s[lo]
                sl = (c[j1, 0] - c[lo, 0]) / d
                px = sl * (w - s[lo]) + c[lo, 0]
                if px != px:
                    px = sl * (w - x1) + c[j1, 0]
                    if px != px and c[lo, 0] == c[j1, 0]:
                        px = c[lo, 0]
                sl = (c[j1, 1] - c[lo, 1]) / d
                py = sl * (w - s[lo]) + c[lo, 1]
                if py != py:
                    py = sl * (w - x1) + c[j1, 1]
                    if py != py and c[lo, 1] == c[j1, 1]:
                        py = c[lo, 1]
        if it == 0:
            sx, sy = px, py
        else:
            sx, sy = sx + px, sy + py
    return 0.5 * sx, 0.5 * sy


@numba.njit(**_JIT)
def _refine_end_k(
    c: np.ndarray, s: np.ndarray, total: float, e: int, cx: float, cy: float, reach: float
) -> int:  # pragma: no cover
    k = c.shape[0]
    lim = _END_WINDOW * reach
    best = -1.0
    bi = -1
    for i in range(k):
        d = abs(s[i] - s[e])
        d = min(d, total - d)
        if d <= lim:
            dx, dy = c[i, 0] - cx, c[i, 1] - cy
            d2 = dx * dx + dy * dy
            if bi < 0 or d2 > best:
                best, bi = d2, i
    return bi


@numba.njit(**_JIT)
def _walk_end(c: np.ndarray, s: np.ndarray, total: float, e: int, reach: float) -> int:  # pragma: no cover
    """Re-pick an end as the point farthest from a local centre near it.

    For a bent fish the global barycentre sits off the axis and its farthest point slides
    round a blunt end (or stops short of a curled tail tip); a centre on the local midline
    (:func:`_local_centre`) picks the tip along the local axis. The search stays within
    ±reach/2 of contour arc length, where the sides are still nearer to the centre than
    the tip; repeated, it walks to the tip.

    At most ``_REFINE_PASSES`` passes; stops when the end stays put, or takes of two
    points it hops between the one farther out from both their centres (order-free).
    """
    seen = np.empty(_REFINE_PASSES + 1, np.int64)
    seen[0] = e
    n_seen = 1
    for _ in range(_REFINE_PASSES):
        lx, ly = _local_centre_k(c, s, total, e, reach)
        e_new = _refine_end_k(c, s, total, e, lx, ly, reach)
        hit = False
        for i in range(n_seen):
            if seen[i] == e_new:
                hit = True
        if hit:  # settled, or hopping between two points: the one farther out
            if e_new != e:
                mx, my = _local_centre_k(c, s, total, e_new, reach)
                mx, my = 0.5 * (lx + mx), 0.5 * (ly + my)
                if math.hypot(c[e_new, 0] - mx, c[e_new, 1] - my) > math.hypot(c[e, 0] - mx, c[e, 1] - my):
                    e = e_new
            break
        seen[n_seen] = e_new
        n_seen += 1
        e = e_new
    return e


@numba.njit(**_JIT)
def _shape_score_k(width: np.ndarray, frac: np.ndarray) -> float:  # pragma: no cover
    """> 0 when the head end is the wider (blunt) one: a fish tapers to its tail."""
    n = width.shape[0]
    za = np.empty(n)
    zb = np.empty(n)
    na = nb = 0
    for i in range(n):
        if frac[i] >= _WIDTH_ZONES[0][0] and frac[i] <= _WIDTH_ZONES[0][1]:
            za[na] = width[i]
            na += 1
        if frac[i] >= _WIDTH_ZONES[1][0] and frac[i] <= _WIDTH_ZONES[1][1]:
            zb[nb] = width[i]
            nb += 1
    if na == 0 or nb == 0:
        return 0.0
    wa = _pw_sum(za, 0, na) / na
    wb = _pw_sum(zb, 0, nb) / nb
    top = max(wa, wb)
    return (wa - wb) / top if top > 0.0 else 0.0


#: A point within this distance (px, squared) of a hull edge is not a vertex: Qhull's
#: rounding tolerance, so that (nearly) collinear points are treated as Qhull treats them.
_HULL_TOL2 = 1e-18


@numba.njit(**_JIT)
def _hull(p: np.ndarray, idx: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Convex hull vertices of the points ``p[idx]`` (Andrew's monotone chain), as sorted
    positions into ``idx``; collinear (within ``_HULL_TOL2``) and repeated points are not
    vertices, as in ``scipy.spatial.ConvexHull`` (Qhull).
    Fewer than 3 positions: degenerate (no area)."""
    n = idx.shape[0]
    xs = np.empty(n)
    for i in range(n):
        xs[i] = p[idx[i], 0]
    # sort by (x, y): stable sort on y, then stable on x
    ys = np.empty(n)
    for i in range(n):
        ys[i] = p[idx[i], 1]
    o = np.argsort(ys, kind="mergesort")
    o = o[np.argsort(xs[o], kind="mergesort")]
    st = np.empty(2 * n + 1, np.int64)
    m = 0
    for r in range(n):  # lower chain
        i = o[r]
        while m >= 2:
            a, b = st[m - 2], st[m - 1]
            ux, uy = xs[b] - xs[a], ys[b] - ys[a]
            cr = ux * (ys[i] - ys[a]) - uy * (xs[i] - xs[a])
            if cr > 0.0 and cr * cr > _HULL_TOL2 * (ux * ux + uy * uy):
                break
            m -= 1
        st[m] = i
        m += 1
    lower = m
    for r in range(n - 2, -1, -1):  # upper chain
        i = o[r]
        while m >= lower + 1:
            a, b = st[m - 2], st[m - 1]
            ux, uy = xs[b] - xs[a], ys[b] - ys[a]
            cr = ux * (ys[i] - ys[a]) - uy * (xs[i] - xs[a])
            if cr > 0.0 and cr * cr > _HULL_TOL2 * (ux * ux + uy * uy):
                break
            m -= 1
        st[m] = i
        m += 1
    # Of repeated points, the first (lowest position) is the vertex, as Qhull picks it.
    first = np.empty(n, np.int64)  # rank in ``o`` -> lowest position with its coordinates
    rank = np.empty(n, np.int64)
    for r in range(n):
        rank[o[r]] = r
        if r > 0 and xs[o[r]] == xs[o[r - 1]] and ys[o[r]] == ys[o[r - 1]]:
            first[r] = first[r - 1]  # stable sort: equal points keep their order
        else:
            first[r] = o[r]
    # np.unique of the m - 1 positions (few): sorted by insertion, repeats dropped (a
    # loop compiles in a fraction of np.unique's sort).
    out = np.empty(max(m - 1, 0), np.int64)
    nu = 0
    for i in range(m - 1):
        v = first[rank[st[i]]]
        j = nu
        while j > 0 and out[j - 1] > v:
            j -= 1
        if j > 0 and out[j - 1] == v:
            continue
        for t in range(nu, j, -1):
            out[t] = out[t - 1]
        out[j] = v
        nu += 1
    if nu < 3:
        return out[:0]
    return out[:nu]


@numba.njit(**_JIT)
def _hull_depth_k(c: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """(K,) distance of each contour point inside its convex hull's edge (0 on vertices)."""
    k = c.shape[0]
    out = np.zeros(k)
    hv = _hull(c, np.arange(k))
    nv = hv.shape[0]
    if nv == 0:
        return out
    for v in range(nv):
        a = hv[v]
        b = hv[(v + 1) % nv]
        span = (b - a) % k
        abx, aby = c[b, 0] - c[a, 0], c[b, 1] - c[a, 1]
        nn = max(math.hypot(abx, aby), 1e-12)
        for i in range(span):
            j = (a + i) % k
            rx, ry = c[j, 0] - c[a, 0], c[j, 1] - c[a, 1]
            out[j] = abs(abx * ry - aby * rx) / nn
    for v in range(nv):
        out[hv[v]] = 0.0
    return out


@numba.njit(**_JIT)
def _fork_kernel(c, s, total, e, axis_len, bx, by):  # pragma: no cover - compiled
    """§IV B forked caudal fin: "another local max-distance point near tail".

    Near the end ``e`` (within ``_FORK_WINDOW`` of contour arc either side), the two
    caudal tips are neighbouring vertices of the convex hull of that piece of outline,
    with the fork's notch between them: a hull edge at ``e`` bridges a concavity at least
    ``_FORK_NOTCH``×L deep. Hull vertices are extreme points whatever the distances are
    measured from, so a lobe whose tip the mask blunted or thinned still yields its
    outermost point, and the test does not depend on the axis (which ends at the first
    tip, so any reference point on it lies off to that tip's side). The hull is local so
    that the body of a bent fish does not hide the inner lobe. The hull edges tried are
    those over ``e`` (it may have walked into the notch) or starting within
    ``_FORK_LOBE``×T of it (a blunted tip has several hull vertices).

    ``base`` is a point on the axis well inside the body; the notch must lie on its side
    of the tips' chord. ``axial`` is the stricter test used as head/tail evidence: both
    tips stand out beyond the notch along the direction from ``base`` to their midpoint,
    and comparably far, which tells a caudal fork from a pectoral fin next to the snout
    (whose tip lies beside or behind the notch at its base).

    ``(bx, by)`` is ``base``. Returns a :class:`Fork`.
    """
    k = c.shape[0]
    w = _FORK_WINDOW * total
    # The points within w of contour arc of e, in contour order from e - w to e + w:
    # walked from e both ways (s grows along the contour), no pass over all of it; the
    # two walks never meet, as 2 w < total (_FORK_WINDOW < 0.5).
    nb = 0
    while nb + 1 < k and (s[e] - s[(e - nb - 1) % k]) % total <= w:
        nb += 1
    nf = 0
    while nf + 1 < k - nb and (s[(e + nf + 1) % k] - s[e]) % total <= w:
        nf += 1
    nn = nb + 1 + nf
    piece = np.empty(nn, np.int64)
    rel = np.empty(nn)
    for r in range(nn):
        i = (e - nb + r) % k
        piece[r] = i
        fw = (s[i] - s[e]) % total
        rel[r] = (fw + w) % total - w
    # Points repeated across index 0 (a contour closed explicitly, c[-1] == c[0]) are
    # at the same arc position: lower indices first among them, as a stable sort by
    # position gives (the hull keeps the first of repeated points).
    for q in range(1, nn):
        if piece[q] == 0 and piece[q - 1] == k - 1:
            if rel[q] == rel[q - 1]:
                a, b = q - 1, q
                while a > 0 and rel[a - 1] == rel[q]:
                    a -= 1
                while b + 1 < nn and rel[b + 1] == rel[q]:
                    b += 1
                run = piece[a : b + 1].copy()  # piece[q..b] then piece[a..q-1], by a loop
                for r in range(b + 1 - q):  # (a slice assignment compiles its shape errors)
                    piece[a + r] = run[q - a + r]
                for r in range(q - a):
                    piece[a + b + 1 - q + r] = run[r]
            break
    if nn < 4:
        return Fork(False, -1, -1, -1, False)
    hv = _hull(c, piece)
    if hv.shape[0] == 0:  # a degenerate (collinear) piece has no notch to bridge
        return Fork(False, -1, -1, -1, False)
    tip = _FORK_LOBE * total
    need = _FORK_NOTCH * axis_len
    ext = _FORK_LOBE * total
    found = False
    b0 = b1 = bn = -1
    b_ax = False
    best_depth = -1.0
    for v in range(hv.shape[0] - 1):
        lo, hi = hv[v], hv[v + 1]
        if not (rel[lo] <= tip and rel[hi] >= -tip):
            continue
        if hi - lo + 1 < 3:
            continue
        ia, ib = piece[lo], piece[hi]
        chx, chy = c[ib, 0] - c[ia, 0], c[ib, 1] - c[ia, 1]
        n_chord = math.hypot(chx, chy)
        if not n_chord > 0.0:
            continue
        dmax = -1.0
        i_n = -1
        for r in range(lo, hi + 1):
            j = piece[r]
            rx, ry = c[j, 0] - c[ia, 0], c[j, 1] - c[ia, 1]
            dd = abs(chx * ry - chy * rx) / n_chord
            if i_n < 0 or dd > dmax:
                dmax, i_n = dd, r
        notch = piece[i_n]
        mx, my = 0.5 * (c[ia, 0] + c[ib, 0]), 0.5 * (c[ia, 1] + c[ib, 1])
        if dmax < need or (c[notch, 0] - mx) * (bx - mx) + (c[notch, 1] - my) * (by - my) <= 0.0:
            continue
        nx, ny = c[notch, 0], c[notch, 1]
        tips = np.empty(2, np.int64)
        nt = 0
        for side in range(2):
            vv = ia if side == 0 else ib
            step = -1 if side == 0 else 1
            # The farthest point from the notch within ext of arc past vv (the first in
            # index order among equals), then the farthest within ext past that one.
            t_v = -1
            dbest = -1.0
            for r in range(k):
                i = (vv + step * r) % k
                if r > 0 and (step * (s[i] - s[vv])) % total > ext:
                    break
                dn = math.hypot(c[i, 0] - nx, c[i, 1] - ny)
                if t_v < 0 or dn > dbest or (dn == dbest and i < t_v):
                    dbest, t_v = dn, i
            dmx = -np.inf
            for r in range(k):
                i = (t_v + step * r) % k
                if r > 0 and (step * (s[i] - s[t_v])) % total > ext:
                    break
                dn = math.hypot(c[i, 0] - nx, c[i, 1] - ny)
                if dn > dmx:
                    dmx = dn
            if dmx > _FORK_LOBE_TOL * dbest:
                break
            tips[nt] = t_v
            nt += 1
        if nt < 2:
            continue
        ta0, ta1 = c[tips[0], 0], c[tips[0], 1]
        tb0, tb1 = c[tips[1], 0], c[tips[1], 1]
        mx, my = 0.5 * (ta0 + tb0), 0.5 * (ta1 + tb1)
        ox, oy = mx - bx, my - by
        on = math.hypot(ox, oy)
        if on > 0.0:
            ox, oy = ox / on, oy / on
        else:
            ox, oy = 1.0, 0.0
        h0 = (ta0 - nx) * ox + (ta1 - ny) * oy
        h1 = (tb0 - nx) * ox + (tb1 - ny) * oy
        a0, a1 = min(h0, h1), max(h0, h1)
        axial = a0 >= need and a0 >= _FORK_TIP_RATIO * a1
        if dmax > best_depth:
            found, b0, b1, bn, b_ax, best_depth = True, tips[0], tips[1], notch, axial, dmax
    return Fork(found, b0, b1, bn, b_ax)


@numba.njit(**_JIT)
def _junction_k(c, q, px, py, path, inside, need, hull_depth, m):  # pragma: no cover - compiled
    """Fig. 4: ``path`` holds the contour indices from next to Q (fin tip, index ``q``)
    toward P (head or tail).

    R maximises ∠PQR; the junction is the point between Q and R farthest from line QR.
    Angles within ``_ANGLE_TOL_PX`` pixels of the maximum (at R's distance) count as ties
    and the last such R along the path wins, so a straight fin edge (all its points at
    one angle) leads R to the fin base rather than to an arbitrary edge pixel.

    Only points on the fish's side of line QR count (``inside`` is +1 where the fish lies
    to the left of Q→R in the cross-product sense, −1 otherwise), at least ``need`` px
    deep: the junction is the bottom of the notch between fin and body that line QR
    bridges. The paper's fin has a straight edge. A fan-shaped fin's edge bows outward,
    and then line QR bridges no notch: held out sideways, R is the fin base and the edge
    between bulges away from the fish; folded back, R is next to Q on the bowed edge.
    Then the junction is the bottom of the first notch along the path under the contour's
    convex hull (``hull_depth``: each contour point's depth under it, 0 on its vertices),
    where the hull steps from the fin's edge onto the body — the same point the paper
    finds for a straight edge.

    ``(px, py)`` is P. Only the first ``m`` points of ``path`` (those near the fin's base,
    see ``_JUNCTION_REACH``) can be the junction; R is sought along all of it.
    Returns the contour index of the junction.
    """
    n = path.shape[0]
    m = min(m, n)
    if n == 0 or m == 0:
        return q
    qx, qy = c[q, 0], c[q, 1]
    qpx, qpy = px - qx, py - qy
    ang = np.empty(n)
    dist = np.empty(n)
    amax = -np.inf
    for i in range(n):
        rx, ry = c[path[i], 0] - qx, c[path[i], 1] - qy
        # the dot from +0.0 as BLAS accumulates it: R = Q gives atan2(0, +0) = 0, not π
        ang[i] = math.atan2(abs(qpx * ry - qpy * rx), 0.0 + rx * qpx + ry * qpy)
        dist[i] = math.hypot(rx, ry)
        if ang[i] > amax:
            amax = ang[i]
    r = 0
    for i in range(n):
        if ang[i] >= amax - _ANGLE_TOL_PX / max(dist[i], _ANGLE_TOL_PX):
            r = i
    if r > 0:
        rrx, rry = c[path[r], 0] - qx, c[path[r], 1] - qy
        den = max(dist[r], 1e-12)
        jb = -1
        ob = 0.0
        for i in range(min(r, m)):
            bx, by = c[path[i], 0] - qx, c[path[i], 1] - qy
            off = inside * (rrx * by - rry * bx) / den
            if jb < 0 or off > ob:
                ob, jb = off, i
        if ob >= need:
            return path[jb]  # the paper's S
    if r < m and hull_depth[path[r]] >= need:
        return path[r]  # R in a notch of the outline: the fin base itself
    if hull_depth[q] < need:  # the hull's pockets along the path, from Q on
        prev = -1  # positions in [q, *path]
        for b in range(m + 1):
            fb = q if b == 0 else path[b - 1]
            if hull_depth[fb] != 0.0:
                continue
            a = prev
            prev = b
            if a < 0 or b - a < 2:
                continue
            fa = q if a == 0 else path[a - 1]
            chx, chy = c[fb, 0] - c[fa, 0], c[fb, 1] - c[fa, 1]
            nn = max(math.hypot(chx, chy), 1e-12)
            jb = -1
            ob = 0.0
            for i in range(a + 1, b):
                fi = path[i - 1]
                rx, ry = c[fi, 0] - c[fa, 0], c[fi, 1] - c[fa, 1]
                off = inside * (chx * ry - chy * rx) / nn
                if jb < 0 or off > ob:
                    ob, jb = off, fi
            if ob >= need:
                return jb
    if r >= m:  # R lies beyond the fin's base: the deepest point under QR before it
        jb = m - 1
        ob = -np.inf
        if r > 0:
            rrx, rry = c[path[r], 0] - qx, c[path[r], 1] - qy
            den = max(dist[r], 1e-12)
            for i in range(m):
                bx, by = c[path[i], 0] - qx, c[path[i], 1] - qy
                off = inside * (rrx * by - rry * bx) / den
                if off > ob:
                    ob, jb = off, i
        return path[jb]
    return path[r]


@numba.njit(**_JIT)
def _fin_k(dist, along, side, z0, z1, cand) -> int:  # pragma: no cover - compiled
    """§IV D: position of the point farthest from the medial axis among one side's points
    (contour indices ``side`` into the distances ``dist`` and axis arc lengths
    ``along``), searched where ``along`` is within ``[z0, z1]`` (px along the axis from
    the head) and ``cand`` holds;
    without the candidates if none is left, the whole side if none is in the zone.

    Returns the position in ``side``.
    """
    n = side.shape[0]
    anyin = False
    for i in range(n):
        a = along[side[i]]
        if a >= z0 and a <= z1:
            anyin = True
            break
    anyc = False
    for i in range(n):
        a = along[side[i]]
        if (not anyin or (a >= z0 and a <= z1)) and cand[side[i]]:
            anyc = True
            break
    best = -np.inf
    bi = 0
    for i in range(n):
        a = along[side[i]]
        ok = not anyin or (a >= z0 and a <= z1)
        if anyc:
            ok = ok and cand[side[i]]
        v = dist[side[i]] if ok else -1.0
        if v > best:
            best, bi = v, i
    return bi


# The axis of Eq. 1 (``_axis_kernel``), in words: between contour indices ``h`` (head end)
# and ``t`` (tail end) the smooth contour splits into two sides; the shorter one, ``p``,
# is paired point by point with the other, ``q``, at equal fractions of arc length, and
# their midpoints are the axis. ``width`` (the distance between paired points) at the
# fraction ``frac`` from the head gives the head-vs-tail shape score.


@numba.njit(**_JIT)
def _far_points(c, s, total, bx, by) -> tuple[int, int]:  # pragma: no cover - compiled
    """§IV B: the farthest point from the barycentre, and the farthest in the other half."""
    k = c.shape[0]
    d0 = np.empty(k)
    ia = 0
    for i in range(k):
        d0[i] = math.hypot(c[i, 0] - bx, c[i, 1] - by)
        if d0[i] > d0[ia]:
            ia = i
    ib = -1
    best = -1.0
    for i in range(k):
        d = abs(s[i] - s[ia])
        d = min(d, total - d)
        v = d0[i] if d > 0.25 * total else -1.0
        if ib < 0 or v > best:
            best, ib = v, i
    return ia, ib


@numba.njit(**_JIT)
def _cap_thickness(c: np.ndarray, s: np.ndarray, total: float, e: int) -> float:  # pragma: no cover
    """Area of an end's cap over its arc reach squared: ``_CAP_REACH``×T of outline either
    side of point ``e``, closed by the chord. The body's end (a blunt snout, or the caudal
    fin's fan) is thick; a pectoral fin tip, a short protrusion on a narrow base, is thin.
    (61 points of the outline, linearly interpolated by arc length; as ``np.interp``.)
    """
    d = _CAP_REACH * total
    n = s.shape[0]
    m = 61
    xs = np.empty(m)
    ys = np.empty(m)
    lo, hi = s[e] - d, s[e] + d
    step = (hi - lo) / (m - 1)
    for k in range(m):
        w = (lo + k * step if k < m - 1 else hi) % total
        # the segment [s[j], s[j + 1]] (s[n] = total closes the outline) holding w
        i0, i1 = 0, n
        while i1 - i0 > 1:
            mid = (i0 + i1) // 2
            if s[mid] <= w:
                i0 = mid
            else:
                i1 = mid
        j = i0
        s1 = s[j + 1] if j + 1 < n else total
        j1 = j + 1 if j + 1 < n else 0
        if s1 > s[j]:
            t = (w - s[j]) / (s1 - s[j])
            xs[k] = c[j, 0] + t * (c[j1, 0] - c[j, 0])
            ys[k] = c[j, 1] + t * (c[j1, 1] - c[j, 1])
        else:
            xs[k] = c[j, 0]
            ys[k] = c[j, 1]
    area = 0.0
    for k in range(m):
        k1 = k + 1 if k + 1 < m else 0
        area += xs[k] * ys[k1] - xs[k1] * ys[k]
    return 0.5 * abs(area) / (d * d)


@numba.njit(**_JIT)
def _body_end(
    c: np.ndarray, s: np.ndarray, total: float, e: int, bx: float, by: float, reach: float
) -> int:  # pragma: no cover
    """§IV B, where the paper is silent: the far point ``e`` (walked to its tip) or another
    tip near it that ends the body.

    On the convex side of a sharp bend a pectoral fin tip can lie farther from the
    barycentre than the snout next to it. Candidates are the local maxima of the distance
    from the barycentre within ``_CAP_WINDOW``×T of arc of ``e`` and nearly as far
    (``_CAP_NEAR``), each walked to its tip; one replaces ``e`` when its cap
    (:func:`_cap_thickness`) is ``_CAP_GAIN`` times as thick, i.e. the two sides of the
    outline converge there along the body rather than across a fin's narrow base.
    """
    n = c.shape[0]
    d0 = np.empty(n)
    for i in range(n):
        d0[i] = math.hypot(c[i, 0] - bx, c[i, 1] - by)
    best, best_th = e, _cap_thickness(c, s, total, e)
    need = _CAP_GAIN * best_th
    seen = np.empty(n + 1, np.int64)
    seen[0] = e
    n_seen = 1
    lim = _CAP_WINDOW * total
    for i in range(n):
        a = abs(s[i] - s[e])
        if min(a, total - a) > lim or d0[i] < _CAP_NEAR * d0[e]:
            continue
        if not (d0[i] >= d0[i - 1] and d0[i] > d0[(i + 1) % n]):
            continue
        j = _walk_end(c, s, total, i, reach)
        dup = False
        for q in range(n_seen):
            if seen[q] == j:
                dup = True
        a = abs(s[j] - s[e])
        if dup or min(a, total - a) > lim:
            continue
        seen[n_seen] = j
        n_seen += 1
        th = _cap_thickness(c, s, total, j)
        if th >= need and th > best_th:
            best, best_th = j, th
    return best


@numba.njit(**_JIT)
def _ray_hit_k(
    c: np.ndarray, ox: float, oy: float, dx: float, dy: float
) -> tuple[int, float, float]:  # pragma: no cover
    """The first crossing of the ray (ox, oy) + t (dx, dy), t > 0, with the closed outline
    ``c``: (index of the crossed edge's nearer vertex, x, y); index -1 when none."""
    k = c.shape[0]
    best_t = np.inf
    bi = -1
    bx = by = 0.0
    for i in range(k):
        j = i + 1 if i + 1 < k else 0
        ex, ey = c[j, 0] - c[i, 0], c[j, 1] - c[i, 1]
        den = dx * ey - dy * ex
        if den == 0.0:
            continue
        wx, wy = c[i, 0] - ox, c[i, 1] - oy
        t = (wx * ey - wy * ex) / den
        u = (wx * dy - wy * dx) / den
        if t > 0.0 and 0.0 <= u <= 1.0 and t < best_t:
            best_t = t
            bx, by = ox + t * dx, oy + t * dy
            bi = i if u <= 0.5 else j
    return bi, bx, by
