"""Real time: frames arrive → capture → retarget → render → display / record.

Four stages overlap in a pipeline of threads (numpy, OpenCV, numba and PyAV release the
GIL in their inner loops):

``reader`` (decode) → ``capture`` (background, filter, features, retarget) → ``render`` →
``output`` (the main thread: window, recording).

Between the reader and the capture stage sits a one-frame *latest-wins* slot when the
source is live (a camera, or a file played at its own pace): if the loop falls behind,
the oldest frame is dropped and counted instead of lagging further and further behind.
For a plain file read as fast as possible nothing is dropped (the reader waits).
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import FishmocapError, SourceError
from ..model import TargetModel, compute_skeleton
from .stats import LiveStats

_END = object()


class LatestSlot:
    """A one-item hand-over. ``drop=True``: a new item replaces an unread one (counted)."""

    def __init__(self, *, drop: bool) -> None:
        self._drop = drop
        self._cv = threading.Condition()
        self._item: Any = None
        self._has = False
        self._closed = False
        self.dropped = 0

    def put(self, item: Any) -> bool:
        with self._cv:
            if not self._drop:
                while self._has and not self._closed:
                    self._cv.wait(0.1)
            if self._closed:
                return False
            if self._has:
                self.dropped += 1
            self._item, self._has = item, True
            self._cv.notify_all()
            return True

    def get(self, timeout: float | None = None) -> Any:
        with self._cv:
            end = None if timeout is None else time.perf_counter() + timeout
            while not self._has:
                if self._closed:
                    return _END
                rest = None if end is None else end - time.perf_counter()
                if rest is not None and rest <= 0:
                    raise queue.Empty
                self._cv.wait(0.1 if rest is None else min(rest, 0.1))
            item, self._item, self._has = self._item, None, False
            self._cv.notify_all()
            return item

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify_all()


class LivePipeline:
    """The live loop over an open :class:`~fishmocap.io.sources.FrameSource`.

    Parameters
    ----------
    source : FrameSource
        A camera, a real-time file source (``open_source(..., realtime=True)``) or a file.
    model : TargetModel
        The character to animate.
    params : CaptureParams
        Capture options (select, scale, background, …).
    side_by_side : bool
        Output frames show the source with its overlay beside the model (else the model only).
    smooth : bool
        Causal smoothing of the captured pose before retargeting.
    """

    def __init__(
        self,
        source: Any,
        model: TargetModel,
        params: Any,
        *,
        side_by_side: bool = True,
        smooth: bool = True,
        deform: str = "rigid",
        render_size: tuple[int, int] | None = None,
        background: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
    ) -> None:
        from ..capture.pipeline import CaptureSession

        self.source = source
        self.model = model
        self.params = params
        self.side_by_side = side_by_side
        self.deform = deform
        self.smooth = smooth
        self.size = render_size or (int(source.width), int(source.height))
        self.background = background
        seed = None if getattr(source, "is_live", False) else source.sample_frames(15) or None
        self.session = CaptureSession(source.width, source.height, params, seed_frames=seed)
        self.stats = LiveStats(source=str(source.path), fps_source=float(source.fps or 0.0))
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._retargeter: Any = None
        self._renderer: Any = None
        self._k = 1.0
        self._last_vertices: np.ndarray | None = None
        self._smoothed: Any = None
        self._select_request: tuple[float, float] | None = None
        self._t0_stream: float | None = None
        self._errors: list[BaseException] = []

    # ------------------------------------------------------------------ controls
    def stop(self) -> None:
        self._stop.set()

    def toggle_pause(self) -> None:
        if self._paused.is_set():
            self._paused.clear()
        else:
            self._paused.set()

    def reselect(self, x: float, y: float) -> None:
        """Track the fish under source pixel (x, y) from the next frame on."""
        self._select_request = (float(x), float(y))

    # ------------------------------------------------------------------ stages
    def _read(self, slot: LatestSlot, max_frames: int | None) -> None:
        it = iter(self.source)
        live = bool(getattr(self.source, "is_live", False))
        n = 0
        try:
            while not self._stop.is_set():
                t = time.perf_counter()
                try:
                    frame = next(it)
                except StopIteration:
                    break
                t_arr = time.perf_counter()
                if self._t0_stream is None:
                    self._t0_stream = t_arr - float(frame.time)
                self.stats.frames_in += 1
                decode_ms = (t_arr - t) * 1000.0
                slot.put((frame, t_arr, None if live else decode_ms))
                n += 1
                if max_frames is not None and n >= max_frames:
                    break
        except SourceError as exc:
            self.stats.ended_by = f"source error: {exc}"
        except BaseException as exc:  # surfaced by run()
            self._errors.append(exc)
        finally:
            slot.close()

    def _retarget(self, pose: Any) -> np.ndarray:
        from ..retarget.twolevel import Retargeter

        if self._retargeter is None:
            init_len = compute_skeleton(pose).body_len  # Eq. 11: the first tracking frame
            self._retargeter = Retargeter(self.model, deform=self.deform, init_len=init_len)
            self._k = self.model.skeleton.body_len / init_len
        if self.smooth:
            pose = self._smooth_pose(pose)
        vertices, _ = self._retargeter.retarget_pose(pose)
        return vertices

    def _smooth_pose(self, pose: Any) -> Any:
        """Causal exponential smoothing of the pose's points (light; keeps latency low)."""
        from ..motion import POINT_NAMES

        a = 0.6
        prev = self._smoothed
        if prev is None or prev.u_num != pose.u_num or prev.l_num != pose.l_num:
            self._smoothed = pose
            return pose
        kw = {n: a * getattr(pose, n) + (1 - a) * getattr(prev, n) for n in POINT_NAMES}
        kw["up_axis"] = a * pose.up_axis + (1 - a) * prev.up_axis
        kw["low_axis"] = a * pose.low_axis + (1 - a) * prev.low_axis
        m = a * pose.m_dir + (1 - a) * prev.m_dir
        kw["m_dir"] = m if np.hypot(*m) > 1e-6 else pose.m_dir
        self._smoothed = pose.with_points(**kw)
        return self._smoothed

    def _capture(self, slot: LatestSlot, out: queue.Queue[Any]) -> None:
        try:
            while not self._stop.is_set():
                item = slot.get()
                if item is _END:
                    break
                while self._paused.is_set() and not self._stop.is_set():
                    time.sleep(0.02)
                frame, t_arr, decode_ms = item
                if self._select_request is not None:
                    sel, self._select_request = self._select_request, None
                    self.session.reselect(sel)
                t = time.perf_counter()
                res = self.session.process(frame.image, frame.index, frame.time)
                t1 = time.perf_counter()
                timings = dict(getattr(res, "timings", {}) or {})
                if decode_ms is not None:
                    timings["decode"] = decode_ms
                vertices = self._last_vertices
                if res.pose is not None:
                    vertices = self._retarget(res.pose)
                    self._last_vertices = vertices
                    self.stats.frames_tracked += 1
                timings["retarget"] = (time.perf_counter() - t1) * 1000.0
                timings["_capture_total"] = (t1 - t) * 1000.0
                out.put((frame, res, vertices, t_arr, timings))
        except BaseException as exc:
            self._errors.append(exc)
            self._stop.set()
        finally:
            out.put(_END)

    def _render(self, inq: queue.Queue[Any], outq: queue.Queue[Any]) -> None:
        from ..render.gl import Renderer

        try:
            while True:
                item = inq.get()
                if item is _END:
                    break
                frame, res, vertices, t_arr, timings = item
                t = time.perf_counter()
                if vertices is not None:
                    if self._renderer is None:
                        world = (self.source.width * self._k, self.source.height * self._k)
                        self._renderer = Renderer(
                            self.model, size=self.size, world_size=world, background=self.background
                        )
                    rgba = self._renderer.render(vertices)
                else:
                    rgba = np.zeros((self.size[1], self.size[0], 4), np.uint8)
                    rgba[..., :3] = (np.asarray(self.background[:3]) * 255).astype(np.uint8)
                    rgba[..., 3] = 255
                t1 = time.perf_counter()
                timings["render"] = (t1 - t) * 1000.0
                self.stats.latency_ms.append((t1 - t_arr) * 1000.0)
                if self._t0_stream is not None and self.stats.fps_source > 0:
                    due = self._t0_stream + float(frame.time)
                    self.stats.lag_frames.append(max(0.0, (t1 - due) * self.stats.fps_source))
                outq.put((frame, res, rgba, timings))
        except BaseException as exc:
            self._errors.append(exc)
            self._stop.set()
        finally:
            outq.put(_END)

    # ------------------------------------------------------------------ run
    def run(
        self,
        *,
        max_frames: int | None = None,
        on_output: Callable[[np.ndarray, Any, Any], None] | None = None,
        poll: Callable[[], None] | None = None,
    ) -> LiveStats:
        """Run until the source ends, ``max_frames`` were read, or :meth:`stop`.

        ``on_output(image, frame, capture_result)`` runs in the calling thread for every
        output frame (side-by-side RGB or the model's RGBA); ``poll()`` between frames
        (a GUI's event pump).
        """
        from ..render.compose import side_by_side
        from ..render.overlay import draw_overlay

        live = bool(getattr(self.source, "is_live", False))
        slot = LatestSlot(drop=live)
        q1: queue.Queue[Any] = queue.Queue(maxsize=2)
        q2: queue.Queue[Any] = queue.Queue(maxsize=2)
        threads = [
            threading.Thread(
                target=self._read, args=(slot, max_frames), name="fishmocap-read", daemon=True
            ),
            threading.Thread(
                target=self._capture, args=(slot, q1), name="fishmocap-capture", daemon=True
            ),
            threading.Thread(
                target=self._render, args=(q1, q2), name="fishmocap-render", daemon=True
            ),
        ]
        t_start = time.perf_counter()
        for th in threads:
            th.start()
        try:
            while True:
                if poll is not None:
                    poll()
                try:
                    item = q2.get(timeout=0.05)
                except queue.Empty:
                    if self._stop.is_set() and not any(t.is_alive() for t in threads[1:]):
                        break
                    continue
                if item is _END:
                    break
                frame, res, rgba, timings = item
                t = time.perf_counter()
                if on_output is not None:
                    if self.side_by_side:
                        img = side_by_side(draw_overlay(frame.image, res.pose), rgba)
                    else:
                        img = rgba
                    on_output(img, frame, res)
                timings["output"] = (time.perf_counter() - t) * 1000.0
                self._account(timings)
        except KeyboardInterrupt:
            self.stats.ended_by = "interrupted"
        finally:
            self._stop.set()
            slot.close()
            for th in threads:
                th.join(timeout=5.0)
            self.stats.wall_s = time.perf_counter() - t_start
            self.stats.frames_dropped = slot.dropped + int(getattr(self.source, "dropped", 0) or 0)
            self.source.close()
        if self._errors:
            raise self._errors[0]
        return self.stats

    def _account(self, timings: dict[str, float]) -> None:
        self.stats.frames_processed += 1
        for key in ("decode", "background", "filter", "features", "retarget", "render", "output"):
            if key in timings:
                self.stats.add(key, timings[key])
        total = sum(timings.get(k, 0.0) for k in ("decode", "retarget", "render"))
        total += timings.get("_capture_total", 0.0)
        self.stats.add("total", total)


def run_live(
    source: str | os.PathLike[str] | int,
    *,
    model: str | os.PathLike[str] | TargetModel,
    select: tuple[float, float] | None = None,
    record: str | os.PathLike[str] | None = None,
    headless: bool = False,
    frames: int | None = None,
    stats_path: str | os.PathLike[str] | None = None,
    scale: float = 1.0,
    realtime: bool = True,
) -> LiveStats:
    """``fishmocap live``: run the loop, show a window unless headless, record, save stats.

    A file or image folder is played at its own frame rate like a camera (``realtime``),
    so the loop drops frames when it falls behind instead of slowing the clock.
    """
    from ..capture.pipeline import CaptureParams
    from ..io.modelfile import load_model
    from ..io.sources import open_source
    from ..render.writers import open_writer

    mdl = model if isinstance(model, TargetModel) else load_model(model)
    is_camera = isinstance(source, int) or str(source).isdigit()
    src = open_source(int(source) if is_camera else source, realtime=realtime and not is_camera)
    params = CaptureParams(select=select, scale=scale)
    pipe = LivePipeline(src, mdl, params)
    writer = None
    window = None
    if not headless:
        if not os.environ.get("DISPLAY") and os.name != "nt":
            raise FishmocapError("no display found: run with --headless (and --record/--stats)")
        from .window import LiveWindow

        window = LiveWindow(pipe)

    def on_output(img: np.ndarray, frame: Any, res: Any) -> None:
        nonlocal writer
        if record is not None and (window is None or window.recording):
            if writer is None:
                writer = open_writer(
                    record, fps=float(src.fps or 30.0), size=(img.shape[1], img.shape[0])
                )
                writer.__enter__()
            writer.write(img[..., :3] if img.shape[2] == 4 else img)
        if window is not None:
            window.show(img, pipe.stats)

    try:
        stats = pipe.run(
            max_frames=frames, on_output=on_output, poll=window.poll if window else None
        )
    except BaseException as exc:
        if writer is not None:
            writer.__exit__(type(exc), exc, exc.__traceback__)
        raise
    finally:
        if window is not None:
            window.close()
    if writer is not None:
        writer.__exit__(None, None, None)  # a playable recording even when the camera dropped
    if stats_path is not None:
        stats.save(stats_path)
    if stats.ended_by.startswith("source error"):
        print(
            f"fishmocap: {stats.ended_by}; the recording holds what came before"
            if record
            else stats.ended_by
        )
    return stats


__all__ = ["LatestSlot", "LivePipeline", "run_live"]
