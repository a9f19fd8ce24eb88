"""The rig layout of :func:`.gltf.export_glb`: skeleton on the control points, skin, correctives."""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import __version__
from ..animation import Animation
from ..model import TargetModel
from .glbfile import (
    _ARRAY_BUFFER,
    _ELEMENT_ARRAY_BUFFER,
    GlbInfo,
    GltfExportError,
    _Bin,
    _glb_bytes,
    _oriented_triangles,
    _quat_z,
    _surface,
    glb_world_mapping,
)
from .rig import fit_rig, rest_points
from .shading import vertex_normals


def _rig_glb(
    model: TargetModel,
    animation: Animation,
    g: np.ndarray,
    controls: dict[str, np.ndarray],
    scale: np.ndarray,
    fps: float,
    n_correctives: int,
    name: str,
) -> tuple[bytes, GlbInfo]:
    """The rig layout (see :func:`export_glb`'s ``rig``): skeleton, skin, correctives."""
    if not controls:
        raise GltfExportError("rig: the animation has no control points (controls) to put bones on")
    n_frames, n_v = g.shape[:2]
    s = float(scale[0])
    body_len = float(model.skeleton.body_len)
    _, offset = glb_world_mapping(animation.world_size, s)
    # bind pose: the model at rest, centred in x, y (z kept, so the bones need no z)
    bind = np.zeros((n_v, 3))
    bind[:, : model.vertices.shape[1]] = model.vertices
    bind = bind * scale
    shift = bind[:, :2].mean(axis=0)
    bind[:, :2] -= shift
    rest = {k: v * scale[:2] - shift for k, v in rest_points(model.rest).items()}
    pts = {k: v * scale[:2] + offset[:2] for k, v in controls.items()}
    try:
        r = fit_rig(
            bind,
            g,
            pts,
            rest,
            u_num=len(model.rest.up_axis),
            l_num=len(model.rest.low_axis),
            body_len=body_len * s,
            n_correctives=n_correctives,
        )
    except ValueError as exc:
        raise GltfExportError(f"rig: {exc}") from None
    bones = r.bones
    n_b = len(bones)
    k = r.correctives.shape[0]

    base32 = bind.astype(np.float32)
    tris = _oriented_triangles(model, bind)
    normals = vertex_normals(base32, tris)
    out = _Bin()
    attrs, material, (extensions_used, images, textures, samplers) = _surface(
        out, model, base32, normals, name
    )
    attrs["JOINTS_0"] = out.accessor(
        r.joints.astype(np.uint8 if n_b < 256 else np.uint16), kind="VEC4", target=_ARRAY_BUFFER
    )  # indices into the skin's joints (bone b is node 1 + b)
    attrs["WEIGHTS_0"] = out.accessor(r.weights.astype(np.float32), kind="VEC4", target=_ARRAY_BUFFER)
    if n_v < 65535:
        idx = out.accessor(tris.astype(np.uint16).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER)
    else:
        idx = out.accessor(tris.astype(np.uint32).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER)
    primitive: dict[str, Any] = {"attributes": attrs, "indices": idx, "material": 0, "mode": 4}
    mesh: dict[str, Any] = {"name": name, "primitives": [primitive]}
    # Blender's importer (4.4) widens a shape key's slider range from the first key only
    # (animation_weight.py: ``min(coords[1:2])``) and clamps the rest to [0, 1]: each
    # corrective is written as a pair, +D weighted by max(c, 0) and −D by max(−c, 0),
    # both in [0, 1]; their LINEAR blend is c's own interpolation (exact at and between keys)
    shapes, cols, names = [], [], []
    for j in range(k):
        c = r.corrective_weights[:, j]
        for sign, tag in ((1.0, "+"), (-1.0, "-")):
            part = np.maximum(sign * c, 0.0)
            if part.max() > 0:
                shapes.append(sign * r.correctives[j])
                cols.append(part)
                names.append(f"corrective_{j:02d}{tag}")
    n_t = len(shapes)
    cw32 = np.column_stack(cols).astype(np.float32) if n_t else np.zeros((n_frames, 0), np.float32)
    if n_t:
        primitive["targets"] = [
            {"POSITION": out.accessor(d.astype(np.float32), kind="VEC3", target=_ARRAY_BUFFER, minmax=True)}
            for d in shapes
        ]
        mesh["weights"] = [0.0] * n_t
        mesh["extras"] = {"targetNames": names}

    # bones as nodes 1 … B (node 0 is the mesh); local pose = parent⁻¹ · world, about Z
    def local(start: np.ndarray, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lt = np.zeros((*angle.shape, 3))
        la = angle.copy()
        for b, bone in enumerate(bones):
            if bone.parent < 0:
                lt[..., b, :2] = start[..., b, :]
                continue
            pa = angle[..., bone.parent]
            d = start[..., b, :] - start[..., bone.parent, :]
            c, sn = np.cos(pa), np.sin(pa)
            lt[..., b, 0] = c * d[..., 0] + sn * d[..., 1]
            lt[..., b, 1] = -sn * d[..., 0] + c * d[..., 1]
            la[..., b] = angle[..., b] - pa
        return lt, la

    rest_t, rest_a = local(r.rest_start, r.rest_angle)
    key_t, key_a = local(r.start, r.angle)
    children: dict[int, list[int]] = {}
    for b, bone in enumerate(bones):
        if bone.parent >= 0:
            children.setdefault(bone.parent, []).append(1 + b)
    nodes: list[dict[str, Any]] = [{"name": name, "mesh": 0, "skin": 0}]
    for b, bone in enumerate(bones):
        nd: dict[str, Any] = {
            "name": bone.name,
            "translation": [float(x) for x in rest_t[b].astype(np.float32)],
            "rotation": [float(x) for x in _quat_z(rest_a[b])],
        }
        if b in children:
            nd["children"] = children[b]
        nodes.append(nd)
    if n_t:
        nodes[0]["weights"] = [0.0] * n_t
    ibm = np.zeros((n_b, 4, 4), np.float32)  # inverse of each bone's bind (rest) world pose
    c, sn = np.cos(r.rest_angle), np.sin(r.rest_angle)
    ibm[:, 0, 0], ibm[:, 0, 1], ibm[:, 1, 0], ibm[:, 1, 1] = c, sn, -sn, c
    ibm[:, 0, 3] = -(c * r.rest_start[:, 0] + sn * r.rest_start[:, 1])
    ibm[:, 1, 3] = -(-sn * r.rest_start[:, 0] + c * r.rest_start[:, 1])
    ibm[:, 2, 2] = ibm[:, 3, 3] = 1.0
    ibm_acc = out.accessor(np.ascontiguousarray(ibm.transpose(0, 2, 1)).reshape(-1), kind="SCALAR")
    out.accessors[ibm_acc].update(type="MAT4", count=n_b)

    times = (np.arange(n_frames, dtype=np.float64) / fps).astype(np.float32)
    t_acc = out.accessor(times, kind="SCALAR", minmax=True)
    samplers_anim: list[dict[str, Any]] = []
    channels: list[dict[str, Any]] = []

    def channel(node: int, path: str, values: np.ndarray, kind: str) -> None:
        samplers_anim.append(
            {
                "input": t_acc,
                "output": out.accessor(values.astype(np.float32), kind=kind),
                "interpolation": "LINEAR",
            }
        )
        channels.append({"sampler": len(samplers_anim) - 1, "target": {"node": node, "path": path}})

    for b in range(n_b):
        tb = key_t[:, b].astype(np.float32)
        if b == 0 or np.abs(tb - tb[:1]).max() > 1e-7:
            channel(1 + b, "translation", tb, "VEC3")
        channel(1 + b, "rotation", _quat_z(key_a[:, b]), "VEC4")
    if n_t:
        channel(0, "weights", cw32.ravel(), "SCALAR")

    err_full, err_skin = r.error_full / (body_len * s), r.error_skin / (body_len * s)
    report = {
        "max_vertex_error_fraction_of_body_length": float(err_full.max()),
        "median_vertex_error_fraction_of_body_length": float(np.median(err_full)),
        "skin_only_max_vertex_error_fraction_of_body_length": float(err_skin.max()),
        "skin_only_median_vertex_error_fraction_of_body_length": float(np.median(err_skin)),
        "p99_vertex_error_fraction_of_body_length": float(np.percentile(err_full, 99)),
        "skin_only_p99_vertex_error_fraction_of_body_length": float(np.percentile(err_skin, 99)),
    }
    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"fishmocap {__version__}"},
        "scene": 0,
        "scenes": [
            {
                "name": name,
                "nodes": [0, 1],
                "extras": {
                    "fishmocap": {
                        "layout": "rig",
                        "world_size": [float(x) for x in animation.world_size],
                        "metres_per_unit": s,
                        "axes": "X = (x - w/2) * s, Y = (h/2 - y) * s, Z = z * s",
                        "bind_shift_xy": [float(x) for x in shift],
                        "fps": fps,
                        "frames": int(n_frames),
                        "bones": [bone.name for bone in bones],
                        "correctives": int(k),
                        **report,
                    }
                },
            }
        ],
        "nodes": nodes,
        "meshes": [mesh],
        "materials": [material],
        "skins": [
            {
                "name": f"{name}-skeleton",
                "joints": list(range(1, 1 + n_b)),
                "skeleton": 1,
                "inverseBindMatrices": ibm_acc,
            }
        ],
        "animations": [
            {"name": f"{name}-swim", "samplers": samplers_anim, "channels": channels, "extras": {"fps": fps}}
        ],
    }
    if images:
        doc.update(images=images, textures=textures, samplers=samplers)
    if extensions_used:
        doc["extensionsUsed"] = extensions_used
    glb = _glb_bytes(doc, out)
    info = GlbInfo(
        n_frames=int(n_frames),
        n_targets=int(n_t),
        max_error=float(r.error_full.max()) / s,
        max_error_fraction=report["max_vertex_error_fraction_of_body_length"],
        n_bytes=len(glb),
        fps=fps,
        n_bones=n_b,
        max_error_skin_fraction=report["skin_only_max_vertex_error_fraction_of_body_length"],
        median_error_fraction=report["median_vertex_error_fraction_of_body_length"],
        median_error_skin_fraction=report["skin_only_median_vertex_error_fraction_of_body_length"],
        p99_error_fraction=report["p99_vertex_error_fraction_of_body_length"],
        p99_error_skin_fraction=report["skin_only_p99_vertex_error_fraction_of_body_length"],
    )
    return glb, info
