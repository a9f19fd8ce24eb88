"""Live sources: a camera faster than the loop (drops, no growing lag), a camera that
disconnects (clear message, playable recording), a file played in real time (no drift)."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.sources import CameraSource, open_source
from fishmocap.live.loop import LIVE_QUEUE, LivePipeline, run_live

from .support import FakeCapture, decode_count


def _camera(frames, fps, **kw):
    fake = FakeCapture(frames, fps, disconnect_after=kw.pop("disconnect_after", None))
    return CameraSource(0, fps=fps, capture_factory=lambda _: fake, **kw), fake


def test_fast_camera_frames_dropped_and_counted_no_growing_lag(clip_frames, picture_model):
    frames, _ = clip_frames
    fps = 400.0  # far faster than capture + retarget + render of a frame
    cam, fake = _camera(frames, fps)
    pipe = LivePipeline(cam, picture_model, CaptureParams())
    stats = pipe.run(max_frames=800)  # 2 s of camera time
    assert stats.live and stats.frames_dropped > 0
    # every frame the camera delivered was either processed or dropped (and counted)
    assert stats.frames_in == stats.frames_processed + stats.frames_dropped
    assert stats.frames_processed >= 20 and stats.frames_tracked >= 0.5 * stats.frames_processed
    # The output stays close to the camera's clock: the lag is one frame's work, not a
    # backlog. Seconds, generous for a loaded machine; it must not grow over the run.
    lag_s = np.asarray(stats.lag_frames) / fps
    third = len(lag_s) // 3
    assert np.median(lag_s[-third:]) < 0.5
    assert np.median(lag_s[-third:]) < np.median(lag_s[:third]) + 0.25
    assert np.percentile(stats.latency_ms, 50) < 500
    # Dropped by cause: the loop's bounded queue (the capture behind), never deeper than
    # LIVE_QUEUE frames, so a frame waits at most that many periods; all in --stats.
    d = stats.to_dict()
    by = d["frames_dropped_by_cause"]
    assert by["queue"] > 0 and sum(by.values()) == stats.frames_dropped
    assert d["queue_capacity"] == LIVE_QUEUE and 1 <= d["queue_depth"]["max"] <= LIVE_QUEUE + 1  # + the one taken
    assert d["queue_depth"]["n"] == stats.frames_processed
    assert 0 < d["dropped_percent"] < 100


def test_file_in_real_time_is_primed_before_its_clock(long_clip, picture_model):
    """The retargeter and renderer for the first tracked frame are made from the file's
    first frame before the clock starts, not while frames arrive (issue 15)."""
    pipe = LivePipeline(open_source(long_clip, realtime=True), picture_model, CaptureParams())
    k = pipe._renderer_k
    assert pipe._renderer is not None and k is not None
    stats = pipe.run(max_frames=20)
    assert stats.frames_tracked > 0 and pipe._rt.scale_k == pytest.approx(k)


def test_camera_disconnect_ends_run_with_message_and_playable_recording(
    clip_frames, model_file, tmp_path, capsys
):
    frames, _ = clip_frames
    cam, fake = _camera(frames, 30.0, disconnect_after=25, disconnect_timeout=0.3)
    rec, st = tmp_path / "rec.mp4", tmp_path / "stats.json"
    stats = run_live(cam, model=model_file, headless=True, record=rec, stats_path=st)
    assert stats.source_error and "disconnected" in stats.ended_by
    assert stats.frames_in == 25
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "camera 0: disconnected" in err and str(rec) in err
    n, _ = decode_count(rec)
    # the recording keeps the camera's timeline up to the last processed frame
    assert n == stats.recordings[0][1] and stats.frames_processed <= n <= 25
    assert st.is_file()


def test_file_in_real_time_no_drift(long_clip, model_file):
    """8 s of a 30 fps file played like a camera: the output stays < 2 frames behind."""
    stats = run_live(open_source(long_clip, realtime=True), model=model_file, headless=True)
    n = 240
    assert stats.live and stats.frames_processed + stats.frames_dropped >= n - 2
    assert stats.frames_processed >= 0.5 * n
    lag = np.asarray(stats.lag_frames)
    assert np.median(lag[-30:]) < 2.0  # the last second
    assert stats.frames_tracked >= 0.8 * stats.frames_processed
