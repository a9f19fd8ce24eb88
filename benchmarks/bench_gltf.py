"""glTF export: the exact layout's error/size, and the rig layout in Blender.

    python benchmarks/bench_gltf.py --seconds 10            # exact layout, the 10 s demo: ~1,800 frames
    python benchmarks/bench_gltf.py --seconds 10 --tolerance 9e-4 --no-joints
    python benchmarks/bench_gltf.py --rig --seconds 10      # rig: cartoon, Blub, mermaid; Blender import
    python benchmarks/bench_gltf.py --rig --seconds 10 --exact-too   # also import the exact layout
    python benchmarks/bench_gltf.py --rig --seconds 10 --fold-max-move 3   # FoldGuard's moves bounded tighter
    python benchmarks/bench_gltf.py --rig --seconds 10 --fold-max-move 0   # unbounded (before issue 14)

Generates a 960x544 synthetic video (seed 7, as ``fishmocap demo``), captures it, builds
the model(s), retargets with interp 5 and exports; the retargeted animations are cached in
--cache so repeated runs time the export only.

``--rig`` reports, per model (the bundled cartoon fish; Blub, /work/shared/data's 3D fish;
the twemoji mermaid, a picture with a curled tail, retargeted with ``--angles relative``):
bones, keys, corrective shape keys, file size, export time, the vertex error (max and
median, % of the body length) with and without the correctives, and the time
``fishmocap.render.blender.import_glb`` takes in Blender (bpy, in a subprocess), with the
armature's bone count and the action's frame range it finds.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = (
    REPO.parent.parent / "shared" / "data"
    if (REPO.parent.parent / "shared").exists()
    else Path("/work/shared/data")
)


def _motion(cache: Path, seconds: float):
    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.io.videocapture import capture_video
    from fishmocap.synth import generate_fish_video

    cached = cache / f"motion-{seconds:g}s.pkl"
    if cached.exists():
        return pickle.loads(cached.read_bytes())
    video = cache / f"v-{seconds:g}s.mp4"
    generate_fish_video(video, width=960, height=544, fps=30.0, seconds=seconds, seed=7)
    motion = capture_video(str(video), CaptureParams(), progress=False)
    cached.write_bytes(pickle.dumps(motion))
    return motion


def _case(cache: Path, seconds: float, label: str, path: Path, angles: str):
    from fishmocap.retarget import foldguard
    from fishmocap.retarget.twolevel import retarget_motion
    from fishmocap.target.build import build_model

    bound = foldguard.FOLD_MAX_MOVE
    cached = cache / f"anim-{label}-{seconds:g}s{'' if bound is None else f'-move{bound:g}'}.pkl"
    if cached.exists():
        return pickle.loads(cached.read_bytes())
    model = build_model(path)
    anim = retarget_motion(_motion(cache, seconds), model, interp=5, angles=angles, progress=False)
    cached.write_bytes(pickle.dumps((model, anim)))
    return model, anim


def blender_import(glb: Path, out: Path) -> dict:
    """tests/render/_blender_probe.py in a subprocess (import only): its report."""
    import numpy as np

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), str(REPO)]))
    cmd = [sys.executable, "-m", "tests.render._blender_probe", str(glb), str(out)]
    t = time.perf_counter()
    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=3600)
    if res.returncode != 0:
        raise RuntimeError(res.stderr[-2000:])
    rep = json.loads(str(np.load(out)["report"]))
    rep["process_s"] = time.perf_counter() - t
    return rep


def run_rig(a: argparse.Namespace) -> None:
    from importlib import resources

    from fishmocap.render.gltf import export_glb
    from fishmocap.retarget.distortion import distortion_report

    cases = []
    with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as pic:
        cases.append(("cartoon", Path(pic), "absolute"))
    blub = SHARED / "models3d" / "blub" / "fish.obj"
    mermaid = SHARED / "pictures" / "twemoji-1f9dc-200d-2640-fe0f_mermaid.png"
    for label, p, angles in (("blub", blub, "absolute"), ("mermaid", mermaid, "relative")):
        if p.exists():
            cases.append((label, p, angles))
        else:
            print(f"({label}: {p} not found, skipped)")
    for label, path, angles in cases:
        model, anim = _case(a.cache, a.seconds, label, path, angles)
        print(f"\n{label}: {model.n_vertices} vertices, {anim.n_frames} output frames at {anim.fps:g} fps")
        print("  " + distortion_report(model, anim, max_frames=anim.n_frames).summary())
        glb = a.cache / f"{label}-rig.glb"
        t = time.perf_counter()
        info = export_glb(model, anim, glb, rig=True, correctives=a.correctives, fps=a.fps)
        dt = time.perf_counter() - t
        print(
            f"  rig:   {info.n_bones} bones, {info.n_frames} keys at {info.fps:g} fps, "
            f"{info.n_targets} corrective shape keys ({a.correctives} components), "
            f"{info.n_bytes / 1e6:.2f} MB, export {dt:.1f} s"
        )
        pct = 100.0
        print(
            f"         vertex error, % BL: with correctives max {pct * info.max_error_fraction:.3f} / "
            f"p99 {pct * info.p99_error_fraction:.3f} / median {pct * info.median_error_fraction:.4f}; "
            f"skin alone {pct * info.max_error_skin_fraction:.3f} / {pct * info.p99_error_skin_fraction:.3f}"
            f" / {pct * info.median_error_skin_fraction:.4f}"
        )
        if not a.no_blender:
            rep = blender_import(glb, a.cache / f"{label}-rig.npz")
            arm = rep["armatures"]
            print(
                f"         Blender: import {rep['import_s']:.2f} s "
                f"({rep['process_s']:.1f} s with bpy start), "
                f"{len(arm)} armature(s), {[len(b) for b in arm]} bones, {rep['shape_keys']} shape keys, "
                f"actions {rep['action_ranges']}, scene {rep['scene_fps']:g} fps"
            )
        if a.exact_too:
            ex = a.cache / f"{label}-exact.glb"
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                ei = export_glb(model, anim, ex)
            dt = time.perf_counter() - t
            line = (
                f"  exact: {ei.n_targets} morph targets, {ei.n_joints} residual joints, {ei.n_frames} keys "
                f"at {ei.fps:g} fps, {ei.n_bytes / 1e6:.2f} MB, export {dt:.1f} s, max error "
                f"{100 * ei.max_error_fraction:.3f} % BL"
            )
            if not a.no_blender:
                rep = blender_import(ex, a.cache / f"{label}-exact.npz")
                line += (
                    f"; Blender import {rep['import_s']:.1f} s, bones {[len(b) for b in rep['armatures']]}"
                )
            print(line)


def run_exact(a: argparse.Namespace) -> None:
    from importlib import resources

    from fishmocap.render.gltf import export_glb

    with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as pic:
        model, anim = _case(a.cache, a.seconds, "cartoon", Path(pic), "absolute")
    print(
        f"{anim.n_frames} frames, {model.n_vertices} vertices, fold guard on "
        f"{anim.meta.get('frames_untangled', '?')} frames"
    )
    for _ in range(a.repeat):
        t = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            info = export_glb(
                model,
                anim,
                a.cache / "out.glb",
                tolerance=a.tolerance,
                max_targets=a.max_targets,
                residual_joints=not a.no_joints,
            )
        dt = time.perf_counter() - t
        print(
            f"export {dt:.1f} s: {info.n_bytes / 1e6:.2f} MB, {info.n_targets} morph targets, "
            f"{info.n_joints} residual joints ({info.n_residual_keys} keys), max vertex error "
            f"{100 * info.max_error_fraction:.3f} % of the body length"
        )
        for w in caught:
            print(f"  warning: {w.message}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--tolerance", type=float, default=5e-4)
    ap.add_argument("--max-targets", type=int, default=128)
    ap.add_argument("--no-joints", action="store_true", help="morph targets only (the previous layout)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument(
        "--rig", action="store_true", help="the rig layout on three models, imported into Blender"
    )
    ap.add_argument("--correctives", type=int, default=12)
    ap.add_argument("--fps", type=float, default=None, help="rig key rate (default: the source's)")
    ap.add_argument("--no-blender", action="store_true", help="skip the Blender import")
    ap.add_argument(
        "--fold-max-move",
        type=float,
        help="bound FoldGuard's stage-2 moves (retarget.foldguard.FOLD_MAX_MOVE, in mean edges; "
        "0: unbounded, as before issue 14's bound; animations cached per value)",
    )
    ap.add_argument("--exact-too", action="store_true", help="--rig: also export/import the exact layout")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "fishmocap-bench-gltf")
    a = ap.parse_args()
    a.cache.mkdir(parents=True, exist_ok=True)
    if a.fold_max_move is not None:
        from fishmocap.retarget import foldguard

        foldguard.FOLD_MAX_MOVE = a.fold_max_move if a.fold_max_move > 0 else None
    (run_rig if a.rig else run_exact)(a)


if __name__ == "__main__":
    main()
