"""3D meshes: import, cleaning, PCA alignment (§V), top-view snapshot, Blub end to end."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.target.build import build_model
from fishmocap.target.mesh3d import (
    Mesh3D,
    MeshError,
    align_mesh,
    clean_mesh,
    load_mesh,
    top_view_snapshot,
)

from ._helpers import fish_mesh


def _rot_y(deg: float) -> np.ndarray:
    t = np.radians(deg)
    return np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])


@pytest.fixture(scope="module")
def fish_obj(tmp_path_factory):
    """The analytic fish, turned 35° about the file's up (Y) and moved, as an OBJ."""
    m = fish_mesh()
    r = _rot_y(35.0)
    m.vertices = m.vertices @ r.T + [5.0, -2.0, 1.0]
    path = tmp_path_factory.mktemp("fish3d") / "fish.obj"
    m.export(path)
    return path, r


def test_alignment_of_known_fish(fish_obj):
    path, r = fish_obj
    mesh = load_mesh(path)
    al = align_mesh(mesh)
    rot = al.transform[:3, :3]
    assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) and np.linalg.det(rot) > 0
    head_file = r @ [1.0, 0, 0]  # the fish's forward, back and left in file axes
    up_file = r @ [0, 1.0, 0]
    assert abs(rot[1] @ head_file) > 0.98  # long axis → y
    assert rot[2] @ up_file > 0.98  # back → +z
    v = al.mesh.vertices
    assert np.ptp(v[:, 2]) < np.ptp(v[:, 1])  # lying in the x–y plane
    assert np.linalg.norm(v.mean(axis=0)) < 0.3  # centred


def test_built_fish_head_up_and_left_fin_left(fish_obj):
    path, r = fish_obj
    m = build_model(path)
    assert m.kind == "mesh3d" and m.is_3d
    rest = m.rest
    assert rest.head[1] > 0 > rest.tail[1]  # §V: head toward +y
    assert rest.m_dir[1] > 0.95
    # the fish's left (−Z in the file, the longer fin) is −x in the model frame
    assert rest.l_fin[0] < 0 < rest.r_fin[0]
    assert abs(rest.l_fin[0]) > abs(rest.r_fin[0])
    rot = np.asarray(m.meta["transform"])[:3, :3]
    assert rot[0] @ (r @ [0, 0, -1.0]) < -0.95  # model −x is the file's left


def test_flip_up_views_from_below(fish_obj):
    path, _ = fish_obj
    a = align_mesh(load_mesh(path))
    b = align_mesh(load_mesh(path), flip_up=True)
    assert np.allclose(a.transform[2, :3], -b.transform[2, :3])


def test_symmetry_choice_for_upright_long_axis(tmp_path):
    # long axis along the file's Y: the file's up says nothing, bilateral symmetry decides
    m = fish_mesh(left_fin=0.5, right_fin=0.5)
    # file axes: forward → +Y, back → +X, left → ... (a proper rotation)
    rot = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
    m.vertices = m.vertices @ rot.T
    path = tmp_path / "upright.ply"
    m.export(path)
    al = align_mesh(load_mesh(path))
    assert al.z_choice == "symmetry"
    back = rot @ [0, 1.0, 0]
    assert abs(al.transform[2, :3] @ back) > 0.97  # z is the dorsal–ventral axis


def test_snapshot_maps_y_up_to_rows_down():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 2, 0]])
    s = top_view_snapshot(v, np.array([[0, 1, 2]]), size=401, pad=5)
    top = s.model_to_image(np.array([0.0, 2.0]))
    bottom = s.model_to_image(np.array([0.0, 0.0]))
    assert top[1] < bottom[1]  # +y is up the picture
    assert np.allclose(s.image_to_model(top), [0, 2])
    area_px = s.mask.sum() / (s.to_image[0, 0] ** 2)
    assert abs(area_px - 1.0) < 0.03  # the triangle's area (1 unit²), plus a pixel rim


def test_clean_mesh_fixes_what_it_can():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [9, 9, 9], [np.nan, 0, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [0, 1, 2], [0, 0, 1], [0, 1, 4], [0, 2, 5], [0, 1, 7]])
    v2, f2, _, _, notes = clean_mesh(v, f)
    assert len(f2) == 2 and len(v2) == 4
    assert any("unreferenced" in n for n in notes) and any("faces" in n for n in notes)


def test_non_manifold_is_kept_with_a_note():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]])  # edge 0-1 shared by three faces
    _, f2, _, _, notes = clean_mesh(v, f)
    assert len(f2) == 3 and any("non-manifold" in n for n in notes)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"", "empty"),
        (b"\x00\x01garbage\xff" * 10, "not a readable mesh|no triangle mesh"),
        (
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            b"property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
            "no triangle",
        ),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 1 2\n", "no valid triangle|no triangle"),
    ],
)
def test_bad_meshes(tmp_path, content, match):
    suffix = ".ply" if content.startswith(b"ply") else ".obj"
    p = tmp_path / f"bad{suffix}"
    p.write_bytes(content)
    with pytest.raises(MeshError, match=match):
        load_mesh(p)


def test_missing_mesh(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        load_mesh(tmp_path / "none.obj")


def test_vertex_colours_survive(tmp_path):
    import trimesh

    m = fish_mesh()
    m.visual = trimesh.visual.ColorVisuals(
        m, vertex_colors=np.tile([200, 10, 20, 255], (len(m.vertices), 1))
    )
    p = tmp_path / "coloured.ply"
    m.export(p)
    mesh = load_mesh(p)
    assert isinstance(mesh, Mesh3D) and mesh.colors is not None
    assert np.all(mesh.colors[:, :3] == [200, 10, 20])


@pytest.fixture(scope="module")
def blub(shared_data):
    d = shared_data / "models3d" / "blub"
    with pytest.warns(UserWarning, match="fish_texture_rendered.png"):
        control = build_model(d / "fish_control_mesh.obj")
    return build_model(d / "fish.obj"), control


def test_blub_is_aligned(blub):
    for m in blub:
        v, r = m.vertices, m.rest
        assert m.is_3d and r.head[1] > 0 > r.tail[1]  # head toward +y
        ext = np.ptp(v, axis=0)
        assert ext[1] == ext.max() and ext[2] < ext[1]  # lying in x–y, long along y
        # Blub's dorsal fin (the top of the model, the file's +Y) points to +z
        assert np.asarray(m.meta["transform"])[2, 1] > 0.9


def test_blub_points_on_top_view_silhouette(blub):
    for m in blub:
        snap = top_view_snapshot(m.vertices, m.triangles)
        names = ("center", "head", "tail", "l_fin", "r_fin", "jun_tl", "jun_tr", "jun_bl", "jun_br")
        pts = np.vstack([*(m.rest.point(n) for n in names), m.rest.up_axis, m.rest.low_axis])
        px = np.round(snap.model_to_image(pts)).astype(int)
        h, w = snap.mask.shape
        assert np.all((px >= 0) & (px < [w, h]))
        # on or within a pixel of the silhouette
        from scipy.ndimage import binary_dilation

        grown = binary_dilation(snap.mask, iterations=2)
        assert grown[px[:, 1], px[:, 0]].all()


def test_blub_keeps_texture_and_mesh(blub):
    full, control = blub
    assert full.n_vertices == 10786 and full.n_triangles == 21568 and full.uvs is None
    assert control.texture is not None and control.texture.shape[2] == 4
    assert control.uvs is not None and control.uvs.shape == (control.n_vertices, 2)
    assert 0 <= control.uvs.min() and control.uvs.max() <= 1
    assert control.meta["material"]["texture_file"] == "fish_texture_rendered.png"
