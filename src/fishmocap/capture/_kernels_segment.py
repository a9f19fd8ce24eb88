"""Numba kernels of the tracked-frame segmentation (:func:`~.segment.segment_tracked`).

The tracker's per-frame work on the crop around the fish, as a few passes over the
pixels the region growing visits instead of ~30 numpy/OpenCV passes over the crop. The
steps are those of :func:`~.segment.segment_object` (paper §IV: Otsu [26] over the
seed's dilated region, growth along the object side) followed by the tracker's cut
(``FishTracker._segment_near``), in the same order, each one kernel:

1. :func:`otsu_split` — Otsu's threshold ``t`` over the seed dilated by the ring (the
   blob and a rim of background), the background's level and the contrast.
2. :func:`grow` — the object side of ``t`` grown (8-connected) from the seed inside the
   crop; more than ``max_growth`` times the seed (a textured floor): only the object
   side inside the dilated seed.
3. :func:`candidates` — those pixels less the shadow-coloured ones over a floor-side
   background, plus the faint moving ones (``support`` a few levels past the
   background's level: a larva's tail).
4. :func:`largest_candidate` — the largest component of the candidates, object-coloured
   pixels joining on the way (translucent fins): the mask ``M1``.
5. :func:`fill_holes` — background not 4-connected to the ring around ``M1``'s box.
6. :func:`cut_allowed`, :func:`largest_marked` — ``M1`` filled, cut to the allowed
   growth (the support dilated by a cross, the still region, object colour) and to the
   pixels that differ from the background model (Horprasert et al. 1999 in colour, grey
   levels otherwise; where the seed frames disagreed the Otsu class decides), and its
   largest component.
7. :func:`hysteresis` — (colour, dark fish) weak pixels connected to the fish join it:
   not of the background's colour, differing from the model, and darker than the mean
   of their ``hyst_win`` square by ``hyst_drop`` (lobe tips faded by 4:2:0 chroma).

The per-pixel tests (colour classes, background difference, Otsu) are in
:mod:`._kernels_pixel`. The colour classes are computed only for the pixels the growth visits (the fish and a
one-pixel ring) and kept in ``Work.cls`` (255: not yet known), as the background-
difference test in ``Work.dif``; so an object-coloured region that touches nothing grown
from the seed is not considered (the numpy path would take it if it were larger than
the fish: never seen).

The inputs travel as three named tuples (:class:`Crop` images, :class:`Tests`
thresholds, :class:`Work` scratch arrays) and each step returns its own small named
result. Masks are 0 / 255 uint8, boxes ``(x0, y0, x1, y1)`` with x1, y1 exclusive.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ._kernels_pixel import (  # the per-pixel tests
    _neighbours,
    _reflect,
    cls_px,
    dif_px,
    median_of_hist,
    otsu_hist,
)

_JIT = {"cache": True, "nogil": True}
# The steps are inlined into :func:`tracked_mask` (numba IR): there the scratch arrays are
# fresh allocations, which LLVM knows do not alias (called one by one, 25-45 % slower).
_STEP = {**_JIT, "inline": "always"}

_NB = (-1, -1, -1, 0, -1, 1, 0, -1, 0, 1, 1, -1, 1, 0, 1, 1)  # 8-neighbour offsets (dy, dx)


class Box(NamedTuple):
    """A box of pixels, ``x1``, ``y1`` exclusive."""

    x0: int
    y0: int
    x1: int
    y1: int


class Crop(NamedTuple):
    """The crop's images: grey frame ``g``; the frame's and the background's colour
    ``rgb``, ``bgc`` and the background's grey ``bgg`` (1x1 dummies without colour); the
    model's grey ``ref`` (dummy without); ``unsure`` (the model unknown there); the seed,
    its dilation by the ring ``region``, the moving blob ``sup``, the ``still`` region
    and the ``gate`` (0 / 255)."""

    g: np.ndarray
    rgb: np.ndarray
    bgc: np.ndarray
    bgg: np.ndarray
    ref: np.ndarray
    unsure: np.ndarray
    seed: np.ndarray
    region: np.ndarray
    sup: np.ndarray
    still: np.ndarray
    gate: np.ndarray


class Tests(NamedTuple):
    """Per-pixel tests: a ``dark`` fish; colour input ``use_cls``; a grey model
    ``use_ref``; the colour classes' ``shadow_ratio``, squared ``chroma`` (``c2``) and
    ``min_change``; the background difference's grey levels ``d_lo``, squared chroma
    ``dc2`` and brightness ``m_lo`` (:func:`~.segment.differs_from_background`)."""

    dark: bool
    use_cls: bool
    use_ref: bool
    shadow_ratio: float
    c2: float
    min_change: float
    d_lo: float
    dc2: float
    m_lo: float


class Work(NamedTuple):
    """Scratch, crop-sized: the colour classes and the background difference met so far
    (255: not computed), pixel marks ``lab``, a queue of rows / columns ``qy``, ``qx``,
    the candidates' starts ``sty``, ``stx``, and the mask ``out``."""

    cls: np.ndarray
    dif: np.ndarray
    lab: np.ndarray
    qy: np.ndarray
    qx: np.ndarray
    sty: np.ndarray
    stx: np.ndarray
    out: np.ndarray


class OtsuSplit(NamedTuple):
    """Step 1: threshold ``t`` (object: ``<= t`` dark, ``> t`` bright), the seed's pixel
    count, the background class's median grey and the contrast with the object's; ``ok``
    False when a class is empty."""

    ok: bool
    t: int
    n_seed: int
    bg_level: float
    contrast: float


class Run(NamedTuple):
    """A component: queue entries ``start .. start + length - 1``."""

    start: int
    length: int


class TrackedStats(NamedTuple):
    """The result's pixel count, box, sums of x and y, contrast, pixels in the gate, and
    the blob's pixels of the shadow colour (left out of the merge test)."""

    area: int
    box: Box
    sum_x: float
    sum_y: float
    contrast: float
    in_gate: int
    blob_shadow: int


# --------------------------------------------------------------------- components


@njit(**_JIT)
def blob_kernel(fg, gate, min_area, blob, qy, qx):
    """8-connected components of ``fg``: ``blob`` = the salient ones (>= min_area) with a
    pixel in ``gate``. Returns (salient components, blob pixels)."""
    h, w = fg.shape
    seen = np.zeros((h, w), np.uint8)
    n_salient = 0
    n_blob = 0
    for y0 in range(h):
        for x0 in range(w):
            blob[y0, x0] = 0
    for y0 in range(h):
        for x0 in range(w):
            if fg[y0, x0] == 0 or seen[y0, x0]:
                continue
            seen[y0, x0] = 1
            head, tail = 0, 1
            qy[0] = y0
            qx[0] = x0
            touch = False
            while head < tail:
                y, x = qy[head], qx[head]
                head += 1
                if gate[y, x] != 0:
                    touch = True
                for k in range(8):
                    yy, xx = y + _NB[2 * k], x + _NB[2 * k + 1]
                    if 0 <= yy < h and 0 <= xx < w and fg[yy, xx] != 0 and not seen[yy, xx]:
                        seen[yy, xx] = 1
                        qy[tail] = yy
                        qx[tail] = xx
                        tail += 1
            if tail >= min_area:
                n_salient += 1
                if touch:
                    n_blob += tail
                    for i in range(tail):
                        blob[qy[i], qx[i]] = 255
    return n_salient, n_blob


# ------------------------------------------------------------------------ the steps


@njit(**_STEP)
def shadow_in_blob(im, ts, wk, sbox):
    """The blob's pixels of the floor's (shadow) colour (colour input, dark fish)."""
    cls, sup = wk.cls, im.sup
    ns = 0
    for y in range(sbox.y0, sbox.y1):
        for x in range(sbox.x0, sbox.x1):
            if sup[y, x] != 0:
                c = cls[y, x]
                if c == 255:
                    c = cls_px(im, y, x, ts)
                    cls[y, x] = c
                if c == 1:
                    ns += 1
    return ns


@njit(**_STEP)
def otsu_split(im, rbox, dark):
    """Step 1: Otsu [26] over the seed's dilated region (inside ``rbox``)."""
    g, region, seed = im.g, im.region, im.seed
    hist = np.zeros(256, np.int64)
    n_seed = 0
    for y in range(rbox.y0, rbox.y1):
        for x in range(rbox.x0, rbox.x1):
            if region[y, x] != 0:
                hist[g[y, x]] += 1
            if seed[y, x] != 0:
                n_seed += 1
    t = otsu_hist(hist)
    n_lo = 0
    for v in range(0, t + 1):
        n_lo += hist[v]
    n_hi = 0
    for v in range(t + 1, 256):
        n_hi += hist[v]
    if n_lo == 0 or n_hi == 0:
        return OtsuSplit(False, t, n_seed, 0.0, 0.0)
    if dark:
        bg_level = median_of_hist(hist, t + 1, 255)
        contrast = abs(median_of_hist(hist, 0, t) - bg_level)
    else:
        bg_level = median_of_hist(hist, 0, t)
        contrast = abs(median_of_hist(hist, t + 1, 255) - bg_level)
    return OtsuSplit(True, t, n_seed, bg_level, contrast)


@njit(**_JIT, inline="always")
def _object_side(v, t, dark):
    return (v <= t) if dark else (v > t)


@njit(**_STEP)
def grow(im, wk, split, dark, max_growth, sbox, rbox, box):
    """Step 2: the object side grown from the seed within ``box`` (marks ``lab`` 1; the
    queue holds them); returns their count. Past ``max_growth`` times the seed: the
    object side inside the dilated seed instead."""
    dys, dxs = _neighbours()
    g, seed, region, lab, qy, qx = im.g, im.seed, im.region, wk.lab, wk.qy, wk.qx
    t = split.t
    tail = 0
    for y in range(sbox.y0, sbox.y1):
        for x in range(sbox.x0, sbox.x1):
            if seed[y, x] != 0 and _object_side(g[y, x], t, dark):
                lab[y, x] = 1
                qy[tail] = y
                qx[tail] = x
                tail += 1
    if tail == 0:
        return 0
    head = 0
    limit = max_growth * max(split.n_seed, 1)
    while head < tail and tail <= limit:
        y, x = qy[head], qx[head]
        head += 1
        for k in range(8):
            yy, xx = y + dys[k], x + dxs[k]
            if box.y0 <= yy < box.y1 and box.x0 <= xx < box.x1 and lab[yy, xx] == 0:
                if _object_side(g[yy, xx], t, dark):
                    lab[yy, xx] = 1
                    qy[tail] = yy
                    qx[tail] = xx
                    tail += 1
    if tail > limit:
        # A textured background: only the object side inside the dilated seed.
        for i in range(tail):
            lab[qy[i], qx[i]] = 0
        tail = 0
        for y in range(rbox.y0, rbox.y1):
            for x in range(rbox.x0, rbox.x1):
                if region[y, x] != 0 and _object_side(g[y, x], t, dark):
                    lab[y, x] = 1
                    qy[tail] = y
                    qx[tail] = x
                    tail += 1
    return tail


@njit(**_STEP)
def candidates(im, ts, wk, split, n_grown, sbox, box):
    """Step 3: the grown pixels less the shadow-coloured ones where the background is on
    the floor's side of ``t``, plus the faint moving ones (``sup`` past the background's
    level by ``max(3, contrast / 10)``). Marks them ``lab`` 2, lists them in ``sty``,
    ``stx`` (grown first, in queue order); returns their count."""
    g, lab, qy, qx, sty, stx = im.g, wk.lab, wk.qy, wk.qx, wk.sty, wk.stx
    sup, bgg, cls = im.sup, im.bgg, wk.cls
    dark, t, bg_level = ts.dark, split.t, split.bg_level
    col = ts.use_cls and dark
    delta = max(3.0, 0.1 * split.contrast)
    n_starts = 0
    for i in range(n_grown):
        y, x = qy[i], qx[i]
        keep = True
        if col:
            c = cls[y, x]
            if c == 255:
                c = cls_px(im, y, x, ts)
                cls[y, x] = c
            if c == 1 and bgg[y, x] > t:
                keep = False
        lab[y, x] = 2 if keep else 0
        if keep:
            sty[n_starts] = y
            stx[n_starts] = x
            n_starts += 1
    for y in range(sbox.y0, sbox.y1):
        for x in range(sbox.x0, sbox.x1):
            if sup[y, x] == 0 or lab[y, x] != 0 or not (box.y0 <= y < box.y1 and box.x0 <= x < box.x1):
                continue
            v = g[y, x]
            if not ((v < bg_level - delta) if dark else (v > bg_level + delta)):
                continue
            if col:
                c = cls[y, x]
                if c == 255:
                    c = cls_px(im, y, x, ts)
                    cls[y, x] = c
                if c == 1 and bgg[y, x] > t:
                    continue
            lab[y, x] = 2
            sty[n_starts] = y
            stx[n_starts] = x
            n_starts += 1
    return n_starts


@njit(**_STEP)
def largest_candidate(im, ts, wk, n_starts, box):
    """Step 4: the largest 8-connected component of the candidates, grown from their
    starts; object-coloured pixels join on the way (colour, dark fish). Marks 3."""
    dys, dxs = _neighbours()
    lab, qy, qx, sty, stx, cls = wk.lab, wk.qy, wk.qx, wk.sty, wk.stx, wk.cls
    col = ts.use_cls and ts.dark
    best_start, best_len = 0, 0
    tail = 0
    for si in range(n_starts):
        y0, x0 = sty[si], stx[si]
        if lab[y0, x0] != 2:
            continue
        start = tail
        lab[y0, x0] = 3
        qy[tail] = y0
        qx[tail] = x0
        tail += 1
        head = start
        while head < tail:
            y, x = qy[head], qx[head]
            head += 1
            for k in range(8):
                yy, xx = y + dys[k], x + dxs[k]
                if not (box.y0 <= yy < box.y1 and box.x0 <= xx < box.x1):
                    continue
                m = lab[yy, xx]
                if m == 3:
                    continue
                ok = m == 2
                if not ok and col:
                    c = cls[yy, xx]
                    if c == 255:
                        c = cls_px(im, yy, xx, ts)
                        cls[yy, xx] = c
                    ok = c == 2
                if ok:
                    lab[yy, xx] = 3
                    qy[tail] = yy
                    qx[tail] = xx
                    tail += 1
        if tail - start > best_len:
            best_start, best_len = start, tail - start
    return Run(best_start, best_len)


@njit(**_STEP)
def paint(wk, run, w, h):
    """A run of the queue into ``out`` (255); returns its box."""
    qy, qx, out = wk.qy, wk.qx, wk.out
    mx0, my0, mx1, my1 = w, h, -1, -1
    for i in range(run.start, run.start + run.length):
        y, x = qy[i], qx[i]
        out[y, x] = 255
        mx0, my0, mx1, my1 = min(mx0, x), min(my0, y), max(mx1, x), max(my1, y)
    return Box(mx0, my0, mx1 + 1, my1 + 1)


@njit(**_STEP)
def fill_holes(out, mbox):
    """Step 5: which background pixels of ``mbox`` are reached from outside it (4-connected
    to the ring around it): a ``(h + 2, w + 2)`` array over ``mbox`` and that ring, 1 =
    reached (the ring itself is left 0; only ``mbox`` is read). By runs: each row's
    background runs inside the box; those in its first or last row or at its left or
    right side touch the ring; a run reaches the runs of the rows above and below that
    share a column."""
    mx0, my0, mx1, my1 = mbox.x0, mbox.y0, mbox.x1 - 1, mbox.y1 - 1
    fx0 = mx0 - 1
    fl = np.zeros((my1 - my0 + 3, mx1 - mx0 + 3), np.uint8)
    bh_, bw_ = my1 - my0 + 1, mx1 - mx0 + 1
    cap = bh_ * (bw_ // 2 + 2)
    ra = np.empty(cap, np.int32)  # run start column, end column (inclusive)
    rb = np.empty(cap, np.int32)
    rrow = np.empty(cap, np.int32)
    rptr = np.empty(bh_ + 1, np.int32)  # runs of row r: rptr[r] .. rptr[r + 1] - 1
    reached = np.zeros(cap, np.uint8)
    nr = 0
    for r in range(bh_):
        rptr[r] = nr
        y = my0 + r
        x = mx0
        while x <= mx1:
            if out[y, x] != 0:
                x += 1
                continue
            a = x
            while x <= mx1 and out[y, x] == 0:
                x += 1
            ra[nr], rb[nr], rrow[nr] = a, x - 1, r
            nr += 1
    rptr[bh_] = nr
    stack = np.empty(nr + 1, np.int32)
    top = 0
    for i in range(nr):
        if rrow[i] == 0 or rrow[i] == bh_ - 1 or ra[i] == mx0 or rb[i] == mx1:
            reached[i] = 1
            stack[top] = i
            top += 1
    while top > 0:
        top -= 1
        i = stack[top]
        a, b, r = ra[i], rb[i], rrow[i]
        for rr in (r - 1, r + 1):
            if rr < 0 or rr >= bh_:
                continue
            for j in range(rptr[rr], rptr[rr + 1]):
                if ra[j] > b:
                    break  # runs of a row are in column order
                if reached[j] == 0 and rb[j] >= a:
                    reached[j] = 1
                    stack[top] = j
                    top += 1
    for i in range(nr):
        if reached[i]:
            for x in range(ra[i], rb[i] + 1):
                fl[rrow[i] + 1, x - fx0] = 1
    return fl


@njit(**_STEP)
def cut_allowed(im, ts, wk, mbox, fl, colour_allowed):
    """Step 6a: ``M1`` with its holes filled (``fl`` from :func:`fill_holes`), cut to the
    allowed growth (the support dilated by a cross, the still region, with
    ``colour_allowed`` object colour) and to the pixels that differ from the background
    model (or where it is unsure); into ``out``, marked ``lab`` 4."""
    still, sup, unsure, out, lab, dif, cls = im.still, im.sup, im.unsure, wk.out, wk.lab, wk.dif, wk.cls
    h, w = im.g.shape
    col = ts.use_cls and ts.dark
    fx0, fy0 = mbox.x0 - 1, mbox.y0 - 1
    for y in range(mbox.y0, mbox.y1):
        for x in range(mbox.x0, mbox.x1):
            if fl[y - fy0, x - fx0] != 0:
                out[y, x] = 0
                continue
            ok = still[y, x] != 0 or sup[y, x] != 0
            if not ok:
                ok = (
                    (y > 0 and sup[y - 1, x] != 0)
                    or (y < h - 1 and sup[y + 1, x] != 0)
                    or (x > 0 and sup[y, x - 1] != 0)
                    or (x < w - 1 and sup[y, x + 1] != 0)
                )
            if not ok and col and colour_allowed:
                c = cls[y, x]
                if c == 255:
                    c = cls_px(im, y, x, ts)
                    cls[y, x] = c
                ok = c == 2
            if ok:
                # Only what the background model does not hold (a floor patch as dark as
                # the fish does not differ from it, whatever Otsu's split said).
                d = dif[y, x]
                if d == 255:
                    d = np.uint8(dif_px(im, y, x, ts))
                    dif[y, x] = d
                # Where the seed frames disagreed (a fish resting there while they were
                # taken: the background holds it) the Otsu class decides, as before.
                ok = d != 0 or unsure[y, x] != 0
            out[y, x] = 255 if ok else 0
            lab[y, x] = 4 if ok else 0


@njit(**_STEP)
def largest_marked(wk, mbox, h, w):
    """Step 6b: the largest 8-connected component of the pixels marked 4 in ``mbox``
    (marks 5); ``out`` is cleared over ``mbox``, then the component painted in."""
    dys, dxs = _neighbours()
    lab, qy, qx, out = wk.lab, wk.qy, wk.qx, wk.out
    best_start, best_len = 0, 0
    tail = 0
    for y0 in range(mbox.y0, mbox.y1):
        for x0 in range(mbox.x0, mbox.x1):
            if lab[y0, x0] != 4:
                continue
            start = tail
            lab[y0, x0] = 5
            qy[tail] = y0
            qx[tail] = x0
            tail += 1
            head = start
            while head < tail:
                y, x = qy[head], qx[head]
                head += 1
                for k in range(8):
                    yy, xx = y + dys[k], x + dxs[k]
                    if 0 <= yy < h and 0 <= xx < w and lab[yy, xx] == 4:
                        lab[yy, xx] = 5
                        qy[tail] = yy
                        qx[tail] = xx
                        tail += 1
            if tail - start > best_len:
                best_start, best_len = start, tail - start
    for y in range(mbox.y0, mbox.y1):
        for x in range(mbox.x0, mbox.x1):
            out[y, x] = 0
    for i in range(best_start, best_start + best_len):
        out[qy[i], qx[i]] = 255
    # The component first in the queue: the hysteresis grows from it.
    for i in range(best_len):
        qy[i] = qy[best_start + i]
        qx[i] = qx[best_start + i]
    return best_len


@njit(**_STEP)
def hysteresis(im, wk, ts, n, hyst_drop, hyst_win):
    """Step 7: weak pixels connected to the fish (queue ``0 .. n - 1``) join it: not of
    the background's colour, differing from the model (or unsure there), and darker than
    the mean of their ``hyst_win`` square by ``hyst_drop``. Returns the new count."""
    dys, dxs = _neighbours()
    g, unsure, out, lab, qy, qx, cls = im.g, im.unsure, wk.out, wk.lab, wk.qy, wk.qx, wk.cls
    h, w = g.shape
    tail = n
    r = hyst_win // 2
    lim = -hyst_drop * hyst_win * hyst_win
    head = 0
    while head < tail:
        y, x = qy[head], qx[head]
        head += 1
        for k in range(8):
            yy, xx = y + dys[k], x + dxs[k]
            if not (0 <= yy < h and 0 <= xx < w) or out[yy, xx] != 0 or lab[yy, xx] == 6:
                continue
            lab[yy, xx] = 6  # tested
            c = cls[yy, xx]
            if c == 255:
                c = cls_px(im, yy, xx, ts)
                cls[yy, xx] = c
            if c == 0:
                continue
            if unsure[yy, xx] == 0 and not dif_px(im, yy, xx, ts):
                continue
            s = 0
            if r <= yy < h - r and r <= xx < w - r:
                for ry in range(yy - r, yy + r + 1):
                    for rx in range(xx - r, xx + r + 1):
                        s += g[ry, rx]
            else:
                for dy in range(-r, r + 1):
                    ry = _reflect(yy + dy, h)
                    for dx in range(-r, r + 1):
                        s += g[ry, _reflect(xx + dx, w)]
            if hyst_win * hyst_win * np.int64(g[yy, xx]) - s < lim:
                out[yy, xx] = 255
                qy[tail] = yy
                qx[tail] = xx
                tail += 1
    return tail


@njit(**_STEP)
def result_stats(im, wk, n, contrast, blob_shadow):
    """The result's statistics (queue ``0 .. n - 1``)."""
    gate, qy, qx = im.gate, wk.qy, wk.qx
    h, w = im.g.shape
    sx, sy, ng = 0.0, 0.0, 0
    mx0, my0, mx1, my1 = w, h, -1, -1
    for i in range(n):
        y, x = qy[i], qx[i]
        sx += x
        sy += y
        if gate[y, x] != 0:
            ng += 1
        mx0, my0, mx1, my1 = min(mx0, x), min(my0, y), max(mx1, x), max(my1, y)
    return TrackedStats(n, Box(mx0, my0, mx1 + 1, my1 + 1), sx, sy, contrast, ng, blob_shadow)


# ----------------------------------------------------------------------- the driver


@njit(**_STEP)
def make_work(h, w, out):
    """Fresh scratch for an ``(h, w)`` crop (``out``: the mask, zeros). Allocated here,
    not by numpy: a numpy allocation of this size costs ~20 us each (mmap and page faults
    on a 2-core host), seven of them a third of the kernels' time."""
    n = h * w
    return Work(
        np.full((h, w), 255, np.uint8),
        np.full((h, w), 255, np.uint8),
        np.zeros((h, w), np.uint8),
        np.empty(n, np.int32),
        np.empty(n, np.int32),
        np.empty(n, np.int32),
        np.empty(n, np.int32),
        out,
    )


@njit(**_JIT)
def _empty(contrast, blob_shadow):
    return TrackedStats(0, Box(0, 0, 0, 0), 0.0, 0.0, contrast, 0, blob_shadow)


@njit(**_JIT)
def tracked_mask(im, ts, out, boxes, max_growth, colour_allowed, hyst):
    """Steps 1-7 on one crop into ``out`` (zeros). ``boxes``: the crop's box, the seed's and
    the dilated region's (every seed / region / support pixel is in them); ``hyst``:
    (drop, window; 0 = none)."""
    box, sbox, rbox = boxes
    h, w = im.g.shape
    wk = make_work(h, w, out)
    col = ts.use_cls and ts.dark
    blob_shadow = shadow_in_blob(im, ts, wk, sbox) if col else 0
    split = otsu_split(im, rbox, ts.dark)
    if not split.ok:
        return _empty(0.0, blob_shadow)
    n = grow(im, wk, split, ts.dark, max_growth, sbox, rbox, box)
    if n == 0:
        return _empty(split.contrast, blob_shadow)
    n = candidates(im, ts, wk, split, n, sbox, box)
    m1 = largest_candidate(im, ts, wk, n, box)
    if m1.length == 0:
        return _empty(split.contrast, blob_shadow)
    mbox = paint(wk, m1, w, h)
    cut_allowed(im, ts, wk, mbox, fill_holes(wk.out, mbox), colour_allowed)
    n = largest_marked(wk, mbox, h, w)
    if col and colour_allowed and hyst[1] > 0:
        n = hysteresis(im, wk, ts, n, hyst[0], hyst[1])
    return result_stats(im, wk, n, split.contrast, blob_shadow)
