"""Capture of the real clips scored against their hand labels, and their contact sheets.

Each clip of ``../shared/data/video`` with a label file in
``tests/capture/data/labels`` (see LABELS.md there) is captured with the options the
file names (defaults, plus ``scale``/``select`` where a user would pass them); every
labelled point is compared with the capture's, in % of the clip's body length (BL), and
a contact sheet of the labelled frames is written (``labels-<clip>.jpg``): each frame cropped around the fish,
the labels as rings (head green, tail blue, fins/junctions yellow) and the capture's
points as crosses in the same colours (red when the point is off by more than 4 % BL),
with the frame number and the head/tail errors.

    python benchmarks/real_clips.py [--data ../shared/data] [--out docs/images] [--clips trout ...]

Needs the shared test material; about a minute on two cores.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.sources import open_source
from fishmocap.io.videocapture import capture_video
from fishmocap.synth.score import LABEL_POINTS, ClipLabels, label_errors, load_labels

LABELS = Path(__file__).resolve().parents[1] / "tests" / "capture" / "data" / "labels"
COLOURS = {"head": (0, 220, 0), "tail": (40, 120, 255)}  # RGB
OTHER = (255, 220, 0)


def capture_clip(data: Path, lab: ClipLabels):
    opts = dict(lab.extra.get("capture_options", {}))
    if "select" in opts:
        opts["select"] = tuple(float(v) for v in opts["select"])
    return capture_video(str(data / lab.source), CaptureParams(**opts), progress=False)


def _tile(ims: list[np.ndarray], cols: int, bg: int = 255) -> np.ndarray:
    h = max(i.shape[0] for i in ims)
    w = max(i.shape[1] for i in ims)
    ims = [
        cv2.copyMakeBorder(
            i, 0, h - i.shape[0] + 3, 0, w - i.shape[1] + 3, cv2.BORDER_CONSTANT, value=(bg, bg, bg)
        )
        for i in ims
    ]
    while len(ims) % cols:
        ims.append(np.full_like(ims[0], bg))
    return np.vstack([np.hstack(ims[r : r + cols]) for r in range(0, len(ims), cols)])


def contact_sheet(data: Path, lab: ClipLabels, motion, errors, *, cell: int = 170) -> np.ndarray:
    """One tile per labelled frame: crop around the labels, labels as rings, capture as crosses."""
    got = {f.index: f for f in motion.frames}
    want = set(lab.points)
    tiles = []
    src = open_source(str(data / lab.source))
    try:
        for fr in src:
            if fr.index not in want:
                continue
            img = fr.image if fr.image.ndim == 3 else cv2.cvtColor(fr.image, cv2.COLOR_GRAY2RGB)
            pts = lab.points[fr.index]
            allp = np.array(list(pts.values()))
            m = 0.25 * lab.body_length
            lo, hi = allp.min(0) - m, allp.max(0) + m
            side = max(hi - lo)
            c = 0.5 * (lo + hi)
            x0, y0 = (int(max(0, v)) for v in c - side / 2)
            x1 = int(min(img.shape[1], x0 + side))
            y1 = int(min(img.shape[0], y0 + side))
            z = cell / max(x1 - x0, y1 - y0)
            crop = cv2.resize(
                np.ascontiguousarray(img[y0:y1, x0:x1]),
                None,
                fx=z,
                fy=z,
                interpolation=cv2.INTER_LINEAR if z > 1 else cv2.INTER_AREA,
            )
            crop = np.ascontiguousarray(crop)

            def at(p: np.ndarray, x0: int = x0, y0: int = y0, z: float = z) -> tuple[int, int]:
                return (int(round((p[0] - x0) * z)), int(round((p[1] - y0) * z)))

            f = got.get(fr.index)
            for name, xy in pts.items():
                col = COLOURS.get(name, OTHER)
                if name not in LABEL_POINTS:  # reference points (lobe tips, bumps): a dot
                    cv2.circle(crop, at(xy), 2, OTHER, -1, cv2.LINE_AA)
                    continue
                cv2.circle(crop, at(xy), 5, col, 2, cv2.LINE_AA)
                if f is not None and f.pose is not None:
                    p = getattr(f.pose, name)
                    bad = errors[name][fr.index] > 0.04
                    cv2.drawMarker(crop, at(p), (255, 0, 0) if bad else col, cv2.MARKER_CROSS, 10, 2)
            he = errors.get("head", {}).get(fr.index, np.nan) * 100
            te = errors.get("tail", {}).get(fr.index, np.nan) * 100
            text = f"{fr.index}: " + (
                "not tracked" if f is None or f.pose is None else f"h {he:.1f} t {te:.1f}%"
            )
            cv2.rectangle(crop, (0, 0), (crop.shape[1], 14), (0, 0, 0), -1)
            cv2.putText(crop, text, (2, 11), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (255, 255, 255), 1, cv2.LINE_AA)
            tiles.append(crop)
    finally:
        src.close()
    return _tile(tiles, 7)


def summary(errors: dict[str, dict[int, float]]) -> str:
    parts = []
    for name, e in errors.items():
        v = np.array(list(e.values())) * 100
        fin = v[np.isfinite(v)]
        worst = max(e, key=lambda k: e[k])
        med = np.median(fin) if len(fin) else np.nan
        p95 = np.percentile(fin, 95) if len(fin) else np.nan
        parts.append(f"{name} {med:.1f}/{p95:.1f}/{v.max():.1f}@{worst}")
    return "  ".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--data", type=Path, default=Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
    )
    ap.add_argument("--out", type=Path, default=Path("docs/images"))
    ap.add_argument("--clips", nargs="+", default=None)
    args = ap.parse_args(argv)
    files = sorted(LABELS.glob("*.json"))
    if args.clips:
        files = [f for f in files if f.stem in args.clips]
    args.out.mkdir(parents=True, exist_ok=True)
    print("errors in % BL: median/p95/max@frame per labelled point; untracked frames count as inf")
    for path in files:
        lab = load_labels(path)
        if not (args.data / lab.source).exists():
            print(f"{lab.clip}: {args.data / lab.source} missing, skipped")
            continue
        t0 = time.perf_counter()
        motion = capture_clip(args.data, lab)
        dt = time.perf_counter() - t0
        errors = label_errors(motion, lab)
        print(
            f"{lab.clip:<28s} BL {lab.body_length:5.1f}px  {len(lab.points):2d} frames  "
            f"({dt:.1f} s)  {summary(errors)}",
            flush=True,
        )
        sheet = contact_sheet(args.data, lab, motion, errors)
        # JPEG: eight sheets of photographs would weigh ~8 MB as PNG.
        cv2.imwrite(
            str(args.out / f"labels-{lab.clip}.jpg"),
            np.ascontiguousarray(sheet[..., ::-1]),
            [cv2.IMWRITE_JPEG_QUALITY, 82],
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
