"""The backward pass (capture/backfill.py): a fish still from the first frame, held in the
background model, is captured from frame 0, not only once it moves."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fishmocap.capture.backfill import Backfill
from fishmocap.capture.pipeline import CaptureParams, CaptureResult
from fishmocap.io.videocapture import capture_video

from .test_larva_features import _err, draw_larva
from .test_pipeline import MemorySource

BL = 90.0
STILL = 36  # frames 0..35: still (the seed's median holds the larva), then the tail beats


def _restrained(n: int = 60) -> tuple[list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
    """A head-restrained larva (snout fixed, facing right), still for STILL frames, then
    beating its tail; RGB frames and the (snout, tail tip) of each."""
    images, truth = [], []
    for i in range(n):
        turn = 0.0 if i < STILL else 1.1 * np.sin(2 * np.pi * (i - STILL) / 8.0 + 0.5)
        gray, _, snout, tip = draw_larva(
            bl=BL, turn=turn, angle=np.pi - 0.5 * turn, faint=60.0, size=160, seed=i, head_at=(140.0, 80.0)
        )
        images.append(np.dstack([gray] * 3))
        truth.append((snout, tip))
    return images, truth


def test_still_at_start_fish_is_tracked_from_frame_0():
    images, truth = _restrained()
    m = capture_video(MemorySource(images), CaptureParams(), progress=False)
    untracked = [f.index for f in m.frames if f.pose is None]
    # Before the backward pass (issue 12): frames 0..35 untracked, as the stytra
    # head-restrained larva's 0..18.
    assert not untracked, untracked
    assert [f.index for f in m.frames] == list(range(len(images)))
    for f in m.frames[:STILL]:
        snout, tip = truth[f.index]
        assert _err(f.pose.head, snout, BL) < 0.04, f.index
        assert _err(f.pose.tail, tip, BL) < 0.06, f.index
        assert f.confidence > 0.0


def _frame(i: int) -> SimpleNamespace:
    return SimpleNamespace(index=i, time=i / 30.0, image=np.zeros((4, 4, 3), np.uint8))


def _untracked() -> CaptureResult:
    return CaptureResult(pose=None, mask=np.zeros((4, 4), np.uint8), contour=None, timings={})


def test_backfill_holds_at_most_max_frames_and_keeps_the_order():
    fill = Backfill(max_frames=5)
    out = []
    for i in range(12):
        out += fill.deliver(_frame(i), _untracked())
        assert len(fill._held) <= 5
    assert [f.index for f, _ in out] == list(range(7))  # the earliest released untracked
    out += fill.flush()
    assert [f.index for f, _ in out] == list(range(12)) and fill.active


@pytest.mark.parametrize("background", ["mog2"])
def test_no_backward_pass_where_the_background_cannot_be_copied(background):
    # OpenCV's subtractors cannot be copied: the capture runs, frames before the fish
    # moves stay untracked (documented), nothing fails.
    images, _ = _restrained(48)
    m = capture_video(MemorySource(images), CaptureParams(background=background), progress=False)
    assert len(m.frames) == 48 and m.frames[-1].pose is not None


def test_no_fish_is_made_up_before_it_appears():
    # Frames 0..9 are empty floor; the larva appears at frame 10 and swims on. The
    # backward pass from frame 10 finds no fish in frame 9 (nothing of its size there)
    # and stops: frames 0..9 stay untracked.
    images = []
    for i in range(40):
        gray, _, _, _ = draw_larva(
            bl=BL,
            turn=0.6 * np.sin(i / 3.0),
            angle=0.2,
            faint=60.0,
            size=160,
            seed=i,
            head_at=(40.0 + 2.0 * i, 80.0),
        )
        if i < 10:
            rng = np.random.default_rng(1000 + i)
            gray = np.clip(np.round(215.0 + rng.normal(0.0, 4.0, gray.shape)), 0, 255).astype(np.uint8)
        images.append(np.dstack([gray] * 3))
    m = capture_video(MemorySource(images), CaptureParams(), progress=False)
    assert all(f.pose is None for f in m.frames[:10])
    assert sum(f.pose is not None for f in m.frames[10:]) >= 28
