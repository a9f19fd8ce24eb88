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
from .gl import DEFAULT_MESH_COLOR, vertex_normals
from .rig import fit_rig, rest_points

__all__ = ["GlbInfo", "GltfExportError", "export_glb", "glb_world_mapping", "resample_frames", "source_fps"]

PathLike = str | os.PathLike[str]

_FLOAT, _USHORT, _UINT, _UBYTE = 5126, 5123, 5125, 5121
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_LINEAR, _LINEAR_MIPMAP_LINEAR, _CLAMP = 9729, 9987, 33071
#: frames used to build the PCA basis (all frames are projected and checked)
_PCA_FRAMES = 2000
#: JSON a residual joint adds (node, two accessors, sampler, channel, skin entry)
_JSON_BYTES_PER_JOINT = 400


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


def _kabsch_z(ref: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the rotation about z and translation best mapping ``ref`` onto ``pts``.

    ref : (V, 3) centred; pts : (N, V, 3). Returns angles (N,) and translations (N, 3).
    """
    t = pts.mean(axis=1)
    q = pts - t[:, None, :]
    dot = np.einsum("vi,nvi->n", ref[:, :2], q[:, :, :2])
    cross = np.einsum("v,nv->n", ref[:, 0], q[:, :, 1]) - np.einsum("v,nv->n", ref[:, 1], q[:, :, 0])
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


def _orthonormal_columns(y: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the span of ``y``'s columns (Cholesky-QR style, twice).

    From the small Gram matrix instead of a Householder QR, which OpenBLAS runs slowly on
    tall, thin blocks; directions below 1e-7 of the largest (relative) are dropped.
    """
    y = y / np.maximum(np.linalg.norm(y, axis=0), 1e-300)
    for _ in range(2):
        w, u = np.linalg.eigh(y.T @ y)
        ok = w > max(w[-1], 0.0) * 1e-14
        y = y @ (u[:, ok] / np.sqrt(w[ok]))
    return y


def _top_eigh(a: np.ndarray, k: int, *, iters: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest eigenpairs of the symmetric PSD ``a`` (n, n), largest first.

    Block subspace iteration (seeded, so exports are reproducible) with 16 extra
    vectors and a Rayleigh–Ritz step: (n, n) × (n, k + 16) products instead of a full
    O(n³) eigendecomposition (3–5 s for 1,800 frames). Dense below 300 frames.
    """
    n = len(a)
    if n <= 300 or k + 16 >= n // 2:
        evals, evecs = np.linalg.eigh(a)
        return evals[::-1][:k], evecs[:, ::-1][:, :k]
    q = np.random.default_rng(0).standard_normal((n, k + 16))
    for i in range(iters + 1):
        q = _orthonormal_columns(a @ q if i < iters else q)
    evals, u = np.linalg.eigh(q.T @ a @ q)
    return evals[::-1][:k], (q @ u)[:, ::-1][:, :k]


def _pca_basis(d: np.ndarray, k_max: int) -> np.ndarray:
    """Orthonormal rows spanning the main directions of the rows of ``d`` (N, D).

    The Gram matrix of (at most ``_PCA_FRAMES``) frames is formed in float32 (the cost),
    its eigenvectors in float64; rows are re-orthonormalised, so float32 noise in the
    smallest components only makes them slightly less optimal (every frame is projected
    and its residual measured exactly afterwards).
    """
    n = d.shape[0]
    if k_max <= 0 or n == 0:
        return np.zeros((0, d.shape[1]))
    sub = d if n <= _PCA_FRAMES else d[np.linspace(0, n - 1, _PCA_FRAMES).round().astype(int)]
    s32 = sub.astype(np.float32)
    gram = (s32 @ s32.T).astype(np.float64)  # (n, n): cheap when frames ≪ coordinates
    evals, evecs = _top_eigh(gram, min(k_max, len(gram)))
    keep = evals > max(evals[0], 0.0) * 1e-9
    k = int(keep.sum())
    if k == 0:
        return np.zeros((0, d.shape[1]))
    rows = (evecs[:, :k].T @ sub) / np.sqrt(evals[:k])[:, None]
    # symmetric re-orthonormalisation, (R Rᵀ)^(-1/2) R: k × k work, keeps the order
    ev, u = np.linalg.eigh(rows @ rows.T)
    return (u / np.sqrt(np.maximum(ev, 1e-30))) @ u.T @ rows


def _dilate(mask: np.ndarray) -> np.ndarray:
    """``mask`` (N, …) grown by one frame before and after every True."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    return out


@dataclass(frozen=True)
class _Costs:
    """Bytes the file spends per morph target, residual joint, residual key, for the skin."""

    target: float
    joint: float
    key: float
    skin: float


def _choose_rank(
    d: np.ndarray,
    basis: np.ndarray,
    n_vertices: int,
    tol: float,
    costs: _Costs | None,
    *,
    step: int = 8,
) -> tuple[int, np.ndarray]:
    """How many leading basis rows to keep. Returns (k, weights (N, k_all)).

    ``costs`` None (no residual joints): the fewest rows that keep every vertex of every
    frame within ``tol`` (all of them if none does). Otherwise the count, on a grid of
    ``step`` (refined to 1 where PCA alone meets the tolerance), whose file is smallest:
    k targets plus one residual joint per vertex that is ever further than ``tol`` off and
    one key for each such vertex-frame and its two neighbours (zero keys). The residual
    shrinks as rows are added; float32 is plenty for choosing (the exported file's error
    is measured exactly afterwards).
    """
    w = d @ basis.T
    n, k_all = len(d), len(basis)
    w32, b32 = w.astype(np.float32), basis.astype(np.float32)
    r = d.astype(np.float32)
    tol2 = float(tol) ** 2

    def over() -> np.ndarray:
        rv = r.reshape(n, n_vertices, 3)
        return np.einsum("nvi,nvi->nv", rv, rv) > tol2

    def fit_at(k_from: int, k_to: int) -> None:
        if k_to > k_from:
            r[:] -= w32[:, k_from:k_to] @ b32[k_from:k_to]
        elif k_to < k_from:
            r[:] += w32[:, k_to:k_from] @ b32[k_to:k_from]

    if costs is None:
        fit_at(0, k_all)
        if over().any():
            return k_all, w
        lo, hi, at = 0, k_all, k_all  # invariant: hi meets the tolerance
        while lo < hi:
            mid = (lo + hi) // 2
            fit_at(at, mid)
            at = mid
            if over().any():
                lo = mid + 1
            else:
                hi = mid
        return hi, w

    best_k, best_cost = k_all, float("inf")
    prev, at = -1, 0
    grid = sorted({*range(0, k_all + 1, max(1, step)), k_all})
    for k in grid:
        if k * costs.target >= best_cost:
            break  # more targets only cost more
        fit_at(at, k)
        at = k
        m = over()
        if not m.any():
            # PCA alone suffices from k on: the fewest in (prev, k], no joints
            k0 = k
            for j in range(k - 1, prev, -1):
                fit_at(at, j)
                at = j
                if over().any():
                    break
                k0 = j
            if k0 * costs.target < best_cost:
                best_k, best_cost = k0, k0 * costs.target
            break
        cost = (
            k * costs.target
            + costs.skin
            + int(m.any(axis=0).sum()) * costs.joint
            + int(_dilate(m).sum()) * costs.key
        )
        if cost < best_cost:
            best_k, best_cost = k, cost
        prev = k
    return best_k, w


def _png_bytes(texture: np.ndarray) -> bytes:
    from PIL import Image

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


def export_glb(
    model: TargetModel,
    animation: Any,
    path: PathLike,
    *,
    metres_per_unit: float = 1e-3,
    tolerance: float = 5e-4,
    max_targets: int = 128,
    residual_joints: bool = True,
    name: str = "fish",
    rig: bool = False,
    fps: float | None = None,
    correctives: int = 12,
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
        (``model.skeleton.body_len``), on every output frame.
    max_targets : int
        Cap on morph targets (three.js blends all of them at once; each costs one
        uniform and one layer of its morph texture, WebGL 2 guarantees 256 of each).
    residual_joints : bool
        Where the morph targets leave a vertex further than the tolerance (frames the
        fold guard relaxed), add that vertex's exact residual as the animated translation
        of a joint of its own (a skin; every other vertex follows the root joint).
        The number of targets is then the one giving the smallest file. False: morph
        targets only, and a ``RuntimeWarning`` when ``max_targets`` cannot meet the
        tolerance (the file is still written).
    name : str
        Node, mesh and animation name.
    rig : bool
        Write an editable rig instead of the exact layout: a skeleton on the control
        points (about 20 bones named as in the motion file), fitted skin weights (≤ 4
        bones a vertex), bone rotations/translations per key and ``correctives`` PCA
        shape keys for what the skin leaves (:mod:`fishmocap.render.rig`). Needs the
        animation's ``controls``. ``tolerance``, ``max_targets`` and ``residual_joints``
        do not apply; the error is reported instead (``GlbInfo``).
    fps : float or None
        Key rate. None: every output frame for the exact layout; the source's rate
        (``animation.fps / (interp + 1)``) for the rig, so that keys land on whole frames
        of a scene at that rate. Otherwise the animation is resampled (linearly) to keys
        at ``k / fps`` s over the clip's duration.
    correctives : int
        Rig only: corrective shape keys (0: none).

    Returns
    -------
    GlbInfo
        Key count, morph targets, residual joints (or bones) and the measured error.
    """
    if not isinstance(model, TargetModel):
        raise GltfExportError(f"model: expected a TargetModel, got {type(model).__name__}")
    verts = np.asarray(getattr(animation, "vertices", None), dtype=np.float64)
    n_v = model.n_vertices
    if verts.ndim != 3 or verts.shape[1] != n_v or verts.shape[2] not in (2, 3):
        raise GltfExportError(
            f"animation.vertices: expected (N, {n_v}, 2|3) for this model, got {verts.shape}"
        )
    if verts.shape[0] == 0:
        raise GltfExportError("animation.vertices: no frames")
    if not np.all(np.isfinite(verts)):
        raise GltfExportError("animation.vertices: contain non-finite coordinates")
    key_fps = fps
    fps = float(animation.fps)
    if not (np.isfinite(fps) and fps > 0):
        raise GltfExportError(f"animation.fps: expected a positive number, got {fps!r}")
    if not (metres_per_unit > 0 and np.isfinite(metres_per_unit)):
        raise GltfExportError(f"metres_per_unit: expected > 0, got {metres_per_unit!r}")
    if not (tolerance > 0 and np.isfinite(tolerance)):
        raise GltfExportError(f"tolerance: expected > 0, got {tolerance!r}")
    if int(max_targets) != max_targets or max_targets < 0:
        raise GltfExportError(f"max_targets: expected an integer >= 0, got {max_targets!r}")
    max_targets = int(max_targets)
    if int(correctives) != correctives or correctives < 0:
        raise GltfExportError(f"correctives: expected an integer >= 0, got {correctives!r}")
    controls = {k: np.asarray(v, np.float64) for k, v in (getattr(animation, "controls", None) or {}).items()}
    if rig and key_fps is None:
        key_fps = source_fps(animation)
    if key_fps is not None:
        if not (np.isfinite(key_fps) and key_fps > 0):
            raise GltfExportError(f"fps: expected a positive number, got {key_fps!r}")
        fps = float(key_fps)
        verts, controls = resample_frames(verts, controls, float(animation.fps), fps)
    n_frames = verts.shape[0]
    if verts.shape[2] == 2:
        z = model.vertices[:, 2] if model.is_3d else np.zeros(n_v)
        verts = np.concatenate([verts, np.broadcast_to(z, (n_frames, n_v))[..., None]], axis=2)

    scale, offset = glb_world_mapping(tuple(animation.world_size), metres_per_unit)
    g = verts * scale + offset  # (N, V, 3) glTF metres
    del verts
    s = float(metres_per_unit)
    body_len = float(model.skeleton.body_len)
    tol = tolerance * body_len * s  # in metres
    if rig:
        glb, info = _rig_glb(model, animation, g, controls, scale, fps, int(correctives), name)
        write_bytes_atomic(path, glb)
        return info

    # reference shape: the model at rest, in glTF axes, centred
    ref = np.zeros((n_v, 3))
    ref[:, : model.vertices.shape[1]] = model.vertices
    ref = ref * scale
    ref -= ref.mean(axis=0)

    # global motion: rotation about the view axis + translation (2D Procrustes per frame),
    # stored in float32; the local frame is the one a viewer's float32 keys define
    angle, trans = _kabsch_z(ref, g)
    ang32 = np.unwrap(angle).astype(np.float32)
    quat = np.zeros((n_frames, 4), np.float32)  # about +Z; unwrapped ⇒ continuous signs
    quat[:, 2] = np.sin(ang32 / 2)
    quat[:, 3] = np.cos(ang32 / 2)
    trans32 = trans.astype(np.float32)
    qa = 2.0 * np.arctan2(quat[:, 2].astype(np.float64), quat[:, 3].astype(np.float64))
    local = _rotate_z(g - trans32[:, None, :].astype(np.float64), qa, inverse=True)  # (N, V, 3)

    # local deformation: mean shape + PCA morph targets (+ residual joints)
    mean = local.mean(axis=0)
    d = (local - mean).reshape(n_frames, -1)
    basis = _pca_basis(d, max_targets)
    costs = None
    if residual_joints:
        costs = _Costs(
            target=n_v * 12 * (2 if model.is_3d else 1) + n_frames * 4 + 140,
            joint=_JSON_BYTES_PER_JOINT,
            key=16,
            skin=n_v * 12 + 400,
        )
    k, w_all = _choose_rank(d, basis, n_v, 0.95 * tol, costs)
    del d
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

    # what the morph targets give a viewer (float32), and what is left of each vertex
    rec_local = base32[None] + (weights32 @ targets32.reshape(k, 3 * n_v)).reshape(n_frames, n_v, 3)
    resid = local - rec_local  # (N, V, 3) float64
    err2 = np.einsum("nvi,nvi->nv", resid, resid)
    # residual joints: every vertex-frame further off than the tolerance gets its exact
    # residual as a key of the vertex's own joint; the frames either side get a zero key,
    # so frames without a key of that joint interpolate 0 (they were within tolerance)
    fix = err2 > tol * tol if residual_joints else np.zeros(err2.shape, bool)
    jv = np.flatnonzero(fix.any(axis=0))  # vertices with a joint
    corr = np.zeros((n_frames, len(jv), 3), np.float32)
    if len(jv):
        sub_fix = fix[:, jv]
        corr[sub_fix] = resid[:, jv][sub_fix]
        resid[:, jv] -= np.where(sub_fix[..., None], corr.astype(np.float64), 0.0)
    # the viewer's world positions: rotate(local + joint), + translation; local frame is
    # exact by construction, so the error is the remaining residual's length
    max_err = float(np.sqrt(np.einsum("nvi,nvi->nv", resid, resid).max())) / s
    del resid, rec_local
    frac = max_err / body_len if body_len > 0 else float("inf")
    if frac > tolerance:
        warnings.warn(
            f"glTF export: {k} morph targets leave a {100 * frac:.3f} % vertex error "
            f"(tolerance {100 * tolerance:.3f} %); raise max_targets or allow "
            "residual_joints for a closer fit",
            RuntimeWarning,
            stacklevel=2,
        )

    tris = _oriented_triangles(model, ref)
    normals = vertex_normals(base32, tris)

    out = _Bin()
    attrs, material, extras = _surface(out, model, base32, normals, name)
    extensions_used, images, textures, samplers = extras
    if len(jv):
        # skin: joint 0 is the root (the global motion), joint 1 + j moves vertex jv[j]
        joints = np.zeros((n_v, 4), np.uint16 if len(jv) + 1 > 256 else np.uint8)
        joints[jv, 0] = np.arange(1, len(jv) + 1)
        skin_w = np.zeros((n_v, 4), np.uint8)
        skin_w[:, 0] = 255
        attrs["JOINTS_0"] = out.accessor(joints, kind="VEC4", target=_ARRAY_BUFFER)
        attrs["WEIGHTS_0"] = out.accessor(skin_w, kind="VEC4", target=_ARRAY_BUFFER, normalized=True)

    if n_v < 65535:
        idx = out.accessor(tris.astype(np.uint16).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER)
    else:
        idx = out.accessor(tris.astype(np.uint32).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER)

    primitive: dict[str, Any] = {"attributes": attrs, "indices": idx, "material": 0, "mode": 4}
    mesh: dict[str, Any] = {"name": name, "primitives": [primitive]}
    if k:
        target_list = []
        fit_normals = model.is_3d
        if fit_normals:
            # NORMAL targets: least-squares fit of every frame's normal change to its weights
            nrm = np.stack([vertex_normals(f, tris) for f in local.astype(np.float32)])
            dn = (nrm - normals[None]).reshape(n_frames, -1)
            wt = weights32.astype(np.float64)
            gram = wt.T @ wt + 1e-9 * np.eye(k)  # normal equations: K × K, cheap
            ntargets = np.linalg.solve(gram, wt.T @ dn)
            ntargets32 = ntargets.reshape(k, n_v, 3).astype(np.float32)
        for j in range(k):
            t: dict[str, int] = {
                "POSITION": out.accessor(targets32[j], kind="VEC3", target=_ARRAY_BUFFER, minmax=True)
            }
            if fit_normals:
                t["NORMAL"] = out.accessor(ntargets32[j], kind="VEC3", target=_ARRAY_BUFFER)
            target_list.append(t)
        primitive["targets"] = target_list
        mesh["weights"] = [float(x) for x in weights32[0]]
        mesh["extras"] = {"targetNames": [f"pca_{j:02d}" for j in range(k)]}

    # animation: one key per output frame on the global motion and the weights
    mover = 1 if len(jv) else 0  # the node that carries the global motion
    times = (np.arange(n_frames, dtype=np.float64) / fps).astype(np.float32)
    t_acc = out.accessor(times, kind="SCALAR", minmax=True)
    samplers_anim = [
        {"input": t_acc, "output": out.accessor(trans32, kind="VEC3"), "interpolation": "LINEAR"},
        {"input": t_acc, "output": out.accessor(quat, kind="VEC4"), "interpolation": "LINEAR"},
    ]
    channels = [
        {"sampler": 0, "target": {"node": mover, "path": "translation"}},
        {"sampler": 1, "target": {"node": mover, "path": "rotation"}},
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

    node: dict[str, Any] = {"name": name, "mesh": 0}
    if k:
        node["weights"] = [float(x) for x in weights32[0]]
    motion_node: dict[str, Any] = node
    nodes: list[dict[str, Any]] = [node]
    n_keys = 0
    if len(jv):
        node["skin"] = 0
        motion_node = {"name": f"{name}-root", "children": list(range(2, 2 + len(jv)))}
        nodes.append(motion_node)
        # per joint: keys at its fixed frames and their neighbours (zeros), LINEAR
        keyed = _dilate(fix[:, jv])
        j_of, f_of = np.nonzero(keyed.T)  # sorted by joint, then frame
        n_keys = len(f_of)
        per = np.bincount(j_of, minlength=len(jv))
        first = np.concatenate([[0], np.cumsum(per)[:-1]])
        kt = times[f_of]
        kv = corr[f_of, j_of]
        tv = out.view(kt.tobytes())
        vv = out.view(np.ascontiguousarray(kv).tobytes())
        for j, v in enumerate(jv):
            a, c = int(first[j]), int(per[j])
            jn: dict[str, Any] = {"name": f"{name}-v{int(v):05d}"}
            if fix[0, v]:
                jn["translation"] = [float(x) for x in corr[0, j]]
            nodes.append(jn)
            inp = out.accessor_in(
                tv, 4 * a, c, kind="SCALAR", minmax=([float(kt[a])], [float(kt[a + c - 1])])
            )
            outp = out.accessor_in(vv, 12 * a, c, kind="VEC3")
            samplers_anim.append({"input": inp, "output": outp, "interpolation": "LINEAR"})
            channels.append(
                {"sampler": len(samplers_anim) - 1, "target": {"node": 2 + j, "path": "translation"}}
            )
    motion_node["translation"] = [float(x) for x in trans32[0]]
    motion_node["rotation"] = [float(x) for x in quat[0]]
    from .. import __version__

    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"fishmocap {__version__}"},
        "scene": 0,
        "scenes": [
            {
                "name": name,
                "nodes": [0, 1] if len(jv) else [0],
                "extras": {
                    "fishmocap": {
                        "world_size": [float(x) for x in animation.world_size],
                        "metres_per_unit": s,
                        "axes": "X = (x - w/2) * s, Y = (h/2 - y) * s, Z = z * s",
                        "fps": fps,
                        "frames": int(n_frames),
                        "morph_targets": int(k),
                        "residual_joints": int(len(jv)),
                        "residual_keys": int(n_keys),
                        "max_vertex_error": max_err,
                        "max_vertex_error_fraction_of_body_length": frac,
                    }
                },
            }
        ],
        "nodes": nodes,
        "meshes": [mesh],
        "materials": [material],
        "animations": [{"name": f"{name}-swim", "samplers": samplers_anim, "channels": channels}],
    }
    if len(jv):
        doc["skins"] = [{"name": f"{name}-residual", "joints": list(range(1, 2 + len(jv))), "skeleton": 1}]
    if images:
        doc.update(images=images, textures=textures, samplers=samplers)
    if extensions_used:
        doc["extensionsUsed"] = extensions_used
    glb = _glb_bytes(doc, out)
    write_bytes_atomic(path, glb)
    return GlbInfo(
        n_frames=int(n_frames),
        n_targets=int(k),
        max_error=max_err,
        max_error_fraction=frac,
        n_bytes=len(glb),
        n_joints=int(len(jv)),
        n_residual_keys=int(n_keys),
        fps=fps,
    )


def source_fps(animation: Any) -> float:
    """The source video's frame rate: the output rate over ``interp + 1`` (Alg. 3's in-betweens)."""
    interp = int((getattr(animation, "meta", None) or {}).get("interp", 0) or 0)
    return float(animation.fps) / (interp + 1)


def resample_frames(
    verts: np.ndarray, controls: dict[str, np.ndarray], fps_in: float, fps_out: float
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Frames at ``k / fps_out`` s (k = 0 … ⌊duration · fps_out⌋) from frames at ``i / fps_in``.

    Linear interpolation between the two nearest input frames; the same frames when the
    rates are equal. ``verts`` (N, V, C), ``controls`` name → (N, 2).
    """
    n = verts.shape[0]
    duration = (n - 1) / fps_in
    n_out = int(np.floor(duration * fps_out + 1e-6)) + 1
    pos = np.arange(n_out) * (fps_in / fps_out)
    if n_out == n and np.allclose(pos, np.arange(n), atol=1e-9):
        return verts, controls
    i0 = np.clip(np.floor(pos + 1e-9).astype(np.int64), 0, n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    a = np.clip(pos - i0, 0.0, 1.0)
    v = verts[i0] * (1 - a)[:, None, None] + verts[i1] * a[:, None, None]
    c = {k: x[i0] * (1 - a)[:, None] + x[i1] * a[:, None] for k, x in controls.items()}
    return v, c


def _quat_z(a: np.ndarray) -> np.ndarray:
    """Rotations about +Z by angles (…,) as (…, 4) x, y, z, w quaternions, float32."""
    q = np.zeros((*np.shape(a), 4), np.float32)
    q[..., 2] = np.sin(np.asarray(a) / 2)
    q[..., 3] = np.cos(np.asarray(a) / 2)
    return q


def _rig_glb(
    model: TargetModel,
    animation: Any,
    g: np.ndarray,
    controls: dict[str, np.ndarray],
    scale: np.ndarray,
    fps: float,
    n_correctives: int,
    name: str,
) -> tuple[bytes, GlbInfo]:
    """The rig layout (see :func:`export_glb`'s ``rig``): skeleton, skin, correctives."""
    if not controls:
        raise GltfExportError("rig: the animation has no control points (controls) to put bones on")
    n_frames, n_v = g.shape[:2]
    s = float(scale[0])
    body_len = float(model.skeleton.body_len)
    _, offset = glb_world_mapping(tuple(animation.world_size), s)
    # bind pose: the model at rest, centred in x, y (z kept, so the bones need no z)
    bind = np.zeros((n_v, 3))
    bind[:, : model.vertices.shape[1]] = model.vertices
    bind = bind * scale
    shift = bind[:, :2].mean(axis=0)
    bind[:, :2] -= shift
    rest = {k: v * scale[:2] - shift for k, v in rest_points(model.rest).items()}
    pts = {k: v * scale[:2] + offset[:2] for k, v in controls.items()}
    try:
        r = fit_rig(
            bind,
            g,
            pts,
            rest,
            u_num=len(model.rest.up_axis),
            l_num=len(model.rest.low_axis),
            body_len=body_len * s,
            n_correctives=n_correctives,
        )
    except ValueError as exc:
        raise GltfExportError(f"rig: {exc}") from None
    bones = r.bones
    n_b = len(bones)
    k = r.correctives.shape[0]

    base32 = bind.astype(np.float32)
    tris = _oriented_triangles(model, bind)
    normals = vertex_normals(base32, tris)
    out = _Bin()
    attrs, material, (extensions_used, images, textures, samplers) = _surface(
        out, model, base32, normals, name
    )
    attrs["JOINTS_0"] = out.accessor(
        r.joints.astype(np.uint8 if n_b < 256 else np.uint16), kind="VEC4", target=_ARRAY_BUFFER
    )  # indices into the skin's joints (bone b is node 1 + b)
    attrs["WEIGHTS_0"] = out.accessor(r.weights.astype(np.float32), kind="VEC4", target=_ARRAY_BUFFER)
    if n_v < 65535:
        idx = out.accessor(tris.astype(np.uint16).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER)
    else:
        idx = out.accessor(tris.astype(np.uint32).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER)
    primitive: dict[str, Any] = {"attributes": attrs, "indices": idx, "material": 0, "mode": 4}
    mesh: dict[str, Any] = {"name": name, "primitives": [primitive]}
    # Blender's importer (4.4) widens a shape key's slider range from the first key only
    # (animation_weight.py: ``min(coords[1:2])``) and clamps the rest to [0, 1]: each
    # corrective is written as a pair, +D weighted by max(c, 0) and −D by max(−c, 0),
    # both in [0, 1]; their LINEAR blend is c's own interpolation (exact at and between keys)
    shapes, cols, names = [], [], []
    for j in range(k):
        c = r.corrective_weights[:, j]
        for sign, tag in ((1.0, "+"), (-1.0, "-")):
            part = np.maximum(sign * c, 0.0)
            if part.max() > 0:
                shapes.append(sign * r.correctives[j])
                cols.append(part)
                names.append(f"corrective_{j:02d}{tag}")
    n_t = len(shapes)
    cw32 = np.column_stack(cols).astype(np.float32) if n_t else np.zeros((n_frames, 0), np.float32)
    if n_t:
        primitive["targets"] = [
            {"POSITION": out.accessor(d.astype(np.float32), kind="VEC3", target=_ARRAY_BUFFER, minmax=True)}
            for d in shapes
        ]
        mesh["weights"] = [0.0] * n_t
        mesh["extras"] = {"targetNames": names}

    # bones as nodes 1 … B (node 0 is the mesh); local pose = parent⁻¹ · world, about Z
    def local(start: np.ndarray, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lt = np.zeros((*angle.shape, 3))
        la = angle.copy()
        for b, bone in enumerate(bones):
            if bone.parent < 0:
                lt[..., b, :2] = start[..., b, :]
                continue
            pa = angle[..., bone.parent]
            d = start[..., b, :] - start[..., bone.parent, :]
            c, sn = np.cos(pa), np.sin(pa)
            lt[..., b, 0] = c * d[..., 0] + sn * d[..., 1]
            lt[..., b, 1] = -sn * d[..., 0] + c * d[..., 1]
            la[..., b] = angle[..., b] - pa
        return lt, la

    rest_t, rest_a = local(r.rest_start, r.rest_angle)
    key_t, key_a = local(r.start, r.angle)
    children: dict[int, list[int]] = {}
    for b, bone in enumerate(bones):
        if bone.parent >= 0:
            children.setdefault(bone.parent, []).append(1 + b)
    nodes: list[dict[str, Any]] = [{"name": name, "mesh": 0, "skin": 0}]
    for b, bone in enumerate(bones):
        nd: dict[str, Any] = {
            "name": bone.name,
            "translation": [float(x) for x in rest_t[b].astype(np.float32)],
            "rotation": [float(x) for x in _quat_z(rest_a[b])],
        }
        if b in children:
            nd["children"] = children[b]
        nodes.append(nd)
    if n_t:
        nodes[0]["weights"] = [0.0] * n_t
    ibm = np.zeros((n_b, 4, 4), np.float32)  # inverse of each bone's bind (rest) world pose
    c, sn = np.cos(r.rest_angle), np.sin(r.rest_angle)
    ibm[:, 0, 0], ibm[:, 0, 1], ibm[:, 1, 0], ibm[:, 1, 1] = c, sn, -sn, c
    ibm[:, 0, 3] = -(c * r.rest_start[:, 0] + sn * r.rest_start[:, 1])
    ibm[:, 1, 3] = -(-sn * r.rest_start[:, 0] + c * r.rest_start[:, 1])
    ibm[:, 2, 2] = ibm[:, 3, 3] = 1.0
    ibm_acc = out.accessor(np.ascontiguousarray(ibm.transpose(0, 2, 1)).reshape(-1), kind="SCALAR")
    out.accessors[ibm_acc].update(type="MAT4", count=n_b)

    times = (np.arange(n_frames, dtype=np.float64) / fps).astype(np.float32)
    t_acc = out.accessor(times, kind="SCALAR", minmax=True)
    samplers_anim: list[dict[str, Any]] = []
    channels: list[dict[str, Any]] = []

    def channel(node: int, path: str, values: np.ndarray, kind: str) -> None:
        samplers_anim.append(
            {
                "input": t_acc,
                "output": out.accessor(values.astype(np.float32), kind=kind),
                "interpolation": "LINEAR",
            }
        )
        channels.append({"sampler": len(samplers_anim) - 1, "target": {"node": node, "path": path}})

    for b in range(n_b):
        tb = key_t[:, b].astype(np.float32)
        if b == 0 or np.abs(tb - tb[:1]).max() > 1e-7:
            channel(1 + b, "translation", tb, "VEC3")
        channel(1 + b, "rotation", _quat_z(key_a[:, b]), "VEC4")
    if n_t:
        channel(0, "weights", cw32.ravel(), "SCALAR")

    err_full, err_skin = r.error_full / (body_len * s), r.error_skin / (body_len * s)
    report = {
        "max_vertex_error_fraction_of_body_length": float(err_full.max()),
        "median_vertex_error_fraction_of_body_length": float(np.median(err_full)),
        "skin_only_max_vertex_error_fraction_of_body_length": float(err_skin.max()),
        "skin_only_median_vertex_error_fraction_of_body_length": float(np.median(err_skin)),
        "p99_vertex_error_fraction_of_body_length": float(np.percentile(err_full, 99)),
        "skin_only_p99_vertex_error_fraction_of_body_length": float(np.percentile(err_skin, 99)),
    }
    from .. import __version__

    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"fishmocap {__version__}"},
        "scene": 0,
        "scenes": [
            {
                "name": name,
                "nodes": [0, 1],
                "extras": {
                    "fishmocap": {
                        "layout": "rig",
                        "world_size": [float(x) for x in animation.world_size],
                        "metres_per_unit": s,
                        "axes": "X = (x - w/2) * s, Y = (h/2 - y) * s, Z = z * s",
                        "bind_shift_xy": [float(x) for x in shift],
                        "fps": fps,
                        "frames": int(n_frames),
                        "bones": [bone.name for bone in bones],
                        "correctives": int(k),
                        **report,
                    }
                },
            }
        ],
        "nodes": nodes,
        "meshes": [mesh],
        "materials": [material],
        "skins": [
            {
                "name": f"{name}-skeleton",
                "joints": list(range(1, 1 + n_b)),
                "skeleton": 1,
                "inverseBindMatrices": ibm_acc,
            }
        ],
        "animations": [
            {"name": f"{name}-swim", "samplers": samplers_anim, "channels": channels, "extras": {"fps": fps}}
        ],
    }
    if images:
        doc.update(images=images, textures=textures, samplers=samplers)
    if extensions_used:
        doc["extensionsUsed"] = extensions_used
    glb = _glb_bytes(doc, out)
    info = GlbInfo(
        n_frames=int(n_frames),
        n_targets=int(n_t),
        max_error=float(r.error_full.max()) / s,
        max_error_fraction=report["max_vertex_error_fraction_of_body_length"],
        n_bytes=len(glb),
        fps=fps,
        n_bones=n_b,
        max_error_skin_fraction=report["skin_only_max_vertex_error_fraction_of_body_length"],
        median_error_fraction=report["median_vertex_error_fraction_of_body_length"],
        median_error_skin_fraction=report["skin_only_median_vertex_error_fraction_of_body_length"],
        p99_error_fraction=report["p99_vertex_error_fraction_of_body_length"],
        p99_error_skin_fraction=report["skin_only_p99_vertex_error_fraction_of_body_length"],
    )
    return glb, info
