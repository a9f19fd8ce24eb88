"""Quality CDT (ref. [24]): area, containment, angles, inserted junction vertices."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fishmocap.target.mesh2d import (
    MeshingError,
    boundary_polygon,
    mesh_quality,
    triangle_angles,
    triangulate_silhouette,
)
from fishmocap.target.picture import extract_silhouette, load_picture

from ._helpers import PICTURES


def _centroids_inside(mesh, mask) -> np.ndarray:
    c = mesh.vertices[mesh.triangles].mean(axis=1)
    ix = np.round(c).astype(int)
    ok = (ix[:, 0] >= 0) & (ix[:, 1] >= 0) & (ix[:, 0] < mask.shape[1]) & (ix[:, 1] < mask.shape[0])
    inside = np.zeros(len(c), bool)
    inside[ok] = mask[ix[ok, 1], ix[ok, 0]]
    return inside


def _ellipse(a: float, b: float, n: int = 400) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([200 + a * np.cos(t), 150 + b * np.sin(t)])


def test_ellipse_area_and_angles():
    m = triangulate_silhouette(_ellipse(120, 60), offset=0.0, simplify=0.02)
    q = mesh_quality(m.vertices, m.triangles)
    assert abs(q["area"] - np.pi * 120 * 60) / (np.pi * 120 * 60) < 0.005
    assert q["min_angle"] >= 20.0
    assert 2000 <= len(m.vertices) <= 4500


def test_density_scales_vertex_count():
    c = _ellipse(120, 60)
    n1 = len(triangulate_silhouette(c, density=1.0).vertices)
    n2 = len(triangulate_silhouette(c, density=2.0).vertices)
    assert 1.6 < n2 / n1 < 2.4


def test_triangles_have_positive_orientation():
    m = triangulate_silhouette(_ellipse(50, 30))
    p = m.vertices[m.triangles]
    cross = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (
        p[:, 2, 0] - p[:, 0, 0]
    )
    assert np.all(cross > 0)


def test_triangle_angles_known():
    v = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    ang = triangle_angles(v, np.array([[0, 1, 2]]))
    assert np.allclose(np.sort(ang[0]), [45.0, 45.0, 90.0])


def test_named_points_become_vertices():
    c = _ellipse(120, 60)
    pts = {
        "on": np.array([200.0 + 120 * np.cos(0.3), 150 + 60 * np.sin(0.3)]),  # on the outline
        "near": np.array([200.0, 150 - 59.5]),  # just inside the outline
        "inside": np.array([210.0, 150.0]),  # deep inside: an interior vertex
    }
    m = triangulate_silhouette(c, points=pts, offset=0.0)
    assert set(m.inserted) == set(pts)
    b = set(m.boundary.tolist())
    assert m.inserted["on"] in b and m.inserted["near"] in b
    assert m.inserted["inside"] not in b
    assert np.allclose(m.vertices[m.inserted["inside"]], pts["inside"])
    # a point on the outline lands within a quarter boundary spacing of itself
    assert np.linalg.norm(m.vertices[m.inserted["on"]] - pts["on"]) <= 0.25 * m.spacing + 1e-9
    assert mesh_quality(m.vertices, m.triangles)["min_angle"] >= 20.0


def test_sharp_tip_is_blunted_so_angles_hold():
    # a thin spike (5° apex) cannot keep 20° triangles unless blunted
    c = np.array([[0.0, 0.0], [200.0, -8.75], [200.0, 8.75]])
    poly = boundary_polygon(c, spacing=5.0, offset=0.0)
    assert poly[:, 0].min() > 0.0  # the apex vertex was dropped
    m = triangulate_silhouette(c, offset=0.0)
    assert mesh_quality(m.vertices, m.triangles)["min_angle"] >= 20.0


@pytest.mark.parametrize(
    "bad", [np.zeros((2, 2)), np.array([[0, 0], [1, 1], [2, 2.0]]), np.full((5, 2), np.nan)]
)
def test_degenerate_contours(bad):
    with pytest.raises(MeshingError):
        triangulate_silhouette(bad)


def test_bad_density():
    with pytest.raises(MeshingError, match="density"):
        triangulate_silhouette(_ellipse(10, 5), density=0)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(0.4, 1.0), min_size=7, max_size=14), st.floats(0.0, 6.28))
def test_random_star_polygons(radii, phase):
    # star-shaped polygons are simple; the mesh must cover them and keep 20°
    r = np.asarray(radii) * 100
    t = phase + np.linspace(0, 2 * np.pi, len(r), endpoint=False)
    c = np.column_stack([150 + r * np.cos(t), 150 + r * np.sin(t)])
    x, y = c[:, 0], c[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    m = triangulate_silhouette(c, offset=0.0, density=0.3)
    q = mesh_quality(m.vertices, m.triangles)
    assert q["min_angle"] >= 20.0
    assert abs(q["area"] - area) / area < 0.01


@pytest.mark.parametrize("name", PICTURES)
def test_shared_picture_meshes(shared_data, name):
    sil = extract_silhouette(load_picture(shared_data / "pictures" / name))
    m = triangulate_silhouette(sil.contour)
    q = mesh_quality(m.vertices, m.triangles)
    assert abs(q["area"] - sil.area) / sil.area < 0.01
    assert _centroids_inside(m, sil.mask).all()
    assert q["min_angle"] >= 20.0
    assert 2000 <= len(m.vertices) <= 6000
