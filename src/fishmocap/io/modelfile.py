"""The ``.fishmodel`` file: one zip holding a whole target model (see docs/model-format.md).

Members::

    model.json      format tag and version, kind, source, named rest-pose control points,
                    which are body points (I.C, Eq. 8) and which fin points, skeleton L
                    (Eq. 10 / Alg. 1), manual points, meta (incl. 3D material, transform)
    vertices.npy    (V, 2|3) float64      triangles.npy  (T, 3) int32
    uvs.npy         (V, 2) float32        (optional)
    colors.npy      (V, 4) uint8          (optional)
    texture.png     RGBA                  (optional)

Arrays are ``.npy`` (exact, fast, readable anywhere numpy is) and are read with
``allow_pickle=False``; the texture is a PNG any viewer opens. Writing is atomic.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from .._atomic import atomic_path
from ..errors import FormatError
from ..model import Skeleton, TargetModel
from ..motion import FIN_NAMES, JUNCTION_NAMES, POINT_NAMES, FishPose

__all__ = ["FORMAT", "VERSION", "load_model", "save_model"]

FORMAT = "fishmocap-model"
VERSION = 1
_BODY = ["center", "head", "tail", "up_axis", "low_axis"]  # I.C (Eq. 8)
_FIN = [*JUNCTION_NAMES, *FIN_NAMES]  # E.C \ I.C (Eq. 8)
_MAX_MEMBER = 1 << 30  # refuse members that would inflate beyond 1 GiB


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def _pose_dict(p: FishPose) -> dict[str, Any]:
    # full precision (json writes repr floats, which round-trip exactly)
    d: dict[str, Any] = {n: p.point(n).tolist() for n in POINT_NAMES}
    d["m_dir"] = p.m_dir.tolist()
    d["up_axis"] = p.up_axis.tolist()
    d["low_axis"] = p.low_axis.tolist()
    d["contour"] = p.contour.tolist()
    if p.smooth_contour is not None:
        d["smooth_contour"] = p.smooth_contour.tolist()
    if p.medial_axis is not None:
        d["medial_axis"] = p.medial_axis.tolist()
    return d


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def save_model(model: TargetModel, path: str | os.PathLike[str]) -> None:
    """Write ``model`` to a ``.fishmodel`` zip, atomically (temp file + rename)."""
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "kind": model.kind,
        "source": model.source,
        "dims": int(model.vertices.shape[1]),
        "n_vertices": model.n_vertices,
        "n_triangles": model.n_triangles,
        "rest": _pose_dict(model.rest),
        "body_points": _BODY,
        "fin_points": _FIN,
        "skeleton": model.skeleton.to_dict(),
        "manual_points": list(model.manual_points),
        "meta": _jsonable(model.meta),
        "arrays": {},
    }
    members: dict[str, bytes] = {
        "vertices.npy": _npy(model.vertices.astype(np.float64)),
        "triangles.npy": _npy(model.triangles.astype(np.int32)),
    }
    if model.uvs is not None:
        members["uvs.npy"] = _npy(model.uvs.astype(np.float32))
    if model.colors is not None:
        members["colors.npy"] = _npy(np.asarray(model.colors, np.uint8))
    if model.texture is not None:
        buf = io.BytesIO()
        tex = np.asarray(model.texture, np.uint8)
        Image.fromarray(tex, "RGBA" if tex.shape[2] == 4 else "RGB").save(
            buf, "PNG", compress_level=3
        )
        members["texture.png"] = buf.getvalue()
    doc["arrays"] = sorted(members)
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=3) as z:
            z.writestr("model.json", json.dumps(doc, indent=1, allow_nan=False))
            for name, data in members.items():
                # PNG is compressed already
                z.writestr(
                    name, data, compress_type=zipfile.ZIP_STORED if name.endswith(".png") else None
                )


def _read(z: zipfile.ZipFile, name: str, label: str) -> bytes:
    try:
        info = z.getinfo(name)
    except KeyError:
        raise FormatError(f"model file {label}: missing member {name}") from None
    if info.file_size > _MAX_MEMBER:
        raise FormatError(
            f"model file {label}: member {name} is too large ({info.file_size} bytes)"
        )
    try:
        return z.read(name)
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError, ValueError) as exc:
        raise FormatError(f"model file {label}: member {name} is corrupt ({exc})") from None


def _array(z: zipfile.ZipFile, name: str, label: str, *, kinds: str, ndim: int) -> np.ndarray:
    data = _read(z, name, label)
    try:
        a = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise FormatError(f"model file {label}: {name} is not a .npy array ({exc})") from None
    if a.dtype.kind not in kinds or a.ndim != ndim:
        raise FormatError(
            f"model file {label}: {name}: expected a {ndim}-D array of kind {kinds}, "
            f"got {a.dtype} {a.shape}"
        )
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise FormatError(f"model file {label}: {name} contains non-finite values")
    return a


def load_model(path: str | os.PathLike[str]) -> TargetModel:
    """Read and validate a ``.fishmodel`` file.

    Raises
    ------
    FileNotFoundError
        No such file.
    FormatError
        Not a zip, wrong format tag or version, a missing or malformed member, or
        inconsistent shapes (one-line message naming the file and the problem).
    """
    p = Path(path)
    label = p.name
    if not p.is_file():
        raise FileNotFoundError(f"model file not found: {p}")
    try:
        z = zipfile.ZipFile(p)
    except (zipfile.BadZipFile, OSError) as exc:
        raise FormatError(f"model file {label}: not a .fishmodel zip ({exc})") from None
    with z:
        try:
            doc = json.loads(_read(z, "model.json", label).decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise FormatError(f"model file {label}: model.json is not valid JSON ({exc})") from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
            raise FormatError(f"model file {label}: expected format {FORMAT!r}, got {got!r}")
        if doc.get("version") != VERSION:
            raise FormatError(
                f"model file {label}: unsupported version {doc.get('version')!r} "
                f"(this reader knows {VERSION})"
            )
        missing = [k for k in ("kind", "rest", "skeleton") if k not in doc]
        if missing:
            raise FormatError(f"model file {label}: model.json lacks {', '.join(missing)}")
        names = set(z.namelist())
        vertices = _array(z, "vertices.npy", label, kinds="f", ndim=2)
        triangles = _array(z, "triangles.npy", label, kinds="iu", ndim=2)
        uvs = _array(z, "uvs.npy", label, kinds="f", ndim=2) if "uvs.npy" in names else None
        colors = (
            _array(z, "colors.npy", label, kinds="u", ndim=2) if "colors.npy" in names else None
        )
        if colors is not None and colors.shape != (len(vertices), 4):
            raise FormatError(
                f"model file {label}: colors.npy: expected ({len(vertices)}, 4), got {colors.shape}"
            )
        texture = None
        if "texture.png" in names:
            try:
                with Image.open(io.BytesIO(_read(z, "texture.png", label))) as im:
                    texture = np.asarray(im.convert("RGBA"), np.uint8).copy()
            except (OSError, ValueError, SyntaxError) as exc:
                raise FormatError(
                    f"model file {label}: texture.png is not a readable PNG ({type(exc).__name__})"
                ) from None
        try:
            rest = FishPose.from_dict(doc["rest"])
        except (ValueError, TypeError, KeyError) as exc:
            raise FormatError(f"model file {label}: rest pose: {exc}") from None
        try:
            skeleton = Skeleton.from_dict(doc["skeleton"])
        except (ValueError, TypeError, KeyError) as exc:
            raise FormatError(f"model file {label}: skeleton: bad or missing {exc}") from None
        if skeleton.up_len.shape != (rest.u_num,) or skeleton.low_len.shape != (rest.l_num,):
            raise FormatError(
                f"model file {label}: skeleton lengths do not match up_axis / low_axis"
            )
        manual = doc.get("manual_points", [])
        meta = doc.get("meta", {})
        if not isinstance(manual, list) or not all(isinstance(m, str) for m in manual):
            raise FormatError(f"model file {label}: manual_points must be a list of names")
        if not isinstance(meta, dict):
            raise FormatError(f"model file {label}: meta must be an object")
        if triangles.size and (triangles.min() < 0 or triangles.max() >= len(vertices)):
            raise FormatError(
                f"model file {label}: triangles index outside the {len(vertices)} vertices"
            )
        try:
            return TargetModel(
                kind=doc["kind"],
                vertices=vertices,
                triangles=triangles.astype(np.int32),
                rest=rest,
                skeleton=skeleton,
                uvs=uvs,
                texture=texture,
                colors=colors,
                manual_points=tuple(manual),
                source=str(doc.get("source", "")),
                meta=meta,
            )
        except ValueError as exc:
            raise FormatError(f"model file {label}: {exc}") from None
