"""Which object is the fish: the first acquisition, the selection, re-acquisition after a
loss, and the fish's appearance (paper §III: "Once the user selecting one object, the
system will keep tracking on it and regard it as the swimming fish").

:class:`Selection` is the part of :class:`~fishmocap.capture.track.FishTracker` that
searches a whole frame for the fish; the tracker (frame-to-frame following) inherits it.

* **Selected** (``select=(x, y)``): the component under the point in the first processed
  frame, or, if the fish there is still and not in the foreground, the object segmented
  around that point.
* **Default**: the most fish-like moving object (elongated and compact,
  :func:`~fishmocap.capture.segment.fish_likeness`), weighted by size and contrast, and by
  how much of its contrast holds against the scene's typical grey level
  (:func:`on_the_floor`): a fish lies on the floor; a slab of floor segmented against a dark
  drain beside it, or a glint in the drain, stands out only from the drain.
* **Re-acquisition**: the object most like the lost fish (size, mean colour) near its
  last place.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..errors import NoFishError
from .segment import (
    Component,
    Polarity,
    ShapeEvidence,
    estimate_polarity,
    fish_likeness,
    otsu_threshold,
)

if TYPE_CHECKING:  # the tracker's result type, for annotations only
    from .track import TrackResult

__all__ = ["Selection", "disc", "look_distance", "on_the_floor"]

#: Foreground components (largest first) weighed as the fish when searching for it.
ACQUIRE_CANDIDATES = 8
#: Least ``support`` (:func:`~fishmocap.capture.segment.fish_likeness`) of an object taken as the fish
#: without ``select`` (a fish scores 0.6–1; discs, rings, sprays and noise below 0.25).
MIN_FISH_SCORE = 0.25
#: Re-acquisition: grey levels of mean-colour difference at which a candidate's likeness
#: to the lost fish falls to 1/e, and the least combined score taken.
LOOK_SCALE = 30.0
MIN_REACQUIRE_SCORE = 0.05
#: A tracked region whose mean colour is farther than this (grey levels, RMS over the
#: channels) from the fish's is not the fish (:meth:`Selection._looks_like_the_fish`).
LOOK_JUMP = 40.0
#: :func:`on_the_floor`: the percentile of an object's difference from the floor's grey
#: level that stands for its contrast with the floor (a larva's bright head, not its
#: faint tail).
FLOOR_PERCENTILE = 90
#: Colour polarity: a fish whose median brightness ratio to the floor under it is at
#: least this is bright, whatever its colour (a brighter-coloured fish: an orange one
#: over a grey floor's dark patches, about 1.0-1.3, stays on the colour path).
CLEARLY_BRIGHTER = 1.5


def disc(radius: int) -> np.ndarray:
    """A structuring element of ``radius``: a disc for small radii; large ones (gates,
    freeze regions) are rough by nature, and a square is much faster for OpenCV
    (separable) than a large ellipse."""
    r = max(int(radius), 1)
    shape = cv2.MORPH_ELLIPSE if r <= 3 else cv2.MORPH_RECT
    return cv2.getStructuringElement(shape, (2 * r + 1, 2 * r + 1))


def look_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two mean colours (or grey levels), grey levels: the brightness
    difference and twice the RMS difference of the colour offsets (each channel minus the
    pixel's grey), so that a red fish and a grey splash of its brightness are far apart."""
    if a.size == 1:
        return float(abs(a[0] - b[0]))
    ga, gb = float(a.mean()), float(b.mean())
    chroma = float(np.linalg.norm((a - ga) - (b - gb))) / math.sqrt(a.size)
    return math.hypot(ga - gb, 2.0 * chroma)


def on_the_floor(gray: np.ndarray, mask: np.ndarray, contrast: float) -> float:
    """In [0, 1]: how much of the object's segmentation ``contrast`` (grey levels between
    Otsu's classes) holds against the scene's typical grey level (the frame's median,
    mostly floor): the 90th percentile of the object's pixels' difference from it, over
    ``contrast``. A fish on the floor stands out from the floor as from its own
    surroundings: 1 (a larva, faint but for its head, by its head). A slab of floor
    segmented against a dark drain beside it, a glint in the drain: about as grey as the
    floor, near 0. Either polarity (a colour fish's tracked polarity says nothing of its
    grey level)."""
    if cv2.countNonZero(mask) == 0 or contrast <= 0.0:
        return 0.0
    x, y, w, h = cv2.boundingRect(cv2.findNonZero(mask))
    vals = gray[y : y + h, x : x + w][mask[y : y + h, x : x + w] > 0].astype(np.float64)
    scene = float(np.median(gray[::4, ::4]))
    return float(np.clip(np.percentile(np.abs(vals - scene), FLOOR_PERCENTILE) / contrast, 0.0, 1.0))


class Selection:
    """The tracker's search of a whole frame for the fish (see the module docstring).

    A mixin of :class:`~fishmocap.capture.track.FishTracker`: it reads the tracker's state
    (annotated below) and calls its segmentation and bookkeeping (``_segment``,
    ``_accept``, ``_commit``, ``_lose``)."""

    min_contrast: float
    select: tuple[float, float] | None
    _polarity: Polarity | None
    _ever: bool
    _area: int
    _ref_area: float
    _centroid: np.ndarray | None
    _shape_ref: ShapeEvidence | None
    _contrast: float
    _look: np.ndarray | None
    _img: np.ndarray | None
    _acq_rgb: tuple[np.ndarray, np.ndarray] | None
    _differs: np.ndarray | Callable[[int, int, int, int], np.ndarray] | None
    min_area: int
    _segment: Callable[..., tuple[np.ndarray, float]]
    _accept: Callable[[np.ndarray, float], bool]
    _commit: Callable[..., TrackResult]
    _lose: Callable[..., TrackResult]

    def _acquire_from(
        self, gray: np.ndarray, labels: np.ndarray, comp: Component
    ) -> tuple[np.ndarray, float, Polarity] | None:
        seed = (labels == comp.label).astype(np.uint8) * np.uint8(255)
        pol = self._polarity or self._colour_polarity(seed) or self._scene_polarity(gray, seed)
        m, contrast = self._segment(gray, seed, pol, seed)
        if not self._accept(m, contrast):
            return None
        # A still fish is only partly in the foreground: grow once more from the result.
        m2, c2 = self._segment(gray, m, pol, seed)
        if self._accept(m2, c2) and np.count_nonzero(m2) <= 3 * np.count_nonzero(m):
            m, contrast = m2, c2
        return m, contrast, pol

    def _colour_polarity(self, seed: np.ndarray) -> Polarity | None:
        """With colour: "dark" where the seed's pixels that differ from the background
        are mostly darker than it (brightness distortion < 1), "bright" where mostly
        brighter. An orange fish over a grey floor is darker than the floor's light
        patches and brighter than its dark ones; in colour it is one object, followed
        on the colour path (dark), whatever the grey level under it."""
        if self._acq_rgb is None:
            return None
        rgb, bg = self._acq_rgb
        pts = cv2.findNonZero(seed)
        if pts is None:
            return None
        x, y, w, h = cv2.boundingRect(pts)
        m = seed[y : y + h, x : x + w] > 0
        if self._differs is not None:
            d = self._differs
            m &= d(x, y, x + w, y + h) if callable(d) else d[y : y + h, x : x + w]
        if not m.any():
            return None
        i = rgb[y : y + h, x : x + w][m][:, :3].astype(np.float32)
        b = bg[y : y + h, x : x + w][m][:, :3].astype(np.float32)
        a = (i * b).sum(axis=1) / ((b * b).sum(axis=1) + 1.0)
        d = i - a[:, None] * b
        chroma = np.sqrt((d * d).sum(axis=1) / ((b * b).sum(axis=1) + 1.0))
        a_med = float(np.median(a))
        if a_med >= CLEARLY_BRIGHTER:
            # Far brighter than the floor, whatever its tint: a larva over a dark dish (a ~
            # 6-8; its 5-10 % warmer hue made it "coloured", followed as a dark fish, its
            # dark surroundings grown into a mask twice its area with the larva a filled
            # hole, the head 8-26 % BL off). The colour path follows dark fish only.
            return "bright"
        if float(np.median(chroma)) > 0.08:
            return "dark"  # a coloured fish: the colour path decides, not its grey level
        return "dark" if a_med <= 1.0 else "bright"

    @staticmethod
    def _scene_polarity(gray: np.ndarray, seed: np.ndarray) -> Polarity:
        # The object is the Otsu class farther from the scene's typical grey level (the
        # background dominates a frame); a partial motion blob may hold both classes.
        region = cv2.dilate(seed, disc(4)) > 0
        vals = gray[region]
        t, _ = otsu_threshold(vals)
        low, high = vals[vals <= t], vals[vals > t]
        if low.size == 0 or high.size == 0:
            return estimate_polarity(gray, seed)
        scene = float(np.median(gray[::4, ::4]))
        return "dark" if abs(float(low.mean()) - scene) >= abs(float(high.mean()) - scene) else "bright"

    def _acquire_selected(
        self, gray: np.ndarray, labels: np.ndarray, comps: list[Component], index: int
    ) -> TrackResult:
        assert self.select is not None
        h, w = gray.shape
        x, y = float(self.select[0]), float(self.select[1])
        if not (0 <= x < w and 0 <= y < h):
            raise NoFishError(f"select point ({x:g}, {y:g}) is outside the {w}x{h} frame {index}")
        xi, yi = int(x), int(y)
        # The component under the point, or within 3 pixels of it.
        win = labels[max(yi - 3, 0) : yi + 4, max(xi - 3, 0) : xi + 4]
        by_label = {c.label: c for c in comps}
        hit = [by_label[v] for v in np.unique(win) if v in by_label]
        result = None
        if hit:
            result = self._acquire_from(gray, labels, max(hit, key=lambda c: c.area))
        if result is None:
            # A still fish may be missing from the foreground: segment around the point.
            seed = np.zeros_like(gray)
            cv2.circle(seed, (xi, yi), 3, 255, -1)
            pol = self._polarity or estimate_polarity(gray, seed, ring=6)
            m, contrast = self._segment(gray, seed, pol)
            if self._accept(m, contrast) and m[yi, xi] > 0:
                m2, c2 = self._segment(gray, m, pol)
                if self._accept(m2, c2):
                    m, contrast = m2, c2
                result = (m, contrast, pol)
        if result is None:
            raise NoFishError(
                f"select point ({x:g}, {y:g}) in frame {index} is not on a fish: "
                "no moving or contrasted object there"
            )
        mask, contrast, pol = result
        self._polarity = pol
        ev = fish_likeness(mask)
        self._shape_ref = ev
        conf = min(1.0, contrast / (3.0 * self.min_contrast)) * ev.support
        self._contrast = float(contrast)
        return self._commit(mask, "acquired", len(comps), confidence=conf)

    def _reacquire(self, gray: np.ndarray, labels: np.ndarray, comps: list[Component]) -> TrackResult:
        """Search the frame: the most fish-like moving object (first acquisition), or the
        object most like the lost fish (shape, size, appearance) near its last place."""
        if not comps:
            return self._lose(0, "searching" if not self._ever else "lost")
        if self._ever and self._centroid is not None:
            lo, hi = 0.25 * self._area, 4.0 * self._area
            cands = [c for c in comps if lo <= c.area <= hi] or comps[:1]
            cands.sort(key=lambda c: float(np.hypot(*(c.centroid - self._centroid))))
            cands = cands[:ACQUIRE_CANDIDATES]
        else:
            cands = comps[:ACQUIRE_CANDIDATES]  # largest first
        best: tuple[float, np.ndarray, Polarity, ShapeEvidence, float] | None = None
        for comp in cands:
            got = self._acquire_from(gray, labels, comp)
            if got is None:
                continue
            mask, contrast, pol = got
            area = int(np.count_nonzero(mask))
            if self._ever and not (0.2 * self._area <= area <= 5 * self._area):
                continue
            ev = fish_likeness(mask)
            if ev.support < MIN_FISH_SCORE:
                continue  # a disc, a ring of ripples, a spray, noise: not a fish
            floor = on_the_floor(gray, mask, contrast)
            # First acquisition: the most fish-like, salient (larger, contrasted) object.
            score = (
                ev.score
                * (1.0 + 0.25 * math.log(max(area, 1) / self.min_area))
                * min(1.0, contrast / (3.0 * self.min_contrast))
                * floor
            )
            if self._ever and self._centroid is not None:
                score = ev.support * floor
                # Like the lost fish: size, appearance (mean colour), near its last place.
                size = math.sqrt(max(self._ref_area, 1.0))
                ys, xs = np.nonzero(mask)
                cen = np.array([xs.mean(), ys.mean()])
                dist = float(np.hypot(*(cen - self._centroid)))
                score *= math.exp(-abs(math.log(area / max(self._ref_area, 1.0))))
                score *= 1.0 / (1.0 + dist / (6.0 * size))
                look = self._look_of(mask, ys, xs)
                if look is not None and self._look is not None:
                    d = look_distance(look, self._look)
                    if d > self._look_limit(look):
                        continue  # another colour: a splash, a bubble, the drain
                    score *= math.exp(-((d / LOOK_SCALE) ** 2))
            if best is None or score > best[0]:
                best = (score, mask, pol, ev, contrast)
        if best is None or (self._ever and best[0] < MIN_REACQUIRE_SCORE):
            return self._lose(len(comps), "searching" if not self._ever else "lost")
        _, mask, pol, ev, contrast = best
        self._polarity = pol
        if self._shape_ref is None:
            self._shape_ref = ev
        conf = min(1.0, contrast / (3.0 * self.min_contrast)) * ev.support
        self._contrast = float(contrast)
        return self._commit(mask, "acquired", len(comps), confidence=conf)

    def _looks_like_the_fish(self, mask_crop: np.ndarray, roi: tuple[int, int, int, int]) -> bool:
        """Appearance continuity: the region's mean colour within :data:`LOOK_JUMP` grey
        levels of the fish's (a splash, a bubble or the drain the fish passes is another
        colour: the fish has left the gate, search again rather than follow them)."""
        if self._look is None or self._img is None:
            return True
        look = self._look_in(mask_crop, roi[0], roi[1])
        if look is None:
            return True
        return look_distance(look, self._look) <= self._look_limit(look)

    def _look_limit(self, look: np.ndarray) -> float:
        if look.size == 1:
            # Grey: a mean grey level moves with how much of a faint tail is segmented;
            # allow for a fraction of the fish's contrast.
            return max(LOOK_JUMP, 0.6 * self._contrast)
        return LOOK_JUMP

    def _look_in(self, mask_crop: np.ndarray, x0: int, y0: int) -> np.ndarray | None:
        """The mean colour (or grey level) of this frame under ``mask_crop``, a crop whose
        top-left pixel is (x0, y0); None for an empty mask."""
        img = self._img
        if img is None or cv2.countNonZero(mask_crop) == 0:
            return None
        h, w = mask_crop.shape
        n = img.shape[2] if img.ndim == 3 else 1
        return np.array(cv2.mean(img[y0 : y0 + h, x0 : x0 + w], mask=mask_crop)[:n])

    def _look_of(self, mask: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> np.ndarray | None:
        """The fish's mean colour (or grey level) over ``mask``'s pixels ``ys, xs``."""
        img = self._img
        if img is None or ys.size == 0:
            return None
        return img[ys, xs].reshape(ys.size, -1).mean(axis=0)
