"""Keeps the selected fish's identity over time (paper §III: "Once the user selecting one
object, the system will keep tracking on it and regard it as the swimming fish").

The paper does not say how; this module does it with position/size continuity:

* **Acquisition** — the component under ``select=(x, y)`` in the first processed frame
  (or, if the fish there is still and not in the foreground, the object segmented around
  that point); without ``select``, the largest moving object. A region that moved but
  holds nothing of the fish's polarity (a *ghost* of a live-seeded background) is skipped.
* **Tracking** — the previous mask, shifted by the smoothed velocity, predicts the fish;
  foreground components touching the prediction (dilated by a margin that grows with size
  and speed) form the blob, so a bigger fish moving elsewhere never steals the identity.
  The blob and the prediction seed :func:`~fishmocap.capture.segment.segment_object`
  (Otsu [26]), which recovers the still parts and drops the shadow. A result that grew more
  than ``merge_ratio`` times (touching debris or another fish) is cut back to the dilated
  prediction (the previous shape). A fish that stops is kept by the same Otsu segmentation
  in its last region, and the pipeline does not update the background under it.
* **Loss and re-acquisition** — when nothing of the fish's polarity and size is there
  (it left the frame), frames are untracked; the fish is re-acquired from the foreground
  component most like it in size, nearest its last position.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from .segment import (
    COLOUR_OBJECT,
    COLOUR_SHADOW,
    Polarity,
    SegmentError,
    ShapeEvidence,
    colour_classes,
    differs_from_background,
    dilate_near,
    find_components,
    fish_likeness,
    labels_touching,
    largest_component,
    segment_object,
    segment_tracked,
    tracked_blob,
)
from .select import LOOK_JUMP, Selection
from .select import disc as _disc

__all__ = ["FishTracker", "TrackResult"]

#: Hysteresis of the colour step (thin lobe tips): a pixel darker than the background
#: (colour class shadow or object) *and* darker by this many grey levels than the mean of
#: its ``HYSTERESIS_WINDOW`` square joins the fish where it connects to it. A shadow pixel
#: next to the fish is lighter than its neighbourhood (the fish darkens the mean), a thin
#: dark lobe tip is darker; the smooth soft shadow is about as light as its mean.
HYSTERESIS_DROP = 6.0
#: Searching, a frame whose foreground covers more than this fraction of it holds no
#: fish that can be told apart (sensor noise, a strong flicker, a camera that moved).
MAX_FOREGROUND = 0.2
#: A tracked region whose fish-likeness falls below this fraction of the fish's own (at
#: acquisition) while it grows is the fish merged with something (a splash, a drain, a
#: floor patch): it is cut back to the fish's last clean shape.
SHAPE_DROP = 0.5
#: Frames a fish may stay merged (cut back to its predicted shape) before it is let go and
#: searched for again (re-acquired from the most fish-like object near its last place).
MAX_MERGED = 20
#: Growth over the reference size above which the shape is checked (and scored).
GROWTH = 1.15
HYSTERESIS_WINDOW = 7


@dataclass(frozen=True, eq=False)
class TrackResult:
    """The tracker's answer for one frame.

    Attributes
    ----------
    mask : (H, W) uint8 {0, 255} or None
        The fish's mask, None when untracked.
    freeze : (H, W) uint8 {0, 255} or None
        Region whose background must not be updated next frame (the fish, dilated).
    components : int
        Salient foreground components in the searched region (the whole frame while
        searching, the region around the fish while tracking).
    state : {"acquired", "tracked", "held", "lost", "searching"}
        ``held``: no motion, kept by Otsu segmentation in the last region.
    box : (x, y, w, h) or None
        The mask's bounding box (so later steps can work on a crop).
    confidence : float
        In [0, 1], how sure the tracker is that ``mask`` is the fish and all of it
        (:meth:`FishTracker._confidence`; 0 when untracked).
    merged : bool
        The fish touched something bigger (a splash, debris) and ``mask`` is cut back
        to its last clean shape: beyond the cut lies that thing, not the fish.
    """

    mask: np.ndarray | None
    freeze: np.ndarray | None
    components: int
    state: str
    box: tuple[int, int, int, int] | None = None
    confidence: float = 0.0
    merged: bool = False


def _shift(mask: np.ndarray, dx: int, dy: int) -> np.ndarray:
    h, w = mask.shape
    out = np.zeros_like(mask)
    xs0, xs1 = max(0, -dx), min(w, w - dx)
    ys0, ys1 = max(0, -dy), min(h, h - dy)
    if xs0 < xs1 and ys0 < ys1:
        out[ys0 + dy : ys1 + dy, xs0 + dx : xs1 + dx] = mask[ys0:ys1, xs0:xs1]
    return out


class FishTracker(Selection):
    """Follow one fish through a sequence of foreground masks.

    Parameters
    ----------
    min_area : int
        Smallest component considered, pixels.
    select : (x, y) or None
        A point on the fish in the first frame given to :meth:`update`.
    polarity : {"auto", "dark", "bright"}
        The fish relative to the background; "auto" decides at acquisition.
    shadow : bool or "auto"
        Shadow removal of :func:`segment_object`.
    min_contrast : float
        Grey levels between fish and background needed to accept a segmentation.
    merge_ratio : float
        A fish that grows by more than this factor from one frame to the next has merged
        with something and is cut back to its predicted shape.
    """

    def __init__(
        self,
        *,
        min_area: int,
        select: tuple[float, float] | None = None,
        polarity: Literal["auto", "dark", "bright"] = "auto",
        shadow: bool | Literal["auto"] = "auto",
        min_contrast: float = 15.0,
        merge_ratio: float = 1.4,
    ) -> None:
        if polarity not in ("auto", "dark", "bright"):
            raise SegmentError(f"polarity must be 'auto', 'dark' or 'bright', got {polarity!r}")
        self.min_area = int(min_area)
        self.select = select
        self.polarity_opt = polarity
        self.shadow = shadow
        self.min_contrast = float(min_contrast)
        self.merge_ratio = float(merge_ratio)
        self._polarity: Polarity | None = None if polarity == "auto" else polarity
        self._first = True
        self._mask: np.ndarray | None = None  # last tracked mask
        self._freeze: tuple[np.ndarray, int] | None = None  # last freeze region, its margin
        self._centroid: np.ndarray | None = None
        self._held_at: np.ndarray | None = None  # a merged frame's centroid (see _held_shifts)
        self._held_for = 0  # ... and its count of merged frames
        self._area = 0
        self._ref_area = 0.0
        self._full_area = 0.0  # the reference size while fully in view (0: never)
        self._at_border = False
        self._clean_mask: np.ndarray | None = None
        self._box: tuple[int, int, int, int] | None = None
        self._merged_for = 0
        self._velocity = np.zeros(2)
        self._missing = 0
        self._ever = False
        self._classes: np.ndarray | None = None  # colour classes of the frame (or crop)
        self._bg_gray_crop: np.ndarray | None = None  # the background's grey, same region
        self._bg_src: np.ndarray | None = None
        self._bg_gray: np.ndarray | None = None
        self._reference: np.ndarray | None = None  # the background model's grey levels
        self._unsure: np.ndarray | None = None  # where that model is not known
        # differs_from_background over the region, or (acquisition) a function of a box giving it
        self._differs: np.ndarray | Callable[[int, int, int, int], np.ndarray] | None = None
        self._acq_rgb: tuple[np.ndarray, np.ndarray] | None = None  # colour, acquisition
        self._shape_ref: ShapeEvidence | None = None  # the fish's shape when acquired
        self._img: np.ndarray | None = None  # this frame, colour (or grey): appearance
        self._look: np.ndarray | None = None  # the fish's mean colour, slowly adapting
        self._contrast = 0.0  # the fish's contrast with the background, last clean frame
        #: Tracked frames through the fused numba kernels (segment.segment_tracked); False:
        #: the reference numpy/OpenCV path (same steps; kept for the grey shadow split).
        self.fused = True

    @property
    def polarity(self) -> Polarity | None:
        """The fish's polarity, once decided."""
        return self._polarity

    # ------------------------------------------------------------------ helpers

    def _segment(
        self,
        gray: np.ndarray,
        seed: np.ndarray,
        polarity: Polarity,
        support: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float]:
        return segment_object(
            gray,
            seed,
            polarity=polarity,
            support=support,
            shadow=self.shadow,
            classes=self._classes,
            background=self._bg_gray_crop,
            differs=self._differs,
        )

    def _accept(self, mask: np.ndarray, contrast: float) -> bool:
        return contrast >= self.min_contrast and int(np.count_nonzero(mask)) >= self.min_area

    def _margin(self) -> int:
        size = math.sqrt(max(self._area, 1))
        return math.ceil(max(3.0, 0.25 * size + math.hypot(*self._velocity)))

    def _commit(
        self,
        mask: np.ndarray,
        state: str,
        n_comp: int,
        *,
        merged: bool = False,
        within: tuple[int, int, int, int] | None = None,
        box: tuple[int, int, int, int] | None = None,
        centroid: np.ndarray | None = None,
        area: int | None = None,
        confidence: float = 1.0,
    ) -> TrackResult:
        # ``within``: a region (x0, y0, x1, y1) known to hold the whole mask (no full scan);
        # ``box``, ``centroid``, ``area``: the mask's, when known already.
        if box is None:
            wx0, wy0, wx1, wy1 = within if within is not None else (0, 0, mask.shape[1], mask.shape[0])
            bx, by, bw, bh = cv2.boundingRect(cv2.findNonZero(mask[wy0:wy1, wx0:wx1]))
            bx, by = bx + wx0, by + wy0
        else:
            bx, by, bw, bh = box
        h, w = mask.shape
        if centroid is None or area is None:
            m = mask[by : by + bh, bx : bx + bw] > 0
            ys, xs = np.nonzero(m)
            c = np.array([xs.mean() + bx, ys.mean() + by])
            area = int(m.sum())
        else:
            c = np.asarray(centroid, np.float64)
        if merged:
            # Measurements are polluted: keep velocity, reference size and clean shape;
            # where the cut-back fish lies is the next merged frame's anchor (_held_shifts).
            self._merged_for += 1
            if area <= self.merge_ratio * self._ref_area:  # not swollen by what it touches
                self._held_at, self._held_for = c, self._merged_for
        else:
            if self._centroid is not None and self._missing == 0 and state != "acquired":
                self._velocity = 0.5 * self._velocity + 0.5 * (c - self._centroid)
            else:
                self._velocity = np.zeros(2)
            self._centroid = c
            self._area = int(area)
            # Slowly adapting reference size: a sudden growth is a merge, not the fish.
            border = bx == 0 or by == 0 or bx + bw == w or by + bh == h
            if state == "acquired" or self._at_border:
                self._ref_area = float(self._area)
            else:
                self._ref_area = 0.8 * self._ref_area + 0.2 * self._area
            if not border:
                if self._full_area <= 0 and self._at_border and self._img is not None:
                    # First fully in view: its shape so far was a part of it.
                    self._shape_ref = fish_likeness(mask[by : by + bh, bx : bx + bw], at_border=False)
                self._full_area = self._ref_area
            self._at_border = border
            self._clean_mask = mask
            self._merged_for = 0
            self._held_at = None
            if self._img is not None:
                look = self._look_in(mask[by : by + bh, bx : bx + bw], bx, by)
                if look is not None:
                    self._look = look if self._look is None else 0.8 * self._look + 0.2 * look
        self._mask = mask
        self._box = (int(bx), int(by), int(bw), int(bh))
        self._missing = 0
        self._ever = True
        # The freeze region: the mask dilated by the margin after this frame's update,
        # on a crop that holds the whole dilation. The next frame's gate is the mask moved
        # on by the velocity and dilated by the same margin (_margin() does not change
        # until then): this region, moved.
        margin = self._margin()
        pad = margin + 1
        fx0, fy0 = max(bx - pad, 0), max(by - pad, 0)
        fx1, fy1 = min(bx + bw + pad, w), min(by + bh + pad, h)
        freeze = np.zeros(mask.shape, np.uint8)
        freeze[fy0:fy1, fx0:fx1] = cv2.dilate(mask[fy0:fy1, fx0:fx1], _disc(margin))
        self._freeze = (freeze, margin)
        return TrackResult(
            mask=mask,
            freeze=freeze,
            components=n_comp,
            state=state,
            box=self._box,
            confidence=confidence,
            merged=merged,
        )

    def _held_shifts(self) -> list[tuple[int, int]]:
        """A merged frame: how far the fish's last clean shape may be moved (px) to stand
        for the fish, in the order tried. First on from the last clean place at the last
        clean velocity; then, where that gives no fish, from where the cut-back fish lay in
        the latest merged frame of about the fish's size (within ``merge_ratio`` of the
        reference: not swollen by what it touches), one velocity step on. Moved on at
        the velocity alone, the shape slid off a fish resting against a splash at a
        velocity the splash had skewed (the tracktor clip, frames 158-177: 13 frames
        lost, 3 with the second try). (Tried first in every merged frame, the second made
        larva-3fish, larvae touching each other, worse.)"""
        age = self._merged_for + 1
        first = (int(round(float(self._velocity[0] * age))), int(round(float(self._velocity[1] * age))))
        if self._held_at is None or self._centroid is None or self._held_for > self._merged_for:
            return [first]
        off = self._held_at - self._centroid + self._velocity
        second = (int(round(float(off[0]))), int(round(float(off[1]))))
        return [first] if second == first else [first, second]

    def _limit(self) -> float:
        """The largest plausible area: ``merge_ratio`` times the reference size. Entering
        through the border a fish grows legitimately, but never beyond its size when it
        was last fully in view (a drain or a wall at the border is not the fish)."""
        if self._at_border:
            return self.merge_ratio * self._full_area if self._full_area > 0 else np.inf
        return self.merge_ratio * self._ref_area

    def _evidence(
        self, mask_crop: np.ndarray, roi: tuple[int, int, int, int], shape: tuple[int, int]
    ) -> ShapeEvidence:
        x0, y0, x1, y1 = roi
        pts = cv2.findNonZero(mask_crop)
        bx, by, bw, bh = cv2.boundingRect(pts)
        h, w = shape
        border = bx + x0 == 0 or by + y0 == 0 or bx + x0 + bw == w or by + y0 + bh == h
        return fish_likeness(mask_crop, at_border=border)

    def _grew_unlike_a_fish(self, area: int, ev: ShapeEvidence) -> bool:
        """A region that grew (by 15 % or more) and lost its fish shape has merged with a
        splash, a drain or a floor patch, even below the area limit."""
        ref = self._shape_ref
        if ref is None or ref.support <= 0 or area <= GROWTH * self._ref_area:
            return False
        if self._full_area <= 0:
            return False  # never fully in view yet: entering through the border, it grows
        return ev.support < SHAPE_DROP * ref.support

    def _grew_off_colour(self, mask: np.ndarray, pred: np.ndarray, roi: tuple[int, int, int, int]) -> bool:
        """A region that grew (by 15 % or more): the part outside the predicted shape
        ``pred`` (both crops of ``roi``) is another object when its hue is far from the
        fish's: the colour offsets (each channel minus the grey, as :func:`look_distance`
        weighs them) differ by more than ``LOOK_JUMP``. Brightness is left out (a faint
        fin or tail is lighter than the body, not of another hue), so grey footage never
        says so. A grey splash beside an orange fish passes the whole region's look and
        shape checks, and the head went onto the splash (a generated splash beside the
        fish: 70 % BL off)."""
        if self._look is None or self._img is None or self._look.size < 3:
            return False
        grown = cv2.bitwise_and(mask, cv2.bitwise_not(pred))
        if cv2.countNonZero(grown) < (GROWTH - 1.0) * self._ref_area:
            return False
        look = self._look_in(grown, roi[0], roi[1])
        if look is None:
            return False
        chroma = (look - look.mean()) - (self._look - self._look.mean())
        return 2.0 * float(np.linalg.norm(chroma)) / math.sqrt(look.size) > LOOK_JUMP

    def _confidence(
        self, contrast: float, area: int, ev: ShapeEvidence | None, state: str, merged: bool
    ) -> float:
        """How sure this frame is, in [0, 1], from the evidence the tracker has: contrast
        (fish vs background, in units of ``3 × min_contrast``), the area's agreement with
        the fish's reference size, the shape's fish-likeness relative to the fish's own at
        acquisition, and the state (a merged frame, cut back to the predicted shape, 0.3
        at most; a held one, no motion, 0.7)."""
        if not merged:
            self._contrast = float(contrast)
        c = min(1.0, contrast / (3.0 * self.min_contrast))
        if self._ref_area > 0 and area > 0:
            c *= math.exp(-1.5 * abs(math.log(area / self._ref_area)))
        if ev is not None:
            ref = self._shape_ref.support if self._shape_ref is not None else 0.0
            c *= min(1.0, ev.support / ref) if ref > 0 else ev.support
        if merged:
            c *= 0.3
        elif state == "held":
            c *= 0.7
        return float(min(max(c, 0.0), 1.0))

    def _let_go(self, n_comp: int) -> TrackResult:
        """Merged for too long: the track is not trusted any more; search again (next
        frame) for the most fish-like object of its size nearest its last place."""
        self._velocity = np.zeros(2)
        self._merged_for = 0
        return self._lose(n_comp)

    def _lose(self, n_comp: int, state: str = "lost") -> TrackResult:
        self._missing += 1
        self._mask = None
        return TrackResult(mask=None, freeze=None, components=n_comp, state=state)

    # ---------------------------------------------------------------------- API

    def update(
        self,
        gray: np.ndarray,
        foreground: np.ndarray,
        index: int,
        *,
        rgb: np.ndarray | None = None,
        rgb_background: np.ndarray | None = None,
        reference: np.ndarray | None = None,
        unsure: np.ndarray | None = None,
        foreground_fraction: float | None = None,
    ) -> TrackResult:
        """Track the fish in one frame.

        Parameters
        ----------
        gray : (H, W) uint8
            The frame, grey levels.
        foreground : (H, W) uint8 {0, 255}
            Its foreground mask after the morphological opening.
        index : int
            The frame's index (for messages).
        rgb, rgb_background : (H, W, 3) uint8, optional
            The frame in colour and the background's colour: the shadow is then told from
            translucent fins by colour (:func:`~fishmocap.capture.segment.colour_classes`),
            computed only in the region searched.
        reference : (H, W) uint8, optional
            The background model's grey levels. A pixel joins the fish only where it
            differs from the background (in colour where ``rgb`` is given, else from
            ``reference``; :func:`~fishmocap.capture.segment.differs_from_background`),
            so the region never grows into a floor as dark as the fish.
        unsure : (H, W) uint8, optional
            Where the background is not known (the seed frames disagreed there: a fish
            resting while they were taken): there Otsu's class decides alone.
        foreground_fraction : float, optional
            The fraction of the frame in the background method's mask before the opening
            (default: ``foreground``'s). Searching, above :data:`MAX_FOREGROUND` the frame
            is noise, not a scene with a fish: nothing is acquired.

        Raises
        ------
        NoFishError
            ``select`` is on empty background in the first frame.
        """
        first, self._first = self._first, False
        colour = rgb is not None and rgb_background is not None
        self._img = rgb if rgb is not None else gray
        if colour and rgb_background is not self._bg_src:
            assert rgb_background is not None
            self._bg_src = rgb_background
            self._bg_gray = cv2.cvtColor(np.ascontiguousarray(rgb_background[..., :3]), cv2.COLOR_RGB2GRAY)
        self._bg_gray_crop = None
        self._reference = reference
        self._unsure = unsure
        self._differs = None
        if self._mask is not None and not (first and self.select is not None):
            self._classes = None
            roi = self._roi(gray.shape)
            if self.fused and (self.shadow is False or (colour and self._polarity == "dark")):
                return self._follow_fused(gray, foreground, roi, rgb if colour else None, rgb_background)
            x0, y0, x1, y1 = roi
            if colour:
                assert rgb is not None and rgb_background is not None
                self._classes = colour_classes(
                    rgb[y0:y1, x0:x1],
                    rgb_background[y0:y1, x0:x1],
                    unsure=None if unsure is None else unsure[y0:y1, x0:x1],
                )
                assert self._bg_gray is not None
                self._bg_gray_crop = self._bg_gray[y0:y1, x0:x1]
            self._differs = self._differs_in(gray, rgb if colour else None, rgb_background, roi)
            return self._follow(gray, foreground, roi)
        # (Re)acquisition, rare: the colour classes of the whole frame.
        self._classes = colour_classes(rgb, rgb_background, unsure=unsure) if colour else None  # type: ignore[arg-type]
        self._bg_gray_crop = self._bg_gray if colour else None
        if colour or reference is not None:
            rgb_c = rgb if colour else None

            def differs_in_box(x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
                d = self._differs_in(gray, rgb_c, rgb_background, (x0, y0, x1, y1))
                assert d is not None  # a model exists: colour, or a grey reference (above)
                return d

            self._differs = differs_in_box
        self._acq_rgb = (rgb, rgb_background) if rgb is not None and rgb_background is not None else None
        if not (first and self.select is not None):
            if foreground_fraction is None:
                foreground_fraction = cv2.countNonZero(foreground) / foreground.size
            if foreground_fraction > MAX_FOREGROUND:
                # Most of the frame "moves": noise, a flicker, a camera that moved. No
                # object in it can be told from the background: not a fish.
                return self._lose(0, "searching" if not self._ever else "lost")
        labels, comps = find_components(foreground, min_area=self.min_area)
        if first and self.select is not None:
            return self._acquire_selected(gray, labels, comps, index)
        return self._reacquire(gray, labels, comps)

    def _differs_in(
        self,
        gray: np.ndarray,
        rgb: np.ndarray | None,
        rgb_background: np.ndarray | None,
        roi: tuple[int, int, int, int] | None,
    ) -> np.ndarray | None:
        """differs_from_background over ``roi`` (None: the frame); None without a model."""
        if rgb is None and self._reference is None:
            return None
        x0, y0, x1, y1 = roi if roi is not None else (0, 0, gray.shape[1], gray.shape[0])
        ref = None if self._reference is None else self._reference[y0:y1, x0:x1]
        d = differs_from_background(
            gray[y0:y1, x0:x1],
            ref,
            None if rgb is None else rgb[y0:y1, x0:x1],
            None if rgb_background is None else rgb_background[y0:y1, x0:x1],
        )
        if self._unsure is not None:
            d |= self._unsure[y0:y1, x0:x1] > 0
        return d

    def search_region(self, shape: tuple[int, int]) -> tuple[int, int, int, int] | None:
        """(x0, y0, x1, y1) of the crop the next :meth:`update` looks at, or None when it
        searches the whole frame (so the caller may prepare only that crop)."""
        if self._mask is None or (self._first and self.select is not None):
            return None
        return self._roi(shape)

    def _roi(self, shape: tuple[int, int]) -> tuple[int, int, int, int]:
        """Region the fish can be in this frame: its last box, grown by speed and size."""
        assert self._box is not None
        bx, by, bw, bh = self._box
        e = self._margin() + math.ceil(2 * math.hypot(*self._velocity)) + max(bw, bh) // 4 + 4
        h, w = shape
        return max(bx - e, 0), max(by - e, 0), min(bx + bw + e, w), min(by + bh + e, h)

    def _follow(
        self, gray_full: np.ndarray, fg_full: np.ndarray, roi: tuple[int, int, int, int]
    ) -> TrackResult:
        assert self._mask is not None and self._polarity is not None
        assert self._clean_mask is not None
        # Everything below runs on a crop around the fish (full-frame dilations are slow).
        x0, y0, x1, y1 = roi
        gray = gray_full[y0:y1, x0:x1]
        # Components of the crop's foreground (labels and areas only: no stats needed).
        n_lab, labels = cv2.connectedComponents(fg_full[y0:y1, x0:x1], connectivity=8, ltype=cv2.CV_32S)
        areas = np.bincount(labels.ravel(), minlength=n_lab)
        areas[0] = 0
        salient = areas >= self.min_area
        n_comp = int(salient.sum())
        prev = self._mask[y0:y1, x0:x1]
        clean_prev = self._clean_mask[y0:y1, x0:x1]
        dx, dy = (int(round(v)) for v in self._velocity)
        pred = _shift(prev, dx, dy)
        gate = cv2.dilate(pred, _disc(self._margin()))
        # The previous shape, dilated only by what the prediction may be off.
        slack = _disc(math.ceil(math.hypot(*self._velocity)) + 2)
        blob = labels_touching(labels, gate > 0, n_lab)
        if not salient.all():
            blob &= salient[labels]
        limit = self._limit()
        mask, contrast, moved = self._segment_near(gray, blob, pred, cv2.dilate(pred, slack))
        blob_size = int(np.count_nonzero(blob))
        if self._classes is not None and self._polarity == "dark":
            # The moving blob holds the shadow, the fish's mask does not: compare like with like.
            blob_size -= int(np.count_nonzero(blob & (self._classes == COLOUR_SHADOW)))
        merged = bool(blob_size > limit or np.count_nonzero(mask) > limit)
        ev = None
        n_mask = int(np.count_nonzero(mask))
        # Mostly outside the gate: the fish touched something bigger (as _follow_fused).
        merged = merged or int(np.count_nonzero(cv2.bitwise_and(mask, gate))) < 0.5 * n_mask
        if not merged and n_mask > GROWTH * self._ref_area:
            ev = self._evidence(mask, roi, gray_full.shape)
            merged = self._grew_unlike_a_fish(n_mask, ev)
            merged = merged or self._grew_off_colour(mask, cv2.dilate(pred, slack), roi)
        shifts = self._held_shifts() if merged else [(0, 0)]
        for sx, sy in shifts:
            if merged:
                ev = None
                # Touching debris or another fish: keep to the last clean shape, moved on
                # (_held_shifts: brief contacts), until the two separate again.
                clean = cv2.dilate(_shift(clean_prev, sx, sy), slack)
                mask, contrast, moved = self._segment_near(
                    gray, blob & (clean > 0), clean, clean, colour=False
                )
            area = int(np.count_nonzero(mask))
            ok = (
                area > 0
                and self._accept(mask, contrast)
                and area >= 0.35 * self._ref_area
                and np.count_nonzero(cv2.bitwise_and(mask, gate)) >= 0.5 * area
                and self._looks_like_the_fish(mask, roi)
            )
            if ok:
                break
        if not ok:
            # Gone (left the frame, hidden): untracked; look for it again next frame.
            self._velocity = np.zeros(2)
            return self._lose(n_comp)
        if merged and self._merged_for >= MAX_MERGED:
            return self._let_go(n_comp)
        full = np.zeros(gray_full.shape, np.uint8)  # calloc: no memset of the frame
        full[y0:y1, x0:x1] = mask
        state = "tracked" if moved else "held"
        conf = self._confidence(contrast, area, ev, state, merged)
        return self._commit(full, state, n_comp, merged=merged, within=roi, confidence=conf)

    def _follow_fused(
        self,
        gray_full: np.ndarray,
        fg_full: np.ndarray,
        roi: tuple[int, int, int, int],
        rgb: np.ndarray | None,
        rgb_background: np.ndarray | None,
    ) -> TrackResult:
        """:meth:`_follow` through two numba passes over the crop (tracked_blob,
        segment_tracked): the same steps, colour classes only where the growth looks."""
        assert self._mask is not None and self._polarity is not None
        assert self._clean_mask is not None
        x0, y0, x1, y1 = roi
        gray = gray_full[y0:y1, x0:x1]
        colour: dict = {}
        if rgb is not None and rgb_background is not None:
            assert self._bg_gray is not None
            colour = dict(
                rgb=rgb[y0:y1, x0:x1],
                rgb_background=rgb_background[y0:y1, x0:x1],
                background=self._bg_gray[y0:y1, x0:x1],
            )
        if self._reference is not None:
            colour["reference"] = self._reference[y0:y1, x0:x1]
        if self._unsure is not None:
            colour["unsure"] = self._unsure[y0:y1, x0:x1]
        dx, dy = (int(round(v)) for v in self._velocity)
        pred = _shift(self._mask[y0:y1, x0:x1], dx, dy)
        margin = self._margin()
        if self._freeze is not None and self._freeze[1] == margin:
            # dilate(shift(mask)) is shift(dilate(mask)), the committed freeze region,
            # except that mask pixels moved off the frame still gate their neighbourhood.
            gate = _shift(self._freeze[0][y0:y1, x0:x1], dx, dy)
        else:
            gate = cv2.dilate(pred, _disc(margin))
        slack = _disc(math.ceil(math.hypot(*self._velocity)) + 2)
        blob, n_comp, blob_px = tracked_blob(fg_full[y0:y1, x0:x1], gate, self.min_area)
        assert self._box is not None  # pred: the last mask moved, 0 outside its box moved
        still = dilate_near(pred, slack, (self._box[0] - x0 + dx, self._box[1] - y0 + dy, *self._box[2:]))
        mask, st = segment_tracked(
            gray,
            cv2.bitwise_or(blob, pred),
            blob,
            still,
            gate,
            polarity=self._polarity,
            hysteresis=(HYSTERESIS_DROP, HYSTERESIS_WINDOW),
            **colour,
        )
        limit = self._limit()
        merged = bool(blob_px - st["blob_shadow"] > limit or st["area"] > limit)
        # The largest region mostly outside the gate: the fish touched something bigger (a
        # splash) and the segmentation took that; cut back to the fish's shape as merged.
        merged = merged or st["in_gate"] < 0.5 * st["area"]
        ev = None
        if not merged and st["area"] > GROWTH * self._ref_area:
            # Shape evidence only where a leak would show (it costs a distance transform).
            ev = self._evidence(mask, roi, gray_full.shape)
            merged = self._grew_unlike_a_fish(st["area"], ev)
            merged = merged or self._grew_off_colour(mask, still, roi)
        if merged:
            ev = None
            # Touching debris or another fish: keep to the last clean shape, moved on
            # (_held_shifts), until the two separate again (as _follow).
            moving = blob
            # The colour classes may join the fish to an object-coloured splash bigger than
            # it (the largest region is chosen before the cut to the fish's shape): then,
            # within that shape, the grey levels and the background model.
            tries = [colour]
            if "rgb" in colour:
                tries.append({k: v for k, v in colour.items() if k in ("reference", "unsure")})
            found = False
            for sx, sy in self._held_shifts():
                clean = cv2.dilate(_shift(self._clean_mask[y0:y1, x0:x1], sx, sy), slack)
                blob = cv2.bitwise_and(moving, clean)
                for opts in tries:
                    mask, st = segment_tracked(
                        gray,
                        cv2.bitwise_or(blob, clean),
                        blob,
                        clean,
                        gate,
                        polarity=self._polarity,
                        colour_allowed=False,
                        **opts,
                    )
                    found = self._is_the_fish(mask, st, roi)
                    if found:
                        break
                if found:
                    break
        area = st["area"]
        if not self._is_the_fish(mask, st, roi):
            self._velocity = np.zeros(2)
            return self._lose(n_comp)
        if merged and self._merged_for >= MAX_MERGED:
            return self._let_go(n_comp)
        full = np.zeros(gray_full.shape, np.uint8)
        full[y0:y1, x0:x1] = mask
        bx, by, bw, bh = st["box"]
        state = "tracked" if blob_px > 0 else "held"
        conf = self._confidence(st["contrast"], area, ev, state, merged)
        return self._commit(
            full,
            state,
            n_comp,
            merged=merged,
            box=(bx + x0, by + y0, bw, bh),
            centroid=st["centroid"] + np.array([x0, y0]),
            area=area,
            confidence=conf,
        )

    def _is_the_fish(self, mask: np.ndarray, st: dict, roi: tuple[int, int, int, int]) -> bool:
        """Whether a tracked frame's segmentation (``segment_tracked``'s mask and stats,
        on the crop ``roi``) can be the fish: contrasted, of its size (at least 35 % of
        the reference), mostly in the gate, and of its colour."""
        area = st["area"]
        return bool(
            area > 0
            and st["contrast"] >= self.min_contrast
            and area >= self.min_area
            and area >= 0.35 * self._ref_area
            and st["in_gate"] >= 0.5 * area
            and self._looks_like_the_fish(*self._on_box(mask, st["box"], roi))
        )

    @staticmethod
    def _on_box(
        mask: np.ndarray, box: tuple[int, int, int, int], roi: tuple[int, int, int, int]
    ) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """``mask`` (on the crop ``roi``) cut to its box, and that box's place in the frame
        (the same pixels: the mean colour over them is the same, read from fewer)."""
        bx, by, bw, bh = box
        x0, y0 = roi[0] + bx, roi[1] + by
        return mask[by : by + bh, bx : bx + bw], (x0, y0, x0 + bw, y0 + bh)

    def _segment_near(
        self,
        gray: np.ndarray,
        blob: np.ndarray,
        pred: np.ndarray,
        allowed_still: np.ndarray,
        *,
        colour: bool = True,
    ) -> tuple[np.ndarray, float, bool]:
        """Otsu segmentation seeded by the moving blob and the predicted shape; growth is
        kept to the moving pixels and ``allowed_still`` (still parts of a fish lie in its
        previous shape; Otsu growth elsewhere would reach static debris touching it)."""
        assert self._polarity is not None
        support = blob.astype(np.uint8) * np.uint8(255)
        seed = cv2.bitwise_or(support, pred)
        differs, self._differs = self._differs, None  # cut here, after the allowed growth
        mask, contrast = self._segment(gray, seed, self._polarity, support)
        self._differs = differs
        allowed = cv2.bitwise_or(cv2.dilate(support, _disc(1)), allowed_still)
        if colour and self._classes is not None and self._polarity == "dark":
            # A colour difference from the background is as good as a grey one (faint fins).
            allowed[self._classes == COLOUR_OBJECT] = 255
        if isinstance(differs, np.ndarray):  # tracking: the region's array (a box's function only acquires)
            allowed[~differs] = 0
        mask = cv2.bitwise_and(mask, allowed)
        big = largest_component(mask)
        if big is not None:
            mask = big.view(np.uint8) * np.uint8(255)
            if colour and self._classes is not None and self._polarity == "dark":
                # Hysteresis: weak, locally dark pixels connected to the fish (lobe tips
                # faded by 4:2:0 chroma subsampling); the shadow stays out (see constants).
                g = gray.astype(np.float32)
                loc = g - cv2.blur(g, (HYSTERESIS_WINDOW, HYSTERESIS_WINDOW))
                weak = (self._classes != 0) & (loc < -HYSTERESIS_DROP)
                if differs is not None:
                    weak &= differs
                cand = (mask > 0) | weak
                n, lab = cv2.connectedComponents(cand.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)
                mask = labels_touching(lab, mask > 0, n).view(np.uint8) * np.uint8(255)
        return mask, contrast, bool(blob.any())
