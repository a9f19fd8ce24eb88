"""glTF export of the demo case: error, file size, targets, residual joints, seconds.

    python benchmarks/bench_gltf.py --seconds 10            # the 10 s demo: ~1,800 frames
    python benchmarks/bench_gltf.py --seconds 10 --tolerance 9e-4 --no-joints

Generates a 960x544 synthetic video (seed 7, as ``fishmocap demo``), captures it, builds
the bundled cartoon fish, retargets with interp 5 and exports; the retargeted animation
is cached in --cache so repeated runs time the export only.
"""

from __future__ import annotations

import argparse
import pickle
import tempfile
import time
import warnings
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--tolerance", type=float, default=5e-4)
    ap.add_argument("--max-targets", type=int, default=128)
    ap.add_argument("--no-joints", action="store_true", help="morph targets only (the previous layout)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "fishmocap-bench-gltf")
    a = ap.parse_args()

    from importlib import resources

    from fishmocap.capture.pipeline import CaptureParams, capture_video
    from fishmocap.render.gltf import export_glb
    from fishmocap.retarget.twolevel import retarget_motion
    from fishmocap.synth import generate_fish_video
    from fishmocap.target.build import build_model

    a.cache.mkdir(parents=True, exist_ok=True)
    cached = a.cache / f"anim-{a.seconds:g}s.pkl"
    if cached.exists():
        model, anim = pickle.loads(cached.read_bytes())
    else:
        video = a.cache / f"v-{a.seconds:g}s.mp4"
        generate_fish_video(video, width=960, height=544, fps=30.0, seconds=a.seconds, seed=7)
        motion = capture_video(str(video), CaptureParams(), progress=False)
        with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as pic:
            model = build_model(pic)
        anim = retarget_motion(motion, model, interp=5, progress=False)
        cached.write_bytes(pickle.dumps((model, anim)))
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


if __name__ == "__main__":
    main()
