"""Memory and size against the recording's length (issue 16): capture, motion file, editor.

* **capture peak RSS** of ``fishmocap capture`` (a fresh process each) on generated
  videos of 20 s, 3 min and 10 min: the poses stream to the motion file, so the peak
  should be flat (target: within 10 %). Small frames (``--size``, default 160x96) keep
  the 10-minute run to a few minutes.
* **motion file bytes per minute** at 960x544 (a 20 s clip, scaled): plain and compact
  (``contour_chain``, the default above a minute of frames), and gzip'd.
* **editor edit latency**: ``POST /api/edits`` through HTTP with 10 and with 1,000 edits
  in the project (target: within 2x), median of ``--repeat`` edits.

    python benchmarks/bench_memory.py [--size 160x96] [--lengths 20,180,600] [--json out.json]
"""

from __future__ import annotations

import argparse
import http.client
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

# VmHWM (this process image's peak RSS), not ru_maxrss: Linux carries ru_maxrss over
# fork and exec, so a child would report its parent's peak when that was larger
_PEAK = """
import re, sys
from fishmocap.cli import main
rc = main(sys.argv[1:])
hwm = re.search(r"VmHWM:\\s*(\\d+) kB", open("/proc/self/status").read()).group(1)
print("PEAK_KB", hwm, flush=True)
sys.exit(rc)
"""


def capture_peak_mb(video: Path, out: Path) -> tuple[float, float]:
    """Peak RSS (MB) and wall time (s) of ``fishmocap capture video -o out`` in a new process."""
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-c", _PEAK, "capture", str(video), "-o", str(out), "--no-progress"],
        capture_output=True,
        text=True,
        check=True,
    )
    kb = next(int(line.split()[1]) for line in r.stdout.splitlines() if line.startswith("PEAK_KB"))
    return kb / 1024, time.perf_counter() - t0


def bench_capture(tmp: Path, size: tuple[int, int], lengths: list[float]) -> list[dict]:
    from fishmocap.synth import generate_fish_video

    rows = []
    for seconds in lengths:
        video = tmp / f"fish_{int(seconds)}s.mp4"
        generate_fish_video(video, width=size[0], height=size[1], fps=30.0, seconds=seconds, seed=5)
        out = tmp / f"fish_{int(seconds)}s.motion.json"
        peak, wall = capture_peak_mb(video, out)
        rows.append(
            {
                "seconds": seconds,
                "peak_mb": round(peak, 1),
                "wall_s": round(wall, 1),
                "motion_bytes": out.stat().st_size,
            }
        )
        print(
            f"capture {seconds:>5.0f} s at {size[0]}x{size[1]}: peak RSS {peak:7.1f} MB "
            f"({wall:5.1f} s, motion file {out.stat().st_size / 1e6:.2f} MB)",
            flush=True,
        )
        video.unlink()
    base = rows[0]["peak_mb"]
    worst = max(r["peak_mb"] for r in rows)
    print(f"  peak RSS: longest / shortest = {worst / base:.3f} (target <= 1.10)")
    return rows


def bench_motion_size(tmp: Path, seconds: float = 20.0) -> dict:
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.synth import generate_fish_video
    from fishmocap.workflows import capture_to_files

    video = tmp / "big.mp4"
    generate_fish_video(video, width=960, height=544, fps=30.0, seconds=seconds, seed=5)
    per_min = {}
    for label, name, compact in [
        ("plain", "p.motion.json", False),
        ("compact", "c.motion.json", True),
        ("compact+gzip", "c.motion.json.gz", True),
    ]:
        capture_to_files(video, CaptureParams(), tmp / name, progress=False, compact=compact)
        per_min[label] = (tmp / name).stat().st_size * 60.0 / seconds
        print(f"motion file at 960x544, {label:<13}: {per_min[label] / 1e6:6.2f} MB per minute", flush=True)
    return per_min


def bench_edits(tmp: Path, repeat: int) -> dict:
    from PIL import Image

    from fishmocap.io.modelfile import save_model
    from fishmocap.io.motionfile import save_motion
    from fishmocap.synth import generate_fish_video, render_fish_picture
    from fishmocap.target.build import build_model
    from fishmocap.web.server import make_server

    root = tmp / "project"
    root.mkdir()
    synth = generate_fish_video(root / "fish.mp4", width=320, height=240, fps=15.0, seconds=2.0, seed=3)
    save_motion(synth.truth, root / "fish.motion.json")
    picture, _ = render_fish_picture(size=256, seed=1)
    Image.fromarray(picture).save(tmp / "carp.png")
    save_model(build_model(tmp / "carp.png", progress=False), root / "carp.fishmodel")
    srv = make_server(root)
    t = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    t.start()
    names = ["head", "tail", "l_fin", "r_fin", "jun_tl", "jun_tr", "jun_bl", "jun_br"]
    conn = http.client.HTTPConnection(*srv.server_address[:2], timeout=60)
    hdrs = {"Content-Type": "application/json", "X-Fishmocap-Token": srv.token}
    counter = [0]

    def post() -> float:
        i = counter[0]
        counter[0] += 1
        e = {
            "frame": (i % 29) + (i // 29) * 1e-3,
            "point": names[i % len(names)],
            "space": "model",
            "target": [100.0 + i % 50, 90.0],
            "span": 2,
        }
        t0 = time.perf_counter()
        conn.request("POST", "/api/edits", json.dumps(e), hdrs)
        r = conn.getresponse()
        r.read()
        assert r.status == 201, r.status
        return (time.perf_counter() - t0) * 1e3

    def median(xs: list[float]) -> float:
        xs = sorted(xs)
        return xs[len(xs) // 2]

    try:
        for _ in range(10):
            post()
        at10 = median([post() for _ in range(repeat)])
        while len(srv.project.edits.list()) < 1000:
            srv.project.edits.add(
                {
                    "frame": (counter[0] * 1e-3) % 29,
                    "point": "tail",
                    "space": "model",
                    "target": [1.0, 2.0],
                    "span": 1,
                }
            )
            counter[0] += 1
        at1000 = median([post() for _ in range(repeat)])
        undo_t0 = time.perf_counter()
        for _ in range(200):
            conn.request("POST", "/api/undo", None, hdrs)
            conn.getresponse().read()
        undo_s = time.perf_counter() - undo_t0
    finally:
        conn.close()
        srv.shutdown()
        srv.server_close()
    log = root / ".editor" / "history.log"
    print(
        f"editor POST /api/edits: {at10:.1f} ms at 10 edits, {at1000:.1f} ms at ~1000 "
        f"(ratio {at1000 / at10:.2f}, target <= 2); 200 undos {undo_s:.1f} s; "
        f"history.log {log.stat().st_size / 1e3:.0f} kB"
    )
    return {"ms_at_10": at10, "ms_at_1000": at1000, "undo_200_s": undo_s, "history_bytes": log.stat().st_size}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="160x96")
    ap.add_argument("--lengths", default="20,180,600", help="video lengths in seconds")
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--skip", default="", help="comma list of capture,size,edits to skip")
    ap.add_argument("--json")
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.lower().split("x"))
    skip = set(a.skip.split(","))
    out: dict = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if "edits" not in skip:
            out["edits"] = bench_edits(tmp, a.repeat)
        if "size" not in skip:
            out["motion_bytes_per_minute"] = bench_motion_size(tmp)
        if "capture" not in skip:
            out["capture"] = bench_capture(tmp, size, [float(v) for v in a.lengths.split(",")])  # type: ignore[arg-type]
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
