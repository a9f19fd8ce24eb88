"""Retargeting speed per output frame (Alg. 2 + Alg. 3 + §V C + the fold post-check).

For each target model — the bundled cartoon fish, the tropical fish, the mermaid and the
hibiscus (Twemoji pictures via ``fishmocap.target.build.build_model``; the hibiscus with
the paper's l_num 25, S 8) and Blub 3D (``models3d/blub/fish.obj``, 10.8 k vertices) —
driven by a synthetic swim (``generate_fish_video(width=640, height=384, seconds=6,
seed=3)``): its exact **truth** motion and the motion **captured** from the video. Every
output frame of ``retarget_motion`` (interp 5, Kalman, rigid, fin limits, FoldGuard on)
is timed through ``Retargeter.solve``: median, 95th percentile and best over the frames,
median over ``--repeat`` passes and the best pass. Also: frames where FoldGuard found a
fold, and folded triangles (signed area < 0) left per frame (also for the baseline).

``--baseline REV`` times the same frames with the retargeter of git revision REV (its
``src/fishmocap`` imported under another name), pass by pass beside the current one.
``curled``: a character curled at rest (the Twemoji fish bent into a C, issue 15's
"shark"), straightened once at setup (``Retargeter.straightened``).
Paper, Table II: retargeting 1.13–1.48 ms for 2.4–3.5 k vertices, 8.16 ms for the 6 k
whale (C++, i5-6400).

    python benchmarks/bench_retarget.py [--repeat 3] [--baseline fd87459~1] [--models cartoon,blub]
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import io
import subprocess
import sys
import tarfile
import tempfile
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"

#: (name, path relative to ../shared/data or None for the bundled picture, build options)
MODELS: list[tuple[str, str | None, dict[str, Any]]] = [
    ("cartoon", None, {}),
    ("tropical", "pictures/twemoji-1f420_tropical_fish.png", {}),
    ("mermaid", "pictures/twemoji-1f9dc-200d-2640-fe0f_mermaid.png", {}),
    ("hibiscus", "pictures/twemoji-1f33a_hibiscus.png", {"l_num": 25, "harmonics": 8}),
    ("blub", "models3d/blub/fish.obj", {}),
    ("curled", "curled", {}),  # the Twemoji fish bent into a C (benchmarks/_curled.py)
]


def load_baseline(rev: str) -> Any:
    """``retarget.twolevel`` of git revision ``rev``, imported as ``fishmocap_base``."""
    data = subprocess.run(
        ["git", "archive", rev, "src/fishmocap"], cwd=REPO, check=True, capture_output=True
    ).stdout
    root = Path(tempfile.mkdtemp(prefix="fishmocap-base-"))
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(root, filter="data")
    pkg = root / "src" / "fishmocap"
    spec = importlib.util.spec_from_file_location(
        "fishmocap_base", pkg / "__init__.py", submodule_search_locations=[str(pkg)]
    )
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules["fishmocap_base"] = mod
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return importlib.import_module("fishmocap_base.retarget.twolevel")


def build_models(only: set[str] | None) -> list[tuple[str, Any]]:
    from fishmocap.target.build import build_model

    out = []
    for name, rel, kw in MODELS:
        if only and name not in only:
            continue
        if rel is None:
            with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as p:
                out.append((name, build_model(Path(p), **kw)))
            continue
        path = SHARED / rel
        if rel == "curled":
            from _curled import SOURCE, curled_picture

            if not (SHARED / SOURCE).is_file():
                print(f"  {name}: skipped ({SHARED / SOURCE} is absent)")
                continue
            path = curled_picture(SHARED / SOURCE, Path(tempfile.gettempdir()) / "fishmocap-curled-fish.png")
        if not path.is_file():
            print(f"  {name}: skipped ({path} is absent)")
            continue
        out.append((name, build_model(path, **kw)))
    return out


def swims(l_nums: set[int], seconds: float, tmp: Path) -> dict[int, tuple[Any, Any]]:
    """{l_num: (truth motion, captured motion)} of one synthetic swim per l_num."""
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.io.videocapture import capture_video
    from fishmocap.synth import generate_fish_video

    out = {}
    for l_num in sorted(l_nums):
        video = generate_fish_video(
            tmp / f"swim{l_num}.mp4", width=640, height=384, seconds=seconds, seed=3, l_num=l_num
        )
        params = CaptureParams(l_num=l_num, harmonics=8 if l_num == 25 else 5)
        out[l_num] = (video.truth, capture_video(str(video.path), params, progress=False))
    return out


def frame_params(motion: Any, model: Any) -> list[np.ndarray]:
    """The motion parameters of every output frame of ``retarget_motion`` (defaults)."""
    from fishmocap.retarget import twolevel

    got: list[np.ndarray] = []
    solve = twolevel.Retargeter.solve

    def grab(self: Any, params: np.ndarray, **kw: Any) -> Any:
        got.append(np.array(params, copy=True))
        return solve(self, params, **kw)

    twolevel.Retargeter.solve = grab  # type: ignore[method-assign]
    try:
        twolevel.retarget_motion(motion, model, progress=False)
    finally:
        twolevel.Retargeter.solve = solve  # type: ignore[method-assign]
    return got


def time_pass(rt: Any, params: list[np.ndarray]) -> np.ndarray:
    ts = np.empty(len(params))
    for j, p in enumerate(params):
        t0 = time.perf_counter()
        rt.solve(p)
        ts[j] = time.perf_counter() - t0
    return 1e3 * ts


def folded_left(rt: Any, model: Any, params: list[np.ndarray]) -> float:
    from fishmocap.retarget.twolevel import FoldGuard

    g = FoldGuard(model.vertices[:, :2], model.triangles)
    return float(np.mean([(g.ratios(rt.solve(p)[0]) < 0).sum() for p in params]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed passes over all frames (3)")
    ap.add_argument("--seconds", type=float, default=6.0, help="length of the synthetic swim (6)")
    ap.add_argument("--baseline", help="git revision to time beside the working tree")
    ap.add_argument("--models", help="comma-separated subset of " + ",".join(m[0] for m in MODELS))
    args = ap.parse_args()

    from fishmocap.model import compute_skeleton
    from fishmocap.retarget.twolevel import Retargeter

    base = load_baseline(args.baseline) if args.baseline else None
    models = build_models(set(args.models.split(",")) if args.models else None)
    with tempfile.TemporaryDirectory(prefix="fishmocap-bench-") as tmp:
        motions = swims({m.rest.l_num for _, m in models}, args.seconds, Path(tmp))
    head = (
        f"{'model':<9}{'V':>7}{'T':>7} {'motion':<9}{'frames':>7}{'setup':>7} | "
        f"{'ms/frame median':>15}{'p95':>7}{'best':>7}{'pass best':>10}"
    )
    if base is not None:
        head += f" | {'baseline median':>15}{'p95':>7}{'best':>7}"
    head += f" | {'untangled':>9}{'folded left':>12}"
    if base is not None:
        head += f"{'baseline':>9}"
    print(
        f"Retarget per output frame, ms (Retargeter.solve; {args.repeat} passes; "
        f"interp 5, Kalman, rigid, fin limits, FoldGuard)"
    )
    print(head)
    for name, model in models:
        for which, motion in zip(("truth", "captured"), motions[model.rest.l_num], strict=True):
            params = frame_params(motion, model)
            first = next(f.pose for f in motion.frames if f.pose is not None)
            init_len = compute_skeleton(first).body_len
            t0 = time.perf_counter()
            rt = Retargeter(model, init_len=init_len)
            setup = 1e3 * (time.perf_counter() - t0)
            rb = base.Retargeter(model, init_len=init_len) if base is not None else None
            for p in params[:3]:  # warm-up (numba dispatch, caches)
                rt.solve(p)
                if rb is not None:
                    rb.solve(p)
            new, old = [], []
            for k in range(args.repeat):  # side by side, alternating which goes first
                order = [(rt, new), (rb, old)] if k % 2 == 0 else [(rb, old), (rt, new)]
                for r, acc in order:
                    if r is not None:
                        acc.append(time_pass(r, params))
            a = np.concatenate(new)
            line = (
                f"{name:<9}{model.n_vertices:>7}{model.n_triangles:>7} {which:<9}{len(params):>7}"
                f"{setup:>7.1f} | {np.median([np.median(x) for x in new]):>15.3f}"
                f"{np.percentile(a, 95):>7.3f}{a.min():>7.3f}{min(np.median(x) for x in new):>10.3f}"
            )
            if base is not None:
                b = np.concatenate(old)
                line += (
                    f" | {np.median([np.median(x) for x in old]):>15.3f}{np.percentile(b, 95):>7.2f}"
                    f"{b.min():>7.3f}"
                )
            if model.is_3d:
                line += f" | {'-':>9}{'-':>12}"
            else:
                fresh = Retargeter(model, init_len=init_len)
                left = folded_left(fresh, model, params)
                line += f" | {fresh.frames_untangled / len(params):>9.0%}{left:>12.1f}"
                if base is not None:
                    line += f"{folded_left(base.Retargeter(model, init_len=init_len), model, params):>9.1f}"
            print(line, flush=True)


if __name__ == "__main__":
    main()
