"""The live pipeline: reader, capture and render threads over one frame source (see :mod:`.loop`)."""

from __future__ import annotations

import queue
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from .._jit import warm_up
from ..capture.pipeline import CaptureParams, CaptureSession, Prepared
from ..errors import FishmocapError, NoFishError, SourceError
from ..io.sources import Frame, FrameSource, share_cores
from ..model import TargetModel, compute_skeleton
from ..motion import FishPose
from ..render.gl import Renderer
from ..render.overlay import draw_overlay
from ..retarget.params import RetargetParams
from ..retarget.smoothing import ConstantVelocityKalman
from ..retarget.twolevel import Retargeter, kalman_noise, pose_parameters
from .handover import _END, FrameSlot
from .record import Recorder
from .stats import LiveStats

__all__ = ["LIVE_QUEUE", "LivePipeline"]

#: Untracked source frames after which the Kalman filter restarts instead of bridging.
MAX_GAP = 15
#: The fold post-check's per-vertex stage (retarget.twolevel.FoldGuard) in real time: at
#: most this many sweeps and vertex moves a frame. The offline defaults (300 / 30 000)
#: untangle every fold of the generated swims with exact fin angles but can take 10–60 ms
#: in a hard frame (the tropical fish's live rate fell from 93 to 42 FPS with them); with
#: these a rare frame keeps the fin limits instead (``fin_clamp="on_fold"``).
LIVE_PROJECT_SWEEPS = 30
LIVE_PROJECT_BUDGET = 1_000
#: Frames a live source's input waits in at most, ahead of the capture (the loop's queue;
#: a :class:`~fishmocap.io.sources.RealtimeSource` keeps as many itself): a thread that is
#: a few milliseconds late loses no frame, and a frame is at most this many periods old
#: when the capture takes it. With one (latest wins), 7.8 % of a 60 fps file was dropped
#: on two cores though the mean per-frame cost was half the period (issue 15).
LIVE_QUEUE = 2
#: Output frames the render stage cycles through: the model image handed to ``on_output``
#: (and composed) stays valid until this many more frames have been rendered.
OUTPUT_RING = 3
#: Gap in pixels between the source panel and the model panel of the composed view.
PANEL_GAP = 8


@dataclass(slots=True, eq=False)
class _Arrived:
    frame: Frame
    t_arrival: float  # perf_counter() when the reader got it
    decode_ms: float | None  # only for files read as fast as possible
    prepared: Prepared | None = None  # made by the reader thread


@dataclass(slots=True, eq=False)
class _Captured:
    arrived: _Arrived
    pose: FishPose | None  # source px, as captured (the overlay shows the measurement)
    state: str
    timings: dict[str, float] = field(default_factory=dict)
    reselected: bool = False  # the fish was (re)selected at this frame
    # set by the render stage's retargeting:
    vertices: np.ndarray | None = None  # world units; the held pose when untracked
    scale_k: float = 1.0  # Eq. 11 of the retargeter that made ``vertices``

class _Composer:
    """Source frame with the capture overlay beside the rendered model (paper Fig. 6),
    written into a ring of preallocated buffers (no per-frame allocation of the output)."""

    def __init__(self, src_size: tuple[int, int], model_size: tuple[int, int], ring: int) -> None:
        sw, sh = src_size
        mw, mh = model_size
        self.src_w, self.src_h = sw, sh
        self._mw = max(1, int(round(mw * sh / mh)))  # the model panel at the source's height
        w = sw + PANEL_GAP + self._mw
        self.size = (w + w % 2, sh + sh % 2)  # even for H.264
        self._ring = [np.full((self.size[1], self.size[0], 3), 255, np.uint8) for _ in range(ring)]
        self._i = 0

    def compose(self, image: np.ndarray, pose: FishPose | None, model_rgb: np.ndarray) -> np.ndarray:
        out = self._ring[self._i]
        self._i = (self._i + 1) % len(self._ring)
        sw, sh = self.src_w, self.src_h
        out[:sh, :sw] = draw_overlay(image, pose)
        x0 = sw + PANEL_GAP
        if model_rgb.shape[:2] == (sh, self._mw):
            out[:sh, x0 : x0 + self._mw] = model_rgb
        else:
            cv2.resize(model_rgb, (self._mw, sh), dst=out[:sh, x0 : x0 + self._mw],
                       interpolation=cv2.INTER_AREA)
        return out


class LivePipeline:
    """The live loop over an open :class:`~fishmocap.io.sources.FrameSource`.

    Parameters
    ----------
    source : FrameSource
        A camera, a real-time file source (``open_source(..., realtime=True)``) or a file
        (read as fast as the loop goes, nothing dropped).
    model : TargetModel
        The character to animate.
    params : CaptureParams
        Capture options (select, scale, background, …); ``u_num``/``l_num`` must match the
        model's rest pose.
    retarget : RetargetParams, optional
        The retargeting options (default ``RetargetParams()``): ``smooth`` ``"kalman"``
        (causal filter, §V C) or ``"none"`` (``"rts"`` looks ahead: offline only), ``deform``,
        ``kalman``, the fin limits and the fold guard; ``angles="absolute"`` only, and
        no interpolated frames (``interp`` is not used live).
    render_size : (W, H), optional
        Size of the rendered model; default the source's size.
    background : (r, g, b, a)
        Clear colour of the rendered model (opaque, so no alpha has to be composited).
    compose : bool
        Also build the side-by-side view (source + capture overlay | model) for every
        frame; needed by a window or a recording, off for pure speed measurements.
    prime : bool
        Before the source's clock starts, build what the first tracked frame needs (the
        retargeter's MLS weights and fold check, the renderer with its level of detail,
        the GL programs, the compiled kernels) from the source's first frame where it can
        be read ahead (a file, or a file played in real time). Done at the first tracked
        frame instead, this took 0.2-0.4 s warm (1-2 s in a fresh process) with the
        source running: a dozen or more dropped frames at 60 fps.
    """

    def __init__(
        self,
        source: FrameSource,
        model: TargetModel,
        params: CaptureParams,
        *,
        retarget: RetargetParams | None = None,
        render_size: tuple[int, int] | None = None,
        background: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
        compose: bool = False,
        prime: bool = True,
    ) -> None:
        if not isinstance(model, TargetModel):
            raise FishmocapError(f"live: model: expected a TargetModel, got {type(model).__name__}")
        if (params.u_num, params.l_num) != (model.rest.u_num, model.rest.l_num):
            raise FishmocapError(
                f"live: capture samples u_num={params.u_num}, l_num={params.l_num} but the model's "
                f"rest pose has u_num={model.rest.u_num}, l_num={model.rest.l_num}"
            )
        self.source = source
        self.model = model
        self.params = params
        self.retarget = retarget or RetargetParams()
        if self.retarget.smooth == "rts" or self.retarget.angles != "absolute":
            raise FishmocapError(
                f"live: retarget: smooth={self.retarget.smooth!r}, angles={self.retarget.angles!r}: "
                "expected smooth 'kalman' or 'none' and angles 'absolute' (the others need the whole motion)"
            )
        self.smooth = self.retarget.smooth == "kalman"
        self.deform = self.retarget.deform
        self.live = bool(getattr(source, "is_live", False))
        self.fps = float(source.fps) if getattr(source, "fps", 0) else 30.0
        rw, rh = (int(v) for v in (render_size or (source.width, source.height)))
        self.size = (rw, rh)
        self.background = background
        self.compose = compose
        self.stats = LiveStats(source=str(source.path), fps_source=self.fps, live=self.live,
                               queue_capacity=LIVE_QUEUE if self.live else 3)
        seed = self._seed_frames()
        self.session = CaptureSession(source.width, source.height, params, seed_frames=seed or None)
        share_cores(source, 2)  # the capture and render threads keep two cores busy
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._select: tuple[tuple[float, float] | None] | None = None  # (point,) when asked
        self._errors: list[BaseException] = []
        #: Which thread retargets: "render" (the calling thread, before drawing), since
        #: the level-of-detail meshes draw in 1-2 ms (pictures) and 2-3 ms (Blub), so that
        #: the capture thread, the longest stage, does only the capture. Before Blub had a
        #: level of detail its drawing was the longer stage, and it retargeted in the
        #: capture thread ("capture": 5.1x decode vs 6.0x); with it, 4.00x vs 4.18x. A 3D
        #: model so large on screen that it has no level of detail draws slowly again;
        #: the stage is not switched then (it is read by both threads, frame by frame).
        self.retarget_stage = "render"
        # retarget state (the retarget_stage's thread)
        self._rt: Retargeter | None = None
        self._kf: ConstantVelocityKalman | None = None
        self._z_prev: np.ndarray | None = None
        self._last_tracked_index: int | None = None
        self._held: np.ndarray | None = None
        self._held_k = 1.0
        # render state (calling thread)
        self._renderer: Renderer | None = None
        self._renderer_k: float | None = None
        self._blank = np.empty((self.size[1], self.size[0], 3), np.uint8)
        self._blank[:] = (np.asarray(background[:3]) * 255 + 0.5).astype(np.uint8)
        self._t0_stream: float | None = None
        self._late = 0  # live frames skipped as too old (_fresh)
        #: called in the calling thread for each output: (view | None, captured, rgb); ``rgb``
        #: is a view of a ring buffer, valid for OUTPUT_RING - 1 more outputs (copy to keep)
        self.on_output: Callable[[np.ndarray | None, _Captured, np.ndarray], None] | None = None
        self._retargeter_built: Retargeter | None = None  # made once; Eq. 11's init_len set per fish
        self._renderer_thread: int | None = None
        self._frames: list[np.ndarray]  # the output ring, made with the renderer
        self._frame_i: int
        if prime:
            self._prime(seed)

    def _prime(self, seed: list[np.ndarray]) -> None:
        """Build the retargeter and the renderer ahead of the source's clock (see ``prime``).

        The first frame is captured by a throwaway session seeded like the real one, so
        the real session's state is untouched; its pose gives Eq. 11's ``init_len`` and so
        the renderer's world size. Without a readable first frame (a camera) or a fish in
        it, the renderer is made at the model's own scale: the GL programs and kernels
        are ready, and only the renderer is made again at the first tracked frame.
        """
        warm_up(self.params, deform=self.deform)  # says so the first time: it takes a minute
        rt = self._retargeter()
        src = self.source
        inner = getattr(src, "inner", src)
        first: list[np.ndarray] = []
        if not getattr(inner, "is_live", False):
            try:
                first = inner.sample_frames(1)
            except SourceError:
                first = []
        pose = None
        if first and seed:
            try:
                probe = CaptureSession(src.width, src.height, self.params, seed_frames=seed)
                pose = probe.process(first[0], 0, 0.0).pose
            except (FishmocapError, ValueError):
                pose = None
        if pose is not None:
            rt.set_init_len(compute_skeleton(pose).body_len)
            vertices, _ = rt.solve(pose_parameters(pose))
        else:  # the model at its own size, centred: warms the programs only
            rt.set_init_len(float(self.model.skeleton.body_len))
            vertices = self.model.vertices.astype(np.float64).copy()
        renderer = self._make_renderer(rt.scale_k)  # kept: the first tracked frame's, most likely
        renderer.render(vertices, out=np.empty_like(self._frames[0]))

    def _retargeter(self) -> Retargeter:
        """The model's retargeter, built once (Eq. 11 is set per fish, ``set_init_len``)."""
        if self._retargeter_built is None:
            rt = Retargeter.from_params(self.model, self.retarget, init_len=1.0)
            if rt.guard is not None:  # a frame's untangling stays within real time
                rt.guard.project_sweeps = LIVE_PROJECT_SWEEPS
                rt.guard.project_budget = LIVE_PROJECT_BUDGET
            for n in rt.notes:
                self.stats.note(n)
            self._retargeter_built = rt
        return self._retargeter_built

    def _seed_frames(self) -> list[np.ndarray]:
        """Frames to seed the background: spread through a file; for a file played in real
        time, through the file behind it (before its clock starts); none for a camera."""
        n = int(getattr(self.params, "seed_count", 15))
        src = self.source
        if not self.live:
            return src.sample_frames(n)
        inner = getattr(src, "inner", None)
        if inner is not None:
            return inner.sample_frames(n)
        return []

    # ------------------------------------------------------------------ controls
    def stop(self) -> None:
        """End the run after the frame in progress (thread-safe)."""
        if not self._stop.is_set() and self.stats.ended_by == "end of source":
            self.stats.ended_by = "stopped"
        self._stop.set()

    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    def toggle_pause(self) -> None:
        """Freeze / resume the view; a live source keeps running (and dropping) meanwhile."""
        if self._paused.is_set():
            self._paused.clear()
        else:
            self._paused.set()

    def reselect(self, point: tuple[float, float] | None) -> None:
        """Track the fish under source pixel ``point`` from the next frame on (None: the
        largest moving object). Thread-safe; a miss is noted, the loop goes on."""
        self._select = (None if point is None else (float(point[0]), float(point[1])),)

    # ------------------------------------------------------------------ stages
    def _read(self, slot: FrameSlot, max_frames: int | None) -> None:
        cpu0 = time.thread_time()
        it = iter(self.source)
        try:
            while not self._stop.is_set():
                t = time.perf_counter()
                try:
                    frame = next(it)
                except StopIteration:
                    break
                t_arr = time.perf_counter()
                # The source's clock: no frame arrives before it is due, so the earliest
                # (arrival - frame time) seen so far is the best estimate of its start.
                t0 = t_arr - float(frame.time)
                if self._t0_stream is None or t0 < self._t0_stream:
                    self._t0_stream = t0
                self.stats.frames_in += 1
                self.stats.last_index = int(frame.index)
                # The frame's grey (and colour) images at processing scale: made here, so
                # the capture thread starts at the background subtraction.
                prepared = self.session.prepare(frame.image)
                arrived = _Arrived(frame, t_arr, None if self.live else (t_arr - t) * 1e3, prepared)
                if not slot.put(arrived):
                    break
                if max_frames is not None and frame.index + 1 >= max_frames:
                    self.stats.ended_by = f"{max_frames} frames"
                    break
        except SourceError as exc:
            # A camera that disconnects, a file truncated half-way: end the run cleanly.
            self.stats.ended_by = str(exc)
            self.stats.source_error = True
        except BaseException as exc:  # surfaced by run()
            self._errors.append(exc)
            self._stop.set()
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                try:
                    close()
                except Exception:  # noqa: BLE001 - nothing more to read either way
                    pass
            slot.close()
            self.stats.thread_cpu_s["read"] = time.thread_time() - cpu0

    def _capture(self, slot: FrameSlot, out: FrameSlot) -> None:
        cpu0 = time.thread_time()
        try:
            while True:
                item = slot.get()
                if item is _END or self._stop.is_set():
                    break
                if self.live:
                    item = self._fresh(item, slot)
                self.stats.queue_depth.append(len(slot) + 1)  # waiting, this one included
                if self._paused.is_set():
                    self.stats.frames_paused += 1
                    if not self.live:  # a file waits for the resume
                        while self._paused.is_set() and not self._stop.is_set():
                            time.sleep(0.02)
                    else:
                        continue
                res = self._capture_one(item)
                if not out.put(res):
                    break
        except BaseException as exc:
            self._errors.append(exc)
            self._stop.set()
        finally:
            out.close()
            self.stats.thread_cpu_s["capture"] = time.thread_time() - cpu0

    def _fresh(self, item: _Arrived, slot: FrameSlot) -> _Arrived:
        """Live: skip a frame already more than LIVE_QUEUE periods past its due time while a
        newer one waits (counted as ``late``), so that no frame waits longer than that in
        the source's buffer and the queue together; the oldest go first, so drops spread."""
        limit = LIVE_QUEUE / self.fps
        while self._t0_stream is not None and len(slot):
            if time.perf_counter() - (self._t0_stream + float(item.frame.time)) <= limit:
                break
            try:
                newer = slot.get(timeout=0)
            except queue.Empty:
                break
            if newer is _END:
                break
            self._late += 1
            item = newer
        return item

    def _capture_one(self, item: _Arrived) -> _Captured:
        frame = item.frame
        reselected = False
        if self._select is not None:
            (point,), self._select = self._select, None
            self.session.reselect(point)
            self.stats.reselections += 1
            reselected = True
        t0 = time.perf_counter()
        try:
            res = self.session.process(frame.image, frame.index, frame.time, item.prepared)
            pose, state, timings = res.pose, res.state, dict(res.timings)
        except NoFishError as exc:  # a click beside the fish: say so, keep going
            self.stats.note(f"frame {frame.index}: {exc}")
            pose, state, timings = None, "searching", {}
        timings.pop("total", None)
        timings["capture"] = (time.perf_counter() - t0) * 1e3
        if item.decode_ms is not None:
            timings["decode"] = item.decode_ms
        c = _Captured(item, pose, state, timings, reselected)
        if self.retarget_stage == "capture":
            self._retarget_one(c)
        return c

    def _retarget_one(self, c: _Captured) -> None:
        """The Kalman filter and the two-level retargeting (§V) of the captured pose, or
        the held pose when untracked, in the thread :attr:`retarget_stage` names."""
        t = time.perf_counter()
        if c.reselected:
            self._rt = None  # Eq. 11: the new fish's first tracking frame sets init_len
            self._reset_filter()
        if c.pose is not None:
            self._held = self._retarget(c.pose, int(c.arrived.frame.index))
            assert self._rt is not None  # made by _retarget
            self._held_k = self._rt.scale_k
        c.vertices, c.scale_k = self._held, self._held_k
        c.timings["retarget"] = (time.perf_counter() - t) * 1e3

    def _reset_filter(self) -> None:
        self._kf = None
        self._z_prev = None
        self._last_tracked_index = None

    def _retarget(self, pose: FishPose, index: int) -> np.ndarray:
        if self._rt is None:
            self._rt = self._retargeter()
            self._rt.set_init_len(compute_skeleton(pose).body_len)  # Eq. 11: the first tracking frame
        z = pose_parameters(pose)
        gap = None if self._last_tracked_index is None else index - self._last_tracked_index
        if gap is not None and (gap <= 0 or gap > MAX_GAP):
            self._reset_filter()
            gap = None
        if self._z_prev is not None:
            # Unwrap the angles through time so the filter never crosses the ±π seam.
            z[2:] = self._z_prev[2:] + (z[2:] - self._z_prev[2:] + np.pi) % (2 * np.pi) - np.pi
        self._z_prev = z.copy()
        self._last_tracked_index = index
        if self.smooth:
            if self._kf is None:
                proc, meas = kalman_noise(pose, self._rt.init_len, self.retarget.kalman)  # as retarget_motion
                self._kf = ConstantVelocityKalman(len(z), dt=1.0 / self.fps,
                                                  process_noise=proc, measurement_noise=meas)
            elif gap is not None:
                for _ in range(gap - 1):  # frames dropped or untracked since the last one
                    self._kf.predict()
            z = self._kf.step(z)
        vertices, _ = self._rt.solve(z)  # Alg. 2, Alg. 3, §V C
        return vertices

    def _render(self, c: _Captured) -> np.ndarray:
        """The model as (H, W, 3) RGB (or the blank background before the first track)."""
        if c.vertices is None:
            return self._blank
        renderer = self._renderer
        if (renderer is None or self._renderer_k != c.scale_k
                or self._renderer_thread != threading.get_ident()):  # GL: this thread's context
            renderer = self._make_renderer(c.scale_k)
        out = self._frames[self._frame_i]
        self._frame_i = (self._frame_i + 1) % len(self._frames)
        # A ring of output frames, each unchanged since the renderer filled it: only the
        # model's previous box is repainted, no full-frame fill or allocation per frame.
        rgba = renderer.render(c.vertices, out=out, reuse_out=True)
        return rgba[..., :3]  # opaque background: alpha is 255 everywhere

    def _make_renderer(self, k: float) -> Renderer:
        if self._renderer is not None:
            self._renderer.close()
        world = (self.source.width * k, self.source.height * k)  # Eq. 11: source px × k
        # lod: a picture model drawn through a mesh matched to its size on screen (the
        # software rasteriser pays per triangle; render.lod)
        kw: dict[str, Any] = dict(size=self.size, world_size=world, background=self.background, lod=True)
        try:
            self._renderer = Renderer(self.model, **kw)
        except FishmocapError:
            raise
        except Exception as exc:  # noqa: BLE001 - the GL context belongs to another thread
            msg = " ".join(str(exc).split()) or type(exc).__name__
            self.stats.note(f"OpenGL unusable in this thread ({msg}); rendering on the CPU")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                self._renderer = Renderer(self.model, backend="cpu", **kw)
        self._renderer_k = k
        self._renderer_thread = threading.get_ident()
        self.stats.renderer = self._renderer.backend
        self.stats.triangles_drawn = self._renderer.n_triangles
        w, h = self.size
        self._frames = [np.empty((h, w, 4), np.uint8) for _ in range(OUTPUT_RING)]
        self._frame_i = 0
        return self._renderer

    # ------------------------------------------------------------------ run
    def run(
        self,
        *,
        max_frames: int | None = None,
        recorder: Callable[[], Recorder | None] | None = None,
        show: Callable[[np.ndarray, LiveStats], None] | None = None,
        poll: Callable[[], None] | None = None,
    ) -> LiveStats:
        """Run until the source ends, source frame ``max_frames - 1`` arrived, or :meth:`stop`.

        Parameters
        ----------
        max_frames : int, optional
            Stop after this many source frames (``N / fps`` seconds of a live source).
        recorder : callable returning Recorder or None, optional
            Asked for every output frame: the recorder to write it to (None: not recording).
        show : callable(view, stats), optional
            Display the composed view (called in this thread).
        poll : callable, optional
            Called between frames in this thread (a GUI's event pump).

        Returns
        -------
        LiveStats
            ``ended_by`` says why the run ended; ``source_error`` is True when the source
            failed (camera disconnected, file truncated).
        """
        compose = self.compose or recorder is not None or show is not None
        # Live: a bounded queue of LIVE_QUEUE frames, the oldest dropped when it is full
        # (the capture is behind by more than that); a file read as a file: the reader waits.
        slot = FrameSlot(capacity=LIVE_QUEUE if self.live else 3, drop=self.live)
        self._slot = slot
        work = FrameSlot(capacity=2, drop=False)
        threads = [
            threading.Thread(target=self._read, args=(slot, max_frames), name="fishmocap-read",
                             daemon=True),
            threading.Thread(target=self._capture, args=(slot, work), name="fishmocap-capture",
                             daemon=True),
        ]
        composer: _Composer | None = None
        t_start = time.perf_counter()
        cpu0, proc0 = time.thread_time(), time.process_time()
        self.stats.started = time.time()
        for th in threads:
            th.start()
        try:
            while True:
                if poll is not None:
                    poll()
                try:
                    c = work.get(timeout=0.02)
                except queue.Empty:
                    continue
                if c is _END:
                    break
                if self.retarget_stage == "render":
                    self._retarget_one(c)
                t = time.perf_counter()
                rgb = self._render(c)
                t1 = time.perf_counter()
                c.timings["render"] = (t1 - t) * 1e3
                self._account_arrival(c, t1)
                view = None
                if compose:
                    if composer is None:
                        composer = _Composer((self.source.width, self.source.height),
                                             self.size, ring=4)
                    view = composer.compose(c.arrived.frame.image, c.pose, rgb)
                    rec = recorder() if recorder is not None else None
                    if rec is not None:
                        rec.put(view, c.arrived.frame.index)
                    if show is not None:
                        show(view, self.stats)
                if self.on_output is not None:
                    self.on_output(view, c, rgb)
                if compose:
                    c.timings["output"] = (time.perf_counter() - t1) * 1e3
                self._account(c, time.perf_counter())
                if self._stop.is_set():
                    break
        except KeyboardInterrupt:
            self.stats.ended_by = "interrupted"
        finally:
            self._stop.set()
            slot.close()
            work.close()
            threads[1].join(timeout=5.0)
            threads[0].join(timeout=float(getattr(self.source, "disconnect_timeout", 0.5)) + 1.0)
            self.source.close()  # also ends a real-time source's wait for the next frame
            threads[0].join(timeout=5.0)
            self.stats.wall_s = time.perf_counter() - t_start
            self.stats.thread_cpu_s["render+output"] = time.thread_time() - cpu0
            self.stats.thread_cpu_s["process"] = time.process_time() - proc0
            self.stats.frames_dropped = self._dropped()
            if self._renderer is not None:
                self._renderer.close()
                self._renderer = None
        if self._errors:
            raise self._errors[0]
        return self.stats

    def _account_arrival(self, c: _Captured, t_rendered: float) -> None:
        st = self.stats
        if self.live and self._t0_stream is not None:
            # From the moment the frame was due on the source's clock (a camera's grab, a
            # real-time file's release), so time spent waiting in the source's own queue
            # counts too.
            due = self._t0_stream + float(c.arrived.frame.time)
            st.latency_ms.append((t_rendered - min(due, c.arrived.t_arrival)) * 1e3)
            st.lag_frames.append((t_rendered - due) * self.fps)
            st.lag_at_s.append(float(c.arrived.frame.time))
        else:
            st.latency_ms.append((t_rendered - c.arrived.t_arrival) * 1e3)

    def _account(self, c: _Captured, t_done: float) -> None:
        st = self.stats
        st.frames_processed += 1
        st.frames_tracked += c.pose is not None
        st.output_times.append(t_done)
        tm = c.timings
        for key in ("decode", "background", "filter", "features", "retarget", "render", "output"):
            if key in tm:
                st.add(key, tm[key])
        st.add("total", tm.get("capture", 0.0) + tm.get("retarget", 0.0) + tm.get("render", 0.0))
        st.last_state = c.state
        st.frames_dropped = self._dropped()

    def _dropped(self) -> int:
        """Frames dropped so far; ``stats.dropped_by_cause`` is updated on the way."""
        slot = getattr(self, "_slot", None)
        by = self.stats.dropped_by_cause
        by["queue"] = slot.dropped if slot is not None else 0  # the capture was behind
        by["late"] = self._late  # waited LIVE_QUEUE periods, a newer frame behind it
        by["source"] = int(getattr(self.source, "dropped", 0) or 0)  # the reader was behind
        return by["queue"] + by["late"] + by["source"]

