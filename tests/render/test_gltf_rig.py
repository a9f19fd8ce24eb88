"""The rig layout of the glTF export (issue 14): a skeleton an animator can pose, checked
from the file alone (glTF semantics), in Blender (bpy, skipped without it) and at a
chosen key rate.

The case: the bundled cartoon fish (coarse mesh) on a 1 s analytic swim (30 fps, 31
frames, turning), retargeted with the defaults (interp 5: 181 output frames at 180 fps).
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from scipy.spatial import cKDTree

from fishmocap.render.gltf import GltfExportError, export_glb, glb_world_mapping
from tests.render.test_gltf import _accessor, reconstruct
from tests.retarget._fish import swim_motion

REPO = Path(__file__).resolve().parents[2]
CARTOON = REPO / "src" / "fishmocap" / "data" / "cartoon_fish.png"


@pytest.fixture(scope="module")
def rigged(tmp_path_factory: pytest.TempPathFactory) -> dict:
    from fishmocap.retarget.twolevel import retarget_motion
    from fishmocap.target.build import build_model

    tmp = tmp_path_factory.mktemp("glb-rig")
    model = build_model(CARTOON, density=0.3)
    anim = retarget_motion(swim_motion(31, turn=0.05), model, progress=False)
    path = tmp / "fish.glb"
    info = export_glb(model, anim, path, rig=True)
    return {"model": model, "anim": anim, "path": path, "info": info, "tmp": tmp}


def _world(anim, k: int) -> np.ndarray:
    """Output frame k of the animation as (V, 3) world points (z = 0 for a picture)."""
    v = np.zeros((anim.n_vertices, 3))
    v[:, :2] = anim.vertices[k]
    return v


def test_rig_structure_keys_at_the_source_rate(rigged) -> None:
    info, path = rigged["info"], rigged["path"]
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    assert len(g.skins) == 1 and len(g.meshes) == 1
    names = [g.nodes[j].name for j in g.skins[0].joints]
    assert len(names) == info.n_bones <= 30
    assert names[0] == "center" and {"head", "tail", "l_fin", "r_fin", "up_axis[0]", "low_axis[0]"} <= set(
        names
    )
    # keys at the source's 30 fps (not the 180 fps output rate): 31 keys, 0 … 1 s
    assert info.fps == 30.0 and info.n_frames == 31
    t = _accessor(g, blob, g.animations[0].samplers[0].input)
    np.testing.assert_allclose(t, np.arange(31) / 30.0, atol=1e-6)
    prim = g.meshes[0].primitives[0]
    w = _accessor(g, blob, prim.attributes.WEIGHTS_0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-5)
    assert (w >= 0).all()
    assert 0 < info.n_targets <= 24  # 12 correctives, as +/- pairs
    # the report: correctives cut the skin's error; both measured
    assert info.max_error_fraction < 0.01 and info.median_error_fraction < info.median_error_skin_fraction
    assert info.max_error_fraction < info.max_error_skin_fraction


def test_file_reproduces_the_mls_result_within_the_reported_error(rigged) -> None:
    model, anim, info, path = (rigged[k] for k in ("model", "anim", "info", "path"))
    body = model.skeleton.body_len
    worst = 0.0
    for key in (0, 7, 15, 30):
        got = reconstruct(path, key)
        want = _world(anim, 6 * key)  # key k = output frame 6k (interp 5)
        worst = max(worst, float(np.linalg.norm(got - want, axis=1).max()) / body)
    assert worst < 0.01
    assert worst <= info.max_error_fraction + 1e-5  # float32 storage adds nothing visible


def test_fewer_correctives_more_error_and_zero_drops_them(rigged) -> None:
    model, anim, tmp = rigged["model"], rigged["anim"], rigged["tmp"]
    none = export_glb(model, anim, tmp / "skin.glb", rig=True, correctives=0)
    assert none.n_targets == 0
    assert none.max_error_fraction == pytest.approx(none.max_error_skin_fraction)
    assert none.max_error_fraction > rigged["info"].max_error_fraction
    g = pygltflib.GLTF2().load(str(tmp / "skin.glb"))
    assert not g.meshes[0].primitives[0].targets
    got = reconstruct(tmp / "skin.glb", 15)
    err = np.linalg.norm(got - _world(anim, 90), axis=1).max() / model.skeleton.body_len
    assert err <= none.max_error_fraction + 1e-5


def test_chosen_key_rate_resamples(rigged) -> None:
    model, anim, tmp = rigged["model"], rigged["anim"], rigged["tmp"]
    info = export_glb(model, anim, tmp / "f24.glb", rig=True, fps=24)
    assert info.fps == 24 and info.n_frames == 25  # 1 s at 24 fps: keys 0 … 24
    # key 12 is 0.5 s = output frame 90
    got = reconstruct(tmp / "f24.glb", 12)
    err = np.linalg.norm(got - _world(anim, 90), axis=1).max() / model.skeleton.body_len
    assert err < 0.01
    # the exact layout takes fps too
    exact = export_glb(model, anim, tmp / "exact30.glb", fps=30)
    assert exact.n_frames == 31 and exact.fps == 30


def test_rig_needs_control_points(tmp_path, rigged) -> None:
    from dataclasses import replace

    anim = replace(rigged["anim"], controls={})
    with pytest.raises(GltfExportError, match="control points"):
        export_glb(rigged["model"], anim, tmp_path / "x.glb", rig=True)
    assert not (tmp_path / "x.glb").exists()
    with pytest.raises(GltfExportError, match="correctives"):
        export_glb(rigged["model"], rigged["anim"], tmp_path / "x.glb", rig=True, correctives=-1)


def blender_probe(path: Path, out: Path, frames: list[int]) -> dict:
    """Import ``path`` with bpy in a subprocess (tests/render/_blender_probe.py)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))
    cmd = [sys.executable, "-m", "tests.render._blender_probe", str(path), str(out), *map(str, frames)]
    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    d = np.load(out)
    return {"rest": d["rest"], "evaluated": d["evaluated"], "report": json.loads(str(d["report"]))}


@pytest.mark.slow
def test_blender_imports_one_armature_on_whole_frames(rigged) -> None:
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("bpy (Blender as a Python module) is not installed")
    model, anim, info, path = (rigged[k] for k in ("model", "anim", "info", "path"))
    frames = [0, 7, 15, 23, 30]
    b = blender_probe(path, rigged["tmp"] / "probe.npz", frames)
    r = b["report"]
    assert len(r["armatures"]) == 1
    bones = r["armatures"][0]
    assert len(bones) == info.n_bones <= 30
    assert {"center", "head", "tail", "l_fin", "r_fin"} <= set(bones)
    # the scene runs at the keys' rate; the action spans the clip: 1 s at 30 fps = frames 0 … 30
    assert r["scene_fps"] == pytest.approx(30.0)
    assert (r["frame_start"], r["frame_end"]) == (0, 30)
    assert all(rng == [0.0, 30.0] for rng in r["action_ranges"].values()), r["action_ranges"]
    keys = np.array(r["key_frames"])
    np.testing.assert_allclose(keys, np.round(keys), atol=1e-4)
    assert r["shape_keys"] == info.n_targets
    # Blender's evaluated mesh (armature + shape keys) against the MLS result, matched by
    # the mesh's rest coordinates (Blender: X, −Z, Y of glTF)
    g = pygltflib.GLTF2().load(str(path))
    base = _accessor(g, g.binary_blob(), g.meshes[0].primitives[0].attributes.POSITION).astype(float)

    def to_blender(p: np.ndarray) -> np.ndarray:
        return np.column_stack([p[:, 0], -p[:, 2], p[:, 1]])

    dist, idx = cKDTree(to_blender(base)).query(b["rest"])
    assert dist.max() < 1e-6
    scale, offset = glb_world_mapping(anim.world_size, 1e-3)
    body = model.skeleton.body_len * 1e-3
    errs = []
    for f, ev in zip(frames, b["evaluated"], strict=True):
        want = to_blender(_world(anim, 6 * f) * scale + offset)[idx]
        errs.append(float(np.linalg.norm(ev - want, axis=1).max()) / body)
    print(f"Blender import {r['import_s']:.2f} s; evaluated-mesh error (fraction of BL) {errs}")
    assert max(errs) < 0.01, errs


@pytest.mark.parametrize("fps", [30.0, 24.0, 30000 / 1001, 12.5])
def test_scene_rate_for_blenders_importer(fps: float) -> None:
    """Blender's rate is render.fps / fps_base; its 4.4 importer multiplies by fps_base."""
    from types import SimpleNamespace

    from fishmocap.render.blender import _set_rate

    scene = SimpleNamespace(render=SimpleNamespace(fps=24, fps_base=1.0))
    _set_rate(scene, fps, for_importer=True)
    assert isinstance(scene.render.fps, int)
    assert scene.render.fps * scene.render.fps_base == pytest.approx(fps)  # what the importer uses
    _set_rate(scene, fps, for_importer=False)
    assert scene.render.fps / scene.render.fps_base == pytest.approx(fps)  # the scene's real rate
