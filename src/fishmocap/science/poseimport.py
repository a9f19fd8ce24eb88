"""Poses from other trackers as a :class:`~fishmocap.motion.Motion`, so they drive a character.

A DeepLabCut (``.h5`` / ``.csv``), SLEAP (``.slp`` or analysis ``.h5``), movement
(``.nc``) or NWB/ndx-pose (``.nwb``) file is read by ``movement``
(``movement.io.load_dataset``, the successor of ``load_poses.from_file``; fishmocap's
own tidy CSV with pandas), its
keypoints are mapped onto the paper's Table I points, and each frame becomes a
:class:`~fishmocap.motion.FishPose`. The resulting motion is checked exactly as a motion
file is (:func:`fishmocap.io.motionfile.motion_from_dict`).

Mapping (docs/science.md, "Import"), after lower-casing and turning spaces, dots and
hyphens into ``_``:

* fishmocap's own names map directly: ``center``, ``head``, ``tail``, ``l_fin``,
  ``r_fin``, ``jun_tl`` … ``jun_br``, ``up_axis_0`` …, ``low_axis_0`` … (also written
  ``up_axis[0]``);
* :data:`ALIASES`: ``snout``/``nose``/``mouth`` → head, ``tail_tip``/``tailtip``/
  ``caudal_fin`` → tail, ``centre``/``centroid``/``body_center`` → center,
  ``left_fin``/``left_pectoral`` → l_fin, ``right_fin``/``right_pectoral`` → r_fin; and
  midline points ``spine1 … spineN`` (also ``spine_1``, ``midline1``…) and
  ``tail_base``, taken in that order from head to tail.

``head`` and ``tail`` are required; everything else is derived when absent:

* the midline is the polyline head → (up_axis, reversed) → center → low_axis → tail, or
  head → spine1 … spineN → tail_base → tail (a given centre is put on it where it
  projects);
* ``center`` is the given one, else the midline's point at half its arc length;
* ``up_axis`` / ``low_axis`` are resampled along the midline exactly as the capture
  samples the medial axis (``u_num`` points between centre and head, ``l_num`` between
  centre and tail, evenly in arc length), unless the file has all of them at the
  wanted counts, when they are taken as they are;
* ``m_dir`` is the heading, the unit vector from ``center`` to ``head`` (as the capture
  defines it, docs/motion-format.md);
* missing fins and junctions are put on the body at the generator's default
  proportions (:class:`fishmocap.synth.body.FishShape`): junctions at 20.5 % and 29 %
  of the midline from the head, at the body's half-width there; fin tips 15 % of the
  body length from the middle of their base, 45° out from the rearward axis — they then
  ride with the body rather than beat;
* the contour (the pose file has none) is the polygon head, jun_tl, l_fin, jun_bl, tail,
  jun_br, r_fin, jun_tr — a stand-in for the overlay, unused by retargeting.

A frame is tracked when head and tail are both present (finite); its confidence is the
mean of its mapped keypoints' confidences (1 when the file has none).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FormatError
from ..io.motionfile import motion_from_dict, motion_to_dict
from ..motion import JUNCTION_NAMES, L_NUM, U_NUM, FishPose, Motion, MotionFrame, SourceInfo
from ..synth.body import FishShape
from .export import require

__all__ = [
    "ALIASES",
    "POSE_SUFFIXES",
    "is_pose_file",
    "load_pose_file",
    "map_keypoints",
    "pose_from_points",
]

#: File endings :func:`load_pose_file` reads.
POSE_SUFFIXES: tuple[str, ...] = (".h5", ".csv", ".slp", ".nc", ".nwb")

#: Other trackers' common keypoint names → ours (after :func:`_norm`).
ALIASES: dict[str, str] = {
    **{k: "head" for k in ("snout", "nose", "mouth", "head_tip", "headtip", "rostrum")},
    **{k: "tail" for k in ("tail_tip", "tailtip", "tail_end", "tailend", "caudal_fin", "tail_fin")},
    **{k: "center" for k in ("centre", "centroid", "body_center", "body_centre", "midbody")},
    **{
        k: "l_fin"
        for k in (
            "left_fin",
            "lfin",
            "fin_l",
            "left_pectoral",
            "l_pectoral",
            "pectoral_l",
            "left_pectoral_fin",
        )
    },
    **{
        k: "r_fin"
        for k in (
            "right_fin",
            "rfin",
            "fin_r",
            "right_pectoral",
            "r_pectoral",
            "pectoral_r",
            "right_pectoral_fin",
        )
    },
    **{k: "tail_base" for k in ("tail_base", "tailbase", "peduncle", "caudal_peduncle")},
}
_SPINE = re.compile(r"^(?:spine|midline|body)_?(\d+)$")
_AXIS = re.compile(r"^(up_axis|low_axis)_(\d+)$")
_OURS = ("center", "head", "tail", "l_fin", "r_fin", *JUNCTION_NAMES)
_FIN_ANGLE = math.radians(45.0)
_NEEDED = (
    "head (or snout, nose, mouth) and tail (or tail_tip, tailtip, caudal_fin); optionally "
    "center, up_axis_i/low_axis_i or spine1..spineN, tail_base, l_fin/r_fin, jun_tl/jun_tr/"
    "jun_bl/jun_br (docs/science.md)"
)


def _norm(name: str) -> str:
    n = re.sub(r"[\s.\-]+", "_", str(name).strip().lower())
    return re.sub(r"\[(\d+)\]$", r"_\1", n)


def is_pose_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names another tracker's pose file (not a fishmocap motion file)."""
    name = Path(path).name.lower()
    return name.endswith(POSE_SUFFIXES) and not name.endswith((".json", ".json.gz"))


def map_keypoints(names: list[str]) -> dict[str, str]:
    """Which of the file's keypoints play which of our roles.

    Returns
    -------
    dict
        Role → file keypoint name. Roles: our point names (``head``, ``jun_tl`` …),
        ``up_axis_i``/``low_axis_i``, ``tail_base`` and ``spine_k`` (k = 0, 1, … in the
        file's numeric order). A role claimed twice keeps the first (our own name wins
        over an alias).
    """
    out: dict[str, str] = {}
    spines: list[tuple[int, str]] = []
    for direct in (True, False):
        for n in names:
            key = _norm(n)
            if direct:
                if key in _OURS or _AXIS.match(key):
                    out.setdefault(key, n)
                continue
            if key in ALIASES:
                out.setdefault(ALIASES[key], n)
            elif (m := _SPINE.match(key)) is not None:
                spines.append((int(m.group(1)), n))
    for k, (_, n) in enumerate(sorted(spines)):
        out[f"spine_{k}"] = n
    return out


# ----------------------------------------------------------------------------- geometry


def _cum(poly: np.ndarray) -> np.ndarray:
    return np.r_[0.0, np.cumsum(np.hypot(*np.diff(poly, axis=0).T))]


def _at(poly: np.ndarray, cum: np.ndarray, s: Any) -> np.ndarray:
    s = np.clip(np.asarray(s, dtype=np.float64), 0.0, cum[-1])
    return np.column_stack([np.interp(s, cum, poly[:, 0]), np.interp(s, cum, poly[:, 1])])


def _tangent(poly: np.ndarray, cum: np.ndarray, s: float) -> np.ndarray:
    """Unit tangent toward the tail at arc length ``s``."""
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(poly) - 2))
    d = poly[i + 1] - poly[i]
    return d / max(float(np.hypot(*d)), 1e-12)


def _insert_on(poly: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, int]:
    """Put ``p`` into the polyline after the segment it projects onto; its new index."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-24), 0, 1)
    dist = np.hypot(*(a + t[:, None] * d - p).T)
    k = int(np.argmin(dist))
    return np.vstack([poly[: k + 1], p, poly[k + 1 :]]), k + 1


def pose_from_points(pts: dict[str, np.ndarray], *, u_num: int, l_num: int) -> FishPose | None:
    """One frame's :class:`FishPose` from its finite mapped points (role → (2,)), or None.

    ``pts`` holds the roles of :func:`map_keypoints` whose coordinates are finite this
    frame. None when head or tail is missing or they coincide. The derivations are
    those of the module docstring.
    """
    if "head" not in pts or "tail" not in pts:
        return None
    ups = [pts[f"up_axis_{i}"] for i in sorted(int(r[8:]) for r in pts if r.startswith("up_axis_"))]
    lows = [pts[f"low_axis_{i}"] for i in sorted(int(r[9:]) for r in pts if r.startswith("low_axis_"))]
    have_all_axis = (
        "center" in pts
        and all(f"up_axis_{i}" in pts for i in range(u_num))
        and all(f"low_axis_{i}" in pts for i in range(l_num))
        and f"up_axis_{u_num}" not in pts
        and f"low_axis_{l_num}" not in pts
    )
    head, tail = pts["head"], pts["tail"]
    if have_all_axis:
        center = pts["center"]
        up = np.array([pts[f"up_axis_{i}"] for i in range(u_num)])
        low = np.array([pts[f"low_axis_{i}"] for i in range(l_num)])
        poly = np.vstack([head, up[::-1], center, low, tail])
    else:
        if ups or lows:
            mid = [*ups[::-1], *([pts["center"]] if "center" in pts else []), *lows]
        else:
            spines = [pts[f"spine_{k}"] for k in sorted(int(r[6:]) for r in pts if r.startswith("spine_"))]
            mid = spines + ([pts["tail_base"]] if "tail_base" in pts else [])
        poly = np.vstack([head, *mid, tail]) if mid else np.vstack([head, tail])
        # Repeated points (a tracker's collapsed keypoints) would make zero-length segments.
        keep = np.r_[True, np.hypot(*np.diff(poly, axis=0).T) > 1e-9]
        poly = poly[keep]
        if len(poly) < 2:
            return None
        cum = _cum(poly)
        if "center" in pts and not (ups or lows):
            poly, k = _insert_on(poly, pts["center"])
            cum = _cum(poly)
            s_c = float(cum[k])
        elif "center" in pts:  # a vertex of the polyline already
            s_c = _project_s(poly, cum, pts["center"])
        else:
            s_c = 0.5 * float(cum[-1])
        length = float(cum[-1])
        center = pts["center"] if "center" in pts else _at(poly, cum, [s_c])[0]
        # As the capture samples the medial axis (capture/features.py, _samples).
        up = _at(poly, cum, s_c * (1.0 - np.arange(1, u_num + 1) / (u_num + 1)))
        low = _at(poly, cum, s_c + (length - s_c) * np.arange(1, l_num + 1) / (l_num + 1))
        poly = np.vstack([head, up[::-1], center, low, tail])
    cum = _cum(poly)
    length = float(cum[-1])
    if length <= 1e-9:
        return None
    # m_dir: the heading, from the centre to the head, as the capture defines it.
    heading = head - center
    norm = float(np.hypot(heading[0], heading[1]))
    if norm <= 1e-9:
        return None
    m_dir = heading / norm
    # Fins and junctions absent from the file: on the body at the generator's proportions.
    shape = FishShape()
    got: dict[str, np.ndarray] = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        t_name, b_name, fin = f"jun_t{side}", f"jun_b{side}", f"{side}_fin"
        if all(n in pts for n in (t_name, b_name, fin)):
            got.update({n: pts[n] for n in (t_name, b_name, fin)})
            continue

        def lateral(u: float, sign: float = sign) -> tuple[np.ndarray, np.ndarray]:
            s = u * length
            tan = _tangent(poly, cum, s)
            left = np.array([-tan[1], tan[0]])  # the fish's left (tangent toward the tail)
            hw = float(shape.body_half_width(np.array([u]))[0]) * length
            return _at(poly, cum, [s])[0] + sign * hw * left, tan

        jt, _ = lateral(shape.fin_front)
        jb, _ = lateral(shape.fin_back)
        base, tan = lateral(0.5 * (shape.fin_front + shape.fin_back))
        # Rearward axis turned outward by 45°: the fish's left is +90° from the tangent.
        a = math.atan2(tan[1], tan[0]) + sign * _FIN_ANGLE
        tip = base + shape.fin_length * length * np.array([math.cos(a), math.sin(a)])
        got[t_name] = pts.get(t_name, jt)
        got[b_name] = pts.get(b_name, jb)
        got[fin] = pts.get(fin, tip)
    contour = np.array(
        [
            head,
            got["jun_tl"],
            got["l_fin"],
            got["jun_bl"],
            tail,
            got["jun_br"],
            got["r_fin"],
            got["jun_tr"],
        ]
    )
    try:
        return FishPose(
            center=center,
            m_dir=m_dir,
            head=head,
            tail=tail,
            up_axis=up,
            low_axis=low,
            contour=contour,
            **got,
        )
    except ValueError:
        return None


def _project_s(poly: np.ndarray, cum: np.ndarray, p: np.ndarray) -> float:
    a, b = poly[:-1], poly[1:]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-24)
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / dd, 0, 1)
    k = int(np.argmin(np.hypot(*(a + t[:, None] * d - p).T)))
    return float(cum[k] + t[k] * math.sqrt(dd[k]))


# ----------------------------------------------------------------------------- reading


def _software(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".slp"):
        return "SLEAP"
    if name.endswith(".nwb"):
        return "NWB"
    if name.endswith(".nc"):
        return "movement"
    if name.endswith(".csv"):
        try:
            with open(path, encoding="utf-8", errors="replace") as fh:
                first = fh.readline()
        except OSError as exc:
            raise FormatError(f"{path}: cannot be read ({exc.strerror or exc})") from None
        return "fishmocap CSV" if first.startswith("frame,time,tracked,") else "DeepLabCut"
    if name.endswith(".h5"):
        h5py = require("h5py", "reading pose files")
        try:
            with h5py.File(path, "r") as f:
                return "SLEAP" if "tracks" in f and "node_names" in f else "DeepLabCut"
        except OSError as exc:
            raise FormatError(f"{path}: not a readable HDF5 pose file ({exc})") from None
    raise FormatError(
        f"{path}: unknown pose file type; expected {', '.join(POSE_SUFFIXES)} "
        "(DeepLabCut, SLEAP, movement, NWB)"
    )


def _tidy_csv_dataset(path: Path) -> Any:
    """``fishmocap export``'s own tidy CSV as a movement dataset (frame numbers as time)."""
    pd = require("pandas", "reading CSV pose files")
    load_poses = require("movement.io.load_poses", "reading CSV pose files")
    try:
        df = pd.read_csv(path)
        names = [c[:-2] for c in df.columns if c.endswith("_x") and c != "m_dir_x"]
        xy = np.stack([df[[f"{n}_x", f"{n}_y"]].to_numpy(np.float64) for n in names], axis=2)
        frame = df["frame"].to_numpy(np.float64)
        t = df["time"].to_numpy(np.float64)
        conf = np.repeat(df["confidence"].to_numpy(np.float64)[:, None], len(names), axis=1)
    except (KeyError, ValueError) as exc:
        raise FormatError(f"{path}: not a fishmocap tidy CSV ({exc})") from None
    ds = load_poses.from_numpy(
        xy[..., None],
        conf[..., None],
        individual_names=["fish"],
        keypoint_names=names,
        source_software="fishmocap",
    )
    ds = ds.assign_coords(time=frame)
    if len(t) > 1 and t[-1] > t[0]:
        # times have 6 decimals: the rate to 4 (29.97 stays 29.97, 30 becomes 30 again)
        ds.attrs["fps"] = round(float((frame[-1] - frame[0]) / (t[-1] - t[0])), 4)
    return ds


def _read_dataset(path: Path) -> tuple[Any, str]:
    software = _software(path)
    if software == "movement":
        xr = require("xarray", "reading movement datasets")
        try:
            ds = xr.open_dataset(path).load()
        except (OSError, ValueError) as exc:
            raise FormatError(f"{path}: not a readable netCDF file ({exc})") from None
        if "position" not in ds or ds.position.dims[:3] != ("time", "space", "keypoints"):
            raise FormatError(
                f"{path}: not a movement poses dataset (expected a 'position' variable with "
                "dimensions time, space, keypoints, individuals)"
            )
        return ds, software
    if software == "fishmocap CSV":
        return _tidy_csv_dataset(path), software
    load = require("movement.io", "reading pose files")
    try:
        ds = load.load_dataset(path, source_software=software)
    except Exception as exc:  # movement's readers raise many types; one line for the user
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise FormatError(f"{path}: cannot read as a {software} pose file ({msg})") from None
    return ds, software


def load_pose_file(
    path: str | os.PathLike[str],
    *,
    fps: float | None = None,
    size: tuple[int, int] | None = None,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
    individual: str | None = None,
) -> Motion:
    """Read another tracker's pose file as a validated :class:`Motion`.

    Parameters
    ----------
    path : str or PathLike
        DeepLabCut ``.h5``/``.csv``, SLEAP ``.slp`` or analysis ``.h5``, movement ``.nc``
        or NWB ``.nwb``.
    fps : float, optional
        Frames per second; default the file's. Required when the file states none
        (DeepLabCut files do not). The frame numbers come from the file's own time base;
        ``fps`` only sets the times.
    size : (width, height), optional
        Source frame size in pixels; default the data's extent plus 10 % of the body length.
    u_num, l_num : int
        Axis samples of the poses (a model's ``rest.u_num``/``l_num`` when retargeting).
    individual : str, optional
        Which individual of a multi-animal file; default the one tracked in most frames.

    Raises
    ------
    FormatError
        Unreadable file, no frame rate, keypoints that do not map onto a fish (one line
        listing what is needed), or a motion that fails the motion file's checks.
    MissingDependencyError
        ``fishmocap[science]`` is not installed.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"pose file not found: {p}")
    ds, software = _read_dataset(p)
    names = [str(n) for n in ds.keypoints.values]
    roles = map_keypoints(names)
    if "head" not in roles or "tail" not in roles:
        raise FormatError(f"{p}: keypoints {', '.join(names)} do not map onto a fish: need {_NEEDED}")
    inds = [str(i) for i in ds.individuals.values] if "individuals" in ds.dims else []
    pos = ds.position
    conf = ds.confidence if "confidence" in ds else None
    if inds:
        if individual is None:
            counts = pos.sel(space="x").notnull().sum(dim=("time", "keypoints")).values
            individual = inds[int(np.argmax(counts))]
        elif individual not in inds:
            raise FormatError(f"{p}: individual {individual!r} not in the file ({', '.join(inds)})")
        pos = pos.sel(individuals=individual)
        conf = conf.sel(individuals=individual) if conf is not None else None
    xy = pos.sel(space=["x", "y"]).transpose("time", "keypoints", "space").values.astype(np.float64)
    cf = (
        conf.transpose("time", "keypoints").values.astype(np.float64)
        if conf is not None
        else np.full(xy.shape[:2], np.nan)
    )
    # Frame numbers in the file's own time base; fps (given or the file's) sets the times.
    file_fps = ds.attrs.get("fps")
    file_fps = float(file_fps) if file_fps is not None and np.isfinite(file_fps) else None
    rate = float(fps) if fps is not None else file_fps
    if rate is None or not rate > 0:
        raise FormatError(f"{p}: the {software} file states no frame rate; give --pose-fps")
    t = np.asarray(ds.time.values, dtype=np.float64)
    in_seconds = ds.attrs.get("time_unit", "frames") == "seconds"
    index = np.rint(t * (file_fps or rate)).astype(np.int64) if in_seconds else np.rint(t).astype(np.int64)
    if np.any(np.diff(index) <= 0) or (index.size and index[0] < 0):
        raise FormatError(f"{p}: frame times are not increasing frame numbers (fps {rate:g})")

    col = {role: names.index(n) for role, n in roles.items()}
    frames: list[MotionFrame] = []
    lengths: list[float] = []
    finite = np.isfinite(xy).all(axis=2)  # (T, K)
    for k in range(xy.shape[0]):
        pts = {r: xy[k, j] for r, j in col.items() if finite[k, j]}
        pose = pose_from_points(pts, u_num=u_num, l_num=l_num)
        c = None
        if pose is not None:
            vals = cf[k, [col[r] for r in pts]]
            vals = vals[np.isfinite(vals)]
            c = float(np.clip(vals.mean(), 0.0, 1.0)) if vals.size else 1.0
            lengths.append(
                float(
                    np.sum(
                        np.hypot(
                            *np.diff(
                                np.vstack(
                                    [pose.head, pose.up_axis[::-1], pose.center, pose.low_axis, pose.tail]
                                ),
                                axis=0,
                            ).T
                        )
                    )
                )
            )
        frames.append(MotionFrame(int(index[k]), float(index[k] / rate), pose, c))
    if not lengths:
        raise FormatError(f"{p}: no frame has both a head and a tail ({roles['head']}, {roles['tail']})")
    if size is None:
        margin = 0.1 * float(np.median(lengths))
        allpts = np.vstack([f.pose.keypoints() for f in frames if f.pose is not None])
        w = max(1, math.ceil(float(allpts[:, 0].max()) + margin))
        h = max(1, math.ceil(float(allpts[:, 1].max()) + margin))
    else:
        w, h = (int(v) for v in size)
    motion = Motion(
        source=SourceInfo(str(p), w, h, rate, int(index[-1]) + 1),
        params={
            "u_num": u_num,
            "l_num": l_num,
            "imported_from": software,
            "individual": individual,
            "keypoint_map": {r: roles[r] for r in sorted(roles)},
        },
        frames=frames,
    )
    # The motion file's own checks (and its 3-decimal precision), as if read from a file.
    return motion_from_dict(motion_to_dict(motion), path=str(p))
