"""End-to-end jobs built from the stages: what the CLI commands and the demo run.

Each function checks its inputs, does the work and writes its outputs atomically; a
failure leaves no half-written file behind (and an existing output untouched).
"""

from __future__ import annotations

import contextlib
import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._atomic import check_outputs
from .animation import Animation
from .errors import FishmocapError, FormatError
from .model import TargetModel
from .motion import L_NUM, U_NUM, Motion, SourceInfo
from .retarget.distortion import distortion_report, pick_angles
from .retarget.params import RetargetParams
from .retarget.twolevel import retarget_motion
from .retarget.upright import mirror_model, resolve_upright, upright_blend

if TYPE_CHECKING:  # the capture stage is imported only by the jobs that run it
    from .capture.pipeline import CaptureParams

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class CaptureSummary:
    """What :func:`capture_to_files` wrote: counts and paths (the poses are in the file:
    ``load_motion(summary.motion_path)``)."""

    motion_path: Path
    overlay_path: Path | None
    n_frames: int
    n_tracked: int
    source: SourceInfo
    params: dict[str, Any]

    @property
    def tracked_fraction(self) -> float:
        return self.n_tracked / self.n_frames if self.n_frames else 0.0

    def load(self) -> Motion:
        # late: each job imports only its own stages (`fishmocap capture` stays light)
        from .io.motionfile import load_motion

        return load_motion(self.motion_path)

    def __getattr__(self, name: str) -> Any:
        # callers of the earlier API used the returned Motion (frames, tracked_frames, …):
        # read it from the file on first use (memory then grows with the length again)
        if name.startswith("_"):
            raise AttributeError(name)
        cached = self.__dict__.get("_motion")
        if cached is None:
            cached = self.load()
            object.__setattr__(self, "_motion", cached)
        return getattr(cached, name)


def capture_to_files(
    video: PathLike | int,
    params: CaptureParams,
    output: PathLike,
    *,
    overlay: PathLike | None = None,
    progress: bool = True,
    compact: bool | None = None,
) -> CaptureSummary:
    """Capture ``video`` with ``params`` (a CaptureParams); write the motion file and an overlay.

    The poses stream to the motion file as they are captured (memory does not grow with
    the video's length); ``compact`` (default: for more than
    :data:`~fishmocap.io.motionfile.COMPACT_ABOVE_FRAMES` frames or a camera) writes the
    contours as chain codes.
    """
    # late: each job imports only its own stages (`fishmocap capture` stays light)
    from .io.motionfile import COMPACT_ABOVE_FRAMES, MotionWriter
    from .io.sources import open_source
    from .io.videocapture import capture_video
    from .render.overlay import draw_overlay
    from .render.writers import open_writer

    check_outputs({"motion file": output, "overlay": overlay}, {"video": _input_file(video)})
    with open_source(video) as src:
        if compact is None:
            compact = src.frame_count is None or src.frame_count > COMPACT_ABOVE_FRAMES
        writer_cm = (
            open_writer(overlay, fps=src.fps, size=(src.width, src.height))
            if overlay is not None
            else contextlib.nullcontext(None)
        )
        with writer_cm as writer, MotionWriter(output, compact=compact) as poses:
            on_frame = None
            if writer is not None:

                def on_frame(frame: Any, result: Any) -> None:
                    writer.write(draw_overlay(frame.image, result.pose))

            motion = capture_video(src, params, progress=progress, on_frame=on_frame, sink=poses.write)
            poses.finish(motion.source, motion.params)
    return CaptureSummary(
        Path(output),
        Path(overlay) if overlay is not None else None,
        poses.n_frames,
        poses.n_tracked,
        motion.source,
        dict(motion.params),
    )


def model_to_files(
    source: PathLike,
    output: PathLike,
    *,
    preview: PathLike | None = None,
    points: PathLike | dict[str, Any] | None = None,
    density: float = 1.0,
    flip: bool = False,
    flip_up: bool = False,
    texture: PathLike | None = None,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
    harmonics: int = 5,
    head: tuple[float, float] | None = None,
    tail: tuple[float, float] | None = None,
) -> TargetModel:
    """Build a target model from a picture or a 3D mesh; write the model file and a preview
    (``head``/``tail``: pictures only, a point near that end; see ``build_model``)."""
    # late: each job imports only its own stages (`fishmocap capture` stays light)
    from .io.modelfile import save_model
    from .target.build import build_model
    from .target.preview import save_preview

    check_outputs(
        {"model file": output, "preview": preview},
        {"picture or mesh": source, "points file": _input_file(points), "texture": texture},
    )
    pts = load_points(points) if isinstance(points, (str, os.PathLike)) else points
    model = build_model(
        source,
        density=density,
        points=pts,
        flip=flip,
        flip_up=flip_up,
        texture=texture,
        u_num=u_num,
        l_num=l_num,
        harmonics=harmonics,
        head=head,
        tail=tail,
    )
    save_model(model, output)
    if preview is not None:
        save_preview(model, preview)
    return model


def load_points(path: PathLike) -> dict[str, Any]:
    """Read a POINTS.json of named control points (Table I names)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"points file not found: {p}")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"points file {p}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise FormatError(f"points file {p}: expected an object of named points, got {type(data).__name__}")
    return data


def retarget_to_file(
    motion_path: PathLike,
    model_path: PathLike,
    output: PathLike,
    params: RetargetParams | None = None,
    *,
    side_by_side: bool = False,
    size: tuple[int, int] | None = None,
    background: str = "white",
    source: PathLike | None = None,
    edits: PathLike | list[Any] | None = None,
    progress: bool = True,
    pose_fps: float | None = None,
    pose_size: tuple[int, int] | None = None,
    fps: float | None = None,
    glb: str = "rig",
    correctives: int = 12,
    fit: str | None = None,
    **options: object,
) -> dict[str, Any]:
    """Retarget a motion file onto a model file and write the result, chosen by extension.

    ``params``: the retargeting options (:class:`~fishmocap.retarget.params.RetargetParams`,
    default ``RetargetParams()``); ``**options`` is shorthand for ``params.replace(**options)``.
    ``.json`` writes the explicit model's control points per output frame, ``.glb`` a
    glTF 2.0 binary with the animation, anything else a rendered video/GIF/WebP/PNG folder.
    ``motion_path`` may also be another tracker's pose file (DeepLabCut, SLEAP, movement,
    NWB; :func:`fishmocap.science.poseimport.load_pose_file`, with ``pose_fps`` and
    ``pose_size``), resampled to the model's axis counts.
    ``fps``: the output's rate (None: see :func:`write_animation`); ``glb``: ``"rig"``
    (skeleton + skin + ``correctives`` shape keys) or ``"exact"`` (morph targets).
    ``params.upright``: how a side-view picture follows the heading in rendered outputs
    (:mod:`fishmocap.retarget.upright`; None: ``mirror`` for pictures, ``rotate`` for 3D);
    .glb and .json keep the rotation (a skin cannot mirror).
    ``fit``: the rendered outputs' framing (:func:`fishmocap.render.camera.parse_fit`).
    ``angles="auto"``: the mode of :func:`fishmocap.retarget.distortion.pick_angles`
    (returned as ``"angles"``, with each mode's probe as ``"angles_probe"``).
    """
    # late: each job imports only its own stages (`fishmocap capture` stays light)
    from .io.modelfile import load_model
    from .io.motionfile import load_motion
    from .render.camera import parse_fit
    from .science.poseimport import is_pose_file, load_pose_file

    p = params or RetargetParams()
    if options:
        p = p.replace(**options)  # checked before any file is read
    if is_pose_file(motion_path):  # resampled to the model's axis counts, so the model first
        if not Path(motion_path).is_file():
            raise FileNotFoundError(f"pose file not found: {motion_path}")
        model = load_model(model_path)
        motion = load_pose_file(
            motion_path, fps=pose_fps, size=pose_size, u_num=model.rest.u_num, l_num=model.rest.l_num
        )
    else:
        motion = load_motion(motion_path)
        model = None
    bg = background if isinstance(background, str) and os.path.isfile(background) else None
    parse_fit(fit)  # a bad --fit fails before any work
    check_outputs(
        {"output": output},
        {
            "motion file": motion_path,
            "model file": model_path,
            "edits file": _input_file(edits),
            "source video": source if source is not None else (motion.source.path or None),
            "background picture": bg,
        },
    )
    if model is None:
        model = load_model(model_path)
    edit_list = _load_edits(edits)
    picked = None
    if p.angles == "auto":  # the mode that folds / distorts this model least on this motion
        angles, picked = pick_angles(motion, model, deform=p.deform)
        p = p.replace(angles=angles)

    def retarget(target: TargetModel) -> Animation:  # the same options for the model and its mirror
        return retarget_motion(motion, target, p, edits=edit_list, progress=progress)

    anim = retarget(model)
    shown = anim
    name = Path(output).name.lower()
    if not name.endswith((".glb", ".json")):
        if resolve_upright(model, p.upright) == "mirror":
            shown = upright_blend(model, anim, retarget(mirror_model(model)))
    written = write_animation(
        model,
        shown,
        output,
        motion=motion,
        size=size,
        background=background,
        side_by_side=side_by_side,
        source=source,
        progress=progress,
        fps=fps,
        glb=glb,
        correctives=correctives,
        fit=fit,
    )
    return {
        **written,
        "animation": anim,
        "distortion": distortion_report(model, anim),
        "angles": p.angles,
        "angles_probe": picked,
    }


def write_animation(
    model: TargetModel,
    anim: Animation,
    output: PathLike,
    *,
    motion: Motion | None = None,
    size: tuple[int, int] | None = None,
    background: str = "white",
    side_by_side: bool = False,
    source: PathLike | None = None,
    progress: bool = True,
    fps: float | None = None,
    glb: str = "rig",
    correctives: int = 12,
    fit: str | None = None,
) -> dict[str, Any]:
    """Write an already retargeted animation, the format chosen by ``output``'s extension.

    ``fps``: the output's rate. A video's is resampled over the source's duration
    (None: the animation's rate up to 60 fps, GIF 50 — it plays at the source's speed
    either way); a .glb's key rate (None: the source's rate for the rig, every output
    frame for the exact layout); ignored for .json. Returns ``{"frames": …, "fps": …}``:
    the frames (or keys) written and their rate (and ``"glb"``: the export's ``GlbInfo``).
    """
    out = Path(output)
    name = out.name.lower()
    if name.endswith(".json"):
        # late: each job imports only its own stages (`fishmocap capture` stays light)
        from .io.animationfile import save_controls_json

        save_controls_json(anim, out, motion=motion)
        return {"frames": anim.n_frames, "fps": anim.fps}
    elif name.endswith(".glb"):
        # late: each job imports only its own stages (`fishmocap capture` stays light)
        from .render.gltf import export_glb

        if glb not in ("rig", "exact"):
            raise FishmocapError(f"glb layout: expected 'rig' or 'exact', got {glb!r}")
        info = export_glb(model, anim, out, rig=glb == "rig", fps=fps, correctives=correctives)
        return {"frames": info.n_frames, "fps": info.fps, "glb": info}
    else:
        # late: each job imports only its own stages (`fishmocap capture` stays light)
        from .render.animate import render_animation

        return render_animation(
            model,
            anim,
            out,
            motion=motion,
            size=size,
            background=background,
            side_by_side=side_by_side,
            source=source,
            progress=progress,
            fps=fps,
            fit=fit,
        )


def _input_file(value: Any) -> PathLike | None:
    """A path argument that names an input file (not a camera index, a dict or a list)."""
    return value if isinstance(value, (str, os.PathLike)) else None


def _load_edits(edits: PathLike | list[Any] | None) -> list[Any] | None:
    if edits is None:
        return None
    # late: each job imports only its own stages (`fishmocap capture` stays light)
    from .retarget import edits as edits_mod

    if isinstance(edits, list):
        return edits
    return edits_mod.load_edits(edits)


def run_demo(
    outdir: PathLike, *, progress: bool = True, seconds: float = 6.0, seed: int = 7, fps: float | None = None
) -> dict[str, Path]:
    """The whole pipeline on the bundled default: synthetic video → capture → model → retarget."""
    from importlib import resources

    # late: each job imports only its own stages (`fishmocap capture` stays light)
    from .capture.pipeline import CaptureParams
    from .io.motionfile import save_motion
    from .synth import generate_fish_video

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    outputs: dict[str, Path] = {}

    def say(msg: str) -> None:
        print(msg, flush=True)  # stage lines always; ``progress`` only switches the bars

    say(f"[1/4] generating a {seconds:g} s synthetic top-view fish video (960x544) …")
    video = out / "synthetic_fish.mp4"
    synth = generate_fish_video(video, width=960, height=544, fps=30.0, seconds=seconds, seed=seed)
    truth_path = out / "synthetic_fish.truth.motion.json"
    save_motion(synth.truth, truth_path)
    outputs["video"] = video
    outputs["truth"] = truth_path

    say("[2/4] capturing its motion (paper §III–IV) …")
    motion_path = out / "fish.motion.json"
    overlay_path = out / "capture_overlay.mp4"
    summary = capture_to_files(video, CaptureParams(), motion_path, overlay=overlay_path, progress=progress)
    motion = summary.load()
    outputs["motion"] = motion_path
    outputs["overlay"] = overlay_path
    say(f"      tracked {summary.n_tracked}/{summary.n_frames} frames")
    # late: each job imports only its own stages (`fishmocap capture` stays light)
    from .synth.score import score_capture

    sc = score_capture(motion, synth.truth, body_length=synth.body_length, skip_seconds=1.0)
    say(
        f"      vs ground truth (after 1 s): head {sc.head_median:.2%} BL, tail {sc.tail_median:.2%} BL, "
        f"axis {sc.axis_mean:.2%} BL, fins {sc.fin_median:.2%} BL, m_dir {sc.m_dir_median_deg:.1f}° "
        f"(medians; tracked {sc.tracked_fraction:.1%})"
    )

    say("[3/4] building a target model from the bundled cartoon fish (Twemoji, CC-BY 4.0) …")
    picture = resources.files("fishmocap") / "data" / "cartoon_fish.png"
    with resources.as_file(picture) as pic:
        model_path = out / "cartoon_fish.fishmodel"
        preview_path = out / "cartoon_fish_preview.png"
        model = model_to_files(pic, model_path, preview=preview_path)
    outputs["model"] = model_path
    outputs["preview"] = preview_path
    say(f"      {model.n_vertices} vertices, {model.n_triangles} triangles")

    say("[4/4] retargeting the motion onto it (paper §V) and rendering …")
    anim_path = out / "cartoon_fish_side_by_side.mp4"
    info = retarget_to_file(motion_path, model_path, anim_path, side_by_side=True, progress=progress, fps=fps)
    outputs["animation"] = anim_path
    glb_path = out / "cartoon_fish.glb"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        g = write_animation(model, info["animation"], glb_path, motion=motion, progress=False)["glb"]
    say(
        f"      glTF rig: {g.n_bones} bones, {g.n_targets} corrective shape keys, keys at {g.fps:g} fps "
        f"(import into a {g.fps:g} fps Blender scene); vertex error median "
        f"{100 * g.median_error_fraction:.2f} % BL"
    )
    for w in caught:  # one plain line each, not a warning with a source line
        say(f"      note: {w.message}")
    outputs["glTF"] = glb_path
    return outputs


__all__ = [
    "CaptureSummary",
    "FishmocapError",
    "capture_to_files",
    "load_points",
    "model_to_files",
    "retarget_to_file",
    "run_demo",
    "write_animation",
]
