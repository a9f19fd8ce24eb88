"""Decode speed of PyAV vs ``cv2.VideoCapture`` at 960x544, frames delivered as RGB uint8.

Why: ``io/sources.py`` had to pick one decoder for video files. This measures both on
the same H.264 clip (generated here, so the benchmark runs anywhere) and, when the
shared material is present, on ``tracktor-faststart-overlay.mp4`` (960x540).

Run:  python benchmarks/bench_decode.py [--frames 300] [--repeat 3]
"""

from __future__ import annotations

import argparse
import fractions
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import av
import cv2
import numpy as np

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "video"


def make_clip(path: Path, *, n: int, width: int = 960, height: int = 544, fps: int = 30) -> None:
    """An H.264 clip with moving texture (so the encoder cannot cheat with skip blocks)."""
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (height * 2, width * 2, 3), dtype=np.uint8)
    base = cv2.GaussianBlur(base, (0, 0), 3)
    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=fractions.Fraction(fps))
        s.width, s.height, s.pix_fmt = width, height, "yuv420p"
        s.options = {"crf": "23", "preset": "veryfast"}
        for i in range(n):
            y, x = (3 * i) % height, (5 * i) % width
            img = np.ascontiguousarray(base[y : y + height, x : x + width])
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(p)
        for p in s.encode():
            out.mux(p)


def decode_pyav(path: Path, *, threads: bool = True) -> int:
    n = 0
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        if threads:
            s.thread_type = "AUTO"
        for frame in c.decode(s):
            img = frame.to_ndarray(format="rgb24")
            n += img.shape[0] > 0
    return n


def decode_cv2(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            img = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            n += img.shape[0] > 0
    finally:
        cap.release()
    return n


def best_fps(fn: Callable[[Path], int], path: Path, repeat: int) -> tuple[float, int]:
    best, n = float("inf"), 0
    for _ in range(repeat):
        t = time.perf_counter()
        n = fn(path)
        best = min(best, time.perf_counter() - t)
    return n / best, n


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    clips: list[tuple[str, Path]] = []
    with tempfile.TemporaryDirectory() as tmp:
        gen = Path(tmp) / "bench_960x544.mp4"
        make_clip(gen, n=args.frames)
        clips.append(("generated 960x544 H.264", gen))
        real = SHARED / "tracktor-faststart-overlay.mp4"
        if real.exists():
            clips.append(("tracktor 960x540 H.264", real))
        for name, path in clips:
            print(name)
            for label, fn in (
                ("PyAV, threaded", lambda p: decode_pyav(p, threads=True)),
                ("PyAV, 1 thread", lambda p: decode_pyav(p, threads=False)),
                ("cv2.VideoCapture", decode_cv2),
            ):
                fps, n = best_fps(fn, path, args.repeat)
                print(f"  {label:18s} {fps:7.1f} frames/s  ({n} frames, best of {args.repeat})")


if __name__ == "__main__":
    main()
