"""End to end: capture a generated 960x544 clip and score it against the exact truth.

One short clip (3 s, the first second skipped as the background's warm-up) is generated
and captured once per session; each accuracy target is its own test, so a miss names the
feature. The targets are :data:`fishmocap.synth.score.THRESHOLDS` (lengths in body
lengths); ``benchmarks/accuracy_capture.py`` runs the same scoring on longer clips.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from fishmocap.synth import generate_fish_video
from fishmocap.synth.score import THRESHOLDS, CaptureScore, score_capture

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def score(tmp_path_factory: pytest.TempPathFactory) -> CaptureScore:
    capture = pytest.importorskip("fishmocap.capture.pipeline")
    out: Path = tmp_path_factory.mktemp("e2e") / "fish.mp4"
    video = generate_fish_video(out, width=960, height=544, fps=30.0, seconds=3.0, seed=1)
    videocapture = pytest.importorskip("fishmocap.io.videocapture")
    motion = videocapture.capture_video(str(video.path), capture.CaptureParams(), progress=False)
    assert len(motion.frames) == len(video.truth.frames)
    return score_capture(motion, video.truth, body_length=video.body_length, skip_seconds=1.0)


def _target(name: str, op: str, limit: float):
    # m_dir: the capture's heading (centre -> head) against the truth's spine heading
    # (centre -> snout), both since issue 12 (the capture's was the mask's PCA, 33.9 deg off).
    return pytest.param(name, op, limit, id=name)


@pytest.mark.parametrize(("name", "op", "limit"), [_target(*t) for t in THRESHOLDS])
def test_capture_meets_accuracy_target(score: CaptureScore, name: str, op: str, limit: float):
    value = getattr(score, name)
    ok = value >= limit if op == ">=" else value <= limit
    assert ok, f"{name} = {value:.4g}, target {op} {limit:g} (full score: {score})"


def test_score_sees_every_frame_after_warm_up(score: CaptureScore) -> None:
    assert score.frames == 60
