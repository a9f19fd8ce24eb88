"""Offscreen renderer of a deformed target model: moderngl over EGL, with a CPU fallback.

The view is orthographic from the top: the world rectangle ``(0, 0)–(w, h)`` (x right,
y down, z toward the viewer, see :class:`~fishmocap.animation.Animation`) fills the output
image. Picture models are drawn as flat textured meshes in triangle order with alpha
blending; 3D models get a depth test and two-sided Lambert + ambient lighting with vertex
normals recomputed from the deformed vertices every frame.

Alpha handling: textures are straight alpha (as PNGs are); they are premultiplied once at
upload so that bilinear/mipmap filtering does not bleed the colour of transparent texels
into the edges, blending is premultiplied "over", and the output is straight alpha again.

One EGL context is created per process, on first use, and shared by every
:class:`Renderer`; each renderer allocates its buffers once and only *writes* them per frame.
Use a renderer from one thread.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from ..errors import FishmocapError, RenderError
from ..model import TargetModel
from .glbackend import _GLBackend, _shared_context, gl_available
from .lod import mesh_lod, picture_lod
from .raster import CpuRasterizer
from .shading import (
    AMBIENT,
    DEFAULT_MESH_COLOR,
    LIGHT_DIR,
    _normalize_rows,
    _normals_kernel,
    premultiply,
    unpremultiply,
    vertex_normals,
)

# the names users import from here (the constants and helpers live in .shading, the GL
# context and backend in .glbackend)
__all__ = [
    "AMBIENT",
    "DEFAULT_MESH_COLOR",
    "LIGHT_DIR",
    "RenderError",
    "Renderer",
    "_shared_context",
    "gl_available",
    "premultiply",
    "unpremultiply",
    "vertex_normals",
]

Backend = Literal["auto", "gl", "cpu"]

_warned_fallback = False  # the CPU fallback warns once per process


def _parse_color(value: Sequence[float], name: str) -> tuple[float, float, float, float]:
    """(r, g, b[, a]): floats in 0..1, or ints in 0..255 (all ints) → straight RGBA 0..1."""
    vals = list(value)
    if len(vals) not in (3, 4):
        raise RenderError(f"{name}: expected (r, g, b) or (r, g, b, a), got {tuple(vals)!r}")
    all_int = all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in vals)
    arr = np.asarray(vals, dtype=np.float64)
    if all_int:
        arr = arr / 255.0
    if not np.all(np.isfinite(arr)) or arr.min() < 0.0 or arr.max() > 1.0:
        raise RenderError(f"{name}: expected floats in 0..1 or ints in 0..255, got {tuple(vals)!r}")
    if arr.size == 3:
        arr = np.append(arr, 1.0)
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def _check_image(img: Any, name: str) -> np.ndarray:
    arr = np.asarray(img)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] not in (3, 4) or arr.size == 0:
        raise RenderError(
            f"{name}: expected an RGB or RGBA uint8 image (H, W, 3|4), got {arr.dtype} {arr.shape}"
        )
    return np.ascontiguousarray(arr[:, :, :3])


class Renderer:
    """Offscreen top-view renderer of one target model.

    Parameters
    ----------
    model : TargetModel
        Picture model (flat, textured, alpha-blended in triangle order) or 3D model (depth
        test, two-sided Lambert + ambient, texture / vertex colours / a default colour).
    size : (W, H) int
        Output image size in pixels.
    world_size : (w, h) float
        The world rectangle (animation units) that fills the output; x right, y down.
    background : (r, g, b[, a]) or (H, W, 3|4) uint8 image or None, keyword-only
        Clear colour (floats 0..1, or ints 0..255), a fixed picture stretched over the
        output (its alpha is ignored), or None for transparent. Default None.
    backend : {'auto', 'gl', 'cpu'}
        'gl' needs an EGL context (raises :class:`RenderError` otherwise); 'cpu' is the
        numba rasteriser of :mod:`fishmocap.render.raster`; 'auto' takes GL when it can and
        otherwise falls back to the CPU with a one-time warning.
    samples : int or None
        MSAA samples for GL (0 = off; clamped to what the driver offers). None (default):
        4 on a GPU, 0 on a software rasteriser (llvmpipe), where 4x MSAA costs ~8x the
        frame time. The CPU backend does not antialias.
    shading : bool or None
        Light the mesh (default: only 3D models).
    lod : bool
        Draw the model through a coarser mesh matched to its size on screen
        (:mod:`fishmocap.render.lod`: a picture's outline triangulated again with edges of
        ~7 px, within 0.1 px of its own; a 3D mesh decimated to ~4 px edges; the live loop
        uses it, since a software rasteriser pays per triangle). ``render`` still takes
        the model's vertices. No effect where it would not save a third of the triangles.

    Attributes
    ----------
    backend : str
        'gl' or 'cpu', whichever was chosen.
    samples : int
        MSAA samples in use (0 for the CPU backend).
    lod : RenderLOD or None
        The level-of-detail mesh drawn, if any.
    n_triangles : int
        Triangles drawn per frame.
    """

    def __init__(
        self,
        model: TargetModel,
        *,
        size: tuple[int, int],
        world_size: tuple[float, float],
        background: Sequence[float] | np.ndarray | None = None,
        backend: Backend = "auto",
        samples: int | None = None,
        shading: bool | None = None,
        lod: bool = False,
    ) -> None:
        global _warned_fallback
        if not isinstance(model, TargetModel):
            raise RenderError(f"model: expected a TargetModel, got {type(model).__name__}")
        try:
            width, height = (int(v) for v in size)
        except (TypeError, ValueError):
            raise RenderError(f"size: expected (W, H) integers, got {size!r}") from None
        if width < 1 or height < 1 or width > 16384 or height > 16384:
            raise RenderError(f"size: expected 1..16384 pixels each, got {size!r}")
        try:
            ww, wh = (float(v) for v in world_size)
        except (TypeError, ValueError):
            raise RenderError(f"world_size: expected (w, h) numbers, got {world_size!r}") from None
        if not (np.isfinite(ww) and np.isfinite(wh) and ww > 0 and wh > 0):
            raise RenderError(f"world_size: expected positive (w, h), got {world_size!r}")
        if backend not in ("auto", "gl", "cpu"):
            raise RenderError(f"backend: expected 'auto', 'gl' or 'cpu', got {backend!r}")

        self.model = model
        self.size = (width, height)
        self.world_size = (ww, wh)
        self.is_3d = model.is_3d
        self.lod = None
        if lod:
            make_lod = mesh_lod if model.is_3d else picture_lod
            self.lod = make_lod(model, min(width / ww, height / wh))
        tri_src = model.triangles if self.lod is None else self.lod.triangles
        self._triangles = np.ascontiguousarray(tri_src, dtype=np.int32)
        self.n_triangles = len(self._triangles)
        self._shading = self.is_3d if shading is None else bool(shading)
        # depth range: generous, so that a 3D model never hits the near/far planes
        extent = float(np.ptp(model.vertices, axis=0).max()) if model.n_vertices else 1.0
        self._z_scale = 4.0 * max(ww, wh, extent)

        self._clear: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._bg_image: np.ndarray | None = None
        if background is not None:
            if isinstance(background, np.ndarray) and background.ndim == 3:
                self._bg_image = _check_image(background, "background")
                self._clear = (0.0, 0.0, 0.0, 1.0)
            else:
                self._clear = _parse_color(background, "background")  # type: ignore[arg-type]
        self._opaque = self._clear[3] >= 1.0

        n = model.n_vertices
        texture = None
        if model.texture is not None and model.uvs is not None:
            tex = np.asarray(model.texture)
            if tex.dtype != np.uint8 or tex.ndim != 3 or tex.shape[2] not in (3, 4):
                raise RenderError(f"model.texture: expected RGBA uint8, got {tex.dtype} {tex.shape}")
            if tex.shape[2] == 3:
                tex = np.concatenate([tex, np.full(tex.shape[:2] + (1,), 255, np.uint8)], axis=2)
            texture = np.ascontiguousarray(premultiply(tex))
        uvs = (
            np.asarray(model.uvs, dtype=np.float32) if model.uvs is not None else np.zeros((n, 2), np.float32)
        )
        if model.colors is not None:
            col = np.asarray(model.colors, dtype=np.float32)
            if col.shape != (n, 4):
                raise RenderError(f"model.colors: expected ({n}, 4), got {col.shape}")
            col = col / 255.0
        else:
            col = np.tile(np.asarray(DEFAULT_MESH_COLOR, np.float32), (n, 1))
        col[:, :3] *= col[:, 3:4]  # premultiplied, as the texture
        if self.lod is not None:  # the drawn vertices: combinations of the model's
            L = self.lod
            col = np.einsum("ij,ijk->ik", L.weights, col[L.index]).astype(np.float32)
            uvs = L.uvs if L.uvs is not None else np.zeros((L.n_vertices, 2), np.float32)
            n = L.n_vertices
            self._lod_out = {d: np.empty((n, d), np.float64) for d in (2, 3)}
            if self.is_3d:
                self._model_pos = np.array(model.vertices, dtype=np.float32)
                self._model_rest_z = self._model_pos[:, 2].copy()
                self._model_tris = np.ascontiguousarray(model.triangles, dtype=np.int32)
                self._model_normals = np.empty_like(self._model_pos)
        self._positions = np.zeros((n, 3), dtype=np.float32)
        if self.is_3d:
            rest = model.vertices if self.lod is None else self.lod.positions(model.vertices)
            self._positions[:, 2] = rest[:, 2]
        self._rest_z = self._positions[:, 2].copy()
        self._normals = np.empty_like(self._positions)

        common = dict(
            size=self.size,
            world_size=self.world_size,
            z_scale=self._z_scale,
            triangles=self._triangles,
            uvs=uvs,
            colors=np.ascontiguousarray(col),
            texture=texture,
            use_light=self._shading,
            use_depth=self.is_3d,
        )
        self._impl: Any = None
        if backend in ("auto", "gl"):
            try:
                self._impl = _GLBackend(samples=samples, **common)  # type: ignore[arg-type]
                self.backend = "gl"
                self.samples = self._impl.samples
            except FishmocapError as exc:
                if backend == "gl":
                    raise
                if not _warned_fallback:
                    _warned_fallback = True
                    warnings.warn(
                        f"{exc}; rendering on the CPU instead (slower)",
                        RuntimeWarning,
                        stacklevel=2,
                    )
        if (
            self._impl is not None  # GL
            and self._bg_image is not None
            and self._bg_image.shape[:2] != (height, width)
        ):
            # drawn once at the output size, so that every frame can take the cheap
            # bounding-box path (the same pixels: texel centres sample exactly)
            self._bg_image = self._impl.stretch_background(self._bg_image)
        if self._impl is None:
            self._impl = CpuRasterizer(**common)  # type: ignore[arg-type]
            self.backend = "cpu"
            self.samples = 0

    # ----------------------------------------------------------------------------------

    def _prepare(self, vertices: Any) -> tuple[np.ndarray, np.ndarray | None]:
        v = np.asarray(vertices)
        n = self.model.n_vertices
        if v.ndim != 2 or v.shape[0] != n or v.shape[1] not in (2, 3):
            raise RenderError(f"vertices: expected ({n}, 2) or ({n}, 3), got {v.shape}")
        lod_normals = None
        if self.lod is not None:
            if self._shading and self.is_3d:
                # Lit through the model's own normals, interpolated as the positions are:
                # the level of detail then changes the outline only, not the shading.
                full = self._model_pos
                if v.shape[1] == 3:
                    full[:] = v
                else:  # the model's rest z, whatever an earlier frame gave
                    full[:, :2] = v
                    full[:, 2] = self._model_rest_z
                _normals_kernel(full, self._model_tris, self._model_normals)
                lod_normals = self.lod.positions(self._model_normals, out=self._normals)
                _normalize_rows(lod_normals)
            v = self.lod.positions(v, out=self._lod_out[v.shape[1]])
        pos = self._positions
        if v.shape[1] == 3:
            pos[:] = v
        else:
            pos[:, :2] = v
            pos[:, 2] = self._rest_z
        if not np.all(np.isfinite(pos)):
            raise RenderError("vertices: contain non-finite coordinates")
        normals = None
        if lod_normals is not None:
            normals = lod_normals
        elif self._shading:  # triangles checked once at construction: the kernel directly
            normals = self._normals
            _normals_kernel(pos, self._triangles, normals)
        return pos, normals

    def render(
        self,
        vertices: Any,
        *,
        background_image: np.ndarray | None = None,
        readback: bool = True,
        out: np.ndarray | None = None,
        full_frame: bool = False,
        reuse_out: bool = False,
    ) -> np.ndarray:
        """Draw the model with the given vertex positions.

        Parameters
        ----------
        vertices : (V, 2) or (V, 3) float array
            World positions (x right, y down, z toward the viewer); a 3D model given two
            columns keeps its rest z.
        background_image : (H', W', 3|4) uint8, optional
            This frame's background (e.g. the source video frame), stretched over the
            output; overrides the renderer's background for this frame.
        readback : bool
            False skips copying the image back from the GPU (benchmarks); the result is
            then an empty (0, 0, 4) array.
        out : (H, W, 4) uint8 C-contiguous array, optional
            Fill this array (and return it) instead of a new one: no per-frame allocation.
            It is overwritten completely.
        full_frame : bool
            GL: draw and read back the whole frame instead of only the model's bounding
            box (the same pixels, slower on a software rasteriser; for tests and
            benchmarks).
        reuse_out : bool
            ``out`` was filled by this renderer before and has not been changed since (a
            ring of output frames): only the previous model box is repainted with the
            background, not the whole frame (GL, plain-colour background).

        Returns
        -------
        (H, W, 4) uint8
            Straight-alpha RGBA, row 0 at the top (world y = 0).
        """
        pos, normals = self._prepare(vertices)
        bg = self._bg_image
        if background_image is not None:
            bg = _check_image(background_image, "background_image")
        if self._impl is None:
            raise RenderError("renderer: already closed")
        if out is not None:
            w, h = self.size
            if (
                not isinstance(out, np.ndarray)
                or out.dtype != np.uint8
                or out.shape != (h, w, 4)
                or not out.flags.c_contiguous
                or not out.flags.writeable
            ):
                raise RenderError(
                    f"out: expected a writable C-contiguous ({h}, {w}, 4) uint8 array, "
                    f"got {getattr(out, 'dtype', type(out).__name__)} {getattr(out, 'shape', '')}"
                )
        straight = bg is None and not self._opaque
        if self.backend == "gl":
            img = self._impl.draw(
                pos,
                normals,
                self._clear,
                bg,
                readback=readback,
                straight=straight,
                out=out,
                full_frame=full_frame,
                reuse_out=reuse_out and out is not None,
            )
            return np.zeros((0, 0, 4), np.uint8) if img is None else img
        img = self._impl.draw(pos, normals, self._clear, bg, readback=readback)
        if img is None:
            return np.zeros((0, 0, 4), np.uint8)
        if straight:
            unpremultiply(img)
        if out is not None:
            np.copyto(out, img)
            return out
        return img

    def close(self) -> None:
        """Release the GPU objects (the shared context stays)."""
        if self._impl is not None:
            release = getattr(self._impl, "release", None)
            if release is not None:
                release()
            self._impl = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
