"""vertex_normals: area-weighted unit normals, against analytic surfaces."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fishmocap.render.gl import vertex_normals


def test_sphere_normals_are_radial() -> None:
    s = trimesh.creation.icosphere(subdivisions=3, radius=2.0)
    n = vertex_normals(s.vertices, s.faces)
    radial = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    assert n.dtype == np.float32 and n.shape == s.vertices.shape
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    # outward winding: the normals point out, within the facets' angle
    assert np.min(np.einsum("ij,ij->i", n, radial)) > 0.995


def test_area_weighting_and_degenerate_vertices() -> None:
    # Two triangles meeting at vertex 0: one in the x-y plane (area 2), one in the x-z
    # plane (area 1); vertex 4 belongs to no triangle, 5-6-7 is degenerate.
    v = np.array(
        [[0, 0, 0], [2, 0, 0], [0, 2, 0], [0, 0, 1], [9, 9, 9], [1, 1, 1], [2, 2, 2], [3, 3, 3]], float
    )
    t = np.array([[0, 1, 2], [0, 3, 1], [5, 6, 7]])
    n = vertex_normals(v, t)
    expect = np.array([0.0, 2.0, 4.0])  # 2 x area along +z (4) plus 2 x area along +y (2)
    np.testing.assert_allclose(n[0], expect / np.linalg.norm(expect), atol=1e-6)
    np.testing.assert_allclose(n[2], [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(n[3], [0, 1, 0], atol=1e-6)
    for k in (4, 5, 6, 7):
        np.testing.assert_array_equal(n[k], [0, 0, 1])


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="does not exist"):
        vertex_normals(np.zeros((3, 3)), np.array([[0, 1, 3]]))
    with pytest.raises(ValueError, match="expected"):
        vertex_normals(np.zeros((3, 2)), np.array([[0, 1, 2]]))
