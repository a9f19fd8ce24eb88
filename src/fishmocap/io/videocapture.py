"""A whole video, image sequence or camera captured: :func:`capture_video` (source → Motion).

It drives the capture stage's :class:`~fishmocap.capture.pipeline.CaptureSession` (frame →
pose, paper §III–IV) over a frame source of :mod:`fishmocap.io.sources`: the background's
seed (a file's keyframes, or its first frames kept and then processed, so every frame is
decoded once), a reader thread decoding ahead, and feature extraction one frame behind
segmentation in a worker thread. It lives in ``io`` because it opens and reads sources:
the stage itself (capture/) knows frames, not files.
"""

from __future__ import annotations

import collections
import queue
import threading
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np
from tqdm import tqdm

from .._jit import warm_up
from ..capture.backfill import Backfill
from ..capture.pipeline import CaptureParams, CaptureResult, CaptureSession
from ..errors import NoFishError
from ..motion import Motion, MotionFrame, SourceInfo
from .sources import FrameSource, ImageSequenceSource, VideoFileSource, open_source, share_cores

__all__ = ["FEATURES_THREAD", "KEYFRAME_SEED_MIN", "SEED_BUFFER_BYTES", "capture_video"]


#: Video files are seeded from keyframes (``sample_frames(n, exact=False)``: one intra
#: frame decoded per seed frame) when at least this many distinct keyframes come back
#: (or ``seed_count``, if smaller); else from the frames at the file's start (below).
KEYFRAME_SEED_MIN = 8

#: Files with fewer keyframes (x264's default puts one every 250 frames, what ffmpeg
#: writes unless told otherwise) are seeded from the frames decoded at their start, kept
#: in memory (at most this many bytes) and then processed: the capture's own decoding
#: pass, not a second one. A whole file that fits is seeded exactly as ``seed_count``
#: frames spread through it; a longer one from its keyframes (spread through it) and
#: frames spread through the part kept (about 5 s at 960x544).
SEED_BUFFER_BYTES = 256 << 20

#: Frames decoded ahead of the capture by the reader thread, at least ...
READ_AHEAD = 8
#: ... and up to this many bytes of frames (at most :data:`READ_AHEAD_MAX` frames): the
#: reader starts after the seeding and fills its queue while the session is set up.
READ_AHEAD_BYTES = 64 << 20
READ_AHEAD_MAX = 32

#: Feature extraction (:meth:`CaptureSession.finish`) runs in a worker thread, one frame
#: behind the segmentation of the next (numba kernels and OpenCV release the GIL): on two
#: cores it uses the core that decoding leaves idle, which a file with few keyframes
#: leaves idle for its whole buffered start (bench_capture.py, docs/performance.md).
FEATURES_THREAD = True


def _seed_frames(src: Any, n: int) -> list[np.ndarray]:
    """``n`` frames spread through a file to seed the background (see
    :func:`_seed_and_stream`; the frames decoded for it are not kept)."""
    seed, stream = _seed_and_stream(src, n)
    close = getattr(stream, "close", None)
    if close is not None:
        close()
    return seed


def _seed_and_stream(src: Any, n: int) -> tuple[list[np.ndarray], Iterator[Any] | None]:
    """Frames to seed the background, and the file's frames to process after it.

    Video files: the keyframes at or before ``n`` evenly spread times when there are
    enough distinct ones (:data:`KEYFRAME_SEED_MIN`; real footage has one every 1-2 s, so
    any clip of ten seconds or more), which costs a handful of intra-frame decodes; the
    stream is then None (iterate ``src`` from the start). Otherwise the file is decoded
    from its start, keeping up to :data:`SEED_BUFFER_BYTES` of frames: the seed comes
    from those (and the keyframes), and the stream yields the kept frames, then decodes
    on where it stopped, so every frame is decoded once. Other sources: their
    ``sample_frames`` and None.
    """
    if not isinstance(src, VideoFileSource):
        return src.sample_frames(n), None
    keyframes = src.sample_frames(n, exact=False)
    if keyframes and len(keyframes) >= min(n, KEYFRAME_SEED_MIN):
        return keyframes, None
    if src._expected is None:  # no frame count at all: that was an exact full decode
        return keyframes, None
    if src.frame_count is not None and src.frame_count <= 0:
        return [], None
    cap = max(n, SEED_BUFFER_BYTES // max(1, int(src.width) * int(src.height) * 3))
    # The capture waits for these frames: their decoder gets every core (the source's own
    # setting; the frames after them are decoded by this same decoder, beside the capture).
    it = iter(src)
    head: collections.deque[Any] = collections.deque()
    ended = True
    for fr in it:
        head.append(fr)
        if len(head) >= cap:
            ended = False
            break
    if ended:  # the whole file: seed_count frames spread through it, as exact as seeks
        seed = [head[i].image for i in _spread(len(head), n)]
    else:  # its keyframes (through the whole file) and frames through the part kept
        seed = list(keyframes) + [head[i].image for i in _spread(len(head), n - len(keyframes))]
    del keyframes

    def stream() -> Iterator[Any]:
        try:
            while head:
                yield head.popleft()  # each kept frame released once it is handed on
            if not ended:
                yield from it
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    return seed, stream()


def _spread(count: int, n: int) -> list[int]:
    """``min(n, count)`` indices spread evenly from 0 to ``count - 1``."""
    if count <= 0 or n <= 0:
        return []
    return sorted(set(np.linspace(0, count - 1, min(n, count)).round().astype(int).tolist()))


class _ReadAhead:
    """Iterate ``src`` in a thread, up to ``ahead`` frames ahead of the consumer: decoding
    (PyAV and OpenCV release the GIL) overlaps the capture, so the wall time approaches
    max(decode, capture) rather than their sum. The thread starts at construction, so it
    also decodes while the caller sets up the session. Once ``prepare`` is set (a
    callable of the image), the thread also applies it to each frame it reads next.
    Iteration yields (frame, prepare's result or None). Errors are re-raised in the
    consumer; :meth:`close` stops and joins."""

    _DONE = object()

    def __init__(self, src: Any, ahead: int = READ_AHEAD) -> None:
        self._src = src
        self.prepare: Callable[[np.ndarray], Any] | None = None
        self._q: queue.Queue[Any] = queue.Queue(maxsize=max(1, int(ahead)))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._reader, name="capture-reader", daemon=True)
        self._thread.start()

    def _put(self, item: Any) -> bool:
        while not self._stop.is_set():
            try:
                self._q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _reader(self) -> None:
        try:
            for fr in self._src:
                prep = self.prepare
                if not self._put((fr, None if prep is None else prep(fr.image))):
                    return
            self._put(self._DONE)
        except BaseException as exc:  # handed to the consumer
            self._put(exc)

    def __iter__(self) -> Iterator[tuple[Any, Any]]:
        while True:
            item = self._q.get()
            if item is self._DONE:
                return
            if isinstance(item, BaseException):
                raise item
            yield item

    def close(self) -> None:
        self._stop.set()
        self._thread.join()


def _read_ahead_frames(src: Any) -> int:
    frame_bytes = max(1, int(src.width) * int(src.height) * 3)
    return max(READ_AHEAD, min(READ_AHEAD_MAX, READ_AHEAD_BYTES // frame_bytes))


def capture_video(
    source: Any,
    params: CaptureParams,
    *,
    progress: bool = True,
    on_frame: Callable[[Any, CaptureResult], None] | None = None,
    sink: Callable[[MotionFrame], None] | None = None,
) -> Motion:
    """Capture the fish's motion from a video, image sequence or camera.

    Parameters
    ----------
    source : str, PathLike or FrameSource
        Anything :func:`fishmocap.io.sources.open_source` opens, or an open source (left open).
    params : CaptureParams
    progress : bool
        Show a tqdm progress bar.
    on_frame : callable(frame, result), optional
        Called for every processed frame (e.g. to draw the overlay).
    sink : callable(MotionFrame), optional
        Given, every frame goes to it (e.g. :class:`fishmocap.io.motionfile.MotionWriter`)
        and none is kept: memory stays flat however long the video, and the returned
        Motion has no frames.

    Returns
    -------
    Motion
        One MotionFrame per processed frame (from ``params.start``), ``pose=None`` where
        untracked; ``params`` records every parameter.

    Raises
    ------
    NoFishError
        No fish in any frame, or ``select`` on empty background.
    """
    if not isinstance(params, CaptureParams):
        raise TypeError(f"params: expected CaptureParams, got {type(params).__name__}")
    if progress:  # before the bar: a first run says it compiles, instead of sitting on frame 1
        warm_up(params)
    own = not isinstance(source, FrameSource)
    src: FrameSource = open_source(source) if own else source
    reader: _ReadAhead | None = None
    try:
        # The seed first, with the decoder's own threads on every core (its keyframes are
        # independent): the capture waits for it, and a reader decoding beside it only
        # slowed it down. Then the reader (our file sources may be read by two threads
        # at once: each iteration opens its own decoder) starts while the session is set
        # up, decoding alone beside the capture (which keeps one core busy).
        seed, stream = ([], None) if src.is_live else _seed_and_stream(src, params.seed_count)
        share_cores(src, 1)
        if stream is not None:  # the frames decoded for the seed, then the rest of the file
            reader = _ReadAhead(stream, _read_ahead_frames(src))
        elif isinstance(src, VideoFileSource | ImageSequenceSource):
            reader = _ReadAhead(src, _read_ahead_frames(src))
        session = CaptureSession(src.width, src.height, params, seed_frames=seed or None)
        del seed
        if reader is None and not src.is_live:
            reader = _ReadAhead(src)
        if reader is not None:
            reader.prepare = session.prepare  # grey conversion in the reader thread
        total = None if src.frame_count is None else max(src.frame_count - params.start, 0)
        frames: list[MotionFrame] = []
        n_frames = n_tracked = 0
        recent: collections.deque[bool] = collections.deque(maxlen=50)  # tracked, for the bar
        seen = 0
        bar = tqdm(total=total, disable=not progress, unit="frame", desc="capture")
        frames_in: Any = ((fr, None) for fr in src) if reader is None else reader

        def record(fr: Any, res: CaptureResult) -> None:
            nonlocal n_frames, n_tracked
            pose, conf = res.pose, res.confidence
            frames.append(MotionFrame(index=int(fr.index), time=float(fr.time), pose=pose, confidence=conf))
            n_frames += 1
            n_tracked += res.pose is not None
            recent.append(res.pose is not None)
            if sink is not None:  # streamed, not kept
                sink(frames.pop())
            if on_frame is not None:
                on_frame(fr, res)
            bar.update(1)
            if n_frames % 10 == 0 or res.pose is None:  # share of the last 50 frames
                bar.set_postfix(tracked=f"{100 * sum(recent) / len(recent):.0f}%", refresh=False)

        # Features (finish) of a frame in a second thread while the next is segmented:
        # finish depends on segment's result and its own previous frame only, and one
        # worker runs them in frame order.
        pool = ThreadPoolExecutor(1, thread_name_prefix="capture-features") if FEATURES_THREAD else None
        pending: collections.deque[tuple[Any, Future[CaptureResult]]] = collections.deque()
        # A fish still from the start is found when it moves: the frames before, captured
        # backwards from there (capture/backfill.py; files only, nothing decoded twice).
        fill = None if src.is_live else Backfill()

        def deliver(fr: Any, res: CaptureResult) -> None:
            for f, r in [(fr, res)] if fill is None else fill.deliver(fr, res):
                record(f, r)

        try:
            for fr, prepared in frames_in:
                seen = max(seen, fr.index + 1)
                if fr.index < params.start:
                    continue
                seg = session.segment(fr.image, fr.index, prepared)
                if fill is not None and fill.active:
                    fill.segmented(session, seg)
                if pool is None:
                    deliver(fr, session.finish(seg))
                    continue
                pending.append((fr, pool.submit(session.finish, seg)))
                while len(pending) > 1:
                    f, fut = pending.popleft()
                    deliver(f, fut.result())
            while pending:
                f, fut = pending.popleft()
                deliver(f, fut.result())
            for f, r in [] if fill is None else fill.flush():
                record(f, r)
        finally:
            if pool is not None:
                pool.shutdown(cancel_futures=True)
            bar.close()
    finally:
        if reader is not None:
            reader.close()  # stops and joins the reader thread
        if own:
            src.close()
    if session.unexpected_errors:
        warnings.warn(
            f"capture {src.path}: {session.unexpected_errors} frame(s) untracked by an unexpected "
            f"feature-extraction error (first: {session.first_unexpected})",
            RuntimeWarning,
            stacklevel=2,
        )
    if not n_frames:
        raise NoFishError(f"video {src.path}: no frames at or after start frame {params.start}")
    if not n_tracked:
        raise NoFishError(
            f"video {src.path}: no fish found in {n_frames} frames from frame {params.start}"
        )
    info = SourceInfo(
        path=str(src.path),
        width=int(src.width),
        height=int(src.height),
        fps=float(src.fps),
        frame_count=int(src.frame_count if src.frame_count is not None else seen),
    )
    p = params.to_dict()
    p["processing_size"] = list(session.proc_size)
    return Motion(source=info, params=p, frames=frames)
