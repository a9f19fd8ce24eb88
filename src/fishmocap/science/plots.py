"""Figures of a :class:`~fishmocap.science.kinematics.Kinematics` (matplotlib, no display).

Figures are built on :class:`matplotlib.figure.Figure` directly (the Agg canvas; no
``pyplot`` state, safe in worker processes and threads), every axis labelled with its
unit. ``save_figures`` writes ``trajectory.png``, ``tail_angle.png``,
``curvature.png`` and the one-page ``summary.png`` / ``summary.pdf``, each atomically.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_path
from ..errors import MissingDependencyError
from .kindata import Kinematics

__all__ = [
    "require_matplotlib",
    "plot_trajectory",
    "plot_tail_angle",
    "plot_curvature",
    "summary_figure",
    "save_figures",
]


def require_matplotlib() -> None:
    """Raise a one-line error when matplotlib (the ``kinematics`` extra) is absent."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise MissingDependencyError(
            "kinematics figures need matplotlib: pip install 'fishmocap[kinematics]'"
        ) from None


def _figure(w: float, h: float) -> Any:
    require_matplotlib()
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), layout="constrained")


def plot_trajectory(kin: Kinematics, ax: Any) -> Any:
    """The centre's path coloured by speed (image orientation: y down)."""
    from matplotlib.collections import LineCollection

    u = kin.unit
    xy = kin.position
    seg = np.stack([xy[:-1], xy[1:]], axis=1)
    sp = 0.5 * (kin.speed[:-1] + kin.speed[1:])
    ok = np.isfinite(seg).all(axis=(1, 2)) & np.isfinite(sp)
    lc = LineCollection(seg[ok], cmap="viridis", linewidths=2)
    lc.set_array(sp[ok])
    ax.add_collection(lc)
    if ok.any():
        pts = seg[ok].reshape(-1, 2)
        pad = 0.05 * max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]), 1e-6)
        ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
        ax.set_ylim(pts[:, 1].max() + pad, pts[:, 1].min() - pad)  # y down, as the video
        first = np.flatnonzero(np.isfinite(xy).all(axis=1))[0]
        ax.plot(*xy[first], "o", color="k", ms=5, label="start")
        ax.legend(loc="best", fontsize=8)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"x ({u})")
    ax.set_ylabel(f"y ({u}, down)")
    ax.set_title("trajectory of the centre")
    cb = ax.figure.colorbar(lc, ax=ax, shrink=0.85)
    cb.set_label(f"speed ({u}/s)")
    return ax


def plot_tail_angle(kin: Kinematics, ax: Any) -> Any:
    """Tail angle over time, each beat's span shaded and its start marked."""
    ax.plot(kin.time, kin.tail_angle, color="C0", lw=1.2, label="tail angle")
    b = kin.beats
    for j in range(kin.n_beats):
        ax.axvspan(b["start"][j], b["end"][j], color="C1" if j % 2 else "C2", alpha=0.12, lw=0)
    if kin.n_beats:
        y = np.interp(b["start"], kin.time, np.nan_to_num(kin.tail_angle))
        ax.plot(b["start"], y, "v", color="C3", ms=4, label=f"beat starts ({kin.n_beats})")
    for x in kin.bouts:
        if x["kind"] == "rest":
            ax.axvspan(x["start"], x["end"], color="0.5", alpha=0.2, lw=0)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tail angle (deg, + = fish's left)")
    ax.set_title("tail angle and tail beats (grey: rest)")
    ax.legend(loc="upper right", fontsize=8)
    return ax


def plot_curvature(kin: Kinematics, ax: Any) -> Any:
    """Kymograph: midline curvature over time (x) and along the body (y, head at top)."""
    u = kin.unit
    c = kin.curvature * kin.body_length  # 1/BL: comparable between fish
    arc = kin.arc[1:-1]
    lim = float(np.nanpercentile(np.abs(c), 95)) if np.isfinite(c).any() else 1.0
    t = kin.time
    dt = 1.0 / kin.fps
    extent_t = (t[0] - 0.5 * dt, t[-1] + 0.5 * dt)
    edges = np.concatenate([[0.0], 0.5 * (arc[1:] + arc[:-1]), [1.0]])
    tt = np.concatenate([[extent_t[0]], 0.5 * (t[1:] + t[:-1]), [extent_t[1]]])
    m = ax.pcolormesh(
        tt, edges, np.ma.masked_invalid(c.T), cmap="RdBu_r", vmin=-lim, vmax=lim, shading="flat"
    )
    ax.set_ylim(1.0, 0.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position along the body (head 0 → tail 1)")
    ax.set_title(f"midline curvature (body length {kin.body_length:.1f} {u})")
    cb = ax.figure.colorbar(m, ax=ax, shrink=0.85)
    cb.set_label("curvature (1/body length, + = left)")
    return ax


def summary_figure(kin: Kinematics, *, title: str | None = None) -> Any:
    """One page: trajectory, speed, tail angle with beats, kymograph, amplitude along the
    body, and the summary's numbers."""
    u = kin.unit
    fig = _figure(11.0, 8.5)
    gs = fig.add_gridspec(3, 2)
    plot_trajectory(kin, fig.add_subplot(gs[0, 0]))
    ax = fig.add_subplot(gs[0, 1])
    ax.plot(kin.time, kin.speed, lw=0.8, color="0.6", label="centre")
    ax.plot(kin.time, kin.path_speed, lw=1.4, color="C0", label="path")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"speed ({u}/s)")
    ax.legend(fontsize=8)
    ax.set_title("speed")
    plot_tail_angle(kin, fig.add_subplot(gs[1, :]))
    plot_curvature(kin, fig.add_subplot(gs[2, 0]))
    ax = fig.add_subplot(gs[2, 1])
    amp = kin.beats["body_amplitude"]
    if len(amp) and np.isfinite(amp).any():
        ax.plot(kin.arc, np.nanmedian(amp, axis=0), "o-", ms=3)
    ax.set_xlabel("position along the body (head 0 → tail 1)")
    ax.set_ylabel(f"lateral amplitude ({u})")
    s = kin.summary()

    def f(v: Any, fmt: str) -> str:
        return "–" if v is None else format(v, fmt)

    bl = s[f"body_length_{u}"]
    speed = s[f"mean_path_speed_{u}_per_s"]
    tail = s[f"tail_amplitude_{u}"]
    fins = f"{f(s['fin_beat_frequency_left_hz'], '.2f')} / {f(s['fin_beat_frequency_right_hz'], '.2f')}"
    text = (
        f"{s['frames']} frames, {s['duration_s']:.2f} s at {s['fps']:.4g} fps, "
        f"tracked {100 * s['tracked_fraction']:.1f} %\n"
        f"body length {f(bl, '.1f')} {u}; mean speed {f(speed, '.1f')} {u}/s "
        f"({f(s['mean_speed_bl_per_s'], '.2f')} BL/s)\n"
        f"{s['tail_beats']} tail beats: {f(s['tail_beat_frequency_hz'], '.2f')} Hz, "
        f"tail {f(tail, '.2f')} {u} "
        f"({f(s['tail_amplitude_bl'], '.3f')} BL), {f(s['tail_angle_amplitude_deg'], '.1f')}°\n"
        f"fin beats L/R {fins} Hz; bouts: {s['swim_bouts']} swim, {s['rest_bouts']} rest"
    )
    ax.set_title("tail-beat amplitude along the body (median)")
    fig.suptitle((title + "\n" if title else "") + text, fontsize=9, ha="left", x=0.01)
    return fig


def _save(fig: Any, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format=path.suffix[1:])
    return path


def save_figures(
    kin: Kinematics, outdir: str | os.PathLike[str], *, title: str | None = None
) -> dict[str, Path]:
    """Write the figures into ``outdir`` (created); returns their paths by name."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    fig = _figure(6.5, 5.0)
    plot_trajectory(kin, fig.add_subplot())
    paths["trajectory"] = _save(fig, out / "trajectory.png")
    fig = _figure(10.0, 3.5)
    plot_tail_angle(kin, fig.add_subplot())
    paths["tail_angle"] = _save(fig, out / "tail_angle.png")
    fig = _figure(10.0, 4.0)
    plot_curvature(kin, fig.add_subplot())
    paths["curvature"] = _save(fig, out / "curvature.png")
    fig = summary_figure(kin, title=title)
    paths["summary_png"] = _save(fig, out / "summary.png")
    paths["summary_pdf"] = _save(fig, out / "summary.pdf")
    return paths
