"""The level-of-detail render mesh (render.lod) against the model mesh: pixels and speed.

    python benchmarks/bench_lod.py                 # every model, ~180 px on screen
    python benchmarks/bench_lod.py --length 300 --frames 30

For each model of bench_live.py (the bundled cartoon fish; the others, pictures and the
3D Blub, from ../shared/data, skipped when absent), the model is drawn ``--length`` px long on a
480x272 output, bent by a travelling wave, once through its own mesh and once through
its level of detail (``Renderer(lod=True)``): triangles of each, the worst IoU of the
covered pixels, the largest per-frame mean |difference| of the RGB values over them
(0-255), the share of pixels more than 48 off in some channel, and the render time of
each at 960x544 (best / median ms of ``--repeat`` alternated passes).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from bench_live import build_models

from fishmocap.render.gl import Renderer


def swim(model, length: float, n: int, size: tuple[int, int]) -> tuple[np.ndarray, tuple[float, float]]:
    """``n`` poses of ``model``, ``length`` px along its longer (x, y) axis, bent by a wave."""
    ext = np.ptp(model.vertices[:, :2], axis=0)
    ax = int(np.argmax(ext))  # the long axis (Blub lies along y)
    scale = length / float(ext[ax])
    world = (size[0] / scale, size[1] / scale)
    rest = np.array(model.vertices, dtype=np.float64)  # a 3D model keeps its z
    rest[:, :2] += np.array(world) / 2 - rest[:, :2].mean(axis=0)
    x = rest[:, ax]
    u = (x - x.min()) / np.ptp(x)
    out = np.empty((n, *rest.shape))
    for k in range(n):
        p = rest.copy()
        p[:, 1 - ax] += 0.15 * np.ptp(x) * (1 - u) ** 2 * np.sin(2 * np.pi * (1.2 * u - k / n))
        out[k] = p
    return out, world


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--length", type=float, default=180.0, help="model length on screen, px (180)")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"{'model':14s} {'tris':>6s} {'lod':>6s} {'IoU min':>8s} {'mean|d|':>8s} {'>48 off':>8s}"
          f" {'render ms: mesh':>16s} {'lod':>13s}")
    for name, model, _ in build_models():
        poses, world = swim(model, args.length, args.frames, (480, 272))
        full = Renderer(model, size=(480, 272), world_size=world, samples=0)
        lod = Renderer(model, size=(480, 272), world_size=world, samples=0, lod=True)
        if lod.lod is None:
            print(f"{name:14s} {full.n_triangles:6d}   (no level of detail at this size)")
            continue
        iou, diff, big = 1.0, 0.0, 0.0
        for p in poses:
            a = full.render(p).astype(int)
            b = lod.render(p).astype(int)
            ca, cb = a[..., 3] > 0, b[..., 3] > 0
            iou = min(iou, (ca & cb).sum() / (ca | cb).sum())
            d = np.abs(a - b)[ca | cb]
            diff = max(diff, float(d[:, :3].mean()))
            big = max(big, float((d.max(axis=1) > 48).mean()))
        # speed at 960x544: the same on-screen size, the live loop's kind of output
        poses2, world2 = swim(model, args.length, args.frames, (960, 544))
        out = np.empty((544, 960, 4), np.uint8)
        rs = {k: Renderer(model, size=(960, 544), world_size=world2, samples=0,
                          background=(0.85, 0.92, 1.0), lod=k == "lod") for k in ("mesh", "lod")}
        times: dict[str, list[float]] = {k: [] for k in rs}
        for _ in range(args.repeat):
            for k, r in rs.items():
                r.render(poses2[0], out=out, reuse_out=True)
                t0 = time.perf_counter()
                for p in poses2:
                    r.render(p, out=out, reuse_out=True)
                times[k].append(1e3 * (time.perf_counter() - t0) / len(poses2))
        fmt = {k: f"{min(v):6.2f} /{statistics.median(v):6.2f}" for k, v in times.items()}
        print(f"{name:14s} {full.n_triangles:6d} {lod.n_triangles:6d} {iou:8.4f} {diff:8.2f}"
              f" {100 * big:7.3f}% {fmt['mesh']:>16s} {fmt['lod']:>13s}", flush=True)


if __name__ == "__main__":
    main()
