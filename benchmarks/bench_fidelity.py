"""Shape fidelity of retargeted pictures: per-triangle area and angle change, folds.

    python benchmarks/bench_fidelity.py                      # every picture, both --angles
    python benchmarks/bench_fidelity.py --seconds 6 --sheets docs/images
    python benchmarks/bench_fidelity.py --models cartoon,mermaid --angles relative
    python benchmarks/bench_fidelity.py --framing --models curled,cartoon   # --fit only

A generated swim (``generate_fish_video``, 960x544, 30 fps, seed 7, its exact truth
motion: no capture error in it) is retargeted with interp 5 onto each picture: the bundled
cartoon fish (the twemoji fish) and, from ../shared/data, the twemoji tropical fish,
mermaid and hibiscus flower, the larva template, and a curled fish (benchmarks/_curled.py: the twemoji
fish bent into a C, as the issue's twemoji shark is). Per model and ``--angles`` mode it
prints, over 200 evenly spread output frames (retarget/distortion.py): the median and p95
of |area ratio − 1| per triangle, the median angle change, and the folded (turned-over)
triangle-frames, against the target (median ≤ 10 %, no fold), and which mode
``--angles auto`` (the default, :func:`fishmocap.retarget.distortion.pick_angles`) takes.

``--framing`` renders each model (its ``--angles auto`` mode) at 960x544 as ``fishmocap
retarget`` does, with ``--fit none`` and the default follow camera, and prints the
character's drawn size (the opaque pixels' bounding box, median over 60 frames) as a
share of the frame, and how often it touches the frame's edge.

``--sheets DIR`` writes one contact sheet per model, ``fidelity-<model>.jpg``: a row per
mode, six frames each (four evenly spread, then the two worst: the most folded
triangles, else the largest p95 area change), rendered as ``fishmocap retarget`` renders
them (``--upright mirror``, the follow camera), each captioned with its output frame and
that frame's median / p95 area change and folded triangles.
"""

from __future__ import annotations

import argparse
import pickle
import tempfile
import time
from importlib import resources
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = (
    REPO.parent.parent / "shared" / "data"
    if (REPO.parent.parent / "shared").exists()
    else Path("/work/shared/data")
)
PICTURES = {
    "tropical": "pictures/twemoji-1f420_tropical_fish.png",
    "mermaid": "pictures/twemoji-1f9dc-200d-2640-fe0f_mermaid.png",
    "flower": "pictures/twemoji-1f33a_hibiscus.png",
    "larva": "pictures/larva-template-preview.png",
}
TARGET_MEDIAN = 0.10


def _motion(cache: Path, seconds: float):
    from fishmocap.synth import generate_fish_video

    cached = cache / f"truth-{seconds:g}s.pkl"
    if cached.exists():
        return pickle.loads(cached.read_bytes())
    video = generate_fish_video(
        cache / f"v-{seconds:g}s.mp4", width=960, height=544, fps=30.0, seconds=seconds, seed=7, supersample=1
    )
    cached.write_bytes(pickle.dumps(video.truth))
    return video.truth


def model_paths(cache: Path) -> dict[str, Path]:
    """Label → picture path, for the pictures that exist here."""
    import sys

    sys.path.insert(0, str(REPO / "benchmarks"))
    from _curled import SOURCE, curled_picture

    out: dict[str, Path] = {}
    with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as pic:
        out["cartoon"] = Path(pic)
    for label, rel in PICTURES.items():
        if (SHARED / rel).exists():
            out[label] = SHARED / rel
        else:
            print(f"({label}: {SHARED / rel} not found, skipped)")
    if (SHARED / SOURCE).exists():
        out["curled"] = curled_picture(SHARED / SOURCE, cache / "curled-fish.png")
    return out


def per_frame(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per measured frame: median and p95 |area ratio − 1|, folded triangles."""
    change = np.abs(r - 1.0)
    return np.median(change, axis=1), np.percentile(change, 95, axis=1), (r <= 0).sum(axis=1)


def contact_row(model, anim, frames: np.ndarray, stats, *, mode: str, cell=(320, 200)) -> np.ndarray:
    """Render ``frames`` with the follow camera and caption each with its own figures."""
    from fishmocap.render.camera import frame_camera
    from fishmocap.render.compose import side_by_side
    from fishmocap.render.gl import Renderer

    cam = frame_camera(anim.vertices, world_size=anim.world_size, fps=anim.fps, fit="follow")
    ws = anim.world_size
    size = (cell[0], int(round(cell[0] * ws[1] / ws[0])))
    ren = Renderer(model, size=size, world_size=ws, background=(1.0, 1.0, 1.0, 1.0))
    med, p95, folds = stats
    panels, caps = [], []
    for k, f in enumerate(frames):
        panels.append(ren.render(cam.apply(int(f), anim.vertices[int(f)])))
        caps.append(f"{mode} {int(f)}: {100 * med[k]:.0f}%/{100 * p95[k]:.0f}% {int(folds[k])} folds")
    close = getattr(ren, "close", None)
    if close:
        close()
    return side_by_side(*panels, captions=caps, gap=4)


def framing(model, anim, fit: str | None) -> tuple[float, float, float]:
    """Median drawn width and height (share of the frame) and the share of frames whose
    character touches the frame's edge, over 60 evenly spread output frames."""
    from fishmocap.render.camera import frame_camera
    from fishmocap.render.gl import Renderer

    ws = anim.world_size
    size = (960, 544)
    cam = frame_camera(anim.vertices, world_size=ws, fps=anim.fps, fit=fit)
    ren = Renderer(model, size=size, world_size=ws, background=None)
    ws_, hs, edge = [], [], 0
    for f in np.linspace(0, anim.n_frames - 1, 60).round().astype(int):
        a = ren.render(cam.apply(int(f), anim.vertices[int(f)]))[:, :, 3]
        ys, xs = np.nonzero(a > 0)
        if len(xs) == 0:
            edge += 1
            continue
        ws_.append((xs.max() - xs.min() + 1) / size[0])
        hs.append((ys.max() - ys.min() + 1) / size[1])
        edge += int(xs.min() == 0 or ys.min() == 0 or xs.max() == size[0] - 1 or ys.max() == size[1] - 1)
    close = getattr(ren, "close", None)
    if close:
        close()
    return float(np.median(ws_)), float(np.median(hs)), edge / 60


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--models", help="comma-separated labels (default: all found)")
    ap.add_argument("--angles", default="absolute,relative")
    ap.add_argument("--sheets", type=Path, help="write the contact sheets into this folder")
    ap.add_argument(
        "--framing", action="store_true", help="measure --fit none against the follow camera only"
    )
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "fishmocap-bench-fidelity")
    a = ap.parse_args()
    a.cache.mkdir(parents=True, exist_ok=True)

    from fishmocap.retarget.distortion import pick_angles, triangle_changes
    from fishmocap.retarget.twolevel import retarget_motion
    from fishmocap.retarget.upright import mirror_model, resolve_upright, upright_blend
    from fishmocap.target.build import build_model

    motion = _motion(a.cache, a.seconds)
    paths = model_paths(a.cache)
    if a.models:
        paths = {k: v for k, v in paths.items() if k in a.models.split(",")}
    modes = a.angles.split(",")
    if a.framing:
        from fishmocap.retarget.upright import mirror_model, resolve_upright, upright_blend

        print("drawn size in a 960x544 frame (median width x height, share of frames at the edge)")
        for label, path in paths.items():
            model = build_model(path)
            mode, _ = pick_angles(motion, model)
            anim = retarget_motion(motion, model, interp=5, angles=mode, progress=False)  # type: ignore[arg-type]
            if resolve_upright(model, None) == "mirror":
                mirrored = retarget_motion(motion, mirror_model(model), interp=5, angles=mode, progress=False)  # type: ignore[arg-type]
                anim = upright_blend(model, anim, mirrored)
            for fit in ("none", None):
                w, h, e = framing(model, anim, fit)
                print(
                    f"{label:9s} --fit {fit or 'follow (default)':17s} {100 * w:5.1f} % x {100 * h:5.1f} % "
                    f"({w * 960:.0f} x {h * 544:.0f} px), at the edge in {100 * e:.0f} % of frames"
                )
        return
    print(
        f"generated swim: 960x544, {a.seconds:g} s at 30 fps, seed 7, truth motion; interp 5\n"
        f"{'model':9s} {'angles':9s} {'vertices':>8s} {'area med':>8s} {'p95':>6s} {'angle':>6s} "
        f"{'folds':>6s} {'frames':>7s}  target  default"
    )
    for label, path in paths.items():
        model = build_model(path)
        picked, _ = pick_angles(motion, model)  # what --angles auto (the default) takes
        rows = []
        for mode in modes:
            t = time.perf_counter()
            anim = retarget_motion(motion, model, interp=5, angles=mode, progress=False)  # type: ignore[arg-type]
            dt = time.perf_counter() - t
            n = anim.n_frames
            sel = np.unique(np.linspace(0, n - 1, min(n, 200)).round().astype(int))
            r, d = triangle_changes(model, anim, sel)
            change = np.abs(r - 1.0)
            med, p95 = float(np.median(change)), float(np.percentile(change, 95))
            folds = int((r <= 0).sum())
            folded_frames = int((r <= 0).any(axis=1).sum())
            ok = med <= TARGET_MEDIAN and folds == 0
            print(
                f"{label:9s} {mode:9s} {model.n_vertices:8d} {100 * med:7.1f}% {100 * p95:5.1f}% "
                f"{np.median(d):5.1f}° {folds:6d} {folded_frames:3d}/{len(sel):3d}  "
                f"{'PASS' if ok else 'FAIL'}    {'auto' if mode == picked else ''}   ({dt:.1f} s)"
            )
            if a.sheets is not None:
                shown = anim  # what a video shows: a picture kept belly down (--upright mirror)
                if resolve_upright(model, None) == "mirror":
                    mirrored = retarget_motion(
                        motion,
                        mirror_model(model),
                        interp=5,
                        angles=mode,
                        progress=False,  # type: ignore[arg-type]
                    )
                    shown = upright_blend(model, anim, mirrored)
                fmed, fp95, ffold = per_frame(r)
                spread = np.linspace(0, len(sel) - 1, 4).round().astype(int)
                score = ffold * 1e6 + fp95
                order = [int(k) for k in np.argsort(-score) if int(k) not in set(spread.tolist())]
                pick = np.concatenate([spread, order[:2]])
                stats = (fmed[pick], fp95[pick], ffold[pick])
                row = contact_row(model, shown, sel[pick], stats, mode=mode)
                rows.append((mode, row))
        if a.sheets is not None and rows:
            a.sheets.mkdir(parents=True, exist_ok=True)
            width = max(r.shape[1] for _, r in rows)
            stacked = []
            for _, row in rows:
                pad = np.full((row.shape[0], width - row.shape[1], 3), 255, np.uint8)
                stacked.append(np.concatenate([row, pad], axis=1))
                stacked.append(np.full((6, width + width % 2, 3), 200, np.uint8))
            sheet = np.concatenate([s[:, : width + width % 2] for s in stacked[:-1]], axis=0)
            out = a.sheets / f"fidelity-{label}.jpg"
            cv2.imwrite(str(out), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 82])
            print(f"  contact sheet: {out}")


if __name__ == "__main__":
    main()
