"""Recording the live view: composed frames encoded on their own thread, on the source's timeline."""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..render.writers import FrameWriter, open_writer
from .handover import _END

__all__ = ["Recorder"]


class Recorder:
    """Encodes composed frames on its own thread (``render.writers``, atomic).

    Frames are queued (at most ``depth``); :meth:`put` waits when the encoder is behind,
    which holds the capture stage back and so makes the reader drop (live) or wait (file).
    Give each frame its source index: a gap is filled with the previous frame so that the
    video keeps the source's timeline.

    Parameters
    ----------
    path : str or PathLike
        Output (``.mp4``, ``.gif``, ``.webp``, a folder or PNG pattern).
    fps : float
        The source's frame rate.
    depth : int
        Frames queued at most.
    """

    def __init__(self, path: str | os.PathLike[str], *, fps: float, depth: int = 2) -> None:
        self.path = Path(path)
        self.fps = float(fps) if fps and fps > 0 else 30.0
        self.frames_written = 0
        self.error: BaseException | None = None
        self._q: queue.Queue[Any] = queue.Queue(maxsize=max(1, depth))
        self._writer: FrameWriter | None = None
        self._last_index: int | None = None
        self._prev: np.ndarray  # the last frame written (repeated over a gap)
        self._thread = threading.Thread(target=self._run, name="fishmocap-encode", daemon=True)
        self._thread.start()

    def put(self, image: np.ndarray, index: int) -> None:
        """Queue one (H, W, 3) uint8 frame; ``image`` must not change until it is encoded
        (the pipeline hands over frames from a ring of ``depth + 2`` buffers)."""
        if self.error is not None:
            return
        self._q.put((image, int(index)))

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is _END:
                break
            if self.error is not None:
                continue
            image, index = item
            try:
                if self._writer is None:
                    h, w = image.shape[:2]
                    self._writer = open_writer(self.path, fps=self.fps, size=(w, h))
                repeat = 1
                if self._last_index is not None and index > self._last_index + 1:
                    repeat = index - self._last_index  # dropped frames: hold the previous view
                    for _ in range(repeat - 1):
                        self._writer.write(self._prev)
                self._writer.write(image)
                self._prev = image
                self._last_index = index
                self.frames_written += repeat
            except BaseException as exc:  # surfaced by close()
                self.error = exc

    def close(self, *, abort: bool = False) -> None:
        """Finish the file (or discard it with ``abort``); raise what the encoder hit."""
        self._q.put(_END)
        self._thread.join()
        w, self._writer = self._writer, None
        if w is not None:
            if abort or self.error is not None:
                w.abort()
            else:
                w.close()
        if self.error is not None and not abort:
            raise self.error


def _recording_paths(record: str | os.PathLike[str] | None) -> Callable[[], Path]:
    """Paths of successive recordings: OUT.mp4, OUT-2.mp4, … (or a timestamped name)."""
    n = 0

    def next_path() -> Path:
        nonlocal n
        n += 1
        if record is None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            return Path(f"fishmocap-live-{stamp}" + (f"-{n}" if n > 1 else "") + ".mp4")
        p = Path(record)
        return p if n == 1 else p.with_name(f"{p.stem}-{n}{p.suffix}")

    return next_path
