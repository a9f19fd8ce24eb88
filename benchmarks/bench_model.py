"""Build time and mesh quality of target models: every shared picture and Blub.

Run: ``python benchmarks/bench_model.py [--density 1.0] [--repeat 3]``. Prints, per
input, the best of ``repeat`` build times (ms) of :func:`fishmocap.target.build.build_model`
and the mesh's vertices, triangles, minimum angle and area error against the silhouette.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from fishmocap.target.build import build_model
from fishmocap.target.mesh2d import mesh_quality
from fishmocap.target.picture import extract_silhouette, load_picture

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--data", type=Path, default=DATA)
    a = ap.parse_args(argv)
    pics = sorted((a.data / "pictures").glob("*.png"))
    meshes = [
        a.data / "models3d" / "blub" / f
        for f in ("fish.obj", "fish_low_resolution.obj", "fish_control_mesh.obj")
    ]
    if not pics:
        print(f"no pictures under {a.data}", file=sys.stderr)
        return 1
    warnings.simplefilter("ignore")
    build_model(pics[0])  # warm up (numba compiles the extractor once)
    print(
        f"{'input':42s} {'verts':>6s} {'tris':>6s} {'min°':>6s} {'area err':>9s} {'build ms':>9s}"
    )
    for path in [*pics, *[m for m in meshes if m.is_file()]]:
        times = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            model = build_model(path, density=a.density)
            times.append(1000 * (time.perf_counter() - t0))
        if model.is_3d:
            ang, err = float("nan"), float("nan")
        else:
            sil = extract_silhouette(load_picture(path))
            q = mesh_quality(model.vertices, model.triangles)
            ang, err = q["min_angle"], 100 * (q["area"] - sil.area) / sil.area
        print(
            f"{path.name[:42]:42s} {model.n_vertices:6d} {model.n_triangles:6d} "
            f"{ang:6.2f} {err:8.3f}% {np.min(times):9.0f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
