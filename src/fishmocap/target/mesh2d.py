"""Quality constrained Delaunay triangulation of a silhouette (paper §III, §V, ref. [24]).

"The mesh is generated from the contour by constrained Delaunay triangulation [24]" —
Shewchuk's Triangle, through the ``triangle`` package. The boundary is the contour
moved half a pixel outward (from boundary-pixel centres to the pixel edges, so the mesh
area matches the mask's pixel count), simplified to ½ px, with sharp tips blunted so
that every triangle can meet the minimum-angle bound, and split into segments no longer
than the boundary spacing. The four junction points of §V are inserted as boundary
vertices: they are vertices of the implicit model I.V (Eq. 7).

Coordinates are float64 pixels (x right, y down).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import cv2
import numpy as np
import triangle as tr

from ..errors import FishmocapError
from ..geometry import (
    dedupe_polygon,
    orient_counterclockwise,
    polygon_interior_angles,
    polygon_signed_area,
    triangle_angles,
)

__all__ = [
    "DEFAULT_VERTICES",
    "Mesh2D",
    "MeshingError",
    "boundary_polygon",
    "mesh_quality",
    "orient_counterclockwise",
    "triangle_angles",
    "triangulate_silhouette",
]

#: Target vertex count at ``density=1`` (independent of the picture's resolution).
DEFAULT_VERTICES = 3000
# Triangle's area bound is a maximum; its triangles average about 0.55 of it. This
# factor turns the wanted mean triangle area into the bound (measured on the pictures).
_AREA_BOUND_FACTOR = 1.8


class MeshingError(FishmocapError):
    """The silhouette cannot be triangulated (degenerate or too small)."""


@dataclass(frozen=True, eq=False)
class Mesh2D:
    """A triangulated silhouette.

    Attributes
    ----------
    vertices : (V, 2) float64
        Pixels (x, y).
    triangles : (T, 3) int32
        Positive signed area in the given (x, y) coordinates (clockwise on screen).
    boundary : (B,) int64
        Indices of the boundary vertices, in order around the outline.
    inserted : dict of str → int
        Vertex index of each named point inserted into the mesh (the junctions).
    spacing : float
        Boundary segment length bound (pixels).
    max_area : float
        Triangle's area bound (pixels²).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    boundary: np.ndarray
    inserted: dict[str, int] = field(default_factory=dict)
    spacing: float = 0.0
    max_area: float = 0.0


def _offset_outward(c: np.ndarray, offset: float) -> np.ndarray:
    """Move each edge of a positive-area polygon outward, then re-intersect the edges.

    An edge through boundary-pixel centres with unit outward normal n lies, on average,
    ``offset × max(|n_x|, |n_y|)`` inside the pixel-edge staircase it stands for (½ px
    for an axis-aligned edge, ½·cos 45° for a diagonal one), which keeps the enclosed
    area equal to the pixel count.
    """
    e = np.roll(c, -1, axis=0) - c
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = offset * np.max(np.abs(n), axis=1)  # per-edge outward distance
    n0, d0 = np.roll(n, 1, axis=0), np.roll(d, 1)  # edge i-1 ends at vertex i
    # solve n0·x = d0, n·x = d for the displacement x of each vertex (Cramer's rule)
    det = n0[:, 0] * n[:, 1] - n0[:, 1] * n[:, 0]
    ok = np.abs(det) > 0.2
    safe = np.where(ok, det, 1.0)
    x = np.stack(
        [(d0 * n[:, 1] - d * n0[:, 1]) / safe, (n0[:, 0] * d - n[:, 0] * d0) / safe], axis=1
    )
    avg = n0 + n
    la = np.linalg.norm(avg, axis=1, keepdims=True)
    avg = np.divide(avg, la, out=np.zeros_like(avg), where=la > 1e-9)
    x = np.where(ok[:, None], x, avg * (0.5 * (d0 + d))[:, None])
    ln = np.linalg.norm(x, axis=1, keepdims=True)
    x *= np.minimum(1.0, 2.0 * offset / np.maximum(ln, 1e-12))  # cap at sharp tips
    return c + x


def boundary_polygon(
    contour: np.ndarray,
    *,
    spacing: float,
    offset: float = 0.5,
    simplify: float = 0.5,
    min_angle: float = 20.0,
) -> np.ndarray:
    """The meshing boundary of a pixel contour.

    Parameters
    ----------
    contour : (K, 2) float
        Closed contour (not repeated at the end), e.g. through boundary-pixel centres.
    spacing : float, keyword-only
        Longest allowed boundary segment (pixels).
    offset : float, keyword-only
        Outward move (pixels) of an axis-aligned edge; 0.5 turns a contour through
        boundary-pixel centres into the pixel-edge outline (diagonal edges move less,
        see :func:`_offset_outward`).
    simplify : float, keyword-only
        Douglas–Peucker tolerance (pixels) applied before splitting.
    min_angle : float, keyword-only
        Tips sharper than this (interior angle, degrees) are blunted by dropping the tip
        vertex, so the quality bound can hold everywhere (Triangle cannot improve an
        angle the input itself forms).

    Returns
    -------
    (B, 2) float64
        Positive signed area in the given coordinates (counter-clockwise if y were up,
        clockwise on screen), not closed.
    """
    c = dedupe_polygon(np.asarray(contour, dtype=np.float64))
    if len(c) < 3 or abs(polygon_signed_area(c)) < 1.0:
        raise MeshingError(
            f"contour is degenerate ({len(c)} points, area {abs(polygon_signed_area(c)):.2f} px²)"
        )
    if polygon_signed_area(c) < 0:
        c = c[::-1]
    if simplify > 0:
        s = cv2.approxPolyDP(c.astype(np.float32).reshape(-1, 1, 2), simplify, True)
        c = dedupe_polygon(s[:, 0, :].astype(np.float64))
    if offset:
        c = _offset_outward(c, offset)
    # split long edges into equal parts no longer than spacing
    e = np.roll(c, -1, axis=0) - c
    n_parts = np.maximum(1, np.ceil(np.linalg.norm(e, axis=1) / spacing).astype(int))
    pieces = [c[i] + e[i] * (np.arange(n_parts[i])[:, None] / n_parts[i]) for i in range(len(c))]
    c = np.vstack(pieces)
    # blunt tips sharper than min_angle (iterate: neighbours may become the new tip)
    for _ in range(len(c)):
        if len(c) <= 3:
            break
        ang = polygon_interior_angles(c)
        sharp = np.flatnonzero(ang < min_angle + 0.5)
        if len(sharp) == 0:
            break
        keep = np.ones(len(c), bool)
        keep[sharp[::2] if len(sharp) > 1 else sharp] = False
        c = dedupe_polygon(c[keep])
    if len(c) < 3 or abs(polygon_signed_area(c)) < 1.0:
        raise MeshingError("contour collapsed while blunting sharp tips")
    return c


def _insert_points(
    poly: np.ndarray, points: Mapping[str, np.ndarray], spacing: float
) -> tuple[np.ndarray, dict[str, int], np.ndarray, dict[str, int]]:
    """Insert named points onto the boundary (or keep them inside as free vertices).

    Returns the new polygon, name → polygon index, interior points, name → interior index.
    """
    poly = poly.copy()
    on_boundary: dict[str, np.ndarray] = {}
    interior: list[np.ndarray] = []
    interior_idx: dict[str, int] = {}
    contour32 = poly.astype(np.float32).reshape(-1, 1, 2)
    for name, p in points.items():
        p = np.asarray(p, dtype=np.float64)
        inside = cv2.pointPolygonTest(contour32, (float(p[0]), float(p[1])), True)
        if inside > spacing:  # well inside: an interior vertex of the mesh
            near = [k for k, q in enumerate(interior) if np.linalg.norm(q - p) < 0.25 * spacing]
            interior_idx[name] = near[0] if near else len(interior)
            if not near:
                interior.append(p)
        else:
            on_boundary[name] = p
    taken: dict[str, int] = {}
    for name, p in on_boundary.items():
        a = poly
        b = np.roll(poly, -1, axis=0)
        ab = b - a
        t = np.clip(np.sum((p - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-12), 0, 1)
        proj = a + ab * t[:, None]
        i = int(np.argmin(np.linalg.norm(proj - p, axis=1)))
        q = proj[i]
        dv = np.linalg.norm(poly - q, axis=1)
        j = int(np.argmin(dv))
        if dv[j] < 0.25 * spacing:
            taken[name] = j  # an existing vertex is close enough: it becomes the point
        else:  # split the segment at the projection (both parts ≥ spacing / 4)
            poly = np.insert(poly, i + 1, q, axis=0)
            taken = {k: (v + 1 if v > i else v) for k, v in taken.items()}
            taken[name] = i + 1
    pts = np.asarray(interior, dtype=np.float64).reshape(-1, 2)
    return poly, taken, pts, interior_idx


def mesh_quality(vertices: np.ndarray, triangles: np.ndarray) -> dict[str, float]:
    """Area (pixels²), minimum / mean minimum angle (degrees) and counts of a 2D mesh."""
    p = np.asarray(vertices, dtype=np.float64)[:, :2][np.asarray(triangles)]
    u, v = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    areas = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    ang = triangle_angles(vertices, triangles).min(axis=1)
    return {
        "area": float(areas.sum()),
        "min_angle": float(ang.min()),
        "mean_min_angle": float(ang.mean()),
        "vertices": float(len(vertices)),
        "triangles": float(len(triangles)),
    }


def triangulate_silhouette(
    contour: np.ndarray,
    *,
    density: float = 1.0,
    points: Mapping[str, np.ndarray] | None = None,
    min_angle: float = 20.0,
    offset: float = 0.5,
    simplify: float = 0.5,
    spacing: float | None = None,
    max_area: float | None = None,
) -> Mesh2D:
    """Quality CDT of the region inside ``contour`` (ref. [24]; Triangle switches ``pq``).

    Parameters
    ----------
    contour : (K, 2) float
        Closed outline in pixels (e.g. :func:`fishmocap.target.picture.main_contour`).
    density : float, keyword-only
        Mesh resolution: about ``3000 × density`` vertices whatever the picture's size
        (2–6 k for 0.7–2).
    points : mapping of name → (2,), keyword-only
        Points to make mesh vertices (the junctions of §V). A point on or near the
        outline is projected onto it and inserted (or, when within a quarter spacing of
        an outline vertex, that vertex stands for it); points well inside become
        interior vertices. :attr:`Mesh2D.inserted` gives each one's vertex.
    min_angle : float, keyword-only
        Minimum triangle angle in degrees (Triangle's ``q``; ≤ 20.7 always terminates).
    offset, simplify : float, keyword-only
        Outward move and Douglas–Peucker tolerance of the contour, pixels (see
        :func:`boundary_polygon`; ½ px suits pixel contours, smooth curves want less).
    spacing, max_area : float, keyword-only
        Override the boundary segment length (pixels) and triangle area bound (pixels²)
        that ``density`` implies.

    Returns
    -------
    Mesh2D

    Raises
    ------
    MeshingError
        Degenerate contour, non-positive options or a Triangle failure.
    """
    if not np.isfinite(density) or density <= 0:
        raise MeshingError(f"density: expected a positive number, got {density!r}")
    if not 0 < min_angle <= 34:
        raise MeshingError(f"min_angle: expected 0 < angle ≤ 34 degrees, got {min_angle!r}")
    c = np.asarray(contour, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 2 or len(c) < 3 or not np.all(np.isfinite(c)):
        raise MeshingError(f"contour: expected a finite (K ≥ 3, 2) array, got shape {c.shape}")
    area = abs(polygon_signed_area(c))
    n_target = DEFAULT_VERTICES * density
    mean_tri = area / (2.0 * n_target)  # a planar mesh has about twice as many triangles
    if max_area is None:
        max_area = _AREA_BOUND_FACTOR * mean_tri
    if spacing is None:
        spacing = float(np.sqrt(4.0 * mean_tri / np.sqrt(3.0)))  # equilateral edge
    spacing = float(min(spacing, np.sqrt(4.0 * max_area / np.sqrt(3.0))))
    # sub-pixel triangles resolve nothing in a picture: a tiny object gets fewer vertices
    spacing, max_area = max(spacing, 1.0), max(max_area, 0.5)
    if spacing <= 0 or max_area <= 0:
        raise MeshingError("spacing and max_area must be positive")
    poly = boundary_polygon(
        c, spacing=spacing, offset=offset, simplify=simplify, min_angle=min_angle
    )
    named: dict[str, int] = {}
    interior = np.empty((0, 2))
    interior_idx: dict[str, int] = {}
    if points:
        poly, named, interior, interior_idx = _insert_points(poly, points, spacing)
    nb = len(poly)
    seg = np.stack([np.arange(nb), (np.arange(nb) + 1) % nb], axis=1)
    all_v = np.vstack([poly, interior])
    if len(np.unique(np.round(all_v, 9), axis=0)) < len(all_v):
        # Triangle can crash on repeated vertices joined by segments; never call it so
        raise MeshingError("the silhouette's boundary has repeated vertices")
    pslg = {"vertices": all_v, "segments": seg}
    try:
        out = tr.triangulate(pslg, f"pq{min_angle:g}a{max_area:.6g}Q")
    except Exception as exc:  # Triangle reports failures as generic errors
        raise MeshingError(f"Triangle failed on the silhouette ({exc})") from None
    if "triangles" not in out or len(out["triangles"]) == 0:
        raise MeshingError("Triangle produced no triangles for the silhouette")
    verts = np.asarray(out["vertices"], dtype=np.float64)
    tris = np.asarray(out["triangles"], dtype=np.int64)
    # drop vertices no triangle uses (Triangle keeps ignored duplicates), remapping indices
    used = np.zeros(len(verts), bool)
    used[tris.ravel()] = True
    remap = np.cumsum(used) - 1
    verts, tris = verts[used], remap[tris]
    boundary = remap[np.arange(nb)][used[:nb]]
    inserted = {k: int(remap[v]) for k, v in named.items() if used[v]}
    inserted.update({k: int(remap[nb + v]) for k, v in interior_idx.items() if used[nb + v]})
    orient_counterclockwise(verts, tris)
    return Mesh2D(
        verts, tris.astype(np.int32), boundary.astype(np.int64), inserted, spacing, max_area
    )
