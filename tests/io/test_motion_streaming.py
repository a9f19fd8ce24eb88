"""The motion file streamed frame by frame, and its compact contour encoding (issue 16,
item 4 of the report: capture memory independent of the video's length)."""

from __future__ import annotations

import gzip
import json
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from fishmocap.errors import FormatError
from fishmocap.io.motionfile import (
    MotionWriter,
    chain_to_contour,
    contour_to_chain,
    load_motion,
    save_motion,
)
from fishmocap.motion import Motion, MotionFrame


@pytest.fixture(scope="module")
def captured(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Motion]:
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.io.videocapture import capture_video
    from fishmocap.synth import generate_fish_video

    d = tmp_path_factory.mktemp("stream")
    generate_fish_video(d / "v.mp4", width=320, height=192, seconds=1.0, seed=6)
    return d, capture_video(d / "v.mp4", CaptureParams(), progress=False)


def test_chain_code_is_lossless_and_short(captured: tuple[Path, Motion]) -> None:
    _, motion = captured
    for f in motion.tracked_frames:
        c = np.round(f.pose.contour, 3)
        chain = contour_to_chain(c)
        assert chain is not None  # the capture's contours are pixel chains
        assert np.array_equal(chain_to_contour(chain, ndigits=3), c)
        assert len(json.dumps(chain)) * 8 < len(json.dumps(c.tolist()))
    # a contour that is not a pixel chain is kept as points
    tri = np.array([[0.0, 0.0], [10.0, 0.0], [3.3, 7.1]])
    assert contour_to_chain(tri) is None


def test_streamed_file_is_the_saved_file(captured: tuple[Path, Motion], tmp_path: Path) -> None:
    _, motion = captured
    for compact in (False, True):
        for name in ("a.motion.json", "a.motion.json.gz"):
            save_motion(motion, tmp_path / f"saved-{compact}-{name}", compact=compact)
            with MotionWriter(tmp_path / f"streamed-{compact}-{name}", compact=compact) as w:
                for f in motion.frames:
                    w.write(f)
                w.finish(motion.source, motion.params)
            a = (tmp_path / f"saved-{compact}-{name}").read_bytes()
            b = (tmp_path / f"streamed-{compact}-{name}").read_bytes()
            if name.endswith(".gz"):  # (the headers' OS byte differs)
                a, b = gzip.decompress(a), gzip.decompress(b)
            assert a == b, (compact, name)
            back = load_motion(tmp_path / f"streamed-{compact}-{name}")
            for x, y in zip(back.frames, motion.frames, strict=True):
                assert (x.pose is None) == (y.pose is None)
                if x.pose is not None:
                    assert np.allclose(x.pose.contour, y.pose.contour, atol=6e-4)
                    assert np.allclose(x.pose.head, y.pose.head, atol=6e-4)
    assert b"contour_chain" in (tmp_path / "streamed-True-a.motion.json").read_bytes()
    assert len(list(tmp_path.iterdir())) == 8  # no temporary files left


def test_a_bad_frame_or_an_error_writes_nothing(captured: tuple[Path, Motion], tmp_path: Path) -> None:
    _, motion = captured
    out = tmp_path / "m.motion.json"
    out.write_text("old")
    with pytest.raises(FormatError, match="comes after"), MotionWriter(out) as w:
        w.write(motion.frames[3])
        w.write(motion.frames[1])  # going back
    with pytest.raises(KeyboardInterrupt), MotionWriter(out) as w:
        w.write(motion.frames[0])
        raise KeyboardInterrupt
    assert out.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["m.motion.json"]


def test_capture_keeps_no_frame_when_streaming(captured: tuple[Path, Motion], tmp_path: Path) -> None:
    """Python memory held after N frames does not grow with N (the poses are in the file)."""
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.workflows import capture_to_files

    d, motion = captured
    tracemalloc.start()
    kept: list[int] = []

    class Probe(MotionWriter):
        def write(self, frame: MotionFrame) -> None:
            super().write(frame)
            if self.n_frames in (5, len(motion.frames) - 1):
                kept.append(tracemalloc.get_traced_memory()[0])

    import fishmocap.io.motionfile as mf

    orig = mf.MotionWriter
    mf.MotionWriter = Probe  # type: ignore[misc]
    try:
        summary = capture_to_files(d / "v.mp4", CaptureParams(), tmp_path / "m.motion.json", progress=False)
    finally:
        mf.MotionWriter = orig  # type: ignore[misc]
        tracemalloc.stop()
    assert summary.n_frames == len(motion.frames) and summary.n_tracked == len(motion.tracked_frames)
    per_frame = (kept[1] - kept[0]) / (len(motion.frames) - 6)
    assert per_frame < 2000, per_frame  # was ~10 kB of poses (+ the whole document at save)
    assert len(load_motion(tmp_path / "m.motion.json").tracked_frames) == summary.n_tracked
