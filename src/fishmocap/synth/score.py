"""Score a captured :class:`~fishmocap.motion.Motion` against synthetic ground truth.

Errors are in body lengths (``BL``); frames are matched by index. The thresholds in
:data:`THRESHOLDS` are the project's accuracy targets for the capture stage.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..motion import Motion

__all__ = ["THRESHOLDS", "CaptureScore", "score_capture"]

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


def _q(v: list[float], q: float) -> float:
    return float(np.percentile(v, q)) if v else float("nan")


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
    head, tail, axis, along, fins, junc, cen, ang = ([] for _ in range(8))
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
