"""Score a captured :class:`~fishmocap.motion.Motion` against synthetic ground truth.

Errors are in body lengths (``BL``); frames are matched by index. The thresholds in
:data:`THRESHOLDS` are the project's accuracy targets for the capture stage.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..motion import Motion

__all__ = [
    "LABEL_POINTS",
    "THRESHOLDS",
    "CaptureScore",
    "ClipLabels",
    "label_errors",
    "load_labels",
    "score_capture",
]

#: (attribute of CaptureScore, comparison, limit): the capture accuracy targets.
THRESHOLDS: tuple[tuple[str, str, float], ...] = (
    ("tracked_fraction", ">=", 0.99),
    ("head_median", "<=", 0.015),
    ("head_p95", "<=", 0.04),
    ("tail_median", "<=", 0.015),
    ("tail_p95", "<=", 0.04),
    ("head_tail_swaps", "<=", 0),
    ("axis_mean", "<=", 0.015),
    ("fin_median", "<=", 0.05),
    ("fin_swaps", "<=", 0),
    ("m_dir_median_deg", "<=", 5.0),
)


@dataclass(frozen=True)
class CaptureScore:
    """Accuracy of a capture against truth (lengths in BL, angles in degrees).

    Attributes
    ----------
    frames : int
        Frames scored (after the warm-up).
    tracked_fraction : float
        Fraction of the scored frames with a pose.
    head_median, head_p95, tail_median, tail_p95 : float
        Head / tail position error, median and 95th percentile.
    head_tail_swaps : int
        Frames whose captured head is nearer the true tail than the true head.
    axis_mean : float
        Mean distance of the captured ``up_axis`` / ``low_axis`` samples to the true
        midline.
    axis_along_median : float
        Median distance between corresponding captured and true axis samples (includes
        the error along the midline).
    fin_median, fin_p95 : float
        Pectoral fin tip error (both fins pooled).
    fin_swaps : int
        Frames whose captured fins fit the truth better swapped left ↔ right.
    junction_median : float
        Junction point error (all four pooled).
    center_median : float
        Centre error.
    m_dir_median_deg, m_dir_p95_deg : float
        Angle between captured and true ``m_dir``.
    """

    frames: int
    tracked_fraction: float
    head_median: float
    head_p95: float
    tail_median: float
    tail_p95: float
    head_tail_swaps: int
    axis_mean: float
    axis_along_median: float
    fin_median: float
    fin_p95: float
    fin_swaps: int
    junction_median: float
    center_median: float
    m_dir_median_deg: float
    m_dir_p95_deg: float

    def failures(self) -> list[str]:
        """The targets of :data:`THRESHOLDS` that this score misses, one line each."""
        out = []
        for name, op, limit in THRESHOLDS:
            v = getattr(self, name)
            ok = v >= limit if op == ">=" else v <= limit
            if not ok:
                out.append(f"{name} = {v:.4g} (target {op} {limit:g})")
        return out

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _dist_to_polyline(p: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1], line[1:]
    ab = b - a
    d = p[:, None, :] - a[None]
    t = np.clip(np.einsum("nmk,mk->nm", d, ab) / np.einsum("mk,mk->m", ab, ab), 0.0, 1.0)
    q = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(p[:, None, :] - q, axis=2), axis=1)


def _q(v: Sequence[float | np.floating[Any]], q: float) -> float:
    return float(np.percentile(np.asarray(v, dtype=np.float64), q)) if len(v) else float("nan")


def score_capture(
    captured: Motion, truth: Motion, *, body_length: float, skip_seconds: float = 1.0
) -> CaptureScore:
    """Compare a captured motion with the truth, frame by frame (matched by index).

    Parameters
    ----------
    captured : Motion
        What the capture stage produced (source pixels).
    truth : Motion
        The synthetic truth (e.g. ``SyntheticVideo.truth``); its medial axes must be set.
    body_length : float
        ``BL`` in pixels: every length is divided by it.
    skip_seconds : float
        Warm-up excluded from the score (background models learn first).

    Returns
    -------
    CaptureScore
    """
    if not body_length > 0:
        raise ValueError(f"body_length: expected a positive length, got {body_length!r}")
    bl = float(body_length)
    got = {f.index: f for f in captured.frames}
    head, tail, axis, along, fins, junc, cen, ang = (list[Any]() for _ in range(8))
    swaps = fin_swaps = tracked = n = 0
    for tf in truth.frames:
        if tf.time < skip_seconds or tf.pose is None:
            continue
        n += 1
        cf = got.get(tf.index)
        if cf is None or cf.pose is None:
            continue
        tracked += 1
        c, t = cf.pose, tf.pose
        head.append(np.linalg.norm(c.head - t.head) / bl)
        tail.append(np.linalg.norm(c.tail - t.tail) / bl)
        if np.linalg.norm(c.head - t.tail) < np.linalg.norm(c.head - t.head):
            swaps += 1
        if t.medial_axis is None:
            raise ValueError(f"truth frame {tf.index}: has no medial_axis (not synthetic truth?)")
        samples = np.vstack([c.up_axis, c.low_axis])
        axis.extend(_dist_to_polyline(samples, t.medial_axis) / bl)
        if c.up_axis.shape == t.up_axis.shape and c.low_axis.shape == t.low_axis.shape:
            along.extend(np.linalg.norm(samples - np.vstack([t.up_axis, t.low_axis]), axis=1) / bl)
        straight = np.linalg.norm(c.l_fin - t.l_fin) + np.linalg.norm(c.r_fin - t.r_fin)
        crossed = np.linalg.norm(c.l_fin - t.r_fin) + np.linalg.norm(c.r_fin - t.l_fin)
        if crossed < straight:
            fin_swaps += 1
        fins += [np.linalg.norm(c.l_fin - t.l_fin) / bl, np.linalg.norm(c.r_fin - t.r_fin) / bl]
        for name in ("jun_tl", "jun_tr", "jun_bl", "jun_br"):
            junc.append(np.linalg.norm(getattr(c, name) - getattr(t, name)) / bl)
        cen.append(np.linalg.norm(c.center - t.center) / bl)
        cosang = float(np.clip(np.dot(c.m_dir, t.m_dir), -1.0, 1.0))
        ang.append(float(np.degrees(np.arccos(cosang))))
    if n == 0:
        raise ValueError(f"truth: no frames after the {skip_seconds} s warm-up")
    return CaptureScore(
        frames=n,
        tracked_fraction=tracked / n,
        head_median=_q(head, 50),
        head_p95=_q(head, 95),
        tail_median=_q(tail, 50),
        tail_p95=_q(tail, 95),
        head_tail_swaps=swaps,
        axis_mean=float(np.mean(axis)) if axis else float("nan"),
        axis_along_median=_q(along, 50),
        fin_median=_q(fins, 50),
        fin_p95=_q(fins, 95),
        fin_swaps=fin_swaps,
        junction_median=_q(junc, 50),
        center_median=_q(cen, 50),
        m_dir_median_deg=_q(ang, 50),
        m_dir_p95_deg=_q(ang, 95),
    )


# --- hand labels of real clips ----------------------------------------------------------

#: Pose attributes a hand label may name (``tail_lobe_a``/``_b`` are kept but not scored).
LABEL_POINTS = ("head", "tail", "l_fin", "r_fin", "jun_tl", "jun_tr", "jun_bl", "jun_br")


@dataclass(frozen=True)
class ClipLabels:
    """Hand labels of one real clip (``tests/capture/data/labels/<clip>.json``).

    Attributes
    ----------
    clip : str
        Name of the clip (the file's stem).
    source : str
        The clip, relative to the shared data folder (e.g. ``video/trout.avi``).
    body_length : float
        A still body length of the fish, source pixels (the unit of every error).
    uncertainty : dict[str, float]
        The labeller's uncertainty of each point, pixels.
    points : dict[int, dict[str, (2,) float]]
        Frame index → point name → ``(x, y)`` source pixels.
    extra : dict
        Anything else the file holds (notes, the ``select`` point a user would pass…).
    """

    clip: str
    source: str
    body_length: float
    uncertainty: dict[str, float]
    points: dict[int, dict[str, np.ndarray]]
    extra: dict[str, Any]


def load_labels(path: Any) -> ClipLabels:
    """Read a hand-label file: ``{"clip", "source", "body_length_px", "uncertainty_px",
    "labels": [{"frame", "point", "x", "y"}, …], …}``."""
    import json
    from pathlib import Path

    doc = json.loads(Path(path).read_text())
    pts: dict[int, dict[str, np.ndarray]] = {}
    for r in doc["labels"]:
        pts.setdefault(int(r["frame"]), {})[str(r["point"])] = np.array([r["x"], r["y"]], float)
    known = {"clip", "source", "body_length_px", "uncertainty_px", "labels"}
    return ClipLabels(
        clip=str(doc["clip"]),
        source=str(doc["source"]),
        body_length=float(doc["body_length_px"]),
        uncertainty={k: float(v) for k, v in doc["uncertainty_px"].items()},
        points=dict(sorted(pts.items())),
        extra={k: v for k, v in doc.items() if k not in known},
    )


def label_errors(captured: Motion, labels: ClipLabels) -> dict[str, dict[int, float]]:
    """Per labelled point and frame, the capture's distance to the label in BL.

    A frame the capture did not track gives ``inf`` for every point labelled there.

    Returns
    -------
    dict[str, dict[int, float]]
        Point name → frame index → error (BL).
    """
    got = {f.index: f for f in captured.frames}
    out: dict[str, dict[int, float]] = {}
    for i, pts in labels.points.items():
        f = got.get(i)
        for name, xy in pts.items():
            if name not in LABEL_POINTS:
                continue
            if f is None or f.pose is None:
                e = float("inf")
            else:
                e = float(np.linalg.norm(getattr(f.pose, name) - xy)) / labels.body_length
            out.setdefault(name, {})[i] = e
    return out
