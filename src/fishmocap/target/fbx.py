"""FBX input through Blender's own FBX importer (``bpy``, the optional ``blender`` extra).

No maintained pure-Python FBX reader exists (the format is Autodesk's, closed; the
SDK's Python bindings are not on PyPI). Blender's importer is maintained with Blender, so
an FBX is read by it in a subprocess (bpy is a whole Blender: kept out of our process)
and handed back as a binary glTF, which :func:`fishmocap.target.mesh3d.load_mesh` reads
as any other (mesh, UVs, embedded or beside-it textures, base colours)::

    python -m fishmocap.target.fbx model.fbx out.glb      # what load_mesh runs

This module imports only the standard library at import time.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

__all__ = ["bpy_available", "fbx_to_glb", "convert_in_subprocess"]

#: what a missing bpy says (one line, as fishmocap's errors are)
NEEDS_BPY = "FBX is read by Blender's importer and needs bpy: pip install 'fishmocap[blender]' (Python 3.11)"


def bpy_available() -> bool:
    """Whether the ``bpy`` module (Blender as a Python module) can be imported."""
    return importlib.util.find_spec("bpy") is not None


def fbx_to_glb(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
    """Import ``src`` (.fbx) into an empty Blender scene and export its meshes to ``dst``
    (.glb, +Y up as glTF is; modifiers applied, textures embedded). Needs ``bpy``."""
    import bpy  # late: optional (the blender extra), and a whole Blender

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=os.fspath(src))
    if not any(o.type == "MESH" for o in bpy.context.scene.objects):
        raise ValueError(f"{os.fspath(src)}: the FBX holds no mesh")
    bpy.ops.export_scene.gltf(
        filepath=os.fspath(dst),
        export_format="GLB",
        export_yup=True,
        export_apply=True,
        export_animations=False,
        export_skins=False,
        export_morph=False,
    )


def convert_in_subprocess(src: Path, dst: Path, *, timeout: float = 600.0) -> str | None:
    """Run :func:`fbx_to_glb` in a child Python; None on success, else its last error line."""
    env = dict(os.environ)
    pkg_root = str(Path(__file__).resolve().parents[2])  # .../src, so the child finds us
    env["PYTHONPATH"] = os.pathsep.join([pkg_root, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    try:
        res = subprocess.run(
            [sys.executable, "-m", "fishmocap.target.fbx", os.fspath(src), os.fspath(dst)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
        )
    except subprocess.TimeoutExpired:
        return f"Blender's FBX import took over {timeout:g} s"
    if res.returncode == 0 and dst.is_file():
        return None
    lines = [ln.strip() for ln in (res.stderr or res.stdout or "").splitlines() if ln.strip()]
    return lines[-1] if lines else f"Blender's FBX import failed (exit {res.returncode})"


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -m fishmocap.target.fbx MODEL.fbx OUT.glb", file=sys.stderr)
        return 2
    fbx_to_glb(argv[0], argv[1])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
