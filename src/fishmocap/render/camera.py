"""Framing of rendered outputs: ``--fit`` and the follow camera.

Retargeting places the character where the fish swam, at the size Eq. 11 gives it, so a
small picture on a large tank is a few pixels lost in the frame. A :class:`Camera` is a
per-frame similarity of the world (one zoom for the whole clip, a moving centre)::

    p_view = zoom[i] · (p − centre[i]) + world_size / 2

Modes (:func:`parse_fit`):

``follow`` (default, ``follow:F`` or just ``F``)
    The zoom makes the character's length ``F`` (0.6) of the frame's width; where its
    pose would not fit the frame's height (heading up or down) the camera zooms out, along
    a smooth path that is never closer than the pose allows. The centre follows the
    character along a smoothing spline (time constant :data:`FOLLOW_SECONDS`), constrained
    so that the character's bounding box stays inside the frame with a :data:`MARGIN` on
    every frame. Both paths are smooth: the beat of the tail and a captured pose's jitter
    are not followed, nor a box that lasts one or two frames (a vertex torn away by the
    fold guard, :data:`BOX_MEDIAN`).
``all``
    A still camera: the whole path of the character fills the frame (with the margin).
``none``
    Today's placement: the world rectangle is the frame.

The spline is the discrete smoothing spline ``min Σ w_i (c_i − t_i)² + λ Σ (Δ²c_i)²`` (t:
the bounding box's centre) with λ = τ⁴ for a time constant of τ frames (its half-power
frequency is 1/τ), solved as a banded system; frames where the box would leave the frame
are pinned to the nearest admissible centre — the worst frame of each run outside, one
at a time, so that the path stays a spline between pins and does not copy the box's
jitter — and the system solved again until none is outside (an active set that only
grows, so it ends).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import solveh_banded
from scipy.ndimage import gaussian_filter1d, maximum_filter1d, median_filter

from ..errors import FishmocapError

__all__ = ["FOLLOW_FILL", "FOLLOW_SECONDS", "MARGIN", "Camera", "FitSpec", "frame_camera", "parse_fit"]

#: default share of the frame's width the character's length fills in ``follow`` mode
FOLLOW_FILL = 0.6
#: time constant of the follow camera's smoothing, in seconds
FOLLOW_SECONDS = 0.5
#: free border kept around the character, as a share of the frame's width and height
MARGIN = 0.05


@dataclass(frozen=True)
class FitSpec:
    """A parsed ``--fit``: ``mode`` 'follow', 'all' or 'none'; ``fill`` for 'follow'."""

    mode: str = "follow"
    fill: float = FOLLOW_FILL


def parse_fit(spec: str | FitSpec | None) -> FitSpec:
    """``'follow'``, ``'follow:0.5'``, ``'0.5'``, ``'all'`` or ``'none'`` → :class:`FitSpec`.

    None is the default (``follow`` at :data:`FOLLOW_FILL`).
    """
    if spec is None:
        return FitSpec()
    if isinstance(spec, FitSpec):
        return spec
    text = str(spec).strip().lower()
    if text in ("none", "all", "follow"):
        return FitSpec(mode=text)
    num = text.split(":", 1)[1] if text.startswith("follow:") else text
    try:
        fill = float(num)
    except ValueError:
        raise FishmocapError(
            f"--fit {spec!r}: expected follow, follow:F, a number F in (0, 1], all or none"
        ) from None
    if not (0.0 < fill <= 1.0):
        raise FishmocapError(
            f"--fit {spec!r}: the share of the frame's width must be in (0, 1], got {fill:g}"
        )
    return FitSpec(mode="follow", fill=fill)


@dataclass(frozen=True, eq=False)
class Camera:
    """A per-frame view: ``p_view = zoom[i] · (p − centre[i]) + world_size / 2``.

    Attributes
    ----------
    zoom : (N,) float64
        View units per world unit, per output frame (1 for ``none``).
    centre : (N, 2) float64
        The world point at the frame's centre, per output frame.
    world_size : (float, float)
        The world (and view) rectangle's width and height.
    """

    zoom: np.ndarray
    centre: np.ndarray
    world_size: tuple[float, float]

    @cached_property
    def is_identity(self) -> bool:
        half = np.asarray(self.world_size) / 2.0
        return bool(np.all(self.zoom == 1.0)) and bool(np.all(self.centre == half))

    def apply(self, i: int, vertices: np.ndarray) -> np.ndarray:
        """Frame ``i``'s vertices (V, 2|3) in view coordinates (a 3D z is zoomed too)."""
        if self.is_identity:
            return vertices
        z = float(self.zoom[i])
        v = np.asarray(vertices, dtype=np.float32) * np.float32(z)
        off = np.asarray(self.world_size, np.float64) / 2.0 - z * self.centre[i]
        v[:, 0] += np.float32(off[0])
        v[:, 1] += np.float32(off[1])
        return v

    def pixel_affine(self, i: int, size: tuple[int, int]) -> np.ndarray:
        """The (2, 3) affine taking a source-pixel image (``size`` = the world's pixels) to
        frame ``i``'s view, for :func:`cv2.warpAffine` of a background video frame."""
        sx, sy = size[0] / self.world_size[0], size[1] / self.world_size[1]
        cx, cy = self.centre[i, 0] * sx, self.centre[i, 1] * sy
        z = float(self.zoom[i])
        return np.array([[z, 0.0, size[0] / 2.0 - z * cx], [0.0, z, size[1] / 2.0 - z * cy]])


#: output frames over which the character's box is median-filtered: an edge of the box
#: that jumps out by more than :data:`BOX_JUMP` of the character's size for fewer than
#: half of them (a vertex torn away for a frame or two) is not followed
BOX_MEDIAN = 5
BOX_JUMP = 0.25


def _boxes(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the character's box (min, max), each (N, 2); an edge that jumps out for
    a frame or two is replaced by its running median."""
    xy = np.asarray(vertices)[:, :, :2]
    lo, hi = xy.min(axis=1).astype(np.float64), xy.max(axis=1).astype(np.float64)
    if len(lo) >= BOX_MEDIAN:
        mlo = median_filter(lo, size=(BOX_MEDIAN, 1), mode="nearest")
        mhi = median_filter(hi, size=(BOX_MEDIAN, 1), mode="nearest")
        jump = BOX_JUMP * np.median(mhi - mlo, axis=0)
        lo = np.where(mlo - lo > jump, mlo, lo)
        hi = np.where(hi - mhi > jump, mhi, hi)
    return lo, hi


def _principal_length(vertices: np.ndarray) -> float:
    """The character's length: the median over frames of its extent along its main axis."""
    xy = np.asarray(vertices)[:, :, :2].astype(np.float64)
    step = max(1, xy.shape[0] // 400)  # a few hundred frames tell the median
    xy = xy[::step]
    d = xy - xy.mean(axis=1, keepdims=True)
    cov = np.einsum("nvi,nvj->nij", d, d)
    _, vecs = np.linalg.eigh(cov)
    axis = vecs[:, :, -1]  # (n, 2), the largest eigenvalue's vector
    proj = np.einsum("nvi,ni->nv", d, axis)
    return float(np.median(proj.max(axis=1) - proj.min(axis=1)))


def _upper_envelope(x: np.ndarray, k: int) -> np.ndarray:
    """A smooth curve over ``x`` (N, ...) along axis 0, within ~k frames of its local maxima.

    A running maximum over 2k + 1 frames, Gaussian-smoothed (σ = k / 2), raised twice by
    the smoothed running maximum of what still pokes out; what is left (a small fraction
    of the jitter) is handled by the final clip of the camera path.
    """
    if x.shape[0] < 3 or k < 1:
        return x.copy()
    size, sigma = 2 * k + 1, k / 2.0
    e = gaussian_filter1d(
        maximum_filter1d(x, size=size, axis=0, mode="nearest"), sigma, axis=0, mode="nearest"
    )
    for _ in range(2):
        r = np.maximum(x - e, 0.0)
        e = e + gaussian_filter1d(
            maximum_filter1d(r, size=size, axis=0, mode="nearest"), sigma, axis=0, mode="nearest"
        )
    return e


def _smooth_in_tube(target: np.ndarray, lo: np.ndarray, hi: np.ndarray, tau: float) -> np.ndarray:
    """Smoothing spline of ``target`` (N,) with time constant ``tau`` frames, kept in [lo, hi]."""
    n = target.shape[0]
    if n < 3:
        return np.clip(target, lo, hi)
    lam = float(tau) ** 4
    # λ·D2ᵀD2 in upper banded form (bandwidth 2): D2 rows are (1, −2, 1)
    diag = np.full(n, 6.0)
    diag[[0, -1]] = 1.0
    diag[[1, -2]] = 5.0
    off1 = np.full(n - 1, -4.0)
    off1[[0, -1]] = -2.0
    off2 = np.ones(n - 2)
    ab = np.zeros((3, n))
    ab[0, 2:] = lam * off2
    ab[1, 1:] = lam * off1
    ab[2] = lam * diag
    w = np.ones(n)
    goal = target.astype(np.float64).copy()
    pin = 1e3 * lam + 1.0
    finite = np.isfinite(hi - lo)
    eps = 1e-6 * max(1.0, float(np.max(np.abs(hi - lo)[finite]))) if finite.any() else 1e-6
    c = goal
    for _ in range(400):
        m = ab.copy()
        m[2] += w
        c = solveh_banded(m, w * goal, check_finite=False)
        excess = np.maximum(lo - c, c - hi)
        out = excess > eps
        if not out.any():
            break
        # pin the worst frame of each run outside the tube: a run of pins would copy the
        # box's jitter into the path, single pins leave it a spline between them
        runs = np.flatnonzero(np.diff(np.concatenate([[0], out.astype(np.int8), [0]])))
        for a, b in zip(runs[::2], runs[1::2], strict=True):
            k = a + int(np.argmax(excess[a:b]))
            w[k] = pin
            goal[k] = lo[k] if c[k] < lo[k] else hi[k]
    return np.clip(c, lo, hi)


def frame_camera(
    vertices: np.ndarray,
    *,
    world_size: tuple[float, float],
    fps: float,
    fit: str | FitSpec | None = None,
) -> Camera:
    """The camera for an animation's vertices (N, V, 2|3) at ``fps`` (see the module doc)."""
    spec = parse_fit(fit)
    ww, wh = float(world_size[0]), float(world_size[1])
    n = int(np.asarray(vertices).shape[0])
    half = np.array([ww / 2.0, wh / 2.0])
    if spec.mode == "none":
        return Camera(np.ones(n), np.tile(half, (n, 1)), (ww, wh))
    bmin, bmax = _boxes(vertices)
    room = np.array([ww, wh]) * (1.0 - 2.0 * MARGIN)
    if spec.mode == "all":
        lo, hi = bmin.min(axis=0), bmax.max(axis=0)
        zoom = float(np.min(room / np.maximum(hi - lo, 1e-9)))
        return Camera(np.full(n, zoom), np.tile((lo + hi) / 2.0, (n, 1)), (ww, wh))
    tau = max(1.0, FOLLOW_SECONDS * float(fps))
    # the box through smooth envelopes: the tail's beat and a pose's jitter do not reach
    # the constraints, so the paths pinned to them stay smooth
    k = int(round(tau / 2.0))
    # (taken about a smooth centre, so that the swim's own speed does not widen them)
    ref = gaussian_filter1d((bmin + bmax) / 2.0, max(k, 1) / 2.0, axis=0, mode="nearest")
    smax = ref + _upper_envelope(bmax - ref, k)
    smin = ref - _upper_envelope(ref - bmin, k)
    zoom_fill = spec.fill * ww / max(_principal_length(vertices), 1e-9)
    zoom_fit = np.min(room / np.maximum(smax - smin, 1e-9), axis=1)  # (N,): the closest that fits
    # log zoom: a smooth path at the fill, below what each frame allows (zooming out is
    # as smooth as zooming in, in ratio)
    log_fit = np.log(zoom_fit)
    log_goal = np.minimum(np.log(zoom_fill), log_fit)
    zoom = np.exp(_smooth_in_tube(log_goal, np.full(n, -np.inf), log_goal, tau))
    # admissible centres: the box inside the view less the margin
    inner = (np.array([ww, wh])[None, :] / zoom[:, None]) * (1.0 - 2.0 * MARGIN) / 2.0
    lo, hi = smax - inner, smin + inner
    target = (bmin + bmax) / 2.0
    centre = np.stack([_smooth_in_tube(target[:, j], lo[:, j], hi[:, j], tau) for j in range(2)], axis=1)
    # the guarantee: every frame's own box inside (the envelopes leave a little out)
    inner = (np.array([ww, wh])[None, :] / zoom[:, None]) * (1.0 - 2.0 * MARGIN) / 2.0
    centre = np.clip(centre, bmax - inner, bmin + inner)
    return Camera(zoom, centre, (ww, wh))
