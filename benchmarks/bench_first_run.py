"""Time to the first captured frame with an empty kernel cache (a fresh install's first run).

Generates a 960x544 synthetic video, then captures it in a fresh interpreter whose
``NUMBA_CACHE_DIR`` is an empty temporary folder, and prints the seconds from the start
of that interpreter to the first captured frame and to the end of the capture, and the
CPU seconds it and its warm-up's second process used (on a shared host the wall clock
also counts what others take; the CPU time much less); then the same with the cache it
just filled (every later run).

    python benchmarks/bench_first_run.py [--seconds 10]

To compare with an older revision, run the same file from a worktree of that revision
(``git worktree add /tmp/old REV``; ``PYTHONPATH=/tmp/old/src python benchmarks/bench_first_run.py``).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import sys, time
t0 = time.perf_counter()
from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.videocapture import capture_video
first = []
def on_frame(fr, res):
    if not first:
        first.append(time.perf_counter() - t0)
capture_video(sys.argv[1], CaptureParams(), progress=True, on_frame=on_frame)  # as the CLI: kernels compiled first
print(f"{first[0]:.1f} {time.perf_counter() - t0:.1f}")
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    from fishmocap.synth import generate_fish_video

    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "fish.mp4"
        generate_fish_video(video, width=960, height=544, seconds=args.seconds, seed=0, progress=False)
        cache = Path(tmp) / "numba-cache"
        cache.mkdir()
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
        print(f"host load (1, 5, 15 min): {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
        for label in ("empty cache (first run)", "filled cache (later runs)"):
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            out = subprocess.run(
                [sys.executable, "-c", CHILD, str(video)], env=env, capture_output=True, text=True, check=True
            ).stdout.split()
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime
            print(f"{label:28s} first captured frame after {out[0]} s, capture done after {out[1]} s "
                  f"(CPU {cpu:.1f} s)")


if __name__ == "__main__":
    main()
