"""Generated scenes on seeds no tuning looked at (issue 12: score fresh seeds).

``benchmarks/accuracy_capture.py`` draws fresh seeds each run. Seed 731 came out far from
the targets (57 head/tail swaps in 4 s of the default scene, 23 in the C-bend cell) while
its neighbours passed, at confidence 0.95-1.0. Two causes: its fins, translucent, were
segmented as their rays, a comb that doubled the outline's length, so that by arc length
the caudal fin's two lobes were "half the outline apart" and both end candidates lay on
the tail (features: the halves are measured along the smooth contour); and in the 2 s
clip the background seed held a ghost of the slow fish, its fins and shadow, that cut
the caudal fin off the mask (background.seed_image). Weak end contrasts (36 against 61
grey levels) then decided against the previous head (ends.decide_ends: continuity
holds unless the evidence is strong). Seeds 901 (default) and 902 (C-bend) were drawn
fresh for issue 12's last round and pass; 732 is the old control.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.videocapture import capture_video
from fishmocap.synth import generate_fish_video
from fishmocap.synth.scene import SCENES
from fishmocap.synth.score import score_capture


def _score(cell: str, seed: int, tmp_path: Path):  # noqa: ANN202 - test helper
    sc = SCENES[cell]
    video = generate_fish_video(
        tmp_path / f"{cell}-{seed}.mp4", width=960, height=544, seconds=2.0, seed=seed,
        body_length=sc.body_length, scene=sc,
    )
    motion = capture_video(str(video.path), CaptureParams(background="median"), progress=False)
    return score_capture(motion, video.truth, body_length=video.body_length, skip_seconds=0.5)


@pytest.mark.parametrize(
    ("cell", "seed"), [("default", 731), ("default", 732), ("default", 901), ("c-bend", 902)]
)
def test_scene_on_an_unseen_seed_has_no_swaps(cell: str, seed: int, tmp_path: Path) -> None:
    s = _score(cell, seed, tmp_path)
    assert s.tracked_fraction >= 0.99
    assert s.head_tail_swaps == 0  # seed 731: 4 in these 2 s before (57 in 4 s)
    assert s.head_median <= 0.015 and s.tail_median <= 0.015  # 731: tail median 11 % before
    assert s.head_p95 <= 0.04
