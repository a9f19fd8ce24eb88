"""Per-frame control points of the retargeted explicit model, as JSON.

Layout (``"format": "fishmocap.controls"``): one entry per *output* frame with the same
point names as the motion file (``center``, ``head``, … ``up_axis``, ``low_axis``), in
world units (source pixels × ``scale_k``, x right, y down). See docs/motion-format.md.
"""

from __future__ import annotations

import json
import os
import re
from typing import Any

import numpy as np

from .._atomic import write_text_atomic
from ..animation import Animation
from ..motion import Motion

_AXIS = re.compile(r"^(up_axis|low_axis)\[(\d+)\]$")


def controls_to_dict(
    anim: Animation, *, motion: Motion | None = None, ndigits: int = 3
) -> dict[str, Any]:
    """The JSON-ready dict of an :class:`~fishmocap.animation.Animation`'s control points."""
    singles = {k: np.asarray(v) for k, v in anim.controls.items() if not _AXIS.match(k)}
    axes: dict[str, list[tuple[int, np.ndarray]]] = {"up_axis": [], "low_axis": []}
    for k, v in anim.controls.items():
        m = _AXIS.match(k)
        if m:
            axes[m.group(1)].append((int(m.group(2)), np.asarray(v)))
    stacked = {
        name: np.stack([v for _, v in sorted(items, key=lambda t: t[0])], axis=1)
        for name, items in axes.items()
        if items
    }
    frames = []
    for i in range(len(anim.times)):
        f: dict[str, Any] = {
            "time": round(float(anim.times[i]), 6),
            "source_index": round(float(anim.source_index[i]), 4),
            "tracked": bool(anim.tracked[i]),
        }
        for k, v in singles.items():
            f[k] = np.round(v[i], ndigits).tolist()
        for k, v in stacked.items():
            f[k] = np.round(v[i], ndigits).tolist()
        frames.append(f)
    out: dict[str, Any] = {
        "format": "fishmocap.controls",
        "version": 1,
        "fps": float(anim.fps),
        "world_size": [float(anim.world_size[0]), float(anim.world_size[1])],
        "scale_k": float(anim.scale_k),
        "frames": frames,
    }
    if motion is not None:
        out["source"] = motion.source.to_dict()
    return out


def save_controls_json(
    anim: Animation, path: str | os.PathLike[str], *, motion: Motion | None = None
) -> None:
    """Write :func:`controls_to_dict` atomically."""
    write_text_atomic(
        path, json.dumps(controls_to_dict(anim, motion=motion), separators=(",", ":"))
    )
