"""Fake sources for the live tests: frames from memory, a camera on its own clock."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from fishmocap.io.sources import Frame, FrameSource

FPS = 30.0


class ListSource(FrameSource):
    """Frames from memory, read as fast as the consumer goes (like a file)."""

    def __init__(self, images: list[np.ndarray], fps: float = FPS) -> None:
        self.images = images
        self.path = "memory"
        self.height, self.width = images[0].shape[:2]
        self.fps = fps
        self.frame_count = len(images)

    def __iter__(self) -> Iterator[Frame]:
        for i, im in enumerate(self.images):
            yield Frame(i, i / self.fps, im)

    def sample_frames(self, n: int) -> list[np.ndarray]:
        idx = np.linspace(0, len(self.images) - 1, min(n, len(self.images))).round().astype(int)
        return [self.images[i] for i in idx]


class FakeCapture:
    """A ``cv2.VideoCapture`` stand-in: delivers BGR frames on its own clock at ``fps``
    (``read`` blocks until the next frame is due, as a camera driver does), cycling
    through ``images``; after ``disconnect_after`` frames it delivers nothing."""

    def __init__(self, images: list[np.ndarray], fps: float, disconnect_after: int | None = None):
        self.bgr = [cv2.cvtColor(im, cv2.COLOR_RGB2BGR) for im in images]
        self.fps = fps
        self.disconnect_after = disconnect_after
        self.reads = 0
        self._t0: float | None = None
        self._lock = threading.Lock()

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return True

    def read(self) -> tuple[bool, np.ndarray | None]:
        with self._lock:
            if self.disconnect_after is not None and self.reads >= self.disconnect_after:
                time.sleep(0.01)
                return False, None
            now = time.monotonic()
            if self._t0 is None:
                self._t0 = now
            due = self._t0 + self.reads / self.fps
            if due > now:
                time.sleep(due - now)
            img = self.bgr[self.reads % len(self.bgr)]
            self.reads += 1
            return True, img

    def get(self, prop: int) -> float:
        return self.fps if prop == cv2.CAP_PROP_FPS else 0.0

    def release(self) -> None:
        pass


def decode_count(path: Path) -> tuple[int, tuple[int, int]]:
    """Frames and (W, H) of a video, decoded back."""
    import av

    with av.open(str(path)) as c:
        n, size = 0, (0, 0)
        for f in c.decode(video=0):
            n += 1
            size = (f.width, f.height)
    return n, size
