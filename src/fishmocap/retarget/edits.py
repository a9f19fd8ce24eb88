"""User edits of a retargeted animation (§I: "users edit the retargeted frames").

An edit is a key at one source frame that moves one named control point; its effect
fades into the neighbouring frames with a raised-cosine (or linear) falloff over
``span`` source frames on each side, and is exactly zero outside. The offset is kept in
the fish's *local* frame (relative to its heading), so it turns with the fish.

Two spaces:

* ``"capture"`` — a captured point (``MotionFrame.pose``), source pixels: moves the point
  before retargeting, so the model follows through Alg. 2–3 with exact bone lengths;
* ``"model"`` — an explicit-model control point E.C, world units (source px × scale_k):
  moved as an MLS target override after Alg. 3 (may change bone lengths, by design).

JSON layout (``"format": "fishmocap.edits"``)::

    {"format": "fishmocap.edits", "version": 1,
     "edits": [{"frame": 12, "point": "l_fin", "target": [431.5, 220.0],
                "space": "capture", "span": 6, "falloff": "cosine"}]}
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._atomic import write_text_atomic
from ..errors import FormatError
from ..motion import POINT_NAMES, FishPose, Motion, MotionFrame

__all__ = [
    "PoseEdit",
    "apply_capture_edits",
    "coerce_edits",
    "edit_weight",
    "edits_from_dict",
    "edits_to_dict",
    "load_edits",
    "save_edits",
]

_AXIS = re.compile(r"^(up_axis|low_axis)\[(\d+)\]$")
_SPACES = ("capture", "model")
_FALLOFFS = ("cosine", "linear")


def _valid_point(name: str) -> bool:
    return name in POINT_NAMES or _AXIS.match(name) is not None


@dataclass(frozen=True)
class PoseEdit:
    """One user edit: at source frame ``frame`` move control point ``point`` to ``target``.

    Attributes
    ----------
    frame : float
        Key frame, ``MotionFrame.index`` units (fractional allowed for output frames).
    point : str
        Motion-file name: ``center``, ``head``, ``tail``, ``l_fin``, ``r_fin``, ``jun_tl``,
        ``jun_tr``, ``jun_bl``, ``jun_br``, ``up_axis[i]``, ``low_axis[i]``.
    target : (float, float)
        Where the point goes at the key frame: source px (``capture``) or world units (``model``).
    space : {"capture", "model"}
    span : float
        Frames on each side over which the edit fades out (0 = the key frame only).
    falloff : {"cosine", "linear"}
        Weight at distance d < span: ``(1 + cos(π d / span)) / 2`` or ``1 - d / span``.
    """

    frame: float
    point: str
    target: tuple[float, float]
    space: Literal["capture", "model"] = "capture"
    span: float = 5.0
    falloff: Literal["cosine", "linear"] = "cosine"

    def __post_init__(self) -> None:
        if not np.isfinite(self.frame):
            raise FormatError(f"edit frame: expected a finite frame index, got {self.frame!r}")
        if not isinstance(self.point, str) or not _valid_point(self.point):
            raise FormatError(
                f"edit point: expected a control-point name such as 'l_fin' or 'up_axis[0]', "
                f"got {self.point!r}"
            )
        t = np.asarray(self.target, dtype=np.float64)
        if t.shape != (2,) or not np.all(np.isfinite(t)):
            raise FormatError(f"edit target: expected a finite [x, y] pair, got {self.target!r}")
        object.__setattr__(self, "target", (float(t[0]), float(t[1])))
        object.__setattr__(self, "frame", float(self.frame))
        if self.space not in _SPACES:
            raise FormatError(f"edit space: expected one of {_SPACES}, got {self.space!r}")
        if not (np.isfinite(self.span) and self.span >= 0):
            raise FormatError(f"edit span: expected a number of frames >= 0, got {self.span!r}")
        object.__setattr__(self, "span", float(self.span))
        if self.falloff not in _FALLOFFS:
            raise FormatError(f"edit falloff: expected one of {_FALLOFFS}, got {self.falloff!r}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "frame": self.frame,
            "point": self.point,
            "target": list(self.target),
            "space": self.space,
            "span": self.span,
            "falloff": self.falloff,
        }

    @classmethod
    def from_dict(cls, d: Any) -> PoseEdit:
        if not isinstance(d, dict):
            raise FormatError(f"edit: expected an object, got {type(d).__name__}")
        missing = [k for k in ("frame", "point", "target") if k not in d]
        if missing:
            raise FormatError(f"edit: missing {', '.join(missing)}")
        unknown = set(d) - {"frame", "point", "target", "space", "span", "falloff"}
        if unknown:
            raise FormatError(f"edit: unknown field(s) {', '.join(sorted(unknown))}")
        try:
            return cls(
                frame=float(d["frame"]),
                point=d["point"],
                target=tuple(d["target"]),  # type: ignore[arg-type]
                space=d.get("space", "capture"),
                span=float(d.get("span", 5.0)),
                falloff=d.get("falloff", "cosine"),
            )
        except (TypeError, ValueError) as exc:
            if isinstance(exc, FormatError):
                raise
            raise FormatError(f"edit: bad value ({exc})") from None


def edit_weight(edit: PoseEdit, frame: float | np.ndarray) -> float | np.ndarray:
    """The blend weight of ``edit`` at (fractional) source frame(s): 1 at the key, 0 beyond span."""
    d = np.abs(np.asarray(frame, dtype=np.float64) - edit.frame)
    if edit.span == 0.0:
        w = (d < 1e-9).astype(np.float64)
    elif edit.falloff == "cosine":
        w = np.where(d < edit.span, 0.5 * (1.0 + np.cos(np.pi * np.minimum(d / edit.span, 1.0))), 0.0)
    else:
        w = np.clip(1.0 - d / edit.span, 0.0, 1.0)
    return float(w) if np.ndim(w) == 0 else w


def coerce_edits(edits: Iterable[Any]) -> list[PoseEdit]:
    """Accept :class:`PoseEdit` objects or their dicts; validate each once."""
    return [e if isinstance(e, PoseEdit) else PoseEdit.from_dict(e) for e in edits]


def _get_point(pose: FishPose, name: str) -> np.ndarray:
    m = _AXIS.match(name)
    if m is None:
        return pose.point(name)
    arr = getattr(pose, m.group(1))
    i = int(m.group(2))
    if i >= len(arr):
        raise FormatError(f"edit point {name!r}: the pose has only {len(arr)} {m.group(1)} samples")
    return arr[i]


def _set_points(pose: FishPose, moved: dict[str, np.ndarray]) -> FishPose:
    kw: dict[str, Any] = {}
    axes: dict[str, np.ndarray] = {}
    for name, p in moved.items():
        m = _AXIS.match(name)
        if m is None:
            kw[name] = p
        else:
            arr = axes.setdefault(m.group(1), getattr(pose, m.group(1)).copy())
            arr[int(m.group(2))] = p
    kw.update(axes)
    return pose.with_points(**kw)


def _rot(m_dir: np.ndarray) -> np.ndarray:
    c, s = m_dir
    return np.array([[c, -s], [s, c]])


def apply_capture_edits(motion: Motion, edits: Sequence[PoseEdit]) -> Motion:
    """A new motion with every ``space="capture"`` edit applied (pure; input untouched).

    At each tracked frame f within an edit's span, the point moves by
    ``w(f) · R(f) R(key)ᵀ (target − p(key))``: the key-frame offset, expressed in the fish's
    local frame (R = rotation of its ``m_dir``) and blended by :func:`edit_weight`.

    Raises
    ------
    FormatError
        An edit's key frame is not a tracked frame of the motion, or names a missing sample.
    """
    cap = [e for e in edits if e.space == "capture"]
    if not cap:
        return motion
    by_index = {f.index: i for i, f in enumerate(motion.frames)}
    offsets: dict[int, dict[str, np.ndarray]] = {}
    for e in cap:
        key = by_index.get(int(round(e.frame)))
        if key is None or abs(e.frame - round(e.frame)) > 1e-9 or motion.frames[key].pose is None:
            raise FormatError(
                f"edit at frame {e.frame:g}: capture-space edits need a tracked source frame as key"
            )
        kp = motion.frames[key].pose
        assert kp is not None  # checked just above
        d_local = (np.asarray(e.target) - _get_point(kp, e.point)) @ _rot(kp.m_dir)
        for i, f in enumerate(motion.frames):
            if f.pose is None:
                continue
            w = edit_weight(e, f.index)
            if w > 0.0:
                acc = offsets.setdefault(i, {})
                acc[e.point] = acc.get(e.point, 0.0) + w * (_rot(f.pose.m_dir) @ d_local)
    frames = list(motion.frames)
    for i, moved in offsets.items():
        f = frames[i]
        assert f.pose is not None  # only tracked frames got offsets
        new = {n: _get_point(f.pose, n) + d for n, d in moved.items()}
        frames[i] = MotionFrame(index=f.index, time=f.time, pose=_set_points(f.pose, new))
    return Motion(source=motion.source, params=dict(motion.params), frames=frames)


def edits_to_dict(edits: Sequence[PoseEdit]) -> dict[str, Any]:
    """The JSON-ready layout (see module doc)."""
    return {"format": "fishmocap.edits", "version": 1, "edits": [e.to_dict() for e in edits]}


def edits_from_dict(data: Any) -> list[PoseEdit]:
    """Parse :func:`edits_to_dict`'s layout (or a bare list of edit objects)."""
    if isinstance(data, list):
        return coerce_edits(data)
    if not isinstance(data, dict) or data.get("format") != "fishmocap.edits":
        raise FormatError('edits: expected an object with "format": "fishmocap.edits"')
    if data.get("version") != 1:
        raise FormatError(f"edits: unsupported version {data.get('version')!r}, expected 1")
    items = data.get("edits")
    if not isinstance(items, list):
        raise FormatError('edits: expected an "edits" list')
    return coerce_edits(items)


def save_edits(edits: Sequence[PoseEdit], path: str | os.PathLike[str]) -> None:
    """Write the edits as JSON, atomically."""
    write_text_atomic(path, json.dumps(edits_to_dict(edits), indent=1))


def load_edits(path: str | os.PathLike[str]) -> list[PoseEdit]:
    """Read an edits JSON file; raises :class:`~fishmocap.errors.FormatError` when malformed."""
    try:
        text = open(path, encoding="utf-8").read()  # noqa: SIM115
    except FileNotFoundError:
        raise FileNotFoundError(f"edits file not found: {path}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"edits file {path}: not valid JSON ({exc.msg})") from None
    return edits_from_dict(data)
