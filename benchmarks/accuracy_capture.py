"""Capture accuracy over the generator's scene matrix, on seeds drawn fresh each run.

Every cell of :data:`fishmocap.synth.SCENES` (floors, fish kinds, motions, shadow
models, keyframe intervals) is generated for each seed, captured with the default
options (what a user gets; the "crossing" cell selects the first fish at frame 0, as a
user would with ``--select``) and scored against the generator's truth in body lengths
(BL) after a one-second warm-up. The truth is the generator's geometry: the head is the
snout, the tail the caudal fork's midpoint, ``m_dir`` the spine's heading (centre →
snout), as the capture's (its centre to its head), not the silhouette's PCA.

Seeds: by default one seed per run, drawn from the operating system's entropy and
printed, so the figures are never those of seeds a tuning commit looked at; pass
``--seeds`` to repeat a run. Each cell prints PASS or the targets it misses, and the
overlays of its worst frames (largest head or tail error; capture in the usual Fig. 2
colours, truth head/tail as green/blue rings) go to ``--out``. The last columns are the
capture's confidence: its median over the frames within 10 % BL (``conf``), over those
off by more (``cbad``: swaps, a head on a fin; they should be marked), and their count.

Examples
--------
    python benchmarks/accuracy_capture.py --seconds 4                 # every cell, 1 fresh seed
    python benchmarks/accuracy_capture.py --quick                     # 6 cells, 3 s
    python benchmarks/accuracy_capture.py --seeds 4 13 --cells c-bend larva --out worst/
    python benchmarks/accuracy_capture.py --cells default --seeds 0 1 2 --seconds 10 --backgrounds median knn
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from fishmocap.synth import SCENES, generate_fish_video
from fishmocap.synth.score import THRESHOLDS, CaptureScore, score_capture

QUICK = ("default", "orange-mottled", "larva", "c-bend", "crossing", "shadow-dark")

COLUMNS = (
    ("tracked_fraction", "track%", 100.0, "{:6.1f}"),
    ("head_median", "head50", 100.0, "{:6.2f}"),
    ("head_p95", "head95", 100.0, "{:6.2f}"),
    ("tail_median", "tail50", 100.0, "{:6.2f}"),
    ("tail_p95", "tail95", 100.0, "{:6.2f}"),
    ("head_tail_swaps", "HTswp", 1.0, "{:5d}"),
    ("fin_swaps", "LRswp", 1.0, "{:5d}"),
    ("axis_mean", "axis", 100.0, "{:5.2f}"),
    ("fin_median", "fin50", 100.0, "{:5.2f}"),
    ("m_dir_median_deg", "mdir°", 1.0, "{:5.1f}"),
)


def _cell(fmt: str, v: float) -> str:
    if not np.isfinite(v):
        return "nan".rjust(len(_cell(fmt, 0)))
    return fmt.format(int(v)) if fmt.endswith("d}") else fmt.format(v)


def _row(cell: str, seed: int, s: CaptureScore) -> str:
    limits = {n: (op, lim) for n, op, lim in THRESHOLDS}
    cells = []
    for name, _, k, fmt in COLUMNS:
        v = getattr(s, name)
        text = _cell(fmt, v * k)
        if name in limits:
            op, lim = limits[name]
            miss = not (v >= lim if op == ">=" else v <= lim)
            text += "*" if miss else " "
        cells.append(text)
    verdict = "PASS" if not s.failures() else f"FAIL({len(s.failures())})"
    return f"{cell:<23s}{seed:>11d} " + " ".join(cells) + f" {verdict}"


def _confidence(motion, errors: list[tuple[float, int]]) -> str:
    """The capture's confidence: median over the scored tracked frames, and over those
    whose head or tail is off by more than 10 % BL (a swap or a point on a fin), which
    the confidence should mark (docs/capture.md, "Confidence")."""
    conf = {f.index: f.confidence for f in motion.frames if f.pose is not None}
    good = [conf[i] for e, i in errors if i in conf and e <= 0.1]
    bad = [conf[i] for e, i in errors if i in conf and e > 0.1]
    med = lambda v: f"{np.median(v):4.2f}" if v else "   -"  # noqa: E731
    return f"{med(good)} {med(bad)} {len(bad):4d}"


def _frame_errors(motion, truth, bl: float, skip: float) -> list[tuple[float, int]]:
    got = {f.index: f for f in motion.frames}
    out = []
    for tf in truth.frames:
        if tf.time < skip:
            continue
        cf = got.get(tf.index)
        if cf is None or cf.pose is None:
            out.append((np.inf, tf.index))
            continue
        e = max(np.linalg.norm(cf.pose.head - tf.pose.head), np.linalg.norm(cf.pose.tail - tf.pose.tail))
        out.append((float(e / bl), tf.index))
    return out


def _write_worst(video, motion, errors, out: Path, stem: str, k: int) -> list[Path]:
    """Overlays of the ``k`` worst frames: crop around the fish, capture + truth."""
    from fishmocap.render.overlay import draw_overlay

    worst = sorted(errors, key=lambda e: -e[0])[:k]
    want = {i: e for e, i in worst}
    got = {f.index: f for f in motion.frames}
    truth = {f.index: f for f in video.truth.frames}
    bl = video.body_length
    cap = cv2.VideoCapture(str(video.path))
    paths = []
    i = 0
    while want:
        ok, bgr = cap.read()
        if not ok:
            break
        if i in want:
            rgb = bgr[..., ::-1]
            cf, tf = got.get(i), truth[i]
            pose = cf.pose if cf is not None else None
            img = draw_overlay(rgb, pose, label=False)
            zoom = 2.0 if bl < 120 else 1.0
            for p, col in ((tf.pose.head, (0, 255, 0)), (tf.pose.tail, (0, 128, 255))):
                cv2.circle(img, (int(round(p[0])), int(round(p[1]))), max(4, int(0.04 * bl)), col, 2)
            # Crop around the true fish and the captured points (wherever they went).
            pts = [tf.pose.contour]
            if pose is not None:
                pts.append(np.vstack([pose.head, pose.tail, pose.center]))
            allp = np.vstack(pts)
            m = 0.25 * bl
            h, w = img.shape[:2]
            x0, y0 = (max(0, int(v - m)) for v in allp.min(axis=0))
            x1, y1 = int(min(w, allp[:, 0].max() + m)), int(min(h, allp[:, 1].max() + m))
            crop = img[y0:y1, x0:x1]
            crop = cv2.resize(crop, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_NEAREST)
            text = f"{stem} frame {i}: {want[i] * 100:.1f} % BL"
            cv2.rectangle(crop, (0, 0), (crop.shape[1], 15), (0, 0, 0), -1)
            cv2.putText(crop, text, (2, 11), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1)
            path = out / f"{stem}-f{i:04d}.png"
            cv2.imwrite(str(path), np.ascontiguousarray(crop[..., ::-1]))
            paths.append(path)
            del want[i]
        i += 1
    cap.release()
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=None,
        help="seeds to run (default: draw --n-seeds fresh ones and print them)",
    )
    ap.add_argument("--n-seeds", type=int, default=1, help="fresh seeds to draw (default 1)")
    ap.add_argument("--seconds", type=float, default=4.0, help="clip length (default 4)")
    ap.add_argument("--cells", nargs="+", default=None, help=f"cells (default all: {list(SCENES)})")
    ap.add_argument("--quick", action="store_true", help=f"only {QUICK}, 3 s clips")
    ap.add_argument(
        "--backgrounds",
        "--background",
        nargs="+",
        default=[None],
        help="background methods, each scored (default: the default method)",
    )
    ap.add_argument("--warmup", type=float, default=1.0, help="seconds not scored")
    ap.add_argument(
        "--out",
        type=Path,
        default=Path("accuracy-worst"),
        help="folder for the worst frames' overlays (default ./accuracy-worst)",
    )
    ap.add_argument("--worst", type=int, default=3, help="overlays per cell and seed")
    ap.add_argument("--json", type=Path, default=None, help="also write the scores here")
    ap.add_argument("--keep", type=Path, default=None, help="keep the videos in this folder")
    args = ap.parse_args(argv)

    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.io.videocapture import capture_video

    cells = list(QUICK) if args.quick else (args.cells or list(SCENES))
    unknown = [c for c in cells if c not in SCENES]
    if unknown:
        print(f"error: unknown cell {unknown}; expected {list(SCENES)}")
        return 2
    seconds = 3.0 if args.quick and args.seconds == 4.0 else args.seconds
    if args.seeds is None:
        entropy = np.random.SeedSequence().entropy
        seeds = [int(s) for s in np.random.default_rng(entropy).integers(100, 2**31, args.n_seeds)]
    else:
        seeds = list(args.seeds)
    args.out.mkdir(parents=True, exist_ok=True)
    print(
        f"capture accuracy over the scene matrix, {seconds:g} s per clip, first "
        f"{args.warmup:g} s skipped; seeds {seeds}; lengths in % BL, * = misses its target"
    )
    print("targets: " + ", ".join(f"{n} {op} {lim:g}" for n, op, lim in THRESHOLDS))
    heads = [f"{h:>{len(_cell(f, 0))}s} " for _, h, _, f in COLUMNS]
    header = f"{'cell':<23s}{'seed':>11s} " + " ".join(heads) + " verdict "
    print(f"{header} conf cbad nbad")
    results = []
    n_fail = 0
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for name in cells:
            sc = SCENES[name]
            w, h = sc.size or (960, 544)
            for seed in seeds:
                video = generate_fish_video(
                    folder / f"{name}-seed{seed}.mp4",
                    width=w,
                    height=h,
                    seconds=seconds,
                    seed=seed,
                    body_length=sc.body_length,
                    scene=sc,
                )
                for method in args.backgrounds:
                    kw = {} if method is None else {"background": method}
                    if sc.motion == "crossing":
                        c0 = video.truth.frames[0].pose.center
                        kw["select"] = (float(c0[0]), float(c0[1]))
                    t0 = time.perf_counter()
                    motion = capture_video(str(video.path), CaptureParams(**kw), progress=False)
                    dt = time.perf_counter() - t0
                    s = score_capture(
                        motion, video.truth, body_length=video.body_length, skip_seconds=args.warmup
                    )
                    n_fail += bool(s.failures())
                    label = name if method is None else f"{name}/{method}"
                    errs = _frame_errors(motion, video.truth, video.body_length, args.warmup)
                    print(f"{_row(label, seed, s):<{len(header)}s} {_confidence(motion, errs)}", flush=True)
                    stem = f"{label.replace('/', '-')}-seed{seed}"
                    pngs = _write_worst(video, motion, errs, args.out, stem, args.worst)
                    results.append(
                        {
                            "cell": name,
                            "background": method,
                            "seed": seed,
                            "seconds": seconds,
                            "capture_s": dt,
                            "failures": s.failures(),
                            "worst_frames": [str(p) for p in pngs],
                            **s.to_dict(),
                        }
                    )
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    print(
        f"{n_fail} of {len(results)} runs miss at least one target "
        f"({time.perf_counter() - t_start:.0f} s); worst frames in {args.out}/"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
