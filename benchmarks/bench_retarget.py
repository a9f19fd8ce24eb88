"""Retargeting speed: ms per frame of Retargeter.retarget_pose (Alg. 2 + Alg. 3 + §V C).

Meshes of about 1 k, 3 k and 6 k vertices (analytic fish, CDT), each MLS kind; also the
one-off set-up cost (the rest-pose precomputation) and retarget_motion's per-output-frame
cost with interpolation and Kalman filtering. Paper, Table II: 1.13–1.48 ms for 2.4–3 k
vertices, 8.16 ms for the 6 k-vertex whale (i5-6400).

    python benchmarks/bench_retarget.py [--repeat 300]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for tests.retarget._fish

from fishmocap.model import compute_skeleton  # noqa: E402
from fishmocap.retarget.twolevel import Retargeter, retarget_motion  # noqa: E402
from tests.retarget._fish import fish_model, swim_motion, swim_pose  # noqa: E402


def _best_ms(fn, repeat: int) -> tuple[float, float]:
    """Median and best of ``repeat`` calls, ms (median is robust on a shared machine)."""
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts)), 1e3 * float(np.min(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=300)
    args = ap.parse_args()
    poses = [swim_pose(t, amp=0.15) for t in np.linspace(0, 1, 16)]
    init_len = compute_skeleton(poses[0]).body_len
    print(
        f"{'target V':>8} {'V':>6} {'T':>6} {'kind':>10} {'setup ms':>9} "
        f"{'pose ms (median)':>17} {'best':>6}"
    )
    for n in (1000, 3000, 6000):
        model = fish_model(n_vertices=n)
        for kind in ("rigid", "similarity", "affine"):
            t0 = time.perf_counter()
            rt = Retargeter(model, deform=kind, init_len=init_len)  # type: ignore[arg-type]
            setup = 1e3 * (time.perf_counter() - t0)
            it = iter(range(10**9))
            med, best = _best_ms(
                lambda rt=rt, it=it: rt.retarget_pose(poses[next(it) % 16]), args.repeat
            )
            print(
                f"{n:>8} {model.n_vertices:>6} {model.n_triangles:>6} {kind:>10} "
                f"{setup:>9.1f} {med:>17.3f} {best:>6.3f}"
            )
    model = fish_model(n_vertices=3000)
    motion = swim_motion(100, amp=0.15)
    t0 = time.perf_counter()
    anim = retarget_motion(motion, model, interp=5, smooth="kalman", progress=False)
    dt = 1e3 * (time.perf_counter() - t0)
    print(
        f"retarget_motion: {len(motion.frames)} source frames → {anim.n_frames} output frames, "
        f"V={model.n_vertices}: {dt:.0f} ms total, {dt / anim.n_frames:.3f} ms per output frame"
    )


if __name__ == "__main__":
    main()
