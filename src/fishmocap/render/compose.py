"""Side-by-side layouts like the paper's Fig. 6: the captured video beside the animation."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numba
import numpy as np

from ..errors import FishmocapError
from ..motion import FishPose
from .overlay import draw_overlay

__all__ = ["ComposeError", "compose_capture", "over_background", "side_by_side"]

#: captions used when exactly two panels are given and no captions are passed
DEFAULT_CAPTIONS = ("capture", "retargeted")


class ComposeError(FishmocapError):
    """Panels that cannot be laid out (wrong type, empty, mismatched captions)."""


def _check_panel(img: Any, name: str) -> np.ndarray:
    arr = np.asarray(img)
    if arr.dtype != np.uint8 or arr.size == 0:
        raise ComposeError(f"{name}: expected a uint8 image, got {arr.dtype} {arr.shape}")
    if arr.ndim != 2 and (arr.ndim != 3 or arr.shape[2] not in (3, 4)):
        raise ComposeError(f"{name}: expected (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
    return arr


@numba.njit(cache=True, nogil=True, inline="always")
def _div255(v):  # pragma: no cover - compiled
    # round(v / 255) for 0 <= v <= 65025, exactly (checked for every v by a test)
    t = v + 128
    return (t + (t >> 8)) >> 8


@numba.njit(cache=True, nogil=True)
def _over_kernel(src, bg, dst):  # pragma: no cover - compiled
    # straight-alpha "over" in integers, exactly rounded: (c·a + bg·(255 − a)) / 255
    b0, b1, b2 = np.int32(bg[0]), np.int32(bg[1]), np.int32(bg[2])
    for y in range(src.shape[0]):
        for x in range(src.shape[1]):
            a = np.int32(src[y, x, 3])
            if a == 255:  # most pixels of a render: a plain copy
                dst[y, x, 0] = src[y, x, 0]
                dst[y, x, 1] = src[y, x, 1]
                dst[y, x, 2] = src[y, x, 2]
                continue
            ia = 255 - a
            dst[y, x, 0] = _div255(np.int32(src[y, x, 0]) * a + b0 * ia)
            dst[y, x, 1] = _div255(np.int32(src[y, x, 1]) * a + b1 * ia)
            dst[y, x, 2] = _div255(np.int32(src[y, x, 2]) * a + b2 * ia)


def over_background(
    rgba: np.ndarray, background: Sequence[int] | np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """Straight-alpha RGBA uint8 (H, W, 4) over a solid RGB colour → RGB uint8 (H, W, 3).

    One pass, integer arithmetic, exactly rounded; opaque pixels are copied, transparent
    ones get the colour. ``out`` may be any (H, W, 3) uint8 array, e.g. a view into a
    larger image (rows need not be contiguous).
    """
    if out is None:
        out = np.empty(rgba.shape[:2] + (3,), np.uint8)
    _over_kernel(rgba, np.asarray(background, dtype=np.uint8).reshape(3), out)
    return out


def _put_rgb(src: np.ndarray, bg: np.ndarray, dst: np.ndarray) -> None:
    """Write a grey / RGB / RGBA panel of dst's size as RGB into ``dst`` (a view)."""
    if src.ndim == 2:
        cv2.cvtColor(src, cv2.COLOR_GRAY2RGB, dst=dst)
    elif src.shape[2] == 3:
        dst[...] = src
    else:
        _over_kernel(src, bg, dst)


def _as_rgb(img: np.ndarray, bg: np.ndarray) -> np.ndarray:
    """A checked panel as RGB at its own size (RGBA composited over ``bg``)."""
    if img.ndim == 3 and img.shape[2] == 3:
        return img
    out = np.empty(img.shape[:2] + (3,), np.uint8)
    _put_rgb(img, bg, out)
    return out


def _caption(img: np.ndarray, text: str) -> None:
    """Small white text on a dark translucent box in the top-left corner (in place)."""
    h = img.shape[0]
    scale = max(0.35, h / 900.0)
    thick = max(1, int(round(scale * 1.6)))
    font = cv2.FONT_HERSHEY_SIMPLEX
    (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    pad = max(3, int(round(4 * scale)))
    x1, y1 = min(img.shape[1], tw + 3 * pad), min(h, th + base + 2 * pad)
    box = img[:y1, :x1].astype(np.float32)
    img[:y1, :x1] = (box * 0.45).astype(np.uint8)
    cv2.putText(img, text, (pad + pad // 2, pad + th), font, scale, (255, 255, 255), thick, cv2.LINE_AA)


def side_by_side(
    *panels: np.ndarray,
    captions: Sequence[str | None] | None = None,
    height: int | None = None,
    gap: int = 8,
    background: tuple[int, int, int] = (255, 255, 255),
) -> np.ndarray:
    """Lay images out in a row at a common height, with small captions.

    Parameters
    ----------
    *panels : (H_i, W_i[, 3|4]) uint8
        The images, left to right (e.g. the source frame with its capture overlay, then
        the rendered model). RGBA panels are composited over ``background``.
    captions : sequence of str or None, optional
        One per panel (None or '' for none). Default: ``('capture', 'retargeted')`` for
        two panels, no captions otherwise.
    height : int, optional
        Common panel height in pixels (default: the first panel's). Panels keep their
        aspect ratio.
    gap : int
        Pixels of background between panels.
    background : (r, g, b) int 0..255
        Colour of the gaps, the padding and behind transparent pixels.

    Returns
    -------
    (H, W, 3) uint8
        With H and W even (padded at the right/bottom), ready for H.264.
    """
    if not panels:
        raise ComposeError("side_by_side: expected at least one image")
    bg = np.asarray(background, dtype=np.uint8).reshape(3)
    if captions is None:
        captions = DEFAULT_CAPTIONS if len(panels) == 2 else [None] * len(panels)
    if len(captions) != len(panels):
        raise ComposeError(f"captions: expected {len(panels)}, got {len(captions)}")
    arrs = [_check_panel(p, f"panel {i}") for i, p in enumerate(panels)]
    target_h = int(height) if height is not None else arrs[0].shape[0]
    if target_h < 1:
        raise ComposeError(f"height: expected a positive pixel count, got {height!r}")
    widths = [max(1, int(round(a.shape[1] * target_h / a.shape[0]))) for a in arrs]
    gap = max(0, int(gap))
    total_w = sum(widths) + gap * (len(arrs) - 1)
    out_w, out_h = total_w + total_w % 2, target_h + target_h % 2
    out = np.empty((out_h, out_w, 3), np.uint8)
    # only what no panel covers gets the background: gaps, right and bottom padding
    out[target_h:] = bg
    x = 0
    for img, new_w, cap in zip(arrs, widths, captions, strict=True):
        dst = out[:target_h, x : x + new_w]
        h, w = img.shape[:2]
        if (new_w, target_h) == (w, h):
            _put_rgb(img, bg, dst)  # straight into the output, no intermediate copy
        else:  # composite at the panel's own size, then scale into place (as before)
            interp = cv2.INTER_AREA if target_h < h else cv2.INTER_LINEAR
            cv2.resize(_as_rgb(img, bg), (new_w, target_h), dst=dst, interpolation=interp)
        if cap:
            _caption(dst, str(cap))
        x += new_w
        end = x + gap if x < total_w else out_w
        out[:target_h, x:end] = bg
        x += gap
    return out


def compose_capture(
    source: np.ndarray,
    pose: FishPose | None,
    rendered: np.ndarray,
    **kwargs: Any,
) -> np.ndarray:
    """Fig. 6 style frame: ``source`` with the capture overlay of ``pose``, beside ``rendered``.

    ``pose`` is a :class:`~fishmocap.motion.FishPose` or None (untracked frame); the
    keyword arguments go to :func:`side_by_side`.
    """
    return side_by_side(draw_overlay(source, pose), rendered, **kwargs)
