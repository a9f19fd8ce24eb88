"""The frames before the fish is first found, captured backwards from where it is found.

A fish that lies still from the first frame on is in the background model (the seed's
median holds it), so nothing moves where it is and the capture first finds it when it
starts to swim, at frame ``k`` (the head-restrained larva of stytra: frame 19). Frames
``0 .. k-1`` show the same fish, still: :class:`Backfill` keeps them (bounded: only
the last :data:`BACKFILL_FRAMES` of them, at most :data:`BACKFILL_BYTES`), takes a copy of
the session right after frame ``k`` was segmented (its tracker holds the fish's mask and
appearance there), and once frame ``k``'s pose is known captures ``k-1, k-2, …`` with that
copy, from the pose of the frame after each one (its head and ``m_dir``): the tracker keeps
a still fish by its last region (:mod:`~fishmocap.capture.track`). The backward pass stops
at the first frame where the fish is lost, or where its region is no longer the size it
had at ``k`` (a fish that swam into view: before ``k`` it was not there).

Nothing is decoded twice: the frames kept are those the forward pass decoded. The
backward pass costs one more segmentation and feature extraction per frame it fills.
The background methods held by OpenCV (``mog2``, ``knn``) cannot be copied: with them
there is no backward pass.
"""

from __future__ import annotations

import collections
import copy
from typing import Any

import numpy as np

from .pipeline import CaptureResult, CaptureSession, Segmented

__all__ = ["BACKFILL_BYTES", "BACKFILL_FRAMES", "AREA_RANGE", "Backfill"]

#: At most this many frames before the first tracked one are kept for the backward pass ...
BACKFILL_FRAMES = 600
#: ... and at most this many bytes of them (the earlier ones stay untracked).
BACKFILL_BYTES = 192 << 20
#: The backward pass stops where the fish's region leaves this range of its area at the
#: first tracked frame (a still fish keeps its shape; one that swam into view shrinks).
AREA_RANGE = (0.6, 1.6)


def _area(res: CaptureResult | Segmented) -> int:
    mask = res.fish_mask
    return 0 if mask is None else int(np.count_nonzero(mask))


def _held_bytes(frame: Any, res: CaptureResult) -> int:
    """Memory a held frame keeps: its image and its result's masks."""
    masks = (res.mask, res.fish_mask)
    return int(getattr(frame.image, "nbytes", 0)) + sum(int(m.nbytes) for m in masks if m is not None)


class Backfill:
    """Holds the untracked frames at the start of a capture and fills them backwards.

    Use, in frame order (``frame`` is anything with ``.index`` and ``.image``)::

        fill = Backfill()
        seg = session.segment(image, index)
        fill.segmented(session, seg)                # a copy while the fish is not found yet
        ...
        for f, res in fill.deliver(frame, result):  # in frame order, the held ones filled
            record(f, res)
        for f, res in fill.flush():                 # at the end: anything still held
            record(f, res)
    """

    def __init__(self, *, max_frames: int = BACKFILL_FRAMES, max_bytes: int = BACKFILL_BYTES) -> None:
        self.max_frames = int(max_frames)
        self.max_bytes = int(max_bytes)
        self._held: collections.deque[tuple[Any, CaptureResult]] = collections.deque()
        self._bytes = 0
        self._snapshots: dict[int, tuple[CaptureSession, int]] = {}
        self._found = False
        self._no_copy = False
        #: Frames the backward pass tracked (for reports and tests).
        self.filled = 0

    @property
    def active(self) -> bool:
        """True until the fish is first tracked."""
        return not self._found

    def segmented(self, session: CaptureSession, seg: Segmented) -> None:
        """After ``session.segment`` of each frame: while the fish has not been tracked yet,
        a frame whose segmentation found it gets a copy of the session (its state right
        after this frame), for the backward pass from it."""
        if self._found or seg.contour is None or self._no_copy:
            return
        try:
            snap = copy.deepcopy(session)
        except TypeError:  # a background method held by OpenCV (mog2, knn) cannot be copied
            self._no_copy = True
            return
        self._snapshots[seg.index] = (snap, _area(seg))

    def deliver(self, frame: Any, res: CaptureResult) -> list[tuple[Any, CaptureResult]]:
        """``frame``'s result, and the held frames before it once they can go on (in frame
        order): held while no fish was tracked yet; filled backwards when this is the first
        tracked frame."""
        if self._found:
            return [(frame, res)]
        if res.pose is None:
            self._snapshots.pop(frame.index, None)
            self._held.append((frame, res))
            self._bytes += _held_bytes(frame, res)
            out = []
            while self._held and (len(self._held) > self.max_frames or self._bytes > self.max_bytes):
                f, r = self._held.popleft()
                self._bytes -= _held_bytes(f, r)
                out.append((f, r))
            return out
        self._found = True
        snap = self._snapshots.pop(frame.index, None)
        self._snapshots.clear()
        held = list(self._held)
        self._held.clear()
        self._bytes = 0
        if snap is not None and held and res.pose is not None:
            held = self._backwards(snap[0], snap[1] or _area(res), res, held)
        return held + [(frame, res)]

    def flush(self) -> list[tuple[Any, CaptureResult]]:
        """The frames still held (no fish was ever tracked), in order."""
        out = list(self._held)
        self._held.clear()
        self._snapshots.clear()
        self._bytes = 0
        return out

    def _backwards(
        self,
        session: CaptureSession,
        area: int,
        first: CaptureResult,
        held: list[tuple[Any, CaptureResult]],
    ) -> list[tuple[Any, CaptureResult]]:
        lo, hi = AREA_RANGE[0] * area, AREA_RANGE[1] * area
        assert first.pose is not None
        session.resume_from(first.pose)
        out = list(held)
        for j in range(len(held) - 1, -1, -1):
            fr = held[j][0]
            res = session.process(fr.image, fr.index, float(getattr(fr, "time", 0.0)))
            if res.pose is None or not lo <= _area(res) <= hi:
                break
            out[j] = (fr, res)  # the session's finish() carries its head on to the next
            self.filled += 1
        return out
