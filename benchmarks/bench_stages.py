"""CPU time of each capture stage on decoded frames, the tree beside a git revision.

The frames of a video are decoded once into memory; then a :class:`CaptureSession` of
the working tree and one of ``--baseline REV`` (benchmarks/_baseline.py) each process
all of them in this thread, one after the other, ``--repeat`` times. Each stage is timed
in thread CPU time (``time.thread_time``: what another process on a shared host takes
from the wall clock is not counted): ``prepare`` (grey and colour images at processing
scale, in capture_video the reader thread's), ``segment`` (background subtraction and
the filter stage: the capture thread's), ``finish`` (feature extraction: the features
thread's). The table gives the median over repeats of each stage's mean, ms a frame,
and the tree's time over the revision's.

    python benchmarks/bench_stages.py --baseline HEAD
    python benchmarks/bench_stages.py --baseline d795255 --seconds 10 --repeat 5
    python benchmarks/bench_stages.py --baseline HEAD --video ../shared/data/video/trout.avi --scale 0.5
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path
from types import ModuleType

from _baseline import load_revision

from fishmocap.capture import pipeline
from fishmocap.io.sources import open_source


def stage_times(pl: ModuleType, frames: list, seed: list, size: tuple[int, int], scale: float) -> dict:
    """One capture of ``frames`` with ``pl`` (a capture.pipeline module): mean ms a frame."""
    session = pl.CaptureSession(*size, pl.CaptureParams(scale=scale), seed_frames=seed)
    tot = {"prepare": 0.0, "segment": 0.0, "finish": 0.0}
    tracked = 0
    for i, im in enumerate(frames):
        t0 = time.thread_time()
        prep = session.prepare(im)
        t1 = time.thread_time()
        seg = session.segment(im, i, prep)
        t2 = time.thread_time()
        res = session.finish(seg)
        t3 = time.thread_time()
        tot["prepare"] += t1 - t0
        tot["segment"] += t2 - t1
        tot["finish"] += t3 - t2
        tracked += res.pose is not None
    out = {k: 1e3 * v / len(frames) for k, v in tot.items()}
    out["all"] = out["prepare"] + out["segment"] + out["finish"]
    out["tracked"] = tracked
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", metavar="REV", required=True)
    ap.add_argument("--video", help="a clip instead of the synthetic 960x544 video")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    base = load_revision(args.baseline, "capture.pipeline")
    tmp = tempfile.TemporaryDirectory()
    path = args.video
    if path is None:
        from fishmocap.synth import generate_fish_video

        path = str(Path(tmp.name) / "synth.mp4")
        generate_fish_video(path, width=960, height=544, seconds=args.seconds, seed=2, progress=False)
    with open_source(path) as src:
        size = (src.width, src.height)
        seed = src.sample_frames(15)
        frames = [fr.image for fr in src]
    print(f"{path}: {len(frames)} frames {size[0]}x{size[1]}, scale {args.scale}")
    print(f"host load (1, 5, 15 min): {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    runs: dict[str, list[dict]] = {"tree": [], args.baseline: []}
    for pl in (pipeline, base):  # warm-up: kernels compiled or loaded
        stage_times(pl, frames[:20], seed, size, args.scale)
    for _ in range(max(1, args.repeat)):
        runs["tree"].append(stage_times(pipeline, frames, seed, size, args.scale))
        runs[args.baseline].append(stage_times(base, frames, seed, size, args.scale))
    keys = ("prepare", "segment", "finish", "all")
    print(f"{'':12s}" + "".join(f"{k:>9s}" for k in keys) + "  tracked  (thread CPU ms a frame, median)")
    med = {name: {k: statistics.median(r[k] for r in rs) for k in keys} for name, rs in runs.items()}
    for name, rs in runs.items():
        print(f"{name:12s}" + "".join(f"{med[name][k]:9.3f}" for k in keys) + f"  {rs[0]['tracked']}")
    t, b = med["tree"], med[args.baseline]
    print(f"{'tree / base':12s}" + "".join(f"{t[k] / b[k]:9.3f}" if b[k] else f"{'':9s}" for k in keys))
    print(f"host load at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    tmp.cleanup()


if __name__ == "__main__":
    main()
