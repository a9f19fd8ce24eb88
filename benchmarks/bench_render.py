"""Rendering and encoding speed at the paper's 960x544 (Table II: ~12 ms per rendered frame).

Run:  python benchmarks/bench_render.py [--frames 60] [--json out.json] [--save-frames DIR]

Cases: a ~3 k-vertex textured picture mesh (Twemoji fish, or the bundled cartoon fish)
and Keenan Crane's Blub (10.8 k vertices; an icosphere of 10 k if ../shared/data is
absent), each deformed every frame (so the vertex upload and, for 3D, the normal
recomputation are timed), with and without reading the image back, MSAA 4x and off, on
the GL backend (whatever EGL gives: llvmpipe on a machine without a GPU) and on the CPU
rasteriser. Then MP4 (H.264) encoding ms/frame of rendered frames.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fishmocap.model import TargetModel, compute_skeleton
from fishmocap.motion import FishPose
from fishmocap.render.gl import Renderer, gl_available
from fishmocap.render.writers import open_writer

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
SIZE = (960, 544)


def _rest(cx: float, cy: float, length: float, width: float) -> FishPose:
    half = length / 2
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    return FishPose(
        center=(cx, cy),
        m_dir=(1, 0),
        head=(cx + half, cy),
        tail=(cx - half, cy),
        l_fin=(cx, cy - width),
        r_fin=(cx, cy + width),
        jun_tl=(cx + 1, cy - width / 2),
        jun_tr=(cx + 1, cy + width / 2),
        jun_bl=(cx - 1, cy - width / 2),
        jun_br=(cx - 1, cy + width / 2),
        up_axis=np.column_stack([cx + np.linspace(0.2, 0.7, 3) * half, np.full(3, cy)]),
        low_axis=np.column_stack([cx - np.linspace(0.1, 0.9, 15) * half, np.full(15, cy)]),
        contour=np.column_stack([cx + half * np.cos(t), cy + width / 2 * np.sin(t)]),
    )


def picture_model(n: int = 54) -> TargetModel:
    from PIL import Image

    pic = SHARED / "pictures" / "twemoji-1f41f_fish.png"
    if not pic.exists():
        pic = REPO / "src" / "fishmocap" / "data" / "cartoon_fish.png"
    tex = np.asarray(Image.open(pic).convert("RGBA"))
    h, w = tex.shape[:2]
    xs, ys = np.meshgrid(np.linspace(0, w, n + 1), np.linspace(0, h, n + 1))
    v = np.column_stack([xs.ravel(), ys.ravel()])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, :-1].ravel(),
        idx[1:, 1:].ravel(),
    )
    tris = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, c, d])])
    rest = _rest(w / 2, h / 2, 0.8 * w, 0.4 * h)
    return TargetModel(
        kind="picture",
        vertices=v,
        triangles=tris,
        rest=rest,
        skeleton=compute_skeleton(rest),
        uvs=v / [w, h],
        texture=tex,
    )


def mesh_model() -> tuple[TargetModel, str]:
    import trimesh

    obj = SHARED / "models3d" / "blub" / "fish.obj"
    if obj.exists():
        m = trimesh.load(obj, process=False)
        label = "Blub"
    else:
        m = trimesh.creation.icosphere(subdivisions=5)
        label = "icosphere"
    v = np.asarray(m.vertices, dtype=np.float64)
    v = v - v.mean(axis=0)
    # lie the longest axis along x and the shortest along z (a rough top view)
    order = np.argsort(np.ptp(v, axis=0))[::-1]
    v = v[:, order]
    v *= 360 / np.ptp(v[:, 0])
    rest = _rest(0.0, 0.0, float(np.ptp(v[:, 0])), float(np.ptp(v[:, 1])))
    model = TargetModel(
        kind="mesh3d",
        vertices=v,
        triangles=np.asarray(m.faces),
        rest=rest,
        skeleton=compute_skeleton(rest),
    )
    return model, label


def frames_for(model: TargetModel, n: int, *, scale: float) -> np.ndarray:
    """n deformed poses: a travelling body wave, rotating and moving through the frame."""
    rest = model.vertices.copy()
    rest[:, :2] -= rest[:, :2].mean(axis=0)
    rest *= scale
    x = rest[:, 0]
    u = (x - x.min()) / np.ptp(x)
    out = np.empty((n, *rest.shape), np.float32)
    for k in range(n):
        p = rest.copy()
        p[:, 1] += 0.1 * np.ptp(x) * (1 - u) ** 2 * np.sin(2 * np.pi * (1.3 * u - k / 20))
        th = 0.3 * np.sin(k / 15)
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        p[:, :2] = p[:, :2] @ rot.T + (SIZE[0] / 2 + 100 * np.sin(k / 30), SIZE[1] / 2)
        out[k] = p
    return out


def time_render(renderer: Renderer, poses: np.ndarray, *, readback: bool) -> float:
    renderer.render(poses[0], readback=readback)  # warm-up (shader compile, JIT)
    times = []
    for p in poses:
        t0 = time.perf_counter()
        renderer.render(p, readback=readback)
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--save-frames", type=Path, help="save one PNG per case here")
    ap.add_argument("--no-cpu", action="store_true", help="skip the CPU rasteriser")
    args = ap.parse_args(argv)

    pic = picture_model()
    mesh, mesh_label = mesh_model()
    cases = [
        (
            f"picture {pic.n_vertices} v / {pic.n_triangles} t",
            pic,
            frames_for(pic, args.frames, scale=0.9),
        ),
        (
            f"{mesh_label} {mesh.n_vertices} v / {mesh.n_triangles} t",
            mesh,
            frames_for(mesh, args.frames, scale=1.0),
        ),
    ]
    backends = (["gl"] if gl_available() else []) + ([] if args.no_cpu else ["cpu"])
    results: list[dict[str, object]] = []
    print(
        f"{'case':34s} {'backend':7s} {'msaa':>4s} {'ms (readback)':>14s} {'ms (no readback)':>17s}"
    )
    for label, model, poses in cases:
        for backend in backends:
            for samples in [4, 0] if backend == "gl" else [0]:
                r = Renderer(
                    model,
                    size=SIZE,
                    world_size=SIZE,
                    background=(0.85, 0.92, 1.0),
                    backend=backend,
                    samples=samples,
                )  # type: ignore[arg-type]
                with_rb = time_render(r, poses, readback=True)
                without = time_render(r, poses, readback=False)
                if args.save_frames is not None and samples == 0:
                    from PIL import Image

                    args.save_frames.mkdir(parents=True, exist_ok=True)
                    name = f"{label.split()[0]}_{backend}.png"
                    Image.fromarray(r.render(poses[len(poses) // 2])).save(args.save_frames / name)
                r.close()
                print(f"{label:34s} {backend:7s} {samples:4d} {with_rb:14.2f} {without:17.2f}")
                results.append(
                    dict(
                        case=label,
                        backend=backend,
                        samples=samples,
                        ms_readback=with_rb,
                        ms_no_readback=without,
                    )
                )

    # encoding: rendered picture frames → H.264
    r = Renderer(pic, size=SIZE, world_size=SIZE, background=(0.85, 0.92, 1.0))
    imgs = [r.render(p) for p in cases[0][2]]
    r.close()
    with tempfile.TemporaryDirectory() as tmp:
        for ext in (".mp4", ".gif"):
            t0 = time.perf_counter()
            with open_writer(Path(tmp) / f"bench{ext}", fps=30, size=SIZE) as w:
                for img in imgs:
                    w.write(img)
            ms = 1000 * (time.perf_counter() - t0) / len(imgs)
            print(f"encode {ext} 960x544: {ms:.2f} ms/frame (incl. close)")
            results.append(dict(case=f"encode {ext}", ms_per_frame=ms))

    info = dict(
        python=sys.version.split()[0],
        machine=platform.machine(),
        processor=platform.processor(),
        frames=args.frames,
    )
    if gl_available():
        from fishmocap.render.gl import _shared_context

        info["gl_renderer"] = _shared_context().info["GL_RENDERER"]
    print(json.dumps(info))
    if args.json:
        args.json.write_text(json.dumps(dict(info=info, results=results), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
