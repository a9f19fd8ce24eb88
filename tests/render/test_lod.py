"""The level-of-detail render mesh (render.lod) against the model mesh it stands for."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

import fishmocap.render.gl as glmod
from fishmocap.model import TargetModel, compute_skeleton
from fishmocap.render.gl import Renderer
from fishmocap.render.lod import (
    MESH_EDGE_PX,
    MIN_SAVING,
    _outline_loop,
    _target_triangles,
    mesh_lod,
    picture_lod,
)
from fishmocap.target.build import build_model

needs_gl = pytest.mark.skipif(not glmod.gl_available(), reason="no EGL / OpenGL 3.3 context on this machine")


@pytest.fixture(scope="module")
def cartoon() -> TargetModel:
    with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as p:
        return build_model(p)


def _grid(n: int, hole: bool = False) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = np.meshgrid(np.arange(n + 1.0), np.arange(n + 1.0))
    v = np.column_stack([xs.ravel(), ys.ravel()])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    tris = []
    for i in range(n):
        for j in range(n):
            if hole and n // 3 <= i < 2 * n // 3 and n // 3 <= j < 2 * n // 3:
                continue
            a, b, c, d = idx[i, j], idx[i, j + 1], idx[i + 1, j], idx[i + 1, j + 1]
            tris += [(a, b, d), (a, c, d)]  # one of each orientation
    return v, np.asarray(tris, np.int64)


def test_outline_loop_walks_the_boundary_whatever_the_orientation() -> None:
    v, t = _grid(6)
    loop = _outline_loop(t, len(v))
    assert loop is not None and len(loop) == 24 and len(set(loop.tolist())) == 24
    on_edge = (v[loop] == 0) | (v[loop] == 6)
    assert np.all(on_edge.any(axis=1))
    steps = np.abs(np.diff(v[np.r_[loop, loop[:1]]], axis=0)).sum(axis=1)
    assert np.all(steps == 1)  # consecutive outline vertices are neighbours
    v, t = _grid(6, hole=True)
    assert _outline_loop(t, len(v)) is None  # two loops: the model mesh is drawn


def test_picture_lod_is_an_exact_embedding(cartoon: TargetModel) -> None:
    """At ~180 px on screen: fewer than MIN_SAVING of the triangles; outline vertices are
    model vertices; convex weights; the combinations follow any affine motion exactly."""
    lod = picture_lod(cartoon, 0.35)
    assert lod is not None
    assert len(lod.triangles) <= MIN_SAVING * len(cartoon.triangles)
    assert len(lod.triangles) < 0.35 * len(cartoon.triangles)
    w = lod.weights
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1.0)
    loop = set(_outline_loop(np.asarray(cartoon.triangles, np.int64), cartoon.n_vertices).tolist())
    outline = _outline_loop(np.asarray(lod.triangles, np.int64), lod.n_vertices)
    assert outline is not None and len(outline) >= 20
    np.testing.assert_array_equal(w[outline], np.tile([1.0, 0.0, 0.0], (len(outline), 1)))
    assert set(lod.index[outline, 0].tolist()) <= loop  # the model's own outline vertices
    rest = lod.positions(cartoon.vertices)
    a = np.array([[0.8, -0.6], [0.6, 0.8]]) * 1.7
    moved = lod.positions(cartoon.vertices @ a.T + (30.0, -4.0))
    np.testing.assert_allclose(moved, rest @ a.T + (30.0, -4.0), atol=1e-9)
    p = rest[lod.triangles]
    cross = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (
        p[:, 2, 0] - p[:, 0, 0]
    )
    assert np.all(cross > 0)  # counter-clockwise, none degenerate


def test_no_lod_where_it_saves_little_or_for_3d(cartoon: TargetModel) -> None:
    assert picture_lod(cartoon, 1.0) is None  # the model at its own size: little to save
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    t = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    m3 = TargetModel(
        kind="mesh3d", vertices=v, triangles=t, rest=cartoon.rest, skeleton=compute_skeleton(cartoon.rest)
    )
    assert picture_lod(m3, 0.2) is None  # (mesh_lod: below)


@needs_gl
def test_lod_render_matches_the_model_mesh(cartoon: TargetModel) -> None:
    """The cartoon ~180 px long, swimming (bent, turned): the level of detail covers the
    same pixels (IoU >= 0.998) with the same colours (mean difference < 0.5 of 255)."""
    scale = 0.35
    size = (480, 272)
    world = (size[0] / scale, size[1] / scale)
    rest = cartoon.vertices - cartoon.vertices.mean(axis=0) + np.array(world) / 2
    x = rest[:, 0]
    u = (x - x.min()) / np.ptp(x)
    full = Renderer(cartoon, size=size, world_size=world, samples=0)
    lod = Renderer(cartoon, size=size, world_size=world, samples=0, lod=True)
    assert lod.lod is not None and lod.n_triangles < full.n_triangles / 3
    for k in range(4):
        p = rest.copy()
        p[:, 1] += 0.12 * np.ptp(x) * (1 - u) ** 2 * np.sin(2 * np.pi * (1.2 * u - k / 4))
        th = 0.4 * k
        c = p.mean(axis=0)
        p = (p - c) @ np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]).T + c
        a = full.render(p).astype(int)
        b = lod.render(p).astype(int)
        ca, cb = a[..., 3] > 0, b[..., 3] > 0
        assert (ca & cb).sum() / (ca | cb).sum() >= 0.998
        assert np.abs(a - b)[ca | cb][:, :3].mean() < 0.5
    with pytest.raises(glmod.RenderError, match="vertices"):
        lod.render(rest[:10])  # the model's vertices are what it takes


# ------------------------------------------------------------------ 3D: decimated meshes


def _mesh_model(
    v: np.ndarray, t: np.ndarray, like: TargetModel, uvs: np.ndarray | None = None
) -> TargetModel:
    return TargetModel(
        kind="mesh3d",
        vertices=v,
        triangles=t,
        uvs=uvs,
        rest=like.rest,
        skeleton=compute_skeleton(like.rest),
    )


@pytest.fixture(scope="module")
def ellipsoid(cartoon: TargetModel) -> TargetModel:
    """An ellipsoid 200 x 60 x 40 units, 20 480 triangles (icosphere, 5 subdivisions)."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=5)
    v = np.asarray(s.vertices) * (100.0, 30.0, 20.0)
    return _mesh_model(v, np.asarray(s.faces), cartoon)


def test_mesh_lod_is_a_convex_embedding_on_the_surface(ellipsoid: TargetModel) -> None:
    """At 1 px a unit (the ellipsoid 200 px long): about as many triangles as its surface
    needs at MESH_EDGE_PX (within 10 %), each vertex a convex combination of one model
    triangle's (so on the model's surface), following any affine motion exactly."""
    lod = mesh_lod(ellipsoid, 1.0)
    assert lod is not None
    v = ellipsoid.vertices
    target = _target_triangles(v, np.asarray(ellipsoid.triangles), 1.0, MESH_EDGE_PX)
    assert abs(len(lod.triangles) - target) <= 0.1 * target
    assert len(lod.triangles) < 0.25 * len(ellipsoid.triangles)
    w = lod.weights
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1.0)
    tris = {tuple(sorted(t)) for t in np.asarray(ellipsoid.triangles).tolist()}
    assert all(tuple(sorted(i)) in tris for i in lod.index.tolist())  # one model triangle each
    p = lod.positions(v)
    r = np.sqrt(((p / (100.0, 30.0, 20.0)) ** 2).sum(axis=1))
    assert np.all(np.abs(r - 1.0) < 1e-3)  # on the ellipsoid, within the mesh's own sagitta
    a = np.array([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.3]]) * 1.7
    np.testing.assert_allclose(
        lod.positions(v @ a.T + (30.0, -4.0, 2.0)), p @ a.T + (30.0, -4.0, 2.0), atol=1e-9
    )
    assert np.all(np.bincount(lod.triangles.ravel(), minlength=lod.n_vertices) > 0)


def test_no_mesh_lod_for_pictures_or_where_it_saves_little(
    cartoon: TargetModel, ellipsoid: TargetModel
) -> None:
    assert mesh_lod(cartoon, 0.35) is None
    assert mesh_lod(ellipsoid, 10.0) is None  # 2 000 px long: the model's own triangles
    assert mesh_lod(ellipsoid, float("nan")) is None


def test_mesh_lod_keeps_open_borders_of_textured_meshes(cartoon: TargetModel) -> None:
    """A textured sheet (its edge stands for a seam where a mesh's vertices are split):
    every border vertex stays, and texture coordinates are interpolated exactly."""
    n = 60
    xs, ys = np.meshgrid(np.linspace(0, 120, n + 1), np.linspace(0, 60, n + 1))
    v = np.column_stack([xs.ravel(), ys.ravel(), 3.0 * np.sin(xs.ravel() / 20.0)])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    t = np.concatenate(
        [
            np.column_stack([idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()]),
            np.column_stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]),
        ]
    )
    uvs = np.column_stack([xs.ravel() / 120.0, ys.ravel() / 60.0])
    sheet = _mesh_model(v, t, cartoon, uvs=uvs)
    lod = mesh_lod(sheet, 0.5)
    assert lod is not None and len(lod.triangles) < 0.5 * len(t)
    p = lod.positions(v)
    np.testing.assert_allclose(lod.uvs, p[:, :2] / (120.0, 60.0), atol=1e-5)
    border = (xs.ravel() == 0) | (xs.ravel() == 120) | (ys.ravel() == 0) | (ys.ravel() == 60)
    kept = {tuple(q) for q in np.round(p[:, :2], 6).tolist()}
    assert all(tuple(q) in kept for q in np.round(v[border, :2], 6).tolist())


@needs_gl
def test_mesh_lod_render_matches_the_model_mesh(ellipsoid: TargetModel) -> None:
    """The ellipsoid 200 px long, lit, turned and bent: the level of detail covers the same
    pixels (IoU >= 0.996) with nearly the same shading (mean difference < 1 of 255)."""
    size = (480, 272)
    world = (480.0, 272.0)
    rest = ellipsoid.vertices + (240.0, 136.0, 0.0)
    full = Renderer(ellipsoid, size=size, world_size=world, samples=0, background=(0.3, 0.5, 0.7))
    lod = Renderer(ellipsoid, size=size, world_size=world, samples=0, background=(0.3, 0.5, 0.7), lod=True)
    assert lod.lod is not None and lod.n_triangles < full.n_triangles / 4
    bg = np.array([0.3, 0.5, 0.7]) * 255
    for k in range(4):
        th = 0.5 * k
        c = rest.mean(axis=0)
        rot = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
        p = (rest - c) @ rot.T + c
        p[:, 1] += 12.0 * np.sin(np.pi * (p[:, 0] - c[0]) / 100.0)
        a = full.render(p).astype(int)
        b = lod.render(p).astype(int)
        ca = np.abs(a[..., :3] - bg).max(axis=-1) > 2
        cb = np.abs(b[..., :3] - bg).max(axis=-1) > 2
        assert (ca & cb).sum() / (ca | cb).sum() >= 0.996
        assert np.abs(a - b)[ca | cb][:, :3].mean() < 1.0


def test_mesh_lod_ignores_pieces_that_collapse_away_and_flat_triangles(ellipsoid: TargetModel) -> None:
    """Lone triangles (which the decimation removes, renumbering the rest) before the
    mesh, and zero-area triangles in it: still a level of detail, convex weights, every
    vertex on the ellipsoid (regression: the replay's -1 mapping made it None)."""
    v0, t0 = ellipsoid.vertices, np.asarray(ellipsoid.triangles)
    lone = np.array([[300.0 + 5 * i, 0.0, 0.0] for i in range(3 * 40)])
    lone[1::3, 0] += 1.0
    lone[2::3, 1] += 1.0
    v = np.concatenate([lone, v0])
    t = np.concatenate([np.arange(len(lone)).reshape(-1, 3), t0 + len(lone)])
    flat = np.array([[t0[i, 0], t0[i, 0], t0[i, 1]] for i in range(0, 600, 3)]) + len(lone)
    t = np.concatenate([t, flat])
    lod = mesh_lod(_mesh_model(v, t, ellipsoid), 1.0)
    assert lod is not None
    assert np.all(np.isfinite(lod.weights)) and np.all(lod.weights >= 0)
    assert np.allclose(lod.weights.sum(axis=1), 1.0)
    p = lod.positions(v)
    on = np.abs(np.sqrt(((p / (100.0, 30.0, 20.0)) ** 2).sum(axis=1)) - 1.0) < 1e-3
    assert on.mean() > 0.97  # the ellipsoid's vertices (the lone triangles may keep some)


@needs_gl
def test_lit_lod_keeps_the_rest_z_for_two_column_vertices(ellipsoid: TargetModel) -> None:
    """A 3D model given (x, y) keeps its rest z, in the lighting too, whatever an earlier
    frame's z was (regression: the normals used the previous 3-column frame's z)."""
    size, world = (240, 136), (480.0, 272.0)
    rest = ellipsoid.vertices + (240.0, 136.0, 0.0)
    fresh = Renderer(ellipsoid, size=size, world_size=world, samples=0, lod=True)
    used = Renderer(ellipsoid, size=size, world_size=world, samples=0, lod=True)
    assert used.lod is not None
    squashed = rest * (1.0, 1.0, -3.0)
    used.render(squashed)
    np.testing.assert_array_equal(used.render(rest[:, :2]), fresh.render(rest[:, :2]))
