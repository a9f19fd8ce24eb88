"""Contour → :class:`~fishmocap.motion.FishPose`: the feature extraction of paper §IV A–D.

The one feature extractor of the project: video frames (``capture.pipeline``) and target
pictures / 3D snapshots (``target.build``) both call :func:`extract_features`.

Steps (each cited next to its code):

A. global motion: PCA of the region inside the contour → barycentre (the centre is its
   projection on the medial axis); ``m_dir``, the heading, from the centre to the head;
B. head and tail: farthest point from the barycentre, head in the opposite half, forked
   caudal fin → tail = midpoint of the two tips; orientation from ``prev_m_dir`` or shape;
C. medial axis: Eq. 1 on the elliptic-Fourier smoothed contour (Eqs. 2–6), centre moved
   onto it, ``up_axis`` / ``low_axis`` sampled uniformly by arc length;
D. fins: on each side, the contour point farthest from the medial axis; junctions by Fig. 4.

Where the paper leaves a choice open, the choice made here is documented at its code:
polygon area moments instead of pixel counts (A), the shape cue for head vs tail (B),
arc-length matching in Eq. 1 (C), the fin search zone, the junction tie-break and the
junction of a fin whose edge bows outward (D), and the caudal fork from the convex hull (B).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import cv2
import numpy as np

from ..errors import FeatureError
from ..motion import L_NUM, U_NUM, FishPose
from ._kernels_axis import (  # §IV A, C (numba)
    _at_len,
    _at_lengths,
    _axis_kernel,
    _contour_arc,
    _cumlen_k,
    _pca_kernel,
    _project_kernel,
    _resample_k,
    _samples,
)
from ._kernels_ends import (  # §IV B, D (numba)
    _ANGLE_TOL_PX,
    _JUNCTION_REACH,
    _body_end,
    _far_points,
    _fin_k,
    _fork_kernel,
    _hull_depth_k,
    _junction_k,
    _local_centre_k,
    _shape_score_k,
    _walk_end,
)
from .efd import _smooth_kernel
from .ends import IMAGE_STRONG, Ends, decide_ends
from .tailtrace import end_contrast, grey_crop, trace_tail

__all__ = ["Extracted", "extract_features", "extract_pose", "MIN_CONTOUR_POINTS"]

#: Fewer contour points than this cannot describe a fish with fins.
MIN_CONTOUR_POINTS = 20

# §IV B — where the paper is silent. Fractions of the medial-axis length L or perimeter T.
_LOCAL_CENTRE = 0.045  # an end's local centre: this×T of arc either side (≈ 0.1 L)
_FORK_WEIGHT = 0.4  # a fork at one end only adds this to the score toward "that is the tail"
_HEADING_BACK = 0.3  # heading at an end: from the axis point this×L back to the end
# §IV D
_FIN_ZONE = (0.0, 0.6)  # video default: pectoral fin tips lie in the front 60 % of the axis
_PEDUNCLE_SEARCH = (0.5, 0.97)  # fin_zone="body": the caudal peduncle is searched here (×L)
_PEDUNCLE_BINS = 48  # ... as the narrowest of this many slices of the axis
_FIN_OUTSIDE = 0.01  # fin_zone="body": a fin point lies this×L outside the smooth contour
_AXIS_QUERY_POINTS = 64  # the axis is resampled to this many points for distance queries
_JUNCTION_NOTCH = 0.006  # Fig. 4: a notch between fin and body is at least this×L deep
# A fin shows in the outline when its tip stands this×L farther from the axis than the
# smooth body (Eqs. 2-6, which cut a fin off) beside it; the generator's fins 2-11 %, a
# backlit trout's hidden pectoral fins -0.6-1.1 % (the outline's pixel steps).
_FIN_SHOWS = 0.015
_HIDDEN_BASE = 0.08  # a hidden fin's base: this×L of the outline around its tip (Fig. 4's S)
# §IV B with the grey image (``image=``) and the previous head (``prev_head=``)
_SNOUT_ARC = (0.1, 0.16)  # the snout: the midline of pairs this×T either side of the head ...
_SNOUT_AXIS = (0.12, 0.3)  # ... or the medial axis over these fractions of L (from the head)
_SNOUT_HEAD = 0.2  # ... or the outline's mean over the head (this×L) and the trunk (below)
_SNOUT_TRUNK = (0.25, 0.45)
_SNOUT_BAND = 0.08  # ... its front: the outline within this×L of that line, farthest along it
_SNOUT_MOVE = 0.2  # ... kept when within this×L of the far-point head
_SNOUT_OFF = 0.03  # ... sought when the far point lies this×L or more off that line
_END_ZONE = (0.02, 0.22)  # an end's contrast: the axis (and ±1/3 of its width) over these ×L
# ... when the more contrasted end stands out by at least this many grey levels (a larva's
# head by 60-130): ends within the noise of the background say nothing, whatever their
# ratio (a curled larva cut by the segmentation: 8 against 0, the head put on the tail).
_IMAGE_MIN = 10.0
_PREV_HEAD_RATIO = 0.5  # an end this much nearer the previous head than the other is the head
_PREV_HEAD_NEAR = 0.35  # ... and within this×L of it
_CURLED = 0.6  # head-tail chord below this×L: the shape is no evidence against continuity
_TRAVEL_MIN = 0.05  # the body's travel (``travel=``) counts when it moved this×L (ends.py)
_CONF_HEAD_JUMP = 0.3  # the head more than _PREV_HEAD_NEAR×L from the previous head
_TRACE_MIN_POINTS = 3  # a traced tail shorter than this many px is noise
#: The faint tail is followed up to this×L beyond the silhouette for a larva-like fish (its head
#: far darker or brighter than its tail end: the silhouette may stop half way along), ...
TRACE_REACH = 1.2
#: ... and this×L for others (a fish's caudal fin, faint at its edge: a splash's rim beyond).
TRACE_REACH_BODY = 0.8


# ----------------------------------------------------------------------------- helpers
def _validate(contour: Any) -> np.ndarray:
    try:
        c = np.array(contour, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FeatureError(f"contour: expected a (K, 2) float array, got {type(contour).__name__}") from exc
    if c.ndim == 3 and c.shape[1:] == (1, 2):  # OpenCV's (K, 1, 2) contour layout
        c = c[:, 0, :]
    if c.ndim != 2 or c.shape[1] != 2:
        raise FeatureError(f"contour: expected a (K, 2) array, got shape {c.shape}")
    if c.shape[0] < MIN_CONTOUR_POINTS:
        raise FeatureError(f"contour: expected at least {MIN_CONTOUR_POINTS} points, got {c.shape[0]}")
    if not np.all(np.isfinite(c)):
        raise FeatureError("contour: contains non-finite coordinates")
    return c


# ----------------------------------------------------------------------------- kernels
def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 0.0 else np.array([1.0, 0.0])


def _peduncle(dist: np.ndarray, along: np.ndarray, left: np.ndarray, length: float) -> float:
    """Arc length along the axis of the caudal peduncle: the narrowest slice of the rear.

    ``dist`` / ``along`` are every contour point's distance from the axis and its
    projection's arc length, ``left`` marks one side. The width of a slice is the sum of
    the two sides' largest distances in it (their outline envelope), so a fin in the
    slice counts as width and the caudal lobes, which project onto the axis's end, lie
    beyond the minimum.
    """
    lo, hi = (f * length for f in _PEDUNCLE_SEARCH)
    edges = np.linspace(lo, hi, _PEDUNCLE_BINS + 1)
    b = np.digitize(along, edges) - 1
    ok = (b >= 0) & (b < _PEDUNCLE_BINS)
    env = np.full((2, _PEDUNCLE_BINS), np.nan)
    for k, m in enumerate((left, ~left)):
        sel = ok & m
        if np.any(sel):
            acc = np.full(_PEDUNCLE_BINS, -np.inf)
            np.maximum.at(acc, b[sel], dist[sel])
            env[k] = np.where(np.isfinite(acc), acc, np.nan)
    width = env.sum(axis=0)
    if not np.any(np.isfinite(width)):
        return hi
    i = int(np.nanargmin(width))
    return float(0.5 * (edges[i] + edges[i + 1]))


def _outside(c: np.ndarray, smooth: np.ndarray) -> np.ndarray:
    """(K,) distance of each contour point outside the smooth contour (0 inside it)."""
    poly = np.ascontiguousarray(smooth, dtype=np.float32).reshape(-1, 1, 2)
    d = np.array([cv2.pointPolygonTest(poly, (float(x), float(y)), True) for x, y in c])
    return np.maximum(-d, 0.0)


def _snout(
    c: np.ndarray,
    s: np.ndarray,
    total: float,
    length: float,
    h: int,
    head: np.ndarray,
    poly: np.ndarray | None = None,
    cum: np.ndarray | None = None,
) -> tuple[int, np.ndarray]:
    """§IV B, where the paper is silent: the head on the snout at the midline.

    The farthest point of a blunt head is one of its corners (it sits where the outline's
    pixel steps put it, a few % of the body length off the midline). The midline near the
    head is found from the outline's two sides: the midpoints of the pairs of points
    ``_SNOUT_ARC`` of the perimeter either side of the head (Eq. 1 locally, which stays on
    the midline of a symmetric head wherever on its cap the pairs start). The snout is
    where the line through them leaves the outline.
    Returns (the contour index nearest that point, the point); ``h`` and ``head`` when
    they are on that line already (a pointed or evenly rounded snout) or the line finds
    no crossing near them.
    """
    if poly is not None:
        # The midline near the head: from the mean of the outline over the trunk to the
        # mean over the head (both sides alike: a larva's two eyes, whichever of them the
        # far point is on), not the axis, which runs from that far point.
        _, _, along = _project_kernel(c, poly, cum)
        fr = along <= _SNOUT_HEAD * length
        bk = (along >= _SNOUT_TRUNK[0] * length) & (along <= _SNOUT_TRUNK[1] * length)
        if np.count_nonzero(fr) >= 3 and np.count_nonzero(bk) >= 3:
            m1, m2 = c[fr].mean(axis=0), c[bk].mean(axis=0)
        else:
            m1 = np.array(_at_len(poly, cum, _SNOUT_AXIS[0] * length))
            m2 = np.array(_at_len(poly, cum, _SNOUT_AXIS[1] * length))
    else:
        m1 = np.array(_local_centre_k(c, s, total, h, _SNOUT_ARC[0] * total))
        m2 = np.array(_local_centre_k(c, s, total, h, _SNOUT_ARC[1] * total))
    d = m1 - m2
    n = float(np.hypot(*d))
    if not n > 0.0:
        return h, head
    d /= n
    off = head - m1
    if abs(float(off[0] * d[1] - off[1] * d[0])) < _SNOUT_OFF * length:
        return h, head
    # The front of the head along that line (of a larva's two eyes, the notch between
    # them is no snout): the outline near the head projected onto it.
    arc = np.abs(s - s[h])
    arc = np.minimum(arc, total - arc)
    rel = c - m1
    along = rel @ d
    side = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])
    near = (arc <= _SNOUT_ARC[1] * total) & (side <= _SNOUT_BAND * length)
    if not np.any(near):
        return h, head
    hit = m1 + float(along[near].max()) * d
    if float(np.hypot(*(hit - head))) > _SNOUT_MOVE * length:
        return h, head
    i = int(np.argmin(np.hypot(c[:, 0] - hit[0], c[:, 1] - hit[1])))
    return i, hit


def _end_points(
    poly: np.ndarray, cum: np.ndarray, width: np.ndarray, frac: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of the two ends of the body for :func:`~.tailtrace.end_contrast`:
    the axis over ``_END_ZONE``×L from each end, and beside it at ±1/3 of the body's
    half-width. Returns (points at the start of ``poly``, points at its end)."""
    length = float(cum[-1])
    f = np.linspace(_END_ZONE[0], _END_ZONE[1], 8)
    ff = np.concatenate([f, 1.0 - f])
    w = ff * length
    pts = _at_lengths(poly, cum, w)
    tang = _at_lengths(poly, cum, np.minimum(w + 1.0, length)) - pts
    tang /= np.maximum(np.hypot(tang[:, 0], tang[:, 1]), 1e-9)[:, None]
    off = (np.interp(ff, frac, width) / 6.0)[:, None] * np.c_[-tang[:, 1], tang[:, 0]]
    both = (pts, pts + off, pts - off)
    return np.vstack([b[:8] for b in both]), np.vstack([b[8:] for b in both])


def _first_beyond(a: np.ndarray, limit: float, sign: float) -> int:
    """Position of the first ``a`` beyond ``limit`` (above it for ``sign`` > 0, below for
    < 0), or ``len(a)``."""
    over = np.flatnonzero(sign * (a - limit) > 0.0)
    return int(over[0]) if over.size else len(a)


def _faint_tail(
    gray: np.ndarray,
    background: np.ndarray | None,
    poly: np.ndarray,
    cum: np.ndarray,
    width: np.ndarray,
    polarity: float,
    contour: np.ndarray | None = None,
    *,
    reach: float = 0.8,
) -> np.ndarray | None:
    """(N, 2) points of the faint tail beyond the silhouette's tail end ``poly[-1]``, in
    order, or None when the image shows no tail there.

    The trace (:func:`~.tailtrace.trace_tail`) is run on the frame's difference from
    ``background`` (the floor's texture gone: a faint tail stands out of the sensor noise
    alone) and on the frame itself (for a fish the background holds, resting there while
    the seed was taken); the one reaching farther is kept.
    """
    length = float(cum[-1])
    half = 0.5 * float(np.median(width[-max(3, len(width) // 10) :])) if len(width) else 1.0
    tail = poly[-1]
    out_dir = _unit(tail - np.array(_at_len(poly, cum, max(length - 0.08 * length, 0.0))))
    # the crop where the trace can go: ahead of the tail end, bending by up to ~45°
    reach_t = reach * length
    ahead = np.array([tail, tail + reach_t * out_dir])
    best = np.empty((0, 2))
    for bg in (None,) if background is None else (background, None):
        tcrop = grey_crop(gray, ahead, 0.45 * reach_t + 8.0, tail[None, :], polarity=polarity, background=bg)
        if tcrop is None:
            continue
        more = trace_tail(
            tcrop, tail, out_dir, axis_length=length, half_width=half, max_fraction=reach, outline=contour
        )
        if len(more) > len(best):
            best = more
    if len(best) and contour is not None:
        # a tail beyond the silhouette does not run back into it (along a line drawn on the
        # fish, or its own edge): the trace ends where it enters the outline
        poly_c = np.ascontiguousarray(contour, dtype=np.float32).reshape(-1, 1, 2)
        inside = [cv2.pointPolygonTest(poly_c, (float(x), float(y)), True) > 1.0 for x, y in best]
        if any(inside):
            best = best[: inside.index(True)]
    return best if len(best) >= _TRACE_MIN_POINTS else None


def _hidden_fin(
    c: np.ndarray,
    side: np.ndarray,
    qi: int,
    dist: np.ndarray,
    along: np.ndarray,
    s_dist: np.ndarray,
    s_along: np.ndarray,
    zone: tuple[float, float],
    length: float,
) -> tuple[int, int, int] | None:
    """§IV D for a fin that does not show in the outline, where the paper is silent.

    ``side`` holds one side's contour indices from head to tail, ``qi`` the paper's fin
    tip (farthest from the axis) among them; ``dist``/``along`` and ``s_dist``/``s_along``
    every contour / smooth-contour point's distance from the medial axis and arc length
    along it (the smooth contour has the raw one's indices), ``zone`` the fin zone (px).
    Returns None when the tip stands ``_FIN_SHOWS``×L or more out of the smooth body
    (the fin shows: Fig. 4 as the paper has it); else the contour indices of
    (tip, front junction, rear junction): the tip nearest, along the axis, to where the
    smooth side is widest in the zone (the farthest outline point wanders over the
    flat of the body from one frame to the next), the junctions ``_HIDDEN_BASE``/2 × L
    ahead of and behind it.
    """
    a_s, d_s = s_along[side], s_dist[side]
    order = np.argsort(a_s, kind="stable")
    if float(dist[qi]) - float(np.interp(along[qi], a_s[order], d_s[order])) >= _FIN_SHOWS * length:
        return None
    a_side = along[side]
    inz = (a_s >= zone[0]) & (a_s <= zone[1])
    if not np.any(inz) or not np.any((a_side >= zone[0]) & (a_side <= zone[1])):
        return None
    widest = float(a_s[inz][int(np.argmax(d_s[inz]))])
    half = 0.5 * _HIDDEN_BASE * length

    def nearest(a: float) -> int:
        return int(side[int(np.argmin(np.abs(a_side - a)))])

    return nearest(widest), nearest(widest - half), nearest(widest + half)


class Extracted(NamedTuple):
    """:func:`extract_pose`'s result: the pose and how its head/tail was decided."""

    pose: FishPose
    ends: Ends


# ----------------------------------------------------------------------------- public
def extract_features(
    contour: np.ndarray,
    *,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
    harmonics: int = 5,
    prev_m_dir: np.ndarray | None = None,
    fin_zone: tuple[float, float] | str = _FIN_ZONE,
    body_end: bool = True,
    image: np.ndarray | None = None,
    prev_head: np.ndarray | None = None,
    background: np.ndarray | None = None,
    held: bool = False,
    travel: np.ndarray | None = None,
) -> FishPose:
    """Every Table I attribute of a fish from its closed contour (§IV A–D):
    :func:`extract_pose`'s pose (the parameters are its)."""
    return extract_pose(
        contour,
        u_num=u_num,
        l_num=l_num,
        harmonics=harmonics,
        prev_m_dir=prev_m_dir,
        fin_zone=fin_zone,
        body_end=body_end,
        image=image,
        prev_head=prev_head,
        background=background,
        held=held,
        travel=travel,
    ).pose


def extract_pose(
    contour: np.ndarray,
    *,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
    harmonics: int = 5,
    prev_m_dir: np.ndarray | None = None,
    fin_zone: tuple[float, float] | str = _FIN_ZONE,
    body_end: bool = True,
    image: np.ndarray | None = None,
    prev_head: np.ndarray | None = None,
    background: np.ndarray | None = None,
    held: bool = False,
    travel: np.ndarray | None = None,
) -> Extracted:
    """Every Table I attribute of a fish from its closed contour (§IV A–D), and how its
    head and tail were told apart.

    Parameters
    ----------
    contour : (K, 2) float array
        Closed outline, (x, y) pixels (x right, y down), the last point not repeated,
        either orientation (clockwise or counter-clockwise), K >= 20.
    u_num, l_num : int
        Number of medial-axis samples from the centre toward the head / the tail (>= 1).
    harmonics : int
        ``S``, the elliptic Fourier harmonics of the smooth contour (Eqs. 2–6).
    prev_m_dir : (2,) float array, optional
        The previous frame's ``m_dir``. When given, it decides which end is the head
        (§IV A: orientations of consecutive frames stay within π/2) unless the shape says
        otherwise with strong evidence; when absent, the shape decides.
    fin_zone : (start, end) fractions of the medial axis from the head, or ``"body"``
        Where the fin tips (§IV D) are searched. The default, the front 60 %, is where a
        top view shows the pectoral fins (behind it a wide caudal fin would win).
        ``"body"``: from the head to the caudal peduncle (the narrowest slice of the rear
        half), for pictures whose fins are anywhere along the body, such as the dorsal
        and ventral fins of a cartoon fish seen from the side.
    body_end : bool
        Top views (video): an end candidate whose cap is thin (a pectoral fin tip beside
        the snout on a sharply bent body) gives way to a thicker tip near it
        (:func:`_body_end`). Off for side-view pictures: there a big dorsal fin has the
        thick cap and an open mouth makes the snout look thin (the bundled cartoon fish).
    image : (H, W) uint8, optional
        The grey frame the contour was found in (same pixels). It adds two cues the
        outline cannot give (:mod:`~fishmocap.capture.tailtrace`): which end stands out
        more from the background (a larva's head, eyes and all, against its faint tail:
        decides head vs tail when clear, whatever the body's curl), and the faint tail
        beyond the silhouette, followed as a ridge of the grey image to its tip (the
        tail point and the medial axis then run on to it; an unforked tail only).
    prev_head : (2,) float, optional
        The previous frame's head. An end clearly nearer to it is the head (continuity of
        position, which holds through a C-bend where ``m_dir`` turns over), unless the
        grey image says otherwise decisively (:func:`decide_ends`).
    held : bool
        The silhouette was cut back from something it touches (the tracker's merged
        frames). Beyond the cut the grey image is that thing, so the faint tail is traced
        there only for a larva-like fish (one end far more contrasted than the other, as
        for the head-vs-tail cue above): on the tracktor clip, frame 182, the trace ran
        along a splash's rim and put the adult fish's tail 83 % BL off, while a larva's
        C-start, merged with its own motion, keeps its traced tail.
    travel : (2,) float, optional
        The body's recent displacement (its centre now minus a few frames ago, pixels): a
        fish swims head first, so it backs an image score against continuity, or decides
        when there is no continuity.

    Returns
    -------
    Extracted
        ``pose``: a FishPose with ``contour`` (the input), ``smooth_contour`` (K, 2) and
        ``medial_axis`` (M, 2, dense, head → tail); ``ends``: the head/tail decision
        (:class:`Ends`), whose ``confidence`` is also lowered when the head lies more
        than ``_PREV_HEAD_NEAR``×L from ``prev_head`` (it cannot jump so far in a frame).

    Raises
    ------
    FeatureError
        For fewer than 20 points, non-finite coordinates, zero area, or a contour whose
        head and tail cannot be told apart.
    """
    u_num, l_num, harmonics = int(u_num), int(l_num), int(harmonics)
    if u_num < 1 or l_num < 1 or harmonics < 1:
        raise ValueError(
            f"u_num, l_num, harmonics: expected integers >= 1, got {u_num}, {l_num}, {harmonics}"
        )
    zone_frac: tuple[float, float] | None = None
    if isinstance(fin_zone, str):
        if fin_zone != "body":
            raise ValueError(f"fin_zone: expected (start, end) fractions or 'body', got {fin_zone!r}")
    else:
        try:
            z0, z1 = (float(f) for f in fin_zone)
        except (TypeError, ValueError):
            raise ValueError(
                f"fin_zone: expected (start, end) fractions or 'body', got {fin_zone!r}"
            ) from None
        if not 0.0 <= z0 < z1 <= 1.0:
            raise ValueError(f"fin_zone: expected 0 <= start < end <= 1, got {fin_zone!r}")
        zone_frac = (z0, z1)
    c = np.ascontiguousarray(_validate(contour))
    k = len(c)
    s_px, total_px = _contour_arc(c)  # along the outline as segmented
    a2, bx, by, theta = _pca_kernel(c)  # §IV A
    area = 0.5 * float(a2)
    if not abs(area) > 1e-6 * total_px * total_px:
        raise FeatureError(f"contour: encloses (almost) zero area ({abs(area):.3g} px²)")
    bary = np.array([bx, by])
    v = np.array([math.cos(theta), math.sin(theta)])
    prev: np.ndarray | None = None
    if prev_m_dir is not None:
        prev = np.asarray(prev_m_dir, dtype=np.float64).reshape(-1)
        if prev.shape != (2,) or not np.all(np.isfinite(prev)) or not np.hypot(*prev) > 0.0:
            raise ValueError(f"prev_m_dir: expected a finite non-zero (2,) vector, got {prev_m_dir!r}")
    ph: np.ndarray | None = None
    if prev_head is not None:
        ph = np.asarray(prev_head, dtype=np.float64).reshape(-1)
        if ph.shape != (2,) or not np.all(np.isfinite(ph)):
            raise ValueError(f"prev_head: expected a finite (2,) point, got {prev_head!r}")
    tr: np.ndarray | None = None
    if travel is not None:
        tr = np.asarray(travel, dtype=np.float64).reshape(-1)
        if tr.shape != (2,) or not np.all(np.isfinite(tr)):
            raise ValueError(f"travel: expected a finite (2,) vector, got {travel!r}")
    gray: np.ndarray | None = None
    bgimg: np.ndarray | None = None
    if image is not None:
        gray = np.asarray(image)
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(
                f"image: expected an (H, W) uint8 grey image, got {getattr(image, 'shape', '?')} "
                f"{getattr(image, 'dtype', type(image).__name__)}"
            )
        if background is not None:
            bgimg = np.asarray(background)
            if bgimg.shape != gray.shape or bgimg.dtype != np.uint8:
                raise ValueError(
                    f"background: expected a {gray.shape[1]}x{gray.shape[0]} uint8 grey image as "
                    f"image, got {getattr(background, 'shape', '?')} "
                    f"{getattr(background, 'dtype', type(background).__name__)}"
                )

    smooth = _smooth_kernel(c, harmonics)  # §IV C, Eqs. 2–6 (c is valid, total > 0)

    # Which part of the outline lies opposite which (the far points' halves, the caudal
    # fork's window, the tail half round from the head) is measured along the smooth
    # contour, point for point (``s_sm``): translucent fins segmented as their rays make a
    # comb of the outline, whose teeth can double its length (seed 731 of the default
    # scene: 1,000 px against 460), and by the comb's own arc length the caudal fin's two
    # lobes lie half the outline apart (both "ends" then on the tail) and the fork's window
    # reaches a pectoral fin. The local steps (walking an end to its tip, an end's cap, the
    # snout) stay on the outline as segmented (``s``): the smooth contour cuts a fin or a
    # curled tail short, and a fin's tip would look like a thick cap there.
    # (Top views only, ``body_end``: a picture's outline is drawn, not segmented.)
    s, total = s_px, total_px
    s_sm, total_sm = _contour_arc(smooth) if body_end else (s, total)

    # §IV B: tail candidate = farthest from the barycentre, head = farthest in the other
    # half (the half of equal arc length not centred on the tail).
    ia, ib = _far_points(c, s_sm, total_sm, bx, by)
    if ia == ib:
        raise FeatureError("contour: head and tail cannot be told apart")

    # Walk each end to the tip seen from a local centre on its own midline (the far points
    # from the barycentre can be well off a bent fish's tips), then look for caudal forks.
    reach = _LOCAL_CENTRE * total
    ia, ib = _walk_end(c, s, total, ia, reach), _walk_end(c, s, total, ib, reach)
    # A pectoral fin tip beside the snout is no body end (a caudal fork's lobes stay: the
    # fork test below takes the tail between them); the head-tail chord stands in for L.
    chord = float(np.hypot(*(c[ia] - c[ib])))
    if body_end:
        ea, eb = (
            e
            if _fork_kernel(c, s_sm, total_sm, e, chord, bx, by).axial
            else _body_end(c, s, total, e, bx, by, reach)
            for e in (ia, ib)
        )
        if ea == eb != ia and eb != ib:
            # Curled into a C, both far points can lie on the tail's loop, and both give way
            # to the one thick tip (the head): it takes the place of the nearer one (along
            # the contour), the farther one stays the other end.
            def arc(i: int) -> float:
                d = abs(float(s[i] - s[ea]))
                return min(d, total - d)

            ea, eb = (ea, ib) if arc(ia) <= arc(ib) else (ia, eb)
        ia, ib = ea, eb
    if ia == ib:
        raise FeatureError("contour: head and tail cannot be told apart")
    if ph is not None:
        # Curled into a C, the far points can both lie on the tail's loop: when neither is
        # near the previous head, the tip nearest to it is the head's end (it kept the
        # place of the previous head; a tail does not jump there in one frame), and the
        # tail's the tip half the perimeter round from it.
        near_lim = _PREV_HEAD_NEAR * 0.5 * total  # half the perimeter: about L
        if min(np.hypot(*(c[ia] - ph)), np.hypot(*(c[ib] - ph))) > near_lim:
            j = int(np.argmin(np.hypot(c[:, 0] - ph[0], c[:, 1] - ph[1])))
            j = _walk_end(c, s, total, j, reach)
            if np.hypot(*(c[j] - ph)) < near_lim:
                # the tail tip of a thin body: half the perimeter round from the head
                half = (s_sm[j] + 0.5 * total_sm) % total_sm
                other = _walk_end(c, s, total, int(np.argmin(np.abs(s_sm - half))), reach)
                arc = min(abs(s_sm[other] - s_sm[j]), total_sm - abs(s_sm[other] - s_sm[j]))
                if arc > 0.25 * total_sm:
                    ia, ib = j, other
    poly, cum, width, frac, ok = _axis_kernel(smooth, ia, ib, c[ia], c[ib])
    if not ok:
        raise FeatureError("contour: head and tail coincide")
    length = float(cum[-1])
    back = _HEADING_BACK * length
    base_a = np.array(_at_len(poly, cum, back))
    base_b = np.array(_at_len(poly, cum, length - back))
    out_a, out_b = _unit(c[ia] - base_a), _unit(c[ib] - base_b)
    # One search per end: each is evidence for head vs tail, the tail's is then its fork.
    fork_a = _fork_kernel(c, s_sm, total_sm, ia, length, base_a[0], base_a[1])
    fork_b = _fork_kernel(c, s_sm, total_sm, ib, length, base_b[0], base_b[1])

    # Head or tail? A fish is blunt at the head and tapers (often forks) to the tail;
    # prev_m_dir, when given and clearly aligned, decides (the paper's calibration).
    score = _shape_score_k(width, frac)
    axial_a = fork_a.found and fork_a.axial
    axial_b = fork_b.found and fork_b.axial
    if axial_a and not axial_b:
        score -= _FORK_WEIGHT
    elif axial_b and not axial_a:
        score += _FORK_WEIGHT
    heading = _unit(out_a - out_b)  # toward end a, if a is the head
    # The grey image: which end stands out more from the background (a larva's head
    # against its faint tail); the previous head: which end it is nearer to.
    crop = None
    img_score = 0.0
    if gray is not None:
        inside = _at_lengths(poly, cum, np.linspace(0.2, 0.6, 9) * length)
        crop = grey_crop(gray, c, max(4.0, 0.1 * length), inside, trace=False)
        if crop is not None:
            pts_a, pts_b = _end_points(poly, cum, width, frac)
            ca, cb = end_contrast(crop, pts_a), end_contrast(crop, pts_b)
            top = max(ca, cb)
            img_score = (ca - cb) / top if top >= _IMAGE_MIN else 0.0
    near = 0  # +1: end a is clearly nearer the previous head, -1: end b
    if ph is not None:
        da, db = float(np.hypot(*(c[ia] - ph))), float(np.hypot(*(c[ib] - ph)))
        if da < _PREV_HEAD_RATIO * db and da < _PREV_HEAD_NEAR * length:
            near = 1
        elif db < _PREV_HEAD_RATIO * da and db < _PREV_HEAD_NEAR * length:
            near = -1
    curled = chord < _CURLED * length
    prev_cos = None if prev is None else float(heading @ prev) / float(np.hypot(*prev))
    travel_cos = None
    if tr is not None and not curled and float(np.hypot(*tr)) >= _TRAVEL_MIN * length:
        travel_cos = float(heading @ tr) / float(np.hypot(*tr))
    a_is_head, ends = decide_ends(
        image=img_score, near=near, prev=prev_cos, travel=travel_cos, shape=float(score), curled=curled
    )
    if a_is_head:
        h, t, fork = ia, ib, fork_b
    else:
        h, t, fork, heading = ib, ia, fork_a, -heading
    # A larva-like head (far darker or brighter than the tail, in the grey image, and no
    # caudal fork): the head on the snout at the midline, not on a corner of the blunt
    # head.
    # (A forked caudal fin marks a fish whose head tapers: the synthetic fish's far point
    # is nearer its snout than the trunk's line, bent by the pectoral fins, gives.)
    snout = gray is not None and not fork.found
    head = c[h].copy()
    if snout:
        pa, ca = (poly, cum) if a_is_head else (poly[::-1].copy(), cum[-1] - cum[::-1])
        h, head = _snout(c, s, total, length, h, head, pa, ca)
    if fork.found:  # §IV B: tail = midpoint of the two caudal tips
        tail = 0.5 * (c[fork.tip0] + c[fork.tip1])
        t = fork.notch  # the contour splits at the notch between the tips
    else:
        tail = c[t].copy()

    # §IV A's major eigenvector, signed toward the head (by prev_m_dir when the heading
    # cannot say, e.g. a U-bend whose major axis is across the head-tail chord): m_dir's
    # fallback only (below).
    vh = float(v @ heading)
    if abs(vh) < 0.2 and prev is not None:
        m_dir = v if v @ prev >= 0.0 else -v
    else:
        m_dir = v if vh >= 0.0 else -v

    # §IV C: Eq. 1 on the smooth contour split at head and tail.
    poly, cum, width, _, ok = _axis_kernel(smooth, h, t, head, tail)
    if not ok:
        raise FeatureError("contour: head and tail coincide")
    # Split at the snout, the axis near the head is the body's: the snout once more.
    h2, head2 = _snout(c, s, total, length, h, head, poly, cum) if snout else (h, head)
    if h2 != h:
        poly2, cum2, width2, _, ok = _axis_kernel(smooth, h2, t, head2, tail)
        if ok:
            h, head, poly, cum, width = h2, head2, poly2, cum2, width2
    length = float(cum[-1])
    # Cut back from what it touches (held), only a larva-like fish (an end far more
    # contrasted than the other: the faint tail) is followed beyond the cut; for one whose
    # ends are alike the grey image there is what it touches (a splash's rim).
    faint_tail = not held or abs(img_score) >= IMAGE_STRONG
    if crop is not None and gray is not None and not fork.found and faint_tail:
        # The faint tail beyond the silhouette, to its tip: the axis runs on along it.
        more = _faint_tail(gray, bgimg, poly, cum, width, crop.polarity, c, reach=TRACE_REACH)
        if more is not None:
            poly = np.vstack([poly, more])
            tail = poly[-1].copy()
            cum = _cumlen_k(poly)
            length = float(cum[-1])
    s_c = float(_project_kernel(bary[None, :], poly, cum)[2][0])
    if not 0.0 < s_c < length:
        raise FeatureError("contour: barycentre does not project inside the medial axis")
    centre, up, low = _samples(poly, cum, s_c, u_num, l_num)
    # m_dir, the heading: the unit vector from the centre (on the medial axis) to the head
    # (docs/motion-format.md). §IV A's PCA gives the centre; its major axis is the body's
    # mean direction, which a swimming wave or a C-bend turns away from the head by 10-30°.
    to_head = head - centre
    if np.hypot(*to_head) > 1e-6 * length:
        m_dir = to_head / np.hypot(*to_head)

    # §IV D: the two sides from head to tail; farthest from the axis = pectoral fin tip.
    nf, nb = (t - h) % k + 1, (h - t) % k + 1
    if nf < 3 or nb < 3:
        raise FeatureError("contour: a side between head and tail has fewer than 3 points")
    fwd = np.arange(h, h + nf) % k
    bwd = np.arange(h, h - nb, -1) % k
    # Image coords (y down): a contour going head → left side → tail has negative area.
    left, right = (fwd, bwd) if area < 0.0 else (bwd, fwd)
    axis_q, cum_q = _resample_k(poly, cum, _AXIS_QUERY_POINTS)
    out: dict[str, np.ndarray] = {}
    orient = 1.0 if area > 0.0 else -1.0
    notch = max(_ANGLE_TOL_PX, _JUNCTION_NOTCH * length)
    hull_depth = _hull_depth_k(c)
    _, dist, along = _project_kernel(c, axis_q, cum_q)
    if zone_frac is None:
        is_left = np.zeros(k, dtype=bool)
        is_left[left] = True
        zone = (0.0, _peduncle(dist, along, is_left, length))
        # A fat body's belly can lie farther from the axis than a small fin's tip: the
        # tip is searched among the points that stand out of the body, the outline
        # smoothed by Eqs. 2-6 (where a fin is cut off).
        fin_like = _outside(c, smooth) >= _FIN_OUTSIDE * length
    else:
        zone = (zone_frac[0] * length, zone_frac[1] * length)
        fin_like = np.ones(k, dtype=bool)
    s_dist = s_along = None
    if zone_frac is not None:
        # The smooth body's distance from the axis (same indices as c: Eqs. 2-6 keep them)
        _, s_dist, s_along = _project_kernel(smooth, axis_q, cum_q)
    for name, side in (("l", left), ("r", right)):
        j = _fin_k(dist, along, side, zone[0], zone[1], fin_like)
        qi = int(side[j])
        toward_tail = orient if side is fwd else -orient  # fish side of Q→R, Fig. 4
        if s_dist is not None and s_along is not None:
            hidden = _hidden_fin(c, side, qi, dist, along, s_dist, s_along, zone, length)
            if hidden is not None:
                # The fin does not show (a backlit trout's pectoral fins): Fig. 4 has no
                # fin edge to work on, and the deepest point under QR is a bend of the
                # swimming body, up to 0.44 L back. The tip where the smooth body is widest,
                # its base the outline around it (stable frame to frame).
                for key, ci in zip(("fin", "jun_t", "jun_b"), hidden, strict=True):
                    out[f"{name}_fin" if key == "fin" else f"{key}{name}"] = c[ci].copy()
                continue
        out[f"{name}_fin"] = c[qi].copy()
        path_t, path_b = side[:j][::-1].copy(), side[j + 1 :]
        # Fig. 4 means the junctions at the fin's base: R is the paper's, but a junction
        # found beyond _JUNCTION_REACH×L along the axis from the tip is sought again
        # within it (on a body whose fin hardly stands out, the deepest point under QR
        # is the caudal peduncle).
        # (pictures, fin_zone="body": a dorsal fin's base may be longer; left as it was)
        reach_j = _JUNCTION_REACH * length if zone_frac is not None else np.inf
        a_q = along[qi]
        m_t = _first_beyond(along[path_t], a_q - reach_j, -1.0)
        m_b = _first_beyond(along[path_b], a_q + reach_j, 1.0)
        jt = _junction_k(c, qi, head[0], head[1], path_t, -toward_tail, notch, hull_depth, len(path_t))
        if along[jt] < a_q - reach_j:
            jt = _junction_k(c, qi, head[0], head[1], path_t, -toward_tail, notch, hull_depth, m_t)
        jb = _junction_k(c, qi, tail[0], tail[1], path_b, toward_tail, notch, hull_depth, len(path_b))
        if along[jb] > a_q + reach_j:
            jb = _junction_k(c, qi, tail[0], tail[1], path_b, toward_tail, notch, hull_depth, m_b)
        out[f"jun_t{name}"] = c[jt].copy()
        out[f"jun_b{name}"] = c[jb].copy()

    pose = FishPose(
        center=centre,
        m_dir=m_dir,
        head=head,
        tail=tail,
        up_axis=up,
        low_axis=low,
        contour=c,
        smooth_contour=smooth,
        medial_axis=poly,
        **out,
    )
    if ph is not None and float(np.hypot(*(head - ph))) > _PREV_HEAD_NEAR * length:
        ends = ends._replace(confidence=ends.confidence * _CONF_HEAD_JUMP)
    return Extracted(pose, ends)
