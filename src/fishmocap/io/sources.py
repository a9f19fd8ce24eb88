"""Frame sources: video files, image sequences, live cameras, and a real-time wrapper.

:func:`open_source` picks the source from its argument:

* an ``int`` or an all-digit string that is not an existing path (``0``, ``"1"``) → a
  live camera through ``cv2.VideoCapture`` (:class:`CameraSource`, ``is_live=True``);
* a folder, or a glob pattern (``frames/*.png``), of PNG/JPEG/TIFF images → an image
  sequence in natural order (``img2.png`` before ``img10.png``), all of one size
  (:class:`ImageSequenceSource`);
* any other existing file → a video decoded with PyAV, threaded (:class:`VideoFileSource`).
  PyAV was chosen over ``cv2.VideoCapture`` by measurement (``benchmarks/bench_decode.py``,
  H.264 to RGB on 2 shared cores: a generated 960x544 clip 1308 vs 833 frames/s, the real
  960x540 tracktor clip 469 vs 378; PyAV with one thread is still a little faster).

Every source yields :class:`Frame` records ``(index, time, image)`` with ``image`` an RGB
``uint8`` array ``(height, width, 3)``; ``time`` is seconds from the first frame.

Errors are :class:`~fishmocap.errors.SourceError` with a one-line message. A decode
error in the middle of a file, or a file that ends well before the frame count its
container announces (a truncated download), raises ``SourceError`` naming the frame
from the iterator. A camera that stops delivering frames for ``disconnect_timeout``
seconds ends the iteration by raising ``SourceError`` ("camera 0: disconnected after
frame N ...") and sets ``CameraSource.disconnected = True`` first, so a caller that
catches the error can still tell a disconnect from other failures.
"""

from __future__ import annotations

import collections
import glob
import os
import re
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import av
import cv2
import numpy as np
from PIL import Image

from ..errors import SourceError

__all__ = [
    "Frame",
    "FrameSource",
    "VideoFileSource",
    "ImageSequenceSource",
    "CameraSource",
    "RealtimeSource",
    "open_source",
    "share_cores",
    "IMAGE_EXTENSIONS",
    "DEFAULT_SEQUENCE_FPS",
]

#: File name endings read as images of an image sequence (case-insensitive).
IMAGE_EXTENSIONS: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".tif", ".tiff")
#: Frame rate of an image sequence unless ``fps=`` says otherwise (frames per second).
DEFAULT_SEQUENCE_FPS: float = 30.0
_GLOB_CHARS = re.compile(r"[*?\[]")
# A container whose frame count is an estimate (from its duration) may be off by one.
_TRUNCATION_SLACK = 1


@dataclass(frozen=True, slots=True, eq=False)
class Frame:
    """One frame of a source; unpacks as ``index, time, image = frame``.

    Attributes
    ----------
    index : int
        0-based frame number in the source (a real-time source shows gaps where it dropped).
    time : float
        Seconds since the source's first frame (container timestamps for video files).
    image : (height, width, 3) uint8
        RGB pixels.
    """

    index: int
    time: float
    image: np.ndarray

    def __iter__(self) -> Iterator[Any]:
        return iter((self.index, self.time, self.image))


class FrameSource(ABC):
    """An iterable of :class:`Frame`; a context manager that closes what it opened.

    Attributes
    ----------
    path : str
        The file, folder or pattern, or ``"camera:N"``.
    width, height : int
        Frame size in pixels.
    fps : float
        Frames per second (what the container says for video files).
    frame_count : int or None
        Number of frames when the source knows it, else None.
    is_live : bool
        True for cameras and the real-time wrapper: frames arrive on the wall clock and
        :meth:`sample_frames` returns ``[]``.
    """

    path: str
    width: int
    height: int
    fps: float
    frame_count: int | None
    is_live: bool = False

    @abstractmethod
    def __iter__(self) -> Iterator[Frame]: ...

    def sample_frames(self, n: int, *, exact: bool = True) -> list[np.ndarray]:
        """Up to ``n`` RGB frames spread evenly from the first to the last (``[]`` if live).

        Files seek instead of decoding everything; fewer than ``n`` frames come back when
        the source has fewer. Used e.g. to seed a background model.

        ``exact=False`` lets a video file return, for each of the ``n`` evenly spread
        times, the keyframe at or before it instead (one keyframe decoded per frame
        returned, no decoding from the keyframe up to the exact frame; the same keyframe
        twice is returned once, so fewer than ``n`` frames come back when keyframes are
        scarce). Sources without keyframes (image sequences) ignore it.
        """
        return []

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op for sources holding nothing
        """Release files, decoders and devices (idempotent)."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(path={self.path!r}, size={self.width}x{self.height}, "
            f"fps={self.fps:g}, frame_count={self.frame_count})"
        )


def _one_line(exc: BaseException) -> str:
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return " ".join(str(text).split())


def _even_indices(count: int, n: int) -> list[int]:
    if n <= 0 or count <= 0:
        return []
    if n >= count:
        return list(range(count))
    return sorted({int(round(v)) for v in np.linspace(0, count - 1, n)})


# --------------------------------------------------------------------------- video files


_CV2_ROTATE = {1: cv2.ROTATE_90_COUNTERCLOCKWISE, 2: cv2.ROTATE_180, 3: cv2.ROTATE_90_CLOCKWISE}


def _display_quarter_turns(container: Any, stream: Any) -> int:
    """Counter-clockwise quarter turns (0-3) the video is to be shown with.

    From the display matrix (FFmpeg's ``av_display_rotation_get``: the angle the frame is
    turned counter-clockwise; PyAV's ``VideoFrame.rotation``) of the first frame, or the
    legacy ``rotate`` tag (clockwise degrees) of the stream's metadata.
    """
    tag = (stream.metadata or {}).get("rotate")
    if tag is not None:
        try:
            return int(round(-float(tag) / 90.0)) % 4
        except ValueError:
            pass
    try:
        for frame in container.decode(stream):
            angle = float(getattr(frame, "rotation", 0) or 0)
            return int(round(angle / 90.0)) % 4 if np.isfinite(angle) else 0
    except (av.FFmpegError, ValueError):
        return 0  # the full decode reports the problem
    return 0


class VideoFileSource(FrameSource):
    """A video file (mp4, avi, mov, mkv, ... anything FFmpeg reads) decoded with PyAV.

    Parameters
    ----------
    path : str or PathLike
        An existing video file.
    fps : float, optional
        Override the container's frame rate; times then become ``index / fps``.
        Without it the container's own rate and timestamps are reported as they are
        (``trout.avi`` says 10 fps though shot at 100 fps).
    threads : bool or int
        FFmpeg's decoding threads. True (default): frame and slice threads, as many as
        FFmpeg picks for the machine (fastest when decoding is all that runs). An integer
        n: at most n threads (1, or False: decode in the iterating thread only, which is
        best when other work keeps the remaining cores busy, as in
        :func:`~fishmocap.io.videocapture.capture_video`). The attribute ``threads`` may
        be changed; it applies from the next iteration or sample on.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        fps: float | None = None,
        threads: bool | int = True,
    ) -> None:
        self.path = str(path)
        if not isinstance(threads, bool) and not (isinstance(threads, int) and threads >= 1):
            raise SourceError(
                f"video {self.path}: threads must be True, False or an integer >= 1, got {threads!r}"
            )
        self.threads = threads
        self._open: set[Any] = set()
        if not Path(self.path).is_file():
            raise SourceError(f"video {self.path}: no such file")
        try:
            container = av.open(self.path)
        except (av.FFmpegError, OSError, UnicodeDecodeError) as exc:
            raise SourceError(
                f"video {self.path}: not a video or unreadable ({_one_line(exc)})"
            ) from None
        try:
            if not container.streams.video:
                raise SourceError(f"video {self.path}: the file has no video stream")
            s = container.streams.video[0]
            self.width = int(s.codec_context.width)
            self.height = int(s.codec_context.height)
            if self.width <= 0 or self.height <= 0:
                raise SourceError(
                    f"video {self.path}: frame size unknown ({self.width}x{self.height})"
                )
            #: Quarter turns counter-clockwise that display the frames upright (the
            #: container's display matrix, e.g. a phone held upright); frames and sizes
            #: are reported as displayed, so coordinates are the ones the user sees.
            self.rotation = _display_quarter_turns(container, s)
            if self.rotation % 2:
                self.width, self.height = self.height, self.width
            rate = s.average_rate or s.guessed_rate or s.base_rate
            self._stream_fps = float(rate) if rate else DEFAULT_SEQUENCE_FPS
            self._time_base = float(s.time_base) if s.time_base else None
            self._start_pts = int(s.start_time) if s.start_time is not None else 0
            self.frame_count = int(s.frames) if s.frames else None
            if self.frame_count is not None:
                self._expected: int | None = self.frame_count
            elif container.duration:  # microseconds; an estimate only
                self._expected = int(round(container.duration / 1e6 * self._stream_fps))
            else:
                self._expected = None
        finally:
            container.close()
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise SourceError(
                f"video {self.path}: fps override must be a positive number, got {fps!r}"
            )
        self._fps_override = float(fps) if fps is not None else None
        self.fps = self._fps_override or self._stream_fps

    def _orient(self, image: np.ndarray) -> np.ndarray:
        """A decoded frame turned as the display matrix says (:attr:`rotation`)."""
        if not self.rotation:
            return image
        return cv2.rotate(image, _CV2_ROTATE[self.rotation])

    def _container(self) -> Any:
        try:
            c = av.open(self.path)
        except (av.FFmpegError, OSError) as exc:
            raise SourceError(f"video {self.path}: cannot be reopened ({_one_line(exc)})") from None
        stream = c.streams.video[0]
        stream.thread_type = "AUTO"  # frame threads, or slice threads where frames have slices
        if self.threads is not True:  # False or n: n threads at most (1: the caller's only)
            stream.codec_context.thread_count = max(1, int(self.threads))
        self._open.add(c)
        return c

    def _release(self, c: Any) -> None:
        self._open.discard(c)
        c.close()

    def _time(self, frame: Any, index: int) -> float:
        if self._fps_override is not None or frame.pts is None or self._time_base is None:
            return index / self.fps
        return (int(frame.pts) - self._start_pts) * self._time_base

    def __iter__(self) -> Iterator[Frame]:
        c = self._container()
        stream = c.streams.video[0]
        index = 0
        try:
            try:
                for packet in c.demux(stream):
                    for frame in packet.decode():
                        image = self._orient(frame.to_ndarray(format="rgb24"))
                        yield Frame(index, self._time(frame, index), image)
                        index += 1
            except av.FFmpegError as exc:
                raise SourceError(
                    f"video {self.path}: decode error at frame {index} ({_one_line(exc)}); "
                    "the file is truncated or corrupt"
                ) from None
            if self._expected is not None and index < self._expected - _TRUNCATION_SLACK:
                raise SourceError(
                    f"video {self.path}: stream ends at frame {index} but the container "
                    f"announces {self._expected} frames; the file is truncated or corrupt"
                )
        finally:
            self._release(c)

    def sample_frames(self, n: int, *, exact: bool = True) -> list[np.ndarray]:
        count = self._expected
        if count is None:  # no count, no duration: decode everything once
            frames = [f.image for f in self]
            return [frames[i] for i in _even_indices(len(frames), n)]
        targets = _even_indices(count, n)
        if not targets:
            return []
        if not exact:
            return self._keyframes(targets)
        out: list[np.ndarray] = []
        c = self._container()
        try:
            stream = c.streams.video[0]
            tb = self._time_base or (1.0 / self._stream_fps)
            half = 0.5 / self._stream_fps / tb
            for idx in targets:
                target = self._start_pts + idx / self._stream_fps / tb
                try:
                    c.seek(int(round(target)), stream=stream, backward=True, any_frame=False)
                    for frame in c.decode(stream):
                        if frame.pts is None or frame.pts >= target - half:
                            out.append(self._orient(frame.to_ndarray(format="rgb24")))
                            break
                except av.FFmpegError as exc:
                    raise SourceError(
                        f"video {self.path}: decode error near frame {idx} ({_one_line(exc)}); "
                        "the file is truncated or corrupt"
                    ) from None
        finally:
            self._release(c)
        return out

    def _keyframes(self, targets: list[int]) -> list[np.ndarray]:
        """The keyframe at or before each target frame, each keyframe once, in order.

        A backward seek lands on the keyframe at or before the target; its packet is kept
        (the same keyframe again is recognised from its timestamp). Then only those packets
        are decoded, one after the other, and the decoder drained once: each is an intra
        frame, decodable alone, so a sample costs one intra decode rather than decoding the
        group of pictures up to the target (and no decoder flush between samples).
        """
        packets: list[tuple[int, Any]] = []  # (target frame, its keyframe's packet)
        seen: set[int] = set()
        c = self._container()
        where = targets[0]  # the frame named by a decode error
        try:
            stream = c.streams.video[0]
            tb = self._time_base or (1.0 / self._stream_fps)
            half = 0.5 / self._stream_fps / tb
            try:
                for where in targets:
                    target = self._start_pts + where / self._stream_fps / tb
                    c.seek(int(round(target)), stream=stream, backward=True, any_frame=False)
                    packet = next((p for p in c.demux(stream) if p.is_keyframe), None)
                    if packet is None:
                        continue
                    key = packet.pts if packet.pts is not None else packet.dts
                    if key is None:
                        key = packet.pos
                    if key in seen or (packet.pts is not None and packet.pts > target + half):
                        continue  # the same keyframe again, or none at or before the target
                    seen.add(key)
                    packets.append((where, packet))
                codec = stream.codec_context
                decoded: list[Any] = []
                for where, packet in packets:  # noqa: B007 - ``where`` names a decode error
                    decoded.extend(codec.decode(packet))
                decoded.extend(codec.decode(None))  # drain (reordering, frame threads)
            except av.FFmpegError as exc:
                raise SourceError(
                    f"video {self.path}: decode error near frame {where} ({_one_line(exc)}); "
                    "the file is truncated or corrupt"
                ) from None
            wanted = {p.pts for _, p in packets}
            return [
                self._orient(f.to_ndarray(format="rgb24"))
                for f in decoded
                if f.pts is None or f.pts in wanted
            ]
        finally:
            self._release(c)

    def close(self) -> None:
        for c in list(self._open):
            self._release(c)


# ------------------------------------------------------------------------ image sequences


def _natural_key(path: str) -> list[Any]:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path)]


def _to_rgb(img: np.ndarray) -> np.ndarray:
    """cv2.imread(..., IMREAD_UNCHANGED) output → RGB uint8."""
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    if img.shape[2] == 1:
        return cv2.cvtColor(img[:, :, 0], cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


class ImageSequenceSource(FrameSource):
    """A folder, or a glob pattern, of PNG/JPEG/TIFF images played in natural order.

    Parameters
    ----------
    spec : str or PathLike
        A folder (every image file directly inside it) or a glob pattern.
    fps : float, optional
        Frames per second; default :data:`DEFAULT_SEQUENCE_FPS` (30).

    Raises
    ------
    SourceError
        No images match, or the images differ in size (checked from the headers at
        opening, so a long run never fails half-way on that).
    """

    def __init__(self, spec: str | os.PathLike[str], *, fps: float | None = None) -> None:
        self.path = str(spec)
        if Path(self.path).is_dir():
            names = [str(p) for p in Path(self.path).iterdir() if p.is_file()]
            where = f"folder {self.path}"
        elif Path(self.path).is_file():
            names, where = [self.path], f"file {self.path}"
        else:
            names = [p for p in glob.glob(self.path) if os.path.isfile(p)]
            where = f"pattern {self.path}"
        files = sorted((p for p in names if p.lower().endswith(IMAGE_EXTENSIONS)), key=_natural_key)
        if not files:
            kinds = "/".join(e[1:] for e in IMAGE_EXTENSIONS)
            raise SourceError(f"image sequence {where}: no {kinds} images found")
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise SourceError(f"image sequence {where}: fps must be a positive number, got {fps!r}")
        self.files: list[str] = files
        self.fps = float(fps) if fps is not None else DEFAULT_SEQUENCE_FPS
        self.frame_count = len(files)
        size0: tuple[int, int] | None = None
        for f in files:
            try:
                with Image.open(f) as im:
                    size = (int(im.width), int(im.height))
            except (OSError, SyntaxError, ValueError) as exc:
                raise SourceError(
                    f"image sequence {where}: {f} is not a readable image ({_one_line(exc)})"
                ) from None
            if size0 is None:
                size0 = size
            elif size != size0:
                raise SourceError(
                    f"image sequence {where}: {os.path.basename(f)} is {size[0]}x{size[1]}, "
                    f"expected {size0[0]}x{size0[1]} like {os.path.basename(files[0])}"
                )
        assert size0 is not None  # files is non-empty
        self.width, self.height = size0

    def _read(self, index: int) -> np.ndarray:
        f = self.files[index]
        img = cv2.imread(f, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise SourceError(f"image sequence {self.path}: frame {index} ({f}) cannot be decoded")
        rgb = _to_rgb(img)
        if rgb.shape[:2] != (self.height, self.width):
            raise SourceError(
                f"image sequence {self.path}: frame {index} ({f}) decodes to "
                f"{rgb.shape[1]}x{rgb.shape[0]}, expected {self.width}x{self.height}"
            )
        return rgb

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self.files)):
            yield Frame(i, i / self.fps, self._read(i))

    def sample_frames(self, n: int, *, exact: bool = True) -> list[np.ndarray]:
        return [self._read(i) for i in _even_indices(len(self.files), n)]


# --------------------------------------------------------------------------------- cameras


class CameraSource(FrameSource):
    """A live camera read with ``cv2.VideoCapture`` (``is_live=True``).

    Parameters
    ----------
    device : int
        The OpenCV device index.
    fps : float, optional
        Report this rate instead of what the driver says (drivers often say 0).
    disconnect_timeout : float
        Seconds without a frame after which the camera counts as disconnected.
    capture_factory : callable
        Builds the capture object from ``device`` (``cv2.VideoCapture``; tests and custom
        backends pass their own object with ``isOpened/read/get/release``).

    Notes
    -----
    ``time`` is wall-clock seconds since the first frame. When the camera stops
    delivering frames the iterator sets :attr:`disconnected` and raises
    :class:`SourceError`; frames already handed out stay valid.
    """

    is_live = True

    def __init__(
        self,
        device: int,
        *,
        fps: float | None = None,
        disconnect_timeout: float = 2.0,
        capture_factory: Callable[[int], Any] = cv2.VideoCapture,
    ) -> None:
        self.device = int(device)
        self.path = f"camera:{self.device}"
        self.frame_count = None
        self.disconnected = False
        self.disconnect_timeout = float(disconnect_timeout)
        self._cap = capture_factory(self.device)
        if self._cap is None or not self._cap.isOpened():
            self._cap = None
            raise SourceError(
                f"camera {self.device}: cannot be opened (no such device, or it is in use)"
            )
        ok, bgr = self._cap.read()
        if not ok or bgr is None:
            self.close()
            raise SourceError(f"camera {self.device}: opened but delivers no frames")
        self._first: np.ndarray | None = _to_rgb(bgr)
        self.height, self.width = self._first.shape[:2]
        driver_fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = float(fps) if fps else (driver_fps if driver_fps > 0 else DEFAULT_SEQUENCE_FPS)
        self._index = 0
        self._t0: float | None = None

    def _grab(self) -> np.ndarray:
        deadline = time.monotonic() + self.disconnect_timeout
        while self._cap is not None:
            ok, bgr = self._cap.read()
            if ok and bgr is not None:
                return _to_rgb(bgr)
            if time.monotonic() >= deadline:
                break
            time.sleep(0.005)
        self.disconnected = True
        raise SourceError(
            f"camera {self.device}: disconnected after frame {self._index - 1} "
            f"(no frame for {self.disconnect_timeout:g} s)"
        )

    def __iter__(self) -> Iterator[Frame]:
        while self._cap is not None:
            if self._first is not None:
                img, self._first = self._first, None
            else:
                img = self._grab()
            now = time.monotonic()
            if self._t0 is None:
                self._t0 = now
            yield Frame(self._index, now - self._t0, img)
            self._index += 1

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


# ------------------------------------------------------------------------- real-time mode


class RealtimeSource(FrameSource):
    """A file or folder played like a camera: frames arrive at the file's own pace.

    A background thread decodes ``inner`` and publishes each frame at its own time on the
    wall clock (``first iteration + frame.time``), like a camera driver's buffer: at most
    ``capacity`` published frames wait for the consumer; when one more is due, the
    *oldest* waiting frame is dropped and counted in :attr:`dropped`. So a consumer that
    is briefly late (a thread scheduled a few milliseconds late) loses nothing, and one
    that cannot keep up sees frames at most ``capacity`` periods old. Frames keep the
    file's ``index`` and ``time``, so gaps in ``index`` show the drops. The clock starts
    at the first ``iter()``; iterating again continues the same stream. ``is_live`` is
    True and :meth:`sample_frames` returns ``[]``.

    Parameters
    ----------
    inner : FrameSource
        The file or folder to play.
    capacity : int
        Published frames kept for the consumer at most (2).

    Attributes
    ----------
    dropped : int
        Frames published but overwritten before the consumer took them.
    delivered : int
        Frames handed to the consumer.
    """

    is_live = True

    def __init__(self, inner: FrameSource, *, capacity: int = 2) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise SourceError(f"realtime source: capacity: expected an integer >= 1, got {capacity!r}")
        self.inner = inner
        self.path, self.width, self.height = inner.path, inner.width, inner.height
        self.fps, self.frame_count = inner.fps, inner.frame_count
        self.capacity = capacity
        self.dropped = 0
        self.delivered = 0
        self._cond = threading.Condition()
        self._waiting: collections.deque[Frame] = collections.deque()
        self._done = False
        self._error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _produce(self, t0: float) -> None:
        it = iter(self.inner)
        try:
            first_time: float | None = None
            for frame in it:
                if first_time is None:
                    first_time = frame.time
                delay = t0 + (frame.time - first_time) - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    break
                if self._stop.is_set():
                    break
                with self._cond:
                    if len(self._waiting) >= self.capacity:
                        self._waiting.popleft()  # the oldest: the consumer sees fresh frames
                        self.dropped += 1
                    self._waiting.append(frame)
                    self._cond.notify_all()
        except BaseException as exc:  # handed to the consumer's thread
            self._error = exc
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()
            with self._cond:
                self._done = True
                self._cond.notify_all()

    def __iter__(self) -> Iterator[Frame]:
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._produce,
                args=(time.monotonic(),),
                name="fishmocap-realtime",
                daemon=True,
            )
            self._thread.start()
        while True:
            with self._cond:
                while not self._waiting and not self._done:
                    self._cond.wait(0.1)
                if self._waiting:
                    frame = self._waiting.popleft()
                    self.delivered += 1
                elif self._error is not None:
                    err, self._error = self._error, None
                    raise err
                else:
                    return
            yield frame

    @property
    def waiting(self) -> int:
        """Published frames not yet taken by the consumer (0 to ``capacity``)."""
        return len(self._waiting)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.inner.close()


def share_cores(src: FrameSource, busy: int) -> None:
    """Let a video file decode beside ``busy`` threads of the caller's own work.

    A :class:`VideoFileSource` (or the file behind a :class:`RealtimeSource`) still on its
    default ``threads=True`` gets ``os.cpu_count() - busy`` decoding threads, at least one
    (:func:`~fishmocap.io.videocapture.capture_video` keeps one core busy, the live loop
    two). On two cores a file then decodes in the reader thread alone, which measured
    faster than FFmpeg's own threads competing with the capture (docs/performance.md).
    Sources given other ``threads`` by their caller are left as they are.
    """
    inner = getattr(src, "inner", src)
    if isinstance(inner, VideoFileSource) and inner.threads is True:
        inner.threads = max(1, (os.cpu_count() or 2) - int(busy))


# ---------------------------------------------------------------------------- entry point


def open_source(
    spec: str | os.PathLike[str] | int,
    *,
    realtime: bool = False,
    fps: float | None = None,
) -> FrameSource:
    """Open a video file, an image sequence or a camera (see the module doc).

    Parameters
    ----------
    spec : str, PathLike or int
        Video file, image folder, glob pattern, or camera index (``0`` or ``"0"``).
    realtime : bool
        Play a file or folder at its own frame rate on the wall clock, dropping frames
        the consumer does not take in time (:class:`RealtimeSource`). Cameras are live
        already.
    fps : float, optional
        Frame rate of an image sequence (default 30); for a video file it overrides the
        container's rate; for a camera it overrides what the driver reports.

    Raises
    ------
    SourceError
        Missing path, not a video, no images, camera cannot be opened.
    """
    if isinstance(spec, bool):
        raise SourceError(f"source: expected a path or a camera index, got {spec!r}")
    if isinstance(spec, (int, np.integer)):
        return CameraSource(int(spec), fps=fps)
    if not isinstance(spec, (str, os.PathLike)):
        raise SourceError(f"source: expected a path or a camera index, got {type(spec).__name__}")
    text = os.fspath(spec)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if text.strip().isdigit() and not os.path.exists(text):
        return CameraSource(int(text), fps=fps)
    p = Path(text)
    src: FrameSource
    if p.is_dir():
        src = ImageSequenceSource(p, fps=fps)
    elif p.is_file():
        if p.suffix.lower() in IMAGE_EXTENSIONS:
            src = ImageSequenceSource(text, fps=fps)  # a single picture: a 1-frame sequence
        else:
            src = VideoFileSource(p, fps=fps)
    elif _GLOB_CHARS.search(text):
        src = ImageSequenceSource(text, fps=fps)
    else:
        raise SourceError(f"source {text}: no such file, folder or camera")
    return RealtimeSource(src) if realtime else src
