"""What the live loop measured: per-stage times (medians, 95th percentiles), drops, lag.

Stages (milliseconds per processed frame), named as in the paper's Table II:
``decode`` (files read as fast as possible only), ``background`` (grey conversion,
resize, subtraction), ``filter`` (opening, components, tracking, Otsu, contour),
``features``, ``retarget`` (Kalman filter + Alg. 2–3 + §V C), ``render`` (offscreen, with
the read-back), ``output`` (overlay, side-by-side view, hand-over to the encoder, window),
and ``total`` = background + filter + features + retarget + render, the paper's total.
"""

from __future__ import annotations

import json
import os
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._atomic import write_text_atomic

__all__ = ["STAGES", "LiveStats"]

STAGES = ("decode", "background", "filter", "features", "retarget", "render", "output", "total")


def _summary(values: list[float]) -> dict[str, float | int | None]:
    """Median, 95th percentile, mean and count (None instead of NaN: valid JSON)."""
    if not values:
        return {"median": None, "p95": None, "mean": None, "n": 0}
    a = np.asarray(values, dtype=np.float64)
    return {
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "mean": float(a.mean()),
        "n": int(a.size),
    }


@dataclass
class LiveStats:
    """Counters and timings of one live run (times in milliseconds per processed frame).

    Attributes
    ----------
    source : str
        The source's path (``camera:N`` for a camera).
    fps_source : float
        The source's frame rate.
    live : bool
        Frames arrived on the wall clock (camera or real-time file): dropping and lag apply.
    frames_in : int
        Frames the reader got from the source.
    frames_processed : int
        Frames that went through capture → retarget → render.
    frames_dropped : int
        Frames skipped because the loop was behind a live source: the sum of
        :attr:`dropped_by_cause`.
    dropped_by_cause : dict of str to int
        ``queue``: dropped from the loop's input queue, full because the capture was behind
        by more than ``queue_capacity`` frames; ``late``: skipped by the capture because
        they were already ``queue_capacity`` periods past due with a newer frame waiting;
        ``source``: overwritten in the source's own buffer before the reader took them (a
        real-time file's, the reader thread late).
    queue_capacity : int
        Frames the loop's input queue holds at most (``live.loop.LIVE_QUEUE`` when live).
    queue_depth : list of int
        Frames waiting in the input queue each time the capture took one (that one
        included): 1 when the loop keeps up.
    frames_paused : int
        Live frames skipped while paused.
    frames_tracked : int
        Processed frames with a captured pose.
    reselections : int
        Times the fish was (re)selected during the run (clicks, ``r``).
    ended_by : str
        Why the run ended (``end of source``, ``N frames``, ``stopped``, ``interrupted`` or
        the source's error message).
    source_error : bool
        The source failed during the run (camera disconnected, file truncated).
    renderer : str
        The render backend used (``gl`` or ``cpu``).
    triangles_drawn : int
        Triangles the renderer draws per frame (fewer than the model's with a
        level-of-detail mesh, ``Renderer(lod=True)``).
    stages : dict of str to list of float
        Per-frame milliseconds of each stage, see the module doc.
    latency_ms : list of float
        A frame's arrival → its model rendered; live, from the time the frame was due on
        the source's clock (so the time it waited in the source's buffer counts).
    lag_frames : list of float
        Live only: how late the rendered output is behind the source's clock, in frame
        periods (frame due at ``first arrival + frame.time``).
    recordings : list of (path, frames)
        The recordings written.
    thread_cpu_s : dict of str to float
        CPU seconds used by each stage's thread (``read``, ``capture``, ``render+output``)
        and by the whole process (``process``: also the decoder's, encoder's and GL
        driver's own threads) during the run: where the time goes.
    notes : list of str
        Things worth saying (a missed selection click, GL fallback…), without repeats.
    """

    source: str = ""
    fps_source: float = 0.0
    live: bool = False
    frames_in: int = 0
    frames_processed: int = 0
    frames_dropped: int = 0
    dropped_by_cause: dict[str, int] = field(default_factory=lambda: {"queue": 0, "late": 0, "source": 0})
    queue_capacity: int = 0
    queue_depth: list[int] = field(default_factory=list)
    frames_paused: int = 0
    frames_tracked: int = 0
    reselections: int = 0
    wall_s: float = 0.0
    ended_by: str = "end of source"
    source_error: bool = False
    renderer: str = ""
    triangles_drawn: int = 0
    started: float = 0.0
    last_index: int = -1
    last_state: str = ""
    stages: dict[str, list[float]] = field(default_factory=lambda: {s: [] for s in STAGES})
    latency_ms: list[float] = field(default_factory=list)
    lag_frames: list[float] = field(default_factory=list)
    lag_at_s: list[float] = field(default_factory=list)
    recordings: list[tuple[str, int]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    thread_cpu_s: dict[str, float] = field(default_factory=dict)
    output_times: deque[float] = field(default_factory=lambda: deque(maxlen=31))

    def add(self, stage: str, ms: float) -> None:
        """Record one frame's time of ``stage``, milliseconds."""
        self.stages.setdefault(stage, []).append(float(ms))

    def note(self, text: str) -> None:
        """Remember a one-line remark (kept once, at most 50)."""
        if text not in self.notes and len(self.notes) < 50:
            self.notes.append(text)

    @property
    def fps(self) -> float:
        """Processed frames per second of wall time over the whole run."""
        return self.frames_processed / self.wall_s if self.wall_s > 0 else 0.0

    def recent_fps(self) -> float:
        """Output frames per second over the last 30 frames (for the window)."""
        t = self.output_times
        if len(t) < 2 or t[-1] <= t[0]:
            return 0.0
        return (len(t) - 1) / (t[-1] - t[0])

    def recent_ms(self, stage: str, n: int = 30) -> float | None:
        """Median of the last ``n`` times of ``stage`` (None before the first)."""
        v = self.stages.get(stage)
        return float(np.median(v[-n:])) if v else None

    def to_dict(self) -> dict[str, Any]:
        """Everything as plain JSON-ready values (the ``--stats`` file)."""
        lag = self.lag_frames
        half = lag[len(lag) // 2 :]
        return {
            "source": self.source,
            "fps_source": self.fps_source,
            "live": self.live,
            "frames_in": self.frames_in,
            "frames_processed": self.frames_processed,
            "frames_dropped": self.frames_dropped,
            "frames_dropped_by_cause": dict(self.dropped_by_cause),
            "dropped_percent": 100.0 * self.frames_dropped
            / max(self.frames_processed + self.frames_dropped + self.frames_paused, 1),
            "queue_capacity": self.queue_capacity,
            "queue_depth": {**_summary([float(v) for v in self.queue_depth]),
                            "max": max(self.queue_depth, default=None)},
            "frames_paused": self.frames_paused,
            "frames_tracked": self.frames_tracked,
            "reselections": self.reselections,
            "wall_s": self.wall_s,
            "fps": self.fps,
            "ended_by": self.ended_by,
            "source_error": self.source_error,
            "renderer": self.renderer,
            "triangles_drawn": self.triangles_drawn,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(self.started))
            if self.started
            else None,
            "stages_ms": {k: _summary(v) for k, v in self.stages.items() if v},
            "latency_ms": _summary(self.latency_ms),
            "lag_frames": _summary(lag),
            "final_lag_frames": float(lag[-1]) if lag else None,
            "max_lag_frames_last_half": float(max(half)) if half else None,
            "thread_cpu_s": dict(self.thread_cpu_s),
            "recordings": [{"path": p, "frames": n} for p, n in self.recordings],
            "notes": list(self.notes),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`to_dict` as JSON (atomic)."""
        write_text_atomic(path, json.dumps(self.to_dict(), indent=2) + "\n")

    def summary(self) -> str:
        """A few lines for the terminal."""
        d = self.to_dict()
        lines = [
            f"{self.frames_processed} frames processed ({self.frames_tracked} tracked, "
            f"{self.frames_dropped} dropped) in {self.wall_s:.1f} s = {self.fps:.1f} FPS "
            f"[{self.renderer or 'no'} renderer]; ended by {self.ended_by}"
        ]
        if self.live:
            by = ", ".join(f"{k} {v}" for k, v in self.dropped_by_cause.items())
            qd = d["queue_depth"]
            depth = (f"; queue depth median {qd['median']:.0f}, max {qd['max']} of "
                     f"{self.queue_capacity}") if qd["n"] else ""
            lines.append(f"dropped by cause: {by} ({d['dropped_percent']:.1f} %){depth}")
        st = d["stages_ms"]
        if st:
            lines.append(
                "per frame (median / p95 ms): "
                + ", ".join(f"{k} {v['median']:.1f}/{v['p95']:.1f}" for k, v in st.items())
            )
        if self.latency_ms:
            lat = d["latency_ms"]
            lines.append(
                f"latency arrival → model: median {lat['median']:.1f} ms, p95 {lat['p95']:.1f} ms"
            )
        if self.lag_frames:
            lines.append(
                f"lag behind the source: final {d['final_lag_frames']:.2f} frames, "
                f"max in the last half {d['max_lag_frames_last_half']:.2f}"
            )
        for p, n in self.recordings:
            lines.append(f"recording: {p} ({n} frames)")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)
