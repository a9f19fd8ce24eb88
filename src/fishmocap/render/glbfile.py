"""The .glb container shared by both layouts of :mod:`.gltf`: buffers, accessors, the
surface (attributes, material, embedded texture) and the JSON + binary chunks."""

from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image

from ..errors import FishmocapError
from ..model import TargetModel
from .shading import DEFAULT_MESH_COLOR

__all__ = ["GlbInfo", "GltfExportError", "glb_world_mapping"]

_FLOAT, _USHORT, _UINT, _UBYTE = 5126, 5123, 5125, 5121
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_LINEAR, _LINEAR_MIPMAP_LINEAR, _CLAMP = 9729, 9987, 33071


class GltfExportError(FishmocapError):
    """The model and the animation cannot be exported together."""


@dataclass(frozen=True)
class GlbInfo:
    """What :func:`export_glb` wrote.

    Attributes
    ----------
    n_frames : int
        Animation keys (one per output frame).
    n_targets : int
        Morph targets (PCA components) used.
    max_error : float
        Largest distance between a vertex reconstructed from the file (float32, glTF
        semantics) and the animation, over all frames and vertices, in world units.
    max_error_fraction : float
        ``max_error`` / body length (``model.skeleton.body_len``).
    n_bytes : int
        Size of the .glb file.
    n_joints : int
        Residual joints (vertices that carry an exact correction on some frames); 0
        when the morph targets alone meet the tolerance (then the file has no skin).
    n_residual_keys : int
        Keys on the residual joints' translation channels, all joints together.
    fps : float
        Key rate (keys at ``k / fps`` s).
    n_bones : int
        Rig only: bones of the skeleton (``n_targets`` are then its corrective shape keys).
    max_error_skin_fraction, median_error_fraction, median_error_skin_fraction : float
        Rig only: the largest error with the skin alone, and the median vertex error with
        and without the correctives, over all keys and vertices, as fractions of the body
        length (``max_error_fraction`` is the largest with them).
    p99_error_fraction, p99_error_skin_fraction : float
        Rig only: the 99th percentile of the vertex errors, with and without correctives
        (the largest is a single vertex-frame: a torn frame of the MLS result shows there).
    """

    n_frames: int
    n_targets: int
    max_error: float
    max_error_fraction: float
    n_bytes: int
    n_joints: int = 0
    n_residual_keys: int = 0
    fps: float = 0.0
    n_bones: int = 0
    max_error_skin_fraction: float = float("nan")
    median_error_fraction: float = float("nan")
    median_error_skin_fraction: float = float("nan")
    p99_error_fraction: float = float("nan")
    p99_error_skin_fraction: float = float("nan")


def glb_world_mapping(
    world_size: tuple[float, float], metres_per_unit: float
) -> tuple[np.ndarray, np.ndarray]:
    """The affine world → glTF map ``G = p * scale + offset``, as (scale (3,), offset (3,))."""
    w, h = world_size
    s = float(metres_per_unit)
    return np.array([s, -s, s]), np.array([-0.5 * w * s, 0.5 * h * s, 0.0])


class _Bin:
    """The GLB binary chunk, with glTF bufferViews/accessors bookkeeping."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.length = 0
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def view(self, data: bytes, *, target: int | None = None, stride: int | None = None) -> int:
        pad = (-self.length) % 4  # every view starts 4-byte aligned
        if pad:
            self.chunks.append(b"\0" * pad)
            self.length += pad
        v: dict[str, Any] = {"buffer": 0, "byteOffset": self.length, "byteLength": len(data)}
        if target is not None:
            v["target"] = target
        if stride is not None:
            v["byteStride"] = stride
        self.chunks.append(data)
        self.length += len(data)
        self.views.append(v)
        return len(self.views) - 1

    def accessor(
        self,
        arr: np.ndarray,
        *,
        kind: str,
        target: int | None = None,
        minmax: bool = False,
        normalized: bool = False,
    ) -> int:
        ctype = {np.float32: _FLOAT, np.uint16: _USHORT, np.uint32: _UINT, np.uint8: _UBYTE}[arr.dtype.type]
        arr = np.ascontiguousarray(arr)
        ncomp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[kind]
        count = arr.size // ncomp
        stride = arr.itemsize * ncomp if target == _ARRAY_BUFFER else None
        view = self.view(arr.tobytes(), target=target, stride=stride)
        acc: dict[str, Any] = {
            "bufferView": view,
            "byteOffset": 0,
            "componentType": ctype,
            "count": int(count),
            "type": kind,
        }
        if normalized:
            acc["normalized"] = True
        if minmax:
            flat = arr.reshape(count, ncomp)
            cast = float if ctype == _FLOAT else int
            acc["min"] = [cast(x) for x in flat.min(axis=0)]
            acc["max"] = [cast(x) for x in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def accessor_in(
        self,
        view: int,
        byte_offset: int,
        count: int,
        *,
        kind: str,
        minmax: tuple[list[float], list[float]] | None = None,
    ) -> int:
        """A float accessor on part of an existing view (many small animation samplers)."""
        acc: dict[str, Any] = {
            "bufferView": view,
            "byteOffset": int(byte_offset),
            "componentType": _FLOAT,
            "count": int(count),
            "type": kind,
        }
        if minmax is not None:
            acc["min"], acc["max"] = minmax
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def blob(self) -> bytes:
        data = b"".join(self.chunks)
        return data + b"\0" * ((-len(data)) % 4)



def _png_bytes(texture: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(texture)).save(buf, format="PNG", optimize=False)
    return buf.getvalue()


def _surface(
    out: _Bin, model: TargetModel, base32: np.ndarray, normals: np.ndarray, name: str
) -> tuple[dict[str, int], dict[str, Any], tuple[list[str], list[Any], list[Any], list[Any]]]:
    """POSITION / NORMAL / TEXCOORD_0 or COLOR_0 accessors and the material (texture embedded)."""
    attrs: dict[str, int] = {
        "POSITION": out.accessor(base32, kind="VEC3", target=_ARRAY_BUFFER, minmax=True),
        "NORMAL": out.accessor(normals, kind="VEC3", target=_ARRAY_BUFFER),
    }
    material: dict[str, Any] = {
        "name": f"{name}-material",
        "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0},
        "doubleSided": True,
    }
    extensions_used: list[str] = []
    images: list[dict[str, Any]] = []
    textures: list[dict[str, Any]] = []
    samplers: list[dict[str, Any]] = []
    blend = False
    if model.texture is not None and model.uvs is not None:
        attrs["TEXCOORD_0"] = out.accessor(
            np.asarray(model.uvs, np.float32), kind="VEC2", target=_ARRAY_BUFFER
        )
        tex = np.asarray(model.texture)
        blend = tex.shape[2] == 4 and bool((tex[:, :, 3] < 255).any())
        images.append({"bufferView": out.view(_png_bytes(tex)), "mimeType": "image/png"})
        samplers.append(
            {
                "magFilter": _LINEAR,
                "minFilter": _LINEAR_MIPMAP_LINEAR,
                "wrapS": _CLAMP,
                "wrapT": _CLAMP,
            }
        )
        textures.append({"sampler": 0, "source": 0})
        material["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
    elif model.colors is not None:
        col = np.ascontiguousarray(model.colors, dtype=np.uint8)
        attrs["COLOR_0"] = out.accessor(col, kind="VEC4", target=_ARRAY_BUFFER, normalized=True)
        blend = bool((col[:, 3] < 255).any())
    else:
        material["pbrMetallicRoughness"]["baseColorFactor"] = list(DEFAULT_MESH_COLOR)
    material["alphaMode"] = "BLEND" if blend else "OPAQUE"
    if not model.is_3d:
        material["extensions"] = {"KHR_materials_unlit": {}}
        extensions_used.append("KHR_materials_unlit")
    return attrs, material, (extensions_used, images, textures, samplers)


def _oriented_triangles(model: TargetModel, ref: np.ndarray) -> np.ndarray:
    """Triangles: pictures face +Z (the viewer), 3D meshes keep their winding."""
    tris = np.asarray(model.triangles, dtype=np.int64).copy()
    if not model.is_3d:
        a, b, c = ref[tris[:, 0]], ref[tris[:, 1]], ref[tris[:, 2]]
        area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        flip = area < 0
        tris[flip] = tris[flip][:, [0, 2, 1]]
    return tris


def _glb_bytes(doc: dict[str, Any], out: _Bin) -> bytes:
    """The JSON document and the binary chunk as one .glb."""
    blob = out.blob()
    doc["buffers"] = [{"byteLength": len(blob)}]
    doc["bufferViews"] = out.views
    doc["accessors"] = out.accessors
    js = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    js += b" " * ((-len(js)) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    return b"".join(
        [
            struct.pack("<4sII", b"glTF", 2, total),
            struct.pack("<I4s", len(js), b"JSON"),
            js,
            struct.pack("<I4s", len(blob), b"BIN\0"),
            blob,
        ]
    )



def _quat_z(a: np.ndarray) -> np.ndarray:
    """Rotations about +Z by angles (…,) as (…, 4) x, y, z, w quaternions, float32."""
    q = np.zeros((*np.shape(a), 4), np.float32)
    q[..., 2] = np.sin(np.asarray(a) / 2)
    q[..., 3] = np.cos(np.asarray(a) / 2)
    return q

