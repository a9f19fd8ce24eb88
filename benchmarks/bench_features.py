"""Per-call time of extract_features (§IV A–D) for a few contour sizes, the working tree
against a git revision.

Run: ``python benchmarks/bench_features.py [--baseline REV] [--batches 9] [--repeat 100]``
(``REV`` defaults to ``HEAD``: the tree against its last commit). The last
table times the grey-frame cues (``image=``) on an analytic larva, contour only vs with it. The contour is
an analytic bent fish with a forked tail and two pectoral fins (the test fish of
tests/capture/test_features.py), sampled at different spacings. The paper reports 8.1 ms
per frame for this step (C++).

The baseline is the package of git revision ``REV`` (benchmarks/_baseline.py: extracted
once, imported as ``fishmocap_base``), e.g. ``--baseline 0b1c1ea~1`` for the numpy
implementation before the numba kernels. Baseline and tree run interleaved batch by batch
in one process, so a noisy shared machine slows both alike; the table shows the best and
the median batch, and the largest difference between their poses.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from _baseline import REPO, load_revision

sys.path.insert(0, str(REPO))  # the test fish and larva: tests.capture's builders
from fishmocap.capture.efd import efd_smooth  # noqa: E402
from fishmocap.capture.features import extract_features  # noqa: E402
from fishmocap.motion import POINT_NAMES  # noqa: E402
from tests.capture.test_features import make_fish  # noqa: E402
from tests.capture.test_larva_features import draw_larva  # noqa: E402


def _batches(fns: list, repeat: int, batches: int) -> list[list[float]]:
    """ms per call (process CPU time) of each function, one batch of each in turn."""
    for fn in fns:
        fn()  # warm-up (numba compile / cache load)
    out: list[list[float]] = [[] for _ in fns]
    for _ in range(batches):
        for i, fn in enumerate(fns):
            t0 = time.process_time()
            for _ in range(repeat):
                fn()
            out[i].append((time.process_time() - t0) / repeat * 1e3)
    return out


def _same(c: np.ndarray, base_extract) -> float:
    a, b = base_extract(c), extract_features(c)
    names = list(POINT_NAMES) + ["m_dir", "up_axis", "low_axis", "smooth_contour", "medial_axis"]
    return max(float(np.abs(getattr(a, n) - getattr(b, n)).max()) for n in names)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=9)
    ap.add_argument("--repeat", type=int, default=100)
    ap.add_argument("--baseline", metavar="REV", default="HEAD", help="git revision to time beside the tree")
    args = ap.parse_args()
    base_extract = load_revision(args.baseline, "capture.features").extract_features
    base_efd = load_revision(args.baseline, "capture.efd").efd_smooth
    print(f"baseline: {args.baseline}")
    print(
        "CPU time per call, ms (process_time; "
        f"{args.batches} interleaved batches of {args.repeat}: best / median)"
    )
    print(
        f"{'points':>7} {'extract base':>15} {'extract tree':>13} {'speed-up':>9}"
        f" {'efd base':>12} {'efd tree':>11} {'max |diff| px':>14}"
    )
    for step in (3.0, 1.6, 1.0, 0.5):
        c = make_fish(bend=1.2, angle=0.7, step=step).contour
        t_old, t_new, e_old, e_new = _batches(
            [
                lambda c=c: base_extract(c),
                lambda c=c: extract_features(c),
                lambda c=c: base_efd(c, harmonics=5),
                lambda c=c: efd_smooth(c, harmonics=5),
            ],
            args.repeat,
            args.batches,
        )

        def bm(t: list[float]) -> str:
            return f"{min(t):.3f}/{np.median(t):.3f}"

        print(
            f"{len(c):>7} {bm(t_old):>15} {bm(t_new):>13} {np.median(t_old) / np.median(t_new):>8.1f}x"
            f" {bm(e_old):>12} {bm(e_new):>11} {_same(c, base_extract):>14.1e}"
        )

    # The grey-frame cues (image=: end contrast, faint-tail trace, snout) on the analytic
    # larva of tests/capture/test_larva_features.py, contour only vs with its frame.
    print("\nwith the grey frame (image=), analytic larva, ms: contour only / with image / added")
    for bl in (56.0, 120.0):
        gray, c, _, _ = draw_larva(bl=bl, turn=1.5, dark=bl > 100)
        t_c, t_i = _batches(
            [lambda c=c: extract_features(c), lambda c=c, g=gray: extract_features(c, image=g)],
            args.repeat,
            args.batches,
        )
        print(
            f"  BL {bl:>5.0f} px, {len(c):>4} points: {np.median(t_c):.3f} / {np.median(t_i):.3f}"
            f" / +{np.median(t_i) - np.median(t_c):.3f}"
        )


if __name__ == "__main__":
    main()
