"""Data that crosses the retarget → render/export boundary: the retargeted animation.

Imports nothing from the rest of the package. World coordinates are the source video's
pixels scaled by Eq. 11's ``scale_k = L.body_len / init_len`` (x right, y down); a 3D
model's third column is its own z, pointing toward the viewer, in model units.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

_AXIS = re.compile(r"^(up_axis|low_axis)\[(\d+)\]$")


@dataclass(frozen=True, eq=False)
class Animation:
    """The explicit model's vertices and control points at every output frame.

    Attributes
    ----------
    fps : float
        Output frame rate: the source's fps × (interp + 1).
    times : (N,) float64
        Output frame times in seconds, on the source's clock.
    source_index : (N,) float64
        Fractional source frame index (``MotionFrame.index`` units) of each output frame.
    vertices : (N, V, 2) or (N, V, 3) float32
        World positions of E.V: x right, y down, in source px × ``scale_k``; a 3D model's z
        (toward the viewer) in model units.
    controls : dict of str to (N, 2) float64
        World positions of the explicit model's control points E.C, keyed by motion-file
        names: ``center``, ``head``, ``tail``, ``l_fin``, ``r_fin``, ``jun_tl``, ``jun_tr``,
        ``jun_bl``, ``jun_br``, ``up_axis[0]`` … ``up_axis[u_num-1]``, ``low_axis[0]`` ….
    tracked : (N,) bool
        False where the pose was bridged or held over untracked source frames.
    world_size : (float, float)
        The world's width and height: the source's size × ``scale_k``.
    scale_k : float
        Eq. 11's ``L.body_len / init_len`` (model units per source pixel).
    meta : dict
        Retargeting settings (deform kind, interp, smoothing, init_len …), for reports.
    """

    fps: float
    times: np.ndarray
    source_index: np.ndarray
    vertices: np.ndarray
    controls: dict[str, np.ndarray]
    tracked: np.ndarray
    world_size: tuple[float, float]
    scale_k: float
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=np.float64)
        n = times.shape[0] if times.ndim == 1 else -1
        if n < 1:
            raise ValueError(f"times: expected a non-empty (N,) array, got shape {times.shape}")
        src = np.asarray(self.source_index, dtype=np.float64)
        verts = np.asarray(self.vertices, dtype=np.float32)
        tracked = np.asarray(self.tracked, dtype=bool)
        if src.shape != (n,):
            raise ValueError(f"source_index: expected shape ({n},), got {src.shape}")
        if tracked.shape != (n,):
            raise ValueError(f"tracked: expected shape ({n},), got {tracked.shape}")
        if verts.ndim != 3 or verts.shape[0] != n or verts.shape[2] not in (2, 3):
            raise ValueError(f"vertices: expected ({n}, V, 2|3), got {verts.shape}")
        controls: dict[str, np.ndarray] = {}
        for name, value in self.controls.items():
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != (n, 2):
                raise ValueError(f"controls[{name!r}]: expected shape ({n}, 2), got {arr.shape}")
            controls[name] = arr
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps: expected a positive number, got {self.fps!r}")
        if not (np.isfinite(self.scale_k) and self.scale_k > 0):
            raise ValueError(f"scale_k: expected a positive number, got {self.scale_k!r}")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "source_index", src)
        object.__setattr__(self, "vertices", verts)
        object.__setattr__(self, "tracked", tracked)
        object.__setattr__(self, "controls", controls)
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "scale_k", float(self.scale_k))
        ws = tuple(float(x) for x in self.world_size)
        if len(ws) != 2:
            raise ValueError(f"world_size: expected (width, height), got {self.world_size!r}")
        object.__setattr__(self, "world_size", ws)

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[1])

    @property
    def is_3d(self) -> bool:
        return self.vertices.shape[2] == 3

    def axis(self, name: str) -> np.ndarray:
        """Stack the ``up_axis[i]`` (or ``low_axis[i]``) controls: ``(N, n, 2)`` float64."""
        if name not in ("up_axis", "low_axis"):
            raise KeyError(f"axis: expected 'up_axis' or 'low_axis', got {name!r}")
        items = sorted(
            (int(m.group(2)), v)
            for k, v in self.controls.items()
            if (m := _AXIS.match(k)) and m.group(1) == name
        )
        if not items:
            return np.zeros((self.n_frames, 0, 2))
        return np.stack([v for _, v in items], axis=1)

    @property
    def source_fps(self) -> float:
        """The source's frame rate: ``fps / (interp + 1)`` (``meta['interp']``, 0 if absent)."""
        return self.fps / (int(self.meta.get("interp", 0) or 0) + 1)

    def resampled(self, fps: float) -> Animation:
        """This animation at ``fps``, over the source's duration (its frames × 1 / source_fps).

        Output frame k is at ``times[0] + k / fps``, for k < round(duration × fps), where
        the duration counts the last source frame's own 1 / source_fps (so a video of it
        lasts as long as the source); vertices, controls and ``source_index`` are linearly
        interpolated between the two nearest frames (the last one held past the end),
        ``tracked`` taken from the nearest. The same object when nothing changes.
        """
        fps = float(fps)
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps: expected a positive number, got {fps!r}")
        n = self.n_frames
        duration = (n - 1) / self.fps + 1.0 / self.source_fps
        n_out = max(1, int(round(duration * fps)))
        pos = np.minimum(np.arange(n_out) * (self.fps / fps), n - 1)
        if n_out == n and np.allclose(pos, np.arange(n), atol=1e-9):
            return self
        i0 = np.minimum(np.floor(pos + 1e-9).astype(np.int64), n - 1)
        i1 = np.minimum(i0 + 1, n - 1)
        a = np.clip(pos - i0, 0.0, 1.0)
        near = np.where(a < 0.5, i0, i1)

        def mix(x: np.ndarray) -> np.ndarray:
            w = a.reshape(-1, *([1] * (x.ndim - 1)))
            return x[i0] * (1 - w) + x[i1] * w

        from dataclasses import replace

        return replace(
            self,
            fps=fps,
            times=self.times[0] + np.arange(n_out) / fps,
            source_index=mix(self.source_index),
            vertices=mix(self.vertices.astype(np.float64)).astype(np.float32),
            controls={k: mix(v) for k, v in self.controls.items()},
            tracked=self.tracked[near],
            meta={**self.meta, "resampled_from_fps": self.fps},
        )

    def frame_controls(self, i: int) -> dict[str, np.ndarray]:
        """Control points of output frame ``i``: name → (2,) float64."""
        return {k: v[i] for k, v in self.controls.items()}
