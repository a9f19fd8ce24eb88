"""Capture accuracy on synthetic top-view videos with exact ground truth.

For each seed a 960x544 clip is generated (``fishmocap.synth``), captured with every
background method the pipeline offers, and scored in body lengths (BL) after a one-second
warm-up. The table shows each target of ``fishmocap.synth.score.THRESHOLDS``; a ``*``
marks a miss.

Examples
--------
    python benchmarks/accuracy_capture.py                       # seeds 0 1 2, 10 s, all methods
    python benchmarks/accuracy_capture.py --seeds 0 --seconds 4 --backgrounds median knn
    python benchmarks/accuracy_capture.py --json scores.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from fishmocap.synth import generate_fish_video
from fishmocap.synth.score import THRESHOLDS, CaptureScore, score_capture

COLUMNS = (
    ("tracked_fraction", "track%", 100.0, "{:6.1f}"),
    ("head_median", "head50", 100.0, "{:6.2f}"),
    ("head_p95", "head95", 100.0, "{:6.2f}"),
    ("tail_median", "tail50", 100.0, "{:6.2f}"),
    ("tail_p95", "tail95", 100.0, "{:6.2f}"),
    ("head_tail_swaps", "HTswp", 1.0, "{:5d}"),
    ("axis_mean", "axis", 100.0, "{:5.2f}"),
    ("fin_median", "fin50", 100.0, "{:5.2f}"),
    ("fin_swaps", "LRswp", 1.0, "{:5d}"),
    ("m_dir_median_deg", "mdir°", 1.0, "{:5.2f}"),
    ("junction_median", "jun50", 100.0, "{:5.2f}"),
    ("center_median", "cen50", 100.0, "{:5.2f}"),
)


def _cell(fmt: str, v: float) -> str:
    return fmt.format(int(v)) if fmt.endswith("d}") else fmt.format(v)


def _row(seed: int, method: str, s: CaptureScore, fps: float) -> str:
    limits = {n: (op, lim) for n, op, lim in THRESHOLDS}
    cells = []
    for name, _, k, fmt in COLUMNS:
        v = getattr(s, name)
        cell = _cell(fmt, v * k)
        if name in limits:
            op, lim = limits[name]
            miss = not (v >= lim if op == ">=" else v <= lim)
            cell += "*" if miss else " "
        else:
            cell += " "
        cells.append(cell)
    return f"{seed:4d} {method:>7s} " + " ".join(cells) + f" {fps:6.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--size", default="960x544", help="WIDTHxHEIGHT (default 960x544)")
    ap.add_argument("--backgrounds", nargs="+", default=None, help="default: every method")
    ap.add_argument("--warmup", type=float, default=1.0, help="seconds not scored")
    ap.add_argument("--json", type=Path, default=None, help="also write the scores here")
    ap.add_argument("--keep", type=Path, default=None, help="keep the videos in this folder")
    args = ap.parse_args(argv)

    from fishmocap.capture.background import BACKGROUND_METHODS
    from fishmocap.capture.pipeline import CaptureParams, capture_video

    width, height = (int(v) for v in args.size.lower().split("x"))
    methods = args.backgrounds or list(BACKGROUND_METHODS)
    unknown = [m for m in methods if m not in BACKGROUND_METHODS]
    if unknown:
        print(f"error: unknown background {unknown}; expected {list(BACKGROUND_METHODS)}")
        return 2
    print(
        f"capture accuracy, {width}x{height}, {args.seconds:g} s per seed, first "
        f"{args.warmup:g} s skipped; lengths in % BL, * = misses its target"
    )
    print("targets: " + ", ".join(f"{n} {op} {lim:g}" for n, op, lim in THRESHOLDS))
    heads = [f"{h:>{len(_cell(f, 0))}s} " for _, h, _, f in COLUMNS]
    print("seed  method " + " ".join(heads) + "    fps")
    results = []
    misses = 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for seed in args.seeds:
            video = generate_fish_video(
                folder / f"synthetic-seed{seed}.mp4",
                width=width,
                height=height,
                seconds=args.seconds,
                seed=seed,
            )
            for method in methods:
                t0 = time.perf_counter()
                motion = capture_video(
                    str(video.path), CaptureParams(background=method), progress=False
                )
                fps = len(motion.frames) / (time.perf_counter() - t0)
                s = score_capture(
                    motion, video.truth, body_length=video.body_length, skip_seconds=args.warmup
                )
                misses += bool(s.failures())
                print(_row(seed, method, s, fps), flush=True)
                results.append(
                    {"seed": seed, "background": method, "capture_fps": fps, **s.to_dict()}
                )
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    print(f"{misses} of {len(results)} runs miss at least one target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
