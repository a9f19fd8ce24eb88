"""Swimming kinematics from a captured motion: speed, heading, curvature, tail beats, bouts.

Everything is computed from the motion file's points only (the capture's medial-axis
samples ``up_axis``/``center``/``low_axis``, ``head``, ``tail`` and the pectoral fins),
so a motion captured elsewhere and imported works the same. The midline of a frame is
the ``P = u_num + l_num + 3`` points from the head to the tail::

    head, up_axis[-1], ..., up_axis[0], center, low_axis[0], ..., low_axis[-1], tail

Conventions (also in docs/kinematics.md)
----------------------------------------
* Lengths are in the source's pixels, or in mm with ``px_per_mm``; times in seconds;
  angles in degrees.
* ``heading`` is the direction from the centre to the head, measured in image
  coordinates from +x toward +y (0° = right, 90° = down): turning clockwise on screen
  is a positive ``turning_rate``.
* Bending toward the fish's own **left** is positive, for ``tail_angle``, the segment
  angles and ``curvature`` (``dθ/ds`` of the midline's tangent, head → tail, the sign of
  :mod:`fishmocap.synth.swim`'s ``kappa``).
* A **tail beat** is one full cycle of the tail angle (left → right → left, or the
  other way round), found with :func:`scipy.signal.find_peaks`; its ``frequency`` is
  ``1 / period`` between sub-frame (parabolic) extremum times, and its amplitudes are
  those of the cycle's fundamental: a least-squares fit of ``a + b t + c cos ωt + d sin ωt``
  over the cycle (``ω = 2π frequency``; the linear term takes up a turn's slow drift).
  The tail-tip and along-the-body amplitudes are of the lateral excursion about the
  swimming path (the centre low-passed below the beat frequency, its direction of travel).
* Frames that are untracked or below ``min_confidence`` are NaN. Gaps up to
  ``max_gap`` seconds are interpolated linearly (and flagged ``interpolated``); longer
  gaps split the motion into segments that are filtered separately and never
  interpolated across; beats never span a gap.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from scipy import signal

from ..errors import FishmocapError
from ..io.motionfile import load_motion
from ..motion import FishPose, Motion
from .kindata import Kinematics, KinematicsParams
from .plots import require_matplotlib, save_figures
from .tables import per_frame_table, write_tables

# compute_kinematics and kinematics_report are defined here; the data types (.kindata)
# and the tables (.tables) are imported from here by users
__all__ = [
    "Kinematics",
    "KinematicsParams",
    "compute_kinematics",
    "kinematics_report",
    "midline_points",
    "per_frame_table",
    "write_tables",
]


# --------------------------------------------------------------------------- helpers


def midline_points(pose: FishPose) -> np.ndarray:
    """The ``(P, 2)`` midline of a pose, head → tail (see the module docstring)."""
    return np.vstack([pose.head[None], pose.up_axis[::-1], pose.center[None], pose.low_axis, pose.tail[None]])


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ``[start, stop)`` runs of True."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _savgol(x: np.ndarray, window: int, deriv: int, dt: float) -> np.ndarray:
    """Savitzky–Golay smoothing/derivative along axis 0 of one segment (NaN if too short)."""
    n = x.shape[0]
    w = min(window, n if n % 2 else n - 1)
    if w < 5:
        return np.full(x.shape, np.nan)
    return signal.savgol_filter(x, w, 3 if w > 5 else 2, deriv=deriv, delta=dt, axis=0, mode="interp")


def _lowpass(x: np.ndarray, cutoff: float, fps: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass along axis 0 (the mean if too short)."""
    wn = cutoff / (0.5 * fps)
    if not 0.0 < wn < 1.0:
        return x.copy()
    sos = signal.butter(4, wn, output="sos")
    padlen = min(x.shape[0] - 1, int(round(fps / cutoff)))
    if x.shape[0] < 9:
        return np.broadcast_to(x.mean(axis=0), x.shape).copy()
    return signal.sosfiltfilt(sos, x, axis=0, padlen=padlen)


def _refine(x: np.ndarray, i: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sub-sample position and value of extrema at ``i`` by a parabola through 3 samples."""
    i = np.asarray(i, dtype=np.int64)
    ok = (i > 0) & (i < len(x) - 1)
    pos = i.astype(np.float64)
    val = x[i].astype(np.float64)
    j = i[ok]
    a, b, c = x[j - 1], x[j], x[j + 1]
    den = a - 2 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(np.abs(den) > 1e-12, 0.5 * (a - c) / den, 0.0)
    off = np.clip(off, -0.5, 0.5)
    pos[ok] = j + off
    val[ok] = b - 0.25 * (a - c) * off
    return pos, val


def _fit_amplitude(t: np.ndarray, y: np.ndarray, omega: float) -> np.ndarray:
    """Amplitude of the fundamental of ``y`` (n, k) over one cycle: a + b t + c cos + d sin."""
    tc = t - t.mean()
    A = np.stack([np.ones_like(tc), tc, np.cos(omega * tc), np.sin(omega * tc)], axis=1)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return np.hypot(coef[2], coef[3])


def _extrema(x: np.ndarray, prominence: float, distance: int) -> tuple[np.ndarray, np.ndarray]:
    """Alternating maxima/minima of ``x``: (indices, signs), same-sign runs keep the largest."""
    hi, _ = signal.find_peaks(x, prominence=prominence, distance=distance)
    lo, _ = signal.find_peaks(-x, prominence=prominence, distance=distance)
    idx = np.concatenate([hi, lo])
    sgn = np.concatenate([np.ones(len(hi)), -np.ones(len(lo))])
    order = np.argsort(idx, kind="stable")
    idx, sgn = idx[order], sgn[order]
    keep_i: list[int] = []
    keep_s: list[float] = []
    for i, s in zip(idx.tolist(), sgn.tolist(), strict=True):
        if keep_s and keep_s[-1] == s:
            if s * x[i] > s * x[keep_i[-1]]:
                keep_i[-1] = i
            continue
        keep_i.append(i)
        keep_s.append(s)
    return np.asarray(keep_i, dtype=np.int64), np.asarray(keep_s)


def path_offset(points: np.ndarray, path: np.ndarray, reach: float) -> np.ndarray:
    """Signed distance of ``points`` (N, K, 2) from the polyline ``path`` (N, 2).

    For frame ``i`` only the part of the path within ``reach`` (arc length) of
    ``path[i]`` is searched, so a loop of the path elsewhere is never the nearest.
    Positive toward the path's left (its direction of travel; x right, y down).
    """
    n, k = points.shape[0], points.shape[1]
    out = np.full((n, k), np.nan)
    if n < 2:
        return out
    seg_a, seg_b = path[:-1], path[1:]
    ab = seg_b - seg_a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    s = np.concatenate([[0.0], np.cumsum(np.sqrt(ab2))])
    lo = np.searchsorted(s, s - reach, side="left")
    hi = np.searchsorted(s, s + reach, side="right")
    for i in range(n):
        j0, j1 = max(min(lo[i], n - 2), 0), max(min(hi[i], n - 1), lo[i] + 1)
        a, d, d2 = seg_a[j0:j1], ab[j0:j1], ab2[j0:j1]
        rel = points[i][:, None, :] - a[None]  # (K, S, 2)
        t = np.clip(np.einsum("ksj,sj->ks", rel, d) / d2, 0.0, 1.0)
        diff = rel - t[..., None] * d[None]
        dist2 = np.einsum("ksj,ksj->ks", diff, diff)
        best = np.argmin(dist2, axis=1)
        dd = d[best]
        cross = diff[np.arange(k), best, 0] * dd[:, 1] - diff[np.arange(k), best, 1] * dd[:, 0]
        out[i] = np.sign(cross) * np.sqrt(dist2[np.arange(k), best])
    return out


# --------------------------------------------------------------------------- main


def compute_kinematics(motion: Motion, params: KinematicsParams | None = None) -> Kinematics:
    """Per-frame and per-beat swimming kinematics of ``motion`` (module docstring).

    Parameters
    ----------
    motion : Motion
        A captured (or imported, or generated) motion.
    params : KinematicsParams, optional

    Returns
    -------
    Kinematics

    Raises
    ------
    FishmocapError
        The motion has no tracked frame, or no frame rate.
    """
    p = params or KinematicsParams()
    frames = motion.frames
    fps = float(p.fps or motion.source.fps)
    if not frames:
        raise FishmocapError("kinematics: the motion has no frames")
    if not (math.isfinite(fps) and fps > 0):
        raise FishmocapError(f"kinematics: the motion's fps must be positive, got {fps!r}")
    dt = 1.0 / fps
    scale = 1.0 / p.px_per_mm if p.px_per_mm else 1.0
    unit = "mm" if p.px_per_mm else "px"
    N = len(frames)
    first = next((f.pose for f in frames if f.pose is not None), None)
    if first is None:
        raise FishmocapError("kinematics: the motion has no tracked frame")
    P = first.u_num + first.l_num + 3

    conf = np.array([f.confidence for f in frames], dtype=np.float64)
    good = np.array([f.pose is not None and float(f.confidence or 0.0) >= p.min_confidence for f in frames])
    mid = np.full((N, P, 2), np.nan)
    fins = np.full((N, 2, 2), np.nan)  # left/right fin tip
    bases = np.full((N, 2, 2), np.nan)  # left/right fin base: middle of its junctions
    for i, f in enumerate(frames):
        if good[i] and f.pose is not None:
            pose = f.pose
            pts = midline_points(pose)
            if pts.shape[0] != P:
                raise FishmocapError(
                    f"kinematics: frame {f.index} has {pts.shape[0]} midline points, expected {P}"
                )
            mid[i] = pts
            fins[i, 0], fins[i, 1] = pose.l_fin, pose.r_fin
            bases[i, 0] = 0.5 * (pose.jun_tl + pose.jun_bl)
            bases[i, 1] = 0.5 * (pose.jun_tr + pose.jun_br)
    mid *= scale
    fins *= scale
    bases *= scale

    # Short gaps: linear interpolation between the tracked frames on either side.
    interpolated = np.zeros(N, bool)
    max_gap_frames = int(math.floor(p.max_gap * fps + 1e-9))
    for a, b in _runs(~good):
        if a > 0 and b < N and (b - a) <= max_gap_frames:
            w = (np.arange(a, b) - (a - 1)) / (b - (a - 1))
            for arr in (mid, fins, bases):
                arr[a:b] = arr[a - 1] + w[:, None, None] * (arr[b] - arr[a - 1])
            interpolated[a:b] = True
    valid = good | interpolated
    segs = _runs(valid)
    seg_id = np.full(N, -1, np.int64)
    for k, (a, b) in enumerate(segs):
        seg_id[a:b] = k

    # Geometry per frame (NaN where invalid).
    center = mid[:, first.u_num + 1]
    head, tail = mid[:, 0], mid[:, -1]
    seg_vec = np.diff(mid, axis=1)  # (N, P-1, 2), head → tail
    seg_len = np.linalg.norm(seg_vec, axis=2)
    theta = np.degrees(np.arctan2(seg_vec[..., 1], seg_vec[..., 0]))
    ant = center - head
    th_ant = np.degrees(np.arctan2(ant[:, 1], ant[:, 0]))
    post = tail - center
    th_post = np.degrees(np.arctan2(post[:, 1], post[:, 0]))
    tail_angle = _wrap_deg(th_post - th_ant)
    segment_angle = _wrap_deg(theta - th_ant[:, None])
    turn = np.radians(_wrap_deg(np.diff(theta, axis=1)))
    curvature = turn / (0.5 * (seg_len[:, :-1] + seg_len[:, 1:]))
    length = seg_len.sum(axis=1)
    body_length = float(np.nanmedian(length))
    cum = np.concatenate([np.zeros((N, 1)), np.cumsum(seg_len, axis=1)], axis=1)
    arc = np.nanmedian(cum / length[:, None], axis=0)
    heading = _wrap_deg(th_ant + 180.0)
    rear = ant / np.linalg.norm(ant, axis=1, keepdims=True)
    # Fin angles from the rearward midline tangent at the fin's base (the body's yaw
    # within a tail beat then does not leak into the fin beat), unsigned.
    seg_mid = 0.5 * (mid[:, 1:] + mid[:, :-1])
    with np.errstate(invalid="ignore"):
        tang = seg_vec / seg_len[..., None]
    fin_angle = np.full((N, 2), np.nan)
    rows = np.flatnonzero(valid)
    for fi in range(2):
        d2 = np.sum((seg_mid[rows] - bases[rows, fi][:, None, :]) ** 2, axis=2)
        near = tang[rows, np.argmin(d2, axis=1)]
        fv = fins[rows, fi] - bases[rows, fi]
        fv /= np.linalg.norm(fv, axis=1, keepdims=True)
        fin_angle[rows, fi] = np.degrees(np.arccos(np.clip(np.sum(fv * near, axis=1), -1.0, 1.0)))

    velocity = np.full((N, 2), np.nan)
    speed_acc = np.full(N, np.nan)
    turning = np.full(N, np.nan)
    smooth_tail = np.full(N, np.nan)
    win = max(5, int(round(p.smooth_window * fps)) | 1)
    for a, b in segs:
        velocity[a:b] = _savgol(center[a:b], win, 1, dt)
        smooth_tail[a:b] = _savgol(tail_angle[a:b], win, 0, dt) if b - a >= 5 else tail_angle[a:b]
    speed = np.linalg.norm(velocity, axis=1)
    for a, b in segs:
        speed_acc[a:b] = _savgol(speed[a:b], win, 1, dt)

    # Tail beats: alternating extrema of the tail angle, within a segment.
    prom = 2.0 * p.min_beat_amplitude
    dist = max(1, int(0.5 * fps / 60.0))  # extrema at most 120 per second apart
    ext_t: list[np.ndarray] = []
    cycles: list[tuple[int, float, float, int]] = []  # (segment, t0, t2, side)
    for k, (a, b) in enumerate(segs):
        x = smooth_tail[a:b]
        if b - a < 5 or not np.isfinite(x).all():
            continue
        idx, sgn = _extrema(x, prom, dist)
        if len(idx) < 3:
            continue
        pos, _ = _refine(x, idx)
        t_ext = (a + pos) * dt
        ext_t.append(t_ext)
        j = 0
        while j + 2 < len(idx):
            t0, t1, t2 = t_ext[j], t_ext[j + 1], t_ext[j + 2]
            if t2 - t0 <= p.max_beat_period and max(t1 - t0, t2 - t1) <= 0.75 * p.max_beat_period:
                cycles.append((k, float(t0), float(t2), int(sgn[j])))
                j += 2
            else:
                j += 1
    freq = np.array([1.0 / (c[2] - c[1]) for c in cycles]) if cycles else np.zeros(0)
    f_ref = float(np.median(freq)) if freq.size else 1.0

    # The swimming path: the centre low-passed well below the beat frequency (the
    # filtered beat is < 1 % of the centre's and the head's lateral oscillation).
    cutoff = 0.3 * f_ref
    path = np.full((N, 2), np.nan)
    path_dir = np.full((N, 2), np.nan)
    head_dir = -rear  # toward the head
    for a, b in segs:
        path[a:b] = _lowpass(center[a:b], cutoff, fps)
        hd = _lowpass(head_dir[a:b], cutoff, fps)
        # Turning rate of the low-passed heading: the head's yaw within a beat is not a turn.
        turning[a:b] = _savgol(np.degrees(np.unwrap(np.arctan2(hd[:, 1], hd[:, 0]))), win, 1, dt)
        v = _savgol(path[a:b], win, 1, dt)
        sp = np.linalg.norm(v, axis=1)
        use_v = np.isfinite(sp) & (sp > p.rest_speed * body_length)
        d = np.where(use_v[:, None], v, hd)
        path_dir[a:b] = d / np.linalg.norm(d, axis=1, keepdims=True)
    path_vel = np.full((N, 2), np.nan)
    for a, b in segs:
        path_vel[a:b] = _savgol(path[a:b], win, 1, dt)
    path_speed = np.linalg.norm(path_vel, axis=1)
    left = np.stack([path_dir[:, 1], -path_dir[:, 0]], axis=1)  # the path's left (x right, y down)
    # Resting: from the line through the centre along the heading; swimming: from the
    # path curve itself (a turning fish's tail trails along the curve, not the tangent).
    lateral = np.einsum("npk,nk->np", mid - path[:, None, :], left)
    for a, b in segs:
        moving = np.flatnonzero(np.nan_to_num(path_speed[a:b]) > p.rest_speed * body_length)
        if moving.size:
            lateral[a + moving] = path_offset(mid[a:b], path[a:b], 1.2 * body_length)[moving]

    # Per-beat amplitudes: the fundamental of each cycle.
    B = len(cycles)
    beats: dict[str, np.ndarray] = {
        "start": np.array([c[1] for c in cycles]),
        "end": np.array([c[2] for c in cycles]),
        "frequency": freq,
        "side": np.array([c[3] for c in cycles], dtype=np.int64),
        "tail_angle_amplitude": np.full(B, np.nan),
        "tail_amplitude": np.full(B, np.nan),
        "body_amplitude": np.full((B, P), np.nan),
    }
    t_all = np.arange(N) * dt
    for j, (_, t0, t2, _) in enumerate(cycles):
        i0, i2 = int(math.floor(t0 * fps)), int(math.ceil(t2 * fps)) + 1
        sl = slice(max(i0, 0), min(i2, N))
        tt = t_all[sl]
        if len(tt) < 6:
            continue
        om = 2.0 * math.pi * freq[j]
        beats["tail_angle_amplitude"][j] = _fit_amplitude(tt, tail_angle[sl][:, None], om)[0]
        amp = _fit_amplitude(tt, lateral[sl], om) if np.isfinite(lateral[sl]).all() else np.full(P, np.nan)
        beats["body_amplitude"][j] = amp
        beats["tail_amplitude"][j] = amp[-1]

    # Pectoral fin beats: maxima of each fin's (smoothed) angle. Not where the angle
    # jumps about more from frame to frame than it swings (fins too small or too blurred
    # for the capture to follow): NaN there, rather than counting noise as beats.
    fin_freq = np.full(2, np.nan)
    for fi in range(2):
        x_all = fin_angle[valid, fi]
        if x_all.size < 9:
            continue
        swing = float(np.percentile(x_all, 95) - np.percentile(x_all, 5))
        # A sampled sine's second differences are 2 pi f / fps times its first (< 1 up to
        # fps / 6); white noise's are larger than its first differences.
        d1 = float(np.median(np.abs(np.diff(x_all))))
        d2 = float(np.median(np.abs(np.diff(x_all, 2))))
        if swing < 2.0 * p.min_fin_amplitude or d2 > d1:
            continue
        periods: list[float] = []
        for a, b in segs:
            x = fin_angle[a:b, fi]
            if b - a < 9 or not np.isfinite(x).all():
                continue
            xs = _savgol(x, win, 0, dt)
            idx, _ = signal.find_peaks(xs, prominence=2.0 * p.min_fin_amplitude)
            if len(idx) >= 2:
                pos, _ = _refine(xs, idx)
                periods.extend(np.diff(pos * dt).tolist())
        if periods:
            fin_freq[fi] = 1.0 / float(np.median(periods))

    # Bouts: swimming where the path moves or the tail beats; short bouts merge.
    active = np.zeros(N, bool)
    active |= np.nan_to_num(path_speed) > p.rest_speed * body_length
    for _, t0, t2, _ in cycles:
        active[int(t0 * fps) : int(math.ceil(t2 * fps)) + 1] = True
    times = (
        np.array([f.index for f in frames], dtype=np.float64) / fps
        if p.fps
        else np.array([f.time for f in frames], dtype=np.float64)
    )
    t_first = float(times[0])
    bouts = _bouts(active, valid, segs, fps, p.min_bout, t_first)
    beats["start"] = beats["start"] + t_first
    beats["end"] = beats["end"] + t_first

    return Kinematics(
        unit=unit,
        fps=fps,
        body_length=body_length,
        frame=np.array([f.index for f in frames], dtype=np.int64),
        time=times,
        valid=valid,
        interpolated=interpolated,
        confidence=conf,
        segment=seg_id,
        position=center,
        velocity=velocity,
        speed=speed,
        acceleration=speed_acc,
        path_speed=path_speed,
        heading=heading,
        turning_rate=turning,
        tail_angle=tail_angle,
        segment_angle=segment_angle,
        curvature=curvature,
        arc=arc,
        lateral=lateral,
        fin_angle=fin_angle,
        beats=beats,
        fin_beat_frequency=fin_freq,
        bouts=bouts,
        params=p,
    )


def _bouts(
    active: np.ndarray,
    valid: np.ndarray,
    segs: list[tuple[int, int]],
    fps: float,
    min_bout: float,
    t_first: float,
) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    n_min = max(1, int(round(min_bout * fps)))
    for a, b in segs:
        lab = active[a:b].copy()
        # Runs shorter than min_bout take their neighbours' kind (the shortest first).
        changed = True
        while changed:
            changed = False
            runs = _runs(lab) + _runs(~lab)
            runs.sort(key=lambda r: r[1] - r[0])
            for r0, r1 in runs:
                if r1 - r0 < n_min and not (r0 == 0 and r1 == len(lab)):
                    lab[r0:r1] = ~lab[r0]
                    changed = True
                    break
        for kind, m in (("swim", lab), ("rest", ~lab)):
            for r0, r1 in _runs(m):
                out.append({"kind": kind, "start": t_first + (a + r0) / fps, "end": t_first + (a + r1) / fps})
    out.sort(key=lambda d: d["start"])
    return out



def kinematics_report(
    motion: Motion | str | os.PathLike[str],
    outdir: str | os.PathLike[str],
    *,
    params: KinematicsParams | None = None,
    figures: bool = True,
    title: str | None = None,
) -> tuple[Kinematics, dict[str, Any]]:
    """Compute the kinematics of a motion (or motion file) and write its report folder:
    the tables of :func:`write_tables` and, with ``figures``, the figures of
    :func:`fishmocap.science.plots.save_figures`."""
    if not isinstance(motion, Motion):
        title = title or str(motion)
        motion = load_motion(motion)
    if figures:
        require_matplotlib()  # before any work
    kin = compute_kinematics(motion, params)
    paths = write_tables(kin, outdir)
    if figures:
        paths.update(save_figures(kin, outdir, title=title))
    return kin, paths
