"""Shading shared by both render backends (GL and the CPU rasteriser) and the glTF export.

The light (:data:`LIGHT_DIR`, :data:`AMBIENT`: two-sided Lambert + ambient), the colour of
a 3D mesh without texture or vertex colours, area-weighted vertex normals recomputed from
the deformed vertices every frame, and the premultiplied-alpha conversions: textures are
straight alpha (as PNGs are) and are premultiplied once at upload, so that filtering does
not bleed the colour of transparent texels into the edges; the output is straight again.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["AMBIENT", "DEFAULT_MESH_COLOR", "LIGHT_DIR", "premultiply", "unpremultiply", "vertex_normals"]

#: Direction *toward* the light in world axes (x right, y down, z toward the viewer):
#: mostly from the viewer, a little from the top-left, so that relief reads in a top view.
LIGHT_DIR = np.array([-0.35, -0.45, 1.0]) / np.linalg.norm([-0.35, -0.45, 1.0])
AMBIENT = 0.35
#: Fallback colour of a 3D mesh with neither texture nor vertex colours (RGBA, 0..1).
DEFAULT_MESH_COLOR = (0.93, 0.55, 0.25, 1.0)


def vertex_normals(
    vertices: np.ndarray,
    triangles: np.ndarray,
) -> np.ndarray:
    """Area-weighted unit vertex normals of a triangle mesh (one numba pass).

    Parameters
    ----------
    vertices : (V, 3) float array
        Vertex positions (any units).
    triangles : (T, 3) int array

    Returns
    -------
    (V, 3) float32
        Unit normals; a vertex of only degenerate triangles gets (0, 0, 1). The sign
        follows the triangles' winding, which does not matter to two-sided lighting.
    """
    p = np.ascontiguousarray(vertices, dtype=np.float32)
    t = np.ascontiguousarray(triangles, dtype=np.int32)
    if p.ndim != 2 or p.shape[1] != 3 or t.ndim != 2 or t.shape[1] != 3:
        raise ValueError(
            f"vertex_normals: expected (V, 3) vertices and (T, 3) triangles, got {p.shape}, {t.shape}"
        )
    if len(t) and (t.min() < 0 or t.max() >= len(p)):
        raise ValueError("vertex_normals: a triangle indexes a vertex that does not exist")
    out = np.empty_like(p)
    _normals_kernel(p, t, out)  # one pass, GIL released: ~20x the sparse product's speed
    return out


@njit(cache=True, nogil=True)
def _normals_kernel(p, t, n):
    n[:] = 0.0
    for i in range(t.shape[0]):
        a, b, c = t[i, 0], t[i, 1], t[i, 2]
        ux, uy, uz = p[b, 0] - p[a, 0], p[b, 1] - p[a, 1], p[b, 2] - p[a, 2]
        vx, vy, vz = p[c, 0] - p[a, 0], p[c, 1] - p[a, 1], p[c, 2] - p[a, 2]
        fx, fy, fz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx  # 2 x area
        for v in (a, b, c):
            n[v, 0] += fx
            n[v, 1] += fy
            n[v, 2] += fz
    _normalize_rows(n)


@njit(cache=True, nogil=True)
def _normalize_rows(n):
    """Each row of ``n`` (V, 3) to unit length in place; a zero row becomes (0, 0, 1)."""
    for v in range(n.shape[0]):
        ln = np.sqrt(n[v, 0] * n[v, 0] + n[v, 1] * n[v, 1] + n[v, 2] * n[v, 2])
        if ln < 1e-20:
            n[v, 0], n[v, 1], n[v, 2] = 0.0, 0.0, 1.0
        else:
            n[v, 0] /= ln
            n[v, 1] /= ln
            n[v, 2] /= ln


def premultiply(rgba: np.ndarray) -> np.ndarray:
    """Straight-alpha RGBA uint8 (H, W, 4) → premultiplied RGBA uint8 (rounded)."""
    a = rgba[..., 3:4].astype(np.uint16)
    rgb = (rgba[..., :3].astype(np.uint16) * a + 127) // 255
    return np.concatenate([rgb.astype(np.uint8), rgba[..., 3:4]], axis=-1)


def unpremultiply(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied RGBA uint8 (H, W, 4) → straight alpha, in place; returns it.

    ``rgb * 255 / a`` rounded (float32), 0 where ``a == 0``: one numba pass, about 40x
    the speed of the numpy expression it replaced (same values, tested)."""
    if rgba.ndim != 3 or rgba.shape[2] != 4 or rgba.dtype != np.uint8:
        raise ValueError(f"unpremultiply: expected (H, W, 4) uint8, got {rgba.dtype} {rgba.shape}")
    _unpremultiply_kernel(rgba)
    return rgba


@njit(cache=True, nogil=True)
def _unpremultiply_kernel(rgba):
    h, w = rgba.shape[0], rgba.shape[1]
    for y in range(h):
        for x in range(w):
            a = rgba[y, x, 3]
            if a == 255:
                continue
            if a == 0:
                rgba[y, x, 0] = 0
                rgba[y, x, 1] = 0
                rgba[y, x, 2] = 0
                continue
            k = np.float32(255.0) / np.float32(a)
            for c in range(3):
                v = np.float32(rgba[y, x, c]) * k + np.float32(0.5)
                rgba[y, x, c] = 255 if v >= 255.0 else np.uint8(v)
