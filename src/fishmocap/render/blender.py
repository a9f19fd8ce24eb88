"""Import fishmocap's .glb into Blender with the frame rate it was keyed at.

glTF has no scene frame rate: animation times are seconds. Blender's importer (4.4,
``io_scene_gltf2/blender/imp/animation_node.py``) turns seconds into frames with the
*current* scene's ``render.fps * render.fps_base``, so a file keyed at 30 fps imported
into Blender's default 24 fps scene gets keys between frames (0, 0.8, 1.6 …). The
importer has no option for it; scene ``extras`` become custom properties, not the
render settings. :func:`import_glb` therefore sets the scene's rate from the file's
``scenes[0].extras.fishmocap.fps`` before importing, and its frame range after.

In Blender's UI the same is: *Output Properties → Frame Rate* set to the rate that
``fishmocap retarget`` prints (and the file records), then *File → Import → glTF 2.0*.
From a script (inside Blender, or with the ``bpy`` module)::

    from fishmocap.render.blender import import_glb
    info = import_glb("fish.glb")   # {'fps': 30.0, 'frame_start': 0, 'frame_end': 120, ...}

This module imports only the standard library at import time; :func:`import_glb` needs
``bpy``.
"""

from __future__ import annotations

import json
import os
import struct
from typing import Any

__all__ = ["glb_extras", "import_glb"]


def glb_extras(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``scenes[0].extras.fishmocap`` record of a .glb written by fishmocap ({} if none)."""
    with open(path, "rb") as f:
        head = f.read(20)
        if len(head) < 20 or head[:4] != b"glTF":
            raise ValueError(f"{os.fspath(path)!r}: not a binary glTF (.glb) file")
        (length, kind) = struct.unpack("<I4s", head[12:20])
        if kind != b"JSON":
            raise ValueError(f"{os.fspath(path)!r}: first chunk is not JSON")
        doc = json.loads(f.read(length))
    scenes = doc.get("scenes") or [{}]
    return dict((scenes[doc.get("scene", 0)].get("extras") or {}).get("fishmocap") or {})


def _set_rate(scene: Any, fps: float, *, for_importer: bool) -> None:
    """Scene rate = fps (Blender: render.fps / render.fps_base, fps an integer).

    ``for_importer``: the 4.4 importer multiplies by fps_base instead of dividing, so
    during the import fps_base is the inverse of the final one (identical for whole rates).
    """
    whole = max(1, round(fps))
    scene.render.fps = whole
    scene.render.fps_base = fps / whole if for_importer else whole / fps


def import_glb(path: str | os.PathLike[str], *, fps: float | None = None) -> dict[str, Any]:
    """Import a fishmocap .glb into the current Blender scene at the file's key rate.

    Parameters
    ----------
    path : str or PathLike
        The .glb file.
    fps : float or None
        Scene frame rate; None: the rate recorded in the file (its keys then land on
        whole frames), or the scene's own when the file records none.

    Returns
    -------
    dict
        ``fps``, ``frame_start``, ``frame_end`` (the scene's, set to the animation's
        keys) and the imported ``objects`` (names).
    """
    import bpy

    path = os.fspath(path)
    extras = glb_extras(path)
    scene = bpy.context.scene
    rate = float(fps if fps is not None else extras.get("fps") or scene.render.fps / scene.render.fps_base)
    if not rate > 0:
        raise ValueError(f"fps: expected a positive number, got {rate!r}")
    before = set(bpy.data.objects.keys())
    _set_rate(scene, rate, for_importer=True)
    try:
        bpy.ops.import_scene.gltf(filepath=path)
    finally:
        _set_rate(scene, rate, for_importer=False)
    frames = extras.get("frames")
    if frames:
        scene.frame_start = 0
        scene.frame_end = int(round((int(frames) - 1) * rate / float(extras.get("fps") or rate)))
    scene.frame_set(scene.frame_start)
    return {
        "fps": rate,
        "frame_start": int(scene.frame_start),
        "frame_end": int(scene.frame_end),
        "objects": sorted(set(bpy.data.objects.keys()) - before),
    }
