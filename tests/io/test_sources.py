"""Frame sources against generated clips whose pixels encode the frame index."""

from __future__ import annotations

import time
from pathlib import Path

import av
import numpy as np
import pytest
from PIL import Image

from fishmocap.errors import SourceError
from fishmocap.io.sources import (
    CameraSource,
    Frame,
    ImageSequenceSource,
    RealtimeSource,
    VideoFileSource,
    open_source,
)

from .conftest import H, W, index_image, make_video, read_index

# ------------------------------------------------------------------------------ videos


@pytest.mark.parametrize("suffix", [".mp4", ".avi", ".mov", ".mkv"])
def test_video_frames_have_index_time_size_and_rgb_order(tmp_path: Path, suffix: str) -> None:
    path = make_video(tmp_path / f"v{suffix}", n=12, fps=25)
    with open_source(path) as src:
        assert isinstance(src, VideoFileSource)
        assert (src.width, src.height, src.fps, src.is_live) == (W, H, 25.0, False)
        assert src.frame_count in (12, None)  # mkv has no frame count in its header
        frames = list(src)
    assert [f.index for f in frames] == list(range(12))
    np.testing.assert_allclose([f.time for f in frames], np.arange(12) / 25, atol=1e-6)
    for f in frames:
        assert isinstance(f, Frame)
        assert f.image.shape == (H, W, 3) and f.image.dtype == np.uint8
        assert read_index(f.image) == pytest.approx(f.index, abs=0.3)
        block = f.image[10:14, 2 * f.index + 2 : 2 * f.index + 6].reshape(-1, 3).mean(axis=0)
        assert block[0] > 200 and block[2] < 60  # red stays red: RGB, not BGR


def test_video_can_be_iterated_twice_and_closes(clip: Path) -> None:
    src = open_source(clip)
    first = [f.index for f in src]
    again = [f.index for f in src]
    assert first == again == list(range(20))
    src.close()
    src.close()  # idempotent


def test_decoding_threads_give_the_same_frames(clip: Path) -> None:
    """threads=1 (the capture's reader decodes alone) or 2 gives FFmpeg's threaded
    decode's frames, pixel for pixel; the attribute applies from the next iteration;
    nonsense is a SourceError."""
    src = VideoFileSource(clip)
    ref = [f.image for f in src]
    for n in (1, 2, False):
        src.threads = n
        got = [f.image for f in src]
        assert len(got) == len(ref)
        for a, b in zip(got, ref, strict=True):
            np.testing.assert_array_equal(a, b)
    src.close()
    for bad in (0, -2, 1.5, "two"):
        with pytest.raises(SourceError, match="threads"):
            VideoFileSource(clip, threads=bad)


def test_share_cores_sets_only_default_threads(clip: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """share_cores gives a default-threaded file cores - busy decoding threads (at least
    one), also behind a RealtimeSource; a caller's own choice stays."""
    import os

    from fishmocap.io.sources import share_cores

    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    src = VideoFileSource(clip)
    share_cores(src, 2)
    assert src.threads == 6
    inner = VideoFileSource(clip)
    share_cores(RealtimeSource(inner), 1)
    assert inner.threads == 7
    own = VideoFileSource(clip, threads=3)
    share_cores(own, 1)
    assert own.threads == 3
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    two = VideoFileSource(clip)
    share_cores(two, 2)
    assert two.threads == 1


def test_sample_frames_seeks_evenly(tmp_path: Path) -> None:
    path = make_video(tmp_path / "s.mp4", n=21, fps=30)
    with open_source(path) as src:
        got = [round(read_index(img)) for img in src.sample_frames(5)]
        assert got == [0, 5, 10, 15, 20]
        assert [round(read_index(img)) for img in src.sample_frames(50)] == list(range(21))
        assert src.sample_frames(0) == []


def test_sample_frames_without_frame_count(tmp_path: Path) -> None:
    path = make_video(tmp_path / "s.mkv", n=13, fps=25)
    with open_source(path) as src:
        assert src.frame_count is None
        assert [round(read_index(img)) for img in src.sample_frames(3)] == [0, 6, 12]


def _gop_video(path: Path, *, n: int, gop: int, fps: int = 30) -> tuple[Path, list[int]]:
    """An index-image H.264 clip (B-frames on) with a keyframe every ``gop`` frames; also
    the keyframes' frame indices as the demuxer reports them."""
    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=fps)
        s.width, s.height, s.pix_fmt = 2 * n + 16, H, "yuv444p"
        s.options = {"crf": "0", "g": str(gop), "sc_threshold": "0"}
        for i in range(n):
            img = index_image(i, width=2 * n + 16)
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(p)
        for p in s.encode():
            out.mux(p)
    with av.open(str(path)) as c:
        st = c.streams.video[0]
        keys = sorted(
            round(float((p.pts - (st.start_time or 0)) * st.time_base) * fps)
            for p in c.demux(st)
            if p.is_keyframe and p.pts is not None
        )
    return path, keys


def test_sample_frames_keyframes_at_or_before_the_targets(tmp_path: Path) -> None:
    path, keys = _gop_video(tmp_path / "g.mp4", n=60, gop=10)
    assert keys == [0, 10, 20, 30, 40, 50]
    with open_source(path) as src:
        targets = [int(round(v)) for v in np.linspace(0, 59, 7)]  # 0 10 20 30 39 49 59
        got = [round(read_index(img)) for img in src.sample_frames(7, exact=False)]
        # the keyframe at or before each target, each once, in order
        expected = sorted({max(k for k in keys if k <= t) for t in targets})
        assert got == expected == [0, 10, 20, 30, 40, 50]
        # the pixels are the keyframe's own (decoded alone, not a neighbour's)
        frames = {f.index: f.image for f in src}
        for img, i in zip(src.sample_frames(7, exact=False), got, strict=True):
            np.testing.assert_array_equal(img, frames[i])
        # exact seeks still return the targets themselves
        assert [round(read_index(img)) for img in src.sample_frames(7)] == targets
        assert src.sample_frames(0, exact=False) == []


def test_sample_frames_keyframes_scarce(clip: Path, tmp_path: Path) -> None:
    # x264's default GOP (250) in a 20-frame clip: one keyframe for every target.
    with open_source(clip) as src:
        got = src.sample_frames(5, exact=False)
        assert len(got) == 1 and round(read_index(got[0])) == 0
    path, keys = _gop_video(tmp_path / "g.mp4", n=40, gop=16)
    with open_source(path) as src:
        got = [round(read_index(img)) for img in src.sample_frames(15, exact=False)]
        assert got == keys == [0, 16, 32]  # fewer than asked for


def test_sample_frames_keyframes_of_intra_only_and_image_sequences(tmp_path: Path) -> None:
    avi = make_video(tmp_path / "m.avi", n=21, fps=30)  # MJPEG: every frame a keyframe
    with open_source(avi) as src:
        assert [round(read_index(img)) for img in src.sample_frames(5, exact=False)] == [0, 5, 10, 15, 20]
    for i in range(5):
        Image.fromarray(index_image(i)).save(tmp_path / f"f{i}.png")
    with open_source(tmp_path / "f*.png") as src:
        assert [round(read_index(img)) for img in src.sample_frames(3, exact=False)] == [0, 2, 4]


def test_fps_override_retimes_a_video(clip: Path) -> None:
    with open_source(clip, fps=100) as src:
        assert src.fps == 100
        times = [f.time for f in src]
    np.testing.assert_allclose(times, np.arange(20) / 100)


def test_missing_path_is_a_source_error(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="no such file"):
        open_source(tmp_path / "nope.mp4")


def test_not_a_video(tmp_path: Path) -> None:
    bad = tmp_path / "notes.mp4"
    bad.write_text("this is not a video\n" * 50)
    with pytest.raises(SourceError, match="not a video") as e:
        open_source(bad)
    assert "\n" not in str(e.value) and "notes.mp4" in str(e.value)


def test_truncated_mp4_fails_at_open(clip: Path) -> None:
    data = clip.read_bytes()
    clip.write_bytes(data[: len(data) // 2])  # the index (moov) is at the end: gone
    with pytest.raises(SourceError, match=r"clip\.mp4"):
        open_source(clip)


@pytest.mark.parametrize(("suffix", "keep"), [(".avi", 0.6), (".mkv", 0.9)])
def test_truncated_video_raises_naming_the_frame(tmp_path: Path, suffix: str, keep: float) -> None:
    path = make_video(tmp_path / f"t{suffix}", n=20)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    got: list[int] = []
    with open_source(path) as src, pytest.raises(SourceError, match=r"frame \d+") as e:
        for f in src:
            got.append(f.index)
    assert 0 < len(got) < 20
    assert f"frame {len(got)}" in str(e.value)  # names the first frame it could not give
    assert "\n" not in str(e.value)


# ----------------------------------------------------------------------- image sequences


def _write_sequence(folder: Path, indices: list[int], *, name: str = "img{}.png") -> None:
    folder.mkdir(exist_ok=True)
    for i in indices:
        Image.fromarray(index_image(i)).save(folder / name.format(i))


def test_image_folder_in_natural_order(tmp_path: Path) -> None:
    seq = tmp_path / "seq"
    _write_sequence(seq, [10, 2, 1, 11, 3])
    (seq / "readme.txt").write_text("not an image")
    with open_source(seq) as src:
        assert isinstance(src, ImageSequenceSource)
        assert [Path(f).name for f in src.files] == [
            "img1.png",
            "img2.png",
            "img3.png",
            "img10.png",
            "img11.png",
        ]
        assert (src.width, src.height, src.fps, src.frame_count) == (W, H, 30.0, 5)
        frames = list(src)
    assert [round(read_index(f.image)) for f in frames] == [1, 2, 3, 10, 11]
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    np.testing.assert_allclose([f.time for f in frames], np.arange(5) / 30)
    assert frames[0].image[12, 6].tolist() == [255, 0, 0]  # lossless and RGB


def test_glob_pattern_and_fps_override(tmp_path: Path) -> None:
    _write_sequence(tmp_path / "s", [1, 2, 3], name="a{}.png")
    _write_sequence(tmp_path / "s", [7], name="b{}.png")
    with open_source(str(tmp_path / "s" / "a*.png"), fps=12.5) as src:
        assert src.frame_count == 3 and src.fps == 12.5
        assert [f.time for f in src] == pytest.approx([0, 0.08, 0.16])
        assert [round(read_index(img)) for img in src.sample_frames(2)] == [1, 3]


def test_grey_and_jpeg_images_become_rgb(tmp_path: Path) -> None:
    seq = tmp_path / "g"
    seq.mkdir()
    Image.fromarray(np.full((H, W), 77, np.uint8)).save(seq / "f1.png")
    Image.fromarray(np.full((H, W, 3), (200, 30, 10), np.uint8)).save(seq / "f2.jpg", quality=95)
    frames = list(open_source(seq))
    assert frames[0].image.shape == (H, W, 3) and frames[0].image[0, 0].tolist() == [77, 77, 77]
    r, g, b = frames[1].image[H // 2, W // 2].astype(int)
    assert r > 180 and b < 40


def test_images_of_different_sizes_are_refused(tmp_path: Path) -> None:
    seq = tmp_path / "mixed"
    _write_sequence(seq, [1, 2])
    Image.fromarray(np.zeros((10, 10, 3), np.uint8)).save(seq / "img3.png")
    with pytest.raises(SourceError, match=r"img3\.png is 10x10, expected 64x48"):
        open_source(seq)


def test_folder_without_images(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "x.txt").write_text("x")
    with pytest.raises(SourceError, match="no .*images"):
        open_source(tmp_path / "empty")
    with pytest.raises(SourceError, match="no .*images"):
        open_source(str(tmp_path / "*.png"))


# ------------------------------------------------------------------------------- cameras


class FakeCapture:
    """cv2.VideoCapture look-alike: ``n`` BGR frames, then nothing (a pulled cable)."""

    def __init__(self, n: int, *, opened: bool = True) -> None:
        self.n, self.i, self.opened, self.released = n, 0, opened, False

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return self.opened

    def read(self) -> tuple[bool, np.ndarray | None]:
        if self.i >= self.n:
            return False, None
        self.i += 1
        return True, index_image(self.i - 1)[:, :, ::-1].copy()  # OpenCV hands out BGR

    def get(self, prop: int) -> float:
        return 0.0

    def release(self) -> None:
        self.released = True


def test_camera_that_cannot_be_opened() -> None:
    with pytest.raises(SourceError, match="camera 3: cannot be opened"):
        CameraSource(3, capture_factory=lambda i: FakeCapture(0, opened=False))
    with pytest.raises(SourceError, match="camera 97: cannot be opened"):
        open_source("97")  # a digit string that is no path → a device index


def test_camera_disconnect_raises_after_the_delivered_frames() -> None:
    cap = FakeCapture(4)
    src = CameraSource(0, capture_factory=lambda i: cap, disconnect_timeout=0.05)
    assert src.is_live and src.frame_count is None and src.sample_frames(3) == []
    assert (src.width, src.height, src.fps) == (W, H, 30.0)
    got: list[Frame] = []
    with pytest.raises(SourceError, match="camera 0: disconnected after frame 3"):
        for f in src:
            got.append(f)
    assert src.disconnected
    assert [f.index for f in got] == [0, 1, 2, 3]
    assert [round(read_index(f.image)) for f in got] == [0, 1, 2, 3]  # converted to RGB
    assert all(b.time >= a.time for a, b in zip(got[:-1], got[1:], strict=True))
    src.close()
    assert cap.released


# ------------------------------------------------------------------------ real-time mode


def test_realtime_keeps_the_files_pace(tmp_path: Path) -> None:
    path = make_video(tmp_path / "rt.mp4", n=15, fps=50)
    with open_source(path, realtime=True) as src:
        assert isinstance(src, RealtimeSource) and src.is_live and src.sample_frames(2) == []
        start = time.monotonic()
        got = [(f, time.monotonic() - start) for f in src]
    idx = [f.index for f, _ in got]
    assert idx == sorted(set(idx)) and idx[-1] == 14  # increasing; the last one always arrives
    assert src.delivered == len(got) and src.delivered + src.dropped == 15
    for f, t in got:  # never ahead of the file's clock (a frame is published at its time)
        assert t >= f.time - 1e-3
    assert got[-1][1] >= 14 / 50 - 1e-3


def test_realtime_drops_frames_for_a_slow_consumer(tmp_path: Path) -> None:
    path = make_video(tmp_path / "rt.mp4", n=25, fps=50)
    with open_source(path, realtime=True) as src:
        got = []
        for f in src:
            got.append(f.index)
            time.sleep(0.1)  # 5 frame periods per frame
    assert src.dropped >= 10  # at most ~7 of 25 frames can be taken in 0.5 s
    assert src.delivered == len(got) and src.delivered + src.dropped == 25
    assert got == sorted(set(got)) and got[-1] == 24
    assert max(np.diff(got)) >= 2  # gaps: it handed out the latest, not the next


def test_realtime_keeps_frames_for_a_briefly_late_consumer(tmp_path: Path) -> None:
    """A consumer late by 2.5 frame periods now and then (a thread scheduled late) loses
    no frame from the two-frame buffer; the one-frame buffer of before lost one each time."""
    path = make_video(tmp_path / "rt.mp4", n=30, fps=20)
    for capacity, lossless in ((2, True), (1, False)):
        with RealtimeSource(open_source(path), capacity=capacity) as src:
            got = []
            for f in src:
                got.append(f.index)
                if f.index % 6 == 3:
                    time.sleep(2.5 / 20)
        assert src.delivered + src.dropped == 30 and got[-1] == 29
        assert (src.dropped == 0) is lossless, (capacity, src.dropped)
    with pytest.raises(SourceError, match="capacity"):
        RealtimeSource(open_source(path), capacity=0)


def test_realtime_passes_a_decode_error_on(tmp_path: Path) -> None:
    path = make_video(tmp_path / "t.avi", n=20, fps=200)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * 0.6)])
    with open_source(path, realtime=True) as src, pytest.raises(SourceError, match="frame"):
        for _ in src:
            pass


# ---------------------------------------------------------------------------- real clips

REAL = {  # file: (width, height, fps as the container says, frame count)
    "trout.avi": (640, 512, 10.0, 57),
    "stytra-head-restrained-tail.mp4": (148, 70, 200.0, 220),
    "stytra-free-swim-crop.mp4": (210, 80, 500.0, 385),
    "stytra-arena.mp4": (300, 300, 180.0, 50),
    "tracktor-faststart-overlay.mp4": (960, 540, 30.0, 528),
    "larva-cstart-full-1024.mp4": (1024, 1024, 30.0, 98),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_clips_open_with_their_sizes(shared_data: Path, name: str) -> None:
    w, h, fps, n = REAL[name]
    with open_source(shared_data / "video" / name) as src:
        assert (src.width, src.height, src.fps, src.frame_count) == (w, h, fps, n)
        samples = src.sample_frames(3)
        assert len(samples) == 3 and all(
            s.shape == (h, w, 3) and s.dtype == np.uint8 for s in samples
        )
        if n * w * h <= 640 * 512 * 60:  # decode the small ones fully
            frames = list(src)
            assert len(frames) == n and frames[-1].index == n - 1
            assert frames[-1].time == pytest.approx((n - 1) / fps)
            np.testing.assert_array_equal(frames[-1].image, samples[-1])


def test_real_image_sequence(shared_data: Path) -> None:
    with open_source(shared_data / "video" / "larva-cstart") as src:
        assert (src.width, src.height, src.frame_count, src.fps) == (320, 320, 98, 30.0)
        names = [Path(f).name for f in src.files]
        assert names == sorted(names)  # zero-padded names: natural = lexical here
        img = src.sample_frames(1)[0]
        assert img.shape == (320, 320, 3)


def test_frame_unpacks(clip: Path) -> None:
    with open_source(clip) as src:
        index, t, image = next(iter(src))
    assert (index, t, image.shape) == (0, 0.0, (H, W, 3))
