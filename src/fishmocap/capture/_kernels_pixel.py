"""Numba kernels of the segmentation's per-pixel tests (used by :mod:`._kernels_segment`
and :mod:`.segment`): the colour classes of a pixel against the background model
(Horprasert et al. 1999: object, shadow, background), its background difference in
colour or grey levels, neighbour offsets and borders, and the histogram statistics
(median, Otsu [26]) of the region growing.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_JIT = {"cache": True, "nogil": True}


@njit(**_JIT, inline="always")
def _distortion(r8, g8, b8, br8, bg8, bb8):
    """Horprasert et al. (1999) at one pixel against its background colour: the brightness
    distortion ``a`` and the squared chromaticity distortion ``cd`` (scalars only)."""
    r, g, b = np.float32(r8), np.float32(g8), np.float32(b8)
    br, bgg, bb = np.float32(br8), np.float32(bg8), np.float32(bb8)
    nb = br * br + bgg * bgg + bb * bb + np.float32(1.0)
    a = (r * br + g * bgg + b * bb) / nb
    dr, dg, db = r - a * br, g - a * bgg, b - a * bb
    return a, (dr * dr + dg * dg + db * db) / nb


@njit(**_JIT, inline="always")
def cls_val(r8, g8, b8, br8, bg8, bb8, shadow_ratio, c2, min_change, sure=True):
    """As :func:`~.segment.colour_classes` (Horprasert et al. 1999), one pixel: 2 object,
    1 shadow, 0 background. Scalars only: array arguments would cost reference counting
    on every call."""
    a, cd = _distortion(r8, g8, b8, br8, bg8, bb8)
    if a < shadow_ratio or (cd > c2 and (sure or a < 1.0 - min_change)):
        return np.uint8(2)
    if a < 1.0 - min_change:
        return np.uint8(1)
    return np.uint8(0)


@njit(cache=True)
def colour_classes_kernel(
    rgb: np.ndarray,
    bg: np.ndarray,
    shadow_ratio: float,
    chroma: float,
    min_change: float,
    unsure: np.ndarray,
    use_unsure: bool,
    out: np.ndarray,
) -> None:
    """:func:`~.segment.colour_classes` into ``out`` (as :func:`cls_val`, every pixel)."""
    h, w = out.shape
    c2 = chroma * chroma
    for y in range(h):
        for x in range(w):
            sure = not (use_unsure and unsure[y, x] != 0)
            out[y, x] = cls_val(
                rgb[y, x, 0], rgb[y, x, 1], rgb[y, x, 2], bg[y, x, 0], bg[y, x, 1], bg[y, x, 2],
                shadow_ratio, c2, min_change, sure,
            )  # fmt: skip


@njit(**_JIT, inline="always")
def dif_val(gv, rv, r8, g8, b8, br8, bg8, bb8, ts):
    """:func:`~.segment.differs_from_background` at one pixel (scalars, and the
    thresholds of ``ts``): in colour with ``ts.use_cls``, else in grey with
    ``ts.use_ref``, else True."""
    if ts.use_cls:
        a, cd = _distortion(r8, g8, b8, br8, bg8, bb8)
        return cd > ts.dc2 or a < 1.0 - ts.m_lo or a > 1.0 + ts.m_lo
    if ts.use_ref:
        v = np.int32(gv) - np.int32(rv)
        return (v if v >= 0 else -v) > ts.d_lo
    return True


# The per-pixel helpers below take the crop's images as one named tuple (``im``, a
# ``_kernels_segment.Crop``) and the pixel, and only read: an inlined helper that binds
# arrays inside a branch, or takes them one by one and writes, makes numba count their
# references on every call (atomic increments in the innermost loops, 2-6x slower). The
# callers keep the computed classes (``Work.cls``: 255 = not yet) themselves.


@njit(**_JIT, inline="always")
def cls_px(im, y, x, ts):
    """The colour class (:func:`cls_val`) of pixel (y, x) of ``im.rgb`` against ``im.bgc``."""
    rgb, bgc = im.rgb, im.bgc
    return cls_val(
        rgb[y, x, 0],
        rgb[y, x, 1],
        rgb[y, x, 2],
        bgc[y, x, 0],
        bgc[y, x, 1],
        bgc[y, x, 2],
        ts.shadow_ratio,
        ts.c2,
        ts.min_change,
        im.unsure[y, x] == 0,
    )


@njit(**_JIT, inline="always")
def dif_px(im, y, x, ts):
    """:func:`dif_val` at pixel (y, x) of ``im`` (``ref`` / ``rgb`` / ``bgc`` read only
    when used)."""
    g, ref, rgb, bgc = im.g, im.ref, im.rgb, im.bgc
    use_ref, use_cls = ts.use_ref, ts.use_cls
    return dif_val(
        g[y, x],
        ref[y, x] if use_ref else 0,
        rgb[y, x, 0] if use_cls else 0,
        rgb[y, x, 1] if use_cls else 0,
        rgb[y, x, 2] if use_cls else 0,
        bgc[y, x, 0] if use_cls else 0,
        bgc[y, x, 1] if use_cls else 0,
        bgc[y, x, 2] if use_cls else 0,
        ts,
    )


@njit(**_JIT, inline="always")
def _neighbours():
    # The 8-neighbour offsets as arrays (a tuple indexed at run time is slower).
    return np.array((-1, -1, -1, 0, 0, 1, 1, 1), np.int64), np.array((-1, 0, 1, -1, 1, -1, 0, 1), np.int64)


@njit(**_JIT, inline="always")
def _reflect(i, n):
    # BORDER_REFLECT_101, as cv2.blur.
    if n == 1:
        return 0
    while i < 0 or i >= n:
        if i < 0:
            i = -i
        if i >= n:
            i = 2 * n - 2 - i
    return i


@njit(**_JIT)
def median_of_hist(hist, lo, hi):
    """np.median of the values whose histogram is ``hist[lo:hi+1]`` (as ``_median_u8``)."""
    n = 0
    for v in range(lo, hi + 1):
        n += hist[v]
    k = (n - 1) // 2
    c = 0
    first = -1
    for v in range(lo, hi + 1):
        c += hist[v]
        if first < 0 and c >= k + 1:
            first = v
            if n % 2 == 1:
                return float(v)
        if first >= 0 and c >= k + 2:
            return 0.5 * (first + v)
    return float(first)


@njit(**_JIT)
def otsu_hist(hist):
    """:func:`~.segment.otsu_threshold`'s t from a histogram ([26] Eqs. 6, 7, 18, 19;
    the middle of a plateau)."""
    n = 0
    for v in range(256):
        n += hist[v]
    if n == 0:
        return 0
    sb = np.zeros(256)
    mu_t = 0.0
    for v in range(256):
        mu_t += v * hist[v] / n
    om = 0.0
    mu = 0.0
    best = 0.0
    for v in range(256):
        p = hist[v] / n
        om += p
        mu += p * v
        d = om * (1.0 - om)
        s = (mu_t * om - mu) ** 2 / d if d > 1e-12 else 0.0
        sb[v] = s
        if s > best:
            best = s
    lim = best * (1.0 - 1e-9)
    start = -1
    end = -1
    for v in range(256):
        if sb[v] >= lim:
            if start < 0:
                start = v
                end = v
            elif v == end + 1:
                end = v
            else:
                break
    return (start + end) // 2
