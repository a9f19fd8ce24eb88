"""The capture overlay (paper Fig. 2): what the feature extractor found, drawn on the frame.

Drawn, bottom to top: the smoothed (elliptic-Fourier) contour, the raw contour, the dense
medial axis (red, as in Fig. 2), an ``m_dir`` arrow from the centre, the ``up_axis`` /
``low_axis`` samples, and every Table I point (head, tail, l_fin, r_fin, jun_tl, jun_tr,
jun_bl, jun_br) in its own colour (:data:`COLORS`) with a small label. Lines are
anti-aliased with sub-pixel positions; widths, markers and text scale with the fish's
length so the overlay reads on a 148x70 crop and on a 1920x1080 frame alike. A frame
without a pose gets a "not tracked" banner.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..motion import FishPose

__all__ = ["COLORS", "LABELS", "draw_overlay"]

#: RGB colour of each drawn element (points use Table I names).
COLORS: dict[str, tuple[int, int, int]] = {
    "contour": (170, 170, 170),
    "smooth_contour": (0, 230, 118),
    "medial_axis": (255, 32, 32),
    "up_axis": (255, 196, 0),
    "low_axis": (255, 120, 0),
    "center": (255, 255, 255),
    "m_dir": (255, 255, 255),
    "head": (255, 0, 255),
    "tail": (0, 120, 255),
    "l_fin": (0, 200, 0),
    "r_fin": (255, 60, 60),
    "jun_tl": (0, 255, 255),
    "jun_tr": (255, 255, 0),
    "jun_bl": (160, 110, 255),
    "jun_br": (255, 140, 200),
    "banner": (200, 30, 30),
}
#: Text drawn beside each labelled point (the ``jun_`` prefix is dropped to save room).
LABELS: dict[str, str] = {
    "center": "center",
    "head": "head",
    "tail": "tail",
    "l_fin": "l_fin",
    "r_fin": "r_fin",
    "jun_tl": "tl",
    "jun_tr": "tr",
    "jun_bl": "bl",
    "jun_br": "br",
}
_TABLE_POINTS = ("head", "tail", "l_fin", "r_fin", "jun_tl", "jun_tr", "jun_bl", "jun_br")
_SHIFT = 4  # cv2 fixed-point bits: positions to 1/16 px
_ONE = 1 << _SHIFT
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_OUTLINE = (0, 0, 0)


def _fx(p: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(p, dtype=np.float64) * _ONE).astype(np.int32)


def _pt(p: np.ndarray) -> tuple[int, int]:
    q = _fx(p)
    return int(q[0]), int(q[1])


def _as_rgb(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        got = image.dtype if isinstance(image, np.ndarray) else type(image).__name__
        raise ValueError(f"draw_overlay: image: expected a uint8 array, got {got}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.ndim == 3 and image.shape[2] == 3:
        return image.copy()
    if image.ndim == 3 and image.shape[2] == 4:
        return np.ascontiguousarray(image[:, :, :3])
    raise ValueError(
        f"draw_overlay: image: expected (H, W), (H, W, 3) or (H, W, 4), got {image.shape}"
    )


class _Style:
    """Sizes in output pixels, proportional to the fish's length ``L``."""

    def __init__(self, fish_len: float, image_shape: tuple[int, ...]) -> None:
        limit = max(min(image_shape[:2]), 1)
        L = max(fish_len, 8.0)
        self.line = max(1, round(L / 220))
        self.thin = max(1, round(L / 500))
        self.marker = float(np.clip(L / 60, 2.0, limit / 12))
        self.sample = max(1.2, 0.45 * self.marker)
        self.font = float(np.clip(L / 600, 0.3, 1.2))
        self.text = max(1, round(self.font * 1.5))
        self.edge = 1 if self.font < 0.5 else 2  # dark outline around text
        self.arrow = 0.3 * L


def _circle(
    img: np.ndarray, p: np.ndarray, radius: float, color: tuple[int, int, int], edge: int
) -> None:
    c, r = _pt(p), max(1, round(radius * _ONE))
    cv2.circle(img, c, r + edge * _ONE, _OUTLINE, -1, cv2.LINE_AA, _SHIFT)
    cv2.circle(img, c, r, color, -1, cv2.LINE_AA, _SHIFT)


def _polyline(
    img: np.ndarray, pts: np.ndarray, color: tuple[int, int, int], thickness: int, *, closed: bool
) -> None:
    if len(pts) >= 2:
        cv2.polylines(
            img, [_fx(pts).reshape(-1, 1, 2)], closed, color, thickness, cv2.LINE_AA, _SHIFT
        )


# Where each label goes, in the fish's frame: (forward along m_dir, toward the fish's left).
_LABEL_SIDE: dict[str, tuple[float, float]] = {
    "head": (1.0, 0.0),
    "tail": (-1.0, 0.0),
    "l_fin": (0.3, 1.0),
    "r_fin": (0.3, -1.0),
    "jun_tl": (1.0, 0.6),
    "jun_tr": (1.0, -0.6),
    "jun_bl": (-1.0, 0.6),
    "jun_br": (-1.0, -0.6),
    "center": (0.0, -1.0),
}


_Box = tuple[float, float, float, float]  # x0, y0, x1, y1


def _overlaps(a: _Box, b: _Box) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _label(
    img: np.ndarray,
    text: str,
    p: np.ndarray,
    away: np.ndarray,
    color: tuple[int, int, int],
    st: _Style,
    taken: list[_Box],
) -> bool:
    """Put ``text`` beside ``p``, toward unit vector ``away`` or another free side.

    A side is free when the text stays inside the image and clear of every box in
    ``taken`` (markers, earlier labels); the label is skipped when no side is free, so
    a small fish gets fewer labels rather than a smudge. Returns whether it was drawn.
    """
    (tw, th), base = cv2.getTextSize(text, _FONT, st.font, st.text)
    h, w = img.shape[:2]
    gap = st.marker + 1 + st.text
    half = np.array([tw / 2, (th + base) / 2])
    perp = np.array([away[1], -away[0]])
    diag1, diag2 = (away + perp) / math.sqrt(2), (away - perp) / math.sqrt(2)
    for d in (away, diag1, diag2, perp, -perp, -away):
        reach = gap + float(np.abs(d) @ half)  # box centre far enough to clear the marker
        cx, cy = p + d * reach
        box = (cx - half[0], cy - half[1], cx + half[0], cy + half[1])
        inside = box[0] >= 0 and box[1] >= 0 and box[2] < w and box[3] < h
        if inside and not any(_overlaps(box, b) for b in taken):
            taken.append(box)
            org = (int(round(box[0])), int(round(box[1] + th)))
            cv2.putText(img, text, org, _FONT, st.font, _OUTLINE, st.text + st.edge, cv2.LINE_AA)
            cv2.putText(img, text, org, _FONT, st.font, color, st.text, cv2.LINE_AA)
            return True
    return False


def _banner(img: np.ndarray, text: str) -> None:
    h, w = img.shape[:2]
    font = float(np.clip(w / 700, 0.3, 1.5))
    thick = max(1, round(font * 1.8))
    (tw, th), base = cv2.getTextSize(text, _FONT, font, thick)
    while tw > w - 4 and font > 0.2:  # very narrow frames: shrink until it fits
        font *= 0.85
        thick = max(1, round(font * 1.8))
        (tw, th), base = cv2.getTextSize(text, _FONT, font, thick)
    band = min(h, th + base + 2 * max(2, th // 3))
    overlay = img[:band].copy()
    overlay[:] = COLORS["banner"]
    cv2.addWeighted(overlay, 0.75, img[:band], 0.25, 0, dst=img[:band])
    y = (band + th) // 2
    cv2.putText(img, text, ((w - tw) // 2, y), _FONT, font, (255, 255, 255), thick, cv2.LINE_AA)


def draw_overlay(
    image: np.ndarray,
    pose: FishPose | None,
    *,
    label: bool = True,
    scale: float = 1.0,
    contour: bool = True,
    smooth_contour: bool = True,
    medial_axis: bool = True,
    axis_samples: bool = True,
    text: str | None = None,
    banner: str = "not tracked",
) -> np.ndarray:
    """Draw the Fig. 2 capture overlay of ``pose`` on a copy of ``image``.

    Parameters
    ----------
    image : (H, W, 3) or (H, W, 4) or (H, W) uint8
        The source frame, RGB (RGBA loses its alpha, grey becomes RGB). Not modified.
    pose : FishPose or None
        In the image's pixels (x right, y down). None draws the "not tracked" banner.
    label : bool
        Write the Table I names beside the points.
    scale : float
        Output size factor (the frame is resized, coordinates follow): e.g. 4 to read
        the labels on a 148x70 crop.
    contour, smooth_contour, medial_axis, axis_samples : bool
        Which layers to draw. ``smooth_contour`` / ``medial_axis`` need the pose to carry
        them; without a dense ``medial_axis`` the polyline head → up_axis → centre →
        low_axis → tail is drawn instead.
    text : str, optional
        A caption in the top-left corner (e.g. the frame number).
    banner : str
        The text shown when ``pose`` is None.

    Returns
    -------
    (round(H*scale), round(W*scale), 3) uint8
        RGB.

    Raises
    ------
    ValueError
        ``image`` is not a uint8 image, or ``scale`` is not positive.
    """
    img = _as_rgb(image)
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"draw_overlay: scale: expected a positive number, got {scale!r}")
    if scale != 1.0:
        h, w = img.shape[:2]
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        img = cv2.resize(img, size, interpolation=cv2.INTER_LINEAR if scale > 1 else cv2.INTER_AREA)
        if pose is not None:
            pose = pose.scaled(scale)
    img = np.ascontiguousarray(img)
    if pose is None:
        _banner(img, banner)
    else:
        _draw_pose(
            img, pose, label=label, layers=(contour, smooth_contour, medial_axis, axis_samples)
        )
    if text:
        st = _Style(0.0, img.shape)
        font = float(np.clip(img.shape[1] / 900, 0.3, 1.2))
        (_, th), _ = cv2.getTextSize(text, _FONT, font, 1)
        y = th + 4 + (0 if pose is not None else img.shape[0] // 8)
        cv2.putText(img, text, (4, y), _FONT, font, _OUTLINE, st.text + st.edge, cv2.LINE_AA)
        cv2.putText(img, text, (4, y), _FONT, font, (255, 255, 255), st.text, cv2.LINE_AA)
    return img


def _draw_pose(
    img: np.ndarray, pose: FishPose, *, label: bool, layers: tuple[bool, bool, bool, bool]
) -> None:
    show_contour, show_smooth, show_medial, show_samples = layers
    extent = np.ptp(pose.contour, axis=0)
    st = _Style(float(max(extent.max(), np.linalg.norm(pose.head - pose.tail))), img.shape)
    if show_smooth and pose.smooth_contour is not None:
        _polyline(img, pose.smooth_contour, COLORS["smooth_contour"], st.line, closed=True)
    if show_contour:  # thin, over the smooth one, so both stay visible where they meet
        _polyline(img, pose.contour, COLORS["contour"], st.thin, closed=True)
    if show_medial:
        axis = pose.medial_axis
        if axis is None:  # the sampled axis, head to tail
            axis = np.vstack([pose.head, pose.up_axis[::-1], pose.center, pose.low_axis, pose.tail])
        _polyline(img, axis, COLORS["medial_axis"], st.line, closed=False)
    # centre and the m_dir arrow (Table I: centre, major direction toward the head)
    tip = pose.center + pose.m_dir * st.arrow
    cv2.arrowedLine(
        img, _pt(pose.center), _pt(tip), _OUTLINE, st.line + 2, cv2.LINE_AA, _SHIFT, 0.3
    )
    cv2.arrowedLine(
        img, _pt(pose.center), _pt(tip), COLORS["m_dir"], st.line, cv2.LINE_AA, _SHIFT, 0.3
    )
    if show_samples:  # on top of the arrow, which runs along the up_axis
        for p in pose.up_axis:
            _circle(img, p, st.sample, COLORS["up_axis"], 1)
        for p in pose.low_axis:
            _circle(img, p, st.sample, COLORS["low_axis"], 1)
    left = np.array([pose.m_dir[1], -pose.m_dir[0]])  # the fish's left (ARCHITECTURE.md)
    if label:  # labels first, markers on top so a label never hides a point
        r, rs = st.marker + 1, st.sample + 1
        taken: list[_Box] = [
            (p[0] - r, p[1] - r, p[0] + r, p[1] + r)
            for p in (pose.point(n) for n in ("center", *_TABLE_POINTS))
        ]
        if show_samples:  # keep the axis samples readable too
            taken += [
                (p[0] - rs, p[1] - rs, p[0] + rs, p[1] + rs)
                for p in (*pose.up_axis, *pose.low_axis)
            ]
        for name in (*_TABLE_POINTS, "center"):  # by priority when room is short
            fwd, side = _LABEL_SIDE[name]
            away = fwd * pose.m_dir + side * left
            _label(
                img, LABELS[name], pose.point(name), away / np.hypot(*away), COLORS[name], st, taken
            )
    _circle(img, pose.center, st.marker, COLORS["center"], 1)
    for name in _TABLE_POINTS:
        _circle(img, pose.point(name), st.marker, COLORS[name], 1)
