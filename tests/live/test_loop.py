"""The live loop on files and in-memory frames: runs headless, tracks, records, stats."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.errors import FishmocapError
from fishmocap.live.loop import DisplayError, FrameSlot, LivePipeline, Recorder, run_live

from .support import ListSource, decode_count


def _ink_centroid(rgb: np.ndarray) -> np.ndarray | None:
    """Centroid (x, y) of the non-white pixels of a rendered model on white."""
    ys, xs = np.nonzero((rgb < 235).any(axis=2))
    return None if xs.size == 0 else np.array([xs.mean(), ys.mean()])


def test_headless_file_run_tracks_records_and_writes_stats(clip, model_file, tmp_path):
    video, truth = clip
    rec, st_path = tmp_path / "rec.mp4", tmp_path / "stats.json"
    stats = run_live(video, model=model_file, headless=True, record=rec, stats_path=st_path,
                     realtime=False)
    n = len(truth)
    assert stats.frames_in == n and stats.frames_processed == n
    assert stats.frames_dropped == 0 and not stats.live
    assert stats.frames_tracked >= 0.9 * n
    assert stats.ended_by == "end of source" and not stats.source_error
    # The recording is playable: every frame, source panel + gap + model panel, even size.
    frames, (w, h) = decode_count(rec)
    assert frames == n
    assert h == 192 and w >= 2 * 320 and w % 2 == 0 and h % 2 == 0
    assert stats.recordings == [(str(rec), n)]
    d = json.loads(st_path.read_text())
    assert d["frames_processed"] == n and d["frames_tracked"] == stats.frames_tracked
    for stage in ("decode", "background", "filter", "features", "retarget", "render", "total"):
        s = d["stages_ms"][stage]
        assert s["n"] > 0 and 0 <= s["median"] <= s["p95"] < 10_000
    assert d["latency_ms"]["n"] == n
    assert "FPS" in stats.summary()


def test_model_follows_the_fish(clip, picture_model):
    """The rendered model sits where the true fish is (render size = source size, so
    output pixels are source pixels), in every tracked frame."""
    from fishmocap.io.sources import open_source

    video, truth = clip
    src = open_source(video)
    pipe = LivePipeline(src, picture_model, CaptureParams())
    seen: list[tuple[int, bool, np.ndarray | None]] = []
    pipe.on_output = lambda view, c, rgb: seen.append(
        (c.arrived.frame.index, c.pose is not None, _ink_centroid(rgb))
    )
    pipe.run()
    bl = 0.22 * 320
    errs = [np.hypot(*(ink - truth[i].center)) for i, ok, ink in seen if ok and ink is not None]
    assert len(errs) >= 0.9 * len(truth)
    assert np.median(errs) < 0.25 * bl and max(errs) < 0.5 * bl
    # it moves with the fish, not a still picture
    inks = np.array([ink for _, ok, ink in seen if ok and ink is not None])
    assert np.ptp(inks, axis=0).max() > 0.3 * bl


def _leave_and_cover(frames: list[np.ndarray]) -> list[np.ndarray]:
    """The fish gone for frames 30–49 (empty tank), the camera covered for 70–77."""
    bg = np.median(np.stack(frames[::3]), axis=0)
    noise = np.random.default_rng(0).normal(0.0, 2.0, (20, *bg.shape))
    out = list(frames)
    for k, i in enumerate(range(30, 50)):
        out[i] = np.clip(bg + noise[k], 0, 255).astype(np.uint8)
    for i in range(70, 78):
        out[i] = np.full_like(frames[i], 8)
    return out


@pytest.mark.parametrize("stage", ["render", "capture"])
def test_fish_leaves_and_comes_back(clip_frames, picture_model, stage):
    """Either thread may retarget (picture models: the render thread; 3D: capture)."""
    frames, truth = clip_frames
    seq = _leave_and_cover(frames)
    pipe = LivePipeline(ListSource(seq), picture_model, CaptureParams())
    assert pipe.retarget_stage == "render"  # a picture model
    pipe.retarget_stage = stage
    log: dict[int, tuple[bool, np.ndarray | None]] = {}
    pipe.on_output = lambda view, c, rgb: log.setdefault(
        c.arrived.frame.index, (c.pose is not None, c.vertices)
    )
    stats = pipe.run()
    assert stats.frames_processed == len(seq)  # the loop never stopped
    tracked = np.array([log[i][0] for i in range(len(seq))])
    assert tracked[:30].mean() > 0.9
    assert not tracked[32:50].any()  # no fish, no pose
    assert tracked[55:70].all()  # found again on its return
    assert not tracked[71:78].any()  # covered
    assert tracked[83:].mean() > 0.9  # and again after the cover
    # While untracked the model holds its last tracked pose.
    last = max(i for i in range(30) if tracked[i])
    np.testing.assert_array_equal(log[40][1], log[last][1])


def test_select_beside_the_fish_is_noted_not_fatal(clip_frames, picture_model):
    frames, _ = clip_frames
    pipe = LivePipeline(ListSource(frames[:20]), picture_model, CaptureParams())
    pipe.reselect((2.0, 2.0))  # the corner: background
    stats = pipe.run()
    assert stats.frames_processed == 20 and stats.reselections == 1
    assert any("not on a fish" in n for n in stats.notes)
    assert stats.frames_tracked >= 15  # back to the largest moving object


def test_no_display_needs_headless(model_file, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    with pytest.raises(DisplayError, match="--headless") as ei:
        run_live("whatever.mp4", model=model_file)
    assert "\n" not in str(ei.value)


def test_bad_inputs_are_one_line_errors(clip, model_file, picture_model, tmp_path):
    video, _ = clip
    with pytest.raises(FishmocapError, match="no such file"):
        run_live(video, model=tmp_path / "missing.fishmodel", headless=True)
    with pytest.raises(FishmocapError, match="frames"):
        run_live(video, model=model_file, headless=True, frames=0)
    with pytest.raises(FishmocapError, match="l_num"):
        LivePipeline(ListSource([np.zeros((64, 64, 3), np.uint8)]), picture_model,
                     CaptureParams(l_num=9))


def test_frames_limit_stops_early(clip, model_file):
    video, _ = clip
    stats = run_live(video, model=model_file, headless=True, frames=10, realtime=False)
    assert stats.frames_processed == 10 and stats.ended_by == "10 frames"


def test_frame_slot_latest_wins_and_blocking():
    s = FrameSlot(capacity=1, drop=True)
    for i in range(5):
        assert s.put(i)
    assert s.get() == 4 and s.dropped == 4
    b = FrameSlot(capacity=2, drop=False)
    b.put(1)
    b.put(2)
    b.close()
    assert not b.put(3)
    assert [b.get(), b.get()] == [1, 2]
    assert b.get() is not None and b.dropped == 0  # _END after the drain


def test_recorder_fills_dropped_frames_to_keep_the_timeline(tmp_path):
    rec = Recorder(tmp_path / "r.mp4", fps=30.0)
    img = np.zeros((32, 48, 3), np.uint8)
    for i in (0, 1, 4, 5):  # 2 and 3 were dropped
        rec.put(img, i)
    rec.close()
    assert rec.frames_written == 6
    assert decode_count(tmp_path / "r.mp4")[0] == 6


def test_recorder_abort_leaves_nothing(tmp_path):
    rec = Recorder(tmp_path / "r.mp4", fps=30.0)
    rec.put(np.zeros((32, 48, 3), np.uint8), 0)
    rec.close(abort=True)
    assert os.listdir(tmp_path) == []  # neither the video nor its temporary file
