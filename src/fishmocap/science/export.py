"""A motion as the field's pose formats: tidy CSV, movement, DeepLabCut, SLEAP, NWB.

Every format carries the same keypoints, named as in the motion file and in one order
(:func:`fishmocap.motion.keypoint_names`): ``center, head, tail, l_fin, r_fin, jun_tl,
jun_tr, jun_bl, jun_br, up_axis_0 … up_axis_{u-1}, low_axis_0 … low_axis_{l-1}``; source
pixels (x right, y down), times in seconds (docs/science.md).

* ``csv`` — tidy CSV, one row per motion frame: ``frame, time, tracked, confidence,
  m_dir_x, m_dir_y, center_x, center_y, head_x, …`` (stdlib only; no extra needed).
* ``movement`` — :func:`to_movement`'s xarray dataset saved as netCDF (``.nc``).
* ``dlc`` — DeepLabCut ``.h5`` or ``.csv`` (scorer / bodyparts / coords header), laid out
  by ``movement.io.save_poses.to_dlc_style_df``.
* ``sleap`` — SLEAP's analysis HDF5 (``.analysis.h5``) or labels file (``.slp``), written
  by sleap-io with the fish skeleton (edges and left/right symmetries).
* ``nwb`` — NWB with ndx-pose (``.nwb``): a PoseEstimation of one PoseEstimationSeries per
  keypoint and a Skeleton (:func:`skeleton_edges`), built by
  ``movement.io.save_poses.to_nwb_file`` and written by pynwb.

The movement, DeepLabCut, SLEAP and NWB files hold one row per *video* frame, from frame
0 to the motion's last frame (row ``i`` = frame ``i`` at ``i / fps`` s, as those tools
expect): frames the motion skipped or did not track have NaN coordinates and confidence
0. Every output is written atomically (nothing half-written on failure).
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import importlib
import io
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from .._atomic import atomic_path, write_text_atomic
from ..errors import FormatError, MissingDependencyError
from ..motion import Motion, keypoint_names

__all__ = [
    "FORMATS",
    "INDIVIDUAL",
    "SUFFIXES",
    "SYMMETRIES",
    "export_motion",
    "format_for_path",
    "keypoint_names",
    "require",
    "skeleton_edges",
    "to_movement",
    "tidy_columns",
]

#: Export formats, by name (``fishmocap export --format``).
FORMATS: tuple[str, ...] = ("csv", "movement", "dlc", "sleap", "nwb")
#: File name endings each format writes; the first is the one the name implies.
SUFFIXES: dict[str, tuple[str, ...]] = {
    "csv": (".csv",),
    "movement": (".nc",),
    "dlc": (".h5", ".csv"),
    "sleap": (".analysis.h5", ".h5", ".slp"),
    "nwb": (".nwb",),
}
#: The individual's name in movement / DeepLabCut / SLEAP / NWB files.
INDIVIDUAL = "fish"
#: Left/right keypoint pairs (SLEAP's skeleton symmetries: flipping the image swaps them).
SYMMETRIES: tuple[tuple[str, str], ...] = (("l_fin", "r_fin"), ("jun_tl", "jun_tr"), ("jun_bl", "jun_br"))
#: Package each optional module comes from (for the install hint).
_PACKAGES = {
    "movement": "movement",
    "sleap_io": "sleap-io",
    "pynwb": "pynwb",
    "ndx_pose": "ndx-pose",
    "pandas": "pandas",
    "xarray": "xarray",
}
_NDIGITS = 3  # the motion file's precision for pixel coordinates


def require(module: str, what: str) -> ModuleType:
    """Import an optional dependency, or raise a one-line "install fishmocap[science]" error."""
    try:
        return importlib.import_module(module)
    except ImportError:
        pkg = _PACKAGES.get(module.split(".")[0], module.split(".")[0])
        raise MissingDependencyError(
            f"{what} needs the optional package {pkg!r}: install fishmocap[science] "
            "(pip install 'fishmocap[science]')"
        ) from None


# ----------------------------------------------------------------------------- layout


def skeleton_edges(u_num: int, l_num: int) -> list[tuple[str, str]]:
    """Edges of the fish's skeleton, by keypoint name.

    The midline head – up_axis_{u-1} – … – up_axis_0 – center – low_axis_0 – … –
    low_axis_{l-1} – tail, and each pectoral fin tip to its two junctions (``l_fin`` –
    ``jun_tl``, ``l_fin`` – ``jun_bl``, ``r_fin`` – ``jun_tr``, ``r_fin`` – ``jun_br``).
    """
    chain = [
        "head",
        *(f"up_axis_{i}" for i in reversed(range(u_num))),
        "center",
        *(f"low_axis_{i}" for i in range(l_num)),
        "tail",
    ]
    edges = list(zip(chain[:-1], chain[1:], strict=True))
    edges += [("l_fin", "jun_tl"), ("l_fin", "jun_bl"), ("r_fin", "jun_tr"), ("r_fin", "jun_br")]
    return edges


def _edge_indices(names: tuple[str, ...], edges: list[tuple[str, str]]) -> np.ndarray:
    pos = {n: i for i, n in enumerate(names)}
    return np.array([[pos[a], pos[b]] for a, b in edges], dtype=np.int64)


def tidy_columns(motion: Motion) -> list[str]:
    """The tidy CSV's columns: frame, time, tracked, confidence, m_dir, then ``<kp>_x, <kp>_y``."""
    cols = ["frame", "time", "tracked", "confidence", "m_dir_x", "m_dir_y"]
    for n in motion.keypoint_names:
        cols += [f"{n}_x", f"{n}_y"]
    return cols


def format_for_path(path: str | os.PathLike[str], fmt: str | None = None) -> str:
    """The export format of ``path``: ``fmt`` if given (checked), else from the extension.

    ``.csv`` → ``csv`` (tidy; ``fmt="dlc"`` for DeepLabCut's CSV), ``.nc`` → ``movement``,
    ``.analysis.h5`` and ``.slp`` → ``sleap``, other ``.h5`` → ``dlc``, ``.nwb`` → ``nwb``.
    """
    name = Path(path).name.lower()
    if fmt is not None:
        f = fmt.lower()
        if f not in FORMATS:
            raise FormatError(f"export format {fmt!r}: expected one of {', '.join(FORMATS)}")
        if not name.endswith(SUFFIXES[f]):
            raise FormatError(f"{os.fspath(path)}: a {f} file must end {' or '.join(SUFFIXES[f])}")
        return f
    for f, suffix in (
        ("sleap", ".analysis.h5"),
        ("sleap", ".slp"),
        ("csv", ".csv"),
        ("movement", ".nc"),
        ("dlc", ".h5"),
        ("nwb", ".nwb"),
    ):
        if name.endswith(suffix):
            return f
    raise FormatError(
        f"{os.fspath(path)}: unknown export extension; expected .csv, .nc, .h5, .analysis.h5, "
        f".slp or .nwb (or give the format: one of {', '.join(FORMATS)})"
    )


# ----------------------------------------------------------------------------- arrays


def _dense(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """(T, K, 2) positions and (T,) confidence on the video's frame grid 0 … last index."""
    if not motion.frames:
        raise FormatError(f"{motion.source.path}: the motion has no frames to export")
    k = len(motion.keypoint_names)
    for f in motion.tracked_frames:
        if f.pose is not None and 9 + f.pose.u_num + f.pose.l_num != k:
            raise FormatError(
                f"{motion.source.path}: frame {f.index}: up_axis/low_axis lengths differ from "
                "the first tracked frame's"
            )
    kp = motion.keypoint_array()
    # The motion file's precision: every format then holds the file's own numbers.
    kp = np.round(kp, _NDIGITS)
    n = motion.frames[-1].index + 1
    pos = np.full((n, kp.shape[1], 2), np.nan)
    conf = np.zeros(n)
    idx = np.array([f.index for f in motion.frames])
    pos[idx] = kp
    conf[idx] = motion.confidence
    return pos, conf


def to_movement(motion: Motion) -> Any:
    """The ``movement`` poses dataset of ``motion``: what ``load_poses.from_numpy`` builds.

    Returns
    -------
    xarray.Dataset
        ``position`` (time, space, keypoints, individuals) in source pixels and
        ``confidence`` (time, keypoints, individuals) — the frame's confidence at every
        keypoint; ``time`` in seconds (frame ``i`` at ``i / fps``, frames 0 … the last
        index); one individual, ``"fish"``; keypoints :func:`keypoint_names`. Frames not
        tracked (or skipped by the capture) are NaN with confidence 0. Attributes:
        ``source_software="fishmocap"``, ``fps``, ``source_file`` (the captured video),
        ``skeleton_edges`` (pairs of keypoint indices, flattened, :func:`skeleton_edges`).
    """
    load_poses = require("movement.io.load_poses", "the movement dataset")
    pos, conf = _dense(motion)
    names = motion.keypoint_names
    ds = load_poses.from_numpy(
        position_array=pos.transpose(0, 2, 1)[..., None],  # (T, space, K, 1)
        confidence_array=np.broadcast_to(conf[:, None], pos.shape[:2])[..., None].copy(),
        individual_names=[INDIVIDUAL],
        keypoint_names=list(names),
        fps=float(motion.source.fps),
        source_software="fishmocap",
    )
    u_num = sum(n.startswith("up_axis_") for n in names)
    l_num = sum(n.startswith("low_axis_") for n in names)
    ds.attrs["source_file"] = motion.source.path
    ds.attrs["skeleton_edges"] = _edge_indices(names, skeleton_edges(u_num, l_num)).ravel()
    ds.attrs["units"] = "px"
    return ds


# ----------------------------------------------------------------------------- writers


@contextlib.contextmanager
def _fresh_path(target: Path) -> Iterator[Path]:
    """A path that does not exist yet (movement's writers refuse existing files), in a private
    folder beside ``target``; renamed onto ``target`` atomically on success."""
    with atomic_path(target) as tmp:
        folder = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
        try:
            fresh = folder / ("out" + "".join(target.suffixes[-1:]))
            yield fresh
            os.replace(fresh, tmp)
        finally:
            shutil.rmtree(folder, ignore_errors=True)


def _fmt(v: float) -> str:
    return repr(round(float(v), _NDIGITS))


def _write_csv(motion: Motion, path: Path) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(tidy_columns(motion))
    k = len(motion.keypoint_names)
    for f in motion.frames:
        row: list[Any] = [f.index, repr(round(float(f.time), 6)), "true" if f.tracked else "false"]
        row.append(repr(round(float(f.confidence), 4)))  # type: ignore[arg-type]
        if f.pose is None:
            row += [""] * (2 + 2 * k)
        else:
            row += [repr(round(float(v), 6)) for v in f.pose.m_dir]
            row += [_fmt(v) for v in f.pose.keypoints().ravel()]
        w.writerow(row)
    write_text_atomic(path, buf.getvalue())


def _write_movement(motion: Motion, path: Path) -> None:
    ds = to_movement(motion)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp)


def _write_dlc(motion: Motion, path: Path) -> None:
    save_poses = require("movement.io.save_poses", "DeepLabCut export")
    df = save_poses.to_dlc_style_df(to_movement(motion), split_individuals=True)[INDIVIDUAL]
    # Single-animal DeepLabCut layout (scorer / bodyparts / coords); the scorer says who.
    df.columns = df.columns.set_levels(["fishmocap"], level="scorer")
    with atomic_path(path) as tmp:
        if path.name.lower().endswith(".csv"):
            df.to_csv(tmp, sep=",")
        else:  # the key DeepLabCut itself uses
            df.to_hdf(tmp, key="df_with_missing", format="table", mode="w")


def _sleap_labels(motion: Motion) -> Any:
    """The motion as sleap-io ``Labels``: one track, the fish skeleton (edges, left/right
    symmetries), the captured video (not opened); frames without the fish hold no instance."""
    sio = require("sleap_io", "SLEAP export")
    pos, conf = _dense(motion)
    names = list(motion.keypoint_names)
    u_num = sum(n.startswith("up_axis_") for n in names)
    skeleton = sio.Skeleton(
        nodes=names,
        edges=skeleton_edges(u_num, len(names) - 9 - u_num),
        symmetries=list(SYMMETRIES),
        name=INDIVIDUAL,
    )
    arr = np.concatenate([pos, np.broadcast_to(conf[:, None, None], (*pos.shape[:2], 1))], axis=-1)
    return sio.Labels.from_numpy(
        arr[:, None],  # (frames, tracks, nodes, x/y/score)
        videos=[sio.Video(filename=motion.source.path, open_backend=False)],
        skeletons=skeleton,
        tracks=[sio.Track(INDIVIDUAL)],
        return_confidence=True,
    )


def _write_sleap(motion: Motion, path: Path) -> None:
    sio = require("sleap_io", "SLEAP export")
    labels = _sleap_labels(motion)
    with _fresh_path(path) as fresh:
        if path.name.lower().endswith(".slp"):
            sio.save_slp(labels, str(fresh))
        else:
            sio.save_analysis_h5(labels, str(fresh))


def _write_nwb(motion: Motion, path: Path) -> None:
    save_poses = require("movement.io.save_poses", "NWB export")
    nwb_mod = require("movement.io.nwb", "NWB export")
    pynwb = require("pynwb", "NWB export")
    require("pynwb.image", "NWB export")
    ds = to_movement(motion)
    names = tuple(str(n) for n in ds.keypoints.values)
    edges = np.asarray(ds.attrs["skeleton_edges"]).reshape(-1, 2)
    if len(names) > 256:  # ndx-pose stores edges as uint8 node indices
        raise FormatError(f"NWB export: ndx-pose skeletons hold at most 256 nodes, got {len(names)}")
    edges = edges.astype(np.uint8)
    src = motion.source
    # The captured video, linked (not copied) as an external ImageSeries.
    video = pynwb.image.ImageSeries(
        name="source_video",
        description="the top-view video fishmocap captured",
        external_file=[src.path],
        format="external",
        starting_frame=[0],
        rate=float(src.fps),
        dimension=[int(src.width), int(src.height)],
        num_samples=int(src.frame_count),
        unit="n/a",
    )
    config = nwb_mod.NWBFileSaveConfig(
        nwbfile_kwargs={
            "session_description": f"fishmocap capture of {src.path}",
            "identifier": f"fishmocap:{Path(src.path).name}",
            "session_start_time": datetime.datetime.now(datetime.UTC),
        },
        pose_estimation_kwargs={
            "name": "PoseEstimation",
            "description": (
                f"fishmocap's markerless capture of one fish from the top view: the paper's "
                f"Table I points, {', '.join(names)}; pixels, x right, y down"
            ),
            "source_software": "fishmocap",
            "source_video": video,
        },
        skeleton_kwargs={"name": "fish", "nodes": list(names), "edges": edges},
        pose_estimation_series_kwargs={
            "unit": "pixels",
            "reference_frame": "(0, 0) is the centre of the video's top-left pixel; x right, y down",
        },
    )
    nwbfile = save_poses.to_nwb_file(ds, config)
    nwbfile.add_acquisition(video)
    with atomic_path(path) as tmp, pynwb.NWBHDF5IO(str(tmp), mode="w") as nio:
        nio.write(nwbfile)


_WRITERS = {
    "csv": _write_csv,
    "movement": _write_movement,
    "dlc": _write_dlc,
    "sleap": _write_sleap,
    "nwb": _write_nwb,
}


def export_motion(motion: Motion, path: str | os.PathLike[str], fmt: str | None = None) -> Path:
    """Write ``motion`` as one of :data:`FORMATS`, chosen by ``fmt`` or ``path``'s extension.

    Parameters
    ----------
    motion : Motion
    path : str or PathLike
        Output file; its folder must exist. Written atomically.
    fmt : str, optional
        ``"csv"``, ``"movement"``, ``"dlc"``, ``"sleap"`` or ``"nwb"``; default from the
        extension (:func:`format_for_path`).

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    FormatError
        Unknown format or an extension the format cannot write.
    MissingDependencyError
        The format needs ``fishmocap[science]`` and a package of it is missing.
    FileNotFoundError
        The output folder does not exist.
    """
    out = Path(path)
    f = format_for_path(out, fmt)
    if not out.parent.is_dir():
        raise FileNotFoundError(f"output folder does not exist: {out.parent}")
    _WRITERS[f](motion, out)
    return out
