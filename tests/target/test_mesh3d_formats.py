"""3D input as people have it (issue 14): Draco-compressed glTF, the model's own
base-colour texture in the render, OBJ with an MTL that names its texture.

Draco files are written with DracoPy (tests/target/_draco.py): the analytic fish always,
Blub's textured control mesh from ../shared/data when present. trimesh decodes them with
DracoPy; without it, it read a Draco primitive as zeros and the build failed with "no
valid triangle left after cleaning" (now: a one-line error naming DracoPy; DracoPy is
the ``draco`` extra).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from fishmocap.render.gl import Renderer
from fishmocap.target.build import build_model
from fishmocap.target.mesh3d import load_mesh

from ._helpers import fish_mesh

pytest.importorskip("DracoPy", reason="DracoPy (the draco extra) is not installed")
from ._draco import write_draco_glb  # noqa: E402


def _render_top(model) -> np.ndarray:
    """The model at rest, drawn from the top onto white (its own texture / colours)."""
    v = model.vertices - model.vertices.min(axis=0)
    scale = 200.0 / np.ptp(v[:, :2], axis=0).max()
    v = v * scale + (28.0, 28.0, 0.0)
    v[:, 1] = 256 - v[:, 1]  # model y up → world y down
    r = Renderer(model, size=(256, 256), world_size=(256, 256), background=(1.0, 1.0, 1.0))
    try:
        return r.render(v)
    finally:
        getattr(r, "close", lambda: None)()


def test_draco_glb_loads_with_its_node_transform_and_base_colour(tmp_path) -> None:
    m = fish_mesh()
    p = write_draco_glb(
        tmp_path / "fish.glb",
        m.vertices,
        m.faces,
        base_color=(0.8, 0.2, 0.1, 1.0),
        node_translation=(1.0, 2.0, 3.0),
        node_scale=2.0,
    )
    mesh = load_mesh(p)
    assert mesh.vertices.shape == (len(m.vertices), 3) and len(mesh.faces) == len(m.faces)
    want = np.asarray(m.vertices) * 2.0 + (1.0, 2.0, 3.0)  # the node's transform applied
    np.testing.assert_allclose(mesh.vertices, want, atol=2e-4 * np.ptp(want))  # 16-bit quantised
    assert (mesh.colors[:, :3] == (204, 51, 26)).all()  # the material's base colour
    model = build_model(p)
    assert model.is_3d and model.n_vertices == len(m.vertices)
    img = _render_top(model)
    body = (img[..., :3] != 255).any(axis=2)
    assert body.mean() > 0.05
    # the base colour, shaded: red dominates green and blue on the body
    rgb = img[..., :3][body].astype(float)
    assert (rgb[:, 0] > 1.5 * rgb[:, 1]).mean() > 0.9 and (rgb[:, 0] > 1.5 * rgb[:, 2]).mean() > 0.9


def test_draco_blub_keeps_its_texture_and_renders_like_the_obj(tmp_path, shared_data) -> None:
    import trimesh

    d = shared_data / "models3d" / "blub"
    tri = trimesh.load(d / "fish_control_mesh.obj", process=False)
    tex = np.asarray(
        __import__("PIL.Image", fromlist=["Image"]).open(d / "fish_texture_rendered.png").convert("RGBA")
    )
    uv = np.asarray(tri.visual.uv, np.float64)
    uv_gltf = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])  # OBJ v up → glTF v down
    p = write_draco_glb(tmp_path / "blub.glb", tri.vertices, tri.faces, uvs=uv_gltf, texture=tex)
    mesh = load_mesh(p)
    assert mesh.texture is not None and mesh.texture.shape == tex.shape
    assert mesh.uvs is not None and 0 <= mesh.uvs.min() and mesh.uvs.max() <= 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = build_model(d / "fish_control_mesh.obj")
    model = build_model(p)
    assert model.texture is not None
    a, b = _render_top(model), _render_top(ref)
    ca, cb = (a[..., :3] != 255).any(axis=2), (b[..., :3] != 255).any(axis=2)
    iou = (ca & cb).sum() / (ca | cb).sum()
    colour = np.abs(a[..., :3].astype(int) - b[..., :3].astype(int))[ca & cb].mean()
    assert iou > 0.97 and colour < 6, (iou, colour)


def test_obj_with_mtl_uses_the_texture_it_names(tmp_path) -> None:
    from PIL import Image

    from tests.render.test_gl import quadrant_texture

    m = fish_mesh()
    v = np.asarray(m.vertices)
    # planar UVs from the side (x, y): the texture's quadrants land on the body
    uv = (v[:, :2] - v[:, :2].min(0)) / np.ptp(v[:, :2], axis=0)
    tex = quadrant_texture(64, 96)
    Image.fromarray(tex).save(tmp_path / "scales_map.png")  # a name the sibling rule would not find
    (tmp_path / "koi.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd scales_map.png\n")
    lines = ["mtllib koi.mtl", "usemtl skin"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
    lines += [f"vt {s:.6f} {t:.6f}" for s, t in uv]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in np.asarray(m.faces)]
    p = tmp_path / "koi.obj"
    p.write_text("\n".join(lines) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # no "using the picture beside it" guess
        mesh = load_mesh(p)
    assert mesh.texture is not None and mesh.texture.shape[:2] == (64, 96)
    np.testing.assert_array_equal(mesh.texture[..., :3], tex[..., :3])
    assert mesh.uvs is not None
    # the render shows the texture's colours (shaded; the top view sees the back and flanks)
    model = build_model(p)
    img = _render_top(model)
    body = (img[..., :3] != 255).any(axis=2)
    rgb = img[..., :3][body].astype(int)
    red = ((rgb[:, 0] > 2 * rgb[:, 1]) & (rgb[:, 0] > 2 * rgb[:, 2])).mean()
    blue = ((rgb[:, 2] > 2 * rgb[:, 0]) & (rgb[:, 2] > 2 * rgb[:, 1])).mean()
    green = ((rgb[:, 1] > 2 * rgb[:, 0]) & (rgb[:, 1] > 2 * rgb[:, 2])).mean()
    assert sorted([red, green, blue])[1] > 0.05, (red, green, blue)  # two of them at least


def test_bad_draco_data_is_a_clear_error(tmp_path) -> None:
    from fishmocap.target.mesh3d import MeshError

    m = fish_mesh()
    p = write_draco_glb(tmp_path / "fish.glb", m.vertices, m.faces)
    data = bytearray(p.read_bytes())
    start = data.find(b"DRACO")
    data[start : start + 64] = b"\xff" * 64
    bad = tmp_path / "bad.glb"
    bad.write_bytes(bytes(data))
    with pytest.raises(MeshError, match="Draco-compressed data does not decode"):
        load_mesh(bad)


def test_draco_without_dracopy_says_what_to_install(tmp_path, monkeypatch) -> None:
    import sys

    from fishmocap.target.mesh3d import MeshError

    m = fish_mesh()
    p = write_draco_glb(tmp_path / "fish.glb", m.vertices, m.faces)
    monkeypatch.setitem(sys.modules, "DracoPy", None)  # as if not installed
    with pytest.raises(MeshError, match="DracoPy"):  # not "no valid triangle left after cleaning"
        load_mesh(p)
