"""Render a retargeted :class:`~fishmocap.animation.Animation` to a video, GIF, WebP or PNGs.

Optionally on the source video, or side by side with the source and its capture overlay
(the paper's Fig. 6).
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from PIL import ImageColor
from tqdm import tqdm

from ..animation import Animation
from ..errors import FishmocapError
from ..io.sources import open_source
from ..model import TargetModel
from ..motion import Motion
from .camera import frame_camera
from .compose import side_by_side as compose_panels
from .gl import Renderer
from .overlay import draw_overlay
from .writers import FrameWriter, open_writer, playable_fps

PathLike = str | os.PathLike[str]


def parse_background(spec: str | None, size: tuple[int, int]) -> tuple[str, Any]:
    """``'white'``, ``'#203040'``, ``'none'``, ``'video'`` or a picture path → (kind, value).

    kind is ``'color'`` (an RGBA tuple of 0..1 floats), ``'video'`` or ``'image'`` (an RGB
    array resized to ``size``).
    """
    if spec is None or spec.lower() in ("none", "transparent"):
        return "color", (0.0, 0.0, 0.0, 0.0)
    if spec.lower() in ("video", "source"):
        return "video", None
    try:
        rgb = ImageColor.getrgb(spec)
        return "color", (rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, 1.0)
    except ValueError:
        pass
    p = Path(spec)
    if not p.is_file():
        raise FishmocapError(
            f"background {spec!r}: not a colour name, #rrggbb, 'video', 'none' or an existing picture"
        )
    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if img is None:
        raise FishmocapError(f"background {spec!r}: cannot read the picture")
    img = cv2.cvtColor(cv2.resize(img, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
    return "image", img


def _source_frames(path: str, indices: np.ndarray) -> Iterator[np.ndarray]:
    """Yield the source frame for each (non-decreasing) integer index, decoding once."""
    with open_source(path) as src:
        it = iter(src)
        current = None
        pos = -1
        for idx in indices:
            while pos < idx:
                try:
                    frame = next(it)
                except StopIteration:
                    break
                current, pos = frame.image, frame.index
            if current is None:
                raise FishmocapError(f"source {path!r}: no frame to show for index {int(idx)}")
            yield current


class _BackgroundWriter:
    """Feed a :class:`~fishmocap.render.writers.FrameWriter` from a worker thread.

    Encoding (x264 releases the GIL) then overlaps rendering and composing the next frame.
    Frames passed to :meth:`write` must not be modified afterwards. An error in the worker
    is raised by the next :meth:`write` or at exit; leaving the block with an exception
    stops the worker without writing the rest (the caller's ``with`` aborts the writer).
    """

    def __init__(self, writer: FrameWriter, depth: int = 2) -> None:
        self._writer = writer
        self._q: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="fishmocap-encode", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            frame = self._q.get()
            if frame is None:
                return
            if self._error is not None:
                continue  # drain after a failure
            try:
                self._writer.write(frame)
            except BaseException as exc:  # noqa: BLE001 - handed to the producer
                self._error = exc

    def write(self, frame: np.ndarray) -> None:
        if self._error is not None:
            raise self._error
        self._q.put(frame)

    def __enter__(self) -> _BackgroundWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self._q.put(None)
        self._thread.join()
        if exc_type is None and self._error is not None:
            raise self._error


def render_animation(
    model: TargetModel,
    anim: Animation,
    output: PathLike,
    *,
    motion: Motion | None = None,
    size: tuple[int, int] | None = None,
    background: str | None = "white",
    side_by_side: bool = False,
    source: PathLike | None = None,
    progress: bool = True,
    fps: float | None = None,
    fit: str | None = None,
) -> dict[str, Any]:
    """Render ``anim`` and write ``output`` (format by extension, atomic); returns the
    ``frames`` written and their ``fps``.

    ``fps``: the output's frame rate; the animation is resampled to it over the source's
    duration, so the output plays at the source's speed whatever the rate. None: the
    animation's own rate (the source's × (interp + 1)) up to what the format plays as
    written (:func:`~fishmocap.render.writers.playable_fps`: 60, GIF 50), e.g. 60 fps
    for a 30 fps source with interp 5, not 180.

    ``fit``: the framing (:func:`~fishmocap.render.camera.parse_fit`: ``follow[:F]``,
    ``all`` or ``none``). None: ``follow`` at 0.6 of the width, but ``none`` on the source
    video (``background='video'``), where the character sits on the fish; a fit asked for
    on the video zooms the video with the camera.
    """
    out_fps = playable_fps(output, anim.fps) if fps is None else float(fps)
    anim = anim.resampled(out_fps)

    if size is None:
        if motion is not None:
            size = (motion.source.width, motion.source.height)
        else:
            size = (
                int(round(anim.world_size[0] / anim.scale_k)),
                int(round(anim.world_size[1] / anim.scale_k)),
            )
    size = (int(size[0]) + int(size[0]) % 2, int(size[1]) + int(size[1]) % 2)
    kind, value = parse_background(background, size)
    need_source = kind == "video" or side_by_side
    src_path: str | None = None
    if need_source:
        src_path = str(source) if source is not None else (motion.source.path if motion else None)
        if not src_path or not (Path(src_path).exists() or str(src_path).isdigit()):
            raise FishmocapError(
                f"source video {src_path!r} not found; pass --source with the video the motion came from"
            )
    camera = frame_camera(
        anim.vertices,
        world_size=(float(anim.world_size[0]), float(anim.world_size[1])),
        fps=out_fps,
        fit=fit if fit is not None or kind != "video" else "none",
    )
    renderer = Renderer(
        model,
        size=size,
        world_size=anim.world_size,
        background=value if kind == "color" else (1.0, 1.0, 1.0, 1.0),
    )
    n = len(anim.times)
    src_idx = np.floor(np.asarray(anim.source_index) + 1e-6).astype(np.int64)
    frames_iter: Iterator[np.ndarray | None] = (
        _source_frames(src_path, src_idx) if src_path else iter([None] * n)
    )
    poses = {f.index: f.pose for f in motion.frames} if motion is not None else {}
    out_size = size
    compose: Callable[..., np.ndarray] | None = None
    if side_by_side:
        compose = compose_panels
        probe = compose(np.zeros((size[1], size[0], 3), np.uint8), np.zeros((size[1], size[0], 4), np.uint8))
        out_size = (probe.shape[1], probe.shape[0])
    rgba_buf = np.empty((size[1], size[0], 4), np.uint8)  # composed at once: reusable
    left_key: tuple[int, int] | None = None
    left: np.ndarray | None = None
    with open_writer(output, fps=float(anim.fps), size=out_size) as writer:
        with _BackgroundWriter(writer) as bg_writer:
            for i in tqdm(range(n), desc="rendering", unit="frame", disable=not progress):
                src_frame = next(frames_iter)
                bg_img = None
                if kind == "video" and src_frame is not None:
                    bg_img = src_frame
                    if (src_frame.shape[1], src_frame.shape[0]) != size:
                        bg_img = cv2.resize(src_frame, size, interpolation=cv2.INTER_AREA)
                    if not camera.is_identity:  # the video moves with the camera
                        m = camera.pixel_affine(i, size)
                        bg_img = cv2.warpAffine(bg_img, m, size, flags=cv2.INTER_LINEAR)
                elif kind == "image":
                    bg_img = value
                if compose is not None and src_frame is not None:
                    shown = camera.apply(i, anim.vertices[i])
                    rgba = renderer.render(shown, background_image=bg_img, out=rgba_buf)
                    # several output frames share a source frame (interpolated frames):
                    # draw its capture overlay once
                    key = (id(src_frame), int(src_idx[i]))
                    if key != left_key or left is None:
                        left = draw_overlay(src_frame, poses.get(int(src_idx[i])))
                        left_key = key
                    bg_writer.write(compose(left, rgba))
                else:  # the writer thread may still hold the previous frame: a new array
                    shown = camera.apply(i, anim.vertices[i])
                    bg_writer.write(renderer.render(shown, background_image=bg_img))
    close = getattr(renderer, "close", None)
    if close:
        close()
    return {"frames": n, "fps": float(anim.fps), "camera": camera}
