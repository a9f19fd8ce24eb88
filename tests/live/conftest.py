"""Fixtures of the live tests: a picture model, short synthetic clips, fake sources."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from fishmocap.model import TargetModel
from fishmocap.motion import FishPose

W, H, FPS = 320, 192, 30.0


@pytest.fixture(scope="session")
def picture_model() -> TargetModel:
    """The bundled cartoon fish as a picture model."""
    from fishmocap.target.build import build_model

    with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as p:
        return build_model(Path(p))


@pytest.fixture(scope="session")
def model_file(picture_model: TargetModel, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fishmocap.io.modelfile import save_model

    path = tmp_path_factory.mktemp("live-model") / "cartoon.fishmodel"
    save_model(picture_model, path)
    return path


@pytest.fixture(scope="session")
def clip(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[FishPose]]:
    """A 2 s 320x192 synthetic video (60 frames) and its true poses."""
    from fishmocap.synth import generate_fish_video

    path = tmp_path_factory.mktemp("live-clip") / "fish.mp4"
    v = generate_fish_video(path, width=W, height=H, fps=FPS, seconds=2.0, seed=1, supersample=1)
    return path, [f.pose for f in v.truth.frames]


@pytest.fixture(scope="session")
def clip_frames() -> tuple[list[np.ndarray], list[FishPose]]:
    """3 s of synthetic frames (90, RGB) in memory and their true poses."""
    from fishmocap.synth import render_fish_frames

    out = list(render_fish_frames(width=W, height=H, fps=FPS, seconds=3.0, seed=2, supersample=1))
    return [im for im, _ in out], [p for _, p in out]


@pytest.fixture(scope="session")
def long_clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An 8 s 320x192 synthetic video (240 frames)."""
    from fishmocap.synth import generate_fish_video

    path = tmp_path_factory.mktemp("live-long") / "long.mp4"
    generate_fish_video(path, width=W, height=H, fps=FPS, seconds=8.0, seed=4, supersample=1)
    return path


@pytest.fixture(scope="session", autouse=True)
def _jit_warm(clip_frames: tuple[list[np.ndarray], list[FishPose]], picture_model: TargetModel) -> None:
    """Compile the numba kernels once before the timed live tests.

    In a fresh environment (CI, a new clone) the first capture compiles its kernels for a
    few seconds; a camera test that runs on the camera's clock would spend its whole
    window compiling and process only a handful of frames.
    """
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.io.sources import CameraSource
    from fishmocap.live.loop import LivePipeline

    from .support import FakeCapture, ListSource

    frames, _ = clip_frames
    LivePipeline(ListSource(frames[:20]), picture_model, CaptureParams()).run()  # seeded file path
    fake = FakeCapture(frames, 400.0)  # and the live path (no seed frames: live seeding)
    cam = CameraSource(0, fps=400.0, capture_factory=lambda _: fake)
    LivePipeline(cam, picture_model, CaptureParams()).run(max_frames=120)
