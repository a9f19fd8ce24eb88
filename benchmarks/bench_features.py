"""Per-call time of extract_features (§IV A–D) for a few contour sizes.

Run: ``python benchmarks/bench_features.py``. The contour is an analytic bent fish with a
forked tail and two pectoral fins (the test fish of tests/capture/test_features.py),
sampled at different spacings. The paper reports 8.1 ms per frame for this step.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "capture"))
from test_features import make_fish  # noqa: E402

from fishmocap.capture.efd import efd_smooth  # noqa: E402
from fishmocap.capture.features import extract_features  # noqa: E402


def _time(fn, repeat: int) -> float:
    """Best of 5 batches, in ms of this process's CPU time (the machine may be shared)."""
    fn()  # warm-up (numba compile / cache load)
    best = np.inf
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(repeat):
            fn()
        best = min(best, (time.process_time() - t0) / repeat)
    return best * 1e3


def main() -> None:
    print("CPU time per call (process_time, best of 5 batches of 100)")
    print(f"{'points':>7} {'extract_features ms':>20} {'efd_smooth ms':>14}")
    for step in (3.0, 1.6, 1.0, 0.5):
        c = make_fish(bend=1.2, angle=0.7, step=step).contour
        t_all = _time(lambda c=c: extract_features(c), 100)
        t_efd = _time(lambda c=c: efd_smooth(c, harmonics=5), 100)
        print(f"{len(c):>7} {t_all:>20.3f} {t_efd:>14.3f}")


if __name__ == "__main__":
    main()
