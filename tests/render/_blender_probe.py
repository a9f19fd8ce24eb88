"""Run in a subprocess with bpy: import a .glb with fishmocap.render.blender and report.

    python -m tests.render._blender_probe FILE.glb OUT.npz FRAME [FRAME ...]

Writes OUT.npz: ``rest`` (V, 3) the mesh's own vertex coordinates (Blender axes),
``frames`` and ``evaluated`` (F, V, 3) world coordinates of the evaluated mesh
(armature + shape keys, from the depsgraph) at each frame, and ``report`` (JSON): the
armatures and their bone names, the actions' frame ranges and key frames, the scene's
rate, the import's wall time.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def main(argv: list[str]) -> None:
    import bpy

    from fishmocap.render.blender import import_glb

    path, out, frames = argv[0], argv[1], [int(f) for f in argv[2:]]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    t0 = time.perf_counter()
    info = import_glb(path)
    dt = time.perf_counter() - t0
    scene = bpy.context.scene
    arms = [o for o in scene.objects if o.type == "ARMATURE"]
    meshes = [o for o in scene.objects if o.type == "MESH"]
    keys: list[float] = []
    ranges = {}
    for act in bpy.data.actions:
        ranges[act.name] = list(act.frame_range)
        for fc in act.fcurves:
            keys.extend(kp.co[0] for kp in fc.keyframe_points)
    obj = next(o for o in meshes if any(m.type == "ARMATURE" for m in o.modifiers))
    n = len(obj.data.vertices)
    rest = np.empty(n * 3)
    obj.data.vertices.foreach_get("co", rest)
    ev = []
    for f in frames:
        scene.frame_set(f)
        dg = bpy.context.evaluated_depsgraph_get()
        oe = obj.evaluated_get(dg)
        me = oe.to_mesh()
        co = np.empty(len(me.vertices) * 3)
        me.vertices.foreach_get("co", co)
        m = np.array(oe.matrix_world)
        co = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
        oe.to_mesh_clear()
        ev.append(co)
    report = {
        **info,
        "import_s": dt,
        "scene_fps": scene.render.fps / scene.render.fps_base,
        "armatures": [[b.name for b in a.data.bones] for a in arms],
        "meshes": len(meshes),
        "shape_keys": len(obj.data.shape_keys.key_blocks) - 1 if obj.data.shape_keys else 0,
        "action_ranges": ranges,
        "key_frames": sorted(set(round(k, 6) for k in keys)),
    }
    np.savez(
        out,
        rest=rest.reshape(-1, 3),
        frames=np.array(frames),
        evaluated=np.array(ev),
        report=json.dumps(report),
    )


if __name__ == "__main__":
    main(sys.argv[1:])
