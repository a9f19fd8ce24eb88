"""Rendering, composing and encoding speed at the paper's 960x544 (Table II: ~12 ms per frame).

Run:  python benchmarks/bench_render.py [--frames 60] [--repeat 3] [--json out.json]
                                        [--save-frames DIR] [--no-cpu] [--only SECTIONS]

Every comparison is measured side by side in the same run (A and B alternate, --repeat
times), and reports best / median ms, because the development machine is 2 shared cores.

Sections (--only render,compose,encode,e2e):

* render: a ~3 k-vertex textured picture mesh (Twemoji fish, or the bundled cartoon fish)
  large (550 px wide on screen) and fish-sized (~200 px, as in the demo), and Keenan
  Crane's Blub (10.8 k vertices; an icosphere if ../shared/data is absent), deformed every
  frame; GL (whatever EGL gives: llvmpipe without a GPU) full-frame vs bounding-box
  render, without readback, MSAA 4x and off; and the CPU rasteriser.
* compose: ``side_by_side`` of a 960x544 RGB frame and a rendered RGBA frame, the previous
  float implementation (kept here) vs the current one.
* encode: 1928x544 side-by-side frames to H.264: x264 presets, and RGB→YUV by swscale
  (the previous writer) vs OpenCV (the current one); ms/frame, KiB/frame and PSNR of the
  decoded video against its input.
* e2e: render + compose + encode of a side-by-side MP4 at 960x544 per panel, the previous
  configuration (full-frame render, float compose, veryfast + swscale, one thread) vs the
  current one (bounding box, integer compose, superfast + OpenCV, encoder thread).
"""

from __future__ import annotations

import argparse
import json
import os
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
from fishmocap.render.writers import Mp4Writer, open_writer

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


def _stats(times: list[float]) -> tuple[float, float]:
    return 1000 * min(times), 1000 * statistics.median(times)


def _fmt(t: tuple[float, float]) -> str:
    return f"{t[0]:7.2f} /{t[1]:7.2f}"


def time_renders(
    renderer: Renderer, poses: np.ndarray, variants: dict[str, dict], repeat: int
) -> dict[str, tuple[float, float]]:
    """Each variant's render kwargs, timed frame by frame, the variants alternating."""
    times: dict[str, list[float]] = {k: [] for k in variants}
    for kw in variants.values():
        renderer.render(poses[0], **kw)  # warm-up (shader compile, JIT)
    for _ in range(repeat):
        for name, kw in variants.items():
            for p in poses:
                t0 = time.perf_counter()
                renderer.render(p, **kw)
                times[name].append(time.perf_counter() - t0)
    return {k: _stats(v) for k, v in times.items()}


def bench_render(args: argparse.Namespace, results: list[dict]) -> None:
    pic = picture_model()
    mesh, mesh_label = mesh_model()
    cases = [
        (f"picture {pic.n_vertices} v, 550 px", pic, frames_for(pic, args.frames, scale=0.9)),
        (f"picture {pic.n_vertices} v, 200 px", pic, frames_for(pic, args.frames, scale=0.35)),
        (f"{mesh_label} {mesh.n_vertices} v", mesh, frames_for(mesh, args.frames, scale=1.0)),
    ]
    backends = (["gl"] if gl_available() else []) + ([] if args.no_cpu else ["cpu"])
    print("\n## render 960x544: ms per frame, best / median")
    print(
        f"{'case':28s} {'backend':7s} {'msaa':>4s} {'full frame':>16s} {'bbox (now)':>16s}"
        f" {'bbox, no readback':>18s}"
    )
    for label, model, poses in cases:
        for backend in backends:
            for samples in [4, 0] if backend == "gl" else [0]:
                r = Renderer(
                    model,
                    size=SIZE,
                    world_size=SIZE,
                    background=(0.85, 0.92, 1.0),
                    backend=backend,  # type: ignore[arg-type]
                    samples=samples,
                )
                out = np.empty((SIZE[1], SIZE[0], 4), np.uint8)
                variants = {
                    "full": dict(full_frame=True),
                    "bbox": dict(out=out),
                    "no_readback": dict(readback=False),
                }
                if backend == "cpu":
                    variants = {"bbox": dict(out=out), "no_readback": dict(readback=False)}
                t = time_renders(r, poses, variants, args.repeat)
                if args.save_frames is not None and samples == 0:
                    from PIL import Image

                    args.save_frames.mkdir(parents=True, exist_ok=True)
                    name = f"{label.split()[0]}_{label.split()[-2]}_{backend}.png"
                    Image.fromarray(r.render(poses[len(poses) // 2])).save(args.save_frames / name)
                r.close()
                full = _fmt(t["full"]) if "full" in t else f"{'(same)':>16s}"
                print(
                    f"{label:28s} {backend:7s} {samples:4d} {full:>16s} {_fmt(t['bbox'])}"
                    f" {_fmt(t['no_readback']):>18s}"
                )
                results.append(
                    dict(section="render", case=label, backend=backend, samples=samples,
                         **{f"ms_{k}_best": v[0] for k, v in t.items()},
                         **{f"ms_{k}_median": v[1] for k, v in t.items()})
                )  # fmt: skip


def _old_side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """The previous ``side_by_side`` (float alpha compositing, copies), for comparison."""
    import cv2

    from fishmocap.render.compose import _caption

    bg = np.full(3, 255, np.uint8)

    def as_rgb(arr: np.ndarray) -> np.ndarray:
        if arr.shape[2] == 3:
            return arr
        a = arr[:, :, 3:4].astype(np.float32) / 255.0
        out = arr[:, :, :3].astype(np.float32) * a + bg.astype(np.float32) * (1.0 - a)
        return (out + 0.5).astype(np.uint8)

    rgb = [as_rgb(left), as_rgb(right)]
    target_h = rgb[0].shape[0]
    scaled = []
    for img, cap in zip(rgb, ("capture", "retargeted"), strict=True):
        h, w = img.shape[:2]
        new_w = max(1, int(round(w * target_h / h)))
        if (new_w, target_h) != (w, h):
            img = cv2.resize(img, (new_w, target_h), interpolation=cv2.INTER_LINEAR)
        else:
            img = img.copy()
        _caption(img, cap)
        scaled.append(img)
    total_w = sum(s.shape[1] for s in scaled) + 8
    out = np.empty((target_h + target_h % 2, total_w + total_w % 2, 3), np.uint8)
    out[:] = bg
    x = 0
    for s in scaled:
        out[:target_h, x : x + s.shape[1]] = s
        x += s.shape[1] + 8
    return out


def _sbs_inputs(n: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """n (source-like frame, rendered RGBA) pairs at 960x544."""
    pic = picture_model()
    poses = frames_for(pic, n, scale=0.35)
    r = Renderer(pic, size=SIZE, world_size=SIZE, background=(1.0, 1.0, 1.0))
    rgba = [r.render(p) for p in poses]
    r.close()
    import cv2

    yy, xx = np.mgrid[: SIZE[1], : SIZE[0]]
    arena = 170 + 40 * np.cos(xx / 300.0) * np.cos(yy / 200.0)  # smooth, lit like a tank
    base = np.repeat(arena[:, :, None], 3, axis=2).astype(np.uint8)
    lefts = []
    for k in range(n):  # a dark fish swimming through it, as in the demo's video
        f = base.copy()
        centre = (int(300 + 6 * k), int(272 + 60 * np.sin(k / 8)))
        cv2.ellipse(f, centre, (90, 22), 20 * np.sin(k / 5), 0, 360, (60, 50, 45), -1, cv2.LINE_AA)
        lefts.append(f)
    return lefts, rgba


def bench_compose(args: argparse.Namespace, results: list[dict]) -> None:
    from fishmocap.render.compose import side_by_side

    lefts, rgba = _sbs_inputs(min(args.frames, 30))
    transparent = [np.where(f[..., 3:4] == 255, f, 0).astype(np.uint8) for f in rgba]
    for f in transparent:
        f[..., 3] = np.where((f[..., :3] == 255).all(axis=2), 0, 255)
    print("\n## compose: side_by_side(960x544 RGB, 960x544 RGBA) ms, best / median")
    for label, right in (("opaque render", rgba), ("render with transparency", transparent)):
        t: dict[str, list[float]] = {"old": [], "new": []}
        for _ in range(args.repeat):
            for name, fn in (("old", _old_side_by_side), ("new", side_by_side)):
                for a, b in zip(lefts, right, strict=True):
                    t0 = time.perf_counter()
                    fn(a, b)
                    t[name].append(time.perf_counter() - t0)
        old, new = _stats(t["old"]), _stats(t["new"])
        print(f"{label:28s} old (float) {_fmt(old)}   new {_fmt(new)}")
        results.append(dict(section="compose", case=label, old=old, new=new))


class _SwscaleMp4Writer(Mp4Writer):
    """The previous MP4 writer's frame path: RGB frames, converted by swscale in PyAV."""

    def _write(self, frame: np.ndarray) -> None:
        import av

        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame[:, :, :3]), format="rgb24")
        vf.pts = self.frame_count
        vf.time_base = 1 / self._rate
        for packet in self._stream.encode(vf):
            self._container.mux(packet)


def _psnr_of(path: Path, frames: list[np.ndarray]) -> float:
    import av
    import cv2

    with av.open(str(path)) as c:
        dec = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    return float(np.mean([cv2.PSNR(a, b) for a, b in zip(frames, dec, strict=False)]))


def bench_encode(args: argparse.Namespace, results: list[dict]) -> None:
    from fishmocap.render.compose import side_by_side

    lefts, rgba = _sbs_inputs(min(args.frames, 60))
    frames = [side_by_side(a, b) for a, b in zip(lefts, rgba, strict=True)]
    size = (frames[0].shape[1], frames[0].shape[0])
    configs = [
        ("veryfast", "swscale", _SwscaleMp4Writer),  # the previous writer
        ("veryfast", "opencv", Mp4Writer),
        ("superfast", "opencv", Mp4Writer),  # the current writer
        ("ultrafast", "opencv", Mp4Writer),
    ]
    print(f"\n## encode {size[0]}x{size[1]} H.264 crf {Mp4Writer.crf}: ms/frame best / median")
    t: dict[int, list[float]] = {i: [] for i in range(len(configs))}
    info: dict[int, tuple[float, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for i, (preset, _conv, cls) in enumerate(configs):
                path = Path(tmp) / f"e{i}.mp4"
                saved = cls.preset
                cls.preset = preset
                try:
                    t0 = time.perf_counter()
                    with cls(path, fps=30, size=size) as w:
                        for f in frames:
                            w.write(f)
                    t[i].append((time.perf_counter() - t0) / len(frames))
                finally:
                    cls.preset = saved
                if i not in info:
                    info[i] = (path.stat().st_size / 1024 / len(frames), _psnr_of(path, frames))
    for i, (preset, conv, _) in enumerate(configs):
        best, med = _stats(t[i])
        kib, psnr = info[i]
        now = "  <- now" if (preset, conv) == (Mp4Writer.preset, "opencv") else ""
        print(
            f"{preset:10s} RGB->YUV {conv:8s} {best:7.2f} /{med:7.2f}   {kib:6.1f} KiB/frame"
            f"   PSNR {psnr:5.2f} dB{now}"
        )
        results.append(dict(section="encode", preset=preset, conversion=conv, ms_best=best,
                            ms_median=med, kib_per_frame=kib, psnr_db=psnr))  # fmt: skip
    # GIF for reference (the current writer only)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp, open_writer(Path(tmp) / "a.gif", fps=30, size=SIZE) as w:
        for img in rgba:
            w.write(img)
    ms = 1000 * (time.perf_counter() - t0) / len(rgba)
    print(f"encode .gif 960x544: {ms:.2f} ms/frame (incl. close)")
    results.append(dict(section="encode", case="gif 960x544", ms_per_frame=ms))


def bench_e2e(args: argparse.Namespace, results: list[dict]) -> None:
    from fishmocap.render.animate import _BackgroundWriter
    from fishmocap.render.compose import side_by_side

    pic = picture_model()
    n = max(args.frames, 60)
    poses = frames_for(pic, n, scale=0.35)
    lefts, _ = _sbs_inputs(30)
    print(f"\n## end to end: render + side-by-side + H.264 of {n} frames (960x544 panels)")
    t: dict[str, list[float]] = {"previous": [], "now": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for mode in ("previous", "now"):
                r = Renderer(pic, size=SIZE, world_size=SIZE, background=(1.0, 1.0, 1.0))
                r.render(poses[0])
                out = np.empty((SIZE[1], SIZE[0], 4), np.uint8)
                cls = _SwscaleMp4Writer if mode == "previous" else Mp4Writer
                saved = cls.preset
                cls.preset = "veryfast" if mode == "previous" else Mp4Writer.preset
                t0 = time.perf_counter()
                try:
                    with cls(Path(tmp) / f"{mode}.mp4", fps=30, size=(1928, 544)) as w:
                        if mode == "previous":
                            for k, p in enumerate(poses):
                                w.write(_old_side_by_side(lefts[k % 30], r.render(p, full_frame=True)))
                        else:
                            with _BackgroundWriter(w) as bw:
                                for k, p in enumerate(poses):
                                    bw.write(side_by_side(lefts[k % 30], r.render(p, out=out)))
                finally:
                    cls.preset = saved
                t[mode].append(time.perf_counter() - t0)
                r.close()
    for mode, ts in t.items():
        best, med = min(ts), statistics.median(ts)
        print(
            f"{mode:9s} {1000 * best / n:7.2f} /{1000 * med / n:7.2f} ms/frame"
            f"  = {n / best:6.1f} / {n / med:6.1f} FPS (best / median)"
        )
        results.append(dict(section="e2e", mode=mode, ms_per_frame_best=1000 * best / n,
                            ms_per_frame_median=1000 * med / n))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--save-frames", type=Path, help="save one PNG per render case here")
    ap.add_argument("--no-cpu", action="store_true", help="skip the CPU rasteriser")
    ap.add_argument("--only", default="render,compose,encode,e2e", help="sections to run")
    args = ap.parse_args(argv)
    sections = {s.strip() for s in args.only.split(",")}
    results: list[dict] = []
    for name, fn in (
        ("render", bench_render),
        ("compose", bench_compose),
        ("encode", bench_encode),
        ("e2e", bench_e2e),
    ):
        if name in sections:
            fn(args, results)

    info = dict(
        python=sys.version.split()[0],
        machine=platform.machine(),
        processor=platform.processor(),
        frames=args.frames,
        repeat=args.repeat,
        cpus=os.cpu_count(),
        loadavg=os.getloadavg(),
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
