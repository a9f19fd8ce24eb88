"""Capture speed per stage (paper Table II) and accuracy, per background method.

At 960x544 (the paper's processing size) on a synthetic video with exact truth
(``fishmocap.synth``), or on a real clip. Decode alone and every capture run are measured
side by side in one process, so the ratio "whole capture / decode alone" compares like
with like (target: <= 2.5x). Each method runs ``--repeat`` times, each run right after a
decode-alone pass; the table gives the median run and the median of the per-pair ratios
(on a shared machine one noisy pass then moves neither).

    python benchmarks/bench_capture.py                      # synthetic, 5 s, every method
    python benchmarks/bench_capture.py --seconds 3 --methods median,vibe
    python benchmarks/bench_capture.py --video ../shared/data/video/trout.avi --scale 0.5
    python benchmarks/bench_capture.py --seconds 30 --methods median --gop 250
    python benchmarks/bench_capture.py --seconds 10 --methods median --gop 250 --baseline d795255

``--baseline REV`` also captures every file with the package of git revision REV
(benchmarks/_baseline.py) in each repeat, right after the working tree's run and its
decode-alone pass, and prints its row below the working tree's: the speed-up side by side.

``--gop N`` also runs every method on the same frames re-encoded with a keyframe every N
frames (250: x264's default, what ffmpeg writes unless told otherwise; the generator
writes one a second), side by side in the same table: such a file cannot be seeded from
keyframes, and is seeded from the frames decoded at its start (capture.pipeline,
``SEED_BUFFER_BYTES``) instead of an extra decoding pass.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from fishmocap.capture.background import BACKGROUND_METHODS
from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.sources import open_source
from fishmocap.io.videocapture import capture_video

pipeline = SimpleNamespace(CaptureParams=CaptureParams, capture_video=capture_video)


def decode_alone(path: str) -> tuple[float, int]:
    t0 = time.perf_counter()
    n = 0
    with open_source(path) as src:
        for _ in src:
            n += 1
    return time.perf_counter() - t0, n


def reencode(src: str, dst: str, gop: int) -> str:
    """The same frames, H.264 crf 18 as the generator writes them, a keyframe every ``gop``."""
    import av

    with av.open(src) as inp, av.open(dst, mode="w", format="mp4") as out:
        s_in = inp.streams.video[0]
        st = out.add_stream("libx264", rate=s_in.average_rate)
        st.width, st.height, st.pix_fmt = s_in.width, s_in.height, "yuv420p"
        st.options = {"crf": "18", "preset": "fast"}
        st.codec_context.gop_size = int(gop)
        st.thread_type = "FRAME"
        for frame in inp.decode(s_in):
            image = av.VideoFrame.from_ndarray(frame.to_ndarray(format="rgb24"), format="rgb24")
            for packet in st.encode(image):
                out.mux(packet)
        for packet in st.encode(None):
            out.mux(packet)
    return dst


def keyframes(path: str) -> int:
    import av

    with av.open(path) as c:
        return sum(p.is_keyframe for p in c.demux(c.streams.video[0]) if p.size)


def run(path: str, method: str, scale: float, truth=None, shadow: bool = False, pl=None) -> dict:
    stages: dict[str, list[float]] = defaultdict(list)

    def on_frame(frame, res) -> None:
        for k, v in res.timings.items():
            stages[k].append(v)

    pl = pl or pipeline
    t0 = time.perf_counter()
    motion = pl.capture_video(
        path, pl.CaptureParams(background=method, scale=scale, shadow=shadow), progress=False,
        on_frame=on_frame,
    )
    wall = time.perf_counter() - t0
    out = {
        "wall": wall,
        "tracked": motion.tracked_fraction,
        **{k: statistics.mean(v) for k, v in stages.items()},
    }
    if truth is not None:
        bl = float(np.linalg.norm(truth.frames[0].pose.head - truth.frames[0].pose.tail))
        err = defaultdict(list)
        for f, t in zip(motion.frames, truth.frames, strict=False):
            if f.pose is None:
                continue
            for name in ("center", "head", "tail"):
                err[name].append(np.linalg.norm(getattr(f.pose, name) - getattr(t.pose, name)) / bl)
        for name, e in err.items():
            out[f"{name}_err"] = float(np.median(e)) * 100  # % of body length
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--video", help="a real clip instead of the synthetic video")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--methods", default=",".join(BACKGROUND_METHODS))
    ap.add_argument("--repeat", type=int, default=3, help="decode + capture pairs per method (median)")
    ap.add_argument("--shadow", action="store_true", help="also turn on the shadow split")
    ap.add_argument("--no-fish-shadow", action="store_true", help="synthetic video without a shadow")
    ap.add_argument("--gop", type=int, default=0,
                    help="also the same frames with a keyframe every GOP frames (250: x264's default)")
    ap.add_argument("--baseline", metavar="REV", help="also time the capture of git revision REV")
    args = ap.parse_args()
    base = None
    if args.baseline:
        from _baseline import load_capture

        base = load_capture(args.baseline)

    tmp = tempfile.TemporaryDirectory()
    truth = None
    if args.video:
        path = args.video
    else:
        from fishmocap.synth import generate_fish_video

        path = str(Path(tmp.name) / "synth.mp4")
        video = generate_fish_video(
            path, width=960, height=544, seconds=args.seconds, seed=2, shadow=not args.no_fish_shadow
        )
        truth = video.truth
    files = [("", path)]
    if args.gop > 0:
        files.append((f"gop{args.gop}", reencode(path, str(Path(tmp.name) / f"gop{args.gop}.mp4"), args.gop)))
    for m in args.methods.split(","):  # warm-up: each method's numba kernels compiled
        run(path, m, args.scale)  # (or loaded from the cache), the file in the OS cache
        if base is not None:
            run(path, m, args.scale, pl=base)
    for _tag, f in files:
        dec, n = decode_alone(f)
        print(f"{f}: {n} frames, {keyframes(f)} keyframes; decode alone {1e3 * dec / n:.2f} ms/frame")
    print(f"host load (1, 5, 15 min): {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print("stage columns: ms per frame (mean); wall and x decode: the median of --repeat pairs")
    head = (
        f"{'method':14s} {'bg ms':>6s} {'filter':>6s} {'feat':>6s} {'total':>6s} "
        f"{'wall ms':>7s} {'x decode':>8s} {'tracked':>7s}"
    )
    if truth is not None:
        head += "  err % BL: centre head tail"
    print(head)
    pls = [("", pipeline)] + ([(f"@{args.baseline}", base)] if base is not None else [])
    for m, (tag, path) in ((m, f) for m in args.methods.split(",") for f in files):
        pairs: dict[str, list] = {name: [] for name, _ in pls}
        for _ in range(max(1, args.repeat)):
            for name, pl in pls:
                dec, _ = decode_alone(path)  # decode measured again right before each run
                pairs[name].append((dec, run(path, m, args.scale, truth, args.shadow, pl=pl)))
        for name, _ in pls:
            ps = sorted(pairs[name], key=lambda p: p[1]["wall"] / p[0])
            dec, r = ps[len(ps) // 2]  # the median pair by ratio
            ratios = " ".join(f"{p[1]['wall'] / p[0]:.2f}" for p in ps)
            line = (
                f"{(m + ' ' + tag + ' ' + name).strip():14s} {r['background']:6.2f} {r['filter']:6.2f} "
                f"{r['features']:6.2f} {r['total']:6.2f} {1e3 * r['wall'] / n:7.2f} {r['wall'] / dec:8.2f} "
                f"{r['tracked']:7.2f}"
            )
            if truth is not None:
                line += f"  {r['center_err']:.2f} {r['head_err']:.2f} {r['tail_err']:.2f}"
            line += f"   (decode {1e3 * dec / n:.2f} ms/frame; ratios of all pairs: {ratios})"
            print(line, flush=True)
    print(f"host load at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    tmp.cleanup()


if __name__ == "__main__":
    main()
