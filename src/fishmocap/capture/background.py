"""Background subtraction behind one interface (paper §III, §IV: "the foreground pixels are
identified with binary mask from ViBe [23]").

Every method is a :class:`BackgroundModel` with

* ``seed(frames)`` — initialise from grey ``(H, W) uint8`` frames. With one frame it is used
  as is; with several, their per-pixel temporal median is the initial background, so a fish
  that is in view from the first frame (but moves somewhere in the file) leaves no ghost;
  where the fish covered a pixel in most of the frames (a short clip, a slow fish) the
  median holds the fish, and there the frames showing the floor are found instead
  (:func:`seed_image`);
* ``apply(gray, *, freeze=None) -> mask`` — classify one grey frame (``(H, W) uint8 {0, 255}``,
  255 = foreground) and update the model. Pixels where ``freeze`` is non-zero are not updated,
  so a tracked fish that stops is not absorbed into the background;
* ``name`` — the registry name.

Methods (see :func:`make_background`, and ``docs/capture.md`` for measured accuracy/speed):

``vibe``
    ViBe, implemented from the description in ref. [23] (Barnich & Van Droogenbroeck, IEEE TIP
    20(6), 2011) in numba. **ViBe is covered by patents** (EP2015252, US 8009918 B2,
    JP 4699564 B2); it is offered as a selectable method because the paper uses it.
``median``
    A temporal-median background (patent-free): the seed's per-pixel median, kept up to date by
    the approximate-median rule (McFarlane & Schofield 1995: move one grey level per frame
    toward the current frame), foreground where ``|frame - bg| > threshold``.
``mog2``, ``knn``
    OpenCV's Gaussian-mixture (Zivkovic 2004) and K-nearest-neighbours (Zivkovic & van der
    Heijden 2006) subtractors (patent-free), shadow detection off (``segment`` drops shadows).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import cv2
import numpy as np
from numba import njit

from ..errors import FishmocapError

__all__ = [
    "BACKGROUND_METHODS",
    "DEFAULT_BACKGROUND",
    "BackgroundError",
    "BackgroundModel",
    "KnnBackground",
    "MedianBackground",
    "Mog2Background",
    "ViBeBackground",
    "make_background",
    "median_image",
    "seed_image",
    "stack_median",
]

#: The default method (chosen by measured accuracy and speed, see docs/capture.md).
DEFAULT_BACKGROUND = "median"

#: Seeding: a pixel whose seed frames split into two groups of grey levels whose means are
#: more than this far apart saw something pass over the floor (:func:`seed_image`).
GHOST_LEVELS = 25
#: ... looked for where more than this fraction of the frames differ from their median by
#: more than :data:`GHOST_LEVELS` (as the capture's *unsure* background).
GHOST_FRACTION = 0.25
#: ... and the floor's group is the one nearer the floor around such pixels: the mean
#: over the pixels nothing passed over, Gaussian-weighted at the finest of these scales
#: (pixels) that reaches them.
GHOST_SCALES = (6.0, 18.0, 54.0)


class BackgroundError(FishmocapError, ValueError):
    """A background method or one of its options is invalid, or it was used unseeded."""


def _check_gray(gray: np.ndarray, shape: tuple[int, int] | None) -> np.ndarray:
    if not isinstance(gray, np.ndarray) or gray.ndim != 2 or gray.dtype != np.uint8:
        got = getattr(gray, "shape", type(gray).__name__), getattr(gray, "dtype", "")
        raise BackgroundError(f"background: expected a grey (H, W) uint8 frame, got {got}")
    if shape is not None and gray.shape != shape:
        raise BackgroundError(f"background: expected frames of shape {shape}, got {gray.shape}")
    return np.ascontiguousarray(gray)


def median_image(frames: Sequence[np.ndarray]) -> np.ndarray:
    """Per-pixel temporal median of grey frames.

    Parameters
    ----------
    frames : sequence of (H, W) uint8
        Grey frames spread through the video (``FrameSource.sample_frames``).

    Returns
    -------
    (H, W) uint8
        The median image: where the fish is elsewhere in more than half of the frames,
        the median shows the background.
    """
    if len(frames) == 0:
        raise BackgroundError("background seed: expected at least one frame, got none")
    first = _check_gray(frames[0], None)
    if len(frames) == 1:
        return first.copy()
    return stack_median([_check_gray(f, first.shape) for f in frames])


def seed_image(
    frames: Sequence[np.ndarray], *, colour: Sequence[np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """The background seen in seed frames: their per-pixel median, without the fish.

    The median holds the floor where the fish covered a pixel in fewer than half of the
    frames. Where it covered it in more (a short clip, a slow fish, one that lay still
    at the start and then left), the median is a *ghost* of the fish, its fins or its
    shadow; a fish swimming over it later is not told from it, and the fish's lighter
    parts (its translucent fins) over the ghost's dark ones differ the wrong way. So at
    each pixel whose seed values split into two groups (Otsu's split of the sorted
    values [26]) more than :data:`GHOST_LEVELS` apart, the group whose mean is nearer the
    floor around those pixels (the local mean of the pixels nothing passed over) is the
    floor, split again while it holds two such groups (fish, fins, shadow), and the
    background is its median. Neither the
    fish's polarity nor its share of the frames is assumed.

    Parameters
    ----------
    frames : sequence of (H, W) uint8
        Grey seed frames.
    colour : sequence of (H, W, C) uint8, optional
        The same frames in colour: their background is the per-channel median over the
        frames the grey decision keeps at each pixel.

    Returns
    -------
    grey : (H, W) uint8
    colour : (H, W, C) uint8 or None
        None when ``colour`` is not given.
    """
    med = median_image(frames)
    rgb = None
    if colour is not None:
        if len(colour) != len(frames):
            raise BackgroundError(
                "background seed: expected as many colour frames as grey ones, "
                f"got {len(colour)} and {len(frames)}"
            )
        rgb = stack_median(colour)
    n = len(frames)
    if n < 3:
        return med, rgb
    # Only where a quarter of the frames or more disagree with the median (the floor seen
    # in them, a fish in the others; or the reverse, where the median is right already).
    count = np.zeros(med.shape, np.uint8)
    for f in frames:
        count += cv2.absdiff(f, med) > GHOST_LEVELS
    ys, xs = np.nonzero(count > GHOST_FRACTION * n)
    if len(ys) == 0:
        return med, rgb
    stack = np.stack([f[ys, xs] for f in frames], axis=1)  # (P, n) uint8
    order = np.argsort(stack, axis=1, kind="stable")
    v = np.take_along_axis(stack, order, axis=1).astype(np.float64)
    csum = np.concatenate([np.zeros((len(v), 1)), np.cumsum(v, axis=1)], axis=1)  # csum[:, j] = sum v[:, :j]
    # The floor around: the median's local mean over the pixels nothing passed over (their
    # frames' range within GHOST_LEVELS, a little way off the others), a normalised
    # convolution at the finest of a few scales that reaches such pixels.
    lo, hi = frames[0].copy(), frames[0].copy()
    for f in frames[1:]:
        cv2.min(lo, f, dst=lo)
        cv2.max(hi, f, dst=hi)
    passed = cv2.dilate(
        (cv2.subtract(hi, lo) > GHOST_LEVELS).view(np.uint8),
        cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)),
    )
    floor = _floor_around(med, passed, ys, xs)
    # Each pixel's values v[a:b] (sorted) split in two by Otsu [26] (the split k that
    # maximises the between-group variance w0 w1 (m0 - m1)^2) while the two groups' means
    # lie more than GHOST_LEVELS apart, and the floor's group kept: a few rounds, as a
    # fish, its fins and its shadow are three groups, darker and darker. The floor's group
    # is the one nearer the floor around where that is clear (nearer by GHOST_LEVELS); a
    # textured floor's pebbles lie as far from its local mean as a faint shadow, and there
    # the side the clear pixels found (the floor brighter than what passed over it, or
    # darker) decides, if they agree on it; else the median's group stays.
    a = np.zeros(len(v), np.int64)
    b = np.full(len(v), n, np.int64)
    k = np.arange(1, n)[None, :]
    mid = (n - 1) // 2  # the median's rank (the lower of the two for even n)
    side = 0  # +1: the floor is the brighter group, -1: the darker, 0: not known
    for r in range(3):
        w0, w1 = k - a[:, None], b[:, None] - k
        inside = (w0 > 0) & (w1 > 0)
        s_k = csum[:, 1:n]
        s_a = np.take_along_axis(csum, a[:, None], axis=1)
        s_b = np.take_along_axis(csum, b[:, None], axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            m0 = (s_k - s_a) / w0
            m1 = (s_b - s_k) / w1
            between = np.where(inside, w0 * w1 * (m0 - m1) ** 2, -1.0)
        best = np.argmax(between, axis=1)
        rows = np.arange(len(v))
        lo_m, hi_m = m0[rows, best], m1[rows, best]
        go = (between[rows, best] >= 0.0) & (hi_m - lo_m > GHOST_LEVELS)
        if not go.any():
            break
        d_lo, d_hi = np.abs(lo_m - floor), np.abs(hi_m - floor)
        clear = np.abs(d_lo - d_hi) > GHOST_LEVELS
        low = d_lo < d_hi
        cut = best + 1
        if r == 0:
            found = go & clear
            if found.any():
                bright = float(np.mean(~low[found]))
                side = 1 if bright >= 0.8 else -1 if bright <= 0.2 else 0
        unclear = go & ~clear
        if side != 0:
            low = np.where(unclear, side < 0, low)
        else:
            low = np.where(unclear, mid < cut, low)
        a = np.where(go & ~low, cut, a)
        b = np.where(go & low, cut, b)
    # The median stays where it is of the floor's group (where the fish covered the pixel
    # in fewer than half of the frames): the floor group's median elsewhere.
    ghost = ~((a <= mid) & (n // 2 < b))
    if not ghost.any():
        return med, rgb
    ys, xs, v, order, a, b = ys[ghost], xs[ghost], v[ghost], order[ghost], a[ghost], b[ghost]
    rows = np.arange(len(v))
    lo_mid, hi_mid = (a + b - 1) // 2, (a + b) // 2
    out = med.copy()
    out[ys, xs] = np.round(0.5 * (v[rows, lo_mid] + v[rows, hi_mid])).astype(np.uint8)
    if rgb is not None and colour is not None:
        # Each channel over the same frames: the kept ranks' frames, the others at +inf.
        rank = np.arange(n)[None, :]
        keep = np.zeros(v.shape, bool)
        np.put_along_axis(keep, order, (rank >= a[:, None]) & (rank < b[:, None]), axis=1)
        col = np.stack([np.asarray(c)[ys, xs] for c in colour], axis=1).astype(np.float64)  # (P, n, C)
        col[~keep] = np.inf
        col.sort(axis=1)
        m = (b - a)[:, None]
        lo_c = np.take_along_axis(col, ((m - 1) // 2)[:, :, None], axis=1)[:, 0]
        hi_c = np.take_along_axis(col, (m // 2)[:, :, None], axis=1)[:, 0]
        rgb[ys, xs] = np.round(0.5 * (lo_c + hi_c)).astype(np.uint8)
    return out, rgb


def _floor_around(med: np.ndarray, passed: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """(P,) the floor's local grey level at pixels (ys, xs): the mean of ``med`` over the
    pixels not ``passed`` (uint8 {0, 1}), Gaussian-weighted, at the finest of the scales
    :data:`GHOST_SCALES` at which such pixels carry some weight."""
    known = (1 - passed).astype(np.float32)
    val = med.astype(np.float32) * known
    h, w = med.shape
    out = np.full(len(ys), np.nan)
    for sigma in GHOST_SCALES:
        # Coarser scales on a reduced image (a blur this wide needs no full resolution).
        f = max(1, int(sigma // GHOST_SCALES[0]))
        size = (max(1, w // f), max(1, h // f))
        kn = cv2.resize(known, size, interpolation=cv2.INTER_AREA) if f > 1 else known
        vl = cv2.resize(val, size, interpolation=cv2.INTER_AREA) if f > 1 else val
        qy, qx = np.minimum(ys // f, size[1] - 1), np.minimum(xs // f, size[0] - 1)
        wt = cv2.GaussianBlur(kn, (0, 0), sigma / f)[qy, qx]
        m = cv2.GaussianBlur(vl, (0, 0), sigma / f)[qy, qx]
        todo = np.isnan(out) & (wt > 0.05)
        out[todo] = m[todo] / wt[todo]
    return np.where(np.isnan(out), float(np.median(med)), out)


def _batcher_pairs(n: int) -> list[tuple[int, int]]:
    """Comparators of Batcher's odd-even merge sort for ``n`` elements (the network for
    the next power of two; comparators reaching past ``n`` are dropped, as if those
    elements were +infinity)."""
    pairs = []
    p = 1
    while p < n:
        k = p
        while k >= 1:
            for j in range(k % p, n - k, 2 * k):
                for i in range(min(k, n - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p):
                        pairs.append((i + j, i + j + k))
            k //= 2
        p *= 2
    return pairs


_NETWORKS: dict[int, tuple[list[tuple[int, int]], tuple[int, ...]]] = {}


def _median_network(n: int) -> tuple[list[tuple[int, int]], tuple[int, ...]]:
    """The comparators that the middle element(s) of a sorted ``n`` depend on."""
    if n not in _NETWORKS:
        mids = (n // 2,) if n % 2 else (n // 2 - 1, n // 2)
        need, keep = set(mids), []
        for i, j in reversed(_batcher_pairs(n)):
            if i in need or j in need:
                keep.append((i, j))
                need |= {i, j}
        _NETWORKS[n] = (keep[::-1], mids)
    return _NETWORKS[n]


def stack_median(frames: Sequence[np.ndarray]) -> np.ndarray:
    """Per-element median of equally shaped uint8 arrays (grey or colour frames), rounded
    like ``np.median(...).round()`` (halves to even).

    A sorting network of whole-frame ``min``/``max`` (Batcher's odd-even merge sort,
    pruned to the middle element): about ten times faster than ``np.median`` over the
    stack's first axis (0.03 vs 0.33 s for 15 colour frames at 960x544).
    """
    n = len(frames)
    if n == 0:
        raise BackgroundError("median: expected at least one frame, got none")
    shape = frames[0].shape
    if n == 1:
        return np.array(frames[0], dtype=np.uint8, copy=True)
    # 2-D views (OpenCV takes at most 4 channels), copies: the network sorts in place.
    v = [np.ascontiguousarray(f, dtype=np.uint8).reshape(shape[0], -1).copy() for f in frames]
    tmp = np.empty_like(v[0])
    pairs, mids = _median_network(n)
    for i, j in pairs:
        cv2.min(v[i], v[j], dst=tmp)
        cv2.max(v[i], v[j], dst=v[j])
        v[i], tmp = tmp, v[i]
    if len(mids) == 1:
        return v[mids[0]].reshape(shape)
    s = v[mids[0]].astype(np.uint16) + v[mids[1]]
    h = s >> 1
    return (h + (s & h & 1)).astype(np.uint8).reshape(shape)  # x.5 rounds to even


class BackgroundModel(ABC):
    """Common interface of the background subtractors (see module docstring)."""

    name: str = ""

    def __init__(self) -> None:
        self._shape: tuple[int, int] | None = None

    @property
    def seeded(self) -> bool:
        return self._shape is not None

    def seed(self, frames: Sequence[np.ndarray]) -> None:
        """Initialise the model from one or more grey ``(H, W) uint8`` frames (their median,
        without the fish where it covered most of them: :func:`seed_image`)."""
        med = seed_image(frames)[0] if len(frames) > 1 else median_image(frames)
        self._shape = (int(med.shape[0]), int(med.shape[1]))
        self._reference = med
        self._seed(med, [np.ascontiguousarray(f) for f in frames])

    def apply(self, gray: np.ndarray, *, freeze: np.ndarray | None = None) -> np.ndarray:
        """Classify ``gray`` ((H, W) uint8) and update; returns the (H, W) uint8 {0, 255} mask.

        An unseeded model seeds itself from this first frame (live input).
        """
        if self._shape is None:
            self.seed([gray])
        g = _check_gray(gray, self._shape)
        fr = None
        if freeze is not None:
            fr = np.ascontiguousarray(freeze, dtype=np.uint8)
            if fr.shape != g.shape:
                raise BackgroundError(f"background: freeze mask must have shape {g.shape}, got {fr.shape}")
        return self._apply(g, fr)

    @abstractmethod
    def _seed(self, median: np.ndarray, frames: list[np.ndarray]) -> None: ...

    @abstractmethod
    def _apply(self, gray: np.ndarray, freeze: np.ndarray | None) -> np.ndarray: ...

    @abstractmethod
    def background_image(self) -> np.ndarray:
        """The current background estimate, (H, W) uint8."""

    def reference(self) -> np.ndarray:
        """The grey levels a fish is told apart from, (H, W) uint8, no copy (read only):
        the seed's median; the median method's live estimate. Cheap, for every frame."""
        if self._shape is None:
            raise BackgroundError(f"{self.name}: the model is not seeded yet")
        return self._reference


# --------------------------------------------------------------------------- ViBe [23]


@njit(cache=True, nogil=True, inline="always")
def _xorshift(state: np.ndarray) -> np.uint32:
    # Marsaglia's xorshift32: a fast per-call generator, state kept between frames.
    x = state[0]
    x ^= (x << np.uint32(13)) & np.uint32(0xFFFFFFFF)
    x ^= x >> np.uint32(17)
    x ^= (x << np.uint32(5)) & np.uint32(0xFFFFFFFF)
    state[0] = x
    return x


@njit(cache=True, nogil=True)
def _vibe_init(median: np.ndarray, n_samples: int, state: np.ndarray) -> np.ndarray:
    # [23] §III-B: each sample is the value of a random pixel of the 8-neighbourhood
    # (here of the median image, the pixel itself included).
    h, w = median.shape
    samples = np.empty((h, w, n_samples), np.uint8)
    for y in range(h):
        for x in range(w):
            for k in range(n_samples):
                r = _xorshift(state)
                yy = y + int(r % np.uint32(3)) - 1
                xx = x + int((r >> np.uint32(8)) % np.uint32(3)) - 1
                yy = min(max(yy, 0), h - 1)
                xx = min(max(xx, 0), w - 1)
                samples[y, x, k] = median[yy, xx]
    return samples


@njit(cache=True, nogil=True)
def _vibe_apply(
    gray: np.ndarray,
    samples: np.ndarray,
    radius: int,
    min_matches: int,
    subsampling: int,
    freeze: np.ndarray,
    use_freeze: bool,
    state: np.ndarray,
    out: np.ndarray,
) -> None:
    h, w = gray.shape
    n = samples.shape[2]
    phi = np.uint32(subsampling)
    nn = np.uint32(n)
    for y in range(h):
        for x in range(w):
            v = np.int32(gray[y, x])
            # [23] §III-A: background if at least #min samples lie within radius R.
            count = 0
            k = 0
            while k < n and count < min_matches:
                d = v - np.int32(samples[y, x, k])
                if -radius < d < radius:
                    count += 1
                k += 1
            if count < min_matches:
                out[y, x] = 255
                continue
            out[y, x] = 0
            if use_freeze and freeze[y, x] != 0:
                continue
            # [23] §III-C: conservative, random-subsampled (1/phi) update of the pixel's own
            # model with random sample replacement, and, independently with probability
            # 1/phi, spatial propagation into a random 8-neighbour's model (which is what
            # absorbs ghosts). One 32-bit draw feeds both decisions: bits 0-7 and 8-15 are
            # the two independent 1/phi trials, the upper bits pick sample and neighbour.
            r = _xorshift(state)
            if (r & np.uint32(0xFF)) % phi == 0:
                samples[y, x, (r >> np.uint32(24)) % nn] = gray[y, x]
            if ((r >> np.uint32(8)) & np.uint32(0xFF)) % phi == 0:
                j = (r >> np.uint32(16)) & np.uint32(7)
                if j >= 4:
                    j += 1  # skip the centre of the 3x3 window
                yy = y + np.int64(j // 3) - 1
                xx = x + np.int64(j % 3) - 1
                if 0 <= yy < h and 0 <= xx < w:
                    if not (use_freeze and freeze[yy, xx] != 0):
                        samples[yy, xx, (r >> np.uint32(19)) % nn] = gray[y, x]


class ViBeBackground(BackgroundModel):
    """ViBe [23] on grey levels (implemented from the paper's description; patented method).

    Parameters
    ----------
    n_samples : int
        N, samples per pixel (20 in [23]).
    radius : int
        R, matching radius in grey levels (20).
    min_matches : int
        #min, matching samples needed to be background (2).
    subsampling : int
        φ, time subsampling factor of both the own-model update and the neighbour
        propagation (16).
    random_seed : int
        Seed of the xorshift generator (results are reproducible).
    """

    name = "vibe"

    def __init__(
        self,
        *,
        n_samples: int = 20,
        radius: int = 20,
        min_matches: int = 2,
        subsampling: int = 16,
        random_seed: int = 0x9E3779B9,
    ) -> None:
        super().__init__()
        for nm, val, lo in (
            ("n_samples", n_samples, 1),
            ("radius", radius, 1),
            ("min_matches", min_matches, 1),
            ("subsampling", subsampling, 1),
        ):
            if not isinstance(val, int | np.integer) or val < lo:
                raise BackgroundError(f"vibe: {nm} must be an integer >= {lo}, got {val!r}")
        if min_matches > n_samples:
            raise BackgroundError(f"vibe: min_matches ({min_matches}) cannot exceed n_samples ({n_samples})")
        self.n_samples = int(n_samples)
        self.radius = int(radius)
        self.min_matches = int(min_matches)
        self.subsampling = int(subsampling)
        self._state = np.array([np.uint32(random_seed) or np.uint32(1)], dtype=np.uint32)
        self._samples: np.ndarray | None = None
        self._out: np.ndarray | None = None
        self._nofreeze = np.zeros((1, 1), np.uint8)

    def _seed(self, median: np.ndarray, frames: list[np.ndarray]) -> None:
        self._samples = _vibe_init(median, self.n_samples, self._state)
        self._out = np.empty(median.shape, np.uint8)

    def _apply(self, gray: np.ndarray, freeze: np.ndarray | None) -> np.ndarray:
        assert self._samples is not None and self._out is not None  # set by seed()
        use = freeze is not None
        fr = freeze if freeze is not None else self._nofreeze
        _vibe_apply(
            gray,
            self._samples,
            self.radius,
            self.min_matches,
            self.subsampling,
            fr,
            use,
            self._state,
            self._out,
        )
        return self._out.copy()

    def background_image(self) -> np.ndarray:
        if self._samples is None:
            raise BackgroundError("vibe: the model is not seeded yet")
        return np.median(self._samples, axis=2).astype(np.uint8)


# ----------------------------------------------------------------- temporal median


@njit(cache=True, nogil=True)
def _median_apply(
    gray: np.ndarray,
    bg: np.ndarray,
    freeze: np.ndarray,
    use_freeze: bool,
    threshold: int,
    rate: int,
    out: np.ndarray,
) -> None:
    # One pass: foreground where |frame - bg| > threshold, then the approximate-median
    # step of min(rate, |frame - bg|) toward the frame, except under frozen pixels.
    # Branch-free over the flat (contiguous) images, so that it vectorises: a step of 0
    # (d = 0, rate = 0, frozen) leaves the pixel as it is.
    g, b8, o = gray.ravel(), bg.ravel(), out.ravel()
    thr, rt = np.int16(threshold), np.int16(rate)
    if use_freeze:
        f = freeze.ravel()
        for i in range(g.size):
            d = np.int16(g[i]) - np.int16(b8[i])
            ad = d if d >= 0 else -d
            o[i] = np.uint8(255) if ad > thr else np.uint8(0)
            step = ad if ad < rt else rt
            step = step if f[i] == 0 else np.int16(0)
            b8[i] = np.uint8(np.int16(b8[i]) + (step if d > 0 else -step))
    else:
        for i in range(g.size):
            d = np.int16(g[i]) - np.int16(b8[i])
            ad = d if d >= 0 else -d
            o[i] = np.uint8(255) if ad > thr else np.uint8(0)
            step = ad if ad < rt else rt
            b8[i] = np.uint8(np.int16(b8[i]) + (step if d > 0 else -step))


class MedianBackground(BackgroundModel):
    """Temporal-median background with the approximate-median slow update (patent-free).

    Parameters
    ----------
    threshold : int
        A pixel is foreground where ``|frame - background| > threshold`` (grey levels).
    rate : int
        Grey levels the background moves toward the current frame per frame (approximate
        median); ``0`` keeps the seed's median for ever. Frozen pixels are not updated.
    """

    name = "median"

    def __init__(self, *, threshold: int = 25, rate: int = 1) -> None:
        super().__init__()
        if not isinstance(threshold, int | np.integer) or not 0 < threshold < 255:
            raise BackgroundError(f"median: threshold must be an integer in 1..254, got {threshold!r}")
        if not isinstance(rate, int | np.integer) or not 0 <= rate < 255:
            raise BackgroundError(f"median: rate must be an integer in 0..254, got {rate!r}")
        self.threshold = int(threshold)
        self.rate = int(rate)
        self._bg: np.ndarray | None = None
        self._nofreeze = np.zeros((1, 1), np.uint8)

    def _seed(self, median: np.ndarray, frames: list[np.ndarray]) -> None:
        self._bg = median.copy()

    def _apply(self, gray: np.ndarray, freeze: np.ndarray | None) -> np.ndarray:
        assert self._bg is not None  # set by seed()
        out = np.empty(gray.shape, np.uint8)
        fr = freeze if freeze is not None else self._nofreeze
        _median_apply(gray, self._bg, fr, freeze is not None, self.threshold, self.rate, out)
        return out

    def background_image(self) -> np.ndarray:
        if self._bg is None:
            raise BackgroundError("median: the model is not seeded yet")
        return self._bg.copy()

    def reference(self) -> np.ndarray:
        if self._bg is None:
            raise BackgroundError("median: the model is not seeded yet")
        return self._bg


# -------------------------------------------------------------------- OpenCV methods


class _OpenCVBackground(BackgroundModel):
    """Shared seeding of OpenCV subtractors: the median, then the seed frames with their
    foreground replaced by the median (so the model learns the noise, not the fish)."""

    history: int = 500

    def __init__(self) -> None:
        super().__init__()
        self._sub: Any = None

    @abstractmethod
    def _create(self) -> Any: ...

    def _seed(self, median: np.ndarray, frames: list[np.ndarray]) -> None:
        self._sub = self._create()
        self._sub.apply(median, learningRate=1.0)
        cleaned = []
        for f in frames:
            c = f.copy()
            moving = cv2.absdiff(f, median) > 20
            c[moving] = median[moving]
            cleaned.append(c)
        # KNN needs several samples per pixel before it classifies anything as background.
        seq = cleaned if len(cleaned) >= 8 else cleaned + [median] * (8 - len(cleaned))
        for i, c in enumerate(seq):
            # 1/(i+2): a running mean over the seed, so the variance reflects the real noise.
            self._sub.apply(c, learningRate=1.0 / (i + 2))

    def _apply(self, gray: np.ndarray, freeze: np.ndarray | None) -> np.ndarray:
        # OpenCV's subtractors have no update mask; a stopped fish is kept by the tracker's
        # Otsu segmentation in its last region instead (see track.py).
        # An explicit rate: OpenCV's own starts at 1/(2 * frames seen), which right after
        # seeding learns a moving fish into the background within a few frames.
        return self._sub.apply(gray, learningRate=1.0 / self.history)

    def background_image(self) -> np.ndarray:
        if self._sub is None:
            raise BackgroundError(f"{self.name}: the model is not seeded yet")
        img = self._sub.getBackgroundImage()
        return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


class Mog2Background(_OpenCVBackground):
    """OpenCV MOG2 (Gaussian mixture per pixel), shadows off.

    Parameters
    ----------
    history : int
        Frames of history.
    var_threshold : float
        Squared Mahalanobis distance for a match.
    """

    name = "mog2"

    def __init__(self, *, history: int = 500, var_threshold: float = 16.0) -> None:
        super().__init__()
        if not isinstance(history, int | np.integer) or history < 1:
            raise BackgroundError(f"mog2: history must be an integer >= 1, got {history!r}")
        if not var_threshold > 0:
            raise BackgroundError(f"mog2: var_threshold must be > 0, got {var_threshold!r}")
        self.history = int(history)
        self.var_threshold = float(var_threshold)

    def _create(self) -> Any:
        return cv2.createBackgroundSubtractorMOG2(
            history=self.history, varThreshold=self.var_threshold, detectShadows=False
        )


class KnnBackground(_OpenCVBackground):
    """OpenCV KNN (K nearest neighbours among per-pixel samples), shadows off.

    Parameters
    ----------
    history : int
        Frames of history.
    dist2_threshold : float
        Squared grey distance for a sample to be near.
    """

    name = "knn"

    def __init__(self, *, history: int = 500, dist2_threshold: float = 400.0) -> None:
        super().__init__()
        if not isinstance(history, int | np.integer) or history < 1:
            raise BackgroundError(f"knn: history must be an integer >= 1, got {history!r}")
        if not dist2_threshold > 0:
            raise BackgroundError(f"knn: dist2_threshold must be > 0, got {dist2_threshold!r}")
        self.history = int(history)
        self.dist2_threshold = float(dist2_threshold)

    def _create(self) -> Any:
        return cv2.createBackgroundSubtractorKNN(
            history=self.history, dist2Threshold=self.dist2_threshold, detectShadows=False
        )


# ------------------------------------------------------------------------ registry

#: Registry: method name → class (one module, no if/elif chain).
BACKGROUND_METHODS: dict[str, Callable[..., BackgroundModel]] = {
    "vibe": ViBeBackground,
    "median": MedianBackground,
    "mog2": Mog2Background,
    "knn": KnnBackground,
}


def make_background(name: str = DEFAULT_BACKGROUND, **opts: Any) -> BackgroundModel:
    """Create a background model by registry name.

    Parameters
    ----------
    name : {"vibe", "median", "mog2", "knn"}
    **opts
        Keyword options of that method's class (e.g. ``radius=20`` for ``vibe``).

    Raises
    ------
    BackgroundError
        Unknown name or invalid option.
    """
    try:
        cls = BACKGROUND_METHODS[name]
    except (KeyError, TypeError):
        raise BackgroundError(
            f"background: unknown method {name!r}; expected one of {', '.join(BACKGROUND_METHODS)}"
        ) from None
    try:
        return cls(**opts)
    except TypeError as exc:
        raise BackgroundError(f"background {name!r}: invalid options {sorted(opts)} ({exc})") from None
