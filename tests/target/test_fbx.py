"""FBX input (issue 14) through Blender's FBX importer (bpy, the optional blender extra).

Truth: the shared 3D fish (Blub, low resolution), written as FBX by Blender's own
exporter, loads back as the same surface (vertex count, extents up to the axes' order,
area) and builds a model; without bpy an FBX is a one-line error.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from fishmocap.target import fbx as fbx_mod
from fishmocap.target.mesh3d import MeshError, load_mesh


def _area(m) -> float:
    a, b, c = (m.vertices[m.faces[:, k]] for k in range(3))
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def test_fbx_without_bpy_is_one_line(tmp_path, monkeypatch) -> None:
    p = tmp_path / "fish.fbx"
    p.write_bytes(b"Kaydara FBX Binary  \x00")
    monkeypatch.setattr(fbx_mod, "bpy_available", lambda: False)
    with pytest.raises(MeshError, match=r"bpy: pip install 'fishmocap\[blender\]'") as e:
        load_mesh(p)
    assert "\n" not in str(e.value)


@pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="needs bpy (the blender extra)")
def test_fbx_written_by_blender_loads_back(shared_data, tmp_path) -> None:
    obj = shared_data / "models3d" / "blub" / "fish_low_resolution.obj"
    fbx = tmp_path / "blub.fbx"
    script = textwrap.dedent(
        f"""
        import bpy
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.wm.obj_import(filepath={str(obj)!r})
        bpy.ops.export_scene.fbx(filepath={str(fbx)!r}, use_selection=False)
        """
    )
    subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, timeout=300)
    a, b = load_mesh(obj), load_mesh(fbx)
    assert b.material.get("via") == "Blender FBX importer"
    assert len(b.faces) == len(a.faces)
    ea, eb = np.sort(np.ptp(a.vertices, axis=0)), np.sort(np.ptp(b.vertices, axis=0))
    np.testing.assert_allclose(eb / eb.max(), ea / ea.max(), atol=1e-3)  # the same shape
    s = eb.max() / ea.max()  # FBX may carry a unit scale
    assert _area(b) == pytest.approx(_area(a) * s * s, rel=1e-3)

    from fishmocap.target.build import build_model

    m = build_model(fbx)
    assert m.is_3d and m.n_vertices == len(b.vertices)
