"""glTF 2.0 binary (.glb) export of a target model with its whole retargeted animation.

Layout (standard glTF 2.0 only, so three.js, Blender, Babylon.js … play it):

* one node holding one mesh: POSITION, NORMAL, TEXCOORD_0 (or COLOR_0), indices;
  the texture embedded as PNG (alphaMode BLEND when it has transparency), double-sided;
  picture models also carry ``KHR_materials_unlit`` (optional: viewers without it fall
  back to the PBR material) so that they look like the picture;
* global motion: the node's ``translation`` and ``rotation`` (about the view axis), one
  key per output frame;
* local deformation: PCA morph targets of the vertices in the node's frame, with one
  ``weights`` key per output frame; as few targets as keep the largest vertex error
  under ``tolerance × body length`` (default 0.05 %), at most ``max_targets``. Weights
  are rescaled to 0..1 (Blender's default shape-key range). 3D models also get NORMAL
  targets, fitted by least squares to the per-frame normals, so the lighting follows the
  bending.

Axes: the world (x right, y down, z toward the viewer, animation units) maps to glTF
metres as ``X = (x − w/2)·s``, ``Y = (h/2 − y)·s``, ``Z = z·s`` with
``s = metres_per_unit`` (default 1 mm per unit): a viewer's default front camera (looking
down −Z, Y up) sees the same picture as the top-view renders, centred. The mapping is
recorded in ``scenes[0].extras.fishmocap``. See docs/rendering.md for the reasoning.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

import numpy as np

from .. import __version__
from .._atomic import write_bytes_atomic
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
    _surface,
    glb_world_mapping,
)
from .gltfrig import _rig_glb
from .morph import _choose_rank, _Costs, _dilate, _kabsch_z, _pca_basis, _rotate_z
from .shading import vertex_normals

__all__ = ["GlbInfo", "GltfExportError", "export_glb", "glb_world_mapping", "resample_frames", "source_fps"]

PathLike = str | os.PathLike[str]
#: JSON a residual joint adds (node, two accessors, sampler, channel, skin entry)
_JSON_BYTES_PER_JOINT = 400


def export_glb(
    model: TargetModel,
    animation: Animation,
    path: PathLike,
    *,
    metres_per_unit: float = 1e-3,
    tolerance: float = 5e-4,
    max_targets: int = 128,
    residual_joints: bool = True,
    name: str = "fish",
    rig: bool = False,
    fps: float | None = None,
    correctives: int = 12,
) -> GlbInfo:
    """Write ``model`` and its animation as one glTF 2.0 binary file (atomic).

    Parameters
    ----------
    model : TargetModel
        The model the animation was retargeted onto (same vertex count and order).
    animation : Animation
        ``vertices`` (N, V, 2|3) world positions, ``fps``, ``world_size``.
    path : str or PathLike
        Output ``.glb`` path.
    metres_per_unit : float
        glTF is in metres; world units (source px × scale_k) are scaled by this.
    tolerance : float
        Largest allowed vertex error, as a fraction of the body length
        (``model.skeleton.body_len``), on every output frame.
    max_targets : int
        Cap on morph targets (three.js blends all of them at once; each costs one
        uniform and one layer of its morph texture, WebGL 2 guarantees 256 of each).
    residual_joints : bool
        Where the morph targets leave a vertex further than the tolerance (frames the
        fold guard relaxed), add that vertex's exact residual as the animated translation
        of a joint of its own (a skin; every other vertex follows the root joint).
        The number of targets is then the one giving the smallest file. False: morph
        targets only, and a ``RuntimeWarning`` when ``max_targets`` cannot meet the
        tolerance (the file is still written).
    name : str
        Node, mesh and animation name.
    rig : bool
        Write an editable rig instead of the exact layout: a skeleton on the control
        points (about 20 bones named as in the motion file), fitted skin weights (≤ 4
        bones a vertex), bone rotations/translations per key and ``correctives`` PCA
        shape keys for what the skin leaves (:mod:`fishmocap.render.rig`). Needs the
        animation's ``controls``. ``tolerance``, ``max_targets`` and ``residual_joints``
        do not apply; the error is reported instead (``GlbInfo``).
    fps : float or None
        Key rate. None: every output frame for the exact layout; the source's rate
        (``animation.fps / (interp + 1)``) for the rig, so that keys land on whole frames
        of a scene at that rate. Otherwise the animation is resampled (linearly) to keys
        at ``k / fps`` s over the clip's duration.
    correctives : int
        Rig only: corrective shape keys (0: none).

    Returns
    -------
    GlbInfo
        Key count, morph targets, residual joints (or bones) and the measured error.
    """
    if not isinstance(model, TargetModel):
        raise GltfExportError(f"model: expected a TargetModel, got {type(model).__name__}")
    verts = np.asarray(getattr(animation, "vertices", None), dtype=np.float64)
    n_v = model.n_vertices
    if verts.ndim != 3 or verts.shape[1] != n_v or verts.shape[2] not in (2, 3):
        raise GltfExportError(
            f"animation.vertices: expected (N, {n_v}, 2|3) for this model, got {verts.shape}"
        )
    if verts.shape[0] == 0:
        raise GltfExportError("animation.vertices: no frames")
    if not np.all(np.isfinite(verts)):
        raise GltfExportError("animation.vertices: contain non-finite coordinates")
    key_fps = fps
    fps = float(animation.fps)
    if not (np.isfinite(fps) and fps > 0):
        raise GltfExportError(f"animation.fps: expected a positive number, got {fps!r}")
    if not (metres_per_unit > 0 and np.isfinite(metres_per_unit)):
        raise GltfExportError(f"metres_per_unit: expected > 0, got {metres_per_unit!r}")
    if not (tolerance > 0 and np.isfinite(tolerance)):
        raise GltfExportError(f"tolerance: expected > 0, got {tolerance!r}")
    if int(max_targets) != max_targets or max_targets < 0:
        raise GltfExportError(f"max_targets: expected an integer >= 0, got {max_targets!r}")
    max_targets = int(max_targets)
    if int(correctives) != correctives or correctives < 0:
        raise GltfExportError(f"correctives: expected an integer >= 0, got {correctives!r}")
    controls = {k: np.asarray(v, np.float64) for k, v in (getattr(animation, "controls", None) or {}).items()}
    if rig and key_fps is None:
        key_fps = source_fps(animation)
    if key_fps is not None:
        if not (np.isfinite(key_fps) and key_fps > 0):
            raise GltfExportError(f"fps: expected a positive number, got {key_fps!r}")
        fps = float(key_fps)
        verts, controls = resample_frames(verts, controls, float(animation.fps), fps)
    n_frames = verts.shape[0]
    if verts.shape[2] == 2:
        z = model.vertices[:, 2] if model.is_3d else np.zeros(n_v)
        verts = np.concatenate([verts, np.broadcast_to(z, (n_frames, n_v))[..., None]], axis=2)

    scale, offset = glb_world_mapping(animation.world_size, metres_per_unit)
    g = verts * scale + offset  # (N, V, 3) glTF metres
    del verts
    s = float(metres_per_unit)
    body_len = float(model.skeleton.body_len)
    tol = tolerance * body_len * s  # in metres
    if rig:
        glb, info = _rig_glb(model, animation, g, controls, scale, fps, int(correctives), name)
        write_bytes_atomic(path, glb)
        return info

    # reference shape: the model at rest, in glTF axes, centred
    ref = np.zeros((n_v, 3))
    ref[:, : model.vertices.shape[1]] = model.vertices
    ref = ref * scale
    ref -= ref.mean(axis=0)

    # global motion: rotation about the view axis + translation (2D Procrustes per frame),
    # stored in float32; the local frame is the one a viewer's float32 keys define
    angle, trans = _kabsch_z(ref, g)
    ang32 = np.unwrap(angle).astype(np.float32)
    quat = np.zeros((n_frames, 4), np.float32)  # about +Z; unwrapped ⇒ continuous signs
    quat[:, 2] = np.sin(ang32 / 2)
    quat[:, 3] = np.cos(ang32 / 2)
    trans32 = trans.astype(np.float32)
    qa = 2.0 * np.arctan2(quat[:, 2].astype(np.float64), quat[:, 3].astype(np.float64))
    local = _rotate_z(g - trans32[:, None, :].astype(np.float64), qa, inverse=True)  # (N, V, 3)

    # local deformation: mean shape + PCA morph targets (+ residual joints)
    mean = local.mean(axis=0)
    d = (local - mean).reshape(n_frames, -1)
    basis = _pca_basis(d, max_targets)
    costs = None
    if residual_joints:
        costs = _Costs(
            target=n_v * 12 * (2 if model.is_3d else 1) + n_frames * 4 + 140,
            joint=_JSON_BYTES_PER_JOINT,
            key=16,
            skin=n_v * 12 + 400,
        )
    k, w_all = _choose_rank(d, basis, n_v, 0.95 * tol, costs)
    del d
    basis, weights = basis[:k], w_all[:, :k]
    targets = basis.reshape(k, n_v, 3)
    # weights → 0..1: w = lo + (hi − lo) w', so base += Σ lo T, T' = (hi − lo) T
    lo, hi = weights.min(axis=0), weights.max(axis=0)
    span = np.where(hi - lo > 1e-12, hi - lo, 1.0)
    base = mean + np.einsum("k,kvi->vi", lo, targets)
    targets = targets * span[:, None, None]
    weights = (weights - lo) / span

    base32 = base.astype(np.float32)
    targets32 = targets.astype(np.float32)
    weights32 = weights.astype(np.float32)

    # what the morph targets give a viewer (float32), and what is left of each vertex
    rec_local = base32[None] + (weights32 @ targets32.reshape(k, 3 * n_v)).reshape(n_frames, n_v, 3)
    resid = local - rec_local  # (N, V, 3) float64
    err2 = np.einsum("nvi,nvi->nv", resid, resid)
    # residual joints: every vertex-frame further off than the tolerance gets its exact
    # residual as a key of the vertex's own joint; the frames either side get a zero key,
    # so frames without a key of that joint interpolate 0 (they were within tolerance)
    fix = err2 > tol * tol if residual_joints else np.zeros(err2.shape, bool)
    jv = np.flatnonzero(fix.any(axis=0))  # vertices with a joint
    corr = np.zeros((n_frames, len(jv), 3), np.float32)
    if len(jv):
        sub_fix = fix[:, jv]
        corr[sub_fix] = resid[:, jv][sub_fix]
        resid[:, jv] -= np.where(sub_fix[..., None], corr.astype(np.float64), 0.0)
    # the viewer's world positions: rotate(local + joint), + translation; local frame is
    # exact by construction, so the error is the remaining residual's length
    max_err = float(np.sqrt(np.einsum("nvi,nvi->nv", resid, resid).max())) / s
    del resid, rec_local
    frac = max_err / body_len if body_len > 0 else float("inf")
    if frac > tolerance:
        warnings.warn(
            f"glTF export: {k} morph targets leave a {100 * frac:.3f} % vertex error "
            f"(tolerance {100 * tolerance:.3f} %); raise max_targets or allow "
            "residual_joints for a closer fit",
            RuntimeWarning,
            stacklevel=2,
        )

    tris = _oriented_triangles(model, ref)
    normals = vertex_normals(base32, tris)

    out = _Bin()
    attrs, material, extras = _surface(out, model, base32, normals, name)
    extensions_used, images, textures, samplers = extras
    if len(jv):
        # skin: joint 0 is the root (the global motion), joint 1 + j moves vertex jv[j]
        joints = np.zeros((n_v, 4), np.uint16 if len(jv) + 1 > 256 else np.uint8)
        joints[jv, 0] = np.arange(1, len(jv) + 1)
        skin_w = np.zeros((n_v, 4), np.uint8)
        skin_w[:, 0] = 255
        attrs["JOINTS_0"] = out.accessor(joints, kind="VEC4", target=_ARRAY_BUFFER)
        attrs["WEIGHTS_0"] = out.accessor(skin_w, kind="VEC4", target=_ARRAY_BUFFER, normalized=True)

    if n_v < 65535:
        idx = out.accessor(tris.astype(np.uint16).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER)
    else:
        idx = out.accessor(tris.astype(np.uint32).ravel(), kind="SCALAR", target=_ELEMENT_ARRAY_BUFFER)

    primitive: dict[str, Any] = {"attributes": attrs, "indices": idx, "material": 0, "mode": 4}
    mesh: dict[str, Any] = {"name": name, "primitives": [primitive]}
    if k:
        target_list = []
        fit_normals = model.is_3d
        if fit_normals:
            # NORMAL targets: least-squares fit of every frame's normal change to its weights
            nrm = np.stack([vertex_normals(f, tris) for f in local.astype(np.float32)])
            dn = (nrm - normals[None]).reshape(n_frames, -1)
            wt = weights32.astype(np.float64)
            gram = wt.T @ wt + 1e-9 * np.eye(k)  # normal equations: K × K, cheap
            ntargets = np.linalg.solve(gram, wt.T @ dn)
            ntargets32 = ntargets.reshape(k, n_v, 3).astype(np.float32)
        for j in range(k):
            t: dict[str, int] = {
                "POSITION": out.accessor(targets32[j], kind="VEC3", target=_ARRAY_BUFFER, minmax=True)
            }
            if fit_normals:
                t["NORMAL"] = out.accessor(ntargets32[j], kind="VEC3", target=_ARRAY_BUFFER)
            target_list.append(t)
        primitive["targets"] = target_list
        mesh["weights"] = [float(x) for x in weights32[0]]
        mesh["extras"] = {"targetNames": [f"pca_{j:02d}" for j in range(k)]}

    # animation: one key per output frame on the global motion and the weights
    mover = 1 if len(jv) else 0  # the node that carries the global motion
    times = (np.arange(n_frames, dtype=np.float64) / fps).astype(np.float32)
    t_acc = out.accessor(times, kind="SCALAR", minmax=True)
    samplers_anim = [
        {"input": t_acc, "output": out.accessor(trans32, kind="VEC3"), "interpolation": "LINEAR"},
        {"input": t_acc, "output": out.accessor(quat, kind="VEC4"), "interpolation": "LINEAR"},
    ]
    channels = [
        {"sampler": 0, "target": {"node": mover, "path": "translation"}},
        {"sampler": 1, "target": {"node": mover, "path": "rotation"}},
    ]
    if k:
        samplers_anim.append(
            {
                "input": t_acc,
                "output": out.accessor(weights32.ravel(), kind="SCALAR"),
                "interpolation": "LINEAR",
            }
        )
        channels.append({"sampler": 2, "target": {"node": 0, "path": "weights"}})

    node: dict[str, Any] = {"name": name, "mesh": 0}
    if k:
        node["weights"] = [float(x) for x in weights32[0]]
    motion_node: dict[str, Any] = node
    nodes: list[dict[str, Any]] = [node]
    n_keys = 0
    if len(jv):
        node["skin"] = 0
        motion_node = {"name": f"{name}-root", "children": list(range(2, 2 + len(jv)))}
        nodes.append(motion_node)
        # per joint: keys at its fixed frames and their neighbours (zeros), LINEAR
        keyed = _dilate(fix[:, jv])
        j_of, f_of = np.nonzero(keyed.T)  # sorted by joint, then frame
        n_keys = len(f_of)
        per = np.bincount(j_of, minlength=len(jv))
        first = np.concatenate([[0], np.cumsum(per)[:-1]])
        kt = times[f_of]
        kv = corr[f_of, j_of]
        tv = out.view(kt.tobytes())
        vv = out.view(np.ascontiguousarray(kv).tobytes())
        for j, v in enumerate(jv):
            a, c = int(first[j]), int(per[j])
            jn: dict[str, Any] = {"name": f"{name}-v{int(v):05d}"}
            if fix[0, v]:
                jn["translation"] = [float(x) for x in corr[0, j]]
            nodes.append(jn)
            inp = out.accessor_in(
                tv, 4 * a, c, kind="SCALAR", minmax=([float(kt[a])], [float(kt[a + c - 1])])
            )
            outp = out.accessor_in(vv, 12 * a, c, kind="VEC3")
            samplers_anim.append({"input": inp, "output": outp, "interpolation": "LINEAR"})
            channels.append(
                {"sampler": len(samplers_anim) - 1, "target": {"node": 2 + j, "path": "translation"}}
            )
    motion_node["translation"] = [float(x) for x in trans32[0]]
    motion_node["rotation"] = [float(x) for x in quat[0]]
    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"fishmocap {__version__}"},
        "scene": 0,
        "scenes": [
            {
                "name": name,
                "nodes": [0, 1] if len(jv) else [0],
                "extras": {
                    "fishmocap": {
                        "world_size": [float(x) for x in animation.world_size],
                        "metres_per_unit": s,
                        "axes": "X = (x - w/2) * s, Y = (h/2 - y) * s, Z = z * s",
                        "fps": fps,
                        "frames": int(n_frames),
                        "morph_targets": int(k),
                        "residual_joints": int(len(jv)),
                        "residual_keys": int(n_keys),
                        "max_vertex_error": max_err,
                        "max_vertex_error_fraction_of_body_length": frac,
                    }
                },
            }
        ],
        "nodes": nodes,
        "meshes": [mesh],
        "materials": [material],
        "animations": [{"name": f"{name}-swim", "samplers": samplers_anim, "channels": channels}],
    }
    if len(jv):
        doc["skins"] = [{"name": f"{name}-residual", "joints": list(range(1, 2 + len(jv))), "skeleton": 1}]
    if images:
        doc.update(images=images, textures=textures, samplers=samplers)
    if extensions_used:
        doc["extensionsUsed"] = extensions_used
    glb = _glb_bytes(doc, out)
    write_bytes_atomic(path, glb)
    return GlbInfo(
        n_frames=int(n_frames),
        n_targets=int(k),
        max_error=max_err,
        max_error_fraction=frac,
        n_bytes=len(glb),
        n_joints=int(len(jv)),
        n_residual_keys=int(n_keys),
        fps=fps,
    )


def source_fps(animation: Animation) -> float:
    """The source video's frame rate: the output rate over ``interp + 1`` (Alg. 3's in-betweens)."""
    interp = int((getattr(animation, "meta", None) or {}).get("interp", 0) or 0)
    return float(animation.fps) / (interp + 1)


def resample_frames(
    verts: np.ndarray, controls: dict[str, np.ndarray], fps_in: float, fps_out: float
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Frames at ``k / fps_out`` s (k = 0 … ⌊duration · fps_out⌋) from frames at ``i / fps_in``.

    Linear interpolation between the two nearest input frames; the same frames when the
    rates are equal. ``verts`` (N, V, C), ``controls`` name → (N, 2).
    """
    n = verts.shape[0]
    duration = (n - 1) / fps_in
    n_out = int(np.floor(duration * fps_out + 1e-6)) + 1
    pos = np.arange(n_out) * (fps_in / fps_out)
    if n_out == n and np.allclose(pos, np.arange(n), atol=1e-9):
        return verts, controls
    i0 = np.clip(np.floor(pos + 1e-9).astype(np.int64), 0, n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    a = np.clip(pos - i0, 0.0, 1.0)
    v = verts[i0] * (1 - a)[:, None, None] + verts[i1] * a[:, None, None]
    c = {k: x[i0] * (1 - a)[:, None] + x[i1] * a[:, None] for k, x in controls.items()}
    return v, c

