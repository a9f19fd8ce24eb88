"""Numba kernels of the feature extraction, §IV A and C (:mod:`~.features`): the
polygon's area moments, arc lengths and sampling, Eq. 1's medial axis, and projection
onto it; also the numerics the other kernels share.

* :func:`_pca_kernel` — A: area moments of the polygon → barycentre, major axis;
* :func:`_axis_kernel` (with :func:`_approach_keep`) — C: Eq. 1's midpoints on the
  elliptic-Fourier smoothed contour, matched by arc length, trimmed near the ends;
* :func:`_samples`, :func:`_resample_k`, :func:`_at_lengths`, :func:`_cumlen_k`,
  :func:`_contour_arc` — uniform arc-length sampling (``up_axis`` / ``low_axis``);
* :func:`_project_kernel` — closest points of the contour on the axis (§IV D's queries);
* :func:`_pw_sum` — numpy's pairwise summation, where a ``.sum()`` of the numpy code
  this follows fed a discrete decision (so the decisions are the same bit for bit).

Each kernel follows the numpy expression it replaced operation for operation;
tests/capture/test_features.py compares them with that numpy code
(tests/capture/_numpy_features.py).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

# Constants the kernels read (numba freezes them when it compiles); features.py has the
# others. Fractions of the medial-axis length L or perimeter T.
_END_TRIM = 0.1  # Eq. 1 midpoints within this×L of an end must approach it (no hook)


@numba.njit("float64(float64[::1], int64, int64)", **_JIT)  # one signature, not one per literal 0
def _pw_block(a: np.ndarray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """numpy's pairwise-summation leaf (n <= 128): 8 interleaved accumulators."""
    if n < 8:
        r = -0.0
        for i in range(lo, lo + n):
            r += a[i]
        return r
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    m = n - n % 8
    while i < m:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@numba.njit("float64(float64[::1], int64, int64)", **_JIT)  # one signature, not one per literal 0
def _pw_sum(a: np.ndarray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """numpy's pairwise summation of ``a[lo:lo+n]`` (bitwise the same as ``ndarray.sum``):
    halves (the first a multiple of 8) summed separately above 128 elements. Iterative (an
    explicit stack: numba's cache does not keep recursive functions)."""
    if n <= 128:
        return _pw_block(a, lo, n)
    t_lo = np.empty(192, np.int64)
    t_n = np.empty(192, np.int64)
    t_ph = np.empty(192, np.int64)
    vals = np.empty(96)
    nt = 1
    nv = 0
    t_lo[0], t_n[0], t_ph[0] = lo, n, 0
    while nt > 0:
        nt -= 1
        tl, tn, ph = t_lo[nt], t_n[nt], t_ph[nt]
        if tn <= 128:
            vals[nv] = _pw_block(a, tl, tn)
            nv += 1
        elif ph == 1:
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
        else:
            n2 = tn // 2
            n2 -= n2 % 8
            t_lo[nt], t_n[nt], t_ph[nt] = tl, tn, 1
            t_lo[nt + 1], t_n[nt + 1], t_ph[nt + 1] = tl + n2, tn - n2, 0
            t_lo[nt + 2], t_n[nt + 2], t_ph[nt + 2] = tl, n2, 0
            nt += 3
    return vals[0]


@numba.njit("float64(float64, float64[::1], float64[:])", **_JIT)  # one signature, not one per layout
def _interp(x: float, xp: np.ndarray, fp: np.ndarray) -> float:  # pragma: no cover - compiled
    """``np.interp(x, xp, fp)`` for one ``x`` (numpy's rules: the last ``xp[j] <= x``, exact
    hits return ``fp[j]``, the NaN fallbacks)."""
    n = xp.shape[0]
    if x != x:
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    if lo == n - 1 or xp[lo] == x:
        return fp[lo]
    slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo])
    r = slope * (x - xp[lo]) + fp[lo]
    if r != r:
        r = slope * (x - xp[lo + 1]) + fp[lo + 1]
        if r != r and fp[lo] == fp[lo + 1]:
            r = fp[lo]
    return r


@numba.njit(**_JIT)
def _at_len(poly: np.ndarray, cum: np.ndarray, w: float) -> tuple[float, float]:  # pragma: no cover
    return _interp(w, cum, poly[:, 0]), _interp(w, cum, poly[:, 1])


@numba.njit(**_JIT)
def _at_lengths(poly: np.ndarray, cum: np.ndarray, w: np.ndarray) -> np.ndarray:  # pragma: no cover
    out = np.empty((w.shape[0], 2))
    px = np.ascontiguousarray(poly[:, 0])
    py = np.ascontiguousarray(poly[:, 1])
    for i in range(w.shape[0]):
        out[i, 0] = _interp(w[i], cum, px)
        out[i, 1] = _interp(w[i], cum, py)
    return out


@numba.njit(**_JIT)
def _cumlen_k(p: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    n = p.shape[0]
    out = np.empty(n)
    out[0] = 0.0
    acc = 0.0
    for i in range(1, n):
        acc += math.hypot(p[i, 0] - p[i - 1, 0], p[i, 1] - p[i - 1, 1])
        out[i] = acc
    return out


@numba.njit(**_JIT)
def _contour_arc(c: np.ndarray) -> tuple[np.ndarray, float]:  # pragma: no cover - compiled
    """Arc length ``s`` (K,) of each point along the closed contour, and the perimeter."""
    k = c.shape[0]
    s = _cumlen_k(c)
    total = s[k - 1] + math.hypot(c[0, 0] - c[k - 1, 0], c[0, 1] - c[k - 1, 1])
    return s, total


@numba.njit(**_JIT)
def _pca_kernel(c: np.ndarray) -> tuple[float, float, float, float]:  # pragma: no cover
    """§IV A with exact area moments of the polygon (Green's theorem).

    The paper takes PCA of the pixels inside the contour; the polygon's area moments are
    the same quantities without the pixel discretisation (they differ from pixel sums by
    O(1 px) on the mean and by the 1/12 px² variance of a unit pixel).

    Returns twice the signed area (image coords, negative for head→left→tail→right), the
    barycentre (x, y) and the major eigenvector's angle θ (NaN for zero area).
    """
    k = c.shape[0]
    rx, ry = 0.0, 0.0
    for i in range(k):  # c.mean(axis=0): sequential over rows
        rx += c[i, 0]
        ry += c[i, 1]
    rx /= k
    ry /= k
    x = np.empty(k)
    y = np.empty(k)
    for i in range(k):
        x[i] = c[i, 0] - rx
        y[i] = c[i, 1] - ry
    cr = np.empty(k)
    tx = np.empty(k)
    ty = np.empty(k)
    txx = np.empty(k)
    tyy = np.empty(k)
    txy = np.empty(k)
    for i in range(k):
        j = i + 1 if i + 1 < k else 0
        xi, yi, xn, yn = x[i], y[i], x[j], y[j]
        r = xi * yn - xn * yi
        cr[i] = r
        tx[i] = (xi + xn) * r
        ty[i] = (yi + yn) * r
        txx[i] = (xi * xi + xi * xn + xn * xn) * r
        tyy[i] = (yi * yi + yi * yn + yn * yn) * r
        txy[i] = (xi * yn + 2.0 * xi * yi + 2.0 * xn * yn + xn * yi) * r
    a2 = _pw_sum(cr, 0, k)
    if not abs(a2) > 0.0:
        return 0.0, rx, ry, np.nan
    cx = _pw_sum(tx, 0, k) / (3.0 * a2)
    cy = _pw_sum(ty, 0, k) / (3.0 * a2)
    sxx = _pw_sum(txx, 0, k) / (6.0 * a2) - cx * cx
    syy = _pw_sum(tyy, 0, k) / (6.0 * a2) - cy * cy
    sxy = _pw_sum(txy, 0, k) / (12.0 * a2) - cx * cy
    return a2, rx + cx, ry + cy, 0.5 * math.atan2(2.0 * sxy, sxx - syy)


@numba.njit(**_JIT)
def _approach_keep(m: np.ndarray, order: np.ndarray, ex: float, ey: float) -> np.ndarray:  # pragma: no cover
    """Eq. 1's midpoints ``m[order]``, ordered toward the end ``(ex, ey)``, without a hook
    at it: the positions in ``order`` kept.

    Near an end the two sides meet where the smooth contour is split, which for a forked
    caudal fin (split at the notch, the tail at the tips' midpoint) or a blunt end can lie
    off to one side of the end point: the axis would curl there and back. Within
    ``_END_TRIM``×(axis length) of the end (the last such stretch) each kept midpoint is
    nearer the end than every one before it.
    """
    n = order.shape[0]
    if n < 2:
        return order
    d = np.empty(n)
    for i in range(n):
        d[i] = math.hypot(m[order[i], 0] - ex, m[order[i], 1] - ey)
    seg = np.empty(n - 1)
    for i in range(n - 1):
        a, b = order[i], order[i + 1]
        seg[i] = math.hypot(m[b, 0] - m[a, 0], m[b, 1] - m[a, 1])
    reach = _END_TRIM * (_pw_sum(seg, 0, n - 1) + d[n - 1])
    start = 0
    for i in range(n):
        if d[i] > reach:
            start = i + 1
    if start >= n:
        return order
    keep = np.empty(n, np.int64)
    nk = 0
    for i in range(start):
        keep[nk] = order[i]
        nk += 1
    prior = np.inf
    for i in range(start, n):
        if d[i] < prior:
            keep[nk] = order[i]
            nk += 1
        if d[i] < prior:
            prior = d[i]
    return keep[:nk]


@numba.njit(**_JIT)
def _axis_kernel(smooth: np.ndarray, h: int, t: int, head: np.ndarray, tail: np.ndarray):  # pragma: no cover
    """Eq. 1 between smooth-contour indices ``h`` and ``t`` (see :class:`_Axis`).

    Returns (poly (M, 2), cum (M,), width (l1,), frac (l1,), ok); ``ok`` is False when
    head and tail coincide.
    """
    k = smooth.shape[0]
    nf = (t - h) % k + 1
    nb = (h - t) % k + 1
    if nf <= nb:  # Eq. 1: l1 <= l2; p forward from h, q backward from h
        n1, n2, s1, s2 = nf, nb, 1, -1
    else:
        n1, n2, s1, s2 = nb, nf, -1, 1
    p = np.empty((n1, 2))
    q = np.empty((n2, 2))
    for i in range(n1):
        j = (h + s1 * i) % k
        p[i, 0], p[i, 1] = smooth[j, 0], smooth[j, 1]
    for i in range(n2):
        j = (h + s2 * i) % k
        q[i, 0], q[i, 1] = smooth[j, 0], smooth[j, 1]
    lp = _cumlen_k(p)
    lq = _cumlen_k(q)
    empty = np.empty((0, 2))
    e1 = np.empty(0)
    if not (lp[n1 - 1] > 0.0 and lq[n2 - 1] > 0.0):
        return empty, e1, e1, e1, False
    f = np.empty(n1)
    for i in range(n1):
        f[i] = lp[i] / lp[n1 - 1]
    fq = np.empty(n2)
    for i in range(n2):
        fq[i] = lq[i] / lq[n2 - 1]
    qx = np.ascontiguousarray(q[:, 0])
    qy = np.ascontiguousarray(q[:, 1])
    # Eq. 1 pairs p_i with q_⌊l2/l1·i⌋, i.e. at the same fraction of the point count;
    # for the evenly spaced pixel contours of the paper that is the same fraction of
    # arc length, which is what we match here (also right for unevenly spaced input).
    m = np.empty((n1, 2))
    width = np.empty(n1)  # body width at fraction f from the head
    for i in range(n1):
        ix = _interp(f[i], fq, qx)
        iy = _interp(f[i], fq, qy)
        m[i, 0] = 0.5 * (p[i, 0] + ix)  # Eq. 1
        m[i, 1] = 0.5 * (p[i, 1] + iy)
        width[i] = math.hypot(p[i, 0] - ix, p[i, 1] - iy)
    # The smoothed contour's ends are retracted by the low-pass filter; the axis runs
    # on to the actual head and tail points, approaching each without a hook.
    order = np.arange(n1)
    kept = _approach_keep(m, order, tail[0], tail[1])
    kept = _approach_keep(m, kept[::-1].copy(), head[0], head[1])[::-1]
    nm = kept.shape[0]
    poly = np.empty((nm + 2, 2))
    poly[0, 0], poly[0, 1] = head[0], head[1]
    for i in range(nm):
        poly[i + 1, 0], poly[i + 1, 1] = m[kept[i], 0], m[kept[i], 1]
    poly[nm + 1, 0], poly[nm + 1, 1] = tail[0], tail[1]
    cum = _cumlen_k(poly)
    return poly, cum, width, f, cum[nm + 1] > 0.0


@numba.njit(**_JIT)
def _samples(poly, cum, s_c, u_num, l_num):  # pragma: no cover - compiled
    """§IV C: the centre (at ``s_c`` along the axis) and the uniform up / low samples."""
    length = cum[cum.shape[0] - 1]
    cx, cy = _at_len(poly, cum, s_c)
    centre = np.array([cx, cy])
    up = np.empty((u_num, 2))
    for i in range(u_num):
        up[i, 0], up[i, 1] = _at_len(poly, cum, s_c * (1.0 - (i + 1) / (u_num + 1)))
    low = np.empty((l_num, 2))
    for i in range(l_num):
        low[i, 0], low[i, 1] = _at_len(poly, cum, s_c + (length - s_c) * (i + 1) / (l_num + 1))
    return centre, up, low


@numba.njit(**_JIT)
def _resample_k(poly, cum, n):  # pragma: no cover - compiled
    """The polyline resampled to ``n`` points evenly in arc length (itself when it has at
    most ``n``), with the new arc lengths (``np.linspace``'s values)."""
    if poly.shape[0] <= n:
        return poly, cum
    stop = cum[cum.shape[0] - 1]
    step = stop / (n - 1)
    w = np.empty(n)
    for i in range(n):
        w[i] = i * step + 0.0 if step != 0.0 else (i / (n - 1)) * stop + 0.0
    w[n - 1] = stop
    return _at_lengths(poly, cum, w), w


@numba.njit(**_JIT)
def _seg_d2(px, py, ax, ay, dx, dy):  # pragma: no cover - compiled
    """Squared distance from (px, py) to the segment a → a + d, and its parameter t."""
    ll = dx * dx + dy * dy
    t = ((px - ax) * dx + (py - ay) * dy) / ll if ll > 0.0 else 0.0
    t = min(max(t, 0.0), 1.0)
    cx, cy = ax + t * dx, ay + t * dy
    return (px - cx) ** 2 + (py - cy) ** 2, t, cx, cy


@numba.njit(**_JIT)
def _project_kernel(
    pts: np.ndarray, poly: np.ndarray, cum: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Closest points of ``pts`` on the polyline: the first segment (in order) with the
    smallest squared distance. Segments whose bounding box is clearly farther than the
    distance to the previous point's segment are skipped: they cannot be that first
    smallest (the margin covers rounding), so the answer is the full scan's, bit for bit.
    """
    n, m = pts.shape[0], poly.shape[0] - 1
    closest = np.empty((n, 2))
    dist = np.empty(n)
    along = np.empty(n)
    x0 = np.empty(m)
    x1 = np.empty(m)
    y0 = np.empty(m)
    y1 = np.empty(m)
    for j in range(m):
        x0[j], x1[j] = min(poly[j, 0], poly[j + 1, 0]), max(poly[j, 0], poly[j + 1, 0])
        y0[j], y1[j] = min(poly[j, 1], poly[j + 1, 1]), max(poly[j, 1], poly[j + 1, 1])
    guess = 0
    for i in range(n):
        px, py = pts[i, 0], pts[i, 1]
        ax, ay = poly[guess, 0], poly[guess, 1]
        ub = _seg_d2(px, py, ax, ay, poly[guess + 1, 0] - ax, poly[guess + 1, 1] - ay)[0]
        ub = ub * (1.0 + 1e-9) + 1e-12
        best, bx, by, ba, bj = np.inf, poly[0, 0], poly[0, 1], 0.0, 0
        for j in range(m):
            ex = max(x0[j] - px, px - x1[j], 0.0)
            ey = max(y0[j] - py, py - y1[j], 0.0)
            if ex * ex + ey * ey > ub:
                continue
            ax, ay = poly[j, 0], poly[j, 1]
            d2, t, cx, cy = _seg_d2(px, py, ax, ay, poly[j + 1, 0] - ax, poly[j + 1, 1] - ay)
            if d2 < best:
                best, bx, by, ba, bj = d2, cx, cy, cum[j] + t * (cum[j + 1] - cum[j]), j
        guess = bj
        closest[i, 0], closest[i, 1] = bx, by
        dist[i] = np.sqrt(best)
        along[i] = ba
    return closest, dist, along
