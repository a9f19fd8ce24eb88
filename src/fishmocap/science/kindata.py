"""The options and the result of :func:`~fishmocap.science.kinematics.compute_kinematics`.

The conventions (units, signs, what a beat is) are in :mod:`fishmocap.science.kinematics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import FishmocapError, MissingDependencyError

__all__ = ["Kinematics", "KinematicsParams"]


@dataclass(frozen=True)
class KinematicsParams:
    """Options of :func:`compute_kinematics` (times in seconds).

    Attributes
    ----------
    px_per_mm : float or None
        Source pixels per millimetre; lengths are then reported in mm (else px).
    fps : float or None
        The frame rate the video was *recorded* at, when its file says otherwise (a
        high-speed camera's clip played back at 30 fps); times become ``index / fps``.
    min_confidence : float
        Frames whose capture confidence is below this are treated as untracked.
    max_gap : float
        Longest gap of untracked frames that is interpolated, s.
    smooth_window : float
        Savitzky–Golay window (cubic) for the derivatives (velocity, acceleration,
        turning rate) and for the tail angle the beats are found on, s; at least 5
        frames. Keep it under about a third of the shortest tail-beat period (the default
        suits adult fish; larvae at 1000 fps beat at 30-100 Hz: ~0.01 s).
    min_beat_amplitude : float
        Smallest tail-angle amplitude that counts as a beat, degrees (the extrema's
        prominence must be at least twice this).
    max_beat_period : float
        Longest tail-beat period, s; slower oscillations are not beats.
    rest_speed : float
        Below this path speed (body lengths per second) and with no tail beat the fish
        rests.
    min_bout : float
        Shortest swim or rest bout, s; shorter ones merge into their neighbours.
    min_fin_amplitude : float
        Smallest pectoral-fin angle amplitude that counts as a fin beat, degrees.
    """

    px_per_mm: float | None = None
    fps: float | None = None
    min_confidence: float = 0.5
    max_gap: float = 0.1
    smooth_window: float = 0.1
    min_beat_amplitude: float = 3.0
    max_beat_period: float = 2.0
    rest_speed: float = 0.15
    min_bout: float = 0.2
    min_fin_amplitude: float = 3.0

    def __post_init__(self) -> None:
        for name in ("px_per_mm", "fps"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise FishmocapError(f"{name}: expected a positive number, got {v!r}")
        if not 0.0 <= self.min_confidence <= 1.0:
            raise FishmocapError(f"min_confidence: expected 0..1, got {self.min_confidence!r}")
        for name in ("max_gap", "smooth_window", "max_beat_period", "min_bout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise FishmocapError(f"{name}: expected a non-negative number of seconds, got {v!r}")


@dataclass(frozen=True, eq=False)
class Kinematics:
    """Per-frame and per-beat kinematics of one motion (see the module's conventions).

    Per-frame arrays have ``N`` = the number of frames; ``P`` midline points from head
    to tail (:func:`midline_points`), ``P - 1`` segments, ``P - 2`` interior points.

    Attributes
    ----------
    unit : str
        ``"px"`` or ``"mm"``: the unit of every length.
    fps : float
        The motion's frame rate.
    body_length : float
        Median head → tail length along the midline, ``unit``.
    frame, time : (N,) int, (N,) float s
    valid : (N,) bool
        Tracked with enough confidence, or inside an interpolated short gap.
    interpolated : (N,) bool
        Filled in across a short gap.
    confidence : (N,) float
    segment : (N,) int
        Index of the contiguous segment a frame belongs to, -1 outside.
    position : (N, 2) float
        The centre, ``unit``.
    velocity : (N, 2), speed : (N,), acceleration : (N,)
        Of the centre: ``unit``/s and ``unit``/s² (``acceleration`` is d speed / dt).
    path_speed : (N,)
        Speed of the centre low-passed below the tail-beat frequency (the swimming
        path), ``unit``/s.
    heading, turning_rate : (N,) float
        Degrees (wrapped to [-180, 180)) and degrees/s.
    tail_angle : (N,)
        Angle of the posterior body (centre → tail) from the anterior (head → centre),
        degrees, positive toward the fish's left.
    segment_angle : (N, P-1)
        Each midline segment's angle from the anterior axis (head → centre), degrees.
    curvature : (N, P-2)
        Midline curvature at the interior points, 1/``unit``.
    arc : (P,) float
        Median arc-length position of each midline point, fraction of the body length
        from the head.
    lateral : (N, P)
        Lateral excursion of each midline point from the swimming path, ``unit``,
        positive toward the path's left.
    fin_angle : (N, 2)
        Left, right pectoral fin angle from the rearward body axis, degrees.
    beats : dict[str, (B,) array]
        One entry per tail beat: ``start``, ``end`` (s), ``frequency`` (Hz),
        ``tail_angle_amplitude`` (deg), ``tail_amplitude`` (``unit``), ``side`` (+1 when
        the cycle starts on the left), and ``body_amplitude`` (B, P) along the midline.
    fin_beat_frequency : (2,) float
        Left, right pectoral fin-beat frequency, Hz: the median period between the fin
        angle's maxima. NaN when the fin does not beat, or when its angle jitters from
        frame to frame like noise (second differences larger than first differences: a
        fin the capture cannot follow).
    bouts : list of dict
        ``{"kind": "swim"|"rest", "start": s, "end": s}``.
    """

    unit: str
    fps: float
    body_length: float
    frame: np.ndarray
    time: np.ndarray
    valid: np.ndarray
    interpolated: np.ndarray
    confidence: np.ndarray
    segment: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    speed: np.ndarray
    acceleration: np.ndarray
    path_speed: np.ndarray
    heading: np.ndarray
    turning_rate: np.ndarray
    tail_angle: np.ndarray
    segment_angle: np.ndarray
    curvature: np.ndarray
    arc: np.ndarray
    lateral: np.ndarray
    fin_angle: np.ndarray
    beats: dict[str, np.ndarray]
    fin_beat_frequency: np.ndarray
    bouts: list[dict[str, Any]]
    params: KinematicsParams = field(default_factory=KinematicsParams)

    @property
    def n_beats(self) -> int:
        return int(len(self.beats["frequency"]))

    def summary(self) -> dict[str, Any]:
        """Whole-motion figures (means/medians), JSON-serialisable; NaN becomes None."""
        b = self.beats
        u = self.unit
        swim = [x for x in self.bouts if x["kind"] == "swim"]
        rest = [x for x in self.bouts if x["kind"] == "rest"]

        def med(a: np.ndarray) -> float:
            a = np.asarray(a, dtype=np.float64)
            a = a[np.isfinite(a)]
            return float(np.median(a)) if a.size else float("nan")

        def mean(a: np.ndarray) -> float:
            a = np.asarray(a, dtype=np.float64)
            a = a[np.isfinite(a)]
            return float(np.mean(a)) if a.size else float("nan")

        n = len(self.frame)
        d: dict[str, Any] = {
            "unit": u,
            "frames": n,
            "duration_s": float(n / self.fps) if self.fps > 0 else float("nan"),
            "fps": self.fps,
            "tracked_fraction": float(np.mean(self.valid & ~self.interpolated)) if n else 0.0,
            f"body_length_{u}": self.body_length,
            f"mean_speed_{u}_per_s": mean(self.speed),
            f"mean_path_speed_{u}_per_s": mean(self.path_speed),
            "mean_speed_bl_per_s": mean(self.path_speed) / self.body_length,
            f"max_speed_{u}_per_s": float(np.nanmax(self.speed))
            if np.isfinite(self.speed).any()
            else float("nan"),
            "mean_abs_turning_rate_deg_per_s": mean(np.abs(self.turning_rate)),
            "tail_beats": self.n_beats,
            "tail_beat_frequency_hz": med(b["frequency"]),
            "tail_angle_amplitude_deg": med(b["tail_angle_amplitude"]),
            f"tail_amplitude_{u}": med(b["tail_amplitude"]),
            "tail_amplitude_bl": med(b["tail_amplitude"]) / self.body_length,
            "fin_beat_frequency_left_hz": float(self.fin_beat_frequency[0]),
            "fin_beat_frequency_right_hz": float(self.fin_beat_frequency[1]),
            "swim_bouts": len(swim),
            "rest_bouts": len(rest),
            "swim_fraction": (
                sum(x["end"] - x["start"] for x in swim)
                / max(sum(x["end"] - x["start"] for x in self.bouts), 1e-12)
                if self.bouts
                else float("nan")
            ),
        }
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}

    def to_dataset(self) -> Any:
        """The per-frame kinematics as an :class:`xarray.Dataset` (dims ``time``,
        ``point``, ``segment``, ``interior``, ``space``, ``fin``), units in ``attrs``."""
        try:
            import xarray as xr
        except ImportError:  # pragma: no cover - exercised where xarray is absent
            raise MissingDependencyError(
                "Kinematics.to_dataset needs xarray: install fishmocap[kinematics]"
            ) from None
        u = self.unit
        P = self.lateral.shape[1]

        def var(dims: tuple[str, ...], data: np.ndarray, units: str, long: str) -> Any:
            return xr.Variable(dims, data, attrs={"units": units, "long_name": long})

        ds = xr.Dataset(
            {
                "valid": var(("time",), self.valid, "1", "tracked or interpolated"),
                "interpolated": var(("time",), self.interpolated, "1", "filled across a short gap"),
                "confidence": var(("time",), self.confidence, "1", "capture confidence"),
                "position": var(("time", "space"), self.position, u, "centre"),
                "velocity": var(("time", "space"), self.velocity, f"{u}/s", "centre velocity"),
                "speed": var(("time",), self.speed, f"{u}/s", "centre speed"),
                "path_speed": var(("time",), self.path_speed, f"{u}/s", "swimming-path speed"),
                "acceleration": var(("time",), self.acceleration, f"{u}/s^2", "d speed / dt"),
                "heading": var(("time",), self.heading, "deg", "centre → head, image coords"),
                "turning_rate": var(("time",), self.turning_rate, "deg/s", "d heading / dt"),
                "tail_angle": var(("time",), self.tail_angle, "deg", "posterior vs anterior axis, +left"),
                "segment_angle": var(("time", "segment"), self.segment_angle, "deg", "vs anterior axis"),
                "curvature": var(("time", "interior"), self.curvature, f"1/{u}", "midline dθ/ds, +left"),
                "lateral": var(("time", "point"), self.lateral, u, "lateral excursion from the path"),
                "fin_angle": var(("time", "fin"), self.fin_angle, "deg", "from the rearward axis"),
            },
            coords={
                "time": ("time", self.time, {"units": "s"}),
                "frame": ("time", self.frame),
                "point": ("point", np.arange(P)),
                "arc": ("point", self.arc, {"units": "1", "long_name": "fraction of body length"}),
                "space": ["x", "y"],
                "fin": ["left", "right"],
            },
            attrs={"unit": u, "fps": self.fps, f"body_length_{u}": self.body_length},
        )
        return ds
