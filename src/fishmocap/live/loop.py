"""Real time: frames arrive → capture → retarget → render → display / record.

The stages run in a pipeline of threads, so that they overlap (OpenCV, numpy, numba,
PyAV and, through ctypes, the GL driver's long calls release the GIL in their inner
loops)::

    reader thread      decode (file) or grab (camera), grey    ─┐ hand-over slot
                       and colour images at processing scale    │ (latest wins when live)
    capture thread     background, filter, features (§III)     ─┤ queue (1–2 items)
    calling thread     Kalman filter (§V C), retarget (Alg. 2–3),─┤
                       render (the GL context lives here),       │ queue (2 items)
                       compose, window                           │
    encoder thread     H.264 (render.writers, atomic)            ◀─┘

*Dropping.* A live source (a camera, or a file played at its own pace with
``open_source(..., realtime=True)``) is read continuously by the reader thread into a
one-frame *latest-wins* slot: when the capture stage is still busy with an earlier frame
the waiting one is replaced by the newer one and counted in ``LiveStats.frames_dropped``
(a :class:`~fishmocap.io.sources.RealtimeSource` also counts the frames it overwrote
itself). So the loop never lags further and further behind a camera; it shows fewer
frames instead, and says how many it skipped. A plain file is read as fast as the loop
goes and nothing is dropped (the reader waits).

*Untracked frames* (the fish left the view, the camera is covered) are data: the model
holds its last tracked pose until the fish is found again, and the capture overlay says
"not tracked". The Kalman filter bridges short gaps and restarts after long ones.

*Recording* keeps the source's timeline: a frame the loop dropped is filled with the
previous output frame, so the video plays at the source's speed. It is written through
:func:`fishmocap.render.writers.open_writer` (atomic) and closed — not aborted — when the
source ends or a camera disconnects, so it holds everything before.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..capture.pipeline import CaptureParams
from ..errors import DisplayError, FishmocapError
from ..io.modelfile import load_model
from ..io.sources import FrameSource, open_source
from ..model import TargetModel
from ..target.build import build_model
from .handover import FrameSlot
from .pipeline import LIVE_QUEUE, LivePipeline
from .record import Recorder, _recording_paths
from .stats import LiveStats
from .window import LiveWindow

# run_live is defined here; the other names are imported from here by users and tests
__all__ = [
    "LIVE_QUEUE",
    "DisplayError",
    "FrameSlot",
    "LivePipeline",
    "Recorder",
    "run_live",
]


def _check_display(headless: bool) -> None:
    if headless:
        return
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise DisplayError(
            "live: no display found (DISPLAY is not set); run with --headless "
            "(and --record OUT.mp4 / --stats STATS.json)"
        )


def _load_model(model: str | os.PathLike[str] | TargetModel) -> TargetModel:
    if isinstance(model, TargetModel):
        return model
    p = Path(model)
    if not p.is_file():
        raise FishmocapError(f"live: model {p}: no such file")
    if p.suffix.lower() == ".fishmodel":
        return load_model(p)
    return build_model(p)  # a picture or a 3D mesh, built on the fly


def run_live(
    source: str | os.PathLike[str] | int | FrameSource,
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
    """``fishmocap live``: capture, retarget and render as frames arrive.

    Parameters
    ----------
    source : str, PathLike, int or FrameSource
        Camera index, video file or image folder (or an open source, which is closed at
        the end). A file or folder is played at its own frame rate like a camera
        (``realtime``), so the loop drops frames when it falls behind instead of slowing
        the clock.
    model : str, PathLike or TargetModel
        A ``.fishmodel`` file (or a picture / 3D mesh, built on the fly).
    select : (x, y), optional
        A point on the fish, source pixels; default the largest moving object.
    record : str or PathLike, optional
        Record the side-by-side view (source + overlay | model) here (``.mp4``…). With a
        window, recording starts at once and the ``s`` key stops / restarts it
        (``OUT-2.mp4``, …).
    headless : bool
        No window (required where there is no display).
    frames : int, optional
        Stop after this many source frames.
    stats_path : str or PathLike, optional
        Write :meth:`LiveStats.to_dict` as JSON (atomic).
    scale : float
        Capture processing scale (``CaptureParams.scale``).
    realtime : bool
        Play files at their own pace (default); False reads them as fast as possible.

    Returns
    -------
    LiveStats

    Raises
    ------
    DisplayError
        No display and not ``headless``.
    SourceError
        The source cannot be opened. A source failing *during* the run (a camera that
        disconnects) ends the run instead: ``stats.ended_by`` says why, a message goes to
        stderr and the recording holds what came before.
    """
    _check_display(headless)
    if frames is not None and (isinstance(frames, bool) or int(frames) < 1):
        raise FishmocapError(f"live: frames: expected a positive count, got {frames!r}")
    mdl = _load_model(model)
    try:
        params = CaptureParams(select=select, scale=scale, u_num=mdl.rest.u_num,
                               l_num=mdl.rest.l_num)
    except ValueError as exc:
        raise FishmocapError(f"live: {exc}") from None
    if isinstance(source, FrameSource):
        src = source  # already open (a custom camera backend, tests); closed at the end
    else:
        is_camera = isinstance(source, int) or (
            str(source).strip().isdigit() and not os.path.exists(str(source))
        )
        src = open_source(source, realtime=realtime and not is_camera)
    window = None
    rec: Recorder | None = None
    next_path = _recording_paths(record)
    recorded: list[tuple[Path, int]] = []
    try:
        pipe = LivePipeline(src, mdl, params)
        if not headless:
            window = LiveWindow(pipe, recording=record is not None)

        def recorder() -> Recorder | None:
            nonlocal rec
            want = record is not None if window is None else window.recording
            if want and rec is None:
                rec = Recorder(next_path(), fps=pipe.fps)
            elif not want and rec is not None:
                rec.close()
                recorded.append((rec.path, rec.frames_written))
                rec = None
            return rec

        stats = pipe.run(
            max_frames=frames,
            recorder=recorder if (record is not None or window is not None) else None,
            show=window.show if window is not None else None,
            poll=window.poll if window is not None else None,
        )
    except BaseException:
        if rec is not None:
            rec.close(abort=True)
        src.close()
        raise
    finally:
        if window is not None:
            window.close()
    if rec is not None:
        rec.close()  # closed, not aborted: a playable recording also after a disconnect
        recorded.append((rec.path, rec.frames_written))
    stats.recordings = [(str(p), n) for p, n in recorded]
    if stats_path is not None:
        stats.save(stats_path)
    if stats.source_error:
        kept = "; ".join(f"{p} holds the {n} frames before" for p, n in recorded)
        print(f"fishmocap live: {stats.ended_by}" + (f"; {kept}" if kept else ""), file=sys.stderr)
    return stats
