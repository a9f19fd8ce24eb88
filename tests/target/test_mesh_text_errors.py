"""Meshes people have: an OBJ that is not UTF-8, a Draco-compressed glTF (issue 16)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from fishmocap.target.mesh3d import MeshError, load_mesh

TETRA = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n"


def test_obj_with_a_latin1_comment_loads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # without trimesh's optional charset_normalizer, as in a plain install
    monkeypatch.setitem(sys.modules, "charset_normalizer", None)
    p = tmp_path / "fisch.obj"
    p.write_bytes("# modèle de poisson, exporté\n".encode("latin-1") + TETRA.encode())
    m = load_mesh(p)
    assert m.vertices.shape == (4, 3) and len(m.faces) == 4
    assert np.allclose(sorted(m.vertices.sum(axis=1)), [0, 1, 1, 1])


def test_draco_gltf_says_what_it_is(tmp_path: Path) -> None:
    doc = {
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_draco_mesh_compression"],
        "extensionsRequired": ["KHR_draco_mesh_compression"],
        "buffers": [
            {"byteLength": 16, "uri": "data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAAAAAA=="}
        ],
        "bufferViews": [{"buffer": 0, "byteLength": 16}],
        "accessors": [
            {"componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
            {"componentType": 5123, "count": 3, "type": "SCALAR"},
        ],
        "meshes": [
            {
                "primitives": [
                    {
                        "attributes": {"POSITION": 0},
                        "indices": 1,
                        "extensions": {
                            "KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}
                        },
                    }
                ]
            }
        ],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }
    p = tmp_path / "fish.gltf"
    p.write_text(json.dumps(doc))
    with pytest.raises(MeshError, match="Draco"):  # (its Draco data is 16 zero bytes)
        load_mesh(p)
