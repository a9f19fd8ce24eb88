"""Data that crosses the capture → retarget boundary: one fish pose per frame.

This module imports nothing from the rest of the package. Coordinates are float64
pixels of the *source video* (x right, y down) unless stated otherwise.

Names follow the paper's Table I: ``center``, ``m_dir``, ``head``, ``tail``, ``l_fin``,
``r_fin``, ``jun_tl``, ``jun_tr``, ``jun_bl``, ``jun_br``, ``up_axis``, ``low_axis``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

#: Single-point attributes of a pose, in the order the motion file writes them.
POINT_NAMES: tuple[str, ...] = (
    "center",
    "head",
    "tail",
    "l_fin",
    "r_fin",
    "jun_tl",
    "jun_tr",
    "jun_bl",
    "jun_br",
)
#: Body control points of the implicit model I.C (Eq. 8), single points only.
BODY_POINT_NAMES: tuple[str, ...] = ("center", "head", "tail")
#: Junction points (Fig. 4): vertices of the implicit model, control points of E.
JUNCTION_NAMES: tuple[str, ...] = ("jun_tl", "jun_tr", "jun_bl", "jun_br")
#: Fin control points of the explicit model E.C.
FIN_NAMES: tuple[str, ...] = ("l_fin", "r_fin")
#: Default medial-axis samples centre→head (``up_axis``) and centre→tail (``low_axis``):
#: Table II's 3 and 15. Every default ``u_num``/``l_num`` of the package is these.
U_NUM = 3
L_NUM = 15


def keypoint_names(u_num: int, l_num: int) -> tuple[str, ...]:
    """The keypoints of a pose, in the one order every export and import uses.

    :data:`POINT_NAMES` (the motion file's order), then ``up_axis_0 … up_axis_{u_num-1}``
    (centre → head), then ``low_axis_0 … low_axis_{l_num-1}`` (centre → tail): e.g.
    ``center, head, tail, l_fin, r_fin, jun_tl, jun_tr, jun_bl, jun_br, up_axis_0, …``
    (docs/science.md).
    """
    return (
        *POINT_NAMES,
        *(f"up_axis_{i}" for i in range(int(u_num))),
        *(f"low_axis_{i}" for i in range(int(l_num))),
    )


def _as_point(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected a finite (x, y) pair, got {value!r}")
    return arr


def _as_points(name: str, value: Any, *, min_len: int = 1) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < min_len:
        raise ValueError(
            f"{name}: expected a list of at least {min_len} (x, y) pairs, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains non-finite coordinates")
    return arr


@dataclass(frozen=True, eq=False)
class FishPose:
    """Every Table I attribute of one fish in one frame (or of a target model at rest).

    Attributes
    ----------
    center : (2,) float
        Fish centre: the PCA barycentre moved onto the medial axis (§IV A, C).
    m_dir : (2,) float
        The heading: the unit vector from ``center`` to ``head`` (§IV A; files written
        before issue 12 hold the silhouette's PCA major axis, signed toward the head).
    head, tail : (2,) float
        Head tip and tail tip (midpoint of the two caudal tips when forked, §IV B).
    l_fin, r_fin : (2,) float
        Left / right pectoral fin tips, the fish's own sides seen from above.
    jun_tl, jun_tr, jun_bl, jun_br : (2,) float
        Fin/body junctions (Fig. 4): ``t`` nearer the head, ``b`` nearer the tail.
    up_axis : (u_num, 2) float
        Medial-axis samples from the centre toward the head; the last is nearest the head.
    low_axis : (l_num, 2) float
        Medial-axis samples from the centre toward the tail; the last is nearest the tail.
    contour : (K, 2) float
        The closed contour the features came from (not repeated at the end).
    smooth_contour : (K, 2) float or None
        The elliptic-Fourier reconstruction of ``contour`` (Eqs. 2–6), if kept.
    medial_axis : (M, 2) float or None
        The dense medial axis from head to tail (Eq. 1), if kept.
    """

    center: np.ndarray
    m_dir: np.ndarray
    head: np.ndarray
    tail: np.ndarray
    l_fin: np.ndarray
    r_fin: np.ndarray
    jun_tl: np.ndarray
    jun_tr: np.ndarray
    jun_bl: np.ndarray
    jun_br: np.ndarray
    up_axis: np.ndarray
    low_axis: np.ndarray
    contour: np.ndarray
    smooth_contour: np.ndarray | None = None
    medial_axis: np.ndarray | None = None

    def __post_init__(self) -> None:
        # All the points in one array (one conversion, one finiteness check); point by
        # point only to name the bad one.
        try:
            pts = np.array([getattr(self, n) for n in POINT_NAMES], dtype=np.float64)
        except (TypeError, ValueError):
            pts = None
        if pts is None or pts.shape != (len(POINT_NAMES), 2) or not np.isfinite(pts).all():
            pts = np.array([_as_point(n, getattr(self, n)) for n in POINT_NAMES])
        for i, name in enumerate(POINT_NAMES):
            object.__setattr__(self, name, pts[i])
        m = _as_point("m_dir", self.m_dir)
        norm = float(np.hypot(*m))
        if norm < 1e-12:
            raise ValueError("m_dir: must be a non-zero vector")
        object.__setattr__(self, "m_dir", m / norm)
        object.__setattr__(self, "up_axis", _as_points("up_axis", self.up_axis))
        object.__setattr__(self, "low_axis", _as_points("low_axis", self.low_axis))
        object.__setattr__(self, "contour", _as_points("contour", self.contour, min_len=3))
        for opt in ("smooth_contour", "medial_axis"):
            if getattr(self, opt) is not None:
                object.__setattr__(self, opt, _as_points(opt, getattr(self, opt)))

    @property
    def u_num(self) -> int:
        return int(self.up_axis.shape[0])

    @property
    def l_num(self) -> int:
        return int(self.low_axis.shape[0])

    def keypoints(self) -> np.ndarray:
        """(K, 2) float: every point in :func:`keypoint_names` order (``K = 9 + u_num + l_num``)."""
        return np.vstack([*(getattr(self, n) for n in POINT_NAMES), self.up_axis, self.low_axis])

    def point(self, name: str) -> np.ndarray:
        """Return a single named point (see :data:`POINT_NAMES`)."""
        if name not in POINT_NAMES:
            raise KeyError(f"unknown point name {name!r}; expected one of {POINT_NAMES}")
        return getattr(self, name)

    def with_points(self, **points: Any) -> FishPose:
        """A copy with some attributes replaced (validated again)."""
        return replace(self, **points)

    def transformed(self, matrix: np.ndarray) -> FishPose:
        """Apply a 2x3 affine ``matrix`` to every coordinate (m_dir gets the linear part)."""
        a = np.asarray(matrix, dtype=np.float64)
        lin, off = a[:, :2], a[:, 2]

        def f(p: np.ndarray | None) -> np.ndarray | None:
            return None if p is None else p @ lin.T + off

        kw: dict[str, Any] = {n: f(getattr(self, n)) for n in POINT_NAMES}
        kw.update(
            m_dir=lin @ self.m_dir,
            up_axis=f(self.up_axis),
            low_axis=f(self.low_axis),
            contour=f(self.contour),
            smooth_contour=f(self.smooth_contour),
            medial_axis=f(self.medial_axis),
        )
        return FishPose(**kw)

    def scaled(self, factor: float) -> FishPose:
        """Multiply every coordinate by ``factor`` (e.g. from processing scale to source)."""
        return self.transformed(np.array([[factor, 0.0, 0.0], [0.0, factor, 0.0]]))

    def to_dict(self, *, include_extra: bool = False, ndigits: int = 3) -> dict[str, Any]:
        """The motion-file layout of one tracked frame's attributes."""

        def r(a: np.ndarray) -> Any:
            return np.round(a, ndigits).tolist()

        out: dict[str, Any] = {"center": r(self.center), "m_dir": np.round(self.m_dir, 6).tolist()}
        for name in POINT_NAMES[1:]:
            out[name] = r(getattr(self, name))
        out["up_axis"] = r(self.up_axis)
        out["low_axis"] = r(self.low_axis)
        out["contour"] = r(self.contour)
        if include_extra:
            if self.smooth_contour is not None:
                out["smooth_contour"] = r(self.smooth_contour)
            if self.medial_axis is not None:
                out["medial_axis"] = r(self.medial_axis)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FishPose:
        missing = [k for k in (*POINT_NAMES, "m_dir", "up_axis", "low_axis", "contour") if k not in d]
        if missing:
            raise ValueError(f"pose is missing {', '.join(missing)}")
        return cls(
            **{n: d[n] for n in POINT_NAMES},
            m_dir=d["m_dir"],
            up_axis=d["up_axis"],
            low_axis=d["low_axis"],
            contour=d["contour"],
            smooth_contour=d.get("smooth_contour"),
            medial_axis=d.get("medial_axis"),
        )


@dataclass(frozen=True)
class SourceInfo:
    """Where a motion came from: the source's own size (pixels) and timing."""

    path: str
    width: int
    height: int
    fps: float
    frame_count: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "width": int(self.width),
            "height": int(self.height),
            "fps": float(self.fps),
            "frame_count": int(self.frame_count),
        }


@dataclass(frozen=True, eq=False)
class MotionFrame:
    """One video frame: ``pose`` is None when the fish was not tracked (that is data).

    ``confidence`` in [0, 1] says how sure the capture is of ``pose``: 0 for an untracked
    frame; a tracked frame without one (files written before it existed, poses made by
    hand) counts as 1. A frame the capture is unsure of is kept and marked low, not
    dropped, so that downstream tools decide (docs/motion-format.md).
    """

    index: int
    time: float
    pose: FishPose | None = None
    confidence: float | None = None

    def __post_init__(self) -> None:
        c = self.confidence
        if c is None:
            c = 1.0 if self.pose is not None else 0.0
        c = float(c)
        if not (0.0 <= c <= 1.0):
            raise ValueError(f"confidence: expected a number in [0, 1], got {self.confidence!r}")
        if self.pose is None:
            c = 0.0
        object.__setattr__(self, "confidence", c)

    @property
    def tracked(self) -> bool:
        return self.pose is not None


@dataclass(eq=False)
class Motion:
    """A captured motion: the interchange type between capture and retargeting."""

    source: SourceInfo
    params: dict[str, Any] = field(default_factory=dict)
    frames: list[MotionFrame] = field(default_factory=list)

    @property
    def tracked_frames(self) -> list[MotionFrame]:
        return [f for f in self.frames if f.pose is not None]

    @property
    def confidence(self) -> np.ndarray:
        """(n_frames,) per-frame capture confidence in [0, 1]; 0 where untracked."""
        return np.array([f.confidence for f in self.frames], dtype=np.float64)

    @property
    def tracked_fraction(self) -> float:
        return len(self.tracked_frames) / len(self.frames) if self.frames else 0.0

    @property
    def u_num(self) -> int:
        return int(self.params.get("u_num", 3))

    @property
    def l_num(self) -> int:
        return int(self.params.get("l_num", 15))

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """The keypoints of this motion's poses (:func:`keypoint_names`; the first tracked
        pose's axis lengths, else ``params``)."""
        first = next((f.pose for f in self.frames if f.pose is not None), None)
        if first is not None:
            return keypoint_names(first.u_num, first.l_num)
        return keypoint_names(self.u_num, self.l_num)

    def keypoint_array(self) -> np.ndarray:
        """(n_frames, K, 2) float64 of every frame's keypoints (:attr:`keypoint_names` order),
        NaN for untracked frames; source pixels."""
        out = np.full((len(self.frames), len(self.keypoint_names), 2), np.nan)
        for k, f in enumerate(self.frames):
            if f.pose is not None:
                out[k] = f.pose.keypoints()
        return out

    def to_movement(self) -> Any:
        """The ``movement`` poses dataset of this motion (needs ``fishmocap[science]``).

        See :func:`fishmocap.science.export.to_movement`; imported here only when called,
        so this module still depends on nothing else of ours at import.
        """
        from .science.export import to_movement  # late: a real cycle (science.export imports motion)

        return to_movement(self)

    def export(self, path: str | os.PathLike[str], fmt: str | None = None) -> Path:
        """Write this motion as CSV, movement (.nc), DeepLabCut, SLEAP or NWB; returns the path.

        See :func:`fishmocap.science.export.export_motion`.
        """
        from .science.export import export_motion  # late: a real cycle (science.export imports motion)

        return export_motion(self, path, fmt)
