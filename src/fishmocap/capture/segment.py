"""From a foreground mask to the fish's closed contour (paper §IV, first paragraphs).

"The salt and pepper noise is eliminated through a morphological opening operation on the
binary mask. Then we identify the connected components and remove the components whose
areas are too small" (§IV) — :func:`open_mask`, :func:`find_components`. "An adaptive
threshold image segmentation method [26] is employed to eliminate the noise caused by
shadow" (§IV) — :func:`otsu_threshold` (Otsu 1979) used by :func:`segment_object`, which
also recovers the parts of a fish that do not move (a mostly still fish, or one the
background has begun to absorb). :func:`mask_contour` gives the final closed contour.

All masks are ``(H, W) uint8`` with 0 / 255; coordinates are (x, y) pixels, x right, y down.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from ..errors import FishmocapError
from . import _kernels_pixel as P
from . import _kernels_segment as K

__all__ = [
    "COLOUR_BACKGROUND",
    "COLOUR_OBJECT",
    "COLOUR_SHADOW",
    "Component",
    "colour_classes",
    "differs_from_background",
    "dilate_near",
    "SegmentError",
    "estimate_polarity",
    "fill_holes",
    "find_components",
    "fish_likeness",
    "ShapeEvidence",
    "mask_contour",
    "open_mask",
    "otsu_threshold",
    "segment_object",
]

Polarity = Literal["dark", "bright"]


class SegmentError(FishmocapError, ValueError):
    """A segmentation option or input is invalid."""


@dataclass(frozen=True)
class Component:
    """One connected component of a foreground mask.

    Attributes
    ----------
    label : int
        Its label in the label image.
    area : int
        Pixels.
    bbox : (x, y, w, h) ints
        Bounding box in pixels.
    centroid : (2,) float
        (x, y) pixels.
    """

    label: int
    area: int
    bbox: tuple[int, int, int, int]
    centroid: np.ndarray


def _kernel(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def open_mask(mask: np.ndarray, *, radius: int = 1) -> np.ndarray:
    """Morphological opening (§IV: removes salt-and-pepper noise).

    Parameters
    ----------
    mask : (H, W) uint8 {0, 255}
    radius : int
        Radius of the elliptical structuring element, pixels (0: no opening).

    Returns
    -------
    (H, W) uint8 {0, 255}
    """
    if radius < 0:
        raise SegmentError(f"opening radius must be >= 0, got {radius}")
    if radius == 0:
        return mask.copy()
    return cv2.morphologyEx(mask, cv2.MORPH_OPEN, _kernel(radius))


def dilate_near(mask: np.ndarray, kernel: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """``cv2.dilate(mask, kernel)`` for a mask that is 0 outside ``box`` (x, y, w, h; it
    may reach past the mask's edges), computed on that box grown by the kernel only (the
    same pixels: dilation beyond the frame adds nothing, and 0 dilates to 0)."""
    h, w = mask.shape
    ky, kx = kernel.shape[0] // 2 + 1, kernel.shape[1] // 2 + 1
    x0, y0 = max(box[0] - kx, 0), max(box[1] - ky, 0)
    x1, y1 = min(box[0] + box[2] + kx, w), min(box[1] + box[3] + ky, h)
    out = np.zeros((h, w), np.uint8)
    if x0 < x1 and y0 < y1:
        out[y0:y1, x0:x1] = cv2.dilate(mask[y0:y1, x0:x1], kernel)
    return out


def find_components(mask: np.ndarray, *, min_area: int = 1) -> tuple[np.ndarray, list[Component]]:
    """8-connected components of ``mask`` with at least ``min_area`` pixels (§IV).

    Returns
    -------
    labels : (H, W) int32
        Label image (0 = background; small components keep their labels but are not listed).
    components : list of Component
        The salient components, largest first.
    """
    if min_area < 1:
        raise SegmentError(f"min_area must be >= 1 pixel, got {min_area}")
    n, labels, stats, cents = cv2.connectedComponentsWithStats(
        (mask > 0).astype(np.uint8), connectivity=8, ltype=cv2.CV_32S
    )
    comps = [
        Component(
            label=i,
            area=int(stats[i, cv2.CC_STAT_AREA]),
            bbox=(
                int(stats[i, cv2.CC_STAT_LEFT]),
                int(stats[i, cv2.CC_STAT_TOP]),
                int(stats[i, cv2.CC_STAT_WIDTH]),
                int(stats[i, cv2.CC_STAT_HEIGHT]),
            ),
            centroid=cents[i].astype(np.float64),
        )
        for i in range(1, n)
        if stats[i, cv2.CC_STAT_AREA] >= min_area
    ]
    comps.sort(key=lambda c: -c.area)
    return labels, comps


def otsu_threshold(values: np.ndarray) -> tuple[int, float]:
    """Otsu's threshold [26] of grey levels, and its separability.

    Parameters
    ----------
    values : (n,) uint8
        Grey levels.

    Returns
    -------
    t : int
        Threshold: the lower class is ``values <= t``.
    eta : float
        Otsu's separability measure σ_B² / σ_T² in [0, 1] ([26], Eq. 12): near 1 for two
        well-separated modes, about 0.64 for a single Gaussian.
    """
    v = np.asarray(values, dtype=np.uint8).ravel()
    if v.size == 0:
        return 0, 0.0
    hist = np.bincount(v, minlength=256).astype(np.float64)
    p = hist / v.size
    levels = np.arange(256, dtype=np.float64)
    omega = np.cumsum(p)  # [26] Eq. 6: zeroth-order cumulative moment
    mu = np.cumsum(p * levels)  # Eq. 7: first-order cumulative moment
    mu_t = mu[-1]
    sigma_t = float((p * (levels - mu_t) ** 2).sum())
    denom = omega * (1.0 - omega)
    with np.errstate(divide="ignore", invalid="ignore"):
        sigma_b = np.where(denom > 1e-12, (mu_t * omega - mu) ** 2 / denom, 0.0)  # Eq. 18
    best = float(sigma_b.max())
    # Eq. 19; with an empty gap between the modes the maximum is a plateau: take its middle.
    top = np.flatnonzero(sigma_b >= best * (1.0 - 1e-9))
    gaps = np.flatnonzero(np.diff(top) > 1)
    run = top[: gaps[0] + 1] if gaps.size else top
    t = int((run[0] + run[-1]) // 2)
    eta = float(sigma_b[t] / sigma_t) if sigma_t > 0 else 0.0
    return t, eta


def _median_u8(values: np.ndarray) -> float:
    """np.median of uint8 values from their histogram (no sort: a few times faster)."""
    n = int(values.size)
    c = np.cumsum(np.bincount(values.ravel(), minlength=256))
    k = (n - 1) // 2
    lo = int(np.searchsorted(c, k + 1))
    if n % 2:
        return float(lo)
    return 0.5 * (lo + int(np.searchsorted(c, k + 2)))


def largest_component(mask: np.ndarray) -> np.ndarray | None:
    """The largest 8-connected component of ``mask`` as a bool array (None if empty).

    ``connectedComponents`` and a histogram of the labels: several times faster than
    ``connectedComponentsWithStats``, whose centroids and boxes are not needed here.
    """
    n, labels = cv2.connectedComponents(mask.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    if n <= 1:
        return None
    if n == 2:
        return labels == 1
    areas = np.bincount(labels.ravel(), minlength=n)
    areas[0] = 0
    return labels == int(np.argmax(areas))


def labels_touching(labels: np.ndarray, where: np.ndarray, n: int) -> np.ndarray:
    """Bool mask of the components of ``labels`` (n labels, 0 = none) that have a pixel in
    ``where`` (a lookup table instead of ``np.isin``)."""
    lut = np.zeros(n, bool)
    lut[labels[where]] = True
    lut[0] = False
    return lut[labels]


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill the holes of a binary mask (regions of 0 not connected to the border)."""
    m = (mask > 0).astype(np.uint8)
    h, w = m.shape
    flood = np.zeros((h + 2, w + 2), np.uint8)
    flood[1:-1, 1:-1] = m
    ff_mask = np.zeros((h + 4, w + 4), np.uint8)
    cv2.floodFill(flood, ff_mask, (0, 0), 1)
    holes = flood[1:-1, 1:-1] == 0
    out = m.copy()
    out[holes] = 1
    return out * np.uint8(255)


def estimate_polarity(gray: np.ndarray, mask: np.ndarray, *, ring: int = 5) -> Polarity:
    """Whether the object in ``mask`` is darker or brighter than its surroundings.

    Compares the median grey level inside ``mask`` with that of a ``ring`` pixels wide band
    around it.
    """
    m = mask > 0
    if not m.any():
        raise SegmentError("estimate_polarity: the mask is empty")
    around = cv2.dilate(m.astype(np.uint8), _kernel(ring)) > 0
    band = around & ~m
    inner = _median_u8(gray[m])
    outer = _median_u8(gray[band]) if band.any() else _median_u8(gray)
    return "dark" if inner <= outer else "bright"


#: Classes of :func:`colour_classes`.
COLOUR_BACKGROUND, COLOUR_SHADOW, COLOUR_OBJECT = 0, 1, 2


def colour_classes(
    rgb: np.ndarray,
    background: np.ndarray,
    *,
    shadow_ratio: float = 0.62,
    chroma: float = 0.04,
    min_change: float = 0.05,
    unsure: np.ndarray | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Object / shadow / background per pixel from colour (Horprasert et al. 1999).

    Each pixel ``I`` is compared with the background's colour ``B``: its brightness
    distortion ``a = I·B / B·B`` and chromaticity distortion ``|I − aB| / |B|``. A cast
    shadow darkens every channel in proportion (``a < 1``, no chromaticity change), so a
    pixel is

    * **shadow** where it is darker by more than ``min_change`` but not below
      ``shadow_ratio`` of the background and keeps its colour (distortion ≤ ``chroma``);
    * **object** where it is darker than any shadow (``a < shadow_ratio``) or of another
      colour, whatever its brightness (translucent fins over the floor; an orange fish
      over a grey floor's dark patches, brighter than them);
    * **background** otherwise (brighter pixels of the floor's colour too, and brighter
      ones of another colour where ``unsure`` is non-zero: there the background may hold
      a resting fish, and the floor seen again is brighter and of another colour).

    Parameters
    ----------
    rgb, background : (H, W, 3) uint8
        The frame and the background's colour, same shape.

    Returns
    -------
    (H, W) uint8
        :data:`COLOUR_BACKGROUND`, :data:`COLOUR_SHADOW` or :data:`COLOUR_OBJECT`.
    """
    if rgb.shape != background.shape or rgb.ndim != 3 or rgb.shape[2] < 3:
        raise SegmentError(
            f"colour_classes: expected two (H, W, 3) images of one shape, got {rgb.shape} and "
            f"{background.shape}"
        )
    if out is None:
        out = np.empty(rgb.shape[:2], np.uint8)
    uns = unsure if unsure is not None else np.zeros((1, 1), np.uint8)
    P.colour_classes_kernel(
        rgb, background, float(shadow_ratio), float(chroma), float(min_change), uns, unsure is not None, out
    )
    return out


#: Defaults of :func:`differs_from_background`: grey levels (grey input), chromaticity
#: distortion and brightness ratio (colour input). Above sensor noise, a ±3 % flicker and
#: H.264's chroma noise; far below any fish's difference from the floor under it.
DIFFER_GREY = 12.0
DIFFER_CHROMA = 0.04
DIFFER_BRIGHTNESS = 0.08


def differs_from_background(
    gray: np.ndarray,
    reference: np.ndarray | None,
    rgb: np.ndarray | None = None,
    rgb_background: np.ndarray | None = None,
    *,
    grey: float = DIFFER_GREY,
    chroma: float = DIFFER_CHROMA,
    brightness: float = DIFFER_BRIGHTNESS,
) -> np.ndarray:
    """Pixels that differ from the background model: the only ones that may join a fish.

    With colour (``rgb`` and ``rgb_background``), a pixel differs when its chromaticity
    distortion ``|I - aB| / |B|`` exceeds ``chroma`` or its brightness distortion
    ``a = I·B / B·B`` leaves ``1 ± brightness`` (Horprasert et al. 1999, as
    :func:`colour_classes`): an orange fish over grey gravel differs everywhere, a dark
    patch of the floor, which the background holds too, nowhere, whatever their grey
    levels. Grey input: ``|gray - reference| > grey``. Neither given: every pixel.

    Returns
    -------
    (H, W) bool
    """
    if rgb is not None and rgb_background is not None:
        i = rgb[..., :3].astype(np.float32)
        b = rgb_background[..., :3].astype(np.float32)
        nb = (b * b).sum(axis=2) + np.float32(1.0)
        a = (i * b).sum(axis=2) / nb
        d = i - a[..., None] * b
        cd = (d * d).sum(axis=2) / nb
        return (cd > chroma * chroma) | (a < 1.0 - brightness) | (a > 1.0 + brightness)
    if reference is not None:
        return cv2.absdiff(gray, reference) > grey
    return np.ones(gray.shape, bool)


def _object_side(gray: np.ndarray, t: int, polarity: Polarity) -> np.ndarray:
    return (gray <= t) if polarity == "dark" else (gray > t)


def _bbox_of(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    pts = cv2.findNonZero(mask)
    if pts is None:
        return None
    x, y, w, h = cv2.boundingRect(pts)
    return x, y, w, h


def segment_object(
    gray: np.ndarray,
    seed: np.ndarray,
    *,
    polarity: Polarity,
    support: np.ndarray | None = None,
    ring: int = 4,
    max_growth: float = 30.0,
    shadow: bool | Literal["auto"] = "auto",
    shadow_eta: float = 0.85,
    classes: np.ndarray | None = None,
    background: np.ndarray | None = None,
    differs: np.ndarray | Callable[[int, int, int, int], np.ndarray] | None = None,
) -> tuple[np.ndarray, float]:
    """Otsu segmentation [26] of the object around ``seed`` (shadow removed, holes filled).

    1. Otsu's threshold over the grey levels of the seed dilated by ``ring`` pixels (the
       blob and a rim of background) separates object from background; the object is the
       ``polarity`` side. The object-side components that touch the seed are kept, so parts
       of a fish that did not move (and so are missing from the foreground mask) are
       recovered — unless that would grow it more than ``max_growth`` times (a textured
       background), in which case only the object side inside the dilated seed is kept.
       Foreground pixels of ``support`` on the object's side of the background level are
       added: faint parts (a larva's tail) that the background subtraction found but that
       fall on the background side of Otsu's threshold.
    2. Shadow (§IV): a second Otsu split inside the object. A cast shadow is a large,
       lighter-than-the-fish, darker-than-the-background part; when the split is clean
       (separability ≥ ``shadow_eta``, the lighter part ≥ 20 % of the object and lying at
       least a third of the way from the fish's grey level to the background's) the lighter
       part is dropped. ``shadow=True`` always drops it, ``False`` never.
    3. The largest component, holes filled; with ``differs``, cut to the pixels that
       differ from the background model (:func:`differs_from_background`) and its
       largest component again: whatever Otsu's grey split grows into (a floor's dark
       patch as dark as the fish), only what the background does not hold is the fish
       (``differs``: a full-frame bool array, or a callable ``(x0, y0, x1, y1)`` giving
       that crop of it, so a search computes it only where it looks).

    Parameters
    ----------
    gray : (H, W) uint8
    seed : (H, W) uint8 {0, 255}
        The tracked blob (foreground components and/or the fish's predicted mask).
    polarity : {"dark", "bright"}
        The fish relative to the background.
    support : (H, W) uint8 {0, 255}, optional
        The foreground pixels of the tracked blob (see step 1).
    classes : (H, W) uint8, optional
        :func:`colour_classes` of the frame (colour input, dark fish). Then the colour decides between
        fish and shadow: object-coloured pixels are added to the Otsu class (translucent
        fins, lighter than the body but not the floor's colour), shadow-coloured ones
        (the floor, proportionally darker) are removed from it, and the grey split of
        step 2 is not needed.
    background : (H, W) uint8, optional
        The background's grey levels (with ``classes``): shadow-coloured pixels are only
        dropped where the background is on the floor's side of Otsu's threshold (where it
        still holds a fish that was there while it was seeded, the Otsu class decides).

    Returns
    -------
    mask : (H, W) uint8 {0, 255}
        The object (empty if nothing of the object's polarity touches the seed).
    contrast : float
        |object median − background median| of the Otsu classes, grey levels.
    """
    if polarity not in ("dark", "bright"):
        raise SegmentError(f"polarity must be 'dark' or 'bright', got {polarity!r}")
    if shadow not in (True, False, "auto"):
        raise SegmentError(f"shadow must be True, False or 'auto', got {shadow!r}")
    h, w = gray.shape
    out = np.zeros((h, w), np.uint8)
    box = _bbox_of(seed)
    if box is None:
        return out, 0.0
    bx, by, bw, bh = box
    # Work in a crop around the seed (its size again on every side) for speed.
    pad = max(bw, bh) + ring + 2
    x0, y0 = max(bx - pad, 0), max(by - pad, 0)
    x1, y1 = min(bx + bw + pad, w), min(by + bh + pad, h)
    g = gray[y0:y1, x0:x1]
    s = (seed[y0:y1, x0:x1] > 0).astype(np.uint8)
    region = cv2.dilate(s, _kernel(ring)) > 0
    t, _ = otsu_threshold(g[region])
    obj = _object_side(g, t, polarity)
    vals_obj, vals_bg = g[region & obj], g[region & ~obj]
    if vals_obj.size == 0 or vals_bg.size == 0:
        return out, 0.0
    bg_level = _median_u8(vals_bg)
    contrast = abs(_median_u8(vals_obj) - bg_level)

    # Step 1: grow along the object side from the seed (only inside the crop).
    n, labels = cv2.connectedComponents(obj.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    grown = labels_touching(labels, (s > 0) & obj, n)
    if not grown.any():
        return out, contrast
    if grown.sum() > max_growth * max(int(s.sum()), 1):
        grown = obj & region
    if support is not None:
        # Faint moving parts: darker (brighter) than the background level by a few levels.
        delta = max(3.0, 0.1 * contrast)
        sup = support[y0:y1, x0:x1] > 0
        side = (g < bg_level - delta) if polarity == "dark" else (g > bg_level + delta)
        grown |= sup & side
    if classes is not None and polarity == "dark":
        cl = classes[y0:y1, x0:x1]
        grown |= cl == COLOUR_OBJECT
        drop = cl == COLOUR_SHADOW
        if background is not None:
            drop &= background[y0:y1, x0:x1] > t
        grown &= ~drop
    m = grown.astype(np.uint8) * np.uint8(255)

    # Step 2: the shadow split (§IV, [26]).
    if shadow is not False and (classes is None or polarity != "dark"):
        inside = g[m > 0]
        t2, eta2 = otsu_threshold(inside)
        fish_side = _object_side(g, t2, polarity) & (m > 0)
        n_fish = int(fish_side.sum())
        n_light = int((m > 0).sum()) - n_fish
        drop = shadow is True
        if shadow == "auto" and n_fish > 0 and n_light > 0:
            fish_level = _median_u8(g[fish_side])
            light_level = _median_u8(g[(m > 0) & ~fish_side])
            drop = (
                eta2 >= shadow_eta
                and n_light >= 0.2 * (n_fish + n_light)
                and abs(light_level - fish_level) >= abs(bg_level - fish_level) / 3.0
            )
        if drop and n_fish > 0:
            m = fish_side.astype(np.uint8) * np.uint8(255)

    # Step 3: the largest component, holes filled.
    big = largest_component(m)
    if big is None:
        return out, contrast
    m = fill_holes(big.view(np.uint8))
    if differs is not None:
        keep = differs(x0, y0, x1, y1) if callable(differs) else differs[y0:y1, x0:x1]
        m[~keep] = 0
        big = largest_component(m)
        if big is None:
            return out, contrast
        m = big.view(np.uint8) * np.uint8(255)
    out[y0:y1, x0:x1] = m
    return out, contrast


@dataclass(frozen=True)
class ShapeEvidence:
    """How fish-like a region is (see :func:`fish_likeness`).

    Attributes
    ----------
    score : float
        In [0, 1]: ``elongation`` and ``solidity`` evidence multiplied (halved where the
        region touches the frame's border: a drain, a wall, a fish half out of view); it
        ranks candidates (a fish 0.6–1, a lens of ripples or a bubble 0.5 or less).
    support : float
        As ``score`` with a looser elongation scale (counting fully from 2.5) and no border
        penalty: whether the region can be a fish at all (a stout 2:1 fish 0.4, a disc or
        noise 0).
    elongation : float
        Length over width: the larger of ``area / (2 r)²`` (``r`` the largest inscribed
        radius; bend-invariant) and ``0.63 F² / area`` (``F`` the longest chord; a larva's
        thin tail behind a big head), about 0.8 × the axis ratio for an ellipse (a disc
        0.8, a fish 3–6);
        counts fully from 4 (``(elongation - 1.5) / 2.5``, clipped).
    solidity : float
        Area over its convex hull's (a fish 0.55–0.85 even curled, a ring or a spray of
        droplets much less).
    area : int
        Pixels.
    """

    score: float
    support: float
    elongation: float
    solidity: float
    area: int


def fish_likeness(mask: np.ndarray, *, at_border: bool | None = None) -> ShapeEvidence:
    """Shape evidence that ``mask`` (``(H, W)`` {0, 255}, one region) is a fish: elongated
    (a head and a tail, whatever the bend) and compact (no ring, spray or ragged floor
    patch). Used to pick the fish among moving objects and to refuse noise. ``at_border``:
    whether the region touches the frame's border (None: ``mask``'s own border; pass it
    for a crop)."""
    pts = cv2.findNonZero(mask)
    if pts is None:
        return ShapeEvidence(0.0, 0.0, 0.0, 0.0, 0)
    x, y, w, h = cv2.boundingRect(pts)
    m = np.zeros((h + 2, w + 2), np.uint8)
    m[1:-1, 1:-1] = mask[y : y + h, x : x + w] > 0
    area = int(m.sum())
    r = float(cv2.distanceTransform(m, cv2.DIST_L2, 3).max())
    hull = cv2.convexHull(pts)
    hp = hull[:, 0, :].astype(np.float64)
    feret = float(np.sqrt(((hp[:, None, :] - hp[None, :, :]) ** 2).sum(axis=2).max())) + 1.0
    # Length over width two ways, on one scale for an ellipse: from the widest point (a
    # curled body keeps it) and from the longest chord (a big-headed larva keeps that).
    el_chord = 0.63 * feret * feret / max(area, 1)
    elong = max(area / max(4.0 * r * r, 1.0), el_chord)
    solidity = area / max(float(cv2.contourArea(hull)), 1.0)
    e = float(np.clip((elong - 1.5) / 2.5, 0.0, 1.0))
    # A long, thin, waving body fills little of its hull (a trout's S: 0.37), a ring or a
    # spray too, but they are not long along their longest chord: relax the solidity
    # needed with the chord's elongation only.
    s0 = 0.35 - 0.25 * float(np.clip((el_chord - 4.0) / 6.0, 0.0, 1.0))
    s = float(np.clip((solidity - s0) / 0.3, 0.0, 1.0))
    score = e * s
    support = float(np.clip((elong - 1.0) / 1.5, 0.0, 1.0)) * s
    H, W = mask.shape
    if at_border is None:
        at_border = x == 0 or y == 0 or x + w == W or y + h == H
    if at_border:
        score *= 0.5  # ranking only: a fish entering the view is still a fish
    return ShapeEvidence(score, support, float(elong), float(min(solidity, 1.0)), area)


def mask_contour(mask: np.ndarray) -> np.ndarray | None:
    """The outer contour of the largest region of ``mask``.

    Returns
    -------
    (K, 2) float64 or None
        Closed contour, (x, y) pixels, every boundary pixel (``CHAIN_APPROX_NONE``), the
        first point not repeated at the end; None when the mask is empty or too small.
    """
    contours, _ = cv2.findContours((mask > 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    c = max(contours, key=cv2.contourArea)
    if len(c) < 3:
        return None
    return c[:, 0, :].astype(np.float64)


# ------------------------------------------------------------ the tracked frame, fused
#
# The tracker's per-frame work (components of the foreground near the fish, Otsu, growth,
# colour, holes, the allowed-growth cut and the hysteresis) in the numba kernels of
# ``_kernels_segment`` (one per step, named there), a few passes over the crop around the
# fish: the steps and order of :func:`segment_object` followed by
# ``FishTracker._segment_near``.


def tracked_blob(fg: np.ndarray, gate: np.ndarray, min_area: int) -> tuple[np.ndarray, int, int]:
    """The salient (>= ``min_area``) 8-connected components of ``fg`` with a pixel in
    ``gate``: (blob 0/255, number of salient components, blob pixels). One numba pass."""
    h, w = fg.shape
    blob = np.empty((h, w), np.uint8)
    qy = np.empty(h * w, np.int32)
    qx = np.empty(h * w, np.int32)
    n_sal, n_blob = K.blob_kernel(fg, gate, int(min_area), blob, qy, qx)
    return blob, int(n_sal), int(n_blob)


def segment_tracked(
    gray: np.ndarray,
    seed: np.ndarray,
    support: np.ndarray,
    still: np.ndarray,
    gate: np.ndarray,
    *,
    polarity: Polarity,
    ring: int = 4,
    max_growth: float = 30.0,
    rgb: np.ndarray | None = None,
    rgb_background: np.ndarray | None = None,
    background: np.ndarray | None = None,
    reference: np.ndarray | None = None,
    unsure: np.ndarray | None = None,
    differ: tuple[float, float, float] = (DIFFER_GREY, DIFFER_CHROMA, DIFFER_BRIGHTNESS),
    colour_allowed: bool = True,
    hysteresis: tuple[float, int] = (6.0, 7),
    shadow_ratio: float = 0.62,
    chroma: float = 0.04,
    min_change: float = 0.05,
) -> tuple[np.ndarray, dict]:
    """:func:`segment_object` (no grey shadow split) and the tracker's cut in one pass.

    The mask is Otsu's object class grown from ``seed`` (as :func:`segment_object`, with
    the colour classes of ``rgb`` against ``rgb_background`` when given, dark fish), its
    largest component, holes filled, cut to the allowed growth (``support`` dilated by
    one pixel, ``still``, and with ``colour_allowed`` object-coloured pixels), its largest
    component, then (colour, ``colour_allowed``) the hysteresis: pixels darker than the
    background's colour and by ``hysteresis[0]`` grey levels than the mean of their
    ``hysteresis[1]`` square, connected to the fish, join it. Every pixel of the result
    differs from the background model (:func:`differs_from_background` with the
    thresholds ``differ`` = (grey, chroma, brightness): the colour test where ``rgb``,
    ``rgb_background`` and ``background`` are given, whatever the polarity, else the grey
    one against ``reference``), except where ``unsure`` is non-zero (the background is
    not known there: Otsu's class decides).

    Returns
    -------
    mask : (H, W) uint8 {0, 255}
    stats : dict
        ``area``, ``box`` (x, y, w, h) or None, ``centroid`` (x, y) or None, ``contrast``,
        ``in_gate`` (mask pixels in ``gate``), ``blob_shadow`` (``support`` pixels of the
        shadow colour).
    """
    h, w = gray.shape
    out = np.zeros((h, w), np.uint8)
    pts = cv2.findNonZero(seed)
    if pts is None:
        return out, dict(area=0, box=None, centroid=None, contrast=0.0, in_gate=0, blob_shadow=0)
    bx, by, bw, bh = cv2.boundingRect(pts)
    pad = max(bw, bh) + ring + 2
    box = K.Box(max(bx - pad, 0), max(by - pad, 0), min(bx + bw + pad, w), min(by + bh + pad, h))
    # The seed dilated by the ring, only where it can be read: the seed's box and the
    # ring around it (every seed pixel is in the box, so this is the full dilation there).
    rbox = K.Box(max(bx - ring, 0), max(by - ring, 0), min(bx + bw + ring, w), min(by + bh + ring, h))
    region = np.zeros((h, w), np.uint8)
    region[rbox.y0 : rbox.y1, rbox.x0 : rbox.x1] = cv2.dilate(
        seed[rbox.y0 : rbox.y1, rbox.x0 : rbox.x1], _kernel(ring)
    )
    dummy3 = np.zeros((1, 1, 3), np.uint8)
    dummy2 = np.zeros((1, 1), np.uint8)
    use_cls = rgb is not None and rgb_background is not None and background is not None
    c_rgb, c_bgc, c_bgg = (rgb, rgb_background, background) if use_cls else (dummy3, dummy3, dummy2)
    assert c_rgb is not None and c_bgc is not None and c_bgg is not None
    crop = K.Crop(
        g=gray,
        rgb=c_rgb,
        bgc=c_bgc,
        bgg=c_bgg,
        ref=reference if reference is not None else dummy2,
        unsure=unsure if unsure is not None else np.zeros((h, w), np.uint8),
        seed=seed,
        region=region,
        sup=support,
        still=still,
        gate=gate,
    )
    tests = K.Tests(
        dark=polarity == "dark",
        use_cls=use_cls,
        use_ref=reference is not None,
        shadow_ratio=float(shadow_ratio),
        c2=float(chroma) ** 2,
        min_change=float(min_change),
        d_lo=float(differ[0]),
        dc2=float(differ[1]) ** 2,
        m_lo=float(differ[2]),
    )
    boxes = (box, K.Box(bx, by, bx + bw, by + bh), rbox)
    hyst = (float(hysteresis[0]), int(hysteresis[1]))
    st = K.tracked_mask(crop, tests, out, boxes, float(max_growth), bool(colour_allowed), hyst)
    area = int(st.area)
    box_out = None
    cen = None
    if area:
        box_out = (int(st.box.x0), int(st.box.y0), int(st.box.x1 - st.box.x0), int(st.box.y1 - st.box.y0))
        cen = np.array([st.sum_x / area, st.sum_y / area])
    return out, dict(
        area=area,
        box=box_out,
        centroid=cen,
        contrast=float(st.contrast),
        in_gate=int(st.in_gate),
        blob_shadow=int(st.blob_shadow),
    )
