"""Swimming kinematics of the synthetic fish: a travelling curvature wave, slow turns,
a varying forward speed and steering away from the frame's walls.

The body bends as ``kappa(s, t) = A(s) sin(2 pi s / lambda - phi(t)) + kappa_turn(t)``
(the wave runs from head to tail, its amplitude grows toward the tail, ``phi`` advances
at the tail-beat frequency of 2–4 Hz); ``kappa_turn = -omega / v`` bends the body along
the path it turns on. The silhouette's area-weighted centre moves along the heading at
speed ``v(t)``; the body is rotated so that its width-weighted mean direction is the
heading, which gives the head its natural recoil yaw.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .body import FinState, FishBody, FishShape, Midline

__all__ = ["SwimParams", "swim"]


@dataclass(frozen=True)
class SwimParams:
    """Options of the swimming motion (lengths in body lengths ``BL``, times in seconds).

    Attributes
    ----------
    speed : float
        Mean forward speed, BL/s.
    speed_variation : float
        Relative amplitude of the slow speed changes.
    tail_beat_hz : tuple[float, float]
        Tail-beat frequency range; the frequency follows the speed.
    wave_amplitude : float
        Curvature amplitude of the body wave at the tail, 1/BL.
    wavelength : float
        Body-wave wavelength, BL.
    turn_rate : float
        Amplitude of the slow wandering turns, rad/s.
    max_turn_rate : float
        Cap on the turn rate, rad/s.
    max_curvature : float
        Soft cap on the body curvature, 1/BL (keeps the caudal lobes from folding).
    fin_hz : tuple[float, float]
        Pectoral-fin flapping frequency range.
    fin_angle : tuple[float, float]
        Range of the pectoral fins' angle from the rearward axis, degrees.
    segments : int
        Number of midline segments.
    start : (x, y, heading) or None
        Start position of the body's centre (pixels) and heading (radians); None: a
        random place in the middle of the frame, a random heading.
    wall_reach : float
        Walls start steering the fish away at this distance from the point ahead of its
        head, BL (small: the fish swims into the wall and along it).
    edge_margin : float or None
        The silhouette is kept at least this many pixels inside the frame (None: 3).
    c_bend_every : float
        Seconds between C-bends (0: none): the body curls into a C whose head-to-tail
        distance falls to ``c_bend_chord`` BL, counter-bends and turns away (a C-start).
    c_bend_chord : float
        Head-to-tail distance at the C-bend's peak, BL.
    """

    speed: float = 0.9
    speed_variation: float = 0.35
    tail_beat_hz: tuple[float, float] = (2.0, 4.0)
    wave_amplitude: float = 3.4
    wavelength: float = 1.05
    turn_rate: float = 0.7
    max_turn_rate: float = 2.2
    max_curvature: float = 6.0
    fin_hz: tuple[float, float] = (0.8, 1.6)
    fin_angle: tuple[float, float] = (38.0, 78.0)
    segments: int = 300
    start: tuple[float, float, float] | None = None
    wall_reach: float = 1.3
    edge_margin: float | None = None
    c_bend_every: float = 0.0
    c_bend_chord: float = 0.4


class _Smooth:
    """A smooth zero-mean random signal: a sum of a few sinusoids, amplitude ~1."""

    def __init__(self, rng: np.random.Generator, fmin: float, fmax: float, k: int = 3) -> None:
        self.f = rng.uniform(fmin, fmax, k)
        self.p = rng.uniform(0.0, 2.0 * np.pi, k)
        self.a = rng.uniform(0.5, 1.0, k)
        self.a /= np.sqrt(np.sum(self.a**2) / 2.0)

    def __call__(self, t: float) -> float:
        return float(np.sum(self.a * np.sin(2.0 * np.pi * self.f * t + self.p)))


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


def _place(kappa: np.ndarray, ds: float, shape: FishShape, heading: float, pos: np.ndarray) -> Midline:
    """The midline of curvature ``kappa`` rotated/shifted so its weighted centre is at
    ``pos`` and its weighted mean head direction is ``heading``."""
    local = Midline.from_curvature(kappa, ds, origin=np.zeros(2), theta0=0.0)
    n = len(kappa)
    u = (np.arange(n + 1)) / n
    w = shape.body_half_width(u)
    seg_th = local.theta
    mean_tail_dir = np.arctan2(np.sum(w * np.sin(seg_th)), np.sum(w * np.cos(seg_th)))
    rot = heading - (mean_tail_dir + np.pi)
    c = np.sum(local.nodes * w[:, None], axis=0) / np.sum(w)
    cr, sr = np.cos(rot), np.sin(rot)
    c_rot = np.array([cr * c[0] - sr * c[1], sr * c[0] + cr * c[1]])
    return local.transformed(rot, pos - c_rot)


def _c_bend_curvature(chord: float) -> float:
    """Uniform curvature (1/BL) whose arc of length 1 has this head-to-tail chord."""
    # chord = sin(k/2) / (k/2) for an arc of length 1 and curvature k.
    lo, hi = 1e-6, 2.0 * np.pi
    for _ in range(60):
        k = 0.5 * (lo + hi)
        if np.sin(0.5 * k) / (0.5 * k) > chord:
            lo = k
        else:
            hi = k
    return 0.5 * (lo + hi)


def _c_bend_profile(t: float, every: float) -> tuple[float, float]:
    """(bend, turn rate factor) of a C-start at time ``t``: the first event at
    ``0.5 every``; 0.2 s into the C, 0.15 s back through a counter-bend, 0.25 s out."""
    if every <= 0:
        return 0.0, 0.0
    tau = (t - 0.5 * every) % every
    if t < 0.5 * every or tau > 0.6:
        return 0.0, 0.0
    if tau < 0.2:
        return float(np.sin(0.5 * np.pi * tau / 0.2)), 1.0
    if tau < 0.35:
        r = (tau - 0.2) / 0.15
        return float(np.cos(np.pi * r) * (1.0 - 0.6 * r) - 0.0), 0.5
    r = (tau - 0.35) / 0.25
    return float(-0.4 * (1.0 - r)), 0.0


def swim(
    rng: np.random.Generator,
    *,
    width: int,
    height: int,
    fps: float,
    frames: int,
    body_length: float,
    shape: FishShape,
    params: SwimParams,
    margin: float = 3.0,
) -> Iterator[FishBody]:
    """Posed fish bodies, one per frame, swimming inside a ``width`` x ``height`` frame.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of all randomness (initial state, signals).
    width, height : int
        Frame size, pixels.
    fps : float
        Frames per second.
    frames : int
        Number of frames.
    body_length : float
        ``BL``, pixels.
    shape : FishShape
        Proportions.
    params : SwimParams
        Motion options.
    margin : float
        The silhouette is kept at least this many pixels inside the frame.

    Yields
    ------
    FishBody
        The fish at frame ``i`` (time ``i / fps``).
    """
    bl = float(body_length)
    p = params
    n = p.segments
    ds = bl / n
    u_mid = (np.arange(n) + 0.5) / n
    envelope = 0.15 + 0.85 * u_mid**1.5  # amplitude grows toward the tail
    speed_sig = _Smooth(rng, 0.04, 0.25)
    turn_sig = _Smooth(rng, 0.03, 0.2)
    fin_f = rng.uniform(*p.fin_hz, 2)
    fin_ph = rng.uniform(0.0, 2.0 * np.pi, 2)
    fin_len_ph = rng.uniform(0.0, 2.0 * np.pi, 2)
    # Start somewhere in the middle part of the frame, with a random heading.
    pos = np.array([rng.uniform(0.35, 0.65) * width, rng.uniform(0.4, 0.6) * height], dtype=np.float64)
    heading = float(rng.uniform(-np.pi, np.pi))
    phase = float(rng.uniform(0.0, 2.0 * np.pi))
    if p.start is not None:
        pos = np.array(p.start[:2], dtype=np.float64)
        heading = float(p.start[2])
    if p.edge_margin is not None:
        margin = float(p.edge_margin)
    k_c = _c_bend_curvature(p.c_bend_chord) / bl if p.c_bend_every > 0 else 0.0
    c_sign = 1.0
    kick = 0.0
    omega = 0.0
    dt = 1.0 / fps
    reach = p.wall_reach * bl  # walls start repelling at this distance
    fa0, fa1 = np.radians(p.fin_angle[0]), np.radians(p.fin_angle[1])
    for i in range(frames):
        t = i * dt
        v = p.speed * bl * max(0.25, 1.0 + p.speed_variation * speed_sig(t))
        # Steering: walls near the point ahead of the head push the heading away.
        hdir = np.array([np.cos(heading), np.sin(heading)])
        ahead = pos + 0.7 * bl * hdir
        push = np.zeros(2)
        for dist, normal in (
            (ahead[0], (1.0, 0.0)),
            (width - ahead[0], (-1.0, 0.0)),
            (ahead[1], (0.0, 1.0)),
            (height - ahead[1], (0.0, -1.0)),
        ):
            if dist < reach:
                push += np.asarray(normal) * ((reach - dist) / reach) ** 2
        cmd = p.turn_rate * turn_sig(t)
        if np.any(push):
            target = np.arctan2(hdir[1] + 3.0 * push[1], hdir[0] + 3.0 * push[0])
            err = _wrap(target - heading)
            if abs(err) > 2.6 and omega != 0.0:
                # Head-on toward a wall: keep turning the way it already turns.
                err = abs(err) * np.sign(omega)
            cmd += 4.0 * err
            v *= max(0.45, 1.0 - 0.4 * float(np.linalg.norm(push)))
        cmd = float(np.clip(cmd, -p.max_turn_rate, p.max_turn_rate))
        # A fish cannot change its turn rate instantly: first-order lag of 0.25 s.
        omega += (cmd - omega) * min(1.0, dt / 0.25)
        rel = v / (p.speed * bl)
        f_tb = float(np.clip(2.0 + 1.2 * (rel - 0.5), *p.tail_beat_hz))
        amp = p.wave_amplitude * float(np.clip(0.75 + 0.3 * rel, 0.7, 1.25)) / bl
        # kappa_turn = -omega / v: the body follows the path it turns along.
        k_turn = -omega / max(v, 0.3 * bl)
        kappa = amp * envelope * np.sin(2.0 * np.pi * u_mid / p.wavelength - phase) + k_turn
        kmax = p.max_curvature / bl
        kappa = kmax * np.tanh(kappa / kmax)
        if k_c:
            bend, turn = _c_bend_profile(t, p.c_bend_every)
            if bend == 0.0 and turn == 0.0:
                c_sign = 1.0 if (int(t / p.c_bend_every) % 2 == 0) else -1.0
            else:
                # The C replaces the swimming wave (a C-start is a uniform curl).
                a = abs(bend)
                # (without the turn's bend: the turn of a C-start is the kick below).
                wave = amp * envelope * np.sin(2.0 * np.pi * u_mid / p.wavelength - phase)
                kappa = (1.0 - a) * kmax * np.tanh(wave / kmax) + bend * c_sign * k_c
                kick = -c_sign * turn * 6.0 * dt
        midline = _place(kappa, ds, shape, heading, pos)
        fins = []
        for j in range(2):
            a = 0.5 * (fa0 + fa1) + 0.5 * (fa1 - fa0) * np.sin(2.0 * np.pi * fin_f[j] * t + fin_ph[j])
            length = shape.fin_length * (0.92 + 0.08 * np.cos(2.0 * np.pi * fin_f[j] * t + fin_len_ph[j]))
            fins.append(FinState(angle=float(a), length=float(length)))
        body = FishBody.build(midline, shape, left_fin=fins[0], right_fin=fins[1])
        # Last resort: shift the fish back inside the frame if it still pokes out.
        lo = body.contour.min(axis=0)
        hi = body.contour.max(axis=0)
        shift = np.maximum(margin - lo, 0.0) - np.maximum(
            hi - np.array([width - 1 - margin, height - 1 - margin]), 0.0
        )
        if np.any(shift != 0.0):
            pos = pos + shift
            midline = midline.transformed(0.0, shift)
            body = FishBody.build(midline, shape, left_fin=fins[0], right_fin=fins[1])
        yield body
        heading = _wrap(heading + omega * dt + kick)
        kick = 0.0
        pos = pos + v * dt * np.array([np.cos(heading), np.sin(heading)])
        phase += 2.0 * np.pi * f_tb * dt
