"""Scenes the project's generator does not make (issue 12), rendered with its pieces
(:mod:`fishmocap.synth.body`, :mod:`~fishmocap.synth.swim`, :func:`~fishmocap.synth.raster.compose_frame`)
so every frame keeps its exact truth:

* :func:`blotchy_floor` — a grey tank floor with soft dark blotches (± ``amp`` grey levels,
  low frequency), fine grain and a vignette: its dark patches are as dark as an orange
  fish's grey level;
* :data:`ORANGE` — a goldfish's look (orange body, translucent orange fins);
* :func:`render_scene` — a fish swimming over a floor, with a slow global flicker, and
  optional transient blobs (a splash: a bright / dark ring appearing beside the fish).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from fishmocap.motion import FishPose
from fishmocap.synth.body import FishShape, truth_pose
from fishmocap.synth.raster import FishLook, FrameStyle, SensorNoise, compose_frame
from fishmocap.synth.swim import SwimParams, swim


def blotchy_floor(
    rng: np.random.Generator, width: int, height: int, *, level: float = 150.0, amp: float = 40.0
) -> np.ndarray:
    """A grey floor with soft dark and light blotches, ``(H, W, 3)`` float32 in [0, 1].

    Low-frequency texture (features about a tenth of the frame) scaled so that its
    extremes reach ``level ± amp`` grey levels, a little grain, a slight warm tint and a
    vignette (the corners about 15 % darker).
    """

    def blurred(sigma: float) -> np.ndarray:
        z = rng.standard_normal((height, width)).astype(np.float32)
        z = cv2.GaussianBlur(z, (0, 0), sigma)
        return z / (z.std() + 1e-9)

    z = blurred(0.05 * width)
    z = np.tanh(0.8 * z) / np.tanh(0.8 * 2.5)  # ~±1 at 2.5 sigma, soft shoulders
    grey = level + amp * z + 3.0 * blurred(1.0)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    r2 = ((xx - width / 2) / (width / 2)) ** 2 + ((yy - height / 2) / (height / 2)) ** 2
    grey *= 1.0 - 0.08 * r2
    tint = np.array([1.0, 0.995, 0.975], np.float32)
    return np.clip(grey[..., None] * tint / 255.0, 0.0, 1.0).astype(np.float32)


#: A goldfish: orange body (grey level ≈ 135, inside a 150 ± 40 floor's range), fins of
#: the same hue, translucent.
ORANGE = FishLook(
    body_rgb=np.array([0.86, 0.42, 0.10]),
    fin_rgb=np.array([0.92, 0.52, 0.16]),
    fin_alpha=0.8,
    spots=np.zeros((0, 4)),
    scale_shade=np.zeros((7, 34)),
)


@dataclass(frozen=True)
class Splash:
    """A transient blob: a ring ``radius`` px around ``offset`` (BL, in the fish's frame
    at ``start``: x along m_dir, y to the left) from frame ``start`` for ``frames``
    frames; ``delta`` grey levels (negative: dark)."""

    start: int
    frames: int = 12
    offset: tuple[float, float] = (0.1, 0.45)
    radius: float = 0.18
    delta: float = 70.0


@dataclass(frozen=True, eq=False)
class Scene:
    frames: list[np.ndarray]
    truth: list[FishPose]
    body_length: float
    splash_centre: np.ndarray | None = None


def render_scene(
    *,
    width: int = 320,
    height: int = 224,
    fps: float = 30.0,
    seconds: float = 3.0,
    seed: int = 0,
    body_length: float = 80.0,
    look: FishLook = ORANGE,
    floor: np.ndarray | None = None,
    flicker: tuple[float, float] = (0.03, 0.7),
    swim_params: SwimParams | None = None,
    shadow: float = 0.25,
    splash: Splash | None = None,
    noise_sigma: float = 2.0,
) -> Scene:
    """Render the scene in memory (RGB uint8 frames) with the truth of every frame."""
    ss = np.random.SeedSequence(int(seed))
    r_shape, r_floor, r_swim, r_noise = (np.random.default_rng(c) for c in ss.spawn(4))
    shape = FishShape.random(r_shape)
    if floor is None:
        floor = blotchy_floor(r_floor, width, height)
    style = FrameStyle(
        shadow_offset=0.04 * body_length * np.array([0.6, 0.8]),
        shadow_blur=max(0.8, 0.025 * body_length),
        shadow_strength=shadow,
        supersample=2,
    )
    noise = SensorNoise(r_noise, (height, width, 3), noise_sigma) if noise_sigma > 0 else None
    n = max(1, int(round(seconds * fps)))
    bodies = swim(
        r_swim,
        width=width,
        height=height,
        fps=fps,
        frames=n,
        body_length=body_length,
        shape=shape,
        params=swim_params or SwimParams(),
    )
    frames, truth = [], []
    centre = None
    amp, hz = flicker
    for i, body in enumerate(bodies):
        gain = 1.0 + amp * np.sin(2.0 * np.pi * hz * i / fps)
        fl = floor
        pose = truth_pose(body)
        if splash is not None and i == splash.start:
            fwd = pose.m_dir / np.linalg.norm(pose.m_dir)
            left = np.array([fwd[1], -fwd[0]])
            centre = pose.center + body_length * (splash.offset[0] * fwd + splash.offset[1] * left)
        if splash is not None and centre is not None and splash.start <= i < splash.start + splash.frames:
            fl = floor.copy()
            ring = np.zeros((height, width), np.float32)
            r = splash.radius * body_length
            cv2.circle(ring, tuple(int(v) for v in centre), int(r), 1.0, max(2, int(0.25 * r)))
            cv2.circle(ring, tuple(int(v) for v in centre), int(0.45 * r), 0.8, -1)
            ring = cv2.GaussianBlur(ring, (0, 0), 1.5)
            fl = np.clip(fl + (splash.delta / 255.0) * ring[..., None], 0.0, 1.0)
        image, _ = compose_frame(fl, body, look, style, gain=float(gain), noise=noise)
        frames.append(image)
        truth.append(pose)
    return Scene(frames=frames, truth=truth, body_length=body_length, splash_centre=centre)


def turning(params: SwimParams | None = None) -> SwimParams:
    """Swim options of a fish that keeps turning (sharper, more often)."""
    return replace(params or SwimParams(), turn_rate=2.0, max_turn_rate=3.0)


def capture_scene(scene: Scene, params=None, **kw):  # noqa: ANN001, ANN201 - test helper
    """Capture the scene's frames (seeded as a file is) and return the Motion."""
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.io.videocapture import capture_video

    from .test_pipeline import MemorySource

    return capture_video(MemorySource(scene.frames), params or CaptureParams(**kw), progress=False)


def errors(motion, scene: Scene, *, skip: int = 0) -> dict:  # noqa: ANN001 - test helper
    """Tracked fraction, head / tail errors (BL) and head/tail swaps against the truth."""
    head, tail, swaps, tracked = [], [], 0, 0
    frames = motion.frames[skip:]
    for f in frames:
        t = scene.truth[f.index]
        if f.pose is None:
            continue
        tracked += 1
        head.append(np.linalg.norm(f.pose.head - t.head) / scene.body_length)
        tail.append(np.linalg.norm(f.pose.tail - t.tail) / scene.body_length)
        swaps += np.linalg.norm(f.pose.head - t.tail) < np.linalg.norm(f.pose.head - t.head)
    q = lambda v, p: float(np.percentile(v, p)) if v else float("nan")  # noqa: E731
    return dict(
        tracked=tracked / max(len(frames), 1),
        head50=q(head, 50),
        head95=q(head, 95),
        tail50=q(tail, 50),
        tail95=q(tail, 95),
        swaps=int(swaps),
        head=np.array(head),
    )
