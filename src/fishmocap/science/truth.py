"""What the synthetic fish generator knows about its own swimming, to validate kinematics.

:func:`generator_swim` replays the generator's swim (:func:`fishmocap.synth.swim.swim`)
for a seed exactly as :func:`fishmocap.synth.generate_fish_video` draws it, without
rendering, and returns the truth motion together with the generator's own swimming
path (the body's width-weighted centre and mean direction, which the generator moves
along its heading) and the tail tip's lateral excursion from it. With
``SwimParams(tail_beat_hz=(f, f), fin_hz=(g, g))`` the tail and the fins beat at
exactly ``f`` and ``g`` Hz whatever the speed, so the frequencies are known exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..motion import L_NUM, U_NUM, Motion, MotionFrame, SourceInfo
from ..synth.body import FishShape, truth_pose
from ..synth.fishvideo import _default_body_length
from ..synth.swim import SwimParams, swim
from .kinematics import path_offset

__all__ = ["GeneratorSwim", "generator_swim", "fundamental_amplitude"]


@dataclass(frozen=True, eq=False)
class GeneratorSwim:
    """The truth motion and the generator's path of one synthetic swim.

    Attributes
    ----------
    truth : Motion
        One exact pose per frame (as ``generate_fish_video(...).truth``).
    path : (N, 2) float
        The generator's ``pos``: the width-weighted centre of the midline, px.
    heading : (N, 2) float
        Unit vector of the generator's heading (its direction of travel).
    tail_lateral : (N,) float
        The tail tip's signed distance from the path (the curve ``path`` traces),
        toward the path's left, px.
    body_length : float
        ``BL``, px.
    params : SwimParams
    """

    truth: Motion
    path: np.ndarray
    heading: np.ndarray
    tail_lateral: np.ndarray
    body_length: float
    params: SwimParams


def generator_swim(
    *,
    seed: int,
    seconds: float,
    fps: float = 30.0,
    width: int = 960,
    height: int = 544,
    body_length: float | None = None,
    swim_params: SwimParams | None = None,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
) -> GeneratorSwim:
    """Replay the generator's swim for ``seed`` (same draws as ``generate_fish_video``)."""
    sp = swim_params or SwimParams()
    bl = _default_body_length(width, height, body_length)
    n = max(1, int(round(seconds * fps)))
    # The same streams as fishvideo._render: shape first, swim fourth of six.
    streams = [np.random.default_rng(c) for c in np.random.SeedSequence(int(seed)).spawn(6)]
    shape = FishShape.random(streams[0])
    frames: list[MotionFrame] = []
    path = np.empty((n, 2))
    heading = np.empty((n, 2))
    tails = np.empty((n, 2))
    bodies = swim(
        streams[3],
        width=width,
        height=height,
        fps=float(fps),
        frames=n,
        body_length=bl,
        shape=shape,
        params=sp,
    )
    for i, body in enumerate(bodies):
        ml = body.midline
        u = np.arange(len(ml.nodes)) / (len(ml.nodes) - 1)
        w = shape.body_half_width(u)
        pos = (ml.nodes * w[:, None]).sum(axis=0) / w.sum()  # as swim._place
        th = np.arctan2(np.sum(w * np.sin(ml.theta)), np.sum(w * np.cos(ml.theta))) + np.pi
        h = np.array([np.cos(th), np.sin(th)])
        pose = truth_pose(body, u_num=u_num, l_num=l_num)
        path[i], heading[i] = pos, h
        tails[i] = pose.tail
        frames.append(MotionFrame(index=i, time=i / float(fps), pose=pose))
    # The distance from the generator's own path (the kinematics' definition, applied to
    # the generator's exact path rather than to a low-passed centre).
    tail_lat = path_offset(tails[:, None, :], path, 1.2 * bl)[:, 0]
    truth = Motion(
        source=SourceInfo(path="<generator>", width=width, height=height, fps=float(fps), frame_count=n),
        params={"u_num": u_num, "l_num": l_num, "synthetic": True, "seed": int(seed), "body_length": bl},
        frames=frames,
    )
    return GeneratorSwim(
        truth=truth, path=path, heading=heading, tail_lateral=tail_lat, body_length=bl, params=sp
    )


def fundamental_amplitude(t: np.ndarray, y: np.ndarray, start: float, end: float, freq: float) -> float:
    """Amplitude of the fundamental of ``y(t)`` at ``freq`` over ``[start, end]`` (the
    kinematics' own definition of a beat's amplitude: ``a + b t + c cos + d sin``)."""
    m = (t >= start - 1e-9) & (t <= end + 1e-9)
    tc = t[m] - t[m].mean()
    om = 2.0 * np.pi * freq
    A = np.stack([np.ones_like(tc), tc, np.cos(om * tc), np.sin(om * tc)], axis=1)
    coef, *_ = np.linalg.lstsq(A, y[m], rcond=None)
    return float(np.hypot(coef[2], coef[3]))
