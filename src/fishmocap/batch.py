"""Batch runs: capture (and export, kinematics, retargeting) of many videos on Dask.

One task per video on a :mod:`distributed` cluster: a :class:`distributed.LocalCluster`
of ``workers`` single-threaded processes by default, or an existing cluster joined by
its scheduler's address (so a lab scales out to many machines with no change; every
worker needs fishmocap installed and the videos at the same paths).

Each video's results go to ``RESULTS/<name>/`` (``<name>`` is the video's file stem)::

    fish.motion.json        the captured motion
    motion.<fmt>            one export per --export format
    kinematics/             the kinematics report (--kinematics)
    <model>.mp4             one retargeted animation per --model
    done.json               the marker, written last: the video's summary row

They are written into a hidden staging folder ``RESULTS/.<name>.partial-*`` that is
renamed to ``RESULTS/<name>`` only once complete, so ``RESULTS/<name>`` exists only for a
finished video: a rerun skips those and redoes the rest (a crash, a kill, or a failure
loses only the videos in flight; their staging folders are removed on the next run). A
video that fails (an unreadable file, no fish) is reported with its one-line error in
``RESULTS/summary.csv`` and the others go on; :attr:`BatchReport.ok` is false then, and
the CLI exits with status 1.
"""

from __future__ import annotations

import contextlib
import csv
import glob
import hashlib
import io
import json
import logging
import math
import os
import shutil
import threading
import time
import uuid
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from ._atomic import write_text_atomic
from .capture.pipeline import CaptureParams
from .errors import FishmocapError, FormatError, MissingDependencyError
from .io.motionfile import COMPACT_ABOVE_FRAMES, MotionWriter
from .io.sources import open_source
from .io.videocapture import capture_video
from .motion import POINT_NAMES, FishPose, Motion, MotionFrame
from .science.export import FORMATS as EXPORT_FORMATS
from .science.export import export_motion
from .science.kinematics import Kinematics, KinematicsParams, compute_kinematics, kinematics_report
from .science.plots import require_matplotlib
from .workflows import retarget_to_file

__all__ = ["BatchOptions", "VideoResult", "BatchReport", "run_batch", "process_video", "load_select_csv"]

DONE_MARKER = "done.json"
MOTION_NAME = "fish.motion.json"
SUMMARY_NAME = "summary.csv"
_PROGRESS_TOPIC = "fishmocap-batch-progress"
#: File names of the exports, by format (others: ``motion.<fmt>``).
EXPORT_NAMES = {
    "csv": "motion.csv",
    "movement": "motion.nc",
    "nwb": "motion.nwb",
    "dlc": "motion.dlc.h5",
    "sleap": "motion.analysis.h5",
}
#: Other names accepted for export formats.
EXPORT_ALIASES = {"nc": "movement", "netcdf": "movement", "deeplabcut": "dlc"}


@dataclass(frozen=True)
class BatchOptions:
    """What to do with every video (besides capturing it).

    Attributes
    ----------
    models : tuple of str
        Model files to retarget each motion onto (an MP4 each).
    exports : tuple of str
        Export formats (:func:`fishmocap.science.export.export_motion`), e.g. ``("csv", "nwb")``.
    kinematics : bool
        Write each video's kinematics report (tables and figures).
    px_per_mm : float or None
        Pixels per mm for the kinematics and the summary's speed.
    select_csv : str or None
        CSV of ``video,x,y``: a point on the fish to track, per video.
    capture : dict
        Extra :class:`~fishmocap.capture.pipeline.CaptureParams` keywords for every video.
    """

    models: tuple[str, ...] = ()
    exports: tuple[str, ...] = ()
    kinematics: bool = False
    px_per_mm: float | None = None
    select_csv: str | None = None
    capture: dict[str, Any] = field(default_factory=dict)


@dataclass
class VideoResult:
    """One row of the summary CSV."""

    video: str
    name: str
    status: str  # done | skipped (done before) | failed
    frames: int = 0
    tracked_percent: float = math.nan
    mean_speed: float = math.nan  # path speed, unit/s
    speed_unit: str = "px/s"
    tail_beat_hz: float = math.nan
    seconds: float = math.nan
    worker_peak_rss_mb: float = math.nan
    worker: str = ""
    error: str = ""

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> VideoResult:
        names = {f.name for f in fields(cls)}
        kw: dict[str, Any] = {k: (math.nan if v is None else v) for k, v in d.items() if k in names}
        return cls(**kw)


@dataclass
class BatchReport:
    """The outcome of :func:`run_batch`."""

    results: list[VideoResult]
    summary_path: Path
    seconds: float

    @property
    def ok(self) -> bool:
        return all(r.status != "failed" for r in self.results)

    def text(self) -> str:
        n = {s: sum(r.status == s for r in self.results) for s in ("done", "skipped", "failed")}
        lines = [
            f"{len(self.results)} videos in {self.seconds:.1f} s: {n['done']} done, "
            f"{n['skipped']} already done, {n['failed']} failed"
        ]
        for r in self.results:
            if r.status == "failed":
                lines.append(f"  failed: {r.video}: {r.error}")
        lines.append(f"summary: {self.summary_path}")
        return "\n".join(lines)


# --------------------------------------------------------------------------- inputs


def expand_videos(patterns: Iterable[str]) -> list[str]:
    """Expand globs (and plain paths) into a sorted, de-duplicated list of files."""
    out: list[str] = []
    for pat in patterns:
        hits = sorted(glob.glob(os.path.expanduser(pat), recursive=True))
        if not hits:
            if any(c in pat for c in "*?["):
                raise FishmocapError(f"videos {pat!r}: the pattern matches no file")
            hits = [pat]  # a plain path: a missing file is reported as that video's failure
        out.extend(h for h in hits if not os.path.isdir(h))
    seen: set[str] = set()
    uniq = []
    for v in out:
        key = os.path.abspath(v)
        if key not in seen:
            seen.add(key)
            uniq.append(v)
    if not uniq:
        raise FishmocapError("videos: no video file given")
    return uniq


def load_select_csv(path: str | os.PathLike[str]) -> dict[str, tuple[float, float]]:
    """Read ``video,x,y`` rows (a header row is optional): the point to track per video.

    ``video`` matches a video by its path as given, its absolute path, its file name or
    its stem.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"select file not found: {p}")
    out: dict[str, tuple[float, float]] = {}
    with p.open(newline="", encoding="utf-8") as fh:
        for lineno, row in enumerate(csv.reader(fh), 1):
            if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            if len(row) != 3:
                raise FormatError(
                    f"select file {p}, line {lineno}: expected video,x,y, got {len(row)} fields"
                )
            try:
                x, y = float(row[1]), float(row[2])
            except ValueError:
                if lineno == 1:
                    continue  # a header
                raise FormatError(
                    f"select file {p}, line {lineno}: x,y must be numbers, got {row[1:]!r}"
                ) from None
            out[row[0].strip()] = (x, y)
    return out


def _select_for(video: str, table: dict[str, tuple[float, float]]) -> tuple[float, float] | None:
    for key in (video, os.path.abspath(video), os.path.basename(video), Path(video).stem):
        if key in table:
            return table[key]
    return None


def _names(videos: Sequence[str]) -> list[str]:
    """Result folder names: the stems, made unique with a short hash of the path."""
    stems = [Path(v).stem.replace(".", "_") or "video" for v in videos]
    out = []
    for v, s in zip(videos, stems, strict=True):
        if stems.count(s) > 1:
            s = f"{s}-{hashlib.sha1(os.path.abspath(v).encode()).hexdigest()[:8]}"
        out.append(s)
    return out


# --------------------------------------------------------------------------- the task


def _one_line(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0] if msg else ''}".strip().rstrip(":")


def _peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except Exception:  # called outside a worker
        return ""


def _publish(msg: tuple[Any, ...]) -> None:
    with contextlib.suppress(Exception):  # no worker (called directly): no progress
        from distributed import get_worker

        get_worker().log_event(_PROGRESS_TOPIC, msg)


def process_video(
    video: str,
    results_dir: str,
    name: str,
    options: BatchOptions,
    select: tuple[float, float] | None = None,
    report_progress: bool = False,
) -> VideoResult:
    """Capture one video and write its results folder (the task each worker runs).

    Never raises for a bad video: the failure is the returned row's ``error``.
    """
    t0 = time.perf_counter()
    res = VideoResult(video=video, name=name, status="failed", worker=_worker_address())
    final = Path(results_dir) / name
    if (final / DONE_MARKER).is_file():
        return _done_row(final, video, "skipped")
    stage = Path(results_dir) / f".{name}.partial-{uuid.uuid4().hex[:8]}"
    try:
        stage.mkdir(parents=True)
        motion = _capture(video, stage, options, select, name if report_progress else None)
        res.frames = len(motion.frames)
        res.tracked_percent = 100.0 * motion.tracked_fraction
        for name_ in options.exports:  # a format's own dependencies are imported when used
            fmt = EXPORT_ALIASES.get(name_, name_)
            export_motion(motion, stage / EXPORT_NAMES.get(fmt, f"motion.{fmt}"), fmt=fmt)
        kp = KinematicsParams(px_per_mm=options.px_per_mm)
        kin: Kinematics | None = None
        if options.kinematics:
            kin, _ = kinematics_report(motion, stage / "kinematics", params=kp, title=video)
        else:
            if motion.tracked_frames:
                kin = compute_kinematics(motion, kp)
        if kin is not None:
            s = kin.summary()
            res.speed_unit = f"{kin.unit}/s"
            res.mean_speed = s[f"mean_path_speed_{kin.unit}_per_s"] or math.nan
            res.tail_beat_hz = s["tail_beat_frequency_hz"] or math.nan
        if options.models:
            for model in options.models:
                retarget_to_file(
                    stage / MOTION_NAME, model, stage / f"{Path(model).stem}.mp4", progress=False
                )
        res.status = "done"
        res.seconds = time.perf_counter() - t0
        res.worker_peak_rss_mb = _peak_rss_mb()
        write_text_atomic(stage / DONE_MARKER, json.dumps(_row_dict(res), indent=1) + "\n")  # last
        if final.exists():  # a half-made folder from an older version, never a done one
            shutil.rmtree(final)
        os.replace(stage, final)
        return res
    except Exception as exc:  # one video's failure is data; the batch goes on
        shutil.rmtree(stage, ignore_errors=True)
        res.status = "failed"
        res.error = _one_line(exc)
        res.seconds = time.perf_counter() - t0
        res.worker_peak_rss_mb = _peak_rss_mb()
        return res


#: Outline points kept per frame in the worker's in-memory copy of a motion (the motion
#: file keeps every point): exports, kinematics and retargeting read keypoints only, and
#: the outline is what makes a frame large (~23 KB of a frame's ~25 KB).
LIGHT_CONTOUR_POINTS = 8


def _light(frame: MotionFrame) -> MotionFrame:
    """``frame`` with its outline thinned to :data:`LIGHT_CONTOUR_POINTS` evenly spaced points."""
    p = frame.pose
    if p is None:
        return frame
    step = max(1, len(p.contour) // LIGHT_CONTOUR_POINTS)
    thin = FishPose(
        **{n: getattr(p, n) for n in POINT_NAMES},
        m_dir=p.m_dir,
        up_axis=p.up_axis,
        low_axis=p.low_axis,
        contour=p.contour[::step][:LIGHT_CONTOUR_POINTS],
    )
    return MotionFrame(frame.index, frame.time, thin, frame.confidence)


def _capture(
    video: str,
    stage: Path,
    options: BatchOptions,
    select: tuple[float, float] | None,
    progress_name: str | None,
) -> Motion:
    """Capture ``video`` into ``stage``'s motion file, streamed (memory flat in the video's
    length); return the motion with thinned outlines (:func:`_light`) for the later steps."""
    kw = dict(options.capture)
    if select is not None:
        kw["select"] = tuple(select)
    params = CaptureParams(**kw)
    with open_source(video) as src:
        total = src.frame_count
        on_frame = None
        if progress_name is not None:
            last = [0.0]
            count = [0]

            def on_frame(frame: Any, result: Any) -> None:
                count[0] += 1
                now = time.monotonic()
                if now - last[0] > 0.5:
                    last[0] = now
                    _publish((progress_name, count[0], total))

        compact = total is None or total > COMPACT_ABOVE_FRAMES
        light: list[MotionFrame] = []
        with MotionWriter(stage / MOTION_NAME, compact=compact) as poses:

            def sink(frame: MotionFrame) -> None:
                poses.write(frame)
                light.append(_light(frame))

            motion = capture_video(src, params, progress=False, on_frame=on_frame, sink=sink)
            poses.finish(motion.source, motion.params)
    return Motion(source=motion.source, params=dict(motion.params), frames=light)


def _row_dict(r: VideoResult) -> dict[str, Any]:
    d = asdict(r)
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def _done_row(folder: Path, video: str, status: str) -> VideoResult:
    try:
        d = json.loads((folder / DONE_MARKER).read_text(encoding="utf-8"))
        r = VideoResult.from_dict(d)
    except (OSError, ValueError, TypeError):
        r = VideoResult(video=video, name=folder.name, status="done")
    r.video, r.status = video, status
    return r


# --------------------------------------------------------------------------- the run


def _write_summary(path: Path, rows: list[VideoResult]) -> None:
    buf = io.StringIO()
    names = [f.name for f in fields(VideoResult)]
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for r in rows:
        vals = []
        for n in names:
            v = getattr(r, n)
            if isinstance(v, float):
                v = "" if not math.isfinite(v) else f"{v:.6g}"
            vals.append(v)
        w.writerow(vals)
    write_text_atomic(path, buf.getvalue())


def _require_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise MissingDependencyError(
            "batch runs need Dask distributed: pip install 'fishmocap[batch]'"
        ) from None
    return distributed


def _check_options(options: BatchOptions) -> None:
    for m in options.models:
        if not Path(m).is_file():
            raise FileNotFoundError(f"model file not found: {m}")
    for name_ in options.exports:
        if EXPORT_ALIASES.get(name_, name_) not in EXPORT_FORMATS:
            raise FishmocapError(f"--export {name_!r}: expected one of {', '.join(EXPORT_FORMATS)} (or nc)")
    if options.kinematics:
        require_matplotlib()
    if options.capture:
        try:
            CaptureParams(**options.capture)
        except (TypeError, ValueError) as exc:
            raise FishmocapError(f"capture options: {exc}") from None


def run_batch(
    videos: str | Sequence[str],
    results_dir: str | os.PathLike[str],
    options: BatchOptions | None = None,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
) -> BatchReport:
    """Process every video of ``videos`` (paths or globs) into ``results_dir``.

    Parameters
    ----------
    videos : str or sequence of str
        Video files or glob patterns.
    results_dir : path
        Created if missing; one folder per finished video and ``summary.csv``.
    options : BatchOptions
    workers : int
        Processes of the local cluster (one thread each); ignored with ``scheduler``.
    scheduler : str or None
        Address of an existing Dask scheduler to join instead of starting a local cluster.
    progress : bool
        Per-video bars and an overall bar (tqdm).

    Returns
    -------
    BatchReport
        Every video's row (also in ``results_dir/summary.csv``); ``ok`` is False when
        any video failed.
    """
    distributed = _require_distributed()
    opts = options or BatchOptions()
    t0 = time.perf_counter()
    vids = expand_videos([videos] if isinstance(videos, str) else videos)
    _check_options(opts)
    select = load_select_csv(opts.select_csv) if opts.select_csv else {}
    out = Path(results_dir)
    if out.exists() and not out.is_dir():
        raise FishmocapError(f"results folder {str(out)!r} is a file")
    for stale in out.glob(".*.partial-*"):  # staging folders of a run that was killed
        shutil.rmtree(stale, ignore_errors=True)
    names = _names(vids)
    summary = out / SUMMARY_NAME
    rows: dict[int, VideoResult] = {}
    todo = []
    for i, (v, n) in enumerate(zip(vids, names, strict=True)):
        if (out / n / DONE_MARKER).is_file():
            rows[i] = _done_row(out / n, v, "skipped")
        else:
            todo.append(i)

    from tqdm import tqdm

    overall = tqdm(
        total=len(vids), initial=len(rows), desc="videos", unit="video", disable=not progress, position=0
    )
    bars: dict[str, Any] = {}
    lock = threading.Lock()

    def on_progress(event: Any) -> None:
        _, msg = event
        name, done, total = msg
        with lock:
            bar = bars.get(name)
            if bar is None:
                bar = bars[name] = tqdm(
                    total=total, desc=name[:24], unit="frame", position=len(bars) + 1, leave=False
                )
            bar.n = done
            bar.refresh()

    def ordered() -> list[VideoResult]:
        return [rows[i] for i in sorted(rows)]

    def run(client: Any) -> None:
        out.mkdir(parents=True, exist_ok=True)  # once the cluster is there
        if progress:
            client.subscribe_topic(_PROGRESS_TOPIC, on_progress)
        futures = {}
        for i in todo:
            fut = client.submit(
                process_video,
                vids[i],
                str(out.resolve()),
                names[i],
                opts,
                _select_for(vids[i], select),
                progress,
                key=f"fishmocap-video-{names[i]}-{uuid.uuid4().hex[:6]}",
                pure=False,
                retries=0,
            )
            futures[fut] = i
        for fut in distributed.as_completed(list(futures)):
            i = futures[fut]
            try:
                rows[i] = fut.result()
            except Exception as exc:  # the worker died (killed, out of memory)
                rows[i] = VideoResult(vids[i], names[i], "failed", error=_one_line(exc))
            with lock:
                bar = bars.pop(names[i], None)
                if bar is not None:
                    bar.close()
            overall.update(1)
            _write_summary(summary, ordered())  # kept current: a crash keeps the rows so far
        if progress:
            with contextlib.suppress(Exception):
                client.unsubscribe_topic(_PROGRESS_TOPIC)

    try:
        if not todo:
            out.mkdir(parents=True, exist_ok=True)
        elif scheduler:
            try:
                client = distributed.Client(scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise FishmocapError(
                    f"--scheduler {scheduler!r}: cannot join it ({_one_line(exc)})"
                ) from None
            with client:
                run(client)
        else:
            with (
                distributed.LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                ) as cluster,
                distributed.Client(cluster) as client,
            ):
                run(client)
    finally:
        overall.close()
        for bar in bars.values():
            bar.close()
    _write_summary(summary, ordered())
    return BatchReport(results=ordered(), summary_path=summary, seconds=time.perf_counter() - t0)
