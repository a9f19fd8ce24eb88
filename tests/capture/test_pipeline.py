"""CaptureParams, CaptureSession and capture_video on synthetic video with exact truth."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from fishmocap.capture import pipeline as pl
from fishmocap.capture.pipeline import CaptureParams, CaptureSession
from fishmocap.errors import FeatureError, NoFishError
from fishmocap.io import videocapture as vc
from fishmocap.io.sources import Frame, FrameSource
from fishmocap.io.videocapture import capture_video
from fishmocap.synth.fishvideo import render_fish_frames

W, H = 256, 160


class MemorySource(FrameSource):
    """Frames held in memory (a 'file': sample_frames works)."""

    def __init__(self, images: list[np.ndarray]) -> None:
        self.images = images
        self.path, self.width, self.height = "memory", images[0].shape[1], images[0].shape[0]
        self.fps, self.frame_count, self.is_live = 30.0, len(images), False

    def __iter__(self) -> Iterator[Frame]:
        for i, im in enumerate(self.images):
            yield Frame(i, i / 30.0, im)

    def sample_frames(self, n: int) -> list[np.ndarray]:
        idx = np.linspace(0, len(self.images) - 1, min(n, len(self.images))).round().astype(int)
        return [self.images[i] for i in idx]


@pytest.fixture(scope="module")
def synth() -> tuple[list[np.ndarray], list]:
    data = list(render_fish_frames(width=W, height=H, fps=30, seconds=1.0, seed=5, shadow=False))
    return [d[0] for d in data], [d[1] for d in data]


def test_params_validation_and_record() -> None:
    for bad in (
        dict(scale=0),
        dict(scale=5),
        dict(background="vibee"),
        dict(min_area=2),
        dict(u_num=0),
        dict(select=(1,)),
        dict(start=-1),
        dict(shadow="maybe"),
        dict(background="vibe", background_options={"radius": -1}),
    ):
        with pytest.raises(ValueError):
            CaptureParams(**bad)
    p = CaptureParams(select=(3, 4), scale=0.5)
    d = p.to_dict()
    assert d["select"] == [3.0, 4.0] and d["scale"] == 0.5
    assert set(d) == {f for f in CaptureParams.__dataclass_fields__}


def test_capture_matches_truth(synth: tuple) -> None:
    images, truth = synth
    motion = capture_video(MemorySource(images), CaptureParams(), progress=False)
    assert len(motion.frames) == len(images) and motion.tracked_fraction > 0.9
    bl = float(np.linalg.norm(truth[0].head - truth[0].tail))
    err = [
        np.linalg.norm(f.pose.center - t.center) / bl
        for f, t in zip(motion.frames, truth, strict=True)
        if f.pose is not None
    ]
    assert np.median(err) < 0.05
    assert motion.params["background"] == CaptureParams().background
    assert motion.source.width == W and motion.source.frame_count == len(images)


def test_scale_gives_source_pixels(synth: tuple) -> None:
    images, _ = synth
    full = capture_video(MemorySource(images), CaptureParams(), progress=False)
    half = capture_video(MemorySource(images), CaptureParams(scale=0.5), progress=False)
    assert half.params["processing_size"] == [W // 2, H // 2]
    d = [
        np.linalg.norm(a.pose.center - b.pose.center)
        for a, b in zip(full.frames, half.frames, strict=True)
        if a.pose is not None and b.pose is not None
    ]
    assert len(d) > 10 and np.median(d) < 2.0  # same place, in source pixels


def test_start_skips_frames_and_timings(synth: tuple) -> None:
    images, _ = synth
    seen: list[dict] = []
    motion = capture_video(
        MemorySource(images),
        CaptureParams(start=10),
        progress=False,
        on_frame=lambda fr, res: seen.append(res.timings),
    )
    assert [f.index for f in motion.frames] == list(range(10, len(images)))
    assert set(seen[0]) >= {"background", "filter", "features", "total"}


def test_no_fish_at_all() -> None:
    rng = np.random.default_rng(0)
    empty = [np.clip(150 + rng.normal(0, 3, (H, W, 3)), 0, 255).astype(np.uint8) for _ in range(6)]
    with pytest.raises(NoFishError, match="no fish found in 6 frames"):
        capture_video(MemorySource(empty), CaptureParams(), progress=False)
    with pytest.raises(NoFishError, match="frame 0"):
        capture_video(MemorySource(empty), CaptureParams(select=(10, 10)), progress=False)


def test_feature_failure_is_an_untracked_frame(synth: tuple, monkeypatch: pytest.MonkeyPatch) -> None:
    images, _ = synth
    s = CaptureSession(W, H, CaptureParams(), seed_frames=images[::5])

    def broken(contour: np.ndarray, **kw: object) -> None:
        raise FeatureError("contour: head and tail cannot be told apart")

    monkeypatch.setattr(s, "_extract", broken)
    res = s.process(images[0], 0, 0.0)
    assert res.pose is None and res.contour is not None and "head and tail" in (res.error or "")


def test_unexpected_extractor_exception_never_aborts(synth: tuple, monkeypatch: pytest.MonkeyPatch) -> None:
    images, _ = synth
    s = CaptureSession(W, H, CaptureParams(), seed_frames=images[::5])
    calls = []

    def buggy(contour: np.ndarray, **kw: object) -> None:
        calls.append(1)
        if len(calls) % 2:
            raise IndexError("index 7 is out of bounds")
        raise KeyError("fin")

    monkeypatch.setattr(s, "_extract", buggy)
    res = [s.process(im, i, i / 30) for i, im in enumerate(images[:6])]
    assert all(r.pose is None for r in res) and len(calls) >= 4
    errs = [r.error for r in res if r.error is not None]
    assert len(errs) == len(calls) == s.unexpected_errors
    assert "IndexError" in errs[0] and "out of bounds" in errs[0] and "KeyError" in errs[1]
    monkeypatch.setattr(pl, "extract_pose", buggy)  # the session takes it from there
    with pytest.warns(RuntimeWarning, match="unexpected IndexError|unexpected KeyError"):
        with pytest.raises(NoFishError):  # every frame failed: still no crash mid-way
            capture_video(MemorySource(images[:8]), CaptureParams(), progress=False)


def test_live_session_without_seed() -> None:
    data = list(render_fish_frames(width=W, height=H, fps=30, seconds=2.0, seed=5, shadow=False))
    s = CaptureSession(W, H, CaptureParams())  # no seed frames: live
    res = [s.process(im, i, i / 30) for i, (im, _) in enumerate(data)]
    # After the last running-median re-seed (frame 32) the fish is tracked accurately.
    late = [(r, t) for i, (r, (_, t)) in enumerate(zip(res, data, strict=True)) if i > 34]
    err = [np.linalg.norm(r.pose.center - t.center) for r, t in late if r.pose is not None]
    assert len(err) > 0.7 * len(late)
    assert np.median(err) < 3.0


def test_bad_frame_rejected(synth: tuple) -> None:
    images, _ = synth
    s = CaptureSession(W, H, CaptureParams(), seed_frames=images[:1])
    with pytest.raises(pl.FishmocapError, match="expected 256x160"):
        s.process(np.zeros((10, 10, 3), np.uint8), 0, 0.0)


def test_reader_thread_passes_source_errors_on(synth: tuple) -> None:
    images, _ = synth

    class Broken(MemorySource):
        def __iter__(self) -> Iterator[Frame]:
            yield from list(super().__iter__())[:5]
            raise pl.FishmocapError("video memory: decode error at frame 5")

    with pytest.raises(pl.FishmocapError, match="decode error at frame 5"):
        capture_video(Broken(images), CaptureParams(), progress=False)


@pytest.mark.parametrize("grey", [False, True])
def test_fused_tracked_path_matches_the_reference(grey: bool) -> None:
    # The numba kernels (segment_tracked) against the numpy/OpenCV steps they replace.
    data = [d[0] for d in render_fish_frames(width=W, height=H, fps=30, seconds=1.0, seed=3)]
    if grey:
        data = [np.repeat(im.mean(axis=2, keepdims=True).astype(np.uint8), 3, axis=2) for im in data]
    fused = CaptureSession(W, H, CaptureParams(), seed_frames=data[::3])
    ref = CaptureSession(W, H, CaptureParams(), seed_frames=data[::3])
    ref._tracker.fused = False
    ious = []
    for i, im in enumerate(data):
        a, b = fused.process(im, i, i / 30), ref.process(im, i, i / 30)
        assert a.state == b.state
        if a.fish_mask is not None:
            inter = np.count_nonzero((a.fish_mask > 0) & (b.fish_mask > 0))
            ious.append(inter / max(np.count_nonzero((a.fish_mask > 0) | (b.fish_mask > 0)), 1))
    assert len(ious) > 0.9 * len(data) and min(ious) > 0.99


@pytest.fixture(scope="module")
def fish_file(tmp_path_factory: pytest.TempPathFactory):
    """9 s of synthetic video, a keyframe every second (the generator's GOP = fps), the
    fish in view from frame 0 and swimming away from where it starts (≈ 1.8 BL)."""
    from fishmocap.synth import generate_fish_video

    path = tmp_path_factory.mktemp("keyframes") / "fish.mp4"
    return generate_fish_video(path, width=W, height=H, fps=10, seconds=9.0, seed=5, shadow=False)


def _far_pixels(mask: np.ndarray, center: np.ndarray, radius: float) -> int:
    yy, xx = np.mgrid[: mask.shape[0], : mask.shape[1]]
    return int(np.count_nonzero((mask > 0) & (np.hypot(xx - center[0], yy - center[1]) > radius)))


def test_seeding_from_keyframes_leaves_no_ghost(fish_file, monkeypatch: pytest.MonkeyPatch) -> None:
    from fishmocap.io.sources import VideoFileSource

    calls: list[tuple[bool, int]] = []
    passes: list[int] = []
    sample, iterate = VideoFileSource.sample_frames, VideoFileSource.__iter__

    def spy_sample(self, n, *, exact=True):
        out = sample(self, n, exact=exact)
        calls.append((exact, len(out)))
        return out

    def spy_iter(self):
        passes.append(1)
        return iterate(self)

    monkeypatch.setattr(VideoFileSource, "sample_frames", spy_sample)
    monkeypatch.setattr(VideoFileSource, "__iter__", spy_iter)
    truth, bl = fish_file.truth.frames, fish_file.body_length
    far: list[int] = []

    def on_frame(fr, res) -> None:
        far.append(_far_pixels(res.mask, truth[fr.index].pose.center, bl))

    motion = capture_video(str(fish_file.path), CaptureParams(), progress=False, on_frame=on_frame)
    # Seeded from keyframes alone: one exact=False call, no sequential seeding pass.
    assert len(calls) == 1 and not calls[0][0] and calls[0][1] >= vc.KEYFRAME_SEED_MIN
    assert len(passes) == 1  # the capture's own pass only
    # Tracked from the first frame, accurately, and nothing moving where the fish was.
    assert motion.tracked_fraction == 1.0 and motion.frames[0].pose is not None
    err = [
        np.linalg.norm(f.pose.center - t.pose.center) / bl for f, t in zip(motion.frames, truth, strict=True)
    ]
    assert err[0] < 0.05 and np.median(err) < 0.03
    assert max(far) <= 20

    # The check has teeth: seeded with frame 0 alone, the fish's start leaves a ghost.
    with VideoFileSource(fish_file.path) as src:
        frames = [f.image for f in iterate(src)]
    s = CaptureSession(W, H, CaptureParams(), seed_frames=frames[:1])
    ghost = [
        _far_pixels(s.process(im, i, i / 10).mask, truth[i].pose.center, bl) for i, im in enumerate(frames)
    ]
    assert max(ghost) > 100


def test_short_clip_falls_back_to_the_sequential_pass(fish_file, tmp_path) -> None:
    from fishmocap.io.sources import VideoFileSource
    from fishmocap.synth import generate_fish_video

    short = generate_fish_video(
        tmp_path / "s.mp4", width=W, height=H, fps=10, seconds=3.0, seed=5, shadow=False
    )
    with VideoFileSource(short.path) as src:
        assert len(src.sample_frames(15, exact=False)) == 3  # 3 keyframes < KEYFRAME_SEED_MIN
        seeds = vc._seed_frames(src, 15)
        frames = [f.image for f in src]
    assert len(seeds) == 15
    for img, i in zip(seeds, np.linspace(0, len(frames) - 1, 15).round().astype(int), strict=True):
        np.testing.assert_array_equal(img, frames[i])
    with VideoFileSource(fish_file.path) as src:
        assert len(vc._seed_frames(src, 15)) == len(src.sample_frames(15, exact=False)) >= 8
        assert len(vc._seed_frames(src, 4)) == 4  # seed_count below KEYFRAME_SEED_MIN


@pytest.fixture(scope="module")
def few_keyframes(tmp_path_factory: pytest.TempPathFactory):
    """3 s at 10 fps with a keyframe a second: 3 keyframes, fewer than KEYFRAME_SEED_MIN."""
    from fishmocap.synth import generate_fish_video

    path = tmp_path_factory.mktemp("few-keyframes") / "s.mp4"
    return generate_fish_video(path, width=W, height=H, fps=10, seconds=3.0, seed=5, shadow=False)


@pytest.mark.parametrize("kept", [None, 12])
def test_few_keyframes_are_seeded_without_a_second_pass(few_keyframes, kept, monkeypatch) -> None:
    """Issue 12 (5): a file with few keyframes is decoded once: the frames decoded for the
    seed are kept and processed (the whole file, or its first ``kept`` frames and then the
    rest as decoding goes on), every frame once and in order, seeded as before when it fits."""
    from fishmocap.io.sources import VideoFileSource

    if kept is not None:
        monkeypatch.setattr(vc, "SEED_BUFFER_BYTES", kept * W * H * 3)
    passes: list[int] = []
    iterate = VideoFileSource.__iter__

    def spy_iter(self):
        passes.append(1)
        return iterate(self)

    seen: list[int] = []
    monkeypatch.setattr(VideoFileSource, "__iter__", spy_iter)
    motion = capture_video(str(few_keyframes.path), CaptureParams(), progress=False,
                           on_frame=lambda fr, res: seen.append(fr.index))
    assert len(passes) == 1  # one decoding pass: the seed's frames are the capture's
    assert seen == list(range(30)) and [f.index for f in motion.frames] == seen
    # kept=12: seeded from 1.2 s and 3 keyframes only, so one frame may be lost to a ghost
    assert motion.tracked_fraction >= (1.0 if kept is None else 0.9)
    monkeypatch.setattr(VideoFileSource, "__iter__", iterate)
    if kept is None:  # the same seed as the sequential pass gave: the same capture
        with VideoFileSource(few_keyframes.path) as src:
            seeds = vc._seed_frames(src, 15)
            frames = list(src)
        s = CaptureSession(W, H, CaptureParams(), seed_frames=seeds)
        for f, fr in zip(motion.frames, frames, strict=True):
            np.testing.assert_array_equal(s.process(fr.image, fr.index, fr.time).pose.center,
                                          f.pose.center)


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_capture_video_equals_the_session_frame_by_frame(synth: tuple, scale: float) -> None:
    """capture_video (a reader thread decoding ahead and preparing the grey and colour
    images once the session exists, seeding): the poses and masks are exactly those of
    CaptureSession.process, frame by frame, and on_frame sees every frame once, in order,
    with its own result."""
    images, _ = synth
    src = MemorySource(images)
    seen: list[int] = []
    results = []

    def on_frame(fr, res) -> None:
        seen.append(fr.index)
        results.append(res)

    params = CaptureParams(scale=scale)
    motion = capture_video(src, params, progress=False, on_frame=on_frame)
    s = CaptureSession(W, H, params, seed_frames=src.sample_frames(15))
    ref = [s.process(im, i, i / 30) for i, im in enumerate(images)]
    assert seen == list(range(len(images)))
    assert [f.index for f in motion.frames] == seen
    assert sum(r.pose is not None for r in ref) >= len(images) - 2
    for f, r, got in zip(motion.frames, ref, results, strict=True):
        assert (f.pose is None) == (r.pose is None)
        assert got.state == r.state
        np.testing.assert_array_equal(got.mask, r.mask)
        if r.pose is not None:
            np.testing.assert_array_equal(f.pose.head, r.pose.head)
            np.testing.assert_array_equal(f.pose.m_dir, r.pose.m_dir)
            np.testing.assert_array_equal(f.pose.low_axis, r.pose.low_axis)


def test_reselect_forgets_the_orientation_history_at_its_frame(synth: tuple) -> None:
    """segment() and finish() may be a frame apart: a reselect() between them applies from
    the next segmented frame; the frame segmented before it keeps its history."""
    images, _ = synth
    s = CaptureSession(W, H, CaptureParams(), seed_frames=MemorySource(images).sample_frames(15))
    for i in range(5):
        s.process(images[i], i, i / 30)
    given = []
    extract = s._extract

    def spy(contour, **kw):
        given.append(kw["prev_m_dir"])
        return extract(contour, **kw)

    s._extract = spy
    early = s.segment(images[5], 5)
    s.reselect(None)
    late = s.segment(images[6], 6)
    s.finish(early)
    s.finish(late)
    assert late.epoch == early.epoch + 1
    assert given[0] is not None  # frame 5: still the old fish's history
    assert given[1] is None  # frame 6: the reselected fish starts afresh
