"""Whether the working tree captures exactly what a git revision captures.

For a change meant to leave results alone (speed, structure): every clip of
../shared/data/video (with the options its label file names, as
tests/capture/test_real_clips.py captures it) and a few generated scene cells are
captured with the tree and with the package of ``--baseline REV`` (benchmarks/_baseline.py),
and every frame's pose is compared: tracked or not, confidence, every point, axis and
contour (max |difference|, pixels; ``--tol`` allowed, 1e-9 by default).

    python benchmarks/same_capture.py --baseline d795255
    python benchmarks/same_capture.py --baseline HEAD~1 --clips trout,stytra-arena --no-scenes
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import fields
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from _baseline import REPO, load_capture

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.videocapture import capture_video
from fishmocap.motion import Motion

pipeline = SimpleNamespace(CaptureParams=CaptureParams, capture_video=capture_video)

LABELS = REPO / "tests" / "capture" / "data" / "labels"
SHARED = REPO.parent / "shared" / "data"
#: Generated cells (name, generate_fish_video options): the default video, a colour fish
#: on a blotchy floor, a larva's C-bend, a file with a keyframe every 250 frames, a crossing.
SCENES = (
    ("synth-default", {"seconds": 5, "seed": 2}),
    ("orange-mottled", {"seconds": 3, "seed": 5, "scene": "orange-mottled"}),
    ("larva-c-bend", {"seconds": 3, "seed": 5, "scene": "larva-c-bend"}),
    ("keyframes-250", {"seconds": 10, "seed": 3, "scene": "keyframes-250"}),
    ("crossing", {"seconds": 3, "seed": 4, "scene": "crossing"}),
)


def differences(a: Motion, b: Motion) -> tuple[float, list[str]]:
    """The largest |difference| of any pose value, and what differs otherwise."""
    worst, other = 0.0, []
    if len(a.frames) != len(b.frames):
        other.append(f"{len(a.frames)} vs {len(b.frames)} frames")
    for x, y in zip(a.frames, b.frames, strict=False):
        if x.index != y.index or x.confidence != y.confidence:
            other.append(f"frame {x.index}: index or confidence")
        if (x.pose is None) != (y.pose is None):
            other.append(f"frame {x.index}: tracked in one only")
        if x.pose is None or y.pose is None:
            continue
        for f in fields(x.pose):
            u, v = getattr(x.pose, f.name), getattr(y.pose, f.name)
            if isinstance(u, np.ndarray):
                if u.shape != np.shape(v):
                    other.append(f"frame {x.index}: {f.name} shape")
                elif u.size:
                    worst = max(worst, float(np.max(np.abs(u - v))))
            elif isinstance(u, float):
                worst = max(worst, abs(u - v))
            elif u != v:
                other.append(f"frame {x.index}: {f.name}")
    return worst, other


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", metavar="REV", required=True)
    ap.add_argument("--clips", help="comma-separated label names (default: every labelled clip)")
    ap.add_argument("--no-scenes", action="store_true", help="real clips only")
    ap.add_argument("--tol", type=float, default=1e-9)
    args = ap.parse_args()
    base = load_capture(args.baseline)
    jobs: list[tuple[str, str, dict]] = []
    only = set(args.clips.split(",")) if args.clips else None
    for lab in sorted(LABELS.glob("*.json")):
        if only and lab.stem not in only:
            continue
        d = json.loads(lab.read_text())
        path = SHARED / d["source"]
        if not path.exists():
            print(f"{lab.stem}: skipped ({path} is absent)")
            continue
        opts = dict(d.get("capture_options", {}))
        if "select" in opts:
            opts["select"] = tuple(float(v) for v in opts["select"])
        jobs.append((lab.stem, str(path), opts))
    tmp = tempfile.TemporaryDirectory()
    if not args.no_scenes:
        from fishmocap.synth import generate_fish_video

        for name, kw in SCENES:
            path = str(Path(tmp.name) / f"{name}.mp4")
            generate_fish_video(path, **kw)
            jobs.append((name, path, {}))
    bad = 0
    for name, path, opts in jobs:
        a = pipeline.capture_video(path, pipeline.CaptureParams(**opts), progress=False)
        b = base.capture_video(path, base.CaptureParams(**opts), progress=False)
        worst, other = differences(a, b)
        ok = not other and worst <= args.tol
        bad += not ok
        print(
            f"{'same' if ok else 'DIFFERENT':9s} {name}: {len(a.frames)} frames, max |diff| {worst:.3g} px"
            + (f"; {', '.join(other[:3])}" if other else ""),
            flush=True,
        )
    tmp.cleanup()
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
