"""Write a Draco-compressed .glb (``KHR_draco_mesh_compression``), as web models ship.

DracoPy (Google's Draco encoder) compresses the triangles, positions and texture
coordinates; the document is plain glTF 2.0 with the extension required, the texture
(if any) embedded as PNG and the mesh under a node with a transform (so the reader must
apply the scene graph).
"""

from __future__ import annotations

import io
import json
import struct
from pathlib import Path

import numpy as np


def write_draco_glb(
    path: Path,
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    uvs: np.ndarray | None = None,
    texture: np.ndarray | None = None,
    base_color: tuple[float, float, float, float] | None = None,
    node_translation: tuple[float, float, float] = (0.0, 0.0, 0.0),
    node_scale: float = 1.0,
) -> Path:
    """``uvs``: glTF convention ((0, 0) at the texture's top-left)."""
    import DracoPy
    from PIL import Image

    draco = DracoPy.encode(
        np.asarray(vertices, np.float32),
        faces=np.asarray(faces, np.uint32),
        quantization_bits=16,
        tex_coord=None if uvs is None else np.asarray(uvs, np.float64),
        preserve_order=True,
    )
    # the extension maps glTF attribute names to Draco's unique ids (DracoPy numbers them
    # in its own order: read them back)
    ids = {a["attribute_type"]: a["unique_id"] for a in DracoPy.decode(draco).attributes}
    chunks: list[bytes] = []
    views: list[dict] = []

    def add(data: bytes) -> int:
        off = sum(len(c) for c in chunks)
        pad = (-off) % 4
        if pad:
            chunks.append(b"\0" * pad)
            off += pad
        chunks.append(data)
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(data)})
        return len(views) - 1

    dv = add(draco)
    v = np.asarray(vertices, np.float32)
    attrs = {"POSITION": 0}
    draco_attrs = {"POSITION": ids[0]}  # DracoPy types: 0 position, 3 texture coordinates
    accessors = [
        {
            "componentType": 5126,
            "count": len(v),
            "type": "VEC3",
            "min": v.min(0).tolist(),
            "max": v.max(0).tolist(),
        }
    ]
    if uvs is not None:
        attrs["TEXCOORD_0"] = len(accessors)
        draco_attrs["TEXCOORD_0"] = ids[3]
        accessors.append({"componentType": 5126, "count": len(v), "type": "VEC2"})
    accessors.append({"componentType": 5125, "count": int(np.asarray(faces).size), "type": "SCALAR"})
    pbr: dict = {"metallicFactor": 0.0}
    doc: dict = {
        "asset": {"version": "2.0", "generator": "fishmocap tests (DracoPy)"},
        "extensionsUsed": ["KHR_draco_mesh_compression"],
        "extensionsRequired": ["KHR_draco_mesh_compression"],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "translation": list(node_translation), "scale": [node_scale] * 3}],
        "meshes": [
            {
                "primitives": [
                    {
                        "attributes": attrs,
                        "indices": len(accessors) - 1,
                        "material": 0,
                        "mode": 4,
                        "extensions": {
                            "KHR_draco_mesh_compression": {"bufferView": dv, "attributes": draco_attrs}
                        },
                    }
                ]
            }
        ],
        "materials": [{"name": "skin", "pbrMetallicRoughness": pbr}],
        "accessors": accessors,
    }
    if base_color is not None:
        pbr["baseColorFactor"] = list(base_color)
    if texture is not None:
        buf = io.BytesIO()
        Image.fromarray(texture).save(buf, format="PNG")
        doc["images"] = [{"bufferView": add(buf.getvalue()), "mimeType": "image/png"}]
        doc["textures"] = [{"source": 0}]
        pbr["baseColorTexture"] = {"index": 0}
    blob = b"".join(chunks)
    blob += b"\0" * ((-len(blob)) % 4)
    doc["buffers"] = [{"byteLength": len(blob)}]
    doc["bufferViews"] = views
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    path.write_bytes(
        struct.pack("<4sII", b"glTF", 2, total)
        + struct.pack("<I4s", len(js), b"JSON")
        + js
        + struct.pack("<I4s", len(blob), b"BIN\0")
        + blob
    )
    return path
