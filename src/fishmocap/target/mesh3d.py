"""3D target meshes: import, PCA alignment and the top-view snapshot (paper §III, §V).

§V: "we use PCA to calculate three principle directions then apply a translation and
rotation to the model, making it lying on the x-y plane, with its center at origin, head
pointing to the positive y axis. A 2D snapshot is taken at the top view of the model,
from which control points can be extracted with planar coordinates. Then we recover the
control points to the 3D scene with z = 0."

Model frame (see :mod:`fishmocap.model`): origin at the area-weighted centroid, y along
the longest principal axis (head toward +y), z out of the x–y plane toward the viewer of
the top view (the fish's back), x = y × z, so the fish's **left** is −x. Looking down the
−z axis with y up is a mirror image of image coordinates (y down); the snapshot maps
model (x, y) to image (col, row) = (x, −y) up to scale and shift, so the side labels that
the 2D extractor gives in image coordinates are the fish's own sides in the model too.

Which direction across the long axis becomes z (see :func:`align_mesh`): a mesh much
thinner in one direction (a plate, a ray) is seen face-on; otherwise the file's own up
axis (+Y, the OBJ/glTF habit: a fish model is authored swimming level, back up) taken
across the long axis; when the long axis is itself near the file's up, the fish's
bilateral symmetry decides (x = the normal of the best mirror plane through the long
axis, z = the other, dorsal–ventral, direction). ``flip_up`` views it from below.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from PIL import Image
from scipy.spatial import cKDTree

from ..errors import SourceError
from . import fbx as fbx_mod

__all__ = [
    "MESH_SUFFIXES",
    "AlignedMesh",
    "Mesh3D",
    "MeshError",
    "Snapshot",
    "align_mesh",
    "clean_mesh",
    "load_mesh",
    "rotate_half_turn",
    "top_view_snapshot",
]

#: File suffixes read as 3D meshes (through trimesh).
MESH_SUFFIXES: tuple[str, ...] = (".obj", ".glb", ".gltf", ".ply", ".stl", ".off", ".fbx")
#: Longest side (pixels) of a texture kept in a model; larger ones are downscaled.
MAX_TEXTURE_SIZE = 4096  # what every GPU samples
_TEXTURE_WORDS = ("texture", "diffuse", "albedo", "basecolor", "base_color", "color")


class MeshError(SourceError):
    """A 3D file is unreadable, not a triangle mesh, or empty after cleaning."""


@dataclass(frozen=True, eq=False)
class Mesh3D:
    """A cleaned triangle mesh with its appearance.

    Attributes
    ----------
    vertices : (V, 3) float64
        In the file's own units and axes (before alignment) or the model frame (after).
    faces : (F, 3) int32
    uvs : (V, 2) float32 or None
        (0, 0) at the texture's top-left, v growing downward (the file's OpenGL-style
        v is flipped on import).
    texture : (H, W, 4) uint8 or None
    colors : (V, 4) uint8 or None
        Per-vertex RGBA when the file has colours and no texture.
    material : dict
        JSON-ready material description (name, diffuse colour, texture file, scale).
    notes : tuple of str
        What cleaning did (each also warned).
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray | None = None
    texture: np.ndarray | None = None
    colors: np.ndarray | None = None
    material: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def with_vertices(self, vertices: np.ndarray) -> Mesh3D:
        return Mesh3D(
            np.asarray(vertices, np.float64),
            self.faces,
            self.uvs,
            self.texture,
            self.colors,
            self.material,
            self.notes,
        )


def _rgba(img: Image.Image | np.ndarray) -> np.ndarray:
    if isinstance(img, Image.Image):
        return np.asarray(img.convert("RGBA"), dtype=np.uint8).copy()
    a = np.asarray(img)
    if a.ndim == 2:
        a = np.stack([a] * 3, axis=-1)
    if a.shape[2] == 3:
        a = np.concatenate([a, np.full(a.shape[:2] + (1,), 255, a.dtype)], axis=2)
    return a.astype(np.uint8)


def _sibling_texture(path: Path) -> Path | None:
    """A texture beside an OBJ that names none: ``<first word of stem>*<texture word>*``."""
    stem_word = path.stem.split("_")[0].split("-")[0].lower()
    found = [
        q
        for q in sorted(path.parent.iterdir())
        if q.suffix.lower() in (".png", ".jpg", ".jpeg")
        and q.stem.lower().startswith(stem_word)
        and any(w in q.stem.lower() for w in _TEXTURE_WORDS)
    ]
    return found[0] if len(found) == 1 else None


def _limit_texture(tex: np.ndarray, material: dict[str, Any]) -> np.ndarray:
    h, w = tex.shape[:2]
    if max(h, w) > MAX_TEXTURE_SIZE:
        s = MAX_TEXTURE_SIZE / max(h, w)
        tex = cv2.resize(tex, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
        material["texture_scale"] = s
    material["texture_size"] = [int(tex.shape[1]), int(tex.shape[0])]
    return tex


def clean_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    uvs: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    name: str = "mesh",
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, list[str]]:
    """Drop non-finite vertices, bad / degenerate / duplicate faces, unreferenced vertices.

    Non-manifold edges (shared by more than two faces) are kept: neither the snapshot nor
    the deformation needs a manifold; a note says how many there are.

    Returns
    -------
    vertices (V', 3), faces (F', 3) int32, uvs, colors (re-indexed alike), notes

    Raises
    ------
    MeshError
        Nothing is left.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    notes: list[str] = []
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise MeshError(f"{name}: expected (V, 3) vertices, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise MeshError(f"{name}: has no triangles (a point cloud or an empty mesh?)")
    f = f.astype(np.int64)
    n0 = len(f)
    in_range = np.all((f >= 0) & (f < len(v)), axis=1)
    f = f[in_range]
    finite = np.all(np.isfinite(v), axis=1)
    f = f[np.all(finite[f], axis=1)]
    distinct = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[distinct]
    if len(f):
        p = v[f]
        area2 = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        scale = float(np.ptp(v[finite], axis=0).max()) if finite.any() else 0.0
        f = f[area2 > 1e-12 * max(scale, 1e-300) ** 2]
    if len(f):
        _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
        f = f[np.sort(first)]
    if n0 - len(f):
        notes.append(f"{name}: dropped {n0 - len(f)} invalid, degenerate or duplicate faces")
    if len(f) == 0:
        raise MeshError(f"{name}: no valid triangle left after cleaning")
    used = np.zeros(len(v), bool)
    used[f.ravel()] = True
    if not used.all():
        notes.append(f"{name}: dropped {int((~used).sum())} unreferenced vertices")
    remap = np.cumsum(used) - 1
    f = remap[f]
    v = v[used]
    uvs = None if uvs is None else np.asarray(uvs)[used]
    colors = None if colors is None else np.asarray(colors)[used]
    # merge coincident vertices that also share UV and colour (files that store every
    # face's corners separately), so neighbouring faces share vertices
    key: list[np.ndarray] = [np.round(v / max(float(np.ptp(v, axis=0).max()), 1e-300), 9)]
    if uvs is not None:
        key.append(np.round(np.asarray(uvs, np.float64), 7))
    if colors is not None:
        key.append(np.asarray(colors, np.float64))
    _, first, inverse = np.unique(np.hstack(key), axis=0, return_index=True, return_inverse=True)
    if len(first) < len(v):
        order = np.argsort(first)  # keep the file's vertex order
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        f = rank[inverse.ravel()][f]
        keep = first[order]
        notes.append(f"{name}: merged {len(v) - len(keep)} duplicate vertices")
        v = v[keep]
        uvs = None if uvs is None else uvs[keep]
        colors = None if colors is None else colors[keep]
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    if np.any(counts > 2):
        notes.append(f"{name}: {int(np.sum(counts > 2))} non-manifold edges (kept)")
    return v, f.astype(np.int32), uvs, colors, notes


def _load_non_utf8_text(p: Path) -> Any:
    """Load a text mesh (OBJ, …) whose bytes are not all UTF-8: the bad bytes (in comments
    or names, the numbers being ASCII) become U+FFFD; MTL files and textures still resolve
    beside it."""
    import io

    import trimesh

    raw = p.read_bytes()
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        where = f"byte 0x{raw[exc.start]:02x} at offset {exc.start}"
    else:
        where = "in a file it references"
    fixed = raw.decode("utf-8", errors="replace").encode("utf-8")
    try:
        return trimesh.load(
            io.BytesIO(fixed),
            file_type=p.suffix.lstrip(".").lower(),
            resolver=trimesh.resolvers.FilePathResolver(p.parent),
            process=False,
        )
    except (ImportError, UnicodeDecodeError):
        raise MeshError(
            f"mesh {p}: not UTF-8 text ({where}); save it (and its .mtl) as UTF-8"
        ) from None


_DRACO_MESSAGE = (
    "mesh {p}: its geometry is Draco-compressed (KHR_draco_mesh_compression) and did not "
    "decode; export it without Draco compression, or check the file"
)


def load_mesh(
    path: str | os.PathLike[str], *, texture: str | os.PathLike[str] | None = None
) -> Mesh3D:
    """Read an OBJ / GLB / glTF / PLY / STL / OFF / FBX mesh with its texture or vertex colours.

    FBX is read by Blender's importer in a subprocess (:mod:`fishmocap.target.fbx`; the
    ``blender`` extra); without ``bpy`` it is a one-line :class:`MeshError`.

    Parameters
    ----------
    path : path-like
    texture : path-like, keyword-only
        A texture picture for a file whose UVs name none. Without it, an OBJ with UVs and
        no texture uses the one picture beside it named like ``<word>*texture*.png``
        (with a warning), e.g. Blub's ``fish_texture_rendered.png``.

    Raises
    ------
    MeshError
        Missing, unreadable, not a triangle mesh, or nothing left after cleaning.
    """
    import trimesh  # heavy; imported when a mesh is actually read

    p = Path(path)
    if not p.is_file():
        raise MeshError(f"mesh {p}: file not found")
    if p.stat().st_size == 0:
        raise MeshError(f"mesh {p}: the file is empty")
    if p.suffix.lower() == ".fbx":
        return _load_fbx(p, texture=texture)
    draco = p.suffix.lower() in (".glb", ".gltf") and _uses_draco(p)
    if draco:
        try:
            import DracoPy  # noqa: F401  (trimesh decodes KHR_draco_mesh_compression with it)
        except ImportError:
            raise MeshError(
                f"mesh {p}: Draco-compressed glTF (KHR_draco_mesh_compression) needs DracoPy: "
                "pip install 'fishmocap[draco]'"
            ) from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                loaded = trimesh.load(p, process=False)
            except (ImportError, UnicodeDecodeError):
                # a text mesh that is not UTF-8 (a Latin-1 comment, say): trimesh would guess
                # the encoding with charset_normalizer, an optional extra of its own
                loaded = _load_non_utf8_text(p)
    except MeshError:
        raise
    except Exception as exc:  # trimesh raises many types for bad files
        if _uses_draco(p):
            raise MeshError(_DRACO_MESSAGE.format(p=p)) from None
        raise MeshError(f"mesh {p}: not a readable mesh ({type(exc).__name__}: {exc})") from None
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not geoms:
            raise MeshError(f"mesh {p}: contains no triangle mesh")
        mesh: Any = geoms[0] if len(geoms) == 1 else trimesh.util.concatenate(geoms)
    elif isinstance(loaded, trimesh.Trimesh):
        mesh = loaded
    else:
        raise MeshError(f"mesh {p}: contains no triangle mesh (got {type(loaded).__name__})")
    if draco and not np.any(np.asarray(mesh.vertices)):
        # trimesh warns and leaves zeros where a Draco primitive does not decode
        raise MeshError(f"mesh {p}: its Draco-compressed data does not decode")
    notes: list[str] = []
    material: dict[str, Any] = {}
    uvs = colors = None
    tex: np.ndarray | None = None
    vis = mesh.visual
    if getattr(vis, "kind", None) == "texture" and getattr(vis, "uv", None) is not None:
        uv = np.asarray(vis.uv, dtype=np.float64)
        if uv.shape == (len(mesh.vertices), 2):
            uvs = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])  # OpenGL v-up → image v-down
        mat = getattr(vis, "material", None)
        img = getattr(mat, "image", None) or getattr(mat, "baseColorTexture", None)
        if img is not None and min(img.size) > 4:  # trimesh puts a 2x2 dummy when none
            tex = _rgba(img)
            material["texture_file"] = "(embedded)"
        name = getattr(mat, "name", None)
        if name:
            material["name"] = str(name)
        diffuse = getattr(mat, "diffuse", None)
        if diffuse is None:
            diffuse = getattr(mat, "baseColorFactor", None)
        if diffuse is not None:
            material["diffuse"] = [int(c) for c in np.asarray(diffuse).ravel()[:4]]
    elif getattr(vis, "kind", None) in ("vertex", "face"):
        colors = np.asarray(vis.vertex_colors, dtype=np.uint8)
    else:
        # a glTF material with a base colour and no texture: the model's own colour
        base = getattr(getattr(vis, "material", None), "baseColorFactor", None)
        if base is not None:
            rgba = np.asarray(base).ravel()[:4]
            rgba = np.round(rgba * 255) if rgba.dtype.kind == "f" and rgba.max() <= 1.0 else rgba
            colors = np.tile(np.clip(rgba, 0, 255).astype(np.uint8), (len(mesh.vertices), 1))
            material["diffuse"] = [int(c) for c in colors[0]]
    if uvs is not None and tex is None:
        tpath = Path(texture) if texture is not None else _sibling_texture(p)
        if tpath is not None:
            raw = cv2.imread(str(tpath), cv2.IMREAD_UNCHANGED)  # faster PNG decode than PIL
            if raw is None or raw.ndim not in (2, 3):
                raise MeshError(f"texture {tpath}: not a readable image")
            if raw.dtype != np.uint8:
                raw = (raw / 257).astype(np.uint8) if raw.dtype == np.uint16 else raw.astype(np.uint8)
            if raw.ndim == 2:
                raw = cv2.cvtColor(raw, cv2.COLOR_GRAY2RGB)
            tex = _rgba(cv2.cvtColor(raw, cv2.COLOR_BGRA2RGBA if raw.shape[2] == 4 else cv2.COLOR_BGR2RGB))
            material["texture_file"] = tpath.name
            if texture is None:
                notes.append(f"mesh {p.name}: names no texture; using {tpath.name} beside it")
    elif texture is not None:
        notes.append(f"mesh {p.name}: has no UVs; texture {Path(texture).name} ignored")
    if tex is not None:
        tex = _limit_texture(tex, material)
    else:
        uvs = None if colors is not None or uvs is None else uvs
    try:
        v, f, uvs, colors, cnotes = clean_mesh(
            mesh.vertices, mesh.faces, uvs=uvs, colors=colors, name=f"mesh {p.name}"
        )
    except MeshError as exc:
        if _uses_draco(p):
            raise MeshError(_DRACO_MESSAGE.format(p=p)) from None
        raise MeshError(str(exc)) from None
    notes += cnotes
    for n in notes:
        warnings.warn(n, stacklevel=2)
    return Mesh3D(
        v,
        f,
        None if uvs is None else uvs.astype(np.float32),
        tex,
        None if colors is None else colors.astype(np.uint8),
        material,
        tuple(notes),
    )


def _load_fbx(p: Path, *, texture: str | os.PathLike[str] | None) -> Mesh3D:
    """An FBX through Blender's importer (:mod:`fishmocap.target.fbx`), read back as glTF."""
    import tempfile

    if not fbx_mod.bpy_available():
        raise MeshError(f"mesh {p}: {fbx_mod.NEEDS_BPY}")
    with tempfile.TemporaryDirectory(prefix="fishmocap-fbx-") as tmp:
        glb = Path(tmp) / (p.stem + ".glb")
        err = fbx_mod.convert_in_subprocess(p, glb)
        if err is not None:
            raise MeshError(f"mesh {p}: not a readable FBX ({err})")
        mesh = load_mesh(glb, texture=texture if texture is not None else _sibling_texture(p))
    return Mesh3D(
        mesh.vertices, mesh.faces, mesh.uvs, mesh.texture, mesh.colors,
        {**mesh.material, "via": "Blender FBX importer"}, mesh.notes,
    )


def _uses_draco(p: Path) -> bool:
    """Whether a .glb / .gltf declares Draco-compressed meshes (reads the JSON only)."""
    import json
    import struct

    try:
        with open(p, "rb") as fh:
            head = fh.read(20)
            if head[:4] == b"glTF" and len(head) == 20:
                (length,) = struct.unpack_from("<I", head, 12)
                doc = json.loads(fh.read(length))
            else:
                doc = json.loads(head + fh.read())
    except (ValueError, OSError, struct.error):
        return False  # trimesh says what is wrong with the file
    used = doc.get("extensionsUsed") if isinstance(doc, dict) else None
    return isinstance(used, list) and "KHR_draco_mesh_compression" in used


def _surface_samples(v: np.ndarray, f: np.ndarray, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted face centroids (weights) and ``n`` uniform surface samples."""
    p = v[f]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    pts = (1 - s)[:, None] * p[idx, 0] + (s * (1 - r2))[:, None] * p[idx, 1] + (s * r2)[:, None] * p[idx, 2]
    return area, pts


def _mirror_asymmetry(pts: np.ndarray, tree: cKDTree, normals: np.ndarray) -> np.ndarray:
    """Mean distance from each mirrored sample to the surface samples, per plane normal."""
    out = np.empty(len(normals))
    for i, n in enumerate(normals):
        refl = pts - 2.0 * (pts @ n)[:, None] * n
        out[i] = tree.query(refl)[0].mean()
    return out


@dataclass(frozen=True, eq=False)
class AlignedMesh:
    """A mesh in the model frame of §V.

    Attributes
    ----------
    mesh : Mesh3D
        Vertices in the model frame.
    transform : (4, 4) float64
        Homogeneous map from the file's coordinates to the model frame.
    z_choice : str
        How z was chosen: ``"file"``, ``"symmetry"``, ``"thinnest"`` or ``"middle"``.
    """

    mesh: Mesh3D
    transform: np.ndarray
    z_choice: str


def align_mesh(
    mesh: Mesh3D,
    *,
    z_axis: Literal["auto", "file", "symmetry", "thinnest", "middle"] = "auto",
    up_hint: tuple[float, float, float] = (0.0, 1.0, 0.0),
    flip_up: bool = False,
) -> AlignedMesh:
    """PCA alignment of §V: centre at the origin, long axis along y, lying in x–y.

    The head's sign along y is *not* decided here (the snapshot's features decide it,
    see :func:`rotate_half_turn`).

    Parameters
    ----------
    mesh : Mesh3D
    z_axis : {"auto", "file", "symmetry", "thinnest", "middle"}, keyword-only
        How z (out of the x–y plane, the fish's back) is chosen across the long principal
        axis y: ``"file"`` takes ``up_hint`` made perpendicular to y; ``"symmetry"``
        takes x as the best mirror-plane normal (a fish's left–right) and z as the
        other; ``"thinnest"`` / ``"middle"`` take z as that principal axis; ``"auto"``
        is ``"thinnest"`` for a mesh whose thinnest spread is under half of the middle
        one (a plate, a ray), else ``"file"`` when ``up_hint`` is at least 30° off the
        long axis, else ``"symmetry"``. A bent (posed) fish breaks mirror symmetry,
        hence the file's up goes first.
    up_hint : (3,) float, keyword-only
        The file's up direction (OBJ and glTF habit: +Y).
    flip_up : bool, keyword-only
        Reverse z (and x), i.e. view the model from the other side.
    """
    v, f = mesh.vertices, mesh.faces
    area, pts = _surface_samples(v, f, 4000)
    p = v[f]
    cent = p.mean(axis=1)
    w = area / area.sum()
    c = (w[:, None] * cent).sum(axis=0)
    d = cent - c
    cov = (w[:, None] * d).T @ d
    evals, evecs = np.linalg.eigh(cov)  # ascending
    e1, e2, e3 = evecs[:, 2], evecs[:, 1], evecs[:, 0]
    hint = np.asarray(up_hint, dtype=np.float64)
    if hint.shape != (3,) or not np.all(np.isfinite(hint)) or np.linalg.norm(hint) == 0:
        raise ValueError(f"up_hint: expected a non-zero (x, y, z), got {up_hint!r}")
    hint = hint / np.linalg.norm(hint)
    hint_across = hint - (hint @ e1) * e1
    choice = z_axis
    if choice == "auto":
        if evals[0] < (0.5**2) * evals[1]:
            choice = "thinnest"
        elif np.linalg.norm(hint_across) >= 0.5:
            choice = "file"
        else:
            choice = "symmetry"
    if choice == "thinnest":
        z = e3
    elif choice == "middle":
        z = e2
    elif choice == "file":
        if np.linalg.norm(hint_across) < 1e-6:
            raise MeshError("mesh: its long axis is the file's up axis; choose z_axis='symmetry'")
        z = hint_across
    elif choice == "symmetry":
        q = pts - c
        tree = cKDTree(q)
        sub = q[:: max(1, len(q) // 1500)]
        th = np.radians(np.arange(0.0, 180.0, 5.0))
        score = _mirror_asymmetry(sub, tree, np.cos(th)[:, None] * e2 + np.sin(th)[:, None] * e3)
        t0 = th[int(np.argmin(score))]
        fine = t0 + np.radians(np.arange(-5.0, 5.01, 0.5))
        score = _mirror_asymmetry(sub, tree, np.cos(fine)[:, None] * e2 + np.sin(fine)[:, None] * e3)
        t = fine[int(np.argmin(score))]
        z = np.cross(e1, np.cos(t) * e2 + np.sin(t) * e3)
    else:
        raise ValueError(f"z_axis: expected auto, file, symmetry, thinnest or middle, got {z_axis!r}")
    z = z / np.linalg.norm(z)
    if z @ hint < 0 or (abs(z @ hint) < 1e-9 and z[int(np.argmax(np.abs(z)))] < 0):
        z = -z  # up = the side the file's up points to
    if flip_up:
        z = -z
    y = e1 / np.linalg.norm(e1)
    x = np.cross(y, z)
    rot = np.stack([x, y, z])  # rows: model axes in file coordinates; det = +1
    tf = np.eye(4)
    tf[:3, :3] = rot
    tf[:3, 3] = -rot @ c
    return AlignedMesh(mesh.with_vertices((v - c) @ rot.T), tf, choice)


def rotate_half_turn(aligned: AlignedMesh) -> AlignedMesh:
    """Turn the aligned mesh 180° about z (head from −y to +y); still a proper rotation."""
    r = np.diag([-1.0, -1.0, 1.0, 1.0])
    m = aligned.mesh
    return AlignedMesh(
        m.with_vertices(m.vertices * np.array([-1.0, -1.0, 1.0])),
        r @ aligned.transform,
        aligned.z_choice,
    )


@dataclass(frozen=True, eq=False)
class Snapshot:
    """The top view of an aligned mesh as a binary picture.

    Attributes
    ----------
    mask : (H, W) bool
    to_model : (2, 3) float64
        Affine map of image pixel (col, row) to model (x, y); it flips y.
    to_image : (2, 3) float64
        Its inverse.
    """

    mask: np.ndarray
    to_model: np.ndarray
    to_image: np.ndarray

    def model_to_image(self, xy: np.ndarray) -> np.ndarray:
        a = self.to_image
        return np.asarray(xy, np.float64)[..., :2] @ a[:, :2].T + a[:, 2]

    def image_to_model(self, px: np.ndarray) -> np.ndarray:
        a = self.to_model
        return np.asarray(px, np.float64) @ a[:, :2].T + a[:, 2]


def top_view_snapshot(vertices: np.ndarray, faces: np.ndarray, *, size: int = 400, pad: int = 8) -> Snapshot:
    """Rasterise the mesh seen from +z (looking down) into a mask (§V's "2D snapshot").

    Parameters
    ----------
    vertices : (V, 3) float
        Model frame.
    faces : (F, 3) int
    size : int, keyword-only
        Longest side of the silhouette in pixels.
    pad : int, keyword-only
        Empty border in pixels.

    Notes
    -----
    Image column = (x − x_min)·s + pad and row = (y_max − y)·s + pad: a view from above
    with the model's y pointing up the picture. No GL is needed: every projected triangle
    is filled (sub-pixel precise, ``cv2.fillConvexPoly`` with 4 fractional bits).
    """
    v = np.asarray(vertices, np.float64)
    lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
    ext = float(max(hi - lo))
    if not np.isfinite(ext) or ext <= 0:
        raise MeshError("mesh: has no extent in the x-y plane")
    s = (size - 1) / ext
    w = int(np.ceil((hi[0] - lo[0]) * s)) + 2 * pad + 1
    h = int(np.ceil((hi[1] - lo[1]) * s)) + 2 * pad + 1
    to_image = np.array([[s, 0.0, pad - s * lo[0]], [0.0, -s, pad + s * hi[1]]])
    to_model = np.array([[1 / s, 0.0, lo[0] - pad / s], [0.0, -1 / s, hi[1] + pad / s]])
    px = v[:, :2] @ to_image[:, :2].T + to_image[:, 2]
    mask = np.zeros((h, w), np.uint8)
    tri = np.round(px[np.asarray(faces)] * 16).astype(np.int32)
    # one call per triangle: fillPoly over a list uses the even-odd rule, so overlapping
    # front and back faces would cancel
    for t in tri:
        cv2.fillConvexPoly(mask, t, 1, lineType=cv2.LINE_8, shift=4)
    return Snapshot(mask > 0, to_model, to_image)
