"""The motion file: the project's documented JSON interchange format (docs/motion-format.md).

::

    {"format": "fishmocap.motion", "version": 1,
     "source": {"path": ..., "width": ..., "height": ..., "fps": ..., "frame_count": ...},
     "params": {"u_num": 3, "l_num": 15, "harmonics": 5, "background": "...", ...},
     "frames": [
      {"index":0,"time":0.0,"tracked":true,"center":[x,y],"m_dir":[dx,dy],"head":[x,y],...},
      {"index":1,"time":0.04,"tracked":false},
      ...
     ]}

One frame per line: compact, yet a diff or ``grep`` shows frames. A path ending ``.gz``
is written gzip-compressed; :func:`load_motion` recognises gzip by its magic bytes,
whatever the name. Writing is atomic (:func:`fishmocap._atomic.atomic_path`), and
:func:`save_motion` refuses what :func:`load_motion` would refuse, so a file this module
wrote always loads.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_path, write_bytes_atomic
from ..errors import FormatError
from ..motion import POINT_NAMES, FishPose, Motion, MotionFrame, SourceInfo

__all__ = [
    "FORMAT",
    "VERSION",
    "save_motion",
    "load_motion",
    "MotionWriter",
    "contour_to_chain",
    "chain_to_contour",
    "motion_to_dict",
    "motion_from_dict",
]

#: Value of the top-level ``"format"`` key.
FORMAT = "fishmocap.motion"
#: The format version this module writes and reads.
VERSION = 1

_TOP_KEYS = ("format", "version", "source", "params", "frames")
_SOURCE_KEYS = ("path", "width", "height", "fps", "frame_count")
_POSE_KEYS = ("center", "m_dir", *POINT_NAMES[1:], "up_axis", "low_axis", "contour")
_OPTIONAL_POSE_KEYS = ("smooth_contour", "medial_axis")
_UNTRACKED_KEYS = ("index", "time", "tracked")
_OPTIONAL_FRAME_KEYS = ("confidence",)
_GZIP_MAGIC = b"\x1f\x8b"
_UNIT_TOL = 1e-3  # m_dir is written with 6 decimals


def _short(value: Any, limit: int = 60) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _type_name(value: Any) -> str:
    return {
        bool: "a boolean",
        str: "a string",
        list: "a list",
        dict: "an object",
        type(None): "null",
    }.get(type(value), type(value).__name__)


class _Where:
    """Builds one-line FormatError messages: ``<file>: <place>: <field>: expected ..., got ...``."""

    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, place: str, what: str) -> FormatError:
        return FormatError(f"{self.path}: {place}: {what}" if place else f"{self.path}: {what}")

    def expect(self, place: str, field: str, expected: str, got: Any) -> FormatError:
        return self.error(place, f"{field}: expected {expected}, got {_short(got)}")

    def integer(self, place: str, field: str, value: Any, *, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.expect(place, field, f"an integer >= {minimum}", value)
        return value

    def number(self, place: str, field: str, value: Any, *, positive: bool = False) -> float:
        ok = (
            isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        )
        if not ok or (positive and value <= 0):
            raise self.expect(
                place, field, "a positive finite number" if positive else "a finite number", value
            )
        return float(value)

    def points(
        self,
        place: str,
        field: str,
        value: Any,
        *,
        rows: int | None,
        min_rows: int = 1,
        rows_from: str = "",
    ) -> np.ndarray:
        """``rows=None`` → one (x, y) pair; else a list of ``rows`` pairs (or >= min_rows)."""
        want = (
            "an [x, y] pair of numbers"
            if rows is None
            else (
                f"a list of {rows} [x, y] pairs"
                if rows > 0
                else f"a list of at least {min_rows} [x, y] pairs"
            )
        )
        if not isinstance(value, list):
            raise self.expect(place, field, want, value)
        try:
            arr = np.asarray(value)
        except ValueError:  # ragged
            raise self.expect(place, field, want, value) from None
        if arr.dtype.kind not in "iuf":
            raise self.expect(place, field, want + " (numbers)", value)
        shape_ok = (
            arr.shape == (2,)
            if rows is None
            else (
                arr.ndim == 2
                and arr.shape[1] == 2
                and (arr.shape[0] == rows if rows > 0 else arr.shape[0] >= min_rows)
            )
        )
        if not shape_ok:
            got = f"shape {arr.shape}" + (f" (params {rows_from} is {rows})" if rows_from else "")
            raise self.error(place, f"{field}: expected {want}, got {got}")
        arr = arr.astype(np.float64)
        if not np.all(np.isfinite(arr)):
            raise self.error(place, f"{field}: expected finite numbers, got NaN or infinity")
        return arr


# ----------------------------------------------------------------------------- writing


def _jsonable(value: Any, where: str) -> Any:
    """Plain JSON types from what a params dict may hold (numpy scalars/arrays, tuples, paths)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(float(value)):
            raise FormatError(
                f"cannot save motion: {where}: expected a finite number, got {value!r}"
            )
        return float(value)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist(), where)
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise FormatError(
        f"cannot save motion: {where}: expected JSON data, got {type(value).__name__}"
    )


def motion_to_dict(
    motion: Motion, *, include_extra: bool = False, ndigits: int = 3, compact: bool = False
) -> dict[str, Any]:
    """The motion-file layout of ``motion`` as plain Python data (not yet validated).

    Parameters
    ----------
    motion : Motion
    include_extra : bool
        Also write each pose's ``smooth_contour`` and ``medial_axis`` when present.
    ndigits : int
        Decimals kept for pixel coordinates (``m_dir`` keeps 6, ``time`` 6).
    compact : bool
        Write each contour that is a pixel chain as ``contour_chain`` (:func:`contour_to_chain`,
        lossless; ~15x shorter).

    Notes
    -----
    ``params`` lacking ``u_num``/``l_num`` get them from the first tracked pose (or the
    :class:`Motion` defaults), so the file states the axis lengths its frames use.
    """
    params = _jsonable(dict(motion.params), "params")
    first = next((f.pose for f in motion.frames if f.pose is not None), None)
    params.setdefault("u_num", first.u_num if first is not None else motion.u_num)
    params.setdefault("l_num", first.l_num if first is not None else motion.l_num)
    frames = [
        frame_to_dict(f, k, include_extra=include_extra, ndigits=ndigits, compact=compact)
        for k, f in enumerate(motion.frames)
    ]
    return {
        "format": FORMAT,
        "version": VERSION,
        "source": _jsonable(motion.source.to_dict(), "source"),
        "params": params,
        "frames": frames,
    }


#: Chain-code letters: the 8 steps (dx, dy) of a pixel chain, counter-clockwise from +x.
_CHAIN_STEPS = np.array([(1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1)], np.float64)


def contour_to_chain(contour: np.ndarray, *, ndigits: int = 3) -> dict[str, Any] | None:
    """A contour that is a chain of boundary pixels as a chain code, or None if it is not.

    ``{"start": [x, y], "step": s, "codes": "0076…"}``: each letter one step of ``s`` px
    in one of 8 directions (``0`` = +x, counter-clockwise in 45° steps with y down:
    ``2`` = −y). The capture's contours are such chains (``s`` = 1 / processing scale),
    so this is lossless after rounding to ``ndigits``, and ~15x shorter than the points.
    """
    c = np.round(np.asarray(contour, dtype=np.float64), ndigits)
    if len(c) < 2:
        return None
    d = np.diff(c, axis=0)
    s = float(np.max(np.abs(d)))
    if s <= 0:
        return None
    unit = d / s
    codes = np.full(len(d), -1)
    for k, st in enumerate(_CHAIN_STEPS):
        codes[np.all(np.abs(unit - st) < 1e-9, axis=1)] = k
    if np.any(codes < 0):
        return None
    chain = {"start": c[0].tolist(), "step": round(s, 9), "codes": "".join(map(str, codes.tolist()))}
    if not np.array_equal(chain_to_contour(chain, ndigits=ndigits), c):
        return None  # rounding would not give the same points back: keep them as they are
    return chain


def chain_to_contour(chain: Any, *, ndigits: int | None = None) -> np.ndarray:
    """Inverse of :func:`contour_to_chain`: the (K, 2) contour."""
    if not isinstance(chain, dict) or set(chain) != {"start", "step", "codes"}:
        raise ValueError('expected {"start": [x, y], "step": s, "codes": "..."}')
    start = np.asarray(chain["start"], dtype=np.float64)
    step, codes = chain["step"], chain["codes"]
    if start.shape != (2,) or not np.isfinite(start).all():
        raise ValueError("start: expected [x, y]")
    if isinstance(step, bool) or not isinstance(step, int | float) or not (0 < step < 1e6):
        raise ValueError(f"step: expected a positive number of pixels, got {step!r}")
    if not isinstance(codes, str) or not codes or codes.strip("01234567"):
        raise ValueError("codes: expected a string of the digits 0-7")
    idx = np.frombuffer(codes.encode("ascii"), np.uint8) - ord("0")
    pts = np.vstack([start, start + np.cumsum(_CHAIN_STEPS[idx] * float(step), axis=0)])
    return np.round(pts, ndigits) if ndigits is not None else pts


def frame_to_dict(
    f: MotionFrame, k: int = 0, *, include_extra: bool = False, ndigits: int = 3, compact: bool = False
) -> dict[str, Any]:
    """One frame's line of the motion file (``k`` names it in error messages)."""
    t = _jsonable(f.time, f"frames[{k}].time")
    d: dict[str, Any] = {
        "index": _jsonable(f.index, f"frames[{k}].index"),
        "time": round(t, 6) if isinstance(t, float) else t,
        "tracked": f.pose is not None,
    }
    if f.pose is not None:
        d["confidence"] = round(float(f.confidence or 0.0), 4)  # a float once made
        d.update(f.pose.to_dict(include_extra=include_extra, ndigits=ndigits))
        chain = contour_to_chain(f.pose.contour, ndigits=ndigits) if compact else None
        if chain is not None:
            del d["contour"]
            d["contour_chain"] = chain
    return d


def _dumps(doc: dict[str, Any]) -> str:
    compact: dict[str, Any] = {"separators": (",", ":"), "allow_nan": False, "ensure_ascii": False}
    loose: dict[str, Any] = {"allow_nan": False, "ensure_ascii": False}
    head = (
        f'{{"format": {json.dumps(doc["format"])}, "version": {doc["version"]},\n'
        f' "source": {json.dumps(doc["source"], **loose)},\n'
        f' "params": {json.dumps(doc["params"], **loose)},\n'
        f' "frames": ['
    )
    body = ",\n".join("  " + json.dumps(f, **compact) for f in doc["frames"])
    return head + ("\n" + body + "\n ]}\n" if body else "]}\n")


#: Recordings longer than this many frames (a minute at 30 fps) are written compact by
#: default (``contour_chain``), a motion file being mostly its contours.
COMPACT_ABOVE_FRAMES = 1800


def save_motion(
    motion: Motion,
    path: str | os.PathLike[str],
    *,
    include_extra: bool = False,
    ndigits: int = 3,
    compact: bool | None = None,
) -> None:
    """Write ``motion`` to ``path`` atomically; gzip-compressed when ``path`` ends ``.gz``.

    Parameters
    ----------
    motion : Motion
    path : str or PathLike
        Target file; its folder must exist.
    include_extra, ndigits, compact
        See :func:`motion_to_dict`; ``compact=None`` (default) is compact for motions of
        more than :data:`COMPACT_ABOVE_FRAMES` frames.

    Raises
    ------
    FormatError
        The motion would not make a valid file (checked exactly as :func:`load_motion`
        checks, so nothing is written that cannot be read back): e.g. a pose whose
        ``up_axis`` length differs from ``params["u_num"]``, indices not increasing,
        times going back, params that are not JSON data.
    """
    if compact is None:
        compact = len(motion.frames) > COMPACT_ABOVE_FRAMES
    doc = motion_to_dict(motion, include_extra=include_extra, ndigits=ndigits, compact=compact)
    motion_from_dict(doc, path=f"cannot save motion to {os.fspath(path)}")
    text = _dumps(doc)
    try:
        data = text.encode("utf-8")
    except UnicodeEncodeError:
        # a source file name that is not UTF-8 (its bytes kept by Python as surrogates):
        # write them as JSON's \udcXX escapes, which read back as the same name
        data = text.encode("utf-8", "backslashreplace")
    if str(path).lower().endswith(".gz"):
        data = gzip.compress(data, compresslevel=6, mtime=0)
    try:
        write_bytes_atomic(path, data)
    except FileNotFoundError as exc:
        raise FormatError(f"cannot save motion to {path}: {exc}") from None


class MotionWriter:
    """Write a motion file frame by frame, so that memory does not grow with its length.

    Each frame is checked and encoded as it comes (:meth:`write`) into an unnamed
    temporary file beside ``path``; :meth:`finish` writes the header (known only at the
    end: the frame count of a camera, the processing size) and copies the frames behind
    it into ``path`` atomically. Leaving the ``with`` block without :meth:`finish` (an
    error, Ctrl-C) writes nothing, and a ``kill -9`` leaves nothing behind.

    Examples
    --------
    >>> with MotionWriter("fish.motion.json") as w:  # doctest: +SKIP
    ...     for frame in frames:
    ...         w.write(frame)
    ...     w.finish(source, params)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        compact: bool = True,
        include_extra: bool = False,
        ndigits: int = 3,
    ) -> None:
        import tempfile

        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise FormatError(f"cannot save motion to {path}: folder {self.path.parent} does not exist")
        self.compact, self.include_extra, self.ndigits = compact, include_extra, ndigits
        self._spool = tempfile.TemporaryFile(
            dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".part"
        )
        self.n_frames = 0
        self.n_tracked = 0
        self._axes: tuple[int, int] | None = None
        self._prev: tuple[int, float] = (-1, -math.inf)

    def write(self, frame: MotionFrame) -> None:
        """Check and append one frame (indices increasing, times not going back)."""
        d = frame_to_dict(
            frame, self.n_frames, include_extra=self.include_extra, ndigits=self.ndigits, compact=self.compact
        )
        if frame.pose is not None:
            axes = (frame.pose.u_num, frame.pose.l_num)
            self._axes = self._axes or axes
            if axes != self._axes:
                raise FormatError(
                    f"cannot save motion to {self.path}: frame {frame.index} has u_num/l_num {axes}, "
                    f"the earlier frames {self._axes}"
                )
            self.n_tracked += 1
        u, l_ = self._axes or (3, 15)
        probe = {
            "format": FORMAT,
            "version": VERSION,
            "source": {"path": "", "width": 1, "height": 1, "fps": 1.0, "frame_count": 0},
            "params": {"u_num": u, "l_num": l_},
            "frames": [d],
        }
        motion_from_dict(probe, path=f"cannot save motion to {self.path}")  # the loader's checks
        if frame.index <= self._prev[0] or frame.time < self._prev[1]:
            raise FormatError(
                f"cannot save motion to {self.path}: frame {frame.index} at {frame.time:g} s comes "
                f"after frame {self._prev[0]} at {self._prev[1]:g} s"
            )
        self._prev = (frame.index, frame.time)
        sep = b"\n  " if self.n_frames == 0 else b",\n  "
        line = json.dumps(d, separators=(",", ":"), allow_nan=False, ensure_ascii=False)
        self._spool.write(sep + line.encode("utf-8", "backslashreplace"))
        self.n_frames += 1

    def finish(self, source: SourceInfo, params: Mapping[str, Any]) -> None:
        """Write the file: header, then the frames written so far."""
        import shutil

        p = _jsonable(dict(params), "params")
        u, l_ = self._axes or (3, 15)
        p.setdefault("u_num", u)
        p.setdefault("l_num", l_)
        head_doc = {
            "format": FORMAT,
            "version": VERSION,
            "source": _jsonable(source.to_dict(), "source"),
            "params": p,
            "frames": [],
        }
        motion_from_dict(head_doc, path=f"cannot save motion to {self.path}")
        if self._axes is not None and (p["u_num"], p["l_num"]) != self._axes:
            raise FormatError(
                f"cannot save motion to {self.path}: params u_num/l_num {(p['u_num'], p['l_num'])}, "
                f"the frames {self._axes}"
            )
        head = _dumps(head_doc)
        head = head[: head.rindex("[") + 1]  # up to '"frames": ['
        tail = "\n ]}\n" if self.n_frames else "]}\n"
        self._spool.flush()
        self._spool.seek(0)
        with atomic_path(self.path) as tmp, open(tmp, "wb") as raw:
            out: Any = (
                gzip.GzipFile(filename="", fileobj=raw, mode="wb", compresslevel=6, mtime=0)
                if str(self.path).lower().endswith(".gz")
                else raw
            )
            out.write(head.encode("utf-8", "backslashreplace"))
            shutil.copyfileobj(self._spool, out, 1 << 20)
            out.write(tail.encode())
            if out is not raw:
                out.close()
        self.close()

    def close(self) -> None:
        self._spool.close()

    def __enter__(self) -> MotionWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# ----------------------------------------------------------------------------- reading


def _read_text(path: str) -> str:
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise FormatError(f"{path}: no such motion file") from None
    except IsADirectoryError:
        raise FormatError(f"{path}: expected a motion file, got a folder") from None
    except OSError as exc:
        raise FormatError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if raw.startswith(_GZIP_MAGIC):
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error):
            raise FormatError(f"{path}: corrupt or truncated gzip data") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(
            f"{path}: not a motion file (not UTF-8 text at byte {exc.start})"
        ) from None


#: Frame rates a motion file may state: a frame per 1000 s (time-lapse) to 100 kHz.
FPS_RANGE = (1e-3, 1e5)


def _fps(w: _Where, value: Any) -> float:
    fps = w.number("source", "fps", value, positive=True)
    if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise w.expect("source", "fps", f"a frame rate in {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g}", value)
    return fps


def _pose(w: _Where, place: str, d: dict[str, Any], u_num: int, l_num: int) -> FishPose:
    if "contour_chain" in d and "contour" not in d:  # the compact encoding (contour_to_chain)
        d = dict(d)
        try:
            d["contour"] = chain_to_contour(d.pop("contour_chain"), ndigits=6).tolist()
        except (ValueError, TypeError) as exc:
            raise w.error(place, f"contour_chain: {exc}") from None
    missing = [k for k in _POSE_KEYS if k not in d]
    if missing:
        raise w.error(place, f"tracked frame is missing {', '.join(missing)}")
    extra = sorted(
        set(d) - set(_POSE_KEYS) - set(_OPTIONAL_POSE_KEYS) - set(_UNTRACKED_KEYS)
        - set(_OPTIONAL_FRAME_KEYS)
    )
    if extra:
        raise w.error(place, f"unknown field {', '.join(extra)}")
    kw: dict[str, Any] = {name: w.points(place, name, d[name], rows=None) for name in POINT_NAMES}
    m = w.points(place, "m_dir", d["m_dir"], rows=None)
    norm = float(np.hypot(*m))
    if abs(norm - 1.0) > _UNIT_TOL:
        raise w.error(place, f"m_dir: expected a unit vector, got length {norm:.6g}")
    kw["m_dir"] = m
    kw["up_axis"] = w.points(place, "up_axis", d["up_axis"], rows=u_num, rows_from="u_num")
    kw["low_axis"] = w.points(place, "low_axis", d["low_axis"], rows=l_num, rows_from="l_num")
    kw["contour"] = w.points(place, "contour", d["contour"], rows=0, min_rows=3)
    for name in _OPTIONAL_POSE_KEYS:
        if name in d:
            kw[name] = w.points(place, name, d[name], rows=0, min_rows=2)
    try:
        return FishPose(**kw)
    except ValueError as exc:  # FishPose's own checks; should not trigger after ours
        raise w.error(place, " ".join(str(exc).split())) from None


def motion_from_dict(doc: Any, *, path: str = "<motion>") -> Motion:
    """Validate the motion-file layout (already parsed JSON) and build a :class:`Motion`.

    ``path`` only names the input in error messages.

    Raises
    ------
    FormatError
        One line: the path, the frame (``frames[k] (index i)``), the field, what was
        expected and what was found.
    """
    w = _Where(path)
    if not isinstance(doc, dict):
        raise w.error("", f"expected a JSON object at the top, got {_type_name(doc)}")
    if doc.get("format") != FORMAT:
        got = _short(doc.get("format"))
        raise w.error("", f"not a fishmocap motion file: format: expected {FORMAT!r}, got {got}")
    version = doc.get("version")
    if isinstance(version, int) and not isinstance(version, bool) and version > VERSION:
        raise w.error("", f"version {version} is newer than this fishmocap reads (up to {VERSION})")
    if version != VERSION or isinstance(version, bool):
        raise w.expect("", "version", str(VERSION), version)
    missing = [k for k in _TOP_KEYS if k not in doc]
    if missing:
        raise w.error("", f"missing {', '.join(missing)}")
    extra = sorted(set(doc) - set(_TOP_KEYS))
    if extra:
        raise w.error("", f"unknown top-level field {', '.join(extra)}")

    src = doc["source"]
    if not isinstance(src, dict):
        raise w.expect("source", "source", "an object", src)
    missing = [k for k in _SOURCE_KEYS if k not in src]
    if missing:
        raise w.error("source", f"missing {', '.join(missing)}")
    if not isinstance(src["path"], str):
        raise w.expect("source", "path", "a string", src["path"])
    source = SourceInfo(
        path=src["path"],
        width=w.integer("source", "width", src["width"], minimum=1),
        height=w.integer("source", "height", src["height"], minimum=1),
        fps=_fps(w, src["fps"]),
        frame_count=w.integer("source", "frame_count", src["frame_count"], minimum=0),
    )

    params = doc["params"]
    if not isinstance(params, dict):
        raise w.expect("params", "params", "an object", params)
    for key in ("u_num", "l_num"):
        if key not in params:
            raise w.error("params", f"missing {key}")
        w.integer("params", key, params[key], minimum=1)
    if "harmonics" in params:
        w.integer("params", "harmonics", params["harmonics"], minimum=1)
    if "background" in params and not isinstance(params["background"], str):
        raise w.expect("params", "background", "a string", params["background"])
    u_num, l_num = int(params["u_num"]), int(params["l_num"])

    raw_frames = doc["frames"]
    if not isinstance(raw_frames, list):
        raise w.expect("", "frames", "a list", raw_frames)
    frames: list[MotionFrame] = []
    prev_index, prev_time = -1, -math.inf
    for k, d in enumerate(raw_frames):
        place = f"frames[{k}]"
        if not isinstance(d, dict):
            raise w.expect(place, "frame", "an object", d)
        for key in _UNTRACKED_KEYS:
            if key not in d:
                raise w.error(place, f"missing {key}")
        index = w.integer(place, "index", d["index"], minimum=0)
        place = f"frames[{k}] (index {index})"
        if index <= prev_index:
            raise w.error(
                place, f"index: expected increasing indices (> {prev_index}), got {index}"
            )
        t = w.number(place, "time", d["time"])
        if t < prev_time:
            raise w.error(place, f"time: expected >= the previous frame's {prev_time:g}, got {t:g}")
        tracked = d["tracked"]
        if not isinstance(tracked, bool):
            raise w.expect(place, "tracked", "true or false", tracked)
        confidence = None
        if "confidence" in d:
            confidence = w.number(place, "confidence", d["confidence"])
            if not 0.0 <= confidence <= 1.0:
                raise w.expect(place, "confidence", "a number in [0, 1]", d["confidence"])
        if tracked:
            pose: FishPose | None = _pose(w, place, d, u_num, l_num)
        else:
            extra = sorted(set(d) - set(_UNTRACKED_KEYS) - set(_OPTIONAL_FRAME_KEYS))
            if extra:
                raise w.error(place, f"untracked frame has pose fields ({', '.join(extra)})")
            pose = None
            if confidence not in (None, 0.0):
                raise w.expect(place, "confidence", "0 for an untracked frame", d["confidence"])
        frames.append(MotionFrame(index=index, time=t, pose=pose, confidence=confidence))
        prev_index, prev_time = index, t
    return Motion(source=source, params=dict(params), frames=frames)


def load_motion(path: str | os.PathLike[str]) -> Motion:
    """Read and validate a motion file (plain or gzip-compressed JSON).

    Raises
    ------
    FormatError
        Missing/unreadable file, truncated or invalid JSON, wrong format or version,
        or any field of the wrong type, shape (e.g. ``up_axis`` length != ``u_num``)
        or value (non-finite numbers, indices not increasing). One line naming the
        path, the frame and the field.
    """
    p = os.fspath(path)
    text = _read_text(p)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        hint = (
            ""
            if text.rstrip().endswith("}")
            else "; the file is truncated (it does not end with '}')"
        )
        raise FormatError(
            f"{p}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg}){hint}"
        ) from None
    except RecursionError:
        raise FormatError(f"{p}: not a motion file (JSON nested too deeply)") from None
    return motion_from_dict(doc, path=p)
