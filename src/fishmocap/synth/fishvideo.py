"""Synthetic top-view fish videos and pictures with exact ground truth.

A fish with an inextensible midline swims over a gravel floor, casting a soft shadow;
every frame comes with the true :class:`~fishmocap.motion.FishPose` under the project's
definitions (see :func:`fishmocap.synth.body.truth_pose`), so the capture stage can be
scored against it. Everything is deterministic for a seed.

>>> from fishmocap.synth import generate_fish_video
>>> video = generate_fish_video("fish.mp4", seconds=3, seed=1)      # doctest: +SKIP
>>> video.truth.frames[0].pose.head, video.body_length               # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, replace
from fractions import Fraction
from pathlib import Path

import numpy as np

from .._atomic import atomic_path
from ..motion import L_NUM, U_NUM, FishPose, Motion, MotionFrame, SourceInfo
from .body import FinState, FishBody, FishShape, Midline, truth_pose
from .raster import (
    FishLook,
    FrameStyle,
    SensorNoise,
    compose_frame,
    make_floor,
    render_fish_layer,
    shadow_style,
)
from .scene import Scene, get_scene
from .swim import SwimParams, swim

__all__ = [
    "SyntheticVideo",
    "generate_fish_video",
    "render_fish_frames",
    "render_fish_picture",
]


@dataclass(frozen=True, eq=False)
class SyntheticVideo:
    """A generated video and its ground truth.

    Attributes
    ----------
    path : pathlib.Path
        The MP4 file (H.264, yuv420p).
    truth : Motion
        The true pose of every frame (``time = index / fps``), source pixels.
    body_length : float
        The fish's body length ``BL`` (snout to the caudal fork's midpoint along the
        midline), pixels.
    """

    path: Path
    truth: Motion
    body_length: float


def _check_options(width: int, height: int, fps: float, seconds: float, u_num: int, l_num: int) -> None:
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, (int, np.integer)) or v < 64 or v % 2:
            raise ValueError(f"{name}: expected an even integer >= 64, got {v!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive number, got {fps!r}")
    if not (np.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds: expected a positive duration, got {seconds!r}")
    for name, v in (("u_num", u_num), ("l_num", l_num)):
        if not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name}: expected an integer >= 1, got {v!r}")


def _default_body_length(width: int, height: int, body_length: float | None) -> float:
    bl = 0.22 * width if body_length is None else float(body_length)
    limit = 0.6 * min(width, height)
    if not (np.isfinite(bl) and 16.0 <= bl <= limit):
        raise ValueError(
            f"body_length: expected 16 to {limit:.0f} px (60 % of the frame's smaller side, "
            f"room to turn), got {bl!r}"
        )
    return bl


def _render(
    *,
    width: int = 960,
    height: int = 544,
    fps: float = 30.0,
    seconds: float = 10.0,
    seed: int = 0,
    body_length: float | None = None,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
    swim_params: SwimParams | None = None,
    noise_sigma: float = 2.0,
    shadow: bool = True,
    supersample: int = 3,
    scene: Scene | str | None = None,
) -> Iterator[tuple[np.ndarray, FishPose, np.ndarray, FishBody]]:
    """As :func:`render_fish_frames`; also yields the fish's coverage and body.

    The coverage is the anti-aliased silhouette as rendered, ``(height, width)`` float32
    in ``[0, 1]``.
    """
    sc = get_scene(scene)
    _check_options(width, height, fps, seconds, u_num, l_num)
    if supersample < 1:
        raise ValueError(f"supersample: expected an integer >= 1, got {supersample!r}")
    if not (np.isfinite(noise_sigma) and noise_sigma >= 0):
        raise ValueError(f"noise_sigma: expected a non-negative number, got {noise_sigma!r}")
    bl = _default_body_length(width, height, body_length)
    n_frames = max(1, int(round(seconds * fps)))
    # Independent streams, so e.g. changing the noise never changes the motion.
    ss = np.random.SeedSequence(int(seed))
    r_shape, r_look, r_floor, r_swim, r_noise, r_scene = (np.random.default_rng(c) for c in ss.spawn(6))
    shape = FishShape.larva(r_shape) if sc.fish == "larva" else FishShape.random(r_shape)
    if sc.fish == "larva":
        floor = make_floor(r_floor, width, height, kind=sc.floor, vignette=sc.vignette)
        look = FishLook.of_kind("larva", r_look, floor_rgb=np.median(floor, axis=(0, 1)))
    else:
        look = FishLook.of_kind(sc.fish, r_look)
        lum = np.array([0.299, 0.587, 0.114])
        dark_to = float(np.clip(lum @ look.body_rgb / (lum @ [0.74, 0.69, 0.60]), 0.2, 0.95))
        floor = make_floor(r_floor, width, height, kind=sc.floor, vignette=sc.vignette, dark_to=dark_to)
    light = r_scene.uniform(0.0, 2.0 * np.pi)
    shade = shadow_style(sc.shadow if shadow else "none", bl, light)
    style = FrameStyle(
        **shade,  # type: ignore[arg-type]
        flicker=sc.flicker,
        supersample=int(supersample),
    )
    noise = SensorNoise(r_noise, (height, width, 3), float(noise_sigma)) if noise_sigma > 0 else None
    flick_f = r_scene.uniform(0.2, 0.6)
    flick_p = r_scene.uniform(0.0, 2.0 * np.pi)
    if sc.flicker_hz is not None:
        flick_f = float(sc.flicker_hz)
    params, others = _motion(sc, swim_params, width, height, fps, n_frames, bl)
    bodies = swim(
        r_swim,
        width=width,
        height=height,
        fps=float(fps),
        frames=n_frames,
        body_length=bl,
        shape=shape,
        params=params,
    )
    second = None
    if others is not None:
        r_shape2, r_look2, r_swim2 = (np.random.default_rng(c) for c in ss.spawn(3))
        shape2 = FishShape.random(r_shape2)
        look2 = FishLook.of_kind(sc.fish, r_look2)
        second = (
            swim(
                r_swim2,
                width=width,
                height=height,
                fps=float(fps),
                frames=n_frames,
                body_length=bl * 0.95,
                shape=shape2,
                params=others,
            ),
            look2,
        )
    for i, body in enumerate(bodies):
        gain = 1.0 + style.flicker * np.sin(2.0 * np.pi * flick_f * i / fps + flick_p)
        extra = () if second is None else ((next(second[0]), second[1]),)
        image, alpha = compose_frame(floor, body, look, style, gain=float(gain), noise=noise, others=extra)
        yield image, truth_pose(body, u_num=u_num, l_num=l_num), alpha, body


def _motion(
    sc: Scene,
    swim_params: SwimParams | None,
    width: int,
    height: int,
    fps: float,
    n_frames: int,
    bl: float,
) -> tuple[SwimParams, SwimParams | None]:
    """The swimming options of a scene's motion (and of the second fish, if any)."""
    p = swim_params or SwimParams()
    if sc.motion == "swim":
        return p, None
    if sc.motion == "turning":
        return replace(p, turn_rate=2.4, max_turn_rate=3.6), None
    if sc.motion == "c-bend":
        return replace(p, c_bend_every=1.0, speed=0.6), None
    straight = replace(p, turn_rate=0.0, speed=0.6, speed_variation=0.0)
    if sc.motion == "straight":
        return replace(straight, start=(0.2 * width, 0.5 * height, 0.0)), None
    if sc.motion == "wall":
        # Along the top edge, pressed against it (the frame's edge is the tank's wall).
        return (
            replace(
                straight,
                start=(0.15 * width, 0.02 * height, 0.0),
                wall_reach=0.05,
                edge_margin=0.0,
            ),
            None,
        )
    # crossing: the second fish crosses the first one's path at the clip's middle,
    # at 35 degrees, arriving at the crossing point at the same time.
    v = straight.speed * bl
    half = 0.5 * n_frames / fps
    a = (0.2 * width, 0.5 * height)
    cross = np.array([a[0] + v * half, a[1]])
    heading = np.pi - np.radians(35.0)
    d = np.array([np.cos(heading), np.sin(heading)])
    b = cross - 0.95 * v * half * d
    return (
        replace(straight, start=(a[0], a[1], 0.0)),
        replace(straight, start=(float(b[0]), float(b[1]), float(heading)), wall_reach=0.3),
    )


def render_fish_frames(
    *,
    width: int = 960,
    height: int = 544,
    fps: float = 30.0,
    seconds: float = 10.0,
    seed: int = 0,
    body_length: float | None = None,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
    swim_params: SwimParams | None = None,
    noise_sigma: float = 2.0,
    shadow: bool = True,
    supersample: int = 3,
    scene: Scene | str | None = None,
) -> Iterator[tuple[np.ndarray, FishPose]]:
    """Render a synthetic top-view video in memory, frame by frame, with its truth.

    Parameters
    ----------
    width, height : int
        Frame size, pixels (even, for yuv420p).
    fps : float
        Frame rate; frame ``i`` shows time ``i / fps``.
    seconds : float
        Duration; ``round(seconds * fps)`` frames (at least one).
    seed : int
        Seed of every random choice (fish proportions, colours, floor, motion, noise).
    body_length : float or None
        ``BL`` in pixels; default 22 % of the width.
    u_num, l_num : int
        Medial-axis samples toward the head / tail in the truth poses.
    swim_params : SwimParams or None
        Motion options (speed, tail-beat frequency, turning…); defaults if None.
    noise_sigma : float
        Sensor noise standard deviation in grey levels (0 for none).
    shadow : bool
        Draw the fish's soft offset shadow.
    supersample : int
        Anti-aliasing supersampling factor (>= 1).
    scene : Scene, str or None
        A cell of the scene matrix (:data:`fishmocap.synth.SCENES`, or a
        :class:`~fishmocap.synth.Scene`): floor, fish, motion, shadow. None: the default
        (the same frames as before the matrix existed). The scene's ``size`` and
        ``body_length`` are not applied here: pass them as ``width``/``height``/
        ``body_length``.

    Yields
    ------
    image : (height, width, 3) uint8
        RGB frame.
    pose : FishPose
        The exact truth of that frame, frame pixels.
    """
    for image, pose, _, _ in _render(
        width=width,
        height=height,
        fps=fps,
        seconds=seconds,
        seed=seed,
        body_length=body_length,
        u_num=u_num,
        l_num=l_num,
        swim_params=swim_params,
        noise_sigma=noise_sigma,
        shadow=shadow,
        supersample=supersample,
        scene=scene,
    ):
        yield image, pose


def generate_fish_video(
    path: str | os.PathLike[str],
    *,
    width: int = 960,
    height: int = 544,
    fps: float = 30.0,
    seconds: float = 10.0,
    seed: int = 0,
    body_length: float | None = None,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
    progress: bool = False,
    crf: int = 18,
    swim_params: SwimParams | None = None,
    noise_sigma: float = 2.0,
    shadow: bool = True,
    supersample: int = 3,
    scene: Scene | str | None = None,
    keyframes: int | None = None,
) -> SyntheticVideo:
    """Write a synthetic top-view fish video (H.264 MP4, yuv420p) and return its truth.

    The file is written atomically: it appears only once complete.

    Parameters
    ----------
    path : str or os.PathLike
        Output ``.mp4`` file; its folder must exist.
    crf : int
        x264 constant rate factor (0–51; lower is better quality).
    progress : bool
        Show a tqdm progress bar.
    keyframes : int or None
        Keyframe interval, frames (None: the scene's, by default one a second; 250 is
        x264's default, what ffmpeg writes unless told otherwise).
    width, height, fps, seconds, seed, body_length, u_num, l_num, swim_params,
    noise_sigma, shadow, supersample, scene
        As for :func:`render_fish_frames`.

    Returns
    -------
    SyntheticVideo
        The path, the truth :class:`~fishmocap.motion.Motion` (one tracked frame per
        video frame) and ``BL`` in pixels.
    """
    import av
    from tqdm import tqdm

    if not (isinstance(crf, (int, np.integer)) and 0 <= crf <= 51):
        raise ValueError(f"crf: expected an integer in 0..51, got {crf!r}")
    sc = get_scene(scene)
    gop = keyframes if keyframes is not None else sc.keyframes
    if gop is not None and not (isinstance(gop, (int, np.integer)) and gop >= 1):
        raise ValueError(f"keyframes: expected an integer >= 1, got {gop!r}")
    target = Path(path)
    frames_iter = render_fish_frames(
        width=width,
        height=height,
        fps=fps,
        seconds=seconds,
        seed=seed,
        body_length=body_length,
        u_num=u_num,
        l_num=l_num,
        swim_params=swim_params,
        noise_sigma=noise_sigma,
        shadow=shadow,
        supersample=supersample,
        scene=sc,
    )
    bl = _default_body_length(width, height, body_length)
    n_frames = max(1, int(round(seconds * fps)))
    frames: list[MotionFrame] = []
    rate = Fraction(float(fps)).limit_denominator(1001)
    with atomic_path(target) as tmp:
        with av.open(str(tmp), mode="w", format="mp4") as container:
            stream = container.add_stream("libx264", rate=rate)
            stream.width, stream.height = int(width), int(height)
            stream.pix_fmt = "yuv420p"
            stream.options = {"crf": str(int(crf)), "preset": "fast"}
            # A keyframe every second, as phones and cameras write them (every 1-2 s),
            # not x264's default of one per 250 frames: seeking (FrameSource.sample_frames,
            # the capture's keyframe seeding) then costs what it costs on real footage.
            stream.codec_context.gop_size = max(1, int(round(float(fps)))) if gop is None else int(gop)
            # One slice per frame, as phones and cameras write: PyAV's default slice
            # threading made x264 cut every frame into slices, which a decoder with
            # slice threads then decoded ~20 % faster than real footage decodes.
            stream.thread_type = "FRAME"
            bar = tqdm(total=n_frames, desc="synth", unit="frame", disable=not progress)
            try:
                for i, (image, pose) in enumerate(frames_iter):
                    frame = av.VideoFrame.from_ndarray(image, format="rgb24")
                    for packet in stream.encode(frame):
                        container.mux(packet)
                    frames.append(MotionFrame(index=i, time=i / float(fps), pose=pose))
                    bar.update(1)
                for packet in stream.encode():
                    container.mux(packet)
            finally:
                bar.close()
    truth = Motion(
        source=SourceInfo(
            path=str(target),
            width=int(width),
            height=int(height),
            fps=float(fps),
            frame_count=len(frames),
        ),
        params={
            "u_num": int(u_num),
            "l_num": int(l_num),
            "synthetic": True,
            "seed": int(seed),
            "body_length": float(bl),
        },
        frames=frames,
    )
    return SyntheticVideo(path=target, truth=truth, body_length=float(bl))


def render_fish_picture(
    *,
    size: int = 512,
    seed: int = 0,
    body_length: float | None = None,
    angle: float = 0.0,
    bend: float = 0.0,
    fin_angle: float = 55.0,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
    supersample: int = 4,
) -> tuple[np.ndarray, FishPose]:
    """A top-view textured fish on a transparent background, with its exact geometry.

    Parameters
    ----------
    size : int
        The picture is ``size`` x ``size`` pixels (>= 32).
    seed : int
        Seed of the fish's proportions and markings.
    body_length : float or None
        ``BL`` in pixels; default 70 % of ``size``.
    angle : float
        Direction the head points, degrees, measured in image coordinates from +x toward
        +y (0 = head right, 90 = head down).
    bend : float
        Uniform midline curvature, 1/BL (0 = straight; positive bends the tail toward
        the fish's left).
    fin_angle : float
        Pectoral fins' angle from the rearward body axis, degrees (10–100).
    u_num, l_num : int
        Medial-axis samples toward the head / tail in the truth pose.
    supersample : int
        Anti-aliasing supersampling factor.

    Returns
    -------
    picture : (size, size, 4) uint8
        RGBA; alpha is the (anti-aliased) coverage, 0 outside the fish.
    pose : FishPose
        The truth, picture pixels.
    """
    if not isinstance(size, (int, np.integer)) or size < 32:
        raise ValueError(f"size: expected an integer >= 32, got {size!r}")
    if not 10.0 <= fin_angle <= 100.0:
        raise ValueError(f"fin_angle: expected 10..100 degrees, got {fin_angle!r}")
    if not (np.isfinite(bend) and abs(bend) <= 4.0):
        raise ValueError(f"bend: expected |bend| <= 4 (1/BL), got {bend!r}")
    if u_num < 1 or l_num < 1:
        raise ValueError(f"u_num and l_num: expected >= 1, got {u_num} and {l_num}")
    bl = 0.7 * size if body_length is None else float(body_length)
    if not (np.isfinite(bl) and 8.0 <= bl <= 0.85 * size):
        raise ValueError(f"body_length: expected 8 px up to 85 % of size, got {body_length!r}")
    ss = np.random.SeedSequence(int(seed))
    r_shape, r_look = (np.random.default_rng(c) for c in ss.spawn(2))
    shape = FishShape.random(r_shape)
    look = FishLook.random(r_look)
    n = 300
    # The tail is +theta from the snout; with left = (-T.y, T.x), kappa > 0 turns the
    # tangent toward the left normal, so the tail bends to the fish's left.
    kappa = np.full(n, bend / bl)
    a = np.radians(angle)
    mid = Midline.from_curvature(kappa, bl / n, origin=np.zeros(2), theta0=a + np.pi)
    fin = FinState(angle=float(np.radians(fin_angle)), length=shape.fin_length)
    body = FishBody.build(mid, shape, left_fin=fin, right_fin=fin)
    lo, hi = body.contour.min(axis=0), body.contour.max(axis=0)
    shift = (size - 1) / 2.0 - 0.5 * (lo + hi)
    body = FishBody.build(mid.transformed(0.0, shift), shape, left_fin=fin, right_fin=fin)
    if body.contour.min() < 1.0 or body.contour.max() > size - 2.0:
        raise ValueError(f"body_length: a {bl:.0f} px fish (bend {bend}) does not fit a {size} px picture")
    col, alpha = render_fish_layer(body, look, origin=np.zeros(2), size=(size, size), ss=int(supersample))
    rgb = np.where(alpha[..., None] > 1e-6, col / np.maximum(alpha[..., None], 1e-6), 0.0)
    out = np.empty((size, size, 4), np.uint8)
    out[..., :3] = np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)
    out[..., 3] = np.clip(alpha * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return out, truth_pose(body, u_num=u_num, l_num=l_num)
