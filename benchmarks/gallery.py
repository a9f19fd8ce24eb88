"""The pictures of docs/retargeting.md: real clips retargeted onto real models (paper Fig. 6).

For each (clip, model) pair: capture the clip, build the model, retarget (defaults:
rigid MLS, interp 5, Kalman; the mermaid with ``angles='relative'``, see RETARGET_KW)
and write one PNG per pair: the model at rest (its preview:
wireframe and control points, Fig. 5b) followed by a few frames, each the source with
its capture overlay beside the retargeted model, cropped around the fish. Also prints
each pair's worst signed-area ratio (deformed / rest, per triangle; < 0 = folded) for
2D models.

    python benchmarks/gallery.py [--data ../shared/data] [--out docs/images]

Needs the shared test material (README there); takes about a minute on two cores.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.videocapture import capture_video
from fishmocap.render.compose import side_by_side
from fishmocap.render.gl import Renderer
from fishmocap.render.overlay import draw_overlay
from fishmocap.retarget.twolevel import FoldGuard, retarget_motion
from fishmocap.target.build import build_model
from fishmocap.target.preview import render_preview

# (name, clip, model input, build options, capture l_num/harmonics, source frames to show)
PAIRS = [
    ("trout-cartoon", "video/trout.avi", "pictures/twemoji-1f41f_fish.png", {}, (15, 5), (8, 30, 50)),
    ("larva-cartoon", "video/larva-cstart", "pictures/twemoji-1f41f_fish.png", {}, (15, 5), (10, 40, 55)),
    (
        "trout-mermaid",
        "video/trout.avi",
        "pictures/twemoji-1f9dc-200d-2640-fe0f_mermaid.png",
        {},
        (15, 5),
        (8, 30, 50),
    ),
    (
        "trout-flower",
        "video/trout.avi",
        "pictures/twemoji-1f33a_hibiscus.png",
        {"l_num": 25, "harmonics": 8},
        (25, 8),
        (8, 30, 50),
    ),  # the paper's flower: l_num 25, S 8
    (
        "larva-blub",
        "video/larva-cstart",
        "models3d/blub/fish_control_mesh.obj",
        {"texture": "models3d/blub/fish_texture_rendered.png"},
        (15, 5),
        (10, 40, 55),
    ),
]
#: retarget_motion options per pair beyond the defaults: the mermaid's rest pose is curled,
#: so she keeps it (angles='relative': rest angles + the captured change since frame 0).
RETARGET_KW: dict[str, dict] = {"trout-mermaid": {"angles": "relative"}}
PANEL_H = 130  # px, each panel of a frame
RENDER = 400  # px, long side of the rendered world crop


def _crop_box(
    points: np.ndarray, w: float | None = None, h: float | None = None, pad: float = 0.12
) -> tuple[int, int, int, int]:
    """Bounding box of ``points`` grown by ``pad`` of its larger side, clipped to (w, h)."""
    lo, hi = points.min(0), points.max(0)
    m = pad * float((hi - lo).max())
    x0, y0, x1, y1 = lo[0] - m, lo[1] - m, hi[0] + m, hi[1] + m
    if w is not None and h is not None:
        x0, y0, x1, y1 = max(0.0, x0), max(0.0, y0), min(w, x1), min(h, y1)
    return int(x0), int(y0), int(np.ceil(x1)), int(np.ceil(y1))


def _fit(img: np.ndarray, height: int) -> np.ndarray:
    s = height / img.shape[0]
    return cv2.resize(img, (max(1, int(img.shape[1] * s)), height), interpolation=cv2.INTER_AREA)


def _read_frames(clip: Path, wanted: set[int]) -> dict[int, np.ndarray]:
    from fishmocap.io.sources import open_source

    out = {}
    with open_source(clip) as src:
        for f in src:
            if f.index in wanted:
                out[f.index] = f.image
            if len(out) == len(wanted):
                break
    return out


def make_pair(name, clip, model_in, build_kw, cap, frames, data: Path, out: Path) -> str:
    l_num, harmonics = cap
    kw = dict(build_kw)
    if "texture" in kw:
        kw["texture"] = data / kw["texture"]
    model = build_model(data / model_in, **kw)
    motion = capture_video(str(data / clip), CaptureParams(l_num=l_num, harmonics=harmonics), progress=False)
    anim = retarget_motion(motion, model, progress=False, **RETARGET_KW.get(name, {}))
    src = motion.source
    images = _read_frames(data / clip, set(frames))
    # crop the world around everything the animation covers at the chosen frames
    rows = [int(np.argmin(np.abs(anim.source_index - i))) for i in frames]
    pts = np.vstack([anim.vertices[j][:, :2] for j in rows])
    wx0, wy0, wx1, wy1 = _crop_box(pts, pad=0.04)
    scale = RENDER / max(wx1 - wx0, wy1 - wy0)
    size = (int((wx1 - wx0) * scale) // 2 * 2, int((wy1 - wy0) * scale) // 2 * 2)
    renderer = Renderer(
        model, size=size, world_size=(size[0] / scale, size[1] / scale), background=(1.0, 1.0, 1.0, 1.0)
    )
    cap_pts = np.vstack([motion.frames[i].pose.contour for i in frames if motion.frames[i].pose])
    sx0, sy0, sx1, sy1 = _crop_box(cap_pts, src.width, src.height)
    panels = [_fit(render_preview(model, long_side=600), 2 * PANEL_H)]
    cells = []
    for i, j in zip(frames, rows, strict=True):
        left = draw_overlay(images[i], motion.frames[i].pose)[sy0:sy1, sx0:sx1]
        v = anim.vertices[j].astype(np.float64).copy()
        v[:, 0] -= wx0
        v[:, 1] -= wy0
        right = renderer.render(v.astype(np.float32))
        cell = side_by_side(_fit(left, PANEL_H), _fit(right, PANEL_H), captions=(f"frame {i}", "retargeted"))
        cells.append(cell)
    renderer.close()
    grid = np.vstack([cells[0], *cells[1:]]) if len({c.shape[1] for c in cells}) == 1 else None
    if grid is None:
        w = max(c.shape[1] for c in cells)
        grid = np.vstack(
            [np.pad(c, ((0, 0), (0, w - c.shape[1]), (0, 0)), constant_values=255) for c in cells]
        )
    rest = _fit(panels[0], grid.shape[0]) if panels[0].shape[0] > grid.shape[0] else panels[0]
    page = side_by_side(rest, grid, captions=("model at rest", ""), gap=12)
    path = out / f"{name}.png"
    Image.fromarray(page[..., :3]).quantize(colors=96, dither=Image.Dither.NONE).save(path, optimize=True)
    report = f"{name}: {model.n_vertices} V, {anim.n_frames} frames, angles {anim.meta['angles']}"
    if not model.is_3d:
        g = FoldGuard(model.vertices, model.triangles)
        r = np.array([g.ratios(v) for v in anim.vertices])
        report += (
            f", worst area ratio {r.min():.3f}, folded max {(r < 0).mean(1).max():.2%}, "
            f"frames with a fold {np.mean((r < 0).any(1)):.0%}"
        )
    report += (
        f", fin angles held {anim.meta['fin_limited']}/{2 * anim.n_frames}, "
        f"frames untangled {anim.meta['frames_untangled']} → {path} "
        f"({path.stat().st_size // 1024} KB)"
    )
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parents[1]
    ap.add_argument("--data", type=Path, default=here.parent / "shared" / "data")
    ap.add_argument("--out", type=Path, default=here / "docs" / "images")
    ap.add_argument("--only", default=None, help="comma-separated pair names")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for pair in PAIRS:
        if args.only and pair[0] not in args.only.split(","):
            continue
        print(make_pair(*pair, data=args.data, out=args.out), flush=True)


if __name__ == "__main__":
    main()
