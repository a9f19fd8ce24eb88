"""glTF export: structure, one key per output frame, the loaded file reproduces the animation."""

from __future__ import annotations

import json
import struct

import numpy as np
import pygltflib
import pytest

from fishmocap.animation import Animation
from fishmocap.model import TargetModel
from fishmocap.render.gl import Renderer
from fishmocap.render.gltf import GltfExportError, export_glb
from tests.render.test_gl import grid_picture_model, mesh3d_model, sphere

WORLD = (640.0, 360.0)


def swim(model: TargetModel, n: int, *, fps: float = 30.0, seed: int = 0) -> Animation:
    """A swimming motion: body wave growing toward the tail, turning and travelling."""
    rng = np.random.default_rng(seed)
    rest = model.vertices.copy()
    c = rest[:, :2].mean(axis=0)
    x = rest[:, 0] - c[0]
    length = float(np.ptp(rest[:, 0]))
    u = (x - x.min()) / length  # 0 at the tail … 1 at the head (+x)
    t = np.arange(n) / fps
    out = np.empty((n, *rest.shape), np.float32)
    for k in range(n):
        p = rest.copy()
        p[:, :2] -= c
        bend = 0.12 * length * (1 - u) ** 2 * np.sin(2 * np.pi * (1.3 * u - 1.5 * t[k]))
        p[:, 1] += bend + 0.01 * length * (1 - u) * rng.standard_normal()
        th = 0.5 * np.sin(0.7 * t[k]) + 2.8  # headings near ±π test the unwrapping
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        p[:, :2] = p[:, :2] @ rot.T + (
            WORLD[0] / 2 + 150 * np.cos(t[k]),
            WORLD[1] / 2 + 60 * np.sin(t[k]),
        )
        out[k] = p
    return Animation(
        fps=fps,
        times=t,
        source_index=t * fps,
        vertices=out,
        controls={},
        tracked=np.ones(n, bool),
        world_size=WORLD,
        scale_k=1.0,
    )


def _accessor(g: pygltflib.GLTF2, blob: bytes, index: int) -> np.ndarray:
    acc = g.accessors[index]
    view = g.bufferViews[acc.bufferView]
    dtype = {5126: np.float32, 5123: np.uint16, 5125: np.uint32, 5121: np.uint8}[acc.componentType]
    ncomp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    stride = view.byteStride or np.dtype(dtype).itemsize * ncomp
    assert stride == np.dtype(dtype).itemsize * ncomp  # tightly packed
    assert start % np.dtype(dtype).itemsize == 0  # aligned
    assert start + acc.count * stride <= view.byteOffset + view.byteLength
    arr = np.frombuffer(blob, dtype=dtype, count=acc.count * ncomp, offset=start)
    return arr.reshape(acc.count, ncomp) if ncomp > 1 else arr


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q.astype(np.float64)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _sample(times: np.ndarray, vals: np.ndarray, t: float) -> np.ndarray:
    """A LINEAR sampler at time t (clamped outside its keys), per component."""
    vals = vals.reshape(len(times), -1)
    return np.array([np.interp(t, times, vals[:, c]) for c in range(vals.shape[1])])


def _trs(node, anim: dict[str, np.ndarray]) -> np.ndarray:
    m = np.eye(4)
    q = anim.get("rotation", node.rotation)
    if q is not None:
        q = np.asarray(q, np.float64)
        m[:3, :3] = _quat_matrix(q / np.linalg.norm(q))
    t = anim.get("translation", node.translation)
    if t is not None:
        m[:3, 3] = t
    assert node.scale is None and node.matrix is None
    return m


def reconstruct(path, key: int) -> np.ndarray:
    """World vertices at animation key ``key``, from the file alone (glTF semantics).

    Evaluates every channel at t = key / fps (each with its own sampler input), the node
    hierarchy, the morph targets and, when the mesh is skinned, linear-blend skinning
    (inverse bind matrices identity when absent; weights float or normalised bytes).
    """
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    info = g.scenes[0].extras["fishmocap"]
    t = key / info["fps"]
    prim = g.meshes[0].primitives[0]
    base = _accessor(g, blob, prim.attributes.POSITION).astype(np.float64)
    anim = g.animations[0]
    per_node: dict[int, dict[str, np.ndarray]] = {}
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        assert s.interpolation == "LINEAR"
        times = _accessor(g, blob, s.input).astype(np.float64)
        assert (np.diff(times) > 0).all()
        acc = g.accessors[s.input]
        assert acc.min == [float(times[0])] and acc.max == [float(times[-1])]
        vals = _accessor(g, blob, s.output).astype(np.float64)
        per_node.setdefault(ch.target.node, {})[ch.target.path] = _sample(times, vals, t)
    mesh_node = next(i for i, n in enumerate(g.nodes) if n.mesh == 0)
    weights = per_node.get(mesh_node, {}).get("weights")
    local = base.copy()
    for j, tgt in enumerate(prim.targets or []):
        local += weights[j] * _accessor(g, blob, tgt["POSITION"])
    parent = {c: i for i, n in enumerate(g.nodes) for c in (n.children or [])}

    def world(i: int) -> np.ndarray:
        m = _trs(g.nodes[i], per_node.get(i, {}))
        return world(parent[i]) @ m if i in parent else m

    node = g.nodes[mesh_node]
    hom = np.column_stack([local, np.ones(len(local))])
    if node.skin is None:
        out = hom @ world(mesh_node).T
    else:
        assert node.translation is None and node.rotation is None and mesh_node not in parent
        skin = g.skins[node.skin]
        if skin.inverseBindMatrices is None:
            ibm = np.broadcast_to(np.eye(4), (len(skin.joints), 4, 4))
        else:  # column-major MAT4s
            ibm = _accessor(g, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
        mats = np.stack([world(j) @ ibm[i] for i, j in enumerate(skin.joints)])
        joints = _accessor(g, blob, prim.attributes.JOINTS_0).astype(int)
        w = _accessor(g, blob, prim.attributes.WEIGHTS_0).astype(np.float64)
        if g.accessors[prim.attributes.WEIGHTS_0].componentType == 5121:
            w = w / 255.0
        out = np.zeros_like(hom)
        for c in range(4):
            out += w[:, c : c + 1] * np.einsum("vij,vj->vi", mats[joints[:, c]], hom)
    world_pts = out[:, :3]
    w_, h_ = info["world_size"]
    s_ = info["metres_per_unit"]
    return np.column_stack(
        [world_pts[:, 0] / s_ + w_ / 2, h_ / 2 - world_pts[:, 1] / s_, world_pts[:, 2] / s_]
    )


@pytest.fixture
def picture_case(rng):
    tex = np.zeros((120, 200, 4), np.uint8)
    yy, xx = np.mgrid[:120, :200]
    tex[..., 0] = xx
    tex[..., 1] = 2 * yy
    tex[..., 2] = 200
    tex[..., 3] = np.where(((xx - 100) / 95) ** 2 + ((yy - 60) / 55) ** 2 <= 1, 255, 0)
    model = grid_picture_model(tex, n=14)
    return model, swim(model, 75)


def test_structure_and_one_key_per_frame(tmp_path, picture_case) -> None:
    model, anim = picture_case
    path = tmp_path / "fish.glb"
    info = export_glb(model, anim, path)
    raw = path.read_bytes()
    magic, version, length = struct.unpack("<4sII", raw[:12])
    assert (magic, version, length) == (b"glTF", 2, len(raw)) and info.n_bytes == len(raw)
    jlen, jtype = struct.unpack("<I4s", raw[12:20])
    assert jtype == b"JSON" and jlen % 4 == 0
    json.loads(raw[20 : 20 + jlen])

    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    assert g.asset.version == "2.0" and len(blob) == g.buffers[0].byteLength
    prim = g.meshes[0].primitives[0]
    n_v = model.n_vertices
    pos = _accessor(g, blob, prim.attributes.POSITION)
    acc = g.accessors[prim.attributes.POSITION]
    assert pos.shape == (n_v, 3)
    np.testing.assert_array_equal(acc.min, pos.min(axis=0))
    np.testing.assert_array_equal(acc.max, pos.max(axis=0))
    nrm = _accessor(g, blob, prim.attributes.NORMAL)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1, atol=1e-5)
    assert (nrm[:, 2] > 0.999).all()  # the picture faces the viewer (+Z)
    np.testing.assert_allclose(_accessor(g, blob, prim.attributes.TEXCOORD_0), model.uvs)
    idx = _accessor(g, blob, prim.indices).reshape(-1, 3)
    assert idx.shape == (model.n_triangles, 3) and idx.max() == n_v - 1
    assert sorted(map(sorted, idx.tolist())) == sorted(map(sorted, model.triangles.tolist()))
    for tgt in prim.targets:
        t_acc = g.accessors[tgt["POSITION"]]
        assert t_acc.count == n_v and t_acc.min is not None and t_acc.max is not None
    assert 1 <= info.n_targets == len(prim.targets) <= 48
    assert len(g.meshes[0].extras["targetNames"]) == info.n_targets

    mat = g.materials[0]
    assert mat.alphaMode == "BLEND" and mat.doubleSided
    img = g.images[mat.pbrMetallicRoughness.baseColorTexture.index]
    assert img.mimeType == "image/png"
    view = g.bufferViews[img.bufferView]
    png = blob[view.byteOffset : view.byteOffset + view.byteLength]
    assert png[:8] == b"\x89PNG\r\n\x1a\n"

    anim_g = g.animations[0]
    assert {c.target.path for c in anim_g.channels} == {"translation", "rotation", "weights"}
    for s in anim_g.samplers:
        times = _accessor(g, blob, s.input)
        assert len(times) == anim.n_frames  # one key per output frame
        np.testing.assert_allclose(times, np.arange(anim.n_frames) / anim.fps, atol=1e-6)
        assert g.accessors[s.input].min == [0.0]
        n_out = g.accessors[s.output].count
        assert n_out in (anim.n_frames, anim.n_frames * info.n_targets)
    w_sampler = next(c.sampler for c in anim_g.channels if c.target.path == "weights")
    weights = _accessor(g, blob, anim_g.samplers[w_sampler].output)
    assert weights.min() >= 0 and weights.max() <= 1  # Blender's default shape-key range
    rot = _accessor(g, blob, anim_g.samplers[1].output)
    np.testing.assert_allclose(np.linalg.norm(rot, axis=1), 1, atol=1e-6)
    assert (np.sum(rot[1:] * rot[:-1], axis=1) > 0).all()  # no flips: short-way slerp


def test_loaded_file_reproduces_every_frame(tmp_path, picture_case) -> None:
    model, anim = picture_case
    path = tmp_path / "fish.glb"
    info = export_glb(model, anim, path)
    body = model.skeleton.body_len
    assert info.max_error_fraction < 1e-3 and info.max_error == pytest.approx(info.max_error_fraction * body)
    worst = 0.0
    for k in (0, 1, 37, anim.n_frames - 1):
        rec = reconstruct(path, k)
        err = np.linalg.norm(rec[:, :2] - anim.vertices[k], axis=1).max()
        worst = max(worst, err)
        np.testing.assert_allclose(rec[:, 2], 0, atol=1e-3)
    assert worst < 1e-3 * body
    assert worst <= info.max_error + 1e-6 * body

    # render one frame of the *loaded* file and the original: the same picture
    k = 50
    r = Renderer(model, size=(320, 180), world_size=WORLD, background=(1.0, 1.0, 1.0))
    a = r.render(reconstruct(path, k)[:, :2])
    b = r.render(anim.vertices[k])
    assert np.abs(a.astype(int) - b.astype(int)).mean() < 0.2
    assert (a[..., :3] != 255).any(axis=2).mean() > 0.02


def test_tolerance_sets_the_number_of_targets(tmp_path, picture_case) -> None:
    model, anim = picture_case
    loose = export_glb(model, anim, tmp_path / "a.glb", tolerance=1e-2)
    tight = export_glb(model, anim, tmp_path / "b.glb", tolerance=1e-5, max_targets=64)
    assert loose.n_targets < tight.n_targets
    assert loose.max_error_fraction <= 1e-2 and tight.max_error_fraction <= 1e-5
    with pytest.warns(RuntimeWarning, match="morph targets"):
        capped = export_glb(
            model, anim, tmp_path / "c.glb", tolerance=1e-7, max_targets=2, residual_joints=False
        )
    assert capped.n_targets == 2 and capped.n_joints == 0
    # with residual joints (the default) a cap never costs accuracy: the rest is exact
    exact = export_glb(model, anim, tmp_path / "d.glb", tolerance=1e-4, max_targets=2)
    assert exact.n_targets <= 2 and exact.n_joints > 0 and exact.max_error_fraction <= 1e-4
    for k in (0, 20, anim.n_frames - 1):
        err = np.linalg.norm(reconstruct(tmp_path / "d.glb", k)[:, :2] - anim.vertices[k], axis=1)
        assert err.max() <= 1e-4 * model.skeleton.body_len


def test_3d_model_with_colours_and_trimesh_load(tmp_path) -> None:
    import trimesh

    v, f = sphere(40, (0, 0, 0), subdivisions=3)
    v[:, 0] *= 2.5  # a long body along x
    colors = np.full((len(v), 4), 255, np.uint8)
    colors[:, 1] = (v[:, 0] - v[:, 0].min()) / np.ptp(v[:, 0]) * 255
    model = mesh3d_model(v, f, colors=colors)
    anim = swim(model, 40)
    path = tmp_path / "ball.glb"
    info = export_glb(model, anim, path)
    assert info.max_error_fraction < 1e-3
    rec = reconstruct(path, 17)
    assert np.linalg.norm(rec - anim.vertices[17], axis=1).max() < 1e-3 * model.skeleton.body_len

    g = pygltflib.GLTF2().load(str(path))
    prim = g.meshes[0].primitives[0]
    assert prim.attributes.COLOR_0 is not None and g.accessors[prim.attributes.COLOR_0].normalized
    assert all("NORMAL" in t for t in prim.targets)  # lighting follows the bending
    assert g.materials[0].alphaMode == "OPAQUE" and not g.extensionsUsed

    scene = trimesh.load(str(path), force="scene")
    (mesh,) = scene.geometry.values()
    assert mesh.vertices.shape == (model.n_vertices, 3) and mesh.faces.shape == (
        model.n_triangles,
        3,
    )


def test_blub_export(tmp_path, shared_data) -> None:
    import trimesh

    m = trimesh.load(shared_data / "models3d" / "blub" / "fish_low_resolution.obj", process=False)
    v = np.asarray(m.vertices)
    v = (v - v.mean(axis=0)) * (150 / np.ptp(v, axis=0).max())
    model = mesh3d_model(v, np.asarray(m.faces))
    anim = swim(model, 30)
    info = export_glb(model, anim, tmp_path / "blub.glb")
    assert info.n_frames == 30 and info.max_error_fraction < 1e-3
    scene = trimesh.load(str(tmp_path / "blub.glb"), force="scene")
    assert sum(len(g.vertices) for g in scene.geometry.values()) == model.n_vertices


def test_bad_input_and_atomicity(tmp_path, picture_case) -> None:
    model, anim = picture_case
    target = tmp_path / "x.glb"
    target.write_bytes(b"old")
    bad = Animation(
        fps=30.0,
        times=anim.times,
        source_index=anim.source_index,
        vertices=anim.vertices[:, :-1],
        controls={},
        tracked=anim.tracked,
        world_size=WORLD,
        scale_k=1.0,
    )
    with pytest.raises(GltfExportError, match="animation.vertices"):
        export_glb(model, bad, target)
    with pytest.raises(GltfExportError, match="metres_per_unit"):
        export_glb(model, anim, target, metres_per_unit=0)
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["x.glb"]
