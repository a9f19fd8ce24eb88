"""Picture → silhouette mask → main contour (paper §III "Target Model Construction", §V).

The paper runs a Canny edge detector over the picture and takes the contour of the edge
image. Here that is one of three cues:

* a picture whose alpha channel actually separates an object from a transparent
  background (some pixels fully transparent) is segmented by its alpha alone;
* otherwise the Canny edge image (§V) is closed and filled from the picture border, and
  a plain-background colour test (the border's dominant colour) is added when the
  border is plain;

in every case holes are filled and the largest connected object is kept (with a warning
naming what was dropped when another object is comparable in size).

Coordinates are float64 pixels of the *stored* picture (x right, y down). A huge picture
is downscaled first; :attr:`Picture.scale` records the factor (stored = original × scale).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from ..errors import NoFishError, SourceError

#: File suffixes read as pictures (anything Pillow reads is accepted, these decide dispatch).
PICTURE_SUFFIXES: tuple[str, ...] = (
    ".png",
    ".jpg",
    ".jpeg",
    ".bmp",
    ".webp",
    ".tif",
    ".tiff",
    ".gif",
)
#: Default longest side (pixels) above which a picture is downscaled.
DEFAULT_MAX_SIZE = 2048

__all__ = [
    "PICTURE_SUFFIXES",
    "Picture",
    "PictureError",
    "Silhouette",
    "load_picture",
    "main_contour",
    "silhouette_mask",
    "extract_silhouette",
]


class PictureError(SourceError):
    """A picture cannot be read (missing, corrupt, not an image)."""


@dataclass(frozen=True, eq=False)
class Picture:
    """A picture as stored in a model.

    Attributes
    ----------
    image : (H, W, 4) uint8
        RGBA pixels after any downscaling (alpha 255 where the file had none).
    has_alpha : bool
        Whether the file carried an alpha channel.
    scale : float
        stored size / original size (1.0 unless the picture was downscaled).
    original_size : (int, int)
        The file's own (width, height) in pixels.
    path : str
    """

    image: np.ndarray
    has_alpha: bool
    scale: float
    original_size: tuple[int, int]
    path: str = ""

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        return int(self.image.shape[0])


@dataclass(frozen=True, eq=False)
class Silhouette:
    """The main object of a picture.

    Attributes
    ----------
    mask : (H, W) bool
        The kept object, holes filled.
    contour : (K, 2) float64
        Its outer boundary through boundary-pixel centres (x, y), not closed, K ≥ 3.
    method : str
        ``"alpha"``, ``"edges+colour"`` or ``"edges"``: which cue found it.
    notes : tuple of str
        Human-readable remarks (dropped objects, downscaling); each was also warned.
    """

    mask: np.ndarray
    contour: np.ndarray
    method: str
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def area(self) -> float:
        """Silhouette area in pixels² (count of mask pixels)."""
        return float(np.count_nonzero(self.mask))


def load_picture(path: str | os.PathLike[str], *, max_size: int = DEFAULT_MAX_SIZE) -> Picture:
    """Read a PNG/JPG/… picture as RGBA, downscaling it when its longest side exceeds ``max_size``.

    Parameters
    ----------
    path : path-like
    max_size : int, keyword-only
        Longest side in pixels kept as is; larger pictures are resized (area filter) and
        a warning says so.

    Raises
    ------
    PictureError
        Missing file, empty file, corrupt or non-image data.
    """
    p = Path(path)
    if not p.is_file():
        raise PictureError(f"picture {p}: file not found")
    if p.stat().st_size == 0:
        raise PictureError(f"picture {p}: the file is empty")
    try:
        with Image.open(p) as im:
            im.load()
            has_alpha = im.mode in ("RGBA", "LA", "PA") or (
                im.mode == "P" and "transparency" in im.info
            )
            rgba: np.ndarray = np.asarray(im.convert("RGBA"), dtype=np.uint8).copy()
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise PictureError(f"picture {p}: not a readable image ({type(exc).__name__})") from None
    h, w = rgba.shape[:2]
    if h < 8 or w < 8:
        raise PictureError(f"picture {p}: expected at least 8x8 pixels, got {w}x{h}")
    scale = 1.0
    if max(h, w) > max_size:
        scale = max_size / max(h, w)
        nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
        rgba = cv2.resize(rgba, (nw, nh), interpolation=cv2.INTER_AREA)
        scale = nw / w  # the factor actually applied along x (y differs by < 1 px)
        warnings.warn(
            f"picture {p.name}: {w}x{h} downscaled to {nw}x{nh} (factor {scale:.4f})",
            stacklevel=2,
        )
    return Picture(rgba, has_alpha, scale, (w, h), str(p))


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill every region not reachable from the border (mask: (H, W) uint8 0/255)."""
    h, w = mask.shape
    padded = np.zeros((h + 2, w + 2), np.uint8)
    padded[1:-1, 1:-1] = mask
    flood = padded.copy()
    ffmask = np.zeros((h + 4, w + 4), np.uint8)
    cv2.floodFill(flood, ffmask, (0, 0), 255)
    holes = cv2.bitwise_not(flood)[1:-1, 1:-1]
    return cv2.bitwise_or(mask, holes)


def _border_pixels(rgb: np.ndarray) -> np.ndarray:
    return np.concatenate([rgb[0], rgb[-1], rgb[:, 0], rgb[:, -1]]).astype(np.float64)


def silhouette_mask(
    image: np.ndarray,
    *,
    alpha_threshold: int = 128,
    colour_tolerance: float | None = None,
    canny: tuple[int, int] = (40, 120),
) -> tuple[np.ndarray, str]:
    """Foreground mask of a picture, holes filled (all objects, not just the main one).

    Parameters
    ----------
    image : (H, W, 3|4) uint8 RGB(A)
    alpha_threshold : int, keyword-only
        Alpha above which a pixel is foreground, when the alpha channel is informative
        (at least 1 % of pixels have alpha below it).
    colour_tolerance : float or None, keyword-only
        RGB distance from the border's colour beyond which a pixel is foreground, used
        when at least 90 % of the border lies within it (a plain background). None
        adapts it to the border's noise: 6 + 3 × its 95th-percentile distance, ≤ 40.
    canny : (low, high), keyword-only
        Hysteresis thresholds of the Canny edge detector (§V).

    Returns
    -------
    mask : (H, W) bool
    method : str
        ``"alpha"``, ``"edges+colour"`` or ``"edges"``.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        raise ValueError(f"image: expected (H, W, 3|4) uint8, got {img.shape} {img.dtype}")
    if img.shape[2] == 4:
        alpha = img[..., 3]
        if np.mean(alpha < alpha_threshold) >= 0.01:
            mask = (alpha >= alpha_threshold).astype(np.uint8) * 255
            return _fill_holes(mask) > 0, "alpha"
        rgb = img[..., :3]
    else:
        rgb = img
    # §V: "a Canny edge detector to generate an edge image in binary mask"; the edge
    # image is closed (dilated) so the outline has no gaps, filled from the border, and
    # eroded back by the same amount.
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    grey = cv2.GaussianBlur(grey, (5, 5), 1.0)
    edges = cv2.Canny(grey, canny[0], canny[1])
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    closed = cv2.dilate(edges, k)
    closed[[0, -1], :] = 0  # the flood fill starts outside; never seal the border
    closed[:, [0, -1]] = 0
    filled = _fill_holes(closed)
    edge_mask = cv2.erode(filled, k)
    method = "edges"
    border = _border_pixels(rgb)
    bg = np.median(border, axis=0)
    bdist = np.linalg.norm(border - bg, axis=1)
    tol = (
        float(colour_tolerance)
        if colour_tolerance is not None
        else min(40.0, 6.0 + 3.0 * float(np.percentile(bdist, 95)))
    )
    if np.mean(bdist <= tol) >= 0.9:
        dist = np.linalg.norm(rgb.astype(np.float64) - bg, axis=2)
        colour_mask = (dist > tol).astype(np.uint8) * 255
        # the filled Canny outline reaches about a pixel past the object's edge; where
        # the colour test is reliable it draws the rim, Canny adds faint inner parts
        edge_mask = cv2.bitwise_or(cv2.erode(edge_mask, np.ones((3, 3), np.uint8)), colour_mask)
        method = "edges+colour"
    # a closing seals notches where faint rims match the background; a 3x3 opening then
    # removes one-pixel bridges and specks (they break the contour)
    closed = cv2.morphologyEx(
        edge_mask, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))
    )
    opened = cv2.morphologyEx(closed, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    return _fill_holes(opened) > 0, method


def main_contour(
    mask: np.ndarray, *, name: str = "picture", comparable: float = 0.5
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Keep the largest object of ``mask``; return its filled mask, contour and notes.

    Parameters
    ----------
    mask : (H, W) bool
    name : str, keyword-only
        Used in messages.
    comparable : float, keyword-only
        Another object with at least this fraction of the kept one's area is reported.

    Returns
    -------
    kept : (H, W) bool
        The main object, holes filled.
    contour : (K, 2) float64
        Its outer boundary (x, y) through boundary-pixel centres, counter-clockwise on
        screen (y down), not closed.
    notes : list of str

    Raises
    ------
    NoFishError
        No object of at least 16 pixels.
    """
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    areas = np.array([cv2.contourArea(c) + 0.5 * cv2.arcLength(c, True) for c in contours])
    if len(contours) == 0 or areas.max() < 16:
        raise NoFishError(f"{name}: no object found (the picture is empty, blank or transparent)")
    order = np.argsort(-areas)
    best = contours[order[0]]
    notes: list[str] = []
    rivals = [i for i in order[1:] if areas[i] >= comparable * areas[order[0]]]
    if rivals:
        x, y, w, h = cv2.boundingRect(best)
        notes.append(
            f"{name}: {len(rivals) + 1} objects of comparable size; kept the largest "
            f"(bounding box x={x}, y={y}, {w}x{h} px)"
        )
    kept = np.zeros_like(m)
    cv2.drawContours(kept, [best], -1, 1, thickness=cv2.FILLED)
    contour = best[:, 0, :].astype(np.float64)
    return kept > 0, contour, notes


def extract_silhouette(picture: Picture, *, name: str | None = None) -> Silhouette:
    """Silhouette mask and main contour of ``picture`` (§V), warning about dropped objects.

    Raises
    ------
    NoFishError
        Empty, all-white, single-colour or fully transparent pictures.
    """
    label = name or (Path(picture.path).name if picture.path else "picture")
    mask, method = silhouette_mask(picture.image)
    kept, contour, notes = main_contour(mask, name=label)
    if len(contour) < 8:
        raise NoFishError(f"{label}: the main object is too small ({len(contour)} boundary pixels)")
    for n in notes:
        warnings.warn(n, stacklevel=2)
    return Silhouette(kept, contour, method, tuple(notes))
