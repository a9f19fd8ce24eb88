"""Batch runs on Dask distributed: throughput, speed-up, memory per worker, kill + resume.

1. Generates ``--videos`` synthetic videos (``--seconds`` s at ``--size``) and runs
   ``fishmocap.batch.run_batch`` over them with 1 and with 2 local workers (a fresh
   results folder each): videos/min, frames/s and the speed-up (wall time, including
   the cluster's start-up).
2. Peak RSS of a worker (a fresh one-worker cluster each) for one 10 s and one 60 s
   video, and the motion file's size: memory should be flat in the video's length.
3. Starts ``fishmocap batch`` (1 worker) as a process, kills it with SIGKILL once some
   videos are done (the client, the scheduler and then its workers), counts what is
   done, runs it again and checks that every video is done and those finished before
   the kill were skipped, not redone.

    python benchmarks/bench_batch.py --videos 8 --seconds 6 --size 320x240
"""

from __future__ import annotations

import argparse
import csv
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fishmocap.batch import BatchOptions, run_batch
from fishmocap.synth import generate_fish_video


def _rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.open()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--videos", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--kinematics", action="store_true", help="also write each video's kinematics report")
    ap.add_argument("--memory-seconds", type=float, nargs=2, default=[10.0, 60.0])
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--skip-kill", action="store_true")
    a = ap.parse_args(argv)
    w, h = (int(v) for v in a.size.split("x"))
    opts = BatchOptions(kinematics=a.kinematics)
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        root = Path(tmp)
        vids = root / "videos"
        vids.mkdir()
        t0 = time.perf_counter()
        for i in range(a.videos):
            generate_fish_video(
                vids / f"fish{i:02d}.mp4", width=w, height=h, fps=a.fps, seconds=a.seconds, seed=i
            )
        print(
            f"generated {a.videos} videos of {a.seconds:g} s at {w}x{h} in {time.perf_counter() - t0:.1f} s"
        )
        frames = a.videos * round(a.seconds * a.fps)

        # 1. throughput with 1 and 2 workers
        print(
            f"\n{'workers':>7} {'wall s':>7} {'videos/min':>10} {'frames/s':>9} {'speed-up':>8} {'peak RSS/worker MB':>18}"
        )
        base = None
        for n in (1, 2):
            t0 = time.perf_counter()
            rep = run_batch(str(vids / "*.mp4"), root / f"results-{n}", opts, workers=n, progress=False)
            dt = time.perf_counter() - t0
            assert rep.ok, rep.text()
            base = base or dt
            rss = max(r.worker_peak_rss_mb for r in rep.results)
            print(
                f"{n:>7} {dt:>7.1f} {60 * a.videos / dt:>10.2f} {frames / dt:>9.1f} {base / dt:>8.2f} {rss:>18.0f}"
            )

        # 2. memory per worker against the video's length
        if not a.skip_memory:
            print(
                f"\n{'video s':>7} {'frames':>6} {'peak RSS MB':>11} {'motion file MB':>14} {'capture s':>9}"
            )
            for sec in a.memory_seconds:
                mv = root / f"long{int(sec)}"
                mv.mkdir()
                generate_fish_video(
                    mv / f"long{int(sec)}.mp4", width=w, height=h, fps=a.fps, seconds=sec, seed=99
                )
                rep = run_batch(str(mv / "*.mp4"), root / f"mem-{int(sec)}", workers=1, progress=False)
                r = rep.results[0]
                assert r.status == "done", r
                size = (root / f"mem-{int(sec)}" / r.name / "fish.motion.json").stat().st_size / 2**20
                print(
                    f"{sec:>7g} {r.frames:>6} {r.worker_peak_rss_mb:>11.0f} {size:>14.2f} {r.seconds:>9.1f}"
                )

        # 3. killed in the middle, then resumed
        if not a.skip_kill:
            out = root / "results-kill"
            cmd = [sys.executable, "-m", "fishmocap", "batch", str(vids / "*.mp4"), "-o", str(out), "--workers", "1",
                   "--no-progress"]  # fmt: skip
            proc = subprocess.Popen(
                cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
            )
            want = max(1, a.videos // 3)
            deadline = time.monotonic() + 600
            while time.monotonic() < deadline and len(list(out.glob("*/done.json"))) < want:
                time.sleep(0.2)
            os.kill(proc.pid, signal.SIGKILL)  # the client and the scheduler (one process)
            proc.wait()
            time.sleep(1.0)
            try:  # its worker processes, if any outlived it (same session, started here)
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            done_before = {p.parent.name: p.parent.joinpath("fish.motion.json").stat().st_mtime_ns
                           for p in out.glob("*/done.json")}  # fmt: skip
            partial = len(list(out.glob(".*.partial-*")))
            t0 = time.perf_counter()
            rep = run_batch(str(vids / "*.mp4"), out, opts, workers=1, progress=False)
            dt = time.perf_counter() - t0
            status = {r.name: r.status for r in rep.results}
            kept = all(
                status[n] == "skipped" and (out / n / "fish.motion.json").stat().st_mtime_ns == m
                for n, m in done_before.items()
            )
            all_done = all(s in ("done", "skipped") for s in status.values()) and len(status) == a.videos
            print(
                f"\nkilled after {len(done_before)}/{a.videos} videos done ({partial} in flight, staging left); "
                f"resumed in {dt:.1f} s: {sum(s == 'done' for s in status.values())} done now, "
                f"{sum(s == 'skipped' for s in status.values())} skipped; all done: {all_done}; "
                f"done ones untouched: {kept}; no staging left: {not list(out.glob('.*.partial-*'))}"
            )
            if not (all_done and kept):
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
