"""Frame writers: MP4 (H.264), GIF, WebP and PNG sequences, all atomic.

:func:`open_writer` picks the writer from the path through a small registry (one class per
format). Every writer takes RGB or RGBA ``uint8`` frames ``(H, W, 3|4)`` of the size it was
opened with (grey ``(H, W)`` frames are accepted too) and writes into a temporary file (or
folder) beside the target: the output appears only when :meth:`FrameWriter.close`
succeeds. Used as a context manager, an exception inside the ``with`` block aborts the
writer, so nothing is left behind and a file already at the path is untouched::

    with open_writer("out.mp4", fps=30, size=(960, 544)) as w:
        for frame in frames:
            w.write(frame)

GIF and animated WebP are assembled by Pillow at close, so their frames are held in memory
until then (GIF frames as 1-byte palette images); prefer MP4 or PNGs for long clips.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
from abc import ABC, abstractmethod
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from types import TracebackType
from typing import Any, ClassVar

import cv2
import numpy as np

from .._atomic import atomic_path
from ..errors import FishmocapError
from .compose import over_background

__all__ = [
    "FrameWriter",
    "GifWriter",
    "Mp4Writer",
    "PngSequenceWriter",
    "WebpWriter",
    "WriterError",
    "known_formats",
    "open_writer",
    "playable_fps",
    "register_writer",
]

PathLike = str | os.PathLike[str]


class WriterError(FishmocapError):
    """An output cannot be opened or a frame cannot be written."""


class _Abort(Exception):
    """Thrown into the atomic-path context to discard the temporary output."""


_WRITERS: dict[str, type[FrameWriter]] = {}


def register_writer(*extensions: str) -> Callable[[type[FrameWriter]], type[FrameWriter]]:
    """Class decorator: make ``open_writer`` use this class for the given extensions."""

    def deco(cls: type[FrameWriter]) -> type[FrameWriter]:
        for ext in extensions:
            _WRITERS[ext.lower()] = cls
        cls.extensions = tuple(e.lower() for e in extensions)
        return cls

    return deco


def known_formats() -> list[str]:
    """The extensions ``open_writer`` knows, plus the PNG-sequence forms."""
    return sorted(_WRITERS) + ["<folder>/", "name_%05d.png"]


def _frame_durations_ms(n: int, fps: float, quantum: int = 1) -> list[int]:
    """Per-frame durations (multiples of ``quantum`` ms) whose running sum tracks k / fps."""
    ends = [int(round((k + 1) * 1000.0 / fps / quantum)) * quantum for k in range(n)]
    starts = [0] + ends[:-1]
    return [max(e - s, quantum) for s, e in zip(starts, ends, strict=True)]


class FrameWriter(ABC):
    """Base class of the writers: validation, frame counting, atomic commit / abort.

    Parameters
    ----------
    path : str or PathLike
        The final output path.
    fps : float
        Frames per second (> 0).
    size : (W, H) int
        Frame size in pixels; every frame must have it.

    Attributes
    ----------
    frame_count : int
        Frames written so far.
    """

    extensions: ClassVar[tuple[str, ...]] = ()
    #: the highest rate players show as written (GIF: browsers slow frames under 20 ms down)
    max_playable_fps: ClassVar[float] = 60.0
    #: whether the format needs even width and height (frames are padded by one pixel)
    even_size: ClassVar[bool] = False

    def __init__(self, path: PathLike, *, fps: float, size: tuple[int, int]) -> None:
        self.path = Path(path)
        self.fps = float(fps)
        self.size = (int(size[0]), int(size[1]))
        self.frame_count = 0
        self._closed = False
        self._stack = contextlib.ExitStack()
        try:
            self._open()
        except BaseException:
            self._closed = True
            self._stack.__exit__(_Abort, _Abort(), None)
            raise

    # -- the per-format part ---------------------------------------------------------

    @abstractmethod
    def _open(self) -> None:
        """Create the temporary output (use :meth:`_temp_file` for a single file)."""

    @abstractmethod
    def _write(self, frame: np.ndarray) -> None:
        """Encode one validated (H, W, 3|4) uint8 frame."""

    @abstractmethod
    def _finish(self) -> None:
        """Flush everything into the temporary output (before it is renamed)."""

    def _discard(self) -> None:  # noqa: B027 - optional hook
        """Free encoder resources after an abort (the temp output is removed anyway)."""

    def _temp_file(self) -> Path:
        """A temporary file beside ``path`` that becomes ``path`` on successful close."""
        return self._stack.enter_context(atomic_path(self.path))

    # -- public API ------------------------------------------------------------------

    def write(self, frame: np.ndarray) -> None:
        """Append one frame: RGB or RGBA (or grey) ``uint8``, ``(H, W[, 3|4])``."""
        if self._closed:
            raise WriterError(f"{self.path}: writer is closed")
        arr = np.asarray(frame)
        w, h = self.size
        if arr.ndim == 2:
            arr = np.repeat(arr[:, :, None], 3, axis=2)
        if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] not in (3, 4):
            raise WriterError(
                f"{self.path}: frame {self.frame_count}: expected RGB or RGBA uint8 "
                f"(H, W, 3|4), got {arr.dtype} {arr.shape}"
            )
        if arr.shape[:2] != (h, w):
            raise WriterError(
                f"{self.path}: frame {self.frame_count}: expected size {w}x{h}, "
                f"got {arr.shape[1]}x{arr.shape[0]}"
            )
        self._write(np.ascontiguousarray(arr))
        self.frame_count += 1

    def close(self) -> None:
        """Finish the file and move it to ``path``; on failure nothing is left behind."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.frame_count == 0:
                raise WriterError(f"{self.path}: no frames were written")
            self._finish()
        except BaseException as exc:
            self._discard()
            self._stack.__exit__(type(exc), exc, exc.__traceback__)
            raise
        self._stack.close()

    def abort(self) -> None:
        """Discard everything written; ``path`` is left as it was."""
        if self._closed:
            return
        self._closed = True
        try:
            self._discard()
        finally:
            self._stack.__exit__(_Abort, _Abort(), None)

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __del__(self) -> None:
        # a writer dropped without close() discards its temporary output
        if not getattr(self, "_closed", True):
            with contextlib.suppress(Exception):
                self.abort()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.path)!r}, fps={self.fps:g}, size={self.size})"


def _over_black(frame: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """RGB of a frame; an RGBA frame is composited over black (straight alpha).

    With ``out`` (an (H, W, 3) uint8 array, a view is fine) the result is written there.
    """
    if frame.shape[2] == 3:
        if out is None:
            return frame
        out[...] = frame
        return out
    return over_background(frame, (0, 0, 0), out)  # one integer pass, exactly rounded


def _pick_video_codec() -> str:
    import av

    for name in ("libx264", "h264", "libopenh264", "mpeg4"):
        try:
            av.codec.Codec(name, "w")
        except Exception:  # noqa: BLE001 - PyAV raises different types across versions
            continue
        return name
    raise WriterError("no H.264 or MPEG-4 encoder in this PyAV build; write .gif/.webp/PNGs")


@register_writer(".mp4", ".m4v", ".mov")
class Mp4Writer(FrameWriter):
    """H.264 (libx264, yuv420p) in MP4 via PyAV; MPEG-4 part 2 if libx264 is missing.

    RGBA frames are composited over black. Odd sizes are padded by one edge pixel.
    RGB → YUV 4:2:0 (BT.601, limited range, as swscale's default) is done by OpenCV into
    preallocated buffers, ~3x faster than letting the encoder's swscale convert.
    """

    even_size = True
    #: x264 quality (constant rate factor) and speed preset. 'superfast' at crf 20 encodes
    #: a 1928x544 side-by-side frame in ~6 ms on 2 cores (about half of 'veryfast') and
    #: measured 45.5 dB PSNR on the demo (veryfast: 44.2 dB) for ~2x the bytes.
    crf = 20
    preset = "superfast"

    def _open(self) -> None:
        import av

        tmp = self._temp_file()
        self.codec = _pick_video_codec()
        self._rate = Fraction(self.fps).limit_denominator(100_000)
        self._container = av.open(str(tmp), mode="w", format="mp4")
        stream = self._container.add_stream(self.codec, rate=self._rate)
        w, h = self.size
        stream.width = w + w % 2
        stream.height = h + h % 2
        stream.pix_fmt = "yuv420p"
        if self.codec in ("libx264", "h264"):
            stream.options = {"crf": str(self.crf), "preset": self.preset}
        else:
            stream.bit_rate = max(int(2.0 * stream.width * stream.height * float(self._rate)), 400_000)
        self._stream = stream
        self._time_base = 1 / self._rate
        # per-frame buffers, allocated once: the padded RGB frame and its I420 planes
        self._rgb = np.empty((stream.height, stream.width, 3), np.uint8)
        self._yuv = np.empty((stream.height * 3 // 2, stream.width), np.uint8)

    def _write(self, frame: np.ndarray) -> None:
        import av

        h, w = frame.shape[:2]
        H, W = self._rgb.shape[:2]
        if (h, w) == (H, W) and frame.shape[2] == 3:
            rgb = frame
        else:
            rgb = self._rgb
            _over_black(frame, rgb[:h, :w])
            if W > w:
                rgb[:h, w:] = rgb[:h, w - 1 : w]  # pad with the edge pixels
            if H > h:
                rgb[h:] = rgb[h - 1 : h]
        cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420, dst=self._yuv)
        vf = av.VideoFrame.from_ndarray(self._yuv, format="yuv420p")
        vf.pts = self.frame_count
        vf.time_base = self._time_base
        for packet in self._stream.encode(vf):
            self._container.mux(packet)

    def _finish(self) -> None:
        for packet in self._stream.encode(None):
            self._container.mux(packet)
        self._container.close()

    def _discard(self) -> None:
        with contextlib.suppress(Exception):
            self._container.close()


@register_writer(".gif")
class GifWriter(FrameWriter):
    """Animated GIF via Pillow, looping; a palette per frame.

    Frames with any alpha below 255 are written with a transparent palette index
    (alpha < 128 ⇒ transparent; GIF has no partial transparency).
    """

    max_playable_fps: ClassVar[float] = 50.0  # 20 ms a frame: browsers play 10 ms frames at 100 ms

    def _open(self) -> None:
        self._tmp = self._temp_file()
        self._frames: list[Any] = []
        self._transparent = False

    def _write(self, frame: np.ndarray) -> None:
        from PIL import Image

        rgb = np.ascontiguousarray(frame[:, :, :3])
        if frame.shape[2] == 4 and (frame[:, :, 3] < 255).any():
            self._transparent = True
            pal = Image.fromarray(rgb).quantize(colors=255, method=Image.Quantize.FASTOCTREE)
            idx = np.asarray(pal).copy()
            idx[frame[:, :, 3] < 128] = 255  # reserved transparent index
            palette = (pal.getpalette() or [])[: 255 * 3]
            palette += [0] * (256 * 3 - len(palette))
            img = Image.fromarray(idx, mode="P")
            img.putpalette(palette)
            img.info["transparency"] = 255
        else:
            img = Image.fromarray(rgb).quantize(colors=256, method=Image.Quantize.FASTOCTREE)
        self._frames.append(img)

    def _finish(self) -> None:
        first, rest = self._frames[0], self._frames[1:]
        kw: dict[str, Any] = {}
        if self._transparent:
            kw = {"transparency": 255, "disposal": 2}
        first.save(
            self._tmp,
            format="GIF",
            save_all=True,
            append_images=rest,
            duration=_frame_durations_ms(len(self._frames), self.fps, quantum=10),
            loop=0,
            optimize=False,
            **kw,
        )
        self._frames.clear()


@register_writer(".webp")
class WebpWriter(FrameWriter):
    """Animated WebP via Pillow (lossy, with an alpha channel when frames have one)."""

    quality = 90

    def _open(self) -> None:
        from PIL import features

        if not features.check("webp"):
            raise WriterError(f"{self.path}: this Pillow has no WebP support; use .gif or .mp4")
        self._tmp = self._temp_file()
        self._frames: list[Any] = []
        self._alpha = False

    def _write(self, frame: np.ndarray) -> None:
        from PIL import Image

        if frame.shape[2] == 4 and (frame[:, :, 3] < 255).any():
            self._alpha = True
            self._frames.append(Image.fromarray(frame, mode="RGBA"))
        else:
            self._frames.append(Image.fromarray(np.ascontiguousarray(frame[:, :, :3]), mode="RGB"))

    def _finish(self) -> None:
        mode = "RGBA" if self._alpha else "RGB"
        frames = [f if f.mode == mode else f.convert(mode) for f in self._frames]
        frames[0].save(
            self._tmp,
            format="WEBP",
            save_all=True,
            append_images=frames[1:],
            duration=_frame_durations_ms(len(frames), self.fps),
            loop=0,
            quality=self.quality,
            method=4,
        )
        self._frames.clear()


class PngSequenceWriter(FrameWriter):
    """One PNG per frame: a folder (``frame_00000.png``…) or a ``name_%05d.png`` pattern.

    Frames go into a hidden temporary folder beside the target; close() renames it to the
    target folder (or moves its files in, when the folder already exists), so no frame
    appears before close(). A same-named PNG already there is replaced; others are kept.
    """

    folder_pattern = "frame_%05d.png"
    #: zlib level: 1 writes ~3x faster than the default for a few % larger files
    compression = 1

    def __init__(
        self, path: PathLike, *, fps: float, size: tuple[int, int], pattern: str | None = None
    ) -> None:
        self._pattern_arg = pattern
        super().__init__(path, fps=fps, size=size)

    def _open(self) -> None:
        if self._pattern_arg is None:  # folder mode
            self.folder = self.path
            self.pattern = self.folder_pattern
            parent = self.folder.parent
        else:
            self.folder = self.path.parent
            self.pattern = self._pattern_arg
            parent = self.folder
        if self.folder.exists() and not self.folder.is_dir():
            raise WriterError(f"{self.folder}: exists and is not a folder")
        self._tmpdir = Path(
            tempfile.mkdtemp(prefix=f".{self.folder.name or 'frames'}.", suffix=".part", dir=parent)
        )
        self._names: list[str] = []

    def _write(self, frame: np.ndarray) -> None:
        name = self.pattern % self.frame_count
        code = cv2.COLOR_RGBA2BGRA if frame.shape[2] == 4 else cv2.COLOR_RGB2BGR
        ok = cv2.imwrite(
            str(self._tmpdir / name),
            cv2.cvtColor(frame, code),
            [cv2.IMWRITE_PNG_COMPRESSION, self.compression],
        )
        if not ok:
            raise WriterError(f"{self._tmpdir / name}: cannot write the PNG")
        self._names.append(name)

    def _finish(self) -> None:
        if not self.folder.exists():
            os.replace(self._tmpdir, self.folder)  # one atomic rename
            return
        for name in self._names:
            os.replace(self._tmpdir / name, self.folder / name)
        self._tmpdir.rmdir()

    def _discard(self) -> None:
        shutil.rmtree(self._tmpdir, ignore_errors=True)

    def abort(self) -> None:
        if not self._closed:
            self._closed = True
            self._discard()
            self._stack.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            if self.frame_count == 0:
                raise WriterError(f"{self.path}: no frames were written")
            self._finish()
        except BaseException:
            self._discard()
            raise
        finally:
            self._stack.close()


def _check_pattern(pattern: str, path: PathLike) -> None:
    try:
        a, b = pattern % 0, pattern % 1
    except (TypeError, ValueError):
        raise WriterError(
            f"{path}: a PNG sequence pattern needs exactly one integer field like %05d"
        ) from None
    if a == b or os.sep in a or not a.lower().endswith(".png"):
        raise WriterError(f"{path}: expected a pattern like name_%05d.png")


def open_writer(path: PathLike, *, fps: float, size: tuple[int, int]) -> FrameWriter:
    """Open a frame writer chosen by the path.

    Parameters
    ----------
    path : str or PathLike
        ``*.mp4`` (also ``.m4v``/``.mov``; H.264), ``*.gif``, ``*.webp``, a folder (a path
        without an extension, an existing folder, or one ending in ``/``) for
        ``frame_00000.png``…, or a pattern such as ``out/name_%05d.png``.
    fps : float
        Frames per second (> 0).
    size : (W, H) int
        Frame size in pixels.

    Returns
    -------
    FrameWriter
        Write frames with ``.write()``, then ``.close()`` (or use it in a ``with`` block).

    Raises
    ------
    WriterError
        Unknown extension, missing output folder, bad fps or size.
    """
    text = os.fspath(path)
    p = Path(text)
    try:
        fps_f = float(fps)
    except (TypeError, ValueError):
        raise WriterError(f"{text}: fps must be a number, got {fps!r}") from None
    if not math.isfinite(fps_f) or fps_f <= 0:
        raise WriterError(f"{text}: fps must be positive, got {fps!r}")
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise WriterError(f"{text}: size must be (W, H) integers, got {size!r}") from None
    if w < 1 or h < 1:
        raise WriterError(f"{text}: size must be positive, got {size!r}")

    if "%" in p.name:
        _check_pattern(p.name, text)
        if not p.parent.is_dir():
            raise WriterError(f"{text}: output folder does not exist: {p.parent}")
        return PngSequenceWriter(p, fps=fps_f, size=(w, h), pattern=p.name)
    ext = p.suffix.lower()
    is_folder = text.endswith(("/", os.sep)) or p.is_dir() or ext == ""
    if is_folder:
        if not p.parent.is_dir():
            raise WriterError(f"{text}: output folder does not exist: {p.parent}")
        return PngSequenceWriter(p, fps=fps_f, size=(w, h))
    cls = _WRITERS.get(ext)
    if cls is None:
        raise WriterError(
            f"{text}: unknown output format {ext!r}; expected one of {', '.join(known_formats())}"
        )
    if not p.parent.is_dir():
        raise WriterError(f"{text}: output folder does not exist: {p.parent}")
    return cls(p, fps=fps_f, size=(w, h))


def playable_fps(path: PathLike, fps: float) -> float:
    """The default output rate for ``path``: ``fps``, at most what its format plays as written
    (60 fps; 50 for GIF, whose 10 ms frames browsers show for 100 ms)."""
    name = Path(path).name.lower()
    cls = next((c for ext, c in _WRITERS.items() if name.endswith(ext)), None)
    cap = cls.max_playable_fps if cls is not None else FrameWriter.max_playable_fps
    return float(min(float(fps), cap))
