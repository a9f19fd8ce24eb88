"""Side-by-side layouts like the paper's Fig. 6: the captured video beside the animation."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from ..errors import FishmocapError

__all__ = ["ComposeError", "compose_capture", "side_by_side"]

#: captions used when exactly two panels are given and no captions are passed
DEFAULT_CAPTIONS = ("capture", "retargeted")


class ComposeError(FishmocapError):
    """Panels that cannot be laid out (wrong type, empty, mismatched captions)."""


def _as_rgb(img: Any, name: str, background: np.ndarray) -> np.ndarray:
    arr = np.asarray(img)
    if arr.dtype != np.uint8 or arr.size == 0:
        raise ComposeError(f"{name}: expected a uint8 image, got {arr.dtype} {arr.shape}")
    if arr.ndim == 2:
        return np.repeat(arr[:, :, None], 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise ComposeError(f"{name}: expected (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
    if arr.shape[2] == 3:
        return arr
    a = arr[:, :, 3:4].astype(np.float32) / 255.0  # straight alpha over the background
    out = arr[:, :, :3].astype(np.float32) * a + background.astype(np.float32) * (1.0 - a)
    return (out + 0.5).astype(np.uint8)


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
    cv2.putText(
        img, text, (pad + pad // 2, pad + th), font, scale, (255, 255, 255), thick, cv2.LINE_AA
    )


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
    rgb = [_as_rgb(p, f"panel {i}", bg) for i, p in enumerate(panels)]
    target_h = int(height) if height is not None else rgb[0].shape[0]
    if target_h < 1:
        raise ComposeError(f"height: expected a positive pixel count, got {height!r}")
    scaled = []
    for img, cap in zip(rgb, captions, strict=True):
        h, w = img.shape[:2]
        new_w = max(1, int(round(w * target_h / h)))
        if (new_w, target_h) != (w, h):
            interp = cv2.INTER_AREA if target_h < h else cv2.INTER_LINEAR
            img = cv2.resize(img, (new_w, target_h), interpolation=interp)
        else:
            img = img.copy()
        if cap:
            _caption(img, str(cap))
        scaled.append(img)
    gap = max(0, int(gap))
    total_w = sum(s.shape[1] for s in scaled) + gap * (len(scaled) - 1)
    out_w, out_h = total_w + total_w % 2, target_h + target_h % 2
    out = np.empty((out_h, out_w, 3), np.uint8)
    out[:] = bg
    x = 0
    for s in scaled:
        out[:target_h, x : x + s.shape[1]] = s
        x += s.shape[1] + gap
    return out


def compose_capture(
    source: np.ndarray,
    pose: Any,
    rendered: np.ndarray,
    **kwargs: Any,
) -> np.ndarray:
    """Fig. 6 style frame: ``source`` with the capture overlay of ``pose``, beside ``rendered``.

    ``pose`` is a :class:`~fishmocap.motion.FishPose` or None (untracked frame); the
    keyword arguments go to :func:`side_by_side`.
    """
    from .overlay import draw_overlay

    return side_by_side(draw_overlay(source, pose), rendered, **kwargs)
