"""The paper's Table II for our target models, end to end at 960x544, beside decode alone.

    python benchmarks/bench_live.py                  # Table II rows + decode-alone baseline
    python benchmarks/bench_live.py --drift 30       # also: a real-time source for 30 s
    python benchmarks/bench_live.py --json out.json  # also save every figure
    python benchmarks/bench_live.py --models "Cartoon fish,3D Blub" --repeat 5
    python benchmarks/bench_live.py --realtime 60        # also: every model on a 60 fps source

For each model: decode → capture (background subtraction, filter, feature extraction) →
retarget → render (offscreen, read back; no display, no encode) through the live loop's
threads, the video read as fast as the loop goes (nothing dropped). Decode alone is timed
on the same video right before each model's run, and the ratio printed: the targets are
e2e ≤ 4 × decode for picture models and ≤ 5 × for 3D models (≥ 60 FPS at 960x544).

``--drift N`` plays the video like a camera (``open_source(..., realtime=True)``) for N s
at 30 FPS with the cartoon fish: frames dropped, latency from a frame's arrival to its
rendered model (target ≤ 2 frame periods = 66.7 ms) and the output's lag behind the
source's clock at the end (target < 2 frames).

``--realtime FPS`` plays a generated 960x544 video of ``--rt-frames`` (900) frames at FPS
like a camera (frames released on the source's clock, ``open_source(..., realtime=True)``)
for every picture model and at ``--rt-3d`` (30) fps for the 3D models: % dropped (by
cause: the loop's queue, the source's buffer), latency from a frame's due time to its
rendered model (p95, in frame periods), FPS processed, the input queue's depth, beside
the as-fast-as-possible FPS; targets ≤ 1 % dropped, p95 ≤ 2 periods, ≥ 0.99 × FPS. The
host probe printed first (cores, load average, the share of a core a busy thread gets)
says how far a shared machine's drop figures are pessimistic.

The models other than the bundled cartoon fish come from ../shared/data (skipped when
absent). One-time costs (numba compilation, the GL context) are paid by a warm-up run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"

#: (name, path, build options) of the target models; paths relative to ../shared/data.
MODELS: list[tuple[str, str | None, dict[str, Any]]] = [
    ("Cartoon fish", None, {}),  # the bundled picture
    ("Tropical fish", "pictures/twemoji-1f420_tropical_fish.png", {}),
    ("Mermaid", "pictures/twemoji-1f9dc-200d-2640-fe0f_mermaid.png", {}),
    ("Flower", "pictures/twemoji-1f33a_hibiscus.png", {"l_num": 25, "harmonics": 8}),
    ("Larva", "pictures/larva-template-preview.png", {}),
    ("3D Blub", "models3d/blub/fish.obj", {}),
    ("3D Blub low", "models3d/blub/fish_low_resolution.obj", {}),
    ("Curled fish", "curled", {}),  # the Twemoji fish bent into a C (benchmarks/_curled.py)
]

#: The paper's Table II (C++, i5-6400, 960x544): retarget, render, total in ms.
PAPER = {"bg": 16.51, "filter": 10.03, "features": 8.10, "rows": {
    "Carp": (2445, 3827, 1.13, 12.92, 48.69), "Cartoon Fish": (2667, 4136, 1.25, 12.06, 47.95),
    "3D Whale": (6003, 9200, 8.16, 12.71, 55.51), "Mermaid": (3033, 4710, 1.48, 12.38, 48.50),
    "Flower": (3492, 5431, 2.38, 12.07, 49.09)}}


def decode_alone(video: Path) -> tuple[float, int]:
    """Wall seconds and frames of decoding the whole video to RGB, nothing else."""
    from fishmocap.io.sources import open_source

    n = 0
    t0 = time.perf_counter()
    with open_source(video) as src:
        for _ in src:
            n += 1
    return time.perf_counter() - t0, n


def build_models() -> list[tuple[str, Any, dict[str, Any]]]:
    from importlib import resources

    from fishmocap.target.build import build_model

    out = []
    for name, rel, kw in MODELS:
        if rel is None:
            with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as p:
                path = Path(p)
                out.append((name, build_model(path, **kw), kw))
            continue
        path = SHARED / rel
        if rel == "curled":
            from _curled import SOURCE, curled_picture

            if (SHARED / SOURCE).is_file():
                path = curled_picture(SHARED / SOURCE,
                                      Path(tempfile.gettempdir()) / "fishmocap-curled-fish.png")
        if not path.is_file():
            print(f"  {name}: skipped ({path} is absent)")
            continue
        try:
            out.append((name, build_model(path, **kw), kw))
        except Exception as exc:  # noqa: BLE001 - a model the builder cannot make is a row less
            print(f"  {name}: skipped ({' '.join(str(exc).split())})")
    return out


def run_model(video: Path, model: Any, kw: dict[str, Any], *, realtime: bool = False,
              max_frames: int | None = None) -> tuple[Any, float]:
    """One pass of the live loop (no display, no encode); (stats, wall seconds)."""
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.io.sources import open_source
    from fishmocap.live.loop import LivePipeline

    params = CaptureParams(u_num=model.rest.u_num, l_num=model.rest.l_num,
                           harmonics=kw.get("harmonics", 5))
    pipe = LivePipeline(open_source(video, realtime=realtime), model, params)
    t0 = time.perf_counter()
    stats = pipe.run(max_frames=max_frames)
    return stats, time.perf_counter() - t0


def host_probe(seconds: float = 0.5) -> dict[str, Any]:
    """Cores, load average and the share of one core a busy Python thread gets right now
    (1.0 on a quiet machine; 0.3: two thirds of the time went to other processes)."""
    import os

    t0, c0 = time.perf_counter(), time.thread_time()
    x = 0
    while time.perf_counter() - t0 < seconds:
        x += sum(range(2000))
    share = (time.thread_time() - c0) / (time.perf_counter() - t0)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"cores": os.cpu_count(), "load_avg": [round(v, 2) for v in load], "core_share": round(share, 2)}


def realtime_rows(models: list[tuple[str, Any, dict[str, Any]]], fps: float, fps_3d: float,
                  n_frames: int, tmp: Path) -> list[dict[str, Any]]:
    """Every model on a real-time source: drops, latency, FPS processed (see the doc)."""
    from fishmocap.synth import generate_fish_video

    videos: dict[float, Path] = {}
    rows = []
    for name, model, kw in models:
        rate = fps_3d if model.is_3d else fps
        if rate not in videos:
            videos[rate] = tmp / f"realtime_{rate:g}fps.mp4"
            print(f"generating {n_frames} frames of 960x544 at {rate:g} fps ...", flush=True)
            generate_fish_video(videos[rate], width=960, height=544, fps=rate,
                                seconds=n_frames / rate, seed=3)
        probe = host_probe(0.3)
        stats, _ = run_model(videos[rate], model, kw, realtime=True, max_frames=n_frames)
        d = stats.to_dict()
        period = 1e3 / rate
        lat = d["latency_ms"]
        row = {
            "model": name, "fps_source": rate, "frames": n_frames,
            "processed": stats.frames_processed, "fps": stats.fps,
            "dropped": stats.frames_dropped, "dropped_percent": d["dropped_percent"],
            "dropped_by_cause": d["frames_dropped_by_cause"],
            "latency_p95_ms": lat["p95"], "latency_median_ms": lat["median"],
            "latency_p95_periods": (lat["p95"] or 0.0) / period,
            "queue_depth_max": d["queue_depth"]["max"], "queue_depth_mean": d["queue_depth"]["mean"],
            "stages_ms": d["stages_ms"], "host": probe,
        }
        row["ok"] = (row["dropped_percent"] <= 1.0 and row["latency_p95_periods"] <= 2.0
                     and row["fps"] >= 0.99 * rate)
        rows.append(row)
        by = ", ".join(f"{k} {v}" for k, v in row["dropped_by_cause"].items())
        print(f"  {name} @ {rate:g} fps: {row['fps']:.1f} FPS processed, {row['dropped_percent']:.1f} % "
              f"dropped ({by}), latency p95 {row['latency_p95_ms']:.1f} ms "
              f"({row['latency_p95_periods']:.2f} periods), queue depth max {row['queue_depth_max']}; "
              f"host: load {probe['load_avg'][0]}, core share {probe['core_share']}", flush=True)
    return rows


def _ms(st: dict[str, Any], k: str) -> str:
    return f"{st[k]['median']:.2f}/{st[k]['p95']:.2f}" if k in st else "-"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="length of the generated video (10)")
    ap.add_argument("--drift", type=float, default=0.0, help="also run a real-time source for N s")
    ap.add_argument("--video", help="use this video instead of a generated 960x544 one")
    ap.add_argument("--models", help="comma-separated model names (default: all available)")
    ap.add_argument("--json", help="save the figures here")
    ap.add_argument("--realtime", type=float, default=0.0,
                    help="also play every model from a real-time source at this frame rate")
    ap.add_argument("--rt-3d", type=float, default=30.0, help="... the 3D models at this rate (30)")
    ap.add_argument("--rt-frames", type=int, default=900, help="... for this many frames (900)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="decode-alone + loop pairs per model; the median pair by ratio is shown (3)")
    args = ap.parse_args()

    from fishmocap.synth import generate_fish_video

    probe = host_probe()
    print(f"host: {probe['cores']} cores, load average {probe['load_avg']}, a busy thread gets "
          f"{probe['core_share']:.2f} of a core (1.0 on a quiet machine)", flush=True)
    tmp = Path(tempfile.mkdtemp(prefix="fishmocap-bench-"))
    if args.video:
        video = Path(args.video)
    else:
        video = tmp / "synthetic_960x544.mp4"
        secs = max(args.seconds, args.drift + 1.0)
        print(f"generating a {secs:g} s 960x544 synthetic video ...", flush=True)
        generate_fish_video(video, width=960, height=544, fps=30.0, seconds=secs, seed=3)
    from fishmocap.io.sources import open_source

    with open_source(video) as src:
        print(f"video: {video.name} {src.width}x{src.height}, {src.frame_count} frames @ {src.fps:g} fps")
    print("building models ...", flush=True)
    models = build_models()
    if args.models:
        keep = {m.strip().lower() for m in args.models.split(",")}
        models = [m for m in models if m[0].lower() in keep]
    if not models:
        print("no model to run")
        return 1
    run_model(video, models[0][1], models[0][2], max_frames=30)  # warm-up: JIT, GL context

    rows: list[dict[str, Any]] = []
    for name, model, kw in models:
        pairs = []
        for _ in range(max(1, args.repeat)):
            dec_s, n_dec = decode_alone(video)  # the baseline, right beside this model's run
            stats, wall = run_model(video, model, kw)
            n = max(stats.frames_processed, 1)
            pairs.append(((wall / n) / (dec_s / max(n_dec, 1)), dec_s, n_dec, stats, wall))
        pairs.sort(key=lambda p: p[0])
        all_ratios = [round(p[0], 2) for p in pairs]
        _, dec_s, n_dec, stats, wall = pairs[len(pairs) // 2]  # the median pair by ratio
        n = max(stats.frames_processed, 1)
        d = stats.to_dict()
        rows.append({
            "model": name, "vertices": model.n_vertices, "triangles": model.n_triangles,
            "u_num": model.rest.u_num, "l_num": model.rest.l_num, "S": kw.get("harmonics", 5),
            "is_3d": model.is_3d, "renderer": stats.renderer, "triangles_drawn": stats.triangles_drawn,
            "frames": stats.frames_processed,
            "tracked": stats.frames_tracked, "stages_ms": d["stages_ms"],
            "e2e_ms": 1e3 * wall / n, "fps": n / wall, "decode_ms": 1e3 * dec_s / max(n_dec, 1),
            "ratio": (wall / n) / (dec_s / max(n_dec, 1)), "ratios_all_runs": all_ratios,
            "thread_cpu_ms": {k: 1e3 * v / n for k, v in stats.thread_cpu_s.items()},
        })
        cpu = ", ".join(f"{k} {1e3 * v / n:.2f}" for k, v in stats.thread_cpu_s.items())
        drawn = stats.triangles_drawn
        lod = f" (level of detail: {drawn} triangles drawn)" if drawn and drawn != model.n_triangles else ""
        print(f"  {name}: {n / wall:.1f} FPS; x decode per run {all_ratios}; CPU ms/frame: {cpu}{lod}",
              flush=True)

    print()
    print("Table II (ours), per frame: stage medians/p95 in ms; e2e = wall time per frame of the")
    print("whole threaded loop; decode = decode alone of the same video, measured just before;")
    print("each row is the median of --repeat such pairs (by ratio)")
    hdr = (f"{'model':<14}{'verts':>7}{'tris':>7}{'u':>3}{'l':>4}{'S':>3}{'bg sub':>12}{'filter':>12}"
           f"{'features':>12}{'retarget':>12}{'render':>12}{'total':>13}{'e2e':>7}{'FPS':>6}"
           f"{'decode':>8}{'×dec':>6}{'target':>7}")
    print(hdr)
    for r in rows:
        st = r["stages_ms"]
        target = 5.0 if r["is_3d"] else 4.0
        ok = "ok" if r["ratio"] <= target else "MISS"
        print(
            f"{r['model']:<14}{r['vertices']:>7}{r['triangles']:>7}{r['u_num']:>3}{r['l_num']:>4}"
            f"{r['S']:>3}{_ms(st, 'background'):>12}{_ms(st, 'filter'):>12}{_ms(st, 'features'):>12}"
            f"{_ms(st, 'retarget'):>12}{_ms(st, 'render'):>12}{_ms(st, 'total'):>13}"
            f"{r['e2e_ms']:>7.2f}{r['fps']:>6.1f}{r['decode_ms']:>8.2f}{r['ratio']:>6.2f}"
            f"{'≤' + str(int(target)) + ' ' + ok:>7}"
        )
    print("paper (C++, i5-6400, 960x544): bg 16.51, filter 10.03, features 8.10 ms; "
          "retarget/render/total ms:")
    for k, (v, t, rt, rd, tot) in PAPER["rows"].items():
        print(f"  {k:<13} {v:>5} verts {t:>5} tris  retarget {rt:5.2f}  render {rd:5.2f}  total {tot:5.2f}")

    result: dict[str, Any] = {"video": str(video), "rows": rows, "host": probe}
    if args.realtime > 0:
        print()
        print(f"real-time sources: pictures at {args.realtime:g} fps, 3D at {args.rt_3d:g} fps, "
              f"{args.rt_frames} frames each (targets: ≤ 1 % dropped, latency p95 ≤ 2 periods, "
              "≥ 0.99 × fps processed)")
        rt_rows = realtime_rows(models, args.realtime, args.rt_3d, args.rt_frames, tmp)
        afap = {r["model"]: r for r in rows}
        print(f"{'model':<14}{'fps':>5} | {'AFAP FPS':>8} | {'FPS':>6}{'dropped':>9}{'queue/src':>10}"
              f"{'lat p95':>8}{'periods':>8}{'q max':>6}  ok")
        for r in rt_rows:
            by = r["dropped_by_cause"]
            a = afap.get(r["model"])
            afap_fps = a["fps"] if a else float("nan")
            causes = f"{by.get('queue', 0)}/{by.get('source', 0)}"
            print(f"{r['model']:<14}{r['fps_source']:>5g} | {afap_fps:>8.1f} | "
                  f"{r['fps']:>6.1f}{r['dropped_percent']:>8.1f}%{causes:>10}"
                  f"{r['latency_p95_ms']:>8.1f}{r['latency_p95_periods']:>8.2f}{r['queue_depth_max']!s:>6}  "
                  f"{'ok' if r['ok'] else 'MISS'}")
        load = host_probe(0.2)["load_avg"]
        print(f"host now: load average {load} (figures on a shared host are pessimistic)")
        result["realtime"] = rt_rows
    if args.drift > 0:
        name, model, kw = models[0]
        with open_source(video) as src:
            n_frames = int(round(args.drift * src.fps))
        stats, wall = run_model(video, model, kw, realtime=True, max_frames=n_frames)
        d = stats.to_dict()
        lat = d["latency_ms"]
        period = 1e3 / stats.fps_source
        lag = np.asarray(stats.lag_frames)
        last_s = lag[-int(stats.fps_source):] if lag.size else lag
        print()
        print(f"real-time source, {name}, {args.drift:g} s at {stats.fps_source:g} FPS: "
              f"{stats.frames_processed} processed, {stats.frames_dropped} dropped, "
              f"{stats.frames_tracked} tracked")
        print(f"  latency arrival → rendered model: median {lat['median']:.1f} ms, p95 {lat['p95']:.1f} ms "
              f"(= {lat['median'] / period:.2f} / {lat['p95'] / period:.2f} frame periods; target ≤ 2)")
        print(f"  lag behind the source's clock: final {d['final_lag_frames']:.2f} frames, median of the "
              f"last second {np.median(last_s):.2f}, max of the last half "
              f"{d['max_lag_frames_last_half']:.2f} (target < 2 after {args.drift:g} s)")
        result["drift"] = {"seconds": args.drift, **{k: d[k] for k in (
            "frames_processed", "frames_dropped", "frames_tracked", "latency_ms", "lag_frames",
            "final_lag_frames", "max_lag_frames_last_half")},
            "lag_median_last_second": float(np.median(last_s)) if lag.size else None}
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
