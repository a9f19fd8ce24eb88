"""Grey-level cues around a fish's silhouette: the faint tail beyond it, and which end
is the head (§IV B, where the paper is silent).

A larva's last third of tail is a thin line only some 20–40 grey levels off the
background: the segmentation's threshold drops it, and the silhouette's tail end lies a
third of a body length short of the tip. Larval tail trackers (Stytra, ZebraZoom) follow
the tail as a ridge of the grey image instead; :func:`trace_tail` does that from the
silhouette's tail end onward. :func:`end_contrast` measures how much each end of the
medial axis stands out from the background: a larva's head (eyes, brain, yolk) is far
darker (or brighter) than its tail whatever the body's curl, which a C-bend's shape
cannot say.

Plain arrays in and out, pixels (x right, y down) of the grey image the contour was found
in; the kernels are compiled (numba), the image work is done on a small crop.
"""

from __future__ import annotations

import math

import cv2
import numba
import numpy as np

__all__ = ["GreyCrop", "grey_crop", "trace_tail", "end_contrast"]

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

#: Gaussian blur of the crop (px): a larva's tail is 2–3 px wide, the sensor noise per pixel.
_BLUR_SIGMA = 1.0
#: Step of the trace along the tail (px).
_STEP = 1.0
#: Directions tried at each step, either side of the current one (radians, count).
_TURN_MAX = 0.6
_TURNS = 9
#: The first step may turn this many times as far (the silhouette may end in a bend).
_FIRST_TURN = 3
#: The ridge's two sides are sampled this far either side of it (px, at least) ...
_SIDE_MIN = 3.5
#: ... and the trace needs a response of this many noise standard deviations ...
_NOISE_K = 2.5
#: ... and at least this many grey levels.
_ABS_MIN = 4.0
#: The response at a step is the mean over this many samples 1 px apart ahead (less noise).
_AHEAD = 8
#: Consecutive steps below the threshold that end the trace (a gap of one step is bridged).
_MISSES = 3
#: The trace ends unless its first this many steps are all on the ridge.
_FIRST_HITS = 1
#: Once the trace has found that many points, it goes on above this fraction of the threshold.
_HYSTERESIS = 0.6
#: ... and above this fraction of the strongest response of its first _START_STEPS points.
_RELATIVE = 0.3
_START_STEPS = 4
#: Longest trace, as a fraction of the silhouette's medial-axis length.
_MAX_FRACTION = 0.8
#: The tip (:func:`_tip_kernel`): where the ridge falls below this fraction of the tail's
#: level (half the height of a blurred line's end lies at the end) ...
_TIP_HALF = 0.5
#: ... that level: the median response of the trace's points this many back from its end
#: (not the last few: the trace's look-ahead ends them where the tip already fades) ...
_TIP_LEVEL = (12, 4)
#: ... and the tip is sought from that window's start to this many px past the last point
#: (the look-ahead ends a sharp tail 1-2 px short; more is a tail the trace lost, or noise).
_TIP_AHEAD = 3


class GreyCrop:
    """A blurred float32 crop of the grey image around a contour, the background's grey
    level there and the fish's polarity.

    Attributes
    ----------
    img : (h, w) float32
        Blurred grey levels of the crop.
    x0, y0 : int
        The crop's origin in the image.
    background : float
        Median grey level of the crop's border (the background around the fish).
    polarity : float
        +1 for a fish darker than the background, -1 for a brighter one.
    noise : float
        Standard deviation of the blurred background's ridge response (grey levels).
    """

    __slots__ = ("img", "x0", "y0", "background", "polarity", "noise")

    def __init__(self, img: np.ndarray, x0: int, y0: int, background: float, polarity: float, noise: float):
        self.img, self.x0, self.y0 = img, x0, y0
        self.background, self.polarity, self.noise = background, polarity, noise

    def signal(self) -> np.ndarray:
        """(h, w) float32: how far each pixel is toward the fish's side of the background."""
        return (self.background - self.img) * self.polarity


def grey_crop(
    gray: np.ndarray,
    pts: np.ndarray,
    margin: float,
    inside: np.ndarray,
    *,
    polarity: float | None = None,
    trace: bool = True,
    background: np.ndarray | None = None,
) -> GreyCrop | None:
    """The crop of ``gray`` (H, W) uint8 around the points ``pts`` (K, 2) grown by ``margin`` px.

    ``inside`` (N, 2) are points well inside the fish (e.g. its medial axis' middle): their
    grey level against the border's median sets the polarity (unless ``polarity`` is
    given). None when the crop is empty or the fish does not differ from its background.
    ``trace=False``: for :func:`end_contrast` only (no blur, no noise estimate: cheaper).
    ``background`` (H, W) uint8, the scene without the fish at the same pixels: the crop
    is then the frame's difference from it (``gray - background``, so the background's
    level is 0), where a textured floor and the dish's fixed pattern are gone and a faint
    tail stands out of the sensor noise alone.
    """
    if gray.ndim != 2 or gray.size == 0:
        return None
    h, w = gray.shape
    lo = np.floor(pts.min(axis=0) - margin).astype(int)
    hi = np.ceil(pts.max(axis=0) + margin).astype(int) + 1
    x0, y0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
    x1, y1 = min(int(hi[0]), w), min(int(hi[1]), h)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    if background is not None:
        diff = gray[y0:y1, x0:x1].astype(np.float32) - background[y0:y1, x0:x1].astype(np.float32)
        img = cv2.GaussianBlur(diff, (0, 0), _BLUR_SIGMA) if trace else diff
    elif trace:
        img = cv2.GaussianBlur(gray[y0:y1, x0:x1].astype(np.float32), (0, 0), _BLUR_SIGMA)
    else:
        img = np.ascontiguousarray(gray[y0:y1, x0:x1])  # sampled as it is (uint8)
    bg = _border_median(img)
    inner = _finite_median(_sample_many(img, np.ascontiguousarray(inside - (x0, y0), dtype=np.float64)))
    if inner != inner:
        return None
    d = bg - inner
    if polarity is None:
        if abs(d) < _ABS_MIN:
            return None
        pol = 1.0 if d > 0 else -1.0
    else:
        pol = float(polarity)
    # The ridge response's spread on the background: the crop's border, sampled as the
    # trace samples (centre against the darker/brighter of its two sides).
    noise = _border_noise(img, pol, _SIDE_MIN) if trace else 0.0
    return GreyCrop(img, x0, y0, bg, pol, noise)


@numba.njit(**_JIT)
def _sample(img: np.ndarray, x: float, y: float) -> float:  # pragma: no cover - compiled
    """Bilinear sample of ``img`` at (x, y); NaN outside."""
    h, w = img.shape
    if not (x >= 0.0 and y >= 0.0 and x <= w - 1 and y <= h - 1):
        return np.nan
    ix = min(int(x), w - 2)
    iy = min(int(y), h - 2)
    fx, fy = x - ix, y - iy
    a = img[iy, ix] * (1.0 - fx) + img[iy, ix + 1] * fx
    b = img[iy + 1, ix] * (1.0 - fx) + img[iy + 1, ix + 1] * fx
    return a * (1.0 - fy) + b * fy


@numba.njit(**_JIT)
def _border_median(img: np.ndarray) -> float:  # pragma: no cover - compiled
    """Median grey level of the image's outermost rows and columns."""
    h, w = img.shape
    v = np.empty(2 * (h + w) - 4)
    n = 0
    for x in range(w):
        v[n] = img[0, x]
        v[n + 1] = img[h - 1, x]
        n += 2
    for y in range(1, h - 1):
        v[n] = img[y, 0]
        v[n + 1] = img[y, w - 1]
        n += 2
    return float(np.median(v[:n]))


@numba.njit(**_JIT)
def _finite_median(a: np.ndarray) -> float:  # pragma: no cover - compiled
    v = np.empty(a.shape[0])
    n = 0
    for i in range(a.shape[0]):
        if a[i] == a[i]:
            v[n] = a[i]
            n += 1
    if n == 0:
        return np.nan
    return float(np.median(v[:n]))


@numba.njit(**_JIT)
def _sample_many(img: np.ndarray, pts: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    out = np.empty(pts.shape[0])
    for i in range(pts.shape[0]):
        out[i] = _sample(img, pts[i, 0], pts[i, 1])
    return out


@numba.njit(**_JIT)
def _ridge(
    img: np.ndarray, x: float, y: float, nx: float, ny: float, side: float, pol: float
) -> float:  # pragma: no cover
    """Ridge response at (x, y) across the unit normal (nx, ny): how far the centre is
    toward the fish's side of the *nearer* of its two sides, ``side`` px away (both sides
    must differ, so an edge between a shadow and the floor is no ridge)."""
    c = _sample(img, x, y)
    a = _sample(img, x + side * nx, y + side * ny)
    b = _sample(img, x - side * nx, y - side * ny)
    if c != c or a != a or b != b:
        return np.nan
    if pol > 0.0:
        return min(a, b) - c
    return c - max(a, b)


@numba.njit(**_JIT)
def _ridge_ahead(img, x, y, ux, uy, side, pol):  # pragma: no cover - compiled
    """:func:`_ridge` averaged over ``_AHEAD`` samples 1 px apart along (ux, uy) from (x, y)."""
    acc = 0.0
    for k in range(_AHEAD):
        r = _ridge(img, x + k * ux, y + k * uy, -uy, ux, side, pol)
        if r != r:
            return np.nan
        acc += r
    return acc / _AHEAD


@numba.njit(**_JIT)
def _border_noise(img: np.ndarray, pol: float, side: float) -> float:  # pragma: no cover
    h, w = img.shape
    vals = np.empty(2 * (h + w))
    n = 0
    m = int(side) + 2
    for x in range(m, w - m - _AHEAD, 3):
        for y in (m, h - 1 - m):
            v = _ridge_ahead(img, float(x), float(y), 1.0, 0.0, side, pol)
            if v == v:
                vals[n] = v
                n += 1
    for y in range(m, h - m - _AHEAD, 3):
        for x in (m, w - 1 - m):
            v = _ridge_ahead(img, float(x), float(y), 0.0, 1.0, side, pol)
            if v == v:
                vals[n] = v
                n += 1
    if n < 4:
        return 0.0
    # robust (median absolute deviation): the crop's border may cross the fish or debris
    v = vals[:n]
    med = np.median(v)
    return float(1.4826 * np.median(np.abs(v - med)))


@numba.njit(**_JIT)
def _trace_kernel(
    img: np.ndarray,
    x: float,
    y: float,
    dx: float,
    dy: float,
    side: float,
    pol: float,
    thr: float,
    max_len: float,
    blocked: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    n_max = int(max_len / _STEP) + 1
    bh, bw = blocked.shape
    out = np.empty((n_max, 2))
    n = 0
    miss = 0
    px, py = x, y
    for it in range(n_max + _MISSES):
        best = -np.inf
        bx = by = 0.0
        # the first step may turn further: the silhouette's end may stop in a bend
        turn = _FIRST_TURN * _TURN_MAX if it == 0 else _TURN_MAX
        nt = _FIRST_TURN * (_TURNS - 1) + 1 if it == 0 else _TURNS
        for k in range(nt):
            a = -turn + 2.0 * turn * k / (nt - 1)
            ca, sa = math.cos(a), math.sin(a)
            ux, uy = dx * ca - dy * sa, dx * sa + dy * ca
            qx, qy = px + _STEP * ux, py + _STEP * uy
            # not back into the silhouette (its thin tail end is a ridge too)
            ahx, ahy = int(round(qx + 2.0 * ux)), int(round(qy + 2.0 * uy))
            if 0 <= ahx < bw and 0 <= ahy < bh and blocked[ahy, ahx]:
                continue
            r = _ridge_ahead(img, qx, qy, ux, uy, side, pol)
            if r == r:
                r -= 0.15 * thr * abs(a) / turn  # prefer going straight on
                if r > best:
                    best, bx, by = r, ux, uy
        if best == -np.inf:
            break
        px, py = px + _STEP * bx, py + _STEP * by
        # hysteresis: once on the tail, a weaker response carries on (its tip fades)
        if best >= (_HYSTERESIS * thr if n >= _MISSES else thr):
            miss = 0
            out[n, 0], out[n, 1] = px, py
            n += 1
            if n >= n_max:
                break
        else:
            miss += 1
            # a faint tail goes on from the silhouette's end: a ridge only found a few px
            # away is something else there (a splash's rim)
            if miss >= _MISSES or n < _FIRST_HITS:
                break
        # the direction follows the ridge, smoothly (a tail bends, noise does not); the
        # first step's is taken as it is (it corrects the silhouette end's direction)
        if it == 0:
            dx, dy = bx, by
            continue
        ex, ey = 0.6 * dx + 0.4 * bx, 0.6 * dy + 0.4 * by
        en = math.hypot(ex, ey)
        dx, dy = ex / en, ey / en
    return out[:n]


@numba.njit(**_JIT)
def _tip_kernel(
    img: np.ndarray, pts: np.ndarray, side: float, pol: float, thr: float
) -> tuple[int, float, float, float]:  # pragma: no cover - compiled
    """The tail's tip on a traced ridge ``pts`` (N, 2), crop pixels: ``(k, x, y, ok)``, the
    tip after the first ``k`` points of ``pts`` (``ok`` 0: leave the trace as it is).

    The trace stops when the mean response over the ``_AHEAD`` px *ahead* of a step falls
    below its threshold: near the tip most of that window lies beyond it, so on a tail
    with a sharp end the trace ends 1-2 px short of the tip (3 % of a larva's length).
    The tip is where the ridge's own response (the mean of 3 samples 1 px
    apart, centred: no bias along the tail) falls below ``_TIP_HALF`` of the tail's
    level just before the end for the last time, searched along the trace's last
    ``_TIP_LEVEL[1]`` points and on straight ahead of it; interpolated between samples.
    """
    n = pts.shape[0]
    i0 = max(0, n - _TIP_LEVEL[0])
    m = n - i0 + _TIP_AHEAD
    path = np.empty((m, 2))
    for i in range(n - i0):
        path[i, 0], path[i, 1] = pts[i0 + i, 0], pts[i0 + i, 1]
    ux, uy = pts[n - 1, 0] - pts[max(n - 4, 0), 0], pts[n - 1, 1] - pts[max(n - 4, 0), 1]
    un = math.hypot(ux, uy)
    if not un > 0.0:
        return n, 0.0, 0.0, 0.0
    ux, uy = ux / un, uy / un
    for k in range(_TIP_AHEAD):
        path[n - i0 + k, 0] = pts[n - 1, 0] + (k + 1) * _STEP * ux
        path[n - i0 + k, 1] = pts[n - 1, 1] + (k + 1) * _STEP * uy
    r = np.full(m, np.nan)
    for i in range(m):
        a, b = max(i - 1, 0), min(i + 1, m - 1)
        tx, ty = path[b, 0] - path[a, 0], path[b, 1] - path[a, 1]
        tn = math.hypot(tx, ty)
        if not tn > 0.0:
            continue
        tx, ty = tx / tn, ty / tn
        acc = 0.0
        for d in (-1.0, 0.0, 1.0):
            v = _ridge(img, path[i, 0] + d * tx, path[i, 1] + d * ty, -ty, tx, side, pol)
            if v != v:
                acc = np.nan
                break
            acc += v
        r[i] = acc / 3.0
    n_lvl = max(n - _TIP_LEVEL[1] - i0, min(3, n - i0))
    lvl = np.empty(n_lvl)
    c = 0
    for i in range(n_lvl):
        if r[i] == r[i]:
            lvl[c] = r[i]
            c += 1
    if c == 0:
        return n, 0.0, 0.0, 0.0
    level = np.median(lvl[:c])
    half = _TIP_HALF * level
    if not half >= thr:
        return n, 0.0, 0.0, 0.0  # its half height within the noise: no tip to tell
    # the last fall below half from the level's window on (a dip along the tail, a spot
    # or the floor seen through it, is no tip)
    j = m - 1
    while j >= n_lvl and not r[j] >= half:
        j -= 1
    if j < n_lvl or j == m - 1 or r[j + 1] != r[j + 1]:
        return n, 0.0, 0.0, 0.0  # faded before the window, on past it, or the crop's edge
    i = j + 1
    f = (r[j] - half) / (r[j] - r[i])
    x = path[j, 0] + f * (path[i, 0] - path[j, 0])
    y = path[j, 1] + f * (path[i, 1] - path[j, 1])
    return i0 + min(i, n - i0), x, y, 1.0


def _to_tip(img: np.ndarray, pts: np.ndarray, side: float, pol: float, thr: float) -> np.ndarray:
    """``pts`` (crop pixels) run on straight to the tip (:func:`_tip_kernel`) when it lies
    beyond their last point; else as they are."""
    if len(pts) < 3:
        return pts
    k, x, y, ok = _tip_kernel(img, np.ascontiguousarray(pts), side, pol, thr)
    if not ok or k < len(pts):
        # run on only: a real larva's tail fades toward its tip, so its half height lies
        # before the visible end (cut back there, stytra-arena's tails were 1 px shorter)
        return pts
    tip = np.array([[x, y]])
    head = pts
    gap = float(np.hypot(*(tip[0] - pts[-1])))
    steps = int(gap / _STEP)
    if steps:  # straight on, _STEP apart
        u = (tip[0] - pts[-1]) / gap
        head = np.vstack([pts, pts[-1] + np.arange(1, steps + 1)[:, None] * _STEP * u])
    if len(head) and float(np.hypot(*(tip[0] - head[-1]))) < 0.25 * _STEP:
        head = head[:-1]
    return np.vstack([head, tip])


def trace_tail(
    crop: GreyCrop,
    tail: np.ndarray,
    direction: np.ndarray,
    *,
    axis_length: float,
    half_width: float,
    floor: float = 0.0,
    max_fraction: float = _MAX_FRACTION,
    outline: np.ndarray | None = None,
) -> np.ndarray:
    """Follow the tail as a ridge of the grey image beyond the silhouette's tail end.

    Parameters
    ----------
    crop : GreyCrop
        :func:`grey_crop` of the frame around the fish.
    tail : (2,) float
        The silhouette's tail end (image pixels).
    direction : (2,) float
        Unit vector along the body at the tail, pointing out of it.
    axis_length : float
        The silhouette's medial-axis length (px): the trace is at most ``_MAX_FRACTION`` of it.
    half_width : float
        Half the body's width near the tail end (px): the ridge's sides are sampled at
        about this distance (at least ``_SIDE_MIN``).
    floor : float
        Smallest response (grey levels) counted as tail, besides the noise threshold.
    max_fraction : float
        The longest trace, as a fraction of ``axis_length``.
    outline : (K, 2) float, optional
        The silhouette's contour (image pixels): the trace does not step into it (the
        silhouette's own thin tail end is a ridge that leads back along the body).

    Returns
    -------
    (N, 2) float
        Points along the tail beyond ``tail``, ``_STEP`` apart, in order, run on to the
        tip where the ridge falls to half its height just past the trace's end
        (:func:`_tip_kernel`); N = 0 when the grey image shows no tail there.
    """
    side = max(_SIDE_MIN, 1.5 * float(half_width))
    thr = max(_ABS_MIN, _NOISE_K * crop.noise, float(floor))
    d = np.asarray(direction, dtype=np.float64)
    dn = math.hypot(d[0], d[1])
    if not dn > 0.0:
        return np.empty((0, 2))
    blocked = np.zeros((1, 1), np.uint8)
    if outline is not None and len(outline) >= 3:
        blocked = np.zeros(crop.img.shape, np.uint8)
        cv2.fillPoly(blocked, [np.round(outline - (crop.x0, crop.y0)).astype(np.int32)], 1)
    pts = _trace_kernel(
        crop.img,
        float(tail[0] - crop.x0),
        float(tail[1] - crop.y0),
        float(d[0] / dn),
        float(d[1] / dn),
        side,
        crop.polarity,
        thr,
        float(max_fraction) * float(axis_length),
        blocked,
    )
    pts = _to_tip(crop.img, pts, side, crop.polarity, thr)
    return pts + np.array([crop.x0, crop.y0], np.float64)


def end_contrast(crop: GreyCrop, pts: np.ndarray) -> float:
    """Mean of how far the grey image at ``pts`` (N, 2) stands out toward the fish's side of
    the background (grey levels, negative parts as 0)."""
    vals = _sample_many(crop.img, np.ascontiguousarray(pts - (crop.x0, crop.y0), dtype=np.float64))
    vals = (crop.background - vals[np.isfinite(vals)]) * crop.polarity
    if vals.size == 0:
        return 0.0
    return float(np.mean(np.maximum(vals, 0.0)))
