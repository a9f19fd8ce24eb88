"""A coarser mesh to draw a flat picture model with, when it is small on screen.

A picture model's mesh is made for the deformation (about 3 000 vertices, whatever the
picture's size), so a fish 200 px long on screen has triangles of 2-3 px. A software
rasteriser (llvmpipe) pays mostly per triangle, not per pixel: the bundled cartoon fish
took 2.5 ms a frame at that size with 5.6 k triangles and 1.3 ms with 2 k. The live loop
therefore draws a *level of detail*: the same silhouette triangulated again with edges of
about :data:`EDGE_PX` screen pixels, each vertex of it a fixed barycentric combination of
the three model vertices around it at rest. Every frame those combinations of the
deformed model vertices place it, so it follows the deformation (piecewise linearly, as
the model mesh itself does); its outline keeps a subset of the model's outline vertices,
within :data:`OUTLINE_TOL_PX` of the outline they skip; texture coordinates are
interpolated the same way (exactly, as a picture's are linear in its rest positions).

Only for picture models whose mesh outline is one closed loop (what
:func:`fishmocap.target.build.build_model` makes); otherwise, or when the level of detail
would not save at least a third of the triangles, :func:`picture_lod` returns None and the
model mesh is drawn.

3D models (:func:`mesh_lod`) are decimated instead: quadric edge collapses
(``fast-simplification``, Garland & Heckbert's error metric) down to about as many
triangles as a surface of that area needs at :data:`MESH_EDGE_PX` screen pixels an edge, each
remaining vertex embedded, as above, at the nearest point of the model's surface among the
triangles of the vertices collapsed into it. Texture coordinates are interpolated across a
triangle of the model only where the model has none or no seams (a vertex where two
charts of the texture meet would get a mix of both): textured meshes whose positions
repeat (seams split) keep every seam vertex (``preserve_border``). The renderer lights
such a mesh through the model's own vertex normals, combined with the same weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..model import TargetModel
from ..target.mesh2d import orient_counterclockwise

__all__ = ["EDGE_PX", "MESH_EDGE_PX", "OUTLINE_TOL_PX", "RenderLOD", "mesh_lod", "picture_lod"]

#: Target edge length of the level-of-detail mesh, screen pixels.
EDGE_PX = 7.0
#: Target edge length of a 3D model's level of detail, screen pixels: its outline is where
#: the decimated surface turns away from the view, with no outline of its own to keep, so
#: finer than a picture's (Blub at 180 px: IoU of covered pixels 0.993 at 4 px, 0.982 at 7).
MESH_EDGE_PX = 4.0
#: Largest distance of a skipped outline vertex from the chord that replaces it, pixels.
OUTLINE_TOL_PX = 0.1
#: The level of detail is used only when it has at most this fraction of the triangles.
MIN_SAVING = 2.0 / 3.0


@dataclass(frozen=True, eq=False)
class RenderLOD:
    """A render mesh embedded in a model's mesh.

    Attributes
    ----------
    triangles : (T', 3) int32
        Counter-clockwise in the model's (x, y) coordinates, as the model's.
    index : (V', 3) int64
        The model vertices each render vertex combines.
    weights : (V', 3) float64
        Their barycentric weights (rows sum to 1).
    uvs : (V', 2) float32 or None
        Texture coordinates, interpolated from the model's.
    """

    triangles: np.ndarray
    index: np.ndarray
    weights: np.ndarray
    uvs: np.ndarray | None

    @property
    def n_vertices(self) -> int:
        return int(self.index.shape[0])

    def positions(self, vertices: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The render vertices for model vertices ``vertices`` ((V, D) float)."""
        v = vertices
        if not (isinstance(v, np.ndarray) and v.dtype in (np.float32, np.float64) and v.flags.c_contiguous):
            v = np.ascontiguousarray(v, dtype=np.float64)
        if out is None:
            out = np.empty((self.n_vertices, v.shape[1]), np.float64)
        _combine(v, self.index, self.weights, out)
        return out


@njit(cache=True, nogil=True)
def _combine(v, index, weights, out):  # pragma: no cover - compiled
    for i in range(index.shape[0]):
        for d in range(v.shape[1]):
            s = 0.0
            for k in range(3):
                s += weights[i, k] * v[index[i, k], d]
            out[i, d] = s


def _outline_loop(triangles: np.ndarray, n_vertices: int) -> np.ndarray | None:
    """The mesh's boundary as one ordered loop of vertex indices, or None (several loops,
    an outline that touches itself). Triangle orientation does not matter."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    e = np.sort(e, axis=1)
    key = e[:, 0] * n_vertices + e[:, 1]
    uniq, counts = np.unique(key, return_counts=True)
    once = uniq[counts == 1]
    if len(once) < 3:
        return None
    a, b = once // n_vertices, once % n_vertices
    ends = np.concatenate([a, b])
    if np.any(np.bincount(ends, minlength=n_vertices)[np.unique(ends)] != 2):
        return None  # a vertex with more than two outline edges
    nb = np.full((n_vertices, 2), -1, np.int64)
    fill = np.zeros(n_vertices, np.int64)
    for u, v in zip(a.tolist(), b.tolist(), strict=True):
        nb[u, fill[u]] = v
        fill[u] += 1
        nb[v, fill[v]] = u
        fill[v] += 1
    loop = [int(a[0])]
    prev = -1
    for _ in range(len(once)):
        cur = loop[-1]
        nxt = int(nb[cur, 0]) if int(nb[cur, 0]) != prev else int(nb[cur, 1])
        if nxt == loop[0]:
            break
        prev = cur
        loop.append(nxt)
    if len(loop) != len(once):
        return None  # more than one loop (a hole, or separate pieces)
    return np.asarray(loop, np.int64)


def _simplify(points: np.ndarray, tol: float, max_len: float) -> np.ndarray:
    """Indices of a closed polyline's vertices to keep: greedily the longest chords whose
    skipped vertices lie within ``tol`` of them and that are at most ``max_len`` long."""
    n = len(points)
    keep = [0]
    i = 0
    while i < n:
        best = i + 1
        j = i + 2
        while j <= n:
            a, b = points[i % n], points[j % n]
            d = b - a
            length = float(np.hypot(*d))
            if length > max_len:
                break
            mid = points[[(k % n) for k in range(i + 1, j)]]
            if length > 1e-12:
                dev = np.abs(d[0] * (mid[:, 1] - a[1]) - d[1] * (mid[:, 0] - a[0])) / length
            else:
                dev = np.hypot(*(mid - a).T)
            if dev.max() > tol:
                break
            best = j
            j += 1
        i = best
        if i < n:
            keep.append(i)
    return np.asarray(keep, np.int64)


def _embed(points: np.ndarray, verts: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the model triangle holding it (the nearest one for a point just
    outside, clamped onto it) and its barycentric weights."""
    index = np.empty((len(points), 3), np.int64)
    weights = np.empty((len(points), 3), np.float64)
    _embed_kernel(np.ascontiguousarray(points), np.ascontiguousarray(verts), tris, index, weights)
    return index, weights


@njit(cache=True, nogil=True)
def _embed_kernel(points, verts, tris, index, weights):  # pragma: no cover - compiled
    for i in range(points.shape[0]):
        px, py = points[i, 0], points[i, 1]
        best, bt = -np.inf, 0
        b0 = b1 = b2 = 0.0
        for t in range(tris.shape[0]):
            ax, ay = verts[tris[t, 0], 0], verts[tris[t, 0], 1]
            ux, uy = verts[tris[t, 1], 0] - ax, verts[tris[t, 1], 1] - ay
            vx, vy = verts[tris[t, 2], 0] - ax, verts[tris[t, 2], 1] - ay
            den = ux * vy - vx * uy
            if abs(den) < 1e-300:
                continue
            dx, dy = px - ax, py - ay
            w1 = (dx * vy - vx * dy) / den
            w2 = (ux * dy - dx * uy) / den
            w0 = 1.0 - w1 - w2
            score = min(w0, w1, w2)
            if score > best:
                best, bt, b0, b1, b2 = score, t, w0, w1, w2
                if score >= 0.0:
                    break  # inside (or on an edge of) this triangle
        b0, b1, b2 = max(b0, 0.0), max(b1, 0.0), max(b2, 0.0)
        s = b0 + b1 + b2
        if s <= 0.0:
            b0, s = 1.0, 1.0
        for k in range(3):
            index[i, k] = tris[bt, k]
        weights[i, 0], weights[i, 1], weights[i, 2] = b0 / s, b1 / s, b2 / s


def picture_lod(
    model: TargetModel,
    px_per_unit: float,
    *,
    edge_px: float = EDGE_PX,
    tol_px: float = OUTLINE_TOL_PX,
) -> RenderLOD | None:
    """A level-of-detail render mesh for ``model`` drawn at ``px_per_unit`` screen pixels
    per model unit, or None (3D model, outline not one loop, or too little saving)."""
    import triangle as tr

    if model.is_3d or model.kind != "picture" or not (np.isfinite(px_per_unit) and px_per_unit > 0):
        return None
    verts = np.asarray(model.vertices[:, :2], np.float64)
    tris = np.asarray(model.triangles, np.int64)
    loop = _outline_loop(tris, len(verts))
    if loop is None:
        return None
    spacing = edge_px / px_per_unit
    keep = loop[_simplify(verts[loop], tol_px / px_per_unit, spacing)]
    if len(keep) < 3:
        return None
    nb = len(keep)
    seg = np.stack([np.arange(nb), (np.arange(nb) + 1) % nb], axis=1)
    max_area = 1.5 * np.sqrt(3.0) / 4.0 * spacing**2
    try:
        # Y: no new vertices on the outline (it stays a subset of the model's)
        out = tr.triangulate({"vertices": verts[keep], "segments": seg}, f"pq20a{max_area:.6g}YQ")
    except Exception:  # noqa: BLE001 - Triangle reports failures as generic errors
        return None
    if "triangles" not in out or len(out["triangles"]) == 0:
        return None
    lv = np.asarray(out["vertices"], np.float64)
    lt = np.asarray(out["triangles"], np.int64)
    if len(lt) > MIN_SAVING * len(tris) or len(lv) < nb or not np.array_equal(lv[:nb], verts[keep]):
        return None  # too little saving, or Triangle did not keep the outline first
    index, weights = _embed(lv, verts, tris)
    # the outline vertices are the model's own, exactly
    index[:nb] = keep[:, None]
    weights[:nb] = (1.0, 0.0, 0.0)
    orient_counterclockwise(lv, lt)
    uvs = None
    if model.uvs is not None:
        uv = np.asarray(model.uvs, np.float64)
        uvs = np.einsum("ij,ijk->ik", weights, uv[index]).astype(np.float32)
    return RenderLOD(lt.astype(np.int32), index, weights, uvs)


def _target_triangles(verts: np.ndarray, tris: np.ndarray, px_per_unit: float, edge_px: float) -> int:
    """Triangles of edge ``edge_px`` screen pixels that tile the mesh's surface."""
    p = verts[tris]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    return int(np.ceil(area * px_per_unit**2 / (np.sqrt(3.0) / 4.0 * edge_px**2)))


def mesh_lod(
    model: TargetModel,
    px_per_unit: float,
    *,
    edge_px: float = MESH_EDGE_PX,
    min_triangles: int = 200,
) -> RenderLOD | None:
    """A level-of-detail render mesh for the 3D ``model`` drawn at ``px_per_unit`` screen
    pixels per model unit, or None (a picture model, too little saving).

    Quadric decimation to the triangles a surface of the model's area needs with edges of
    ``edge_px`` screen pixels (at least ``min_triangles``); each vertex left is the
    nearest point of the model's surface, among the triangles of the model vertices
    collapsed into it, as barycentric weights of that triangle's vertices. A model with
    texture coordinates keeps its open borders (where its vertices are split at seams).
    """
    import fast_simplification
    import trimesh

    if not model.is_3d or not (np.isfinite(px_per_unit) and px_per_unit > 0):
        return None
    verts = np.ascontiguousarray(model.vertices, np.float64)
    tris = np.ascontiguousarray(model.triangles, np.int64)
    target = max(int(min_triangles), _target_triangles(verts, tris, px_per_unit, edge_px))
    if target > MIN_SAVING * len(tris):
        return None
    tris32 = tris.astype(np.int32)
    _, lt, collapses = fast_simplification.simplify(
        verts,
        tris32,
        target_count=target,
        return_collapses=True,
        preserve_border=model.uvs is not None,
    )
    lv, lt, mapping = fast_simplification.replay_simplification(verts, tris32, collapses)
    lv = np.asarray(lv, np.float64)
    lt = np.asarray(lt, np.int64)
    mapping = np.asarray(mapping, np.int64)
    if len(lt) == 0 or len(lt) > MIN_SAVING * len(tris):
        return None
    # Candidates of each kept vertex: the model triangles around the vertices merged into it.
    nt = len(tris)
    # The replay maps vertices of pieces that collapsed away to -1 (or, after renumbering,
    # to a far vertex: the nearest candidate below never picks it); they are left out.
    mv = mapping[tris.ravel()]
    corner = np.repeat(np.arange(nt), 3)
    ok = (mv >= 0) & (mv < len(lv))
    key = np.unique(mv[ok] * nt + corner[ok])  # (kept vertex, model triangle) pairs
    pairs = np.column_stack([key // nt, key % nt])
    cand = verts[tris[pairs[:, 1]]]
    closest = trimesh.triangles.closest_point(cand, lv[pairs[:, 0]])
    dist = np.linalg.norm(closest - lv[pairs[:, 0]], axis=1)
    # A zero-area triangle has no barycentric weights: a candidate only when nothing else is.
    area2 = np.linalg.norm(np.cross(cand[:, 1] - cand[:, 0], cand[:, 2] - cand[:, 0]), axis=1)
    scale2 = float(np.ptp(verts, axis=0).max()) ** 2
    flat = area2 <= 1e-12 * scale2
    order = np.lexsort((dist, flat, pairs[:, 0]))  # by kept vertex, proper and nearest first
    first = order[np.r_[True, np.diff(pairs[order, 0]) != 0]]
    if len(first) != len(lv) or not np.array_equal(pairs[first, 0], np.arange(len(lv))):
        return None  # a kept vertex with no model triangle (a broken replay)
    best = pairs[first, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        w = trimesh.triangles.points_to_barycentric(cand[first], closest[first])
    bad = flat[first] | ~np.all(np.isfinite(w), axis=1)
    if np.any(bad):  # the nearest corner of a degenerate triangle
        d = np.linalg.norm(cand[first][bad] - closest[first][bad][:, None, :], axis=2)
        w[bad] = np.eye(3)[np.argmin(d, axis=1)]
    w = np.clip(w, 0.0, None)
    w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
    index = tris[best]
    uvs = None
    if model.uvs is not None:
        uv = np.asarray(model.uvs, np.float64)
        uvs = np.einsum("ij,ijk->ik", w, uv[index]).astype(np.float32)
    return RenderLOD(lt.astype(np.int32), index, w, uvs)
