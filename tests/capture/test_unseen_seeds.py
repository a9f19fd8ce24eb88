"""The default scene on seeds no tuning looked at (issue 12: score fresh seeds).

``benchmarks/accuracy_capture.py`` draws fresh seeds each run; seed 731 is one that came
out far from the targets (57 head/tail swaps in 4 s) while its neighbours pass, and it is
kept here so that the failure stays in view until it is fixed: frames whose mask carries
a wisp of the background's ghost off the snout (the far point then lies on the wisp), and
frames where weak end contrasts (36 against 61 grey levels) put the head on the caudal
peduncle. Seed 732 is the control: the same scene, every target met.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.videocapture import capture_video
from fishmocap.synth import generate_fish_video
from fishmocap.synth.scene import SCENES
from fishmocap.synth.score import score_capture


def _score(seed: int, tmp_path: Path):  # noqa: ANN202 - test helper
    sc = SCENES["default"]
    video = generate_fish_video(
        tmp_path / f"default-{seed}.mp4", width=960, height=544, seconds=2.0, seed=seed,
        body_length=sc.body_length, scene=sc,
    )
    motion = capture_video(str(video.path), CaptureParams(background="median"), progress=False)
    return score_capture(motion, video.truth, body_length=video.body_length, skip_seconds=0.5)


@pytest.mark.parametrize(
    "seed",
    [
        732,
        pytest.param(731, marks=pytest.mark.xfail(strict=True, reason=(
            "issue 12, open: default scene, seed 731, 2 s: 95.6 % tracked, 4 head/tail swaps (a "
            "ghost wisp off the snout in the first frames; weak end contrasts put the head on "
            "the peduncle)"
        ))),
    ],
)
def test_default_scene_on_an_unseen_seed_has_no_swaps(seed: int, tmp_path: Path) -> None:
    s = _score(seed, tmp_path)
    assert s.tracked_fraction >= 0.99
    assert s.head_tail_swaps == 0 and s.head_median <= 0.015
