"""Plane geometry the stages share: polygons, triangles, angles (ground floor).

Plain numpy arrays in and out, float64 pixel coordinates (x right, y down) unless stated;
imports nothing else of ours, so that ``target/`` (meshing) and ``retarget/`` (the fold
guard, the two-level scheme) use one definition of each. A *signed area* is positive for
vertices in counter-clockwise order in a y-up frame, i.e. clockwise as seen on screen
(y down); only its sign relative to a reference matters to the callers.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "dedupe_polygon",
    "direction_angle",
    "orient_counterclockwise",
    "polygon_interior_angles",
    "polygon_signed_area",
    "rotation",
    "triangle_angles",
    "triangle_signed_areas",
    "wrap_angle",
]


# -- polygons ----------------------------------------------------------------------------
def polygon_signed_area(poly: np.ndarray) -> float:
    """Signed area of a closed polygon ``(K, 2)`` (shoelace formula; not repeated at the end)."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def polygon_interior_angles(poly: np.ndarray) -> np.ndarray:
    """Interior angle (degrees) at each vertex of a polygon of positive signed area, ``(K,)``."""
    a = np.roll(poly, 1, axis=0) - poly
    b = np.roll(poly, -1, axis=0) - poly
    # the interior lies on the positive side of the turn from "to next" (b) to "to previous" (a)
    ang = np.degrees(np.arctan2(b[:, 0] * a[:, 1] - b[:, 1] * a[:, 0], np.sum(a * b, axis=1)))
    return np.where(ang < 0, ang + 360.0, ang)


def dedupe_polygon(poly: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """``poly`` without the vertices that repeat the next one (within ``tol``; cyclic)."""
    d = np.linalg.norm(poly - np.roll(poly, -1, axis=0), axis=1)
    return poly[d > tol]


# -- triangles ---------------------------------------------------------------------------
def triangle_signed_areas(v: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Signed area of each triangle ``(T, 3)`` of vertices ``v`` ``(V, >=2)``, ``(T,)``
    (x, y only: a 3D mesh's top-view projection)."""
    a, b, c = v[tris[:, 0], :2], v[tris[:, 1], :2], v[tris[:, 2], :2]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def orient_counterclockwise(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Reverse, in place, every triangle whose signed area in the (x, y) coordinates is
    negative; returns ``triangles``."""
    p = np.asarray(vertices)[triangles]
    cross = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (
        p[:, 2, 0] - p[:, 0, 0]
    )
    triangles[cross < 0] = triangles[cross < 0][:, ::-1]
    return triangles


def triangle_angles(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Interior angles (degrees) of each triangle, shape (T, 3)."""
    p = np.asarray(vertices, dtype=np.float64)[:, :2][np.asarray(triangles)]
    out = np.empty(p.shape[:2])
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        cross = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
        out[:, k] = np.degrees(np.arctan2(cross, np.sum(u * v, axis=1)))
    return out


# -- angles ------------------------------------------------------------------------------
def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles (radians) wrapped to [-π, π)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def direction_angle(d: np.ndarray) -> np.ndarray:
    """Angle (radians) of direction vectors ``(..., 2)``: ``atan2(y, x)``, ``(...)``."""
    return np.arctan2(d[..., 1], d[..., 0])


def rotation(theta: float) -> np.ndarray:
    """The 2×2 rotation by ``theta`` radians (``p @ R.T`` turns row vectors ``p``)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])
