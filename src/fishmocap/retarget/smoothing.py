"""Temporal treatment of motion parameters (§V C): bridging, interpolation, Kalman filtering.

All functions work on a ``(N, D)`` float array of per-frame values, one column per
coordinate, e.g. the motion parameters of :func:`fishmocap.retarget.twolevel.pose_parameters`
(centre, heading, segment angles — angles unwrapped through time). Smoothing those rather
than raw points keeps every retargeted bone length exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FishmocapError, NoFishError

__all__ = [
    "ConstantVelocityKalman",
    "KalmanParams",
    "SmoothingError",
    "bridge_untracked",
    "interpolate_frames",
    "kalman_noise",
    "kalman_smooth",
]


class SmoothingError(FishmocapError, ValueError):
    """Bad arrays or noise settings given to a smoothing function."""


@dataclass(frozen=True)
class KalmanParams:
    """Noise settings of the per-parameter constant-velocity Kalman filter.

    Attributes
    ----------
    position_noise : float
        Measurement noise std of a captured point, in units of the fish's body length
        (init_len); used for the centre and, through each segment's length, for its angle.
    position_accel : float
        Process noise: std of the centre's acceleration, body lengths / s².
    angle_noise : float
        Measurement noise std of the heading, and the floor of every segment angle's
        (radians). A segment of captured length ``s`` gets
        ``max(angle_noise, sqrt(2) * position_noise * init_len / s)``: short medial-axis
        segments have noisier angles.
    angle_accel : float
        Process noise: std of the angular acceleration, radians / s². A tail beating at
        f Hz with amplitude A reaches (2 π f)² A, e.g. ≈ 140 rad/s² at 3 Hz and 0.4 rad.
    """

    position_noise: float = 0.004
    position_accel: float = 10.0
    angle_noise: float = 0.01
    angle_accel: float = 200.0

    def __post_init__(self) -> None:
        for name in ("position_noise", "position_accel", "angle_noise", "angle_accel"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise SmoothingError(f"KalmanParams.{name}: expected a number >= 0, got {v!r}")


def kalman_noise(
    segment_lengths: np.ndarray, init_len: float, params: KalmanParams | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Process and measurement noise std per motion parameter (§V C), as documented.

    Parameters
    ----------
    segment_lengths : (u + l + 4,) float
        Captured length of each segment, in the motion-parameter order (up, low, head,
        tail, left fin, right fin), source px.
    init_len : float
        The fish's body length (Eq. 11's init_len), source px.
    params : KalmanParams, optional

    Returns
    -------
    process_noise, measurement_noise : (3 + u + l + 4,) float
        For ``[centre x, centre y, heading, segment angles...]``.
    """
    kp = params or KalmanParams()
    seg = np.asarray(segment_lengths, dtype=np.float64)
    pos_sd = kp.position_noise * init_len
    meas = np.r_[
        pos_sd,
        pos_sd,
        kp.angle_noise,
        np.maximum(kp.angle_noise, np.sqrt(2) * pos_sd / np.maximum(seg, 1e-9)),
    ]
    proc = np.r_[np.full(2, kp.position_accel * init_len), np.full(len(seg) + 1, kp.angle_accel)]
    return proc, meas


def _as_values(values: np.ndarray) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] < 1:
        raise SmoothingError(f"values: expected a non-empty (N, D) array, got shape {arr.shape}")
    return arr


def bridge_untracked(values: np.ndarray, tracked: np.ndarray, *, max_gap: int) -> np.ndarray:
    """Fill untracked rows: bridge short gaps linearly, hold the last pose over long ones.

    Parameters
    ----------
    values : (N, D) float array
        Per-frame values; rows where ``tracked`` is False are ignored.
    tracked : (N,) bool array
    max_gap : int
        Interior runs of at most ``max_gap`` untracked frames are linearly interpolated
        between their tracked neighbours; longer interior runs and trailing runs hold the
        last tracked row; leading runs take the first tracked row. Never a jump to zero.

    Returns
    -------
    (N, D) float64 array

    Raises
    ------
    NoFishError
        No row is tracked.
    """
    v = _as_values(values).copy()
    t = np.asarray(tracked, dtype=bool)
    if t.shape != (v.shape[0],):
        raise SmoothingError(f"tracked: expected shape ({v.shape[0]},), got {t.shape}")
    idx = np.nonzero(t)[0]
    if len(idx) == 0:
        raise NoFishError("motion: no tracked frame to bridge from")
    v[: idx[0]] = v[idx[0]]
    v[idx[-1] + 1 :] = v[idx[-1]]
    for a, b in zip(idx[:-1], idx[1:], strict=True):
        gap = b - a - 1
        if gap == 0:
            continue
        if gap <= max_gap:
            s = (np.arange(1, gap + 1) / (gap + 1))[:, None]
            v[a + 1 : b] = (1 - s) * v[a] + s * v[b]
        else:
            v[a + 1 : b] = v[a]
    return v


def interpolate_frames(values: np.ndarray, n_between: int) -> tuple[np.ndarray, np.ndarray]:
    """Insert ``n_between`` linearly interpolated rows between consecutive rows (§V C).

    Parameters
    ----------
    values : (N, D) float array
    n_between : int
        Rows inserted per interval (the paper uses 5); 0 returns a copy.

    Returns
    -------
    out : ((N - 1) * (n_between + 1) + 1, D) float64
    position : same length, float64
        Each output row's fractional position in input-row units (0, 1/(n+1), …, N - 1).
    """
    v = _as_values(values)
    if n_between < 0:
        raise SmoothingError(f"n_between: expected a whole number >= 0, got {n_between!r}")
    n = v.shape[0]
    pos = np.arange((n - 1) * (n_between + 1) + 1, dtype=np.float64) / (n_between + 1)
    lo = np.minimum(np.floor(pos).astype(np.int64), n - 1)
    hi = np.minimum(lo + 1, n - 1)
    s = (pos - lo)[:, None]
    return (1 - s) * v[lo] + s * v[hi], pos


class ConstantVelocityKalman:
    """A constant-velocity Kalman filter on D independent coordinates (causal, streaming).

    State per coordinate ``[x, dx/dt]``; white-acceleration process noise
    (``Q = a² [[dt⁴/4, dt³/2], [dt³/2, dt²]]``) and measurement ``z = x + noise(r²)``.

    Parameters
    ----------
    dim : int
        Number of coordinates D.
    dt : float
        Time step, seconds.
    process_noise : float or (D,) array
        Acceleration std ``a`` per coordinate (units / s²).
    measurement_noise : float or (D,) array
        Measurement std ``r`` per coordinate (units); 0 makes the filter return its input.
    """

    def __init__(
        self,
        dim: int,
        *,
        dt: float,
        process_noise: float | np.ndarray,
        measurement_noise: float | np.ndarray,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise SmoothingError(f"dt: expected a positive time step, got {dt!r}")
        a = np.broadcast_to(np.asarray(process_noise, dtype=np.float64), (dim,)).copy()
        r = np.broadcast_to(np.asarray(measurement_noise, dtype=np.float64), (dim,)).copy()
        if np.any(~np.isfinite(a)) or np.any(a < 0) or np.any(~np.isfinite(r)) or np.any(r < 0):
            raise SmoothingError("process_noise, measurement_noise: expected numbers >= 0")
        self.dim, self.dt = dim, float(dt)
        self._q = a[:, None, None] ** 2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])  # (D, 2, 2)
        self._r2 = r**2
        self._f = np.array([[1.0, dt], [0.0, 1.0]])
        self.x: np.ndarray | None = None  # (D, 2)
        self.p: np.ndarray | None = None  # (D, 2, 2)

    def predict(self) -> None:
        """Advance the state by ``dt`` (no measurement)."""
        if self.x is None or self.p is None:
            return
        f = self._f
        self.x = self.x @ f.T
        self.p = f @ self.p @ f.T + self._q

    def step(self, z: np.ndarray) -> np.ndarray:
        """Predict, then update with the measurement ``z`` (D,); returns the position (D,)."""
        z = np.asarray(z, dtype=np.float64)
        if self.x is None:
            self.x = np.stack([z, np.zeros_like(z)], axis=1)
            # Unknown velocity: a wide prior so that it is learnt from the first frames.
            vel_var = (self._r2 + 1.0) / self.dt**2 * 100.0
            self.p = np.zeros((self.dim, 2, 2))
            self.p[:, 0, 0] = self._r2
            self.p[:, 1, 1] = vel_var
            return z.copy()
        self.predict()
        assert self.p is not None and self.x is not None  # set above; not user input
        s = self.p[:, 0, 0] + self._r2
        exact = s <= 0.0  # r = 0 and no uncertainty left: the measurement is the state
        k = self.p[:, :, 0] / np.where(exact, 1.0, s)[:, None]  # (D, 2) gain
        k[exact] = [1.0, 0.0]
        k[self._r2 == 0.0, 0] = 1.0
        innov = z - self.x[:, 0]
        self.x = self.x + k * innov[:, None]
        # Joseph-free update is fine here: P stays symmetric PSD for 2x2 blocks.
        self.p = self.p - k[:, :, None] * self.p[:, None, 0, :]
        return self.x[:, 0].copy()


def kalman_smooth(
    values: np.ndarray,
    *,
    dt: float,
    process_noise: float | np.ndarray,
    measurement_noise: float | np.ndarray,
    backward: bool = False,
) -> np.ndarray:
    """Filter each column of ``values`` with a constant-velocity Kalman filter (§V C).

    Parameters
    ----------
    values : (N, D) float array
        Measurements per frame (filled: bridge untracked frames first).
    dt : float
        Frame interval, seconds.
    process_noise, measurement_noise : float or (D,) array
        See :class:`ConstantVelocityKalman`.
    backward : bool
        Add a Rauch–Tung–Striebel backward pass (offline, removes the causal filter's lag).

    Returns
    -------
    (N, D) float64 array
    """
    v = _as_values(values)
    n, d = v.shape
    kf = ConstantVelocityKalman(d, dt=dt, process_noise=process_noise, measurement_noise=measurement_noise)
    out = np.empty_like(v)
    if not backward:
        for i in range(n):
            out[i] = kf.step(v[i])
        return out
    xs = np.empty((n, d, 2))
    ps = np.empty((n, d, 2, 2))
    for i in range(n):
        kf.step(v[i])
        assert kf.x is not None and kf.p is not None  # set by step
        xs[i], ps[i] = kf.x, kf.p
    f = kf._f
    xs_s, ps_s = xs.copy(), ps.copy()
    for i in range(n - 2, -1, -1):
        x_pred = xs[i] @ f.T
        p_pred = f @ ps[i] @ f.T + kf._q
        # C = P_i F^T P_pred^-1 (2x2 per coordinate); pinv guards a singular P_pred.
        c = ps[i] @ f.T @ np.linalg.pinv(p_pred)
        xs_s[i] = xs[i] + np.einsum("dab,db->da", c, xs_s[i + 1] - x_pred)
        ps_s[i] = ps[i] + c @ (ps_s[i + 1] - p_pred) @ np.swapaxes(c, 1, 2)
    return xs_s[:, :, 0].copy()
