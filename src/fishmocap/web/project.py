"""An editor project: a folder with a source video, its motion, target models and edits.

Layout
------
::

    PROJECT/
      project.json          which files are what, and the retargeting options
      <video>               the source video (or an image folder)
      <name>.motion.json    the captured motion (``fishmocap capture``)
      <model>.fishmodel     one or more target models (``fishmocap model``)
      edits.json            the edits (format of :mod:`fishmocap.retarget.edits`)
      .editor/              undo/redo history and the session (see :mod:`.store`)
      exports/              what the editor's Export buttons write

``project.json`` is optional: without it the folder is searched (one ``*.motion.json``,
every ``*.fishmodel``, the video the motion names or the one video file). Every name
that comes from a request is checked against the folder: nothing outside it is read or
written.

The project only uses the package's public API: ``io``, ``retarget``, ``render`` and
``workflows`` (the very functions ``fishmocap retarget`` runs, so an export here is the
same result as that command with these edits).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import write_bytes_atomic, write_text_atomic
from ..animation import Animation
from ..capture.pipeline import CaptureParams
from ..errors import FormatError
from ..io.modelfile import load_model, save_model
from ..io.motionfile import load_motion
from ..model import TargetModel
from ..motion import POINT_NAMES, FishPose, Motion
from ..render.overlay import draw_overlay
from ..retarget import edits as edits_mod
from ..retarget.params import RetargetError, RetargetParams
from ..retarget.twolevel import Retargeter, first_tracked_pose, retarget_motion
from ..target.build import build_model
from ..workflows import capture_to_files, model_to_files, retarget_to_file
from .errors import PathRefused, ProjectError
from .frames import FrameCache, blank_frame, check_picture_size, encode_jpeg, encode_png
from .store import EditStore, SessionStore

PathLike = str | os.PathLike[str]

PROJECT_FILE = "project.json"
EDITS_FILE = "edits.json"
STATE_DIR = ".editor"
EXPORT_DIR = "exports"
MODEL_SUFFIX = ".fishmodel"
MOTION_SUFFIX = ".motion.json"
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
EXPORT_FORMATS = ("mp4", "gif", "glb", "json")

#: What a name from a request may look like: one path component, no leading dot.
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}$")

#: The export's background (``fishmocap retarget --background``), also in project.json's
#: ``retarget`` block beside the :class:`RetargetParams` fields.
DEFAULT_BACKGROUND = "white"


def safe_name(name: str, what: str = "name") -> str:
    """Check a file name from a request: one path component, no traversal, no dot-file."""
    if not isinstance(name, str) or not _SAFE_NAME.match(name) or ".." in name:
        raise PathRefused(f"{what} {name!r}: expected a plain file name inside the project")
    return name


def inside(root: Path, path: Path) -> Path:
    """``path`` resolved, checked to lie inside ``root`` (symlinks followed)."""
    resolved = path.resolve()
    if resolved != root and root not in resolved.parents:
        raise PathRefused(f"{path}: outside the project folder {root}")
    return resolved


# -- layout ------------------------------------------------------------------------------
@dataclass
class Layout:
    """Where a project's files are (all inside ``root``)."""

    root: Path
    motion: Path
    models: dict[str, Path]
    video: Path | None
    retarget: RetargetParams = field(default_factory=RetargetParams)
    background: str = DEFAULT_BACKGROUND

    def retarget_json(self) -> dict[str, Any]:
        """project.json's ``retarget`` block: every RetargetParams field, and the background."""
        return {**self.retarget.to_dict(), "background": self.background}

    def to_json(self) -> dict[str, Any]:
        rel = lambda p: p.relative_to(self.root).as_posix()  # noqa: E731
        return {
            "format": "fishmocap.project",
            "version": 1,
            "video": rel(self.video) if self.video else None,
            "motion": rel(self.motion),
            "models": {k: rel(v) for k, v in self.models.items()},
            "retarget": self.retarget_json(),
        }


def _check_retarget(opts: Any, where: str) -> tuple[RetargetParams, str]:
    """project.json's ``retarget`` block → (RetargetParams, background); FormatError if bad."""
    if not isinstance(opts, dict):
        raise FormatError(f"{where}: 'retarget' must be an object, got {type(opts).__name__}")
    rest = dict(opts)
    background = rest.pop("background", DEFAULT_BACKGROUND)
    if not isinstance(background, str) or not background:
        raise FormatError(
            f"{where}: retarget.background: expected a colour name, #rrggbb, a picture or 'video', "
            f"got {background!r}"
        )
    try:
        return RetargetParams.from_dict(rest), background
    except RetargetError as exc:
        raise FormatError(f"{where}: retarget.{exc}") from None


def read_layout(root: PathLike) -> Layout:
    """Find a project's files: from ``project.json`` when present, else by searching."""
    root_p = Path(root).resolve()
    if not root_p.is_dir():
        raise ProjectError(f"project folder not found: {root}")
    pj = root_p / PROJECT_FILE
    if pj.exists():
        try:
            doc = json.loads(pj.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise FormatError(f"{pj}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
        if not isinstance(doc, dict) or "motion" not in doc:
            raise FormatError(f"{pj}: expected an object with 'motion', 'models' and 'video'")

        def rel(value: Any, what: str) -> Path:
            if not isinstance(value, str) or not value:
                raise FormatError(f"{pj}: {what} must be a file name, got {value!r}")
            p = inside(root_p, root_p / value)
            if not p.exists():
                raise ProjectError(f"{pj}: {what} {value!r} does not exist")
            return p

        models_doc = doc.get("models") or {}
        if not isinstance(models_doc, dict):
            raise FormatError(f"{pj}: 'models' must map names to files")
        models = {safe_name(k, "model name"): rel(v, f"model {k!r}") for k, v in models_doc.items()}
        video = rel(doc["video"], "video") if doc.get("video") else None
        retarget, background = _check_retarget(doc.get("retarget", {}), str(pj))
        return Layout(root_p, rel(doc["motion"], "motion"), models, video, retarget, background)
    motions = sorted(root_p.glob(f"*{MOTION_SUFFIX}"))
    motions = [m for m in motions if ".truth." not in m.name] or motions
    if not motions:
        raise ProjectError(
            f"project {root}: no {PROJECT_FILE} and no *{MOTION_SUFFIX}; "
            "create one with `fishmocap edit DIR --video V --picture P`"
        )
    if len(motions) > 1:
        raise ProjectError(
            f"project {root}: several motion files ({', '.join(m.name for m in motions)}); "
            f"name one in {PROJECT_FILE}"
        )
    models = {p.name[: -len(MODEL_SUFFIX)]: p for p in sorted(root_p.glob(f"*{MODEL_SUFFIX}"))}
    videos = [p for p in sorted(root_p.iterdir()) if p.suffix.lower() in VIDEO_SUFFIXES]
    return Layout(root_p, motions[0], models, videos[0] if len(videos) == 1 else None)


def create_project(
    root: PathLike,
    video: PathLike,
    picture: PathLike,
    *,
    progress: bool = True,
    say: Callable[[str], None] = print,
) -> Layout:
    """Make a project from a video and a picture (or 3D mesh): capture, build the model.

    The video and picture are copied into the folder (the project is self-contained).
    """

    root_p = Path(root)
    video_p, picture_p = Path(video), Path(picture)
    if not video_p.exists():
        raise FileNotFoundError(f"video not found: {video}")
    if not picture_p.is_file():
        raise FileNotFoundError(f"picture or mesh not found: {picture}")
    root_p.mkdir(parents=True, exist_ok=True)
    root_p = root_p.resolve()
    vid_dst = root_p / video_p.name
    if video_p.resolve() != vid_dst:
        if video_p.is_dir():
            shutil.copytree(video_p, vid_dst, dirs_exist_ok=True)
        else:
            shutil.copy2(video_p, vid_dst)
    pic_dst = root_p / picture_p.name
    if picture_p.resolve() != pic_dst:
        shutil.copy2(picture_p, pic_dst)
    stem = re.sub(r"[^A-Za-z0-9_.\-]", "_", video_p.stem) or "video"
    motion_path = root_p / f"{stem}{MOTION_SUFFIX}"
    say(f"[1/2] capturing the fish's motion from {video_p.name} …")
    summary = capture_to_files(vid_dst, CaptureParams(), motion_path, progress=progress)
    say(f"      tracked {summary.n_tracked}/{summary.n_frames} frames")
    if not summary.n_tracked:
        raise ProjectError(f"video {video}: the fish was not tracked in any frame")
    mname = re.sub(r"[^A-Za-z0-9_.\-]", "_", picture_p.stem).lstrip(".") or "model"
    model_path = root_p / f"{mname}{MODEL_SUFFIX}"
    say(f"[2/2] building the target model from {picture_p.name} …")
    model = model_to_files(pic_dst, model_path)
    say(f"      {model.n_vertices} vertices, {model.n_triangles} triangles")
    layout = Layout(root_p, motion_path, {mname: model_path}, vid_dst)
    write_text_atomic(root_p / PROJECT_FILE, json.dumps(layout.to_json(), indent=1) + "\n")
    return layout


# -- edits in the store ------------------------------------------------------------------
def validate_edit(raw: Any) -> dict[str, Any]:
    """One edit from JSON → the normalised JSON dict of :class:`~fishmocap.retarget.edits.PoseEdit`."""
    if not isinstance(raw, dict):
        raise ValueError(f"expected an edit object, got {type(raw).__name__}")
    clean = {k: v for k, v in raw.items() if k != "id"}
    return edits_mod.PoseEdit.from_dict(clean).to_dict()


def dump_edits(edits: list[dict[str, Any]]) -> Any:
    """The edit list → the ``fishmocap.edits`` JSON document (what ``--edits`` reads)."""
    # the store's edits are validate_edit's output already (PoseEdit.to_dict()): no need
    # to parse them all again on every write
    return {"format": "fishmocap.edits", "version": 1, "edits": edits}


def load_edits_doc(doc: Any) -> list[Any]:
    return [e.to_dict() for e in edits_mod.edits_from_dict(doc)]


def edit_objects(edits: list[dict[str, Any]]) -> list[Any]:
    return list(edits_mod.coerce_edits(edits))


# -- motion curves -----------------------------------------------------------------------
def motion_curves(motion: Motion) -> dict[str, list[float | None]]:
    """Tail angle (deg), heading (deg) and speed (source px / s) per source frame.

    * heading: direction of ``m_dir`` measured counter-clockwise as seen on screen
      (0° = right, 90° = up), unwrapped so a turn reads as a smooth curve;
    * tail angle: signed angle from the body's backward axis (−``m_dir``) to
      ``tail − center`` (positive = tail bent counter-clockwise on screen);
    * speed: centre displacement between consecutive tracked frames × fps.

    Untracked frames are ``None`` (the plots leave gaps).
    """
    n = len(motion.frames)
    heading = np.full(n, np.nan)
    tail = np.full(n, np.nan)
    speed = np.full(n, np.nan)
    centers = np.full((n, 2), np.nan)
    times = np.array([f.time for f in motion.frames], dtype=np.float64)
    for i, fr in enumerate(motion.frames):
        p = fr.pose
        if p is None:
            continue
        heading[i] = math.degrees(math.atan2(-p.m_dir[1], p.m_dir[0]))
        back = -p.m_dir
        t = p.tail - p.center
        cross = back[0] * (-t[1]) - (-back[1]) * t[0]  # screen y is down: flip y
        dot = back[0] * t[0] + back[1] * t[1]
        tail[i] = math.degrees(math.atan2(cross, dot))
        centers[i] = p.center
    ok = ~np.isnan(heading)
    if ok.any():
        heading[ok] = np.degrees(np.unwrap(np.radians(heading[ok])))
    for i in range(1, n):
        if ok[i] and ok[i - 1] and times[i] > times[i - 1]:
            speed[i] = float(np.linalg.norm(centers[i] - centers[i - 1]) / (times[i] - times[i - 1]))

    def out(a: np.ndarray) -> list[float | None]:
        return [None if not np.isfinite(v) else round(float(v), 3) for v in a]

    return {"time": out(times), "tail_angle": out(tail), "heading": out(heading), "speed": out(speed)}


#: Exports run on one long-lived thread per process: the renderer's offscreen GL context
#: is current only in the thread that made it, and every HTTP request has its own thread.
_EXPORT_POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fishmocap-export")


# -- the project -------------------------------------------------------------------------
def _control_names(pose: Any) -> list[str]:
    names = list(POINT_NAMES)
    names += [f"up_axis[{i}]" for i in range(pose.u_num)]
    names += [f"low_axis[{i}]" for i in range(pose.l_num)]
    return names


def pose_points(pose: Any) -> dict[str, list[float]]:
    """Every named control point of a pose (motion-file names), for the page's handles."""
    out: dict[str, list[float]] = {}
    for n in POINT_NAMES:
        out[n] = [round(float(v), 3) for v in getattr(pose, n)]
    for i, p in enumerate(pose.up_axis):
        out[f"up_axis[{i}]"] = [round(float(v), 3) for v in p]
    for i, p in enumerate(pose.low_axis):
        out[f"low_axis[{i}]"] = [round(float(v), 3) for v in p]
    return out


class Project:
    """The editor's model: loads a project folder, holds edits, answers the API.

    Thread-safe: the HTTP server calls it from one thread per request.
    """

    def __init__(self, root: PathLike, *, video: PathLike | None = None) -> None:
        self.layout = read_layout(root)
        self.root = self.layout.root
        if not self.layout.models:
            raise ProjectError(f"project {self.root}: no target model (*{MODEL_SUFFIX})")
        self.motion: Motion = load_motion(self.layout.motion)
        if not self.motion.frames:
            raise ProjectError(f"{self.layout.motion}: the motion has no frames")
        if not self.motion.tracked_frames:
            raise ProjectError(f"{self.layout.motion}: the fish is tracked in no frame")
        self.models: dict[str, TargetModel] = {
            name: load_model(path) for name, path in self.layout.models.items()
        }
        (self.root / STATE_DIR).mkdir(exist_ok=True)
        self.edits = EditStore(
            self.root / EDITS_FILE,
            self.root / STATE_DIR / "history.log",
            validate=validate_edit,
            dump=dump_edits,
            load=load_edits_doc,
        )
        self.session = SessionStore(self.root / STATE_DIR / "session.json")
        self._lock = threading.RLock()
        self._anims: dict[str, tuple[int, Any]] = {}
        self._anim_locks: dict[str, threading.Lock] = {n: threading.Lock() for n in self.models}
        self._retargeters: dict[str, tuple[tuple[float, int | None], Retargeter]] = {}
        self._edited_motion: tuple[int, Motion] | None = None
        self._overlay_cache: OrderedDict[tuple[int, int], bytes] = OrderedDict()
        self._curves: tuple[int, dict[str, Any]] | None = None
        src = self.motion.source
        video_spec: str | None = None
        if video is not None:
            video_spec = str(video)
        elif self.layout.video is not None:
            video_spec = str(self.layout.video)
        elif src.path and Path(src.path).exists():
            video_spec = src.path
        self.video_spec = video_spec
        self.frames = FrameCache(video_spec, len(self.motion.frames), (src.width, src.height))

    # -- basic facts ---------------------------------------------------------------------
    @property
    def first_pose(self) -> FishPose:
        """The first tracked frame's pose (the project has one: checked when it opens)."""
        pose = self.motion.tracked_frames[0].pose
        assert pose is not None  # tracked_frames holds the frames with a pose
        return pose

    @property
    def n_frames(self) -> int:
        return len(self.motion.frames)

    def model(self, name: str) -> TargetModel:
        if name not in self.models:
            raise KeyError(f"no model named {name!r}; the project has {sorted(self.models)}")
        return self.models[name]

    def check_frame(self, index: int) -> int:
        if not 0 <= index < self.n_frames:
            raise KeyError(f"frame {index}: out of range 0..{self.n_frames - 1}")
        return index

    def info(self) -> dict[str, Any]:
        src = self.motion.source
        first = self.first_pose
        return {
            "name": self.root.name,
            "source": {
                "path": Path(src.path).name if src.path else None,
                "width": src.width,
                "height": src.height,
                "fps": src.fps,
                "frame_count": self.n_frames,
                "has_video": self.video_spec is not None,
            },
            "motion": self.layout.motion.name,
            "models": {
                n: {
                    "kind": m.kind,
                    "vertices": m.n_vertices,
                    "triangles": m.n_triangles,
                    "is_3d": m.is_3d,
                    "textured": m.texture is not None,
                }
                for n, m in self.models.items()
            },
            "control_points": _control_names(first),
            "retarget": self.layout.retarget_json(),
            "export_formats": list(EXPORT_FORMATS),
            "session": self.session.get(),
        }

    # -- motion with the captured-point edits -------------------------------------------
    def edited_motion(self) -> Motion:
        """The motion with the source-space edits blended in (what the overlay shows)."""
        with self._lock:
            v = self.edits.version
            if self._edited_motion is None or self._edited_motion[0] != v:
                m = edits_mod.apply_capture_edits(self.motion, edit_objects(self.edits.list()))
                self._edited_motion = (v, m)
            return self._edited_motion[1]

    def motion_json(self) -> dict[str, Any]:
        with self._lock:
            v = self.edits.version
            if self._curves is None or self._curves[0] != v:
                m = self.edited_motion()
                frames = [
                    {
                        "index": f.index,
                        "time": round(f.time, 6),
                        "tracked": f.pose is not None,
                        "points": pose_points(f.pose) if f.pose is not None else None,
                    }
                    for f in m.frames
                ]
                self._curves = (
                    v,
                    {"fps": m.source.fps, "frames": frames, "curves": motion_curves(m), "edits_version": v},
                )
            return self._curves[1]

    def frame_jpeg(self, index: int, *, overlay: bool = True) -> bytes:
        """Source frame ``index`` as JPEG, with the capture overlay (paper Fig. 2)."""
        self.check_frame(index)
        if not overlay:
            data = self.frames.jpeg(index)
            if data is not None:
                return data
            return encode_jpeg(blank_frame(self.frames.size))
        key = (index, self.edits.version)
        with self._lock:
            if key in self._overlay_cache:
                self._overlay_cache.move_to_end(key)
                return self._overlay_cache[key]
        img = self.frames.rgb(index)
        if img is None:
            img = blank_frame(self.frames.size)
        pose = self.edited_motion().frames[index].pose
        data = encode_jpeg(draw_overlay(img, pose))
        with self._lock:
            self._overlay_cache[key] = data
            while len(self._overlay_cache) > 64:
                self._overlay_cache.popitem(last=False)
        return data

    # -- model ---------------------------------------------------------------------------
    def model_json(self, name: str) -> dict[str, Any]:
        m = self.model(name)
        rest = pose_points(m.rest)
        return {
            "name": name,
            "kind": m.kind,
            "is_3d": m.is_3d,
            "dims": int(m.vertices.shape[1]),
            "vertices": np.round(m.vertices, 4).ravel().tolist(),
            "triangles": m.triangles.ravel().tolist(),
            "uvs": None if m.uvs is None else np.round(m.uvs, 6).ravel().tolist(),
            "colors": None if m.colors is None else np.asarray(m.colors, np.uint8).ravel().tolist(),
            "textured": m.texture is not None,
            "rest": rest,
        }

    def texture_png(self, name: str) -> bytes:
        m = self.model(name)
        if m.texture is None:
            raise KeyError(f"model {name!r} has no texture")
        return encode_png(np.ascontiguousarray(m.texture))

    # -- retargeting ---------------------------------------------------------------------
    def animation(self, name: str) -> Animation:
        """The whole retargeted animation with the current edits (cached per edit version)."""
        model = self.model(name)
        with self._anim_locks[name]:
            v = self.edits.version
            cached = self._anims.get(name)
            if cached is not None and cached[0] == v:
                return cached[1]
            edits = edit_objects(self.edits.list())
            p = self.layout.retarget
            anim = retarget_motion(self.motion, model, p, edits=edits or None, progress=False)
            self._anims[name] = (v, anim)
            return anim

    def _output_index(self, anim: Any, frame: int) -> int:
        si = np.asarray(anim.source_index, dtype=np.float64)
        return int(np.argmin(np.abs(si - frame)))

    def vertices_json(self, name: str, frame: int) -> dict[str, Any]:
        """The retargeted model at source frame ``frame`` (edits applied), world units."""
        self.check_frame(frame)
        anim = self.animation(name)
        j = self._output_index(anim, frame)
        return self._pack(
            anim.vertices[j],
            {k: v[j] for k, v in anim.controls.items()},
            frame=frame,
            tracked=bool(anim.tracked[j]),
            anim=anim,
        )

    def _pack(
        self, verts: np.ndarray, controls: dict[str, Any], *, frame: int, tracked: bool, anim: Any
    ) -> dict[str, Any]:
        return {
            "frame": frame,
            "tracked": tracked,
            "dims": int(verts.shape[1]),
            "vertices": np.round(np.asarray(verts, np.float64), 3).ravel().tolist(),
            "controls": {k: [round(float(c), 3) for c in v] for k, v in controls.items()},
            "world_size": [float(anim.world_size[0]), float(anim.world_size[1])],
            "edits_version": self.edits.version,
        }

    def _retargeter(self, name: str, anim: Animation) -> Retargeter:
        """A Retargeter with the project's options and the animation's Eq. 11 ``init_len``
        (so the same ``scale_k``); ``angles='relative'``: the same reference frame."""
        p = self.layout.retarget
        init_len = float(anim.meta["init_len"])
        key = (init_len, self.edits.version if p.angles == "relative" else None)
        with self._lock:
            cached = self._retargeters.get(name)
            if cached is None or cached[0] != key:
                ref = first_tracked_pose(self.edited_motion(), p.first_frame)
                rt = Retargeter.from_params(self.model(name), p, init_len=init_len, reference=ref)
                cached = (key, rt)
                self._retargeters[name] = cached
            return cached[1]

    def check_edit(self, raw: Any) -> None:
        """Check an edit against this project (frame range, tracked key, point names)."""
        if not isinstance(raw, dict):
            return  # the store's validation says what is wrong
        for key in ("frame", "span"):
            v = raw.get(key)
            if key in raw and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise ValueError(f"edit {key}: expected a number, got {v!r}")
        src = self.motion.source
        size = max(int(src.width or 0), int(src.height or 0), 1)
        target = raw.get("target")
        if isinstance(target, list | tuple):
            if len(target) != 2 or any(isinstance(v, bool) or not isinstance(v, int | float) for v in target):
                raise ValueError(f"edit target: expected [x, y] numbers, got {target!r}")
            # capture space: source px, within a frame's size of the picture; model space:
            # world units (source px × k, Eq. 11) — anything beyond is a typo or an attack
            # that would overflow the renderer's integer pixels
            limit = size * (2 if raw.get("space", "capture") == "capture" else 100)
            if not all(math.isfinite(v) and abs(v) <= limit for v in target):
                raise ValueError(f"edit target {target!r}: expected coordinates within ±{limit}")
        span = raw.get("span")
        if isinstance(span, int | float) and not isinstance(span, bool) and span > self.n_frames:
            raise ValueError(f"edit span {span}: expected at most the {self.n_frames} frames of the motion")
        frame = raw.get("frame")
        if isinstance(frame, int | float) and not isinstance(frame, bool):
            if not 0 <= frame <= self.n_frames - 1:
                raise ValueError(f"edit frame {frame}: out of range 0..{self.n_frames - 1}")
            if raw.get("space", "capture") == "capture":
                if frame != int(frame) or self.motion.frames[int(frame)].pose is None:
                    raise ValueError(
                        f"edit frame {frame}: the fish is not tracked there, so no captured point "
                        "can be moved; edit the model instead"
                    )
        point = raw.get("point")
        names = _control_names(self.first_pose)
        if isinstance(point, str) and point not in names:
            raise ValueError(f"edit point {point!r}: not a control point of this motion ({', '.join(names)})")

    def preview(self, name: str, frame: int, point: str, position: Any, space: str) -> dict[str, Any]:
        """The model at ``frame`` with one control point dragged to ``position``.

        ``space='model'``: every control point of this frame's retargeted model is kept
        and the dragged one overridden (world units) — exactly the key frame the edit
        gives once saved (model edits act after smoothing). ``space='capture'``: the
        captured point (source px) moves; the frame's retargeted vertices change by
        the difference the move makes to the unsmoothed retargeting (the saved edit then
        goes through the smoothing filter with the rest of the motion).
        """
        self.check_frame(frame)
        pos = np.asarray(position, dtype=np.float64)
        if pos.shape != (2,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"position: expected a finite [x, y], got {position!r}")
        if space not in ("model", "capture"):
            raise ValueError(f"space: expected 'model' or 'capture', got {space!r}")
        anim = self.animation(name)
        rt = self._retargeter(name, anim)
        j = self._output_index(anim, frame)
        controls = {k: np.asarray(v[j], np.float64) for k, v in anim.controls.items()}
        if point not in controls:
            raise ValueError(f"point {point!r}: not a control point; expected one of {sorted(controls)}")
        pose = self.edited_motion().frames[frame].pose
        if space == "model":
            overrides = dict(controls)
            overrides[point] = pos
            verts, ctrl = rt.retarget_pose(pose or self.first_pose, overrides=overrides)
        else:
            if pose is None:
                raise ValueError(f"frame {frame}: the fish is not tracked here, no captured point to move")
            v0, c0 = rt.retarget_pose(pose)
            v1, c1 = rt.retarget_pose(_move_pose_point(pose, point, pos))
            verts = anim.vertices[j].astype(np.float64) + (v1 - v0)
            ctrl = {k: controls[k] + (c1[k] - c0[k]) for k in controls}
        return self._pack(np.asarray(verts), ctrl, frame=frame, tracked=True, anim=anim)

    # -- adding a model ------------------------------------------------------------------
    def add_model(self, name: str, data: bytes, *, progress: bool = False) -> dict[str, Any]:
        """Build a new target model from an uploaded picture (PNG, JPEG or WebP bytes).

        The picture is kept in the project as ``<name>.<ext>``, the model written as
        ``<name>.fishmodel`` and ``project.json`` updated; returns the model's facts.
        """
        safe_name(name, "model name")
        kinds = {b"\x89PNG\r\n\x1a\n": ".png", b"\xff\xd8\xff": ".jpg", b"RIFF": ".webp"}
        ext = next((e for magic, e in kinds.items() if data.startswith(magic)), None)
        if ext is None or (ext == ".webp" and data[8:12] != b"WEBP"):
            raise ValueError("upload: expected a PNG, JPEG or WebP picture")
        check_picture_size(data)
        with self._lock:
            if name in self.models:
                raise ValueError(f"model {name!r} already exists in the project")
            pic = inside(self.root, self.root / f"{name}{ext}")
            path = inside(self.root, self.root / f"{name}{MODEL_SUFFIX}")
            if pic.exists() or path.exists():
                raise ValueError(f"{pic.name} or {path.name} already exists in the project")
            write_bytes_atomic(pic, data)
            try:
                model = build_model(pic, progress=progress)
                first = self.first_pose
                if model.rest.u_num != first.u_num or model.rest.l_num != first.l_num:
                    raise ProjectError(
                        f"model {name!r}: its axis has {model.rest.u_num}/{model.rest.l_num} samples, "
                        f"the motion {first.u_num}/{first.l_num}"
                    )
                save_model(model, path)
            except BaseException:
                pic.unlink(missing_ok=True)
                raise
            self.layout.models[name] = path
            self.models[name] = model
            self._anim_locks[name] = threading.Lock()
            write_text_atomic(self.root / PROJECT_FILE, json.dumps(self.layout.to_json(), indent=1) + "\n")
        return self.info()["models"][name]

    # -- export --------------------------------------------------------------------------
    def export(self, name: str, fmt: str, *, progress: bool = False) -> Path:
        """Write ``exports/<model>.<fmt>`` exactly as ``fishmocap retarget`` would."""
        self.model(name)
        if fmt not in EXPORT_FORMATS:
            raise ValueError(f"format {fmt!r}: expected one of {', '.join(EXPORT_FORMATS)}")
        out_dir = self.root / EXPORT_DIR
        out_dir.mkdir(exist_ok=True)
        out = out_dir / f"{name}.{fmt}"
        r = self.layout.retarget
        if r.upright is None:
            r = r.replace(upright="rotate")  # as the editor shows and edits it
        bg = self.layout.background
        edits = edit_objects(self.edits.list())
        job = _EXPORT_POOL.submit(
            retarget_to_file,
            self.layout.motion,
            self.layout.models[name],
            out,
            r,
            background=bg,
            source=self.video_spec if bg == "video" else None,
            edits=edits or None,
            progress=progress,
            fit="none",  # the tank as the editor shows it, no follow camera
        )
        job.result()
        return out

    def export_path(self, filename: str) -> Path:
        safe_name(filename, "export file")
        p = inside(self.root, self.root / EXPORT_DIR / filename)
        if not p.is_file():
            raise KeyError(f"no export named {filename!r}")
        return p


def _move_pose_point(pose: Any, point: str, pos: np.ndarray) -> Any:
    m = re.match(r"^(up_axis|low_axis)\[(\d+)\]$", point)
    if m:
        arr = np.array(getattr(pose, m.group(1)))
        i = int(m.group(2))
        if not 0 <= i < len(arr):
            raise ValueError(f"point {point!r}: index out of range 0..{len(arr) - 1}")
        arr[i] = pos
        return pose.with_points(**{m.group(1): arr})
    if point not in POINT_NAMES:
        raise ValueError(f"point {point!r}: not a captured point name")
    return pose.with_points(**{point: pos})
