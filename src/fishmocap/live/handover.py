"""The hand-over between the live loop's threads: a small FIFO that drops or waits."""

from __future__ import annotations

import collections
import queue
import threading
import time
from typing import Any

__all__ = ["FrameSlot"]

#: What a closed, drained slot (or queue) returns: the end of the stream.
_END = object()


class FrameSlot:
    """A small FIFO hand-over between two threads.

    Parameters
    ----------
    capacity : int
        Items held at most.
    drop : bool
        True: a put into a full slot replaces the *oldest* item, which is counted in
        :attr:`dropped` (live input: latest wins). False: the put waits for room.
    """

    def __init__(self, *, capacity: int = 1, drop: bool) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: expected >= 1, got {capacity!r}")
        self.capacity = int(capacity)
        self.drop = bool(drop)
        self.dropped = 0
        self._items: collections.deque[Any] = collections.deque()
        self._cv = threading.Condition()
        self._closed = False

    def put(self, item: Any) -> bool:
        """Hand an item over; False once the slot is closed (the item is discarded)."""
        with self._cv:
            if not self.drop:
                while len(self._items) >= self.capacity and not self._closed:
                    self._cv.wait(0.1)
            if self._closed:
                return False
            if len(self._items) >= self.capacity:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self._cv.notify_all()
            return True

    def get(self, timeout: float | None = None) -> Any:
        """The oldest item; ``_END`` once closed and empty; ``queue.Empty`` on timeout."""
        with self._cv:
            end = None if timeout is None else time.perf_counter() + timeout
            while not self._items:
                if self._closed:
                    return _END
                rest = None if end is None else end - time.perf_counter()
                if rest is not None and rest <= 0:
                    raise queue.Empty
                self._cv.wait(0.1 if rest is None else min(rest, 0.1))
            item = self._items.popleft()
            self._cv.notify_all()
            return item

    def __len__(self) -> int:
        with self._cv:
            return len(self._items)

    def close(self) -> None:
        """No more puts; gets drain what is left, then return ``_END``."""
        with self._cv:
            self._closed = True
            self._cv.notify_all()

