"""Per-stage timing statistics of the live loop (medians and 95th percentiles)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._atomic import write_text_atomic

STAGES = ("decode", "background", "filter", "features", "retarget", "render", "output", "total")


@dataclass
class LiveStats:
    """What the live loop measured. Times in milliseconds, per processed frame."""

    source: str = ""
    fps_source: float = 0.0
    frames_in: int = 0  # frames the source delivered
    frames_processed: int = 0  # frames that went through capture → render
    frames_dropped: int = 0  # frames skipped because the loop was behind a live source
    frames_tracked: int = 0
    wall_s: float = 0.0
    ended_by: str = "end of source"
    stages: dict[str, list[float]] = field(default_factory=lambda: {s: [] for s in STAGES})
    latency_ms: list[float] = field(default_factory=list)  # arrival → rendered model
    lag_frames: list[float] = field(default_factory=list)  # source frames ahead of the output

    def add(self, stage: str, ms: float) -> None:
        self.stages.setdefault(stage, []).append(float(ms))

    @staticmethod
    def _summ(values: list[float]) -> dict[str, float]:
        if not values:
            return {"median": float("nan"), "p95": float("nan"), "mean": float("nan"), "n": 0}
        a = np.asarray(values, dtype=np.float64)
        return {
            "median": float(np.median(a)),
            "p95": float(np.percentile(a, 95)),
            "mean": float(a.mean()),
            "n": int(a.size),
        }

    @property
    def fps(self) -> float:
        return self.frames_processed / self.wall_s if self.wall_s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "fps_source": self.fps_source,
            "frames_in": self.frames_in,
            "frames_processed": self.frames_processed,
            "frames_dropped": self.frames_dropped,
            "frames_tracked": self.frames_tracked,
            "wall_s": self.wall_s,
            "fps": self.fps,
            "ended_by": self.ended_by,
            "stages_ms": {k: self._summ(v) for k, v in self.stages.items() if v},
            "latency_ms": self._summ(self.latency_ms),
            "final_lag_frames": self.lag_frames[-1] if self.lag_frames else 0.0,
            "max_lag_frames_last_half": (
                float(max(self.lag_frames[len(self.lag_frames) // 2 :])) if self.lag_frames else 0.0
            ),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        write_text_atomic(path, json.dumps(self.to_dict(), indent=2))

    def summary(self) -> str:
        d = self.to_dict()
        parts = [
            f"{self.frames_processed} frames processed ({self.frames_tracked} tracked, "
            f"{self.frames_dropped} dropped) in {self.wall_s:.1f} s = {self.fps:.1f} FPS; ended by {self.ended_by}"
        ]
        st = d["stages_ms"]
        if st:
            parts.append(
                "per frame (median / p95 ms): "
                + ", ".join(f"{k} {v['median']:.1f}/{v['p95']:.1f}" for k, v in st.items())
            )
        if self.latency_ms:
            lat = d["latency_ms"]
            parts.append(
                f"latency arrival → model: median {lat['median']:.1f} ms, p95 {lat['p95']:.1f} ms"
            )
        return "\n".join(parts)
