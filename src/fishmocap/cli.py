"""fishmocap — markerless fish motion capture from one top-view camera, and retargeting.

Examples
--------
  fishmocap demo                                     # the whole pipeline on bundled data
  fishmocap capture tank.mp4 -o fish.motion.json --overlay check.mp4
  fishmocap model carp.png -o carp.fishmodel --preview carp-preview.png
  fishmocap retarget fish.motion.json carp.fishmodel -o carp.mp4 --side-by-side
  fishmocap export fish.motion.json -o fish.nwb      # or .csv .nc .h5 (DeepLabCut) ...
  fishmocap live 0 --model carp.fishmodel            # camera 0, in real time
  fishmocap edit myproject/                          # the browser editor
  fishmocap kinematics fish.motion.json -o report/   # swimming kinematics, tables + figures
  fishmocap batch "videos/*.mp4" -o results/ --kinematics --workers 2
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path
from typing import Any

from . import __version__
from ._atomic import check_outputs, os_error_message
from .errors import FishmocapError
from .motion import L_NUM, U_NUM
from .retarget.params import CLI_OPTIONS, RetargetParams, option_spec
from .science.export import FORMATS as EXPORT_FORMATS

# Each subcommand imports its stage in its own function (``# late:``): importing them
# all costs about 4 s before anything is done, one of them about 0.4 s.

# --------------------------------------------------------------------------- parsing helpers


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y (two numbers), got {text!r}") from None
    return (x, y)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH such as 960x544, got {text!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"size must be 16..8192 on each side, got {text!r}")
    return (w, h)


def _int_range(lo: int, hi: int):  # type: ignore[no-untyped-def]
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"expected {lo}..{hi}, got {v}")
        return v

    return parse


def _float_range(lo: float, hi: float):  # type: ignore[no-untyped-def]
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not lo < v <= hi:
            raise argparse.ArgumentTypeError(f"expected a number in ({lo}, {hi}], got {v}")
        return v

    return parse


def _out_path(path: str, allowed: tuple[str, ...], what: str) -> Path:
    """Check an output path before any work: known extension, existing folder."""
    p = Path(path)
    name = p.name.lower()
    if allowed and not any(name.endswith(ext) for ext in allowed):
        raise FishmocapError(f"{what} {path!r}: unknown extension; expected one of {', '.join(allowed)}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise FishmocapError(f"{what} {path!r}: output folder {str(parent)!r} does not exist")
    return p


class _Parser(argparse.ArgumentParser):
    """argparse with the house style for usage errors: one line, exit status 1."""

    def error(self, message: str) -> None:  # type: ignore[override]
        line = message.splitlines()[0] if message else "bad arguments"
        self.exit(1, f"fishmocap: error: {line} (see `{self.prog} --help`)\n")


def _add_feature_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--u-num", type=_int_range(1, 50), default=U_NUM, help=f"axis samples centre→head (default {U_NUM})"
    )
    p.add_argument(
        "--l-num", type=_int_range(1, 100), default=L_NUM, help=f"axis samples centre→tail (default {L_NUM})"
    )
    p.add_argument(
        "--harmonics",
        type=_int_range(1, 100),
        default=5,
        help="elliptic Fourier harmonics S (default 5)",
    )


def _add_retarget_options(p: argparse.ArgumentParser) -> None:
    """``fishmocap retarget``'s flags for :data:`~fishmocap.retarget.params.CLI_OPTIONS`:
    names, defaults, choices, ranges and help from :class:`RetargetParams` (defined there once)."""
    for name in CLI_OPTIONS:
        s = option_spec(name)
        kw: dict[str, Any] = {"dest": name, "default": s.cli_default, "help": s.help.replace("%", "%%")}
        if s.choices is not None:
            kw["choices"] = s.choices
        elif s.kind == "int":
            kw["type"] = _int_range(int(s.lo), int(s.hi))  # type: ignore[arg-type]
        if s.cli_default is not None:
            kw["help"] += f" (default {s.cli_default})"
        p.add_argument(s.flag, **kw)


def _retarget_params(args: argparse.Namespace) -> RetargetParams:
    return RetargetParams(**{name: getattr(args, name) for name in CLI_OPTIONS})


def _progress_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")


# --------------------------------------------------------------------------- commands


def cmd_capture(args: argparse.Namespace) -> int:
    from .capture.pipeline import CaptureParams  # late: this subcommand's stage only
    from .workflows import capture_to_files

    out = _out_path(args.output, (".json", ".json.gz"), "motion file")
    overlay = _out_path(args.overlay, (".mp4", ".gif", ".webp"), "overlay") if args.overlay else None
    kw: dict[str, Any] = dict(
        u_num=args.u_num,
        l_num=args.l_num,
        harmonics=args.harmonics,
        scale=args.scale,
        select=args.select,
        start=args.start,
    )
    if args.background:
        kw["background"] = args.background
    try:
        params = CaptureParams(**kw)
    except (TypeError, ValueError) as exc:
        raise FishmocapError(f"capture options: {exc}") from None
    t0 = time.perf_counter()
    summary = capture_to_files(args.video, params, out, overlay=overlay, progress=args.progress)
    dt = time.perf_counter() - t0
    n, k = summary.n_frames, summary.n_tracked
    print(
        f"tracked {k}/{n} frames ({100 * k / max(n, 1):.1f} %) in {dt:.1f} s "
        f"({n / max(dt, 1e-9):.1f} frames/s)"
    )
    print(f"motion:  {out}")
    if overlay:
        print(f"overlay: {overlay}")
    return 0


def cmd_model(args: argparse.Namespace) -> int:
    import warnings

    from .workflows import model_to_files  # late: this subcommand's stage only

    out = _out_path(args.output, (".fishmodel",), "model file")
    preview = _out_path(args.preview, (".png",), "preview") if args.preview else None
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = model_to_files(
            args.input,
            out,
            preview=preview,
            points=args.points,
            density=args.density,
            flip=args.flip,
            flip_up=args.flip_up,
            head=args.head,
            tail=args.tail,
            texture=args.texture,
            u_num=args.u_num,
            l_num=args.l_num,
            harmonics=args.harmonics,
        )
    for w in caught:  # one plain line each (an unsure head/tail placement among them)
        print(f"warning: {w.message}", file=sys.stderr)
    dt = time.perf_counter() - t0
    print(
        f"{model.kind} model: {model.n_vertices} vertices, {model.n_triangles} triangles, "
        f"body length {model.skeleton.body_len:.1f}, built in {1000 * dt:.0f} ms"
    )
    pc = model.meta.get("placement")
    if pc:
        print(f"placement confidence {pc['confidence']:.2f} (1: sure; under 0.5 check the preview)")
    if model.manual_points:
        print(f"points set by hand: {', '.join(model.manual_points)}")
    print(f"model:   {out}")
    if preview:
        print(f"preview: {preview}")
    return 0


RETARGET_OUTPUTS = (".mp4", ".gif", ".webp", ".glb", ".json", ".png")


def cmd_retarget(args: argparse.Namespace) -> int:
    from .workflows import retarget_to_file  # late: this subcommand's stage only

    out = Path(args.output)
    if out.suffix == "" and not out.exists():
        raise FishmocapError(
            f"output {args.output!r}: unknown extension; expected one of {', '.join(RETARGET_OUTPUTS)} "
            "or an existing folder for a PNG sequence"
        )
    if not out.is_dir():
        _out_path(args.output, RETARGET_OUTPUTS, "output")
        if out.name.lower().endswith(".png") and "%" not in out.name:
            raise FishmocapError(
                f"output {args.output!r}: a PNG sequence is a folder or a numbered name such as "
                "frame_%05d.png, not one .png file"
            )
    t0 = time.perf_counter()
    info = retarget_to_file(
        args.motion,
        args.model,
        out,
        _retarget_params(args),
        side_by_side=args.side_by_side,
        size=args.size,
        background=args.background,
        source=args.source,
        edits=args.edits,
        progress=args.progress,
        pose_fps=args.pose_fps,
        pose_size=args.source_size,
        fps=args.fps,
        glb=args.glb,
        correctives=args.correctives,
        fit=args.fit,
    )
    dt = time.perf_counter() - t0
    print(f"{info['frames']} output frames at {info['fps']:g} fps in {dt:.1f} s")
    if info.get("angles_probe"):
        probe = info["angles_probe"]
        why = "; ".join(
            f"{m}: {100 * d.median_area_change:.1f} % area change, {d.folded_triangles} folded"
            for m, d in probe.items()
        )
        print(f"--angles auto: {info['angles']} ({why})")
    if info.get("distortion") is not None:
        print(info["distortion"].summary())
    g = info.get("glb")
    if g is not None and g.n_bones:
        print(
            f"glTF rig: {g.n_bones} bones, {g.n_targets} corrective shape keys, keys at {g.fps:g} fps "
            f"(import with the scene at {g.fps:g} fps); vertex error max {100 * g.max_error_fraction:.2f} % "
            f"/ median {100 * g.median_error_fraction:.3f} % BL (skin alone "
            f"{100 * g.max_error_skin_fraction:.2f} % / {100 * g.median_error_skin_fraction:.3f} %)"
        )
    print(f"output:  {out}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .io.motionfile import load_motion  # late: this subcommand's stage only
    from .science.export import export_motion, format_for_path

    fmt = format_for_path(_out_path(args.output, (), "export"), args.format)  # before any work
    motion = load_motion(args.motion)
    out = export_motion(motion, args.output, fmt)
    n, k = len(motion.frames), len(motion.tracked_frames)
    print(f"{fmt}: {n} frames ({k} tracked), {len(motion.keypoint_names)} keypoints")
    print(f"output:  {out}")
    return 0


def cmd_live(args: argparse.Namespace) -> int:
    from .live.loop import run_live  # late: this subcommand's stage only

    check_outputs(
        {"recording": args.record, "stats": args.stats}, {"source": args.source, "model": args.model}
    )
    if args.record:
        _out_path(args.record, (".mp4", ".gif", ".webp"), "recording")
    if args.stats:
        _out_path(args.stats, (".json",), "stats")
    stats = run_live(
        args.source,
        model=args.model,
        select=args.select,
        record=args.record,
        headless=args.headless,
        frames=args.frames,
        stats_path=args.stats,
        scale=args.scale,
    )
    print(stats.summary())
    return 1 if stats.source_error else 0  # e.g. the camera disconnected (recording kept)


def cmd_edit(args: argparse.Namespace) -> int:
    from .web.server import run_editor  # late: this subcommand's stage only

    run_editor(
        args.project,
        port=args.port,
        host=args.host,
        open_browser=args.browser,
        video=args.video,
        picture=args.picture,
    )
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .workflows import run_demo  # late: this subcommand's stage only

    outputs = run_demo(Path(args.output), progress=args.progress, seconds=args.seconds, fps=args.fps)
    print("demo outputs:")
    for label, path in outputs.items():
        print(f"  {label:<12} {path}")
    return 0


def cmd_synth(args: argparse.Namespace) -> int:
    from .io.motionfile import save_motion  # late: this subcommand's stage only
    from .synth import generate_fish_video
    from .synth.scene import get_scene

    out = _out_path(args.output, (".mp4",), "video")
    truth = out.with_name(out.name[: -len(".mp4")] + ".truth.motion.json")
    check_outputs({"video": out, "truth": truth})
    try:
        scene = get_scene(args.scene)
    except ValueError as exc:
        raise FishmocapError(f"--scene: {exc}") from None
    w, h = args.size
    vid = generate_fish_video(
        out,
        width=w,
        height=h,
        fps=args.fps,
        seconds=args.seconds,
        seed=args.seed,
        progress=args.progress,
        scene=scene,
        body_length=scene.body_length,
        keyframes=args.keyframes,
    )
    save_motion(vid.truth, truth)
    print(f"video:   {out} ({len(vid.truth.frames)} frames, body length {vid.body_length:.1f} px)")
    print(f"truth:   {truth}")
    return 0


def cmd_kinematics(args: argparse.Namespace) -> int:
    from .science.kinematics import KinematicsParams, kinematics_report  # late: this subcommand's stage only

    kin, paths = kinematics_report(
        args.motion,
        args.output,
        params=KinematicsParams(px_per_mm=args.px_per_mm, fps=args.fps, smooth_window=args.smooth),
        figures=args.figures,
    )
    s = kin.summary()
    u = kin.unit

    def f(v: Any, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    print(
        f"{s['frames']} frames, tracked {100 * s['tracked_fraction']:.1f} %; mean speed "
        f"{f(s[f'mean_path_speed_{u}_per_s'], '.1f')} {u}/s; {s['tail_beats']} tail beats at "
        f"{f(s['tail_beat_frequency_hz'], '.2f')} Hz, amplitude {f(s[f'tail_amplitude_{u}'], '.2f')} {u}"
    )
    print(f"report:  {Path(args.output)} ({len(paths)} files)")
    return 0


def cmd_batch(args: argparse.Namespace) -> int:
    from .batch import BatchOptions, run_batch  # late: this subcommand's stage only

    opts = BatchOptions(
        models=tuple(args.model or ()),
        exports=tuple(x for x in (args.export or "").split(",") if x),
        kinematics=args.kinematics,
        px_per_mm=args.px_per_mm,
        select_csv=args.select,
    )
    report = run_batch(
        args.videos, args.output, opts, workers=args.workers, scheduler=args.scheduler, progress=args.progress
    )
    print(report.text())
    return 0 if report.ok else 1


# --------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fishmocap", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"fishmocap {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    c = sub.add_parser(
        "capture",
        help="video → motion file (paper §III–IV)",
        description="Capture a fish's motion from a top-view video, image folder or camera.",
        epilog="example: fishmocap capture tank.mp4 -o fish.motion.json --overlay check.mp4",
    )
    c.add_argument("video", help="video file, image folder/glob, or camera index")
    c.add_argument("-o", "--output", required=True, help="motion file to write (.json or .json.gz)")
    c.add_argument("--overlay", help="also write the source with the captured features drawn (.mp4)")
    c.add_argument("--select", type=_point, help="X,Y: a point on the fish to track (source pixels)")
    c.add_argument("--start", type=_int_range(0, 10**9), default=0, help="first frame to process")
    c.add_argument(
        "--scale",
        type=_float_range(0.0, 4.0),
        default=1.0,
        help="processing scale, e.g. 0.5 processes 1920x1088 at 960x544 (default 1)",
    )
    c.add_argument("--background", help="background subtractor: vibe, median, mog2, knn")
    _add_feature_options(c)
    _progress_flag(c)
    c.set_defaults(func=cmd_capture)

    m = sub.add_parser(
        "model",
        help="picture or 3D mesh → target model (paper §III, §V)",
        epilog="example: fishmocap model carp.png -o carp.fishmodel --preview carp-preview.png",
    )
    m.add_argument("input", help="picture (PNG/JPG) or 3D mesh (OBJ/GLB/glTF/PLY)")
    m.add_argument("-o", "--output", required=True, help="model file to write (.fishmodel)")
    m.add_argument("--preview", help="PNG: texture with wireframe and labelled control points")
    m.add_argument("--points", help="JSON of named control points set by hand")
    m.add_argument("--density", type=_float_range(0.0, 10.0), default=1.0, help="mesh density factor")
    m.add_argument("--flip", action="store_true", help="swap head and tail (when the shape is ambiguous)")
    m.add_argument("--head", type=_point, help="pictures: X,Y near the head (pixels): that end is the head")
    m.add_argument("--tail", type=_point, help="pictures: X,Y near the tail (pixels): that end is the tail")
    m.add_argument(
        "--flip-up",
        action="store_true",
        help="3D meshes: turn the model upside down (back ↔ belly)",
    )
    m.add_argument("--texture", help="3D meshes: texture picture to use instead of the material's")
    _add_feature_options(m)
    m.set_defaults(func=cmd_model)

    r = sub.add_parser(
        "retarget",
        help="motion + model → animation (paper §V, Alg. 2–3)",
        epilog="examples:\n  fishmocap retarget fish.motion.json carp.fishmodel -o carp.mp4\n"
        "  fishmocap retarget fishDLC.h5 carp.fishmodel -o carp.mp4 --pose-fps 30   # DeepLabCut poses",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r.add_argument(
        "motion",
        help="motion file from `fishmocap capture`, or a DeepLabCut/SLEAP/movement/NWB pose "
        "file (.h5 .csv .slp .nc .nwb; keypoint mapping in docs/science.md)",
    )
    r.add_argument("model", help="model file from `fishmocap model`")
    r.add_argument(
        "-o",
        "--output",
        required=True,
        help="output: .mp4 .gif .webp .png (sequence) .glb (glTF) .json (control points)",
    )
    r.add_argument("--side-by-side", action="store_true", help="source + overlay beside the model (Fig. 6)")
    _add_retarget_options(r)
    r.add_argument("--size", type=_size, help="output WxH (default: the source size)")
    r.add_argument(
        "--background",
        default="white",
        help="colour name or #rrggbb, a picture path, 'video' (the source) or 'none' (transparent)",
    )
    r.add_argument("--source", help="the source video, if it moved since capture")
    r.add_argument("--edits", help="edits JSON from the editor")
    r.add_argument(
        "--pose-fps",
        type=_float_range(0.0, 10000.0),
        help="pose files (DeepLabCut, SLEAP, ...): the frames per second they were recorded at "
        "(default: the file's)",
    )
    r.add_argument("--source-size", type=_size, help="pose files: source WxH (default: the data's extent)")
    r.add_argument(
        "--fps",
        type=_float_range(0.0, 1000.0),
        help="output frame rate; plays at the source's speed at any rate (default: videos the "
        "animation's rate up to 60 fps, GIF 50; .glb keys at the source's rate, on whole frames "
        "of a scene at that rate)",
    )
    r.add_argument(
        "--fit",
        help="framing of videos: follow (default: the character's length 0.6 of the width, a "
        "smoothed camera keeps it in the frame), follow:F or F (another share), all (a still "
        "camera on the whole path) or none (the tank as is; the default on --background video)",
    )
    r.add_argument(
        "--glb",
        choices=("rig", "exact"),
        default="rig",
        help=".glb layout: rig (skeleton on the control points, skin weights, corrective shape "
        "keys; for Blender) or exact (every output frame as morph targets, 0.05 %% BL)",
    )
    r.add_argument(
        "--correctives",
        type=_int_range(0, 64),
        default=12,
        help=".glb rig: corrective shape keys for what the skin leaves (0: none; default 12)",
    )
    _progress_flag(r)
    r.set_defaults(func=cmd_retarget)

    x = sub.add_parser(
        "export",
        help="motion file → CSV, movement (.nc), DeepLabCut, SLEAP or NWB poses",
        description="Write a motion as the field's pose formats (docs/science.md).",
        epilog="examples:\n  fishmocap export fish.motion.json -o fish.nwb\n"
        "  fishmocap export fish.motion.json -o fishDLC.csv --format dlc",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    x.add_argument("motion", help="motion file from `fishmocap capture`")
    x.add_argument(
        "-o",
        "--output",
        required=True,
        help="output: .csv (tidy) .nc (movement) .h5 (DeepLabCut) .analysis.h5 .slp (SLEAP) .nwb",
    )
    x.add_argument(
        "--format", choices=EXPORT_FORMATS, help="override the extension"
    )
    x.set_defaults(func=cmd_export)

    lv = sub.add_parser(
        "live",
        help="real time: camera/video → capture → retarget → render",
        epilog="example: fishmocap live 0 --model carp.fishmodel --record out.mp4",
    )
    lv.add_argument("source", help="camera index, video file or image folder")
    lv.add_argument("--model", required=True, help="model file")
    lv.add_argument("--select", type=_point, help="X,Y: a point on the fish")
    lv.add_argument("--record", help="record the side-by-side view (.mp4)")
    lv.add_argument("--headless", action="store_true", help="no window")
    lv.add_argument("--frames", type=_int_range(1, 10**9), help="stop after N source frames")
    lv.add_argument("--stats", help="write per-stage timing statistics (.json)")
    lv.add_argument("--scale", type=_float_range(0.0, 4.0), default=1.0, help="processing scale")
    lv.set_defaults(func=cmd_live)

    e = sub.add_parser(
        "edit",
        help="the browser editor for captured and retargeted frames",
        epilog="example: fishmocap edit myproject/ --video tank.mp4 --picture carp.png",
    )
    e.add_argument("project", help="project folder (created from --video and --picture if new)")
    e.add_argument("--port", type=_int_range(0, 65535), default=0, help="port (default: a free one)")
    e.add_argument("--host", default="127.0.0.1", help="interface (default 127.0.0.1 only)")
    e.add_argument("--video", help="source video for a new project")
    e.add_argument("--picture", help="target picture or mesh for a new project")
    e.add_argument("--no-browser", dest="browser", action="store_false", help="don't open a browser")
    e.set_defaults(func=cmd_edit)

    d = sub.add_parser(
        "demo", help="run the whole pipeline on the bundled default and say where the outputs are"
    )
    d.add_argument(
        "-o", "--output", default="fishmocap-demo", help="output folder (default ./fishmocap-demo)"
    )
    d.add_argument("--seconds", type=_float_range(0.5, 120.0), default=6.0, help="length of the demo video")
    d.add_argument(
        "--fps",
        type=_float_range(0.0, 1000.0),
        help="the side-by-side video's frame rate (default: 60, at the source's speed)",
    )
    _progress_flag(d)
    d.set_defaults(func=cmd_demo)

    k = sub.add_parser(
        "kinematics",
        help="motion → swimming kinematics: CSV tables, summary and figures",
        epilog="example: fishmocap kinematics fish.motion.json -o report/ --px-per-mm 4.2",
    )
    k.add_argument("motion", help="motion file from `fishmocap capture`")
    k.add_argument("-o", "--output", required=True, help="report folder (created)")
    k.add_argument("--px-per-mm", type=_float_range(0.0, 1e6), help="source pixels per mm (lengths in mm)")
    k.add_argument(
        "--fps", type=_float_range(0.0, 1e6), help="the frame rate it was recorded at, if the file says otherwise"
    )
    k.add_argument(
        "--smooth",
        type=_float_range(0.0, 10.0),
        default=0.1,
        help="smoothing window, s (default 0.1; under a third of a tail beat, e.g. 0.01 for larvae)",
    )
    k.add_argument("--no-figures", dest="figures", action="store_false", help="tables only (no matplotlib)")
    k.set_defaults(func=cmd_kinematics)

    b = sub.add_parser(
        "batch",
        help="capture (and more) every video of a glob on Dask distributed, resumable",
        description="One task per video on a Dask cluster (a local one by default). Per video, "
        "RESULTS/<name>/ gets the motion file, exports, kinematics and retargeted outputs, "
        "written atomically; a rerun skips videos already done. Exit code 1 if any video failed.",
        epilog='example: fishmocap batch "videos/*.mp4" -o results/ --kinematics --export csv --workers 2',
    )
    b.add_argument("videos", nargs="+", help="video files or globs (quote them)")
    b.add_argument("-o", "--output", required=True, help="results folder (created)")
    b.add_argument("--model", action="append", help="model file to retarget onto (repeatable; an MP4 each)")
    b.add_argument("--export", help="comma-separated export formats, e.g. csv,nwb")
    b.add_argument("--kinematics", action="store_true", help="write each video's kinematics report")
    b.add_argument("--px-per-mm", type=_float_range(0.0, 1e6), help="pixels per mm for the kinematics")
    b.add_argument("--workers", type=_int_range(1, 1024), default=2, help="local worker processes (default 2)")
    b.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:8786)")
    b.add_argument("--select", help="CSV of video,x,y: a point on the fish to track, per video")
    _progress_flag(b)
    b.set_defaults(func=cmd_batch)

    s = sub.add_parser("synth", help="generate a synthetic top-view fish video with exact ground truth")
    s.add_argument("output", help="video to write (.mp4); the truth goes beside it")
    s.add_argument("--size", type=_size, default=(960, 544))
    s.add_argument("--fps", type=_float_range(0.0, 1000.0), default=30.0)
    s.add_argument("--seconds", type=_float_range(0.0, 600.0), default=10.0)
    s.add_argument("--seed", type=_int_range(0, 2**32 - 1), default=0, help="random seed, 0..2^32-1")
    s.add_argument("--scene", default=None, metavar="NAME",
                   help="a cell of the scene matrix (floor, fish, motion, shadow; docs/capture.md)")
    s.add_argument("--keyframes", type=_int_range(1, 100000), default=None,
                   help="keyframe interval in frames (default one a second; ffmpeg writes 250)")
    _progress_flag(s)
    s.set_defaults(func=cmd_synth)
    return p


def main(argv: list[str] | None = None) -> int:
    for stream in (sys.stdout, sys.stderr):  # a file name that is not UTF-8 still prints
        if getattr(stream, "errors", None) == "strict":
            with contextlib.suppress(AttributeError, ValueError, OSError):
                stream.reconfigure(errors="backslashreplace")  # type: ignore[union-attr]
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except FishmocapError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"fishmocap: error: {msg}", file=sys.stderr)
        return 1
    except OSError as exc:  # read-only or full disk, permissions, …: the old output is intact
        print(f"fishmocap: error: {os_error_message(exc)}", file=sys.stderr)
        return 1
    except UnicodeError as exc:  # e.g. a file name that is not UTF-8 where text must be
        print(f"fishmocap: error: {type(exc).__name__}: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("fishmocap: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
