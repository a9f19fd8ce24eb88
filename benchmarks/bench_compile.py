"""What a fresh install compiles before its first captured frame, in CPU seconds per kernel.

Runs the capture's warm-up (``fishmocap._jit._warm_capture``, one process, no second
one) in a fresh interpreter with an empty ``NUMBA_CACHE_DIR``, and records every numba
compilation with its thread CPU time (``time.thread_time``: on a shared host, what other
processes take is not counted), exclusive of the functions it compiles on the way. Prints
the total, the total per module and the most expensive functions with how many type
signatures each was compiled for.

    python benchmarks/bench_compile.py [--top 25]

To compare with an older revision, run it with that revision's package on the path
(``git archive REV src | tar -x -C /tmp/old``; ``PYTHONPATH=/tmp/old/src python
benchmarks/bench_compile.py``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import collections, sys, time
from numba.core import event

class Recorder(event.Listener):
    def __init__(self):
        self.stack, self.cpu, self.sigs = [], collections.defaultdict(float), collections.Counter()
    def on_start(self, ev):
        f = ev.data["dispatcher"].py_func
        self.stack.append([f"{f.__module__.split('.')[-1]}.{f.__qualname__}", time.thread_time(), 0.0])
    def on_end(self, ev):
        name, t0, inner = self.stack.pop()
        d = time.thread_time() - t0
        self.cpu[name] += d - inner
        self.sigs[name] += 1
        if self.stack:
            self.stack[-1][2] += d

rec = Recorder()
event.register("numba:compile", rec)
from fishmocap._jit import _warm_capture
from fishmocap.capture.pipeline import CaptureParams
t0 = time.perf_counter()
_warm_capture(CaptureParams(), parallel=False)
wall = time.perf_counter() - t0
total = sum(rec.cpu.values())
print(f"compile CPU {total:.1f} s ({len(rec.cpu)} functions, {sum(rec.sigs.values())} compilations); "
      f"warm-up wall {wall:.1f} s")
mods = collections.defaultdict(float)
for k, v in rec.cpu.items():
    mods[k.split(".")[0]] += v
print("per module: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(mods.items(), key=lambda x: -x[1])))
for k, v in sorted(rec.cpu.items(), key=lambda x: -x[1])[: int(sys.argv[1])]:
    print(f"{v:7.2f} s  x{rec.sigs[k]}  {k}")
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=25, help="functions listed")
    args = ap.parse_args()
    print(f"host load (1, 5, 15 min): {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        subprocess.run([sys.executable, "-c", CHILD, str(args.top)], env=env, check=True)


if __name__ == "__main__":
    main()
