"""The numpy reference of the feature extraction's numba kernels (tests only).

``capture/features.py`` as it was before its per-point loops became the numba kernels of
``capture/_kernels_axis.py`` and ``_kernels_ends.py``, each kernel following its numpy expression here
operation for operation; tests/capture/test_features.py compares the two on recorded and
analytic contours (to 1e-9 px). Steps added to the extraction since (the body-end test,
the junction reach, the grey-image cues) have their own references in the tests.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import cv2
import numba
import numpy as np
from scipy.spatial import ConvexHull, QhullError  # type: ignore[import-untyped]

from fishmocap.errors import FeatureError
from fishmocap.motion import FishPose

from ._numpy_efd import efd_smooth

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
# §IV D
_FIN_ZONE = (0.0, 0.6)  # video default: pectoral fin tips lie in the front 60 % of the axis
_PEDUNCLE_SEARCH = (0.5, 0.97)  # fin_zone="body": the caudal peduncle is searched here (×L)
_PEDUNCLE_BINS = 48  # ... as the narrowest of this many slices of the axis
_FIN_OUTSIDE = 0.01  # fin_zone="body": a fin point lies this×L outside the smooth contour
_END_TRIM = 0.1  # Eq. 1 midpoints within this×L of an end must approach it (no hook)
_AXIS_QUERY_POINTS = 64  # the axis is resampled to this many points for distance queries
_ANGLE_TOL_PX = 0.75  # Fig. 4: angles within this many pixels (at the distance) are ties
_JUNCTION_NOTCH = 0.006  # Fig. 4: a notch between fin and body is at least this×L deep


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


def _polygon_pca(c: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """§IV A with exact area moments of the polygon (Green's theorem).

    The paper takes PCA of the pixels inside the contour; the polygon's area moments are
    the same quantities without the pixel discretisation (they differ from pixel sums by
    O(1 px) on the mean and by the 1/12 px² variance of a unit pixel).

    Returns the signed area (image coords, negative for head→left→tail→right), the
    barycentre (2,) and the unit major eigenvector (2,).
    """
    ref = c.mean(axis=0)
    x, y = (c - ref).T
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a2 = cr.sum()  # twice the signed area
    if not abs(a2) > 0.0:
        return 0.0, ref, np.array([1.0, 0.0])
    cx = ((x + xn) * cr).sum() / (3.0 * a2)
    cy = ((y + yn) * cr).sum() / (3.0 * a2)
    sxx = ((x * x + x * xn + xn * xn) * cr).sum() / (6.0 * a2) - cx * cx
    syy = ((y * y + y * yn + yn * yn) * cr).sum() / (6.0 * a2) - cy * cy
    sxy = ((x * yn + 2.0 * x * y + 2.0 * xn * yn + xn * y) * cr).sum() / (12.0 * a2) - cx * cy
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # major eigenvector of the covariance
    return 0.5 * float(a2), ref + np.array([cx, cy]), np.array([np.cos(theta), np.sin(theta)])


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 0.0 else np.array([1.0, 0.0])


def _chain(i: int, j: int, k: int) -> np.ndarray:
    """Contour indices from ``i`` forward to ``j`` inclusive (cyclic)."""
    return np.arange(i, i + (j - i) % k + 1) % k


def _cumlen(p: np.ndarray) -> np.ndarray:
    seg = np.hypot(*np.diff(p, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _circ_dist(s: np.ndarray, s0: float, total: float) -> np.ndarray:
    d = np.abs(s - s0)
    return np.minimum(d, total - d)


def _at_length(poly: np.ndarray, cum: np.ndarray, where: np.ndarray | float) -> np.ndarray:
    w = np.asarray(where, dtype=np.float64)
    return np.stack([np.interp(w, cum, poly[:, 0]), np.interp(w, cum, poly[:, 1])], axis=-1)


@numba.njit(cache=True, nogil=True)
def _project_kernel(
    pts: np.ndarray, poly: np.ndarray, cum: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    n, m = pts.shape[0], poly.shape[0] - 1
    closest = np.empty((n, 2))
    dist = np.empty(n)
    along = np.empty(n)
    for i in range(n):
        px, py = pts[i, 0], pts[i, 1]
        best, bx, by, ba = np.inf, poly[0, 0], poly[0, 1], 0.0
        for j in range(m):
            ax, ay = poly[j, 0], poly[j, 1]
            dx, dy = poly[j + 1, 0] - ax, poly[j + 1, 1] - ay
            ll = dx * dx + dy * dy
            t = ((px - ax) * dx + (py - ay) * dy) / ll if ll > 0.0 else 0.0
            t = min(max(t, 0.0), 1.0)
            cx, cy = ax + t * dx, ay + t * dy
            d2 = (px - cx) ** 2 + (py - cy) ** 2
            if d2 < best:
                best, bx, by, ba = d2, cx, cy, cum[j] + t * (cum[j + 1] - cum[j])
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


def _resample(poly: np.ndarray, cum: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    if len(poly) <= n:
        return poly, cum
    w = np.linspace(0.0, cum[-1], n)
    return _at_length(poly, cum, w), w


def _approach(m: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Eq. 1's midpoints ``m`` (M, 2), ordered toward ``end``, without a hook at it.

    Near an end the two sides meet where the smooth contour is split, which for a forked
    caudal fin (split at the notch, the tail at the tips' midpoint) or a blunt end can lie
    off to one side of the end point: the axis would curl there and back. Within
    ``_END_TRIM``×(axis length) of the end (the last such stretch) each kept midpoint is
    nearer the end than every one before it.
    """
    if len(m) < 2:
        return m
    d = np.hypot(*(m - end).T)
    reach = _END_TRIM * float(np.hypot(*np.diff(m, axis=0).T).sum() + d[-1])
    far = np.flatnonzero(d > reach)
    start = int(far[-1]) + 1 if len(far) else 0
    if start >= len(m):
        return m
    tail_d = d[start:]
    prior = np.minimum.accumulate(np.concatenate([[np.inf], tail_d[:-1]]))
    keep = np.concatenate([np.ones(start, dtype=bool), tail_d < prior])
    return m[keep]


class _Axis:
    """Eq. 1 between contour indices ``h`` (head end) and ``t`` (tail end)."""

    def __init__(
        self,
        smooth: np.ndarray,
        h: int,
        t: int,
        head_pt: np.ndarray,
        tail_pt: np.ndarray,
        *,
        rematch: bool = False,
    ) -> None:
        k = len(smooth)
        fwd = smooth[_chain(h, t, k)]
        bwd = smooth[_chain(t, h, k)[::-1]]
        p, q = (fwd, bwd) if len(fwd) <= len(bwd) else (bwd, fwd)  # Eq. 1: l1 <= l2
        lp, lq = _cumlen(p), _cumlen(q)
        if not (lp[-1] > 0.0 and lq[-1] > 0.0):
            raise FeatureError("contour: head and tail coincide")
        # Eq. 1 pairs p_i with q_⌊l2/l1·i⌋, i.e. at the same fraction of the point count;
        # for the evenly spaced pixel contours of the paper that is the same fraction of
        # arc length, which is what we match here (also right for unevenly spaced input).
        f = lp / lp[-1]
        qi = _at_length(q, lq / lq[-1], f)
        m = 0.5 * (p + qi)  # Eq. 1
        if rematch:
            # Equal arc fractions pair the sides of a bent fish wrongly where its width
            # changes (the inner side is the shorter one only where the body is wide), so
            # the axis drifts toward one side. Pair instead the points that project to the
            # same place on this first axis: one fixed-point step toward the true midline.
            first = np.vstack([head_pt, m, tail_pt])
            aq_poly, aq_cum = _resample(first, _cumlen(first), _AXIS_QUERY_POINTS)
            ap = np.maximum.accumulate(_project(p, aq_poly, aq_cum)[2])
            aq = np.maximum.accumulate(_project(q, aq_poly, aq_cum)[2])
            qi = np.stack([np.interp(ap, aq, q[:, 0]), np.interp(ap, aq, q[:, 1])], axis=-1)
            m = 0.5 * (p + qi)
        self.width = np.hypot(*(p - qi).T)  # (l1,) body width at fraction f from the head
        self.frac = f
        # The smoothed contour's ends are retracted by the low-pass filter; the axis runs
        # on to the actual head and tail points.
        m = _approach(_approach(m, tail_pt)[::-1], head_pt)[::-1]
        self.poly = np.vstack([head_pt, m, tail_pt])
        self.cum = _cumlen(self.poly)
        self.length = float(self.cum[-1])
        if not self.length > 0.0:
            raise FeatureError("contour: head and tail coincide")

    def point_from_head(self, dist: float | np.ndarray) -> np.ndarray:
        return _at_length(self.poly, self.cum, dist)

    def point_from_tail(self, dist: float | np.ndarray) -> np.ndarray:
        return _at_length(self.poly, self.cum, self.length - dist)

    def shape_score(self) -> float:
        """> 0 when the head end is the wider (blunt) one: a fish tapers to its tail."""
        (a0, a1), (b0, b1) = _WIDTH_ZONES
        za = self.width[(self.frac >= a0) & (self.frac <= a1)]
        zb = self.width[(self.frac >= b0) & (self.frac <= b1)]
        if len(za) == 0 or len(zb) == 0:
            return 0.0
        wa, wb = float(za.mean()), float(zb.mean())
        top = max(wa, wb)
        return (wa - wb) / top if top > 0.0 else 0.0


def _local_centre(cc: np.ndarray, ext: np.ndarray, e: int, reach: float) -> np.ndarray:
    """Eq. 1 locally on the original contour: midpoint of the two points ``reach`` of arc
    length either side of point ``e`` (on the body's sides, a point of the local midline).

    ``cc`` is the closed contour (K + 1, 2) and ``ext`` its arc length (K + 1,).
    """
    total = ext[-1]
    w = np.array([ext[e] - reach, ext[e] + reach]) % total
    return 0.5 * (_at_length(cc, ext, w).sum(axis=0))


def _refine_end(c: np.ndarray, s: np.ndarray, total: float, e: int, centre: np.ndarray, reach: float) -> int:
    """Re-pick an end as the point farthest from a local centre near it.

    For a bent fish the global barycentre sits off the axis and its farthest point slides
    round a blunt end (or stops short of a curled tail tip); a centre on the local midline
    (:func:`_local_centre`) picks the tip along the local axis. The search stays within
    ±reach/2 of contour arc length, where the sides are still nearer to the centre than
    the tip; repeated, it walks to the tip.
    """
    near = np.flatnonzero(_circ_dist(s, s[e], total) <= _END_WINDOW * reach)
    d = c[near] - centre
    return int(near[np.argmax(np.einsum("ij,ij->i", d, d))])


class _Fork(NamedTuple):
    tips: tuple[int, int]  # contour indices of the two caudal tips
    notch: int  # contour index of the notch between them
    axial: bool  # both tips stand out comparably along the body's end direction


def _find_fork(
    c: np.ndarray,
    s: np.ndarray,
    total: float,
    e: int,
    axis_len: float,
    base: np.ndarray,
) -> _Fork | None:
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
    """
    w = _FORK_WINDOW * total
    fwd_arc = (s - s[e]) % total  # arc from e forward to each point
    near = np.flatnonzero((fwd_arc <= w) | (total - fwd_arc <= w))
    if len(near) < 4:
        return None
    piece = near[np.argsort((fwd_arc[near] + w) % total)]  # contour order, e - w → e + w
    try:
        hv = ConvexHull(c[piece]).vertices  # positions within ``piece``
    except QhullError:  # a degenerate (collinear) piece has no notch to bridge
        return None
    hv = np.sort(hv)
    # Hull edges over e or starting within a tip's arc of it: a blunted tip (the mask's
    # pixel staircase) has several hull vertices, and the notch edge starts at the last.
    rel = (fwd_arc[piece] + w) % total - w  # signed arc from e, increasing
    tip = _FORK_LOBE * total
    spans = [
        (int(lo), int(hi))
        for lo, hi in zip(hv[:-1], hv[1:], strict=True)
        if rel[lo] <= tip and rel[hi] >= -tip
    ]
    need = _FORK_NOTCH * axis_len
    best: _Fork | None = None
    best_depth = -1.0
    for lo, hi in spans:
        seg = piece[lo : hi + 1]
        if len(seg) < 3:
            continue
        ta, tb = c[seg[0]], c[seg[-1]]
        chord = tb - ta
        n_chord = float(np.hypot(*chord))
        if not n_chord > 0.0:
            continue
        rel = c[seg] - ta
        depth = np.abs(chord[0] * rel[:, 1] - chord[1] * rel[:, 0]) / n_chord
        i_n = int(np.argmax(depth))
        notch = int(seg[i_n])
        mid = 0.5 * (ta + tb)
        if depth[i_n] < need or (c[notch] - mid) @ (base - mid) <= 0.0:
            continue
        # Each tip ends a lobe: past it (away from the notch) the outline turns back. The
        # tip is the farthest point from the notch within a tip's arc past the hull vertex
        # (a lobe cut blunt by the mask has its outer corner there), and over the next such
        # arc nothing is farther. A bend's inner side, bridged by the hull from a curled
        # tail tip to the body, runs on away from its "notch" instead.
        d_n = np.hypot(*(c - c[notch]).T)
        ext = _FORK_LOBE * total
        tips = []
        for v, sgn in ((int(seg[0]), -1.0), (int(seg[-1]), 1.0)):
            past = sgn * (s - s[v]) % total  # arc from v away from the notch
            near_v = np.flatnonzero(past <= ext)
            t_v = int(near_v[np.argmax(d_n[near_v])])
            past_t = sgn * (s - s[t_v]) % total
            beyond = np.flatnonzero(past_t <= ext)
            if d_n[beyond].max() > _FORK_LOBE_TOL * d_n[t_v]:
                break
            tips.append(t_v)
        if len(tips) < 2:
            continue
        ta, tb = c[tips[0]], c[tips[1]]
        mid = 0.5 * (ta + tb)
        outward = _unit(mid - base)
        ahead = sorted(float((t - c[notch]) @ outward) for t in (ta, tb))
        axial = ahead[0] >= need and ahead[0] >= _FORK_TIP_RATIO * ahead[1]
        if depth[i_n] > best_depth:
            best, best_depth = _Fork((tips[0], tips[1]), notch, axial), depth[i_n]
    return best


def _hull_depth(c: np.ndarray) -> np.ndarray:
    """(K,) distance of each contour point inside its convex hull's edge (0 on vertices)."""
    try:
        hv = np.sort(ConvexHull(c).vertices)
    except QhullError:
        return np.zeros(len(c))
    k = len(c)
    nxt = np.roll(hv, -1)
    span = (nxt - hv) % k  # points from each vertex to the next, cyclic
    start = np.repeat(hv, span)
    idx = (start + np.concatenate([np.arange(n) for n in span])) % k
    a, b = c[start], c[np.repeat(nxt, span)]
    ab = b - a
    n = np.maximum(np.hypot(ab[:, 0], ab[:, 1]), 1e-12)
    rel = c[idx] - a
    out = np.zeros(k)
    out[idx] = np.abs(ab[:, 0] * rel[:, 1] - ab[:, 1] * rel[:, 0]) / n
    out[hv] = 0.0
    return out


def _junction(
    c: np.ndarray,
    q: int,
    p: np.ndarray,
    path: np.ndarray,
    inside: float,
    need: float,
    hull_depth: np.ndarray,
) -> np.ndarray:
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
    """
    if len(path) == 0:
        return c[q].copy()
    qq = c[q]
    qp = p - qq
    qr = c[path] - qq
    ang = np.arctan2(np.abs(qp[0] * qr[:, 1] - qp[1] * qr[:, 0]), qr @ qp)
    dist = np.hypot(qr[:, 0], qr[:, 1])
    amax = float(ang.max())
    tie = ang >= amax - _ANGLE_TOL_PX / np.maximum(dist, _ANGLE_TOL_PX)
    r = int(np.flatnonzero(tie)[-1])
    if r > 0:
        between = qr[:r]
        rr = qr[r]
        off = inside * (rr[0] * between[:, 1] - rr[1] * between[:, 0]) / max(dist[r], 1e-12)
        j = int(np.argmax(off))
        if off[j] >= need:
            return c[path[j]].copy()  # the paper's S
    if hull_depth[path[r]] >= need:
        return c[path[r]].copy()  # R in a notch of the outline: the fin base itself
    # R on the outline's convex hull: next to Q on a bowed edge. The hull's pockets along
    # the path, from Q on (Q itself must be on the hull).
    if hull_depth[q] < need:
        full = np.concatenate([[q], path])
        hv = np.flatnonzero(hull_depth[full] == 0.0)
        for a, b in zip(hv[:-1].tolist(), hv[1:].tolist(), strict=False):
            if b - a < 2:
                continue
            chord = c[full[b]] - c[full[a]]
            rel = c[full[a + 1 : b]] - c[full[a]]
            n = max(float(np.hypot(*chord)), 1e-12)
            off = inside * (chord[0] * rel[:, 1] - chord[1] * rel[:, 0]) / n
            j = int(np.argmax(off))
            if off[j] >= need:
                return c[full[a + 1 + j]].copy()
    return c[path[r]].copy()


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


def _fin(
    dist: np.ndarray,
    along: np.ndarray,
    zone: tuple[float, float],
    candidate: np.ndarray | None = None,
) -> int:
    """§IV D: position of the point farthest from the medial axis among one side's points
    (their distances ``dist`` and axis arc lengths ``along``), searched where ``along`` is
    within ``zone`` (px along the axis from the head) and, if given, ``candidate`` holds;
    without the candidates if none is left, the whole side if none is in the zone.
    """
    inside = (along >= zone[0]) & (along <= zone[1])
    if not np.any(inside):
        inside[:] = True
    if candidate is not None and np.any(inside & candidate):
        inside &= candidate
    return int(np.argmax(np.where(inside, dist, -1.0)))


# ----------------------------------------------------------------------------- public
def extract_features(
    contour: np.ndarray,
    *,
    u_num: int = 3,
    l_num: int = 15,
    harmonics: int = 5,
    prev_m_dir: np.ndarray | None = None,
    fin_zone: tuple[float, float] | str = _FIN_ZONE,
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
    c = _validate(contour)
    k = len(c)
    s = _cumlen(np.vstack([c, c[:1]]))
    total = float(s[-1])
    s = s[:-1]
    area, bary, v = _polygon_pca(c)  # §IV A
    if not abs(area) > 1e-6 * total * total:
        raise FeatureError(f"contour: encloses (almost) zero area ({abs(area):.3g} px²)")
    prev: np.ndarray | None = None
    if prev_m_dir is not None:
        prev = np.asarray(prev_m_dir, dtype=np.float64).reshape(-1)
        if prev.shape != (2,) or not np.all(np.isfinite(prev)) or not np.hypot(*prev) > 0.0:
            raise ValueError(f"prev_m_dir: expected a finite non-zero (2,) vector, got {prev_m_dir!r}")

    smooth = efd_smooth(c, harmonics=harmonics)  # §IV C, Eqs. 2–6
    # Which part of the outline lies opposite which (the far points' halves, the fork's
    # window): along the smooth contour (issue 12).
    s_sm = _cumlen(np.vstack([smooth, smooth[:1]]))
    total_sm = float(s_sm[-1])
    s_sm = s_sm[:-1]

    # §IV B: tail candidate = farthest from the barycentre, head = farthest in the other
    # half (the half of equal arc length not centred on the tail).
    d0 = np.hypot(*(c - bary).T)
    ia = int(np.argmax(d0))
    other = _circ_dist(s_sm, s_sm[ia], total_sm) > 0.25 * total_sm
    ib = int(np.argmax(np.where(other, d0, -1.0)))
    if ia == ib:
        raise FeatureError("contour: head and tail cannot be told apart")

    # Walk each end to the tip seen from a local centre on its own midline (the far points
    # from the barycentre can be well off a bent fish's tips), then look for caudal forks.
    reach = _LOCAL_CENTRE * total
    cc, ext = np.vstack([c, c[:1]]), np.append(s, total)
    ends = []
    for e in (ia, ib):
        seen = {e}
        for _ in range(_REFINE_PASSES):
            lc = _local_centre(cc, ext, e, reach)
            e_new = _refine_end(c, s, total, e, lc, reach)
            if e_new in seen:  # settled, or hopping between two points: take the one
                if e_new != e:  # farther out from both their centres (order-free)
                    mid = 0.5 * (lc + _local_centre(cc, ext, e_new, reach))
                    e = max((e, e_new), key=lambda j: float(np.hypot(*(c[j] - mid))))
                break
            seen.add(e_new)
            e = e_new
        ends.append(e)
    ia, ib = ends
    if ia == ib:
        raise FeatureError("contour: head and tail cannot be told apart")
    ax = _Axis(smooth, ia, ib, c[ia], c[ib])
    back = _HEADING_BACK * ax.length
    base_a, base_b = ax.point_from_head(back), ax.point_from_tail(back)
    out_a, out_b = _unit(c[ia] - base_a), _unit(c[ib] - base_b)
    fork_a = _find_fork(c, s_sm, total_sm, ia, ax.length, base_a)
    fork_b = _find_fork(c, s_sm, total_sm, ib, ax.length, base_b)

    # Head or tail? A fish is blunt at the head and tapers (often forks) to the tail;
    # prev_m_dir, when given and clearly aligned, decides (the paper's calibration).
    score = ax.shape_score()
    axial_a = fork_a is not None and fork_a.axial
    axial_b = fork_b is not None and fork_b.axial
    if axial_a and not axial_b:
        score -= _FORK_WEIGHT
    elif axial_b and not axial_a:
        score += _FORK_WEIGHT
    heading = _unit(out_a - out_b)  # toward end a, if a is the head
    a_is_head: bool
    if prev is not None and abs(float(heading @ prev)) / np.hypot(*prev) >= _PREV_CONF:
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
    head = c[h].copy()
    if fork is not None:  # §IV B: tail = midpoint of the two caudal tips
        tail = 0.5 * (c[fork.tips[0]] + c[fork.tips[1]])
        t = fork.notch  # the contour splits at the notch between the tips
    else:
        tail = c[t].copy()

    # §IV A: m_dir is the major eigenvector, signed toward the head (by prev_m_dir when the
    # heading cannot say, e.g. a U-bend whose major axis is across the head-tail chord).
    vh = float(v @ heading)
    if abs(vh) < 0.2 and prev is not None:
        m_dir = v if v @ prev >= 0.0 else -v
    else:
        m_dir = v if vh >= 0.0 else -v

    # §IV C: Eq. 1 on the smooth contour split at head and tail.
    ax = _Axis(smooth, h, t, head, tail)
    _, _, along = _project(bary[None, :], ax.poly, ax.cum)
    s_c = float(along[0])
    if not 0.0 < s_c < ax.length:
        raise FeatureError("contour: barycentre does not project inside the medial axis")
    centre = ax.point_from_head(s_c)
    up = ax.point_from_head(s_c * (1.0 - np.arange(1, u_num + 1) / (u_num + 1)))
    low = ax.point_from_head(s_c + (ax.length - s_c) * np.arange(1, l_num + 1) / (l_num + 1))

    # §IV D: the two sides from head to tail; farthest from the axis = pectoral fin tip.
    fwd = _chain(h, t, k)
    bwd = _chain(t, h, k)[::-1]
    if len(fwd) < 3 or len(bwd) < 3:
        raise FeatureError("contour: a side between head and tail has fewer than 3 points")
    # Image coords (y down): a contour going head → left side → tail has negative area.
    left, right = (fwd, bwd) if area < 0.0 else (bwd, fwd)
    axis_q, cum_q = _resample(ax.poly, ax.cum, _AXIS_QUERY_POINTS)
    out: dict[str, np.ndarray] = {}
    orient = 1.0 if area > 0.0 else -1.0
    notch = max(_ANGLE_TOL_PX, _JUNCTION_NOTCH * ax.length)
    hull_depth = _hull_depth(c)
    _, dist, along = _project(c, axis_q, cum_q)
    fin_like: np.ndarray | None = None
    if zone_frac is None:
        is_left = np.zeros(k, dtype=bool)
        is_left[left] = True
        zone = (0.0, _peduncle(dist, along, is_left, ax.length))
        # A fat body's belly can lie farther from the axis than a small fin's tip: the
        # tip is searched among the points that stand out of the body, the outline
        # smoothed by Eqs. 2-6 (where a fin is cut off).
        fin_like = _outside(c, smooth) >= _FIN_OUTSIDE * ax.length
    else:
        zone = (zone_frac[0] * ax.length, zone_frac[1] * ax.length)
    for name, side in (("l", left), ("r", right)):
        j = _fin(dist[side], along[side], zone, None if fin_like is None else fin_like[side])
        tip = c[side[j]]
        toward_tail = orient if side is fwd else -orient  # fish side of Q→R, Fig. 4
        out[f"{name}_fin"] = tip.copy()
        qi, path_t, path_b = int(side[j]), side[:j][::-1], side[j + 1 :]
        out[f"jun_t{name}"] = _junction(c, qi, head, path_t, -toward_tail, notch, hull_depth)
        out[f"jun_b{name}"] = _junction(c, qi, tail, path_b, toward_tail, notch, hull_depth)

    return FishPose(
        center=centre,
        m_dir=m_dir,
        head=head,
        tail=tail,
        up_axis=up,
        low_axis=low,
        contour=c,
        smooth_contour=smooth,
        medial_axis=ax.poly,
        **out,
    )
