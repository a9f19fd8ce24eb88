"""glTF export of a retargeted swim with fold-guard frames: every output frame within 0.1 % BL.

The fold guard (retarget/twolevel.py) relaxes a few vertices per frame where MLS would
fold the mesh; those corrections are not spanned by a shared PCA basis. The exporter
carries them exactly as the translation of one joint per affected vertex (a skin whose
root joint holds the global motion). These tests retarget a generated swim onto the
bundled cartoon fish, with many such frames, and check from the *loaded file* that every
output frame's vertices are within the tolerance, and that morph targets alone would not be.
"""

from __future__ import annotations

import numpy as np
import pygltflib
import pytest

from fishmocap.render.gltf import export_glb
from tests.render.test_gltf import _accessor, _quat_matrix, reconstruct

REPO_DATA = "src/fishmocap/data/cartoon_fish.png"


@pytest.fixture(scope="module")
def fold_swim(tmp_path_factory: pytest.TempPathFactory):
    """Cartoon fish (1.3 k vertices) on a 2 s generated swim, 5 interpolated frames:
    355 output frames, many of them relaxed by the fold guard."""
    from pathlib import Path

    from fishmocap.retarget.twolevel import retarget_motion
    from fishmocap.synth import generate_fish_video
    from fishmocap.target.build import build_model

    repo = Path(__file__).resolve().parents[2]
    tmp = tmp_path_factory.mktemp("glb-fold")
    model = build_model(repo / REPO_DATA, density=0.3)
    truth = generate_fish_video(tmp / "v.mp4", width=320, height=192, seconds=2, seed=3).truth
    anim = retarget_motion(truth, model, interp=5, progress=False)
    assert anim.meta["frames_untangled"] > anim.n_frames // 10  # the case this is about
    return model, anim, tmp


def reconstruct_all(path) -> np.ndarray:
    """World (x, y) of every vertex at every key, from the loaded file (vectorised).

    Assumes the exporter's skinned layout (mesh node, root joint with the global motion,
    one child joint per corrected vertex, weights 1); the general evaluator
    ``test_gltf.reconstruct`` cross-checks it on a few keys.
    """
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    info = g.scenes[0].extras["fishmocap"]
    n = info["frames"]
    t = np.arange(n) / info["fps"]
    prim = g.meshes[0].primitives[0]
    base = _accessor(g, blob, prim.attributes.POSITION).astype(np.float64)
    targets = np.stack([_accessor(g, blob, tg["POSITION"]) for tg in prim.targets]).astype(np.float64)
    anim = g.animations[0]
    chans: dict[tuple[int, str], np.ndarray] = {}
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        times = _accessor(g, blob, s.input).astype(np.float64)
        vals = _accessor(g, blob, s.output).astype(np.float64).reshape(len(times), -1)
        chans[ch.target.node, ch.target.path] = np.stack(
            [np.interp(t, times, vals[:, c]) for c in range(vals.shape[1])], axis=1
        )
    local = base[None] + np.einsum("nk,kvi->nvi", chans[0, "weights"], targets)
    skin = g.skins[g.nodes[0].skin]
    root = skin.joints[0]
    joints = _accessor(g, blob, prim.attributes.JOINTS_0).astype(int)
    w = _accessor(g, blob, prim.attributes.WEIGHTS_0)
    assert (w[:, 0] == 255).all() and (w[:, 1:] == 0).all()
    for slot, node in enumerate(skin.joints[1:], start=1):
        assert not g.nodes[node].children and node in g.nodes[root].children
        (v,) = np.flatnonzero(joints[:, 0] == slot)
        local[:, v] += chans[node, "translation"]
    q = chans[root, "rotation"]
    out = np.empty_like(local)
    for k in range(n):
        out[k] = local[k] @ _quat_matrix(q[k] / np.linalg.norm(q[k])).T + chans[root, "translation"][k]
    w_, h_ = info["world_size"]
    s_ = info["metres_per_unit"]
    return np.stack([out[..., 0] / s_ + w_ / 2, h_ / 2 - out[..., 1] / s_], axis=-1)


def test_every_frame_within_tolerance_with_fold_guard_frames(fold_swim) -> None:
    model, anim, tmp = fold_swim
    body = model.skeleton.body_len
    path = tmp / "fold.glb"
    info = export_glb(model, anim, path)
    assert info.n_joints > 0 and info.n_residual_keys > 0
    assert info.max_error_fraction <= 5e-4 * (1 + 1e-6)  # the default tolerance, 0.05 %

    rec = reconstruct_all(path)
    err = np.linalg.norm(rec - anim.vertices, axis=2)  # (N, V)
    assert err.max() <= 1e-3 * body  # the goal: 0.1 % of the body length, every frame
    assert err.max() <= info.max_error + 1e-6 * body  # and what the exporter reported
    # the general evaluator (channels, hierarchy, LBS) agrees on a few keys
    worst = int(err.max(axis=1).argmax())
    for k in (0, worst, anim.n_frames - 1):
        np.testing.assert_allclose(reconstruct(path, k)[:, :2], rec[k], atol=1e-6 * body)

    # morph targets alone (same cap) are far off on these frames
    with pytest.warns(RuntimeWarning, match="morph targets"):
        pca = export_glb(model, anim, tmp / "pca.glb", residual_joints=False)
    assert pca.n_joints == 0 and pca.max_error_fraction > 1e-3
    # and a looser tolerance needs fewer joints and keys, a smaller file
    loose = export_glb(model, anim, tmp / "loose.glb", tolerance=9e-4)
    assert loose.max_error_fraction <= 9e-4 * (1 + 1e-6)
    assert loose.n_residual_keys < info.n_residual_keys and loose.n_bytes < info.n_bytes


def test_skinned_layout_is_valid_gltf(fold_swim) -> None:
    import trimesh

    model, anim, tmp = fold_swim
    path = tmp / "fold-layout.glb"
    info = export_glb(model, anim, path)
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    n = anim.n_frames
    mesh_node, root = g.nodes[0], g.nodes[1]
    assert g.scenes[0].nodes == [0, 1]  # the skinned mesh node is a root, untransformed
    assert mesh_node.skin == 0 and mesh_node.translation is None and mesh_node.rotation is None
    skin = g.skins[0]
    assert skin.skeleton == 1 and skin.joints == list(range(1, 2 + info.n_joints))
    assert root.children == skin.joints[1:]
    prim = g.meshes[0].primitives[0]
    joints = _accessor(g, blob, prim.attributes.JOINTS_0)
    assert joints.shape == (model.n_vertices, 4) and joints.max() == info.n_joints
    assert sorted(joints[joints[:, 0] > 0, 0].tolist()) == list(range(1, info.n_joints + 1))
    assert g.accessors[prim.attributes.WEIGHTS_0].normalized
    assert len(prim.targets) == info.n_targets <= 128
    extras = g.scenes[0].extras["fishmocap"]
    assert extras["residual_joints"] == info.n_joints
    assert extras["residual_keys"] == info.n_residual_keys

    anim_g = g.animations[0]
    seen = set()
    n_keys = 0
    for ch in anim_g.channels:
        key = (ch.target.node, ch.target.path)
        assert key not in seen  # one channel per node and path
        seen.add(key)
        s = anim_g.samplers[ch.sampler]
        times = _accessor(g, blob, s.input)
        frames = times * anim.fps
        np.testing.assert_allclose(frames, np.round(frames), atol=1e-3)  # keys on output frames
        out = g.accessors[s.output]
        if ch.target.node == 1 or ch.target.path == "weights":
            assert len(times) == n  # one key per output frame: global motion, weights
            assert out.count in (n, n * info.n_targets)
        else:
            assert ch.target.path == "translation" and out.count == len(times) >= 2
            vals = _accessor(g, blob, s.output)
            f = np.round(frames).astype(int)
            # a run of corrected frames is bracketed by zero keys (unless at an end)
            assert (f[0] == 0 or not vals[0].any()) and (f[-1] == n - 1 or not vals[-1].any())
            n_keys += len(times)
    assert n_keys == info.n_residual_keys
    assert {(1, "translation"), (1, "rotation"), (0, "weights")} <= seen

    scene = trimesh.load(str(path), force="scene")
    assert sum(len(m.vertices) for m in scene.geometry.values()) == model.n_vertices


def test_rendered_frame_of_the_loaded_file(fold_swim) -> None:
    """Render the worst morph-only frame from the loaded file: it matches the original."""
    import warnings

    from fishmocap.render.gl import Renderer

    model, anim, tmp = fold_swim
    path = tmp / "fold-render.glb"
    export_glb(model, anim, path)
    with pytest.warns(RuntimeWarning):
        export_glb(model, anim, tmp / "pca-render.glb", residual_joints=False)
    body = model.skeleton.body_len
    errs = [
        np.linalg.norm(reconstruct(tmp / "pca-render.glb", k)[:, :2] - anim.vertices[k], axis=1).max()
        for k in range(0, anim.n_frames, 10)
    ]
    k = 10 * int(np.argmax(errs))
    assert max(errs) > 1e-3 * body  # a frame morph targets alone get wrong
    rec = reconstruct(path, k)[:, :2]
    assert np.linalg.norm(rec - anim.vertices[k], axis=1).max() <= 1e-3 * body
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # CPU fallback without EGL is fine
        r = Renderer(model, size=(320, 192), world_size=anim.world_size, background=(1.0, 1.0, 1.0))
        try:
            a, b = r.render(rec), r.render(anim.vertices[k])
        finally:
            r.close()
    assert (b[..., :3] != 255).any(axis=2).mean() > 0.02
    assert np.abs(a.astype(int) - b.astype(int)).mean() < 0.1
