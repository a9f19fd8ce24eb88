"""glTF 2.0 binary (.glb) export of a target model with its whole retargeted animation.

Layout (standard glTF 2.0 only, so three.js, Blender, Babylon.js … play it):

* one node holding one mesh: POSITION, NORMAL, TEXCOORD_0 (or COLOR_0), indices;
  the texture embedded as PNG (alphaMode BLEND when it has transparency), double-sided;
  picture models also carry ``KHR_materials_unlit`` (optional: viewers without it fall
  back to the PBR material) so that they look like the picture;
* global motion: the node's ``translation`` and ``rotation`` (about the view axis), one
  key per output frame;
* local deformation: PCA morph targets of the vertices in the node's frame, with one
  ``weights`` key per output frame; as few targets as keep the largest vertex error
  under ``tolerance × body length`` (default 0.05 %), at most ``max_targets``. Weights
  are rescaled to 0..1 (Blender's default shape-key range). 3D models also get NORMAL
  targets, fitted by least squares to the per-frame normals, so the lighting follows the
  bending.

Axes: the world (x right, y down, z toward the viewer, animation units) maps to glTF
metres as ``X = (x − w/2)·s``, ``Y = (h/2 − y)·s``, ``Z = z·s`` with
``s = metres_per_unit`` (default 1 mm per unit): a viewer's default front camera (looking
down −Z, Y up) sees the same picture as the top-view renders, centred. The mapping is
recorded in ``scenes[0].extras.fishmocap``. See docs/rendering.md for the reasoning.
"""

from __future__ import annotations

import io
import json
import os
import struct
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._atomic import write_bytes_atomic
from ..errors import FishmocapError
from ..model import TargetModel
from .gl import DEFAULT_MESH_COLOR, _incidence, vertex_normals

__all__ = ["GlbInfo", "GltfExportError", "export_glb", "glb_world_mapping"]

PathLike = str | os.PathLike[str]

_FLOAT, _USHORT, _UINT, _UBYTE = 5126, 5123, 5125, 5121
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_LINEAR, _LINEAR_MIPMAP_LINEAR, _CLAMP = 9729, 9987, 33071
#: frames used to build the PCA basis (all frames are projected and checked)
_PCA_FRAMES = 400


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
    """

    n_frames: int
    n_targets: int
    max_error: float
    max_error_fraction: float
    n_bytes: int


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
        ctype = {np.float32: _FLOAT, np.uint16: _USHORT, np.uint32: _UINT, np.uint8: _UBYTE}[
            arr.dtype.type
        ]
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

    def blob(self) -> bytes:
        data = b"".join(self.chunks)
        return data + b"\0" * ((-len(data)) % 4)


def _kabsch_z(ref: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the rotation about z and translation best mapping ``ref`` onto ``pts``.

    ref : (V, 3) centred; pts : (N, V, 3). Returns angles (N,) and translations (N, 3).
    """
    t = pts.mean(axis=1)
    q = pts - t[:, None, :]
    dot = np.einsum("vi,nvi->n", ref[:, :2], q[:, :, :2])
    cross = np.einsum("v,nv->n", ref[:, 0], q[:, :, 1]) - np.einsum(
        "v,nv->n", ref[:, 1], q[:, :, 0]
    )
    return np.arctan2(cross, dot), t


def _rotate_z(p: np.ndarray, angle: np.ndarray, *, inverse: bool = False) -> np.ndarray:
    """Rotate (N, V, 3) points about z by per-frame angles (N,)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    if inverse:
        s = -s
    out = p.copy()
    out[:, :, 0] = c * p[:, :, 0] - s * p[:, :, 1]
    out[:, :, 1] = s * p[:, :, 0] + c * p[:, :, 1]
    return out


def _pca_basis(d: np.ndarray, k_max: int) -> np.ndarray:
    """Orthonormal rows spanning the main directions of the rows of ``d`` (N, D)."""
    n = d.shape[0]
    sub = d if n <= _PCA_FRAMES else d[np.linspace(0, n - 1, _PCA_FRAMES).round().astype(int)]
    gram = sub @ sub.T  # (n, n): cheap when frames ≪ coordinates
    evals, evecs = np.linalg.eigh(gram)
    order = np.argsort(evals)[::-1]
    evals, evecs = evals[order], evecs[:, order]
    keep = evals > max(evals[0], 0.0) * 1e-12 if evals.size else np.zeros(0, bool)
    k = int(min(k_max, keep.sum()))
    if k == 0:
        return np.zeros((0, d.shape[1]))
    return (evecs[:, :k].T @ sub) / np.sqrt(evals[:k])[:, None]  # orthonormal rows


def _choose_targets(
    d: np.ndarray, basis: np.ndarray, n_vertices: int, tol: float
) -> tuple[int, np.ndarray]:
    """Fewest leading basis rows whose reconstruction keeps every vertex within ``tol``.

    Bisection over the count (the residual shrinks as rows are added; the exported file is
    checked exactly afterwards). Returns (k, weights (N, k_all)).
    """
    w = d @ basis.T
    d32, w32, b32 = d.astype(np.float32), w.astype(np.float32), basis.astype(np.float32)

    def max_err(k: int) -> float:  # float32 is plenty for choosing k (halves memory traffic)
        r = (d32 - w32[:, :k] @ b32[:k]).reshape(len(d), n_vertices, 3)
        return float(np.sqrt(np.einsum("nvi,nvi->nv", r, r).max()))

    if max_err(len(basis)) > tol:
        return len(basis), w
    lo, hi = 0, len(basis)  # invariant: hi meets the tolerance
    while lo < hi:
        mid = (lo + hi) // 2
        if max_err(mid) <= tol:
            hi = mid
        else:
            lo = mid + 1
    return hi, w


def _png_bytes(texture: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(texture)).save(buf, format="PNG", optimize=False)
    return buf.getvalue()


def export_glb(
    model: TargetModel,
    animation: Any,
    path: PathLike,
    *,
    metres_per_unit: float = 1e-3,
    tolerance: float = 5e-4,
    max_targets: int = 96,
    name: str = "fish",
) -> GlbInfo:
    """Write ``model`` and its animation as one glTF 2.0 binary file (atomic).

    Parameters
    ----------
    model : TargetModel
        The model the animation was retargeted onto (same vertex count and order).
    animation : Animation
        ``vertices`` (N, V, 2|3) world positions, ``fps``, ``world_size``.
    path : str or PathLike
        Output ``.glb`` path.
    metres_per_unit : float
        glTF is in metres; world units (source px × scale_k) are scaled by this.
    tolerance : float
        Largest allowed vertex error, as a fraction of the body length
        (``model.skeleton.body_len``); more morph targets are used until it holds.
    max_targets : int
        Cap on morph targets; if the tolerance is not met with this many a
        ``RuntimeWarning`` says so (the file is still written).
    name : str
        Node, mesh and animation name.

    Returns
    -------
    GlbInfo
        Key count, morph targets and the measured reconstruction error.
    """
    if not isinstance(model, TargetModel):
        raise GltfExportError(f"model: expected a TargetModel, got {type(model).__name__}")
    verts = np.asarray(getattr(animation, "vertices", None), dtype=np.float64)
    n_v = model.n_vertices
    if verts.ndim != 3 or verts.shape[1] != n_v or verts.shape[2] not in (2, 3):
        raise GltfExportError(
            f"animation.vertices: expected (N, {n_v}, 2|3) for this model, got {verts.shape}"
        )
    if not np.all(np.isfinite(verts)):
        raise GltfExportError("animation.vertices: contain non-finite coordinates")
    fps = float(animation.fps)
    if not (np.isfinite(fps) and fps > 0):
        raise GltfExportError(f"animation.fps: expected a positive number, got {fps!r}")
    if not (metres_per_unit > 0 and np.isfinite(metres_per_unit)):
        raise GltfExportError(f"metres_per_unit: expected > 0, got {metres_per_unit!r}")
    n_frames = verts.shape[0]
    if verts.shape[2] == 2:
        z = model.vertices[:, 2] if model.is_3d else np.zeros(n_v)
        verts = np.concatenate([verts, np.broadcast_to(z, (n_frames, n_v))[..., None]], axis=2)

    scale, offset = glb_world_mapping(tuple(animation.world_size), metres_per_unit)
    g = verts * scale + offset  # (N, V, 3) glTF metres
    s = float(metres_per_unit)
    body_len = float(model.skeleton.body_len)
    tol = tolerance * body_len * s  # in metres

    # reference shape: the model at rest, in glTF axes, centred
    ref = np.zeros((n_v, 3))
    ref[:, : model.vertices.shape[1]] = model.vertices
    ref = ref * scale
    ref -= ref.mean(axis=0)

    # global motion: rotation about the view axis + translation (2D Procrustes per frame)
    angle, trans = _kabsch_z(ref, g)
    angle = np.unwrap(angle)
    local = _rotate_z(g - trans[:, None, :], angle, inverse=True)  # (N, V, 3)

    # local deformation: mean shape + PCA morph targets
    mean = local.mean(axis=0)
    d = (local - mean).reshape(n_frames, -1)
    basis = _pca_basis(d, max_targets)
    k, w_all = _choose_targets(d, basis, n_v, tol)
    basis, weights = basis[:k], w_all[:, :k]
    targets = basis.reshape(k, n_v, 3)
    # weights → 0..1: w = lo + (hi − lo) w', so base += Σ lo T, T' = (hi − lo) T
    lo, hi = weights.min(axis=0), weights.max(axis=0)
    span = np.where(hi - lo > 1e-12, hi - lo, 1.0)
    base = mean + np.einsum("k,kvi->vi", lo, targets)
    targets = targets * span[:, None, None]
    weights = (weights - lo) / span

    base32 = base.astype(np.float32)
    targets32 = targets.astype(np.float32)
    weights32 = weights.astype(np.float32)
    ang32 = angle.astype(np.float32)
    quat = np.zeros((n_frames, 4), np.float32)  # about +Z; unwrapped ⇒ continuous signs
    quat[:, 2] = np.sin(ang32 / 2)
    quat[:, 3] = np.cos(ang32 / 2)
    trans32 = trans.astype(np.float32)

    # what a viewer reconstructs, in float32, against the animation
    rec_local = base32[None] + np.einsum("nk,kvi->nvi", weights32, targets32)
    qa = 2.0 * np.arctan2(quat[:, 2].astype(np.float64), quat[:, 3].astype(np.float64))
    rec = _rotate_z(rec_local.astype(np.float64), qa) + trans32[:, None, :]
    max_err = float(np.sqrt(((rec - g) ** 2).sum(axis=2)).max()) / s
    frac = max_err / body_len if body_len > 0 else float("inf")
    if frac > tolerance:
        warnings.warn(
            f"glTF export: {k} morph targets leave a {100 * frac:.3f} % vertex error "
            f"(tolerance {100 * tolerance:.3f} %); raise max_targets for a closer fit",
            RuntimeWarning,
            stacklevel=2,
        )

    # triangles: pictures face +Z (the viewer), 3D meshes keep their winding
    tris = np.asarray(model.triangles, dtype=np.int64).copy()
    if not model.is_3d:
        p = ref
        a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
        area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        flip = area < 0
        tris[flip] = tris[flip][:, [0, 2, 1]]
    inc = _incidence(tris, n_v)
    normals = vertex_normals(base32, tris, incidence=inc)

    out = _Bin()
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

    if n_v < 65535:
        idx = out.accessor(
            tris.astype(np.uint16).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER
        )
    else:
        idx = out.accessor(
            tris.astype(np.uint32).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER
        )

    primitive: dict[str, Any] = {"attributes": attrs, "indices": idx, "material": 0, "mode": 4}
    mesh: dict[str, Any] = {"name": name, "primitives": [primitive]}
    if k:
        target_list = []
        fit_normals = model.is_3d
        if fit_normals:
            # NORMAL targets: least-squares fit of every frame's normal change to its weights
            nrm = np.stack(
                [vertex_normals(f, tris, incidence=inc) for f in local.astype(np.float32)]
            )
            dn = (nrm - normals[None]).reshape(n_frames, -1)
            wt = weights32.astype(np.float64)
            gram = wt.T @ wt + 1e-9 * np.eye(k)  # normal equations: K × K, cheap
            ntargets = np.linalg.solve(gram, wt.T @ dn)
            ntargets32 = ntargets.reshape(k, n_v, 3).astype(np.float32)
        for j in range(k):
            t: dict[str, int] = {
                "POSITION": out.accessor(
                    targets32[j], kind="VEC3", target=_ARRAY_BUFFER, minmax=True
                )
            }
            if fit_normals:
                t["NORMAL"] = out.accessor(ntargets32[j], kind="VEC3", target=_ARRAY_BUFFER)
            target_list.append(t)
        primitive["targets"] = target_list
        mesh["weights"] = [float(x) for x in weights32[0]]
        mesh["extras"] = {"targetNames": [f"pca_{j:02d}" for j in range(k)]}

    # animation: one key per output frame
    times = (np.arange(n_frames, dtype=np.float64) / fps).astype(np.float32)
    t_acc = out.accessor(times, kind="SCALAR", minmax=True)
    samplers_anim = [
        {"input": t_acc, "output": out.accessor(trans32, kind="VEC3"), "interpolation": "LINEAR"},
        {"input": t_acc, "output": out.accessor(quat, kind="VEC4"), "interpolation": "LINEAR"},
    ]
    channels = [
        {"sampler": 0, "target": {"node": 0, "path": "translation"}},
        {"sampler": 1, "target": {"node": 0, "path": "rotation"}},
    ]
    if k:
        samplers_anim.append(
            {
                "input": t_acc,
                "output": out.accessor(weights32.ravel(), kind="SCALAR"),
                "interpolation": "LINEAR",
            }
        )
        channels.append({"sampler": 2, "target": {"node": 0, "path": "weights"}})

    node: dict[str, Any] = {
        "name": name,
        "mesh": 0,
        "translation": [float(x) for x in trans32[0]],
        "rotation": [float(x) for x in quat[0]],
    }
    if k:
        node["weights"] = [float(x) for x in weights32[0]]
    from .. import __version__

    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"fishmocap {__version__}"},
        "scene": 0,
        "scenes": [
            {
                "name": name,
                "nodes": [0],
                "extras": {
                    "fishmocap": {
                        "world_size": [float(x) for x in animation.world_size],
                        "metres_per_unit": s,
                        "axes": "X = (x - w/2) * s, Y = (h/2 - y) * s, Z = z * s",
                        "fps": fps,
                        "frames": int(n_frames),
                        "morph_targets": int(k),
                        "max_vertex_error": max_err,
                        "max_vertex_error_fraction_of_body_length": frac,
                    }
                },
            }
        ],
        "nodes": [node],
        "meshes": [mesh],
        "materials": [material],
        "animations": [{"name": f"{name}-swim", "samplers": samplers_anim, "channels": channels}],
    }
    if images:
        doc.update(images=images, textures=textures, samplers=samplers)
    if extensions_used:
        doc["extensionsUsed"] = extensions_used
    blob = out.blob()
    doc["buffers"] = [{"byteLength": len(blob)}]
    doc["bufferViews"] = out.views
    doc["accessors"] = out.accessors

    js = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    js += b" " * ((-len(js)) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    glb = b"".join(
        [
            struct.pack("<4sII", b"glTF", 2, total),
            struct.pack("<I4s", len(js), b"JSON"),
            js,
            struct.pack("<I4s", len(blob), b"BIN\0"),
            blob,
        ]
    )
    write_bytes_atomic(path, glb)
    return GlbInfo(
        n_frames=int(n_frames),
        n_targets=int(k),
        max_error=max_err,
        max_error_fraction=frac,
        n_bytes=len(glb),
    )
