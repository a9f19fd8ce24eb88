"""Contour → :class:`~fishmocap.motion.FishPose`: the feature extraction of paper §IV A–D.

The one feature extractor of the project: video frames (``capture.pipeline``) and target
pictures / 3D snapshots (``target.build``) both call :func:`extract_features`.

Steps (each cited next to its code):

A. global motion: PCA of the region inside the contour → barycentre (the centre is its
   projection on the medial axis); ``m_dir``, the heading, from the centre to the head;
B. head and tail: farthest point from the barycentre, head in the opposite half, forked
   caudal fin → tail = midpoint of the two tips; orientation from ``prev_m_dir`` or shape;
C. medial axis: Eq. 1 on the elliptic-Fourier smoothed contour (Eqs. 2–6), centre moved
   onto it, ``up_axis`` / ``low_axis`` sampled uniformly by arc length;
D. fins: on each side, the contour point farthest from the medial axis; junctions by Fig. 4.

Where the paper leaves a choice open, the choice made here is documented at its code:
polygon area moments instead of pixel counts (A), the shape cue for head vs tail (B),
arc-length matching in Eq. 1 (C), the fin search zone, the junction tie-break and the
junction of a fin whose edge bows outward (D), and the caudal fork from the convex hull (B).
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numba
import numpy as np

from ..errors import FeatureError
from ..motion import FishPose
from .efd import _smooth_kernel
from .tailtrace import end_contrast, grey_crop, trace_tail

__all__ = ["extract_features", "MIN_CONTOUR_POINTS"]

#: Fewer contour points than this cannot describe a fish with fins.
MIN_CONTOUR_POINTS = 20

# §IV B — where the paper is silent. Fractions of the medial-axis length L or perimeter T.
_LOCAL_CENTRE = 0.045  # an end's local centre: this×T of arc either side (≈ 0.1 L)
_REFINE_PASSES = 8  # at most; it stops when the end stays put
_END_WINDOW = 0.5  # an end is refined within ±this× that distance of contour arc length
_FORK_WINDOW = 0.16  # the second caudal tip lies within this×T of contour arc of the first
_FORK_TIP_RATIO = 0.4  # ... stands out beyond the notch at least this fraction of the first
_FORK_NOTCH = 0.04  # ... and a notch at least this×L deep separates the two tips
_FORK_LOBE = 0.04  # ... each tip is the farthest from the notch over this×T of arc past it
_FORK_LOBE_TOL = 1.05  # ... give or take this factor (a blunted tip is flat)
_WIDTH_ZONES = ((0.1, 0.4), (0.6, 0.9))  # body zones compared for head vs tail
_SHAPE_MIN = 0.08  # |shape score| below this is no evidence: the paper's far-point rule
_SHAPE_STRONG = 0.65  # |shape score| above this overrules a confident prev_m_dir
_FORK_WEIGHT = 0.4  # a fork at one end only adds this to the score toward "that is the tail"
_PREV_CONF = 0.3  # |cos| between prev_m_dir and the head-tail heading needed to trust it
_HEADING_BACK = 0.3  # heading at an end: from the axis point this×L back to the end
_CAP_REACH = 0.06  # an end's cap: the outline this×T of arc either side of it, closed by its chord
_CAP_WINDOW = 0.2  # other end candidates lie within this×T of contour arc of the far point
_CAP_NEAR = 0.85  # ... at least this fraction of its distance from the barycentre
_CAP_GAIN = 1.15  # ... and one replaces it when its cap is this many times as thick
# §IV D
_FIN_ZONE = (0.0, 0.6)  # video default: pectoral fin tips lie in the front 60 % of the axis
_PEDUNCLE_SEARCH = (0.5, 0.97)  # fin_zone="body": the caudal peduncle is searched here (×L)
_PEDUNCLE_BINS = 48  # ... as the narrowest of this many slices of the axis
_FIN_OUTSIDE = 0.01  # fin_zone="body": a fin point lies this×L outside the smooth contour
_END_TRIM = 0.1  # Eq. 1 midpoints within this×L of an end must approach it (no hook)
_AXIS_QUERY_POINTS = 64  # the axis is resampled to this many points for distance queries
_ANGLE_TOL_PX = 0.75  # Fig. 4: angles within this many pixels (at the distance) are ties
_JUNCTION_NOTCH = 0.006  # Fig. 4: a notch between fin and body is at least this×L deep
_JUNCTION_REACH = 0.25  # Fig. 4: P→Q paths end this×L along the axis from the fin tip (its base)
# §IV B with the grey image (``image=``) and the previous head (``prev_head=``)
_SNOUT_ARC = (0.1, 0.16)  # the snout: the midline of pairs this×T either side of the head ...
_SNOUT_AXIS = (0.12, 0.3)  # ... or the medial axis over these fractions of L (from the head)
_SNOUT_BAND = 0.08  # ... its front: the outline within this×L of that line, farthest along it
_SNOUT_MOVE = 0.12  # ... kept when within this×L of the far-point head
_SNOUT_OFF = 0.03  # ... sought when the far point lies this×L or more off that line
_END_ZONE = (0.02, 0.22)  # an end's contrast: the axis (and ±1/3 of its width) over these ×L
_IMAGE_STRONG = 0.3  # (head - tail)/max contrast above this decides head vs tail
# ... when the more contrasted end stands out by at least this many grey levels (a larva's
# head by 60-130): ends within the noise of the background say nothing, whatever their
# ratio (a curled larva cut by the segmentation: 8 against 0, the head put on the tail).
_IMAGE_MIN = 10.0
_PREV_HEAD_RATIO = 0.5  # an end this much nearer the previous head than the other is the head
_PREV_HEAD_NEAR = 0.35  # ... and within this×L of it
_CURLED = 0.6  # head-tail chord below this×L: the shape is no evidence against continuity
_TRACE_MIN_POINTS = 3  # a traced tail shorter than this many px is noise


# ----------------------------------------------------------------------------- helpers
def _validate(contour: Any) -> np.ndarray:
    try:
        c = np.array(contour, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FeatureError(f"contour: expected a (K, 2) float array, got {type(contour).__name__}") from exc
    if c.ndim == 3 and c.shape[1:] == (1, 2):  # OpenCV's (K, 1, 2) contour layout
        c = c[:, 0, :]
    if c.ndim != 2 or c.shape[1] != 2:
        raise FeatureError(f"contour: expected a (K, 2) array, got shape {c.shape}")
    if c.shape[0] < MIN_CONTOUR_POINTS:
        raise FeatureError(f"contour: expected at least {MIN_CONTOUR_POINTS} points, got {c.shape[0]}")
    if not np.all(np.isfinite(c)):
        raise FeatureError("contour: contains non-finite coordinates")
    return c


# ----------------------------------------------------------------------------- kernels
#
# Every per-point loop of the extraction is compiled (numba, nogil). Each kernel follows
# the numpy expression it replaces operation for operation (same formulas and order, the
# same first-maximum / last-tie rules, numpy's pairwise summation where a ``.sum()`` fed a
# decision), so the results equal the former numpy code to rounding (see
# benchmarks/bench_features.py, which runs the former implementation side by side).
_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT)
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


@numba.njit(**_JIT)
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


@numba.njit(**_JIT)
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
    s = np.empty(k)
    s[0] = 0.0
    acc = 0.0
    for i in range(1, k):
        acc += math.hypot(c[i, 0] - c[i - 1, 0], c[i, 1] - c[i - 1, 1])
        s[i] = acc
    total = acc + math.hypot(c[0, 0] - c[k - 1, 0], c[0, 1] - c[k - 1, 1])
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
    out = np.empty(max(m - 1, 0), np.int64)
    for i in range(m - 1):
        out[i] = first[rank[st[i]]]
    out = np.unique(out)
    if out.shape[0] < 3:
        return out[:0]
    return out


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

    ``(bx, by)`` is ``base``. Returns (found, tip 0, tip 1, notch, axial).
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
                run = np.concatenate((piece[q : b + 1], piece[a:q]))
                piece[a : b + 1] = run
            break
    if nn < 4:
        return False, -1, -1, -1, False
    hv = _hull(c, piece)
    if hv.shape[0] == 0:  # a degenerate (collinear) piece has no notch to bridge
        return False, -1, -1, -1, False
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
    return found, b0, b1, bn, b_ax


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


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 0.0 else np.array([1.0, 0.0])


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


def _project(pts: np.ndarray, poly: np.ndarray, cum: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest points of ``pts`` (N, 2) on the polyline ``poly`` (M, 2), M >= 2.

    Returns (closest (N, 2), distance (N,), arc length along the polyline (N,)).
    """
    return _project_kernel(
        np.ascontiguousarray(pts, dtype=np.float64),
        np.ascontiguousarray(poly, dtype=np.float64),
        np.ascontiguousarray(cum, dtype=np.float64),
    )


def _peduncle(dist: np.ndarray, along: np.ndarray, left: np.ndarray, length: float) -> float:
    """Arc length along the axis of the caudal peduncle: the narrowest slice of the rear.

    ``dist`` / ``along`` are every contour point's distance from the axis and its
    projection's arc length, ``left`` marks one side. The width of a slice is the sum of
    the two sides' largest distances in it (their outline envelope), so a fin in the
    slice counts as width and the caudal lobes, which project onto the axis's end, lie
    beyond the minimum.
    """
    lo, hi = (f * length for f in _PEDUNCLE_SEARCH)
    edges = np.linspace(lo, hi, _PEDUNCLE_BINS + 1)
    b = np.digitize(along, edges) - 1
    ok = (b >= 0) & (b < _PEDUNCLE_BINS)
    env = np.full((2, _PEDUNCLE_BINS), np.nan)
    for k, m in enumerate((left, ~left)):
        sel = ok & m
        if np.any(sel):
            acc = np.full(_PEDUNCLE_BINS, -np.inf)
            np.maximum.at(acc, b[sel], dist[sel])
            env[k] = np.where(np.isfinite(acc), acc, np.nan)
    width = env.sum(axis=0)
    if not np.any(np.isfinite(width)):
        return hi
    i = int(np.nanargmin(width))
    return float(0.5 * (edges[i] + edges[i + 1]))


def _outside(c: np.ndarray, smooth: np.ndarray) -> np.ndarray:
    """(K,) distance of each contour point outside the smooth contour (0 inside it)."""
    poly = np.ascontiguousarray(smooth, dtype=np.float32).reshape(-1, 1, 2)
    d = np.array([cv2.pointPolygonTest(poly, (float(x), float(y)), True) for x, y in c])
    return np.maximum(-d, 0.0)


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


def _snout(
    c: np.ndarray,
    s: np.ndarray,
    total: float,
    length: float,
    h: int,
    head: np.ndarray,
    poly: np.ndarray | None = None,
    cum: np.ndarray | None = None,
) -> tuple[int, np.ndarray]:
    """§IV B, where the paper is silent: the head on the snout at the midline.

    The farthest point of a blunt head is one of its corners (it sits where the outline's
    pixel steps put it, a few % of the body length off the midline). The midline near the
    head is found from the outline's two sides: the midpoints of the pairs of points
    ``_SNOUT_ARC`` of the perimeter either side of the head (Eq. 1 locally, which stays on
    the midline of a symmetric head wherever on its cap the pairs start). The snout is
    where the line through them leaves the outline.
    Returns (the contour index nearest that point, the point); ``h`` and ``head`` when
    they are on that line already (a pointed or evenly rounded snout) or the line finds
    no crossing near them.
    """
    if poly is not None:
        m1 = np.array(_at_len(poly, cum, _SNOUT_AXIS[0] * length))
        m2 = np.array(_at_len(poly, cum, _SNOUT_AXIS[1] * length))
    else:
        m1 = np.array(_local_centre_k(c, s, total, h, _SNOUT_ARC[0] * total))
        m2 = np.array(_local_centre_k(c, s, total, h, _SNOUT_ARC[1] * total))
    d = m1 - m2
    n = float(np.hypot(*d))
    if not n > 0.0:
        return h, head
    d /= n
    off = head - m1
    if abs(float(off[0] * d[1] - off[1] * d[0])) < _SNOUT_OFF * length:
        return h, head
    # The front of the head along that line (of a larva's two eyes, the notch between
    # them is no snout): the outline near the head projected onto it.
    arc = np.abs(s - s[h])
    arc = np.minimum(arc, total - arc)
    rel = c - m1
    along = rel @ d
    side = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])
    near = (arc <= _SNOUT_ARC[1] * total) & (side <= _SNOUT_BAND * length)
    if not np.any(near):
        return h, head
    hit = m1 + float(along[near].max()) * d
    if float(np.hypot(*(hit - head))) > _SNOUT_MOVE * length:
        return h, head
    i = int(np.argmin(np.hypot(c[:, 0] - hit[0], c[:, 1] - hit[1])))
    return i, hit


def _end_points(
    poly: np.ndarray, cum: np.ndarray, width: np.ndarray, frac: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of the two ends of the body for :func:`~.tailtrace.end_contrast`:
    the axis over ``_END_ZONE``×L from each end, and beside it at ±1/3 of the body's
    half-width. Returns (points at the start of ``poly``, points at its end)."""
    length = float(cum[-1])
    f = np.linspace(_END_ZONE[0], _END_ZONE[1], 8)
    ff = np.concatenate([f, 1.0 - f])
    w = ff * length
    pts = _at_lengths(poly, cum, w)
    tang = _at_lengths(poly, cum, np.minimum(w + 1.0, length)) - pts
    tang /= np.maximum(np.hypot(tang[:, 0], tang[:, 1]), 1e-9)[:, None]
    off = (np.interp(ff, frac, width) / 6.0)[:, None] * np.c_[-tang[:, 1], tang[:, 0]]
    both = (pts, pts + off, pts - off)
    return np.vstack([b[:8] for b in both]), np.vstack([b[8:] for b in both])


def _first_beyond(a: np.ndarray, limit: float, sign: float) -> int:
    """Position of the first ``a`` beyond ``limit`` (above it for ``sign`` > 0, below for
    < 0), or ``len(a)``."""
    over = np.flatnonzero(sign * (a - limit) > 0.0)
    return int(over[0]) if over.size else len(a)


# ----------------------------------------------------------------------------- public
def extract_features(
    contour: np.ndarray,
    *,
    u_num: int = 3,
    l_num: int = 15,
    harmonics: int = 5,
    prev_m_dir: np.ndarray | None = None,
    fin_zone: tuple[float, float] | str = _FIN_ZONE,
    body_end: bool = True,
    image: np.ndarray | None = None,
    prev_head: np.ndarray | None = None,
) -> FishPose:
    """Every Table I attribute of a fish from its closed contour (§IV A–D).

    Parameters
    ----------
    contour : (K, 2) float array
        Closed outline, (x, y) pixels (x right, y down), the last point not repeated,
        either orientation (clockwise or counter-clockwise), K >= 20.
    u_num, l_num : int
        Number of medial-axis samples from the centre toward the head / the tail (>= 1).
    harmonics : int
        ``S``, the elliptic Fourier harmonics of the smooth contour (Eqs. 2–6).
    prev_m_dir : (2,) float array, optional
        The previous frame's ``m_dir``. When given, it decides which end is the head
        (§IV A: orientations of consecutive frames stay within π/2) unless the shape says
        otherwise with strong evidence; when absent, the shape decides.
    fin_zone : (start, end) fractions of the medial axis from the head, or ``"body"``
        Where the fin tips (§IV D) are searched. The default, the front 60 %, is where a
        top view shows the pectoral fins (behind it a wide caudal fin would win).
        ``"body"``: from the head to the caudal peduncle (the narrowest slice of the rear
        half), for pictures whose fins are anywhere along the body, such as the dorsal
        and ventral fins of a cartoon fish seen from the side.
    body_end : bool
        Top views (video): an end candidate whose cap is thin (a pectoral fin tip beside
        the snout on a sharply bent body) gives way to a thicker tip near it
        (:func:`_body_end`). Off for side-view pictures: there a big dorsal fin has the
        thick cap and an open mouth makes the snout look thin (the bundled cartoon fish).
    image : (H, W) uint8, optional
        The grey frame the contour was found in (same pixels). It adds two cues the
        outline cannot give (:mod:`~fishmocap.capture.tailtrace`): which end stands out
        more from the background (a larva's head, eyes and all, against its faint tail:
        decides head vs tail when clear, whatever the body's curl), and the faint tail
        beyond the silhouette, followed as a ridge of the grey image to its tip (the
        tail point and the medial axis then run on to it; an unforked tail only).
    prev_head : (2,) float, optional
        The previous frame's head. An end clearly nearer to it is the head (continuity of
        position, which holds through a C-bend where ``m_dir`` turns over), unless the
        grey image says otherwise.

    Returns
    -------
    FishPose
        With ``contour`` (the input), ``smooth_contour`` (K, 2) and ``medial_axis``
        (M, 2, dense, head → tail).

    Raises
    ------
    FeatureError
        For fewer than 20 points, non-finite coordinates, zero area, or a contour whose
        head and tail cannot be told apart.
    """
    u_num, l_num, harmonics = int(u_num), int(l_num), int(harmonics)
    if u_num < 1 or l_num < 1 or harmonics < 1:
        raise ValueError(
            f"u_num, l_num, harmonics: expected integers >= 1, got {u_num}, {l_num}, {harmonics}"
        )
    zone_frac: tuple[float, float] | None = None
    if isinstance(fin_zone, str):
        if fin_zone != "body":
            raise ValueError(f"fin_zone: expected (start, end) fractions or 'body', got {fin_zone!r}")
    else:
        try:
            z0, z1 = (float(f) for f in fin_zone)
        except (TypeError, ValueError):
            raise ValueError(
                f"fin_zone: expected (start, end) fractions or 'body', got {fin_zone!r}"
            ) from None
        if not 0.0 <= z0 < z1 <= 1.0:
            raise ValueError(f"fin_zone: expected 0 <= start < end <= 1, got {fin_zone!r}")
        zone_frac = (z0, z1)
    c = np.ascontiguousarray(_validate(contour))
    k = len(c)
    s, total = _contour_arc(c)
    a2, bx, by, theta = _pca_kernel(c)  # §IV A
    area = 0.5 * float(a2)
    if not abs(area) > 1e-6 * total * total:
        raise FeatureError(f"contour: encloses (almost) zero area ({abs(area):.3g} px²)")
    bary = np.array([bx, by])
    v = np.array([math.cos(theta), math.sin(theta)])
    prev: np.ndarray | None = None
    if prev_m_dir is not None:
        prev = np.asarray(prev_m_dir, dtype=np.float64).reshape(-1)
        if prev.shape != (2,) or not np.all(np.isfinite(prev)) or not np.hypot(*prev) > 0.0:
            raise ValueError(f"prev_m_dir: expected a finite non-zero (2,) vector, got {prev_m_dir!r}")
    ph: np.ndarray | None = None
    if prev_head is not None:
        ph = np.asarray(prev_head, dtype=np.float64).reshape(-1)
        if ph.shape != (2,) or not np.all(np.isfinite(ph)):
            raise ValueError(f"prev_head: expected a finite (2,) point, got {prev_head!r}")
    gray: np.ndarray | None = None
    if image is not None:
        gray = np.asarray(image)
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(
                f"image: expected an (H, W) uint8 grey image, got {getattr(image, 'shape', '?')} "
                f"{getattr(image, 'dtype', type(image).__name__)}"
            )

    smooth = _smooth_kernel(c, harmonics)  # §IV C, Eqs. 2–6 (c is valid, total > 0)

    # §IV B: tail candidate = farthest from the barycentre, head = farthest in the other
    # half (the half of equal arc length not centred on the tail).
    ia, ib = _far_points(c, s, total, bx, by)
    if ia == ib:
        raise FeatureError("contour: head and tail cannot be told apart")

    # Walk each end to the tip seen from a local centre on its own midline (the far points
    # from the barycentre can be well off a bent fish's tips), then look for caudal forks.
    reach = _LOCAL_CENTRE * total
    ia, ib = _walk_end(c, s, total, ia, reach), _walk_end(c, s, total, ib, reach)
    # A pectoral fin tip beside the snout is no body end (a caudal fork's lobes stay: the
    # fork test below takes the tail between them); the head-tail chord stands in for L.
    chord = float(np.hypot(*(c[ia] - c[ib])))
    if body_end:
        ea, eb = (
            e if _fork_kernel(c, s, total, e, chord, bx, by)[4] else _body_end(c, s, total, e, bx, by, reach)
            for e in (ia, ib)
        )
        if ea == eb != ia and eb != ib:
            # Curled into a C, both far points can lie on the tail's loop, and both give way
            # to the one thick tip (the head): it takes the place of the nearer one (along
            # the contour), the farther one stays the other end.
            def arc(i: int) -> float:
                d = abs(float(s[i] - s[ea]))
                return min(d, total - d)

            ea, eb = (ea, ib) if arc(ia) <= arc(ib) else (ia, eb)
        ia, ib = ea, eb
    if ia == ib:
        raise FeatureError("contour: head and tail cannot be told apart")
    if ph is not None:
        # Curled into a C, the far points can both lie on the tail's loop: when neither is
        # near the previous head, the tip nearest to it is the head's end (it kept the
        # place of the previous head; a tail does not jump there in one frame), and the
        # tail's the tip half the perimeter round from it.
        near_lim = _PREV_HEAD_NEAR * 0.5 * total  # half the perimeter: about L
        if min(np.hypot(*(c[ia] - ph)), np.hypot(*(c[ib] - ph))) > near_lim:
            j = int(np.argmin(np.hypot(c[:, 0] - ph[0], c[:, 1] - ph[1])))
            j = _walk_end(c, s, total, j, reach)
            if np.hypot(*(c[j] - ph)) < near_lim:
                # the tail tip of a thin body: half the perimeter round from the head
                half = (s[j] + 0.5 * total) % total
                other = _walk_end(c, s, total, int(np.argmin(np.abs(s - half))), reach)
                arc = min(abs(s[other] - s[j]), total - abs(s[other] - s[j]))
                if arc > 0.25 * total:
                    ia, ib = j, other
    poly, cum, width, frac, ok = _axis_kernel(smooth, ia, ib, c[ia], c[ib])
    if not ok:
        raise FeatureError("contour: head and tail coincide")
    length = float(cum[-1])
    back = _HEADING_BACK * length
    base_a = np.array(_at_len(poly, cum, back))
    base_b = np.array(_at_len(poly, cum, length - back))
    out_a, out_b = _unit(c[ia] - base_a), _unit(c[ib] - base_b)
    # One search per end: each is evidence for head vs tail, the tail's is then its fork.
    fork_a = _fork_kernel(c, s, total, ia, length, base_a[0], base_a[1])
    fork_b = _fork_kernel(c, s, total, ib, length, base_b[0], base_b[1])

    # Head or tail? A fish is blunt at the head and tapers (often forks) to the tail;
    # prev_m_dir, when given and clearly aligned, decides (the paper's calibration).
    score = _shape_score_k(width, frac)
    axial_a = fork_a[0] and fork_a[4]
    axial_b = fork_b[0] and fork_b[4]
    if axial_a and not axial_b:
        score -= _FORK_WEIGHT
    elif axial_b and not axial_a:
        score += _FORK_WEIGHT
    heading = _unit(out_a - out_b)  # toward end a, if a is the head
    # The grey image: which end stands out more from the background (a larva's head
    # against its faint tail); the previous head: which end it is nearer to.
    crop = None
    img_score = 0.0
    if gray is not None:
        inside = _at_lengths(poly, cum, np.linspace(0.2, 0.6, 9) * length)
        crop = grey_crop(gray, c, max(4.0, 0.1 * length), inside, trace=False)
        if crop is not None:
            pts_a, pts_b = _end_points(poly, cum, width, frac)
            ca, cb = end_contrast(crop, pts_a), end_contrast(crop, pts_b)
            top = max(ca, cb)
            img_score = (ca - cb) / top if top >= _IMAGE_MIN else 0.0
    near = 0  # +1: end a is clearly nearer the previous head, -1: end b
    if ph is not None:
        da, db = float(np.hypot(*(c[ia] - ph))), float(np.hypot(*(c[ib] - ph)))
        if da < _PREV_HEAD_RATIO * db and da < _PREV_HEAD_NEAR * length:
            near = 1
        elif db < _PREV_HEAD_RATIO * da and db < _PREV_HEAD_NEAR * length:
            near = -1
    curled = chord < _CURLED * length
    a_is_head: bool
    if abs(img_score) >= _IMAGE_STRONG:
        a_is_head = img_score > 0.0
    elif near != 0:
        a_is_head = near > 0
        if not curled and (
            (score <= -_SHAPE_STRONG and a_is_head) or (score >= _SHAPE_STRONG and not a_is_head)
        ):
            a_is_head = not a_is_head
    elif prev is not None and abs(float(heading @ prev)) / np.hypot(*prev) >= _PREV_CONF:
        a_is_head = bool(heading @ prev > 0.0)
        if (score <= -_SHAPE_STRONG and a_is_head) or (score >= _SHAPE_STRONG and not a_is_head):
            a_is_head = not a_is_head
    elif abs(score) >= _SHAPE_MIN:
        a_is_head = score > 0.0
    else:
        a_is_head = False  # the paper's rule: the farthest point is the tail
    if a_is_head:
        h, t, fork = ia, ib, fork_b
    else:
        h, t, fork, heading = ib, ia, fork_a, -heading
    # A larva-like head (far darker or brighter than the tail, in the grey image, and no
    # caudal fork): the head on the snout at the midline, not on a corner of the blunt
    # head.
    # (A forked caudal fin marks a fish whose head tapers: the synthetic fish's far point
    # is nearer its snout than the trunk's line, bent by the pectoral fins, gives.)
    snout = abs(img_score) >= _IMAGE_STRONG and not fork[0]
    head = c[h].copy()
    if snout:
        pa, ca = (poly, cum) if a_is_head else (poly[::-1].copy(), cum[-1] - cum[::-1])
        h, head = _snout(c, s, total, length, h, head, pa, ca)
    if fork[0]:  # §IV B: tail = midpoint of the two caudal tips
        tail = 0.5 * (c[fork[1]] + c[fork[2]])
        t = fork[3]  # the contour splits at the notch between the tips
    else:
        tail = c[t].copy()

    # §IV A's major eigenvector, signed toward the head (by prev_m_dir when the heading
    # cannot say, e.g. a U-bend whose major axis is across the head-tail chord): m_dir's
    # fallback only (below).
    vh = float(v @ heading)
    if abs(vh) < 0.2 and prev is not None:
        m_dir = v if v @ prev >= 0.0 else -v
    else:
        m_dir = v if vh >= 0.0 else -v

    # §IV C: Eq. 1 on the smooth contour split at head and tail.
    poly, cum, width, _, ok = _axis_kernel(smooth, h, t, head, tail)
    if not ok:
        raise FeatureError("contour: head and tail coincide")
    # Split at the snout, the axis near the head is the body's: the snout once more.
    h2, head2 = _snout(c, s, total, length, h, head, poly, cum) if snout else (h, head)
    if h2 != h:
        poly2, cum2, width2, _, ok = _axis_kernel(smooth, h2, t, head2, tail)
        if ok:
            h, head, poly, cum, width = h2, head2, poly2, cum2, width2
    length = float(cum[-1])
    if crop is not None and not fork[0]:
        # The faint tail beyond the silhouette, to its tip: the axis runs on along it.
        back_pt = np.array(_at_len(poly, cum, max(length - 0.08 * length, 0.0)))
        half = 0.5 * float(np.median(width[-max(3, len(width) // 10) :])) if len(width) else 1.0
        # the crop where the trace can go: ahead of the tail end, bending by up to ~45°
        out_dir = _unit(tail - back_pt)
        reach_t = 0.8 * length
        ahead = np.array([tail, tail + reach_t * out_dir])
        tcrop = grey_crop(gray, ahead, 0.45 * reach_t + 8.0, tail[None, :], polarity=crop.polarity)
        if tcrop is not None:
            more = trace_tail(tcrop, tail, out_dir, axis_length=length, half_width=half)
            if len(more) >= _TRACE_MIN_POINTS:
                tail = more[-1].copy()
                poly = np.vstack([poly, more])
                cum = _cumlen_k(poly)
                length = float(cum[-1])
    s_c = float(_project_kernel(bary[None, :], poly, cum)[2][0])
    if not 0.0 < s_c < length:
        raise FeatureError("contour: barycentre does not project inside the medial axis")
    centre, up, low = _samples(poly, cum, s_c, u_num, l_num)
    # m_dir, the heading: the unit vector from the centre (on the medial axis) to the head
    # (docs/motion-format.md). §IV A's PCA gives the centre; its major axis is the body's
    # mean direction, which a swimming wave or a C-bend turns away from the head by 10-30°.
    to_head = head - centre
    if np.hypot(*to_head) > 1e-6 * length:
        m_dir = to_head / np.hypot(*to_head)

    # §IV D: the two sides from head to tail; farthest from the axis = pectoral fin tip.
    nf, nb = (t - h) % k + 1, (h - t) % k + 1
    if nf < 3 or nb < 3:
        raise FeatureError("contour: a side between head and tail has fewer than 3 points")
    fwd = np.arange(h, h + nf) % k
    bwd = np.arange(h, h - nb, -1) % k
    # Image coords (y down): a contour going head → left side → tail has negative area.
    left, right = (fwd, bwd) if area < 0.0 else (bwd, fwd)
    axis_q, cum_q = _resample_k(poly, cum, _AXIS_QUERY_POINTS)
    out: dict[str, np.ndarray] = {}
    orient = 1.0 if area > 0.0 else -1.0
    notch = max(_ANGLE_TOL_PX, _JUNCTION_NOTCH * length)
    hull_depth = _hull_depth_k(c)
    _, dist, along = _project_kernel(c, axis_q, cum_q)
    if zone_frac is None:
        is_left = np.zeros(k, dtype=bool)
        is_left[left] = True
        zone = (0.0, _peduncle(dist, along, is_left, length))
        # A fat body's belly can lie farther from the axis than a small fin's tip: the
        # tip is searched among the points that stand out of the body, the outline
        # smoothed by Eqs. 2-6 (where a fin is cut off).
        fin_like = _outside(c, smooth) >= _FIN_OUTSIDE * length
    else:
        zone = (zone_frac[0] * length, zone_frac[1] * length)
        fin_like = np.ones(k, dtype=bool)
    for name, side in (("l", left), ("r", right)):
        j = _fin_k(dist, along, side, zone[0], zone[1], fin_like)
        qi = int(side[j])
        toward_tail = orient if side is fwd else -orient  # fish side of Q→R, Fig. 4
        out[f"{name}_fin"] = c[qi].copy()
        path_t, path_b = side[:j][::-1].copy(), side[j + 1 :]
        # Fig. 4 means the junctions at the fin's base: R is the paper's, but a junction
        # found beyond _JUNCTION_REACH×L along the axis from the tip is sought again
        # within it (on a body whose fin hardly stands out, the deepest point under QR
        # is the caudal peduncle).
        # (pictures, fin_zone="body": a dorsal fin's base may be longer; left as it was)
        reach_j = _JUNCTION_REACH * length if zone_frac is not None else np.inf
        a_q = along[qi]
        m_t = _first_beyond(along[path_t], a_q - reach_j, -1.0)
        m_b = _first_beyond(along[path_b], a_q + reach_j, 1.0)
        jt = _junction_k(c, qi, head[0], head[1], path_t, -toward_tail, notch, hull_depth, len(path_t))
        if along[jt] < a_q - reach_j:
            jt = _junction_k(c, qi, head[0], head[1], path_t, -toward_tail, notch, hull_depth, m_t)
        jb = _junction_k(c, qi, tail[0], tail[1], path_b, toward_tail, notch, hull_depth, len(path_b))
        if along[jb] > a_q + reach_j:
            jb = _junction_k(c, qi, tail[0], tail[1], path_b, toward_tail, notch, hull_depth, m_b)
        out[f"jun_t{name}"] = c[jt].copy()
        out[f"jun_b{name}"] = c[jb].copy()

    return FishPose(
        center=centre,
        m_dir=m_dir,
        head=head,
        tail=tail,
        up_axis=up,
        low_axis=low,
        contour=c,
        smooth_contour=smooth,
        medial_axis=poly,
        **out,
    )
