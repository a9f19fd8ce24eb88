"""The paper's Table II for our target models, end to end at 960x544, beside decode alone.

    python benchmarks/bench_live.py                 # Table II rows + decode-alone baseline
    python benchmarks/bench_live.py --drift 30      # also: a real-time source for 30 s

For each model: decode → capture (background subtraction, filter, feature extraction) →
retarget → render (offscreen, no display, no encode), frames read as fast as they come.
Decode alone is measured on the same video in the same run, and the ratio printed.
Needs ../shared/data for the pictures other than the bundled cartoon fish and for Blub.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"


def decode_alone(video: Path) -> tuple[float, list[float]]:
    from fishmocap.io.sources import open_source

    times: list[float] = []
    t0 = time.perf_counter()
    with open_source(video) as src:
        it = iter(src)
        while True:
            t = time.perf_counter()
            try:
                next(it)
            except StopIteration:
                break
            times.append((time.perf_counter() - t) * 1000)
    return time.perf_counter() - t0, times


def models(tmp: Path) -> list[tuple[str, Path, dict]]:
    from importlib import resources

    from fishmocap.io.modelfile import save_model
    from fishmocap.target.build import build_model

    entries: list[tuple[str, Path, dict]] = []
    with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as p:
        entries.append(("Cartoon fish", Path(p), {}))
    pics = SHARED / "pictures"
    if pics.is_dir():
        entries += [
            ("Tropical fish", pics / "twemoji-1f420_tropical_fish.png", {}),
            ("Mermaid", pics / "twemoji-1f9dc-200d-2640-fe0f_mermaid.png", {}),
            ("Flower", pics / "twemoji-1f33a_hibiscus.png", {"l_num": 25, "harmonics": 8}),
            ("Larva", pics / "larva-template-preview.png", {}),
        ]
    blub = SHARED / "models3d" / "blub" / "fish_control_mesh.obj"
    if blub.is_file():
        entries.append(("3D Blub", blub, {}))
    out = []
    for name, path, kw in entries:
        model = build_model(path, **kw)
        mp = tmp / (name.replace(" ", "_") + ".fishmodel")
        save_model(model, mp)
        out.append((name, mp, kw))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="length of the generated video")
    ap.add_argument("--drift", type=float, default=0.0, help="also run a real-time source for N s")
    ap.add_argument("--video", help="use this video instead of a generated 960x544 one")
    args = ap.parse_args()

    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.io.modelfile import load_model
    from fishmocap.io.sources import open_source
    from fishmocap.live.loop import LivePipeline
    from fishmocap.synth import generate_fish_video

    tmp = Path(tempfile.mkdtemp(prefix="fishmocap-bench-"))
    if args.video:
        video = Path(args.video)
    else:
        video = tmp / "synthetic_960x544.mp4"
        generate_fish_video(video, width=960, height=544, fps=30.0, seconds=args.seconds, seed=3)
    with open_source(video) as src:
        print(f"video: {video.name} {src.width}x{src.height}, {src.frame_count} frames @ {src.fps:g} fps")

    rows = []
    for name, mpath, kw in models(tmp):
        model = load_model(mpath)
        dec_wall, dec_times = decode_alone(video)  # side by side with each model's run
        params = CaptureParams(u_num=kw.get("u_num", 3), l_num=kw.get("l_num", 15),
                               harmonics=kw.get("harmonics", 5))
        src = open_source(video)
        pipe = LivePipeline(src, model, params, side_by_side=False)
        t0 = time.perf_counter()
        stats = pipe.run()
        wall = time.perf_counter() - t0
        d = stats.to_dict()
        st = d["stages_ms"]
        rows.append((name, model, params, st, wall, dec_wall, stats, np.median(dec_times)))

    def med(st: dict, k: str) -> str:
        return f"{st[k]['median']:.2f}/{st[k]['p95']:.2f}" if k in st else "-"

    print()
    print("Table II (ours): per-frame ms, median/p95; 'e2e' = wall time per frame of the whole loop")
    hdr = (f"{'model':<14}{'verts':>7}{'tris':>7}{'u':>3}{'l':>4}{'S':>3}  {'decode':>11}{'bg sub':>11}"
           f"{'filter':>11}{'features':>11}{'retarget':>11}{'render':>11}{'e2e ms':>8}{'FPS':>7}{'×decode':>9}")
    print(hdr)
    for name, model, params, st, wall, dec_wall, stats, dec_med in rows:
        n = max(stats.frames_processed, 1)
        print(
            f"{name:<14}{model.n_vertices:>7}{model.n_triangles:>7}{params.u_num:>3}{params.l_num:>4}"
            f"{params.harmonics:>3}  {med(st, 'decode'):>11}{med(st, 'background'):>11}{med(st, 'filter'):>11}"
            f"{med(st, 'features'):>11}{med(st, 'retarget'):>11}{med(st, 'render'):>11}"
            f"{1000 * wall / n:>8.2f}{n / wall:>7.1f}{wall / dec_wall:>9.2f}"
        )
    print(f"decode alone: {1000 * rows[0][5] / max(rows[0][6].frames_processed, 1):.2f} ms/frame wall "
          f"(median next() {rows[0][7]:.2f} ms)")
    print("paper (C++, i5-6400): bg 16.51, filter 10.03, features 8.10, retarget 1.13–8.16, "
          "render ~12, total 47.95–55.51 ms")

    if args.drift > 0:
        name, mpath, _ = rows[0][0], models(tmp)[0][1], None
        src = open_source(video, realtime=True)
        pipe = LivePipeline(src, load_model(mpath), CaptureParams(), side_by_side=False)
        n_frames = int(args.drift * src.fps)
        stats = pipe.run(max_frames=n_frames)
        d = stats.to_dict()
        lat = d["latency_ms"]
        print()
        print(f"real-time source for {args.drift:g} s: {stats.frames_processed} processed, "
              f"{stats.frames_dropped} dropped; latency median {lat['median']:.1f} ms, p95 {lat['p95']:.1f} ms; "
              f"final lag {d['final_lag_frames']:.2f} frames, max lag in the last half "
              f"{d['max_lag_frames_last_half']:.2f} frames")
    return 0


if __name__ == "__main__":
    sys.exit(main())
