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

import threading
import warnings
from collections.abc import Sequence
from typing import Any, Literal

import cv2
import numpy as np
from numba import njit

from ..errors import FishmocapError, MissingDependencyError
from ..model import TargetModel

__all__ = ["RenderError", "Renderer", "gl_available", "vertex_normals"]

Backend = Literal["auto", "gl", "cpu"]

#: Direction *toward* the light in world axes (x right, y down, z toward the viewer):
#: mostly from the viewer, a little from the top-left, so that relief reads in a top view.
LIGHT_DIR = np.array([-0.35, -0.45, 1.0]) / np.linalg.norm([-0.35, -0.45, 1.0])
AMBIENT = 0.35
#: Fallback colour of a 3D mesh with neither texture nor vertex colours (RGBA, 0..1).
DEFAULT_MESH_COLOR = (0.93, 0.55, 0.25, 1.0)
#: Pixels of margin around the projected bounding box of the vertices (see _GLBackend.draw).
BBOX_PAD = 2


class RenderError(FishmocapError):
    """The renderer cannot be set up or was given unusable input."""


# --------------------------------------------------------------------------------------
# shared EGL context
# --------------------------------------------------------------------------------------

_ctx_lock = threading.Lock()
_ctx_local = threading.local()  # one context per thread: an EGL context is current in one thread only
_ctx_error: str | None = None
_warned_fallback = False


def _shared_context() -> Any:
    """This thread's moderngl standalone EGL context (created once per thread), or raise RenderError.

    An EGL context can be current in only one thread, so a Renderer made in another thread
    (the editor's export worker, the live loop's render stage) gets a context of its own.
    """
    global _ctx_error
    ctx = getattr(_ctx_local, "ctx", None)
    if ctx is not None:
        return ctx
    with _ctx_lock:
        if _ctx_error is not None:
            raise RenderError(_ctx_error)
        try:
            import moderngl
        except ImportError as exc:  # pragma: no cover - moderngl is a core dependency
            _ctx_error = f"OpenGL rendering needs moderngl ({exc})"
            raise MissingDependencyError(_ctx_error) from exc
        try:
            ctx = moderngl.create_standalone_context(backend="egl", require=330)
        except Exception as exc:  # noqa: BLE001 - any EGL/driver failure means "no GL here"
            msg = " ".join(str(exc).split()) or type(exc).__name__
            _ctx_error = f"cannot create an OpenGL 3.3 EGL context: {msg}"
            raise RenderError(_ctx_error) from exc
        _ctx_local.ctx = ctx
        return ctx


class _NoGil:
    """The few GL calls that do the long work, called through ctypes, which releases
    Python's GIL while they run (moderngl holds it through its calls).

    With llvmpipe, a draw call shades the vertices and bins the triangles in the calling
    thread (0.5 ms for a 3 k-vertex picture, 3 ms for the 10.8 k-vertex Blub) and the
    readback waits for the rasteriser threads (2-3.5 ms): with the GIL held, every other
    Python thread of the process (the live loop's reader and capture threads, between
    their kernels) waited that long. Loaded once per process from libEGL; unavailable
    (``ok`` False) without it, and the callers then use moderngl's own calls.
    """

    def __init__(self) -> None:
        self.ok = False
        try:
            import ctypes
            import ctypes.util

            egl = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
            egl.eglGetProcAddress.restype = ctypes.c_void_p
            egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
            u, i, p = ctypes.c_uint, ctypes.c_int, ctypes.c_void_p

            def fn(name: str, *args: Any) -> Any:
                ptr = egl.eglGetProcAddress(name.encode())
                if not ptr:
                    raise AttributeError(name)
                return ctypes.CFUNCTYPE(None, *args)(ptr)

            self.finish = fn("glFinish")
            self.use_program = fn("glUseProgram", u)
            self.bind_vertex_array = fn("glBindVertexArray", u)
            self.draw_elements = fn("glDrawElements", u, i, u, p)
            self.ok = True
        except (OSError, AttributeError):
            pass

    def draw_triangles(self, prog: Any, vao: Any, n_indices: int) -> None:
        """``vao.render(TRIANGLES)`` of an indexed (uint32) vertex array, GIL released.

        moderngl binds the program and vertex array again on each of its own calls, so
        leaving them bound here disturbs nothing; the vertex array is unbound after (its
        element buffer must not follow another buffer bind)."""
        self.use_program(prog.glo)
        self.bind_vertex_array(vao.glo)
        self.draw_elements(0x0004, n_indices, 0x1405, None)  # GL_TRIANGLES, GL_UNSIGNED_INT
        self.bind_vertex_array(0)


_nogil: _NoGil | None = None


def _gl_nogil() -> _NoGil:
    global _nogil
    if _nogil is None:
        _nogil = _NoGil()
    return _nogil


def gl_available() -> bool:
    """True when an offscreen OpenGL 3.3 context can be made on this machine (EGL)."""
    try:
        _shared_context()
    except FishmocapError:
        return False
    return True


# --------------------------------------------------------------------------------------
# geometry helpers shared by both backends
# --------------------------------------------------------------------------------------


def vertex_normals(
    vertices: np.ndarray,
    triangles: np.ndarray,
) -> np.ndarray:
    """Area-weighted unit vertex normals of a triangle mesh (one numba pass).

    Parameters
    ----------
    vertices : (V, 3) float array
        Vertex positions (any units).
    triangles : (T, 3) int array

    Returns
    -------
    (V, 3) float32
        Unit normals; a vertex of only degenerate triangles gets (0, 0, 1). The sign
        follows the triangles' winding, which does not matter to two-sided lighting.
    """
    p = np.ascontiguousarray(vertices, dtype=np.float32)
    t = np.ascontiguousarray(triangles, dtype=np.int32)
    if p.ndim != 2 or p.shape[1] != 3 or t.ndim != 2 or t.shape[1] != 3:
        raise ValueError(
            f"vertex_normals: expected (V, 3) vertices and (T, 3) triangles, got {p.shape}, {t.shape}"
        )
    if len(t) and (t.min() < 0 or t.max() >= len(p)):
        raise ValueError("vertex_normals: a triangle indexes a vertex that does not exist")
    out = np.empty_like(p)
    _normals_kernel(p, t, out)  # one pass, GIL released: ~20x the sparse product's speed
    return out


@njit(cache=True, nogil=True)
def _normals_kernel(p, t, n):
    n[:] = 0.0
    for i in range(t.shape[0]):
        a, b, c = t[i, 0], t[i, 1], t[i, 2]
        ux, uy, uz = p[b, 0] - p[a, 0], p[b, 1] - p[a, 1], p[b, 2] - p[a, 2]
        vx, vy, vz = p[c, 0] - p[a, 0], p[c, 1] - p[a, 1], p[c, 2] - p[a, 2]
        fx, fy, fz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx  # 2 x area
        for v in (a, b, c):
            n[v, 0] += fx
            n[v, 1] += fy
            n[v, 2] += fz
    _normalize_rows(n)


@njit(cache=True, nogil=True)
def _normalize_rows(n):
    """Each row of ``n`` (V, 3) to unit length in place; a zero row becomes (0, 0, 1)."""
    for v in range(n.shape[0]):
        ln = np.sqrt(n[v, 0] * n[v, 0] + n[v, 1] * n[v, 1] + n[v, 2] * n[v, 2])
        if ln < 1e-20:
            n[v, 0], n[v, 1], n[v, 2] = 0.0, 0.0, 1.0
        else:
            n[v, 0] /= ln
            n[v, 1] /= ln
            n[v, 2] /= ln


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


def premultiply(rgba: np.ndarray) -> np.ndarray:
    """Straight-alpha RGBA uint8 (H, W, 4) → premultiplied RGBA uint8 (rounded)."""
    a = rgba[..., 3:4].astype(np.uint16)
    rgb = (rgba[..., :3].astype(np.uint16) * a + 127) // 255
    return np.concatenate([rgb.astype(np.uint8), rgba[..., 3:4]], axis=-1)


def unpremultiply(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied RGBA uint8 (H, W, 4) → straight alpha, in place; returns it.

    ``rgb * 255 / a`` rounded (float32), 0 where ``a == 0``: one numba pass, about 40x
    the speed of the numpy expression it replaced (same values, tested)."""
    if rgba.ndim != 3 or rgba.shape[2] != 4 or rgba.dtype != np.uint8:
        raise ValueError(f"unpremultiply: expected (H, W, 4) uint8, got {rgba.dtype} {rgba.shape}")
    _unpremultiply_kernel(rgba)
    return rgba


@njit(cache=True, nogil=True)
def _unpremultiply_kernel(rgba):
    h, w = rgba.shape[0], rgba.shape[1]
    for y in range(h):
        for x in range(w):
            a = rgba[y, x, 3]
            if a == 255:
                continue
            if a == 0:
                rgba[y, x, 0] = 0
                rgba[y, x, 1] = 0
                rgba[y, x, 2] = 0
                continue
            k = np.float32(255.0) / np.float32(a)
            for c in range(3):
                v = np.float32(rgba[y, x, c]) * k + np.float32(0.5)
                rgba[y, x, c] = 255 if v >= 255.0 else np.uint8(v)


# --------------------------------------------------------------------------------------
# GL backend
# --------------------------------------------------------------------------------------

_MESH_VS = """
#version 330
uniform vec2 world_size;
uniform float z_scale;
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
in vec4 in_color;
out vec3 v_normal;
out vec2 v_uv;
out vec4 v_color;
void main() {
    // world y grows downward; NDC y = -1 is the first row that read() returns,
    // so the image comes back top row first without a flip.
    vec2 ndc = in_pos.xy / world_size * 2.0 - 1.0;
    gl_Position = vec4(ndc, -in_pos.z / z_scale, 1.0);
    v_normal = in_normal;
    v_uv = in_uv;
    v_color = in_color;
}
"""

_MESH_FS = """
#version 330
uniform sampler2D tex;
uniform bool use_texture;
uniform bool use_light;
uniform vec3 light_dir;
uniform float ambient;
in vec3 v_normal;
in vec2 v_uv;
in vec4 v_color;
out vec4 f_color;
void main() {
    vec4 c = use_texture ? texture(tex, v_uv) : v_color;   // premultiplied
    if (c.a < 0.5 / 255.0) discard;                         // no depth for empty texels
    if (use_light) {
        float d = abs(dot(normalize(v_normal), light_dir)); // two-sided Lambert
        c.rgb *= ambient + (1.0 - ambient) * d;
    }
    f_color = c;
}
"""

_QUAD_VS = """
#version 330
in vec2 in_pos;
out vec2 v_uv;
void main() {
    v_uv = in_pos * 0.5 + 0.5;     // NDC y = -1 ↔ image row 0
    gl_Position = vec4(in_pos, 0.0, 1.0);
}
"""

_QUAD_FS = """
#version 330
uniform sampler2D tex;
in vec2 v_uv;
out vec4 f_color;
void main() {
    f_color = vec4(texture(tex, v_uv).rgb, 1.0);
}
"""


class _GLBackend:
    """GPU state of one renderer in the shared context: programs, buffers, framebuffers."""

    def __init__(
        self,
        *,
        size: tuple[int, int],
        world_size: tuple[float, float],
        z_scale: float,
        triangles: np.ndarray,
        uvs: np.ndarray,
        colors: np.ndarray,
        texture: np.ndarray | None,
        use_light: bool,
        use_depth: bool,
        samples: int | None,
    ) -> None:
        import moderngl

        self._mgl = moderngl
        ctx = _shared_context()
        self.ctx = ctx
        self.size = size
        self.use_depth = use_depth
        n_vertices = len(uvs)
        self._objects: list[Any] = []

        def keep(obj: Any) -> Any:
            self._objects.append(obj)
            return obj

        self.prog = keep(ctx.program(vertex_shader=_MESH_VS, fragment_shader=_MESH_FS))
        self.prog["world_size"].value = (float(world_size[0]), float(world_size[1]))
        self.prog["z_scale"].value = float(z_scale)
        self._set("use_texture", texture is not None)
        self._set("use_light", use_light)
        self._set("light_dir", tuple(float(v) for v in LIGHT_DIR))
        self._set("ambient", float(AMBIENT))
        self._set("tex", 0)

        # dynamic buffers: allocated once, written every frame
        self.pos_buf = keep(ctx.buffer(reserve=n_vertices * 12, dynamic=True))
        self.nrm_buf = keep(ctx.buffer(reserve=n_vertices * 12, dynamic=True))
        uv_buf = keep(ctx.buffer(np.ascontiguousarray(uvs, dtype="f4").tobytes()))
        col_buf = keep(ctx.buffer(np.ascontiguousarray(colors, dtype="f4").tobytes()))
        idx_buf = keep(ctx.buffer(np.ascontiguousarray(triangles, dtype="i4").tobytes()))
        content = []
        for buf, fmt, name in (
            (self.pos_buf, "3f", "in_pos"),
            (self.nrm_buf, "3f", "in_normal"),
            (uv_buf, "2f", "in_uv"),
            (col_buf, "4f", "in_color"),
        ):
            if name in self.prog:  # the compiler may drop an attribute this model never uses
                content.append((buf, fmt, name))
        self.vao = keep(ctx.vertex_array(self.prog, content, idx_buf, index_element_size=4))
        self._n_indices = int(np.asarray(triangles).size)
        self._nogil = _gl_nogil()

        self.tex = None
        if texture is not None:
            self.tex = keep(ctx.texture((texture.shape[1], texture.shape[0]), 4, texture.tobytes()))
            self.tex.build_mipmaps()
            self.tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            self.tex.repeat_x = False
            self.tex.repeat_y = False

        self.quad_prog = keep(ctx.program(vertex_shader=_QUAD_VS, fragment_shader=_QUAD_FS))
        quad = np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4")
        self.quad_vao = keep(
            ctx.vertex_array(self.quad_prog, [(keep(ctx.buffer(quad.tobytes())), "2f", "in_pos")])
        )
        self.bg_tex: Any = None

        if samples is None:  # MSAA only where it is cheap: not on a software rasteriser
            renderer = str(ctx.info.get("GL_RENDERER", "")).lower()
            soft = any(k in renderer for k in ("llvmpipe", "softpipe", "swiftshader", "software"))
            samples = 0 if soft else 4
        samples = int(min(max(samples, 0), ctx.max_samples))
        self.resolve_fbo = None
        if samples > 0:
            self.fbo = keep(
                ctx.framebuffer(
                    color_attachments=[keep(ctx.renderbuffer(size, 4, samples=samples))],
                    depth_attachment=keep(ctx.depth_renderbuffer(size, samples=samples)),
                )
            )
            self.resolve_fbo = keep(ctx.framebuffer(color_attachments=[keep(ctx.renderbuffer(size, 4))]))
        else:
            self.fbo = keep(
                ctx.framebuffer(
                    color_attachments=[keep(ctx.renderbuffer(size, 4))],
                    depth_attachment=keep(ctx.depth_renderbuffer(size)),
                )
            )
        self.samples = samples
        self.world_size = (float(world_size[0]), float(world_size[1]))
        self._clear_cache: dict[Any, int] = {}
        self._filled: dict[int, tuple[np.ndarray, int, tuple[int, int, int, int]]] = {}
        self._rect_buf = np.empty(size[0] * size[1] * 4, np.uint8)  # box readback

    def _set(self, name: str, value: Any) -> None:
        if name in self.prog:
            self.prog[name].value = value

    def _upload_background(self, image: np.ndarray) -> None:
        h, w = image.shape[:2]
        if self.bg_tex is None or self.bg_tex.size != (w, h):
            if self.bg_tex is not None:
                self.bg_tex.release()
            self.bg_tex = self.ctx.texture((w, h), 3, alignment=1)
            self.bg_tex.filter = (self._mgl.LINEAR, self._mgl.LINEAR)
            self.bg_tex.repeat_x = False
            self.bg_tex.repeat_y = False
        self.bg_tex.write(np.ascontiguousarray(image), alignment=1)

    def _upload_background_rect(self, image: np.ndarray, rect: tuple[int, int, int, int]) -> None:
        """Write only ``rect`` (grown by one texel) of a same-size background frame."""
        h, w = image.shape[:2]
        if self.bg_tex is None or self.bg_tex.size != (w, h):
            self._upload_background(image)
            return
        x, y, rw, rh = rect
        x0, y0 = max(x - 1, 0), max(y - 1, 0)
        x1, y1 = min(x + rw + 1, w), min(y + rh + 1, h)
        self.bg_tex.write(
            np.ascontiguousarray(image[y0:y1, x0:x1]),
            viewport=(x0, y0, x1 - x0, y1 - y0),
            alignment=1,
        )

    # -- per-frame drawing ---------------------------------------------------------------
    #
    # A frame is drawn only inside the model's screen-space bounding box (padded): the
    # viewport stays the whole output (the same projection, so the same rasterised
    # pixels), a scissor box limits clearing, shading and the readback to the box, and
    # the rest of the output is filled on the CPU with what the GL would have drawn there
    # (the clear colour, or the same-size background frame). On a software rasteriser
    # (llvmpipe) the cost scales with the pixels touched and read back, so a fish that
    # covers a fifth of the frame costs about a fifth. ``full_frame=True`` draws and reads
    # everything (the reference the tests compare against).

    def _bbox(self, positions: np.ndarray) -> tuple[int, int, int, int]:
        """(x, y, w, h) window rectangle holding every vertex, padded; w or h may be 0."""
        w, h = self.size
        sx, sy = w / self.world_size[0], h / self.world_size[1]
        if len(positions) == 0:
            return (0, 0, 0, 0)
        lo = positions[:, :2].min(axis=0)
        hi = positions[:, :2].max(axis=0)
        pad = BBOX_PAD
        x0 = max(int(np.floor(lo[0] * sx)) - pad, 0)
        y0 = max(int(np.floor(lo[1] * sy)) - pad, 0)
        x1 = min(int(np.ceil(hi[0] * sx)) + pad, w)
        y1 = min(int(np.ceil(hi[1] * sy)) + pad, h)
        return (x0, y0, max(x1 - x0, 0), max(y1 - y0, 0))

    def _fill_outside(self, out: np.ndarray, fill: int, rect: tuple[int, int, int, int]) -> None:
        """Give ``out`` the clear value everywhere the read-back of ``rect`` will not cover.

        A caller that passes the same ``out`` array again (the live loop's ring of frames)
        had it filled by us last time, except the previous box: only that box is filled
        again, not the whole frame (0.25 ms and 2 MB of writes at 960x544 saved)."""
        key = id(out)
        known = self._filled.get(key)
        px = out.view(np.uint32)[..., 0]
        if known is not None and known[0] is out and known[1] == fill:
            x, y, rw, rh = known[2]
            px[y : y + rh, x : x + rw] = fill
        else:
            px.fill(fill)
            if len(self._filled) > 8:
                self._filled.clear()
        self._filled[key] = (out, fill, rect)

    def _clear_pixel(self, clear_color: tuple[float, float, float, float], straight: bool) -> int:
        """The RGBA8 value (as one native uint32) that clearing to ``clear_color`` leaves."""
        key = (clear_color, straight)
        val = self._clear_cache.get(key)
        if val is None:
            r, g, b, a = clear_color
            self.fbo.use()
            self.fbo.scissor = None
            self.fbo.clear(r * a, g * a, b * a, a, depth=1.0, viewport=(0, 0, 1, 1))
            src = self.fbo
            if self.resolve_fbo is not None:  # a multisampled buffer cannot be read
                self.ctx.copy_framebuffer(self.resolve_fbo, self.fbo)
                src = self.resolve_fbo
            px = np.empty((1, 1, 4), np.uint8)
            src.read_into(px, viewport=(0, 0, 1, 1), components=4, alignment=1)
            if straight:
                unpremultiply(px)
            val = int(px.view(np.uint32)[0, 0, 0])
            self._clear_cache[key] = val
        return val

    def stretch_background(self, image: np.ndarray) -> np.ndarray:
        """``image`` (RGB) as the full-screen background quad draws it at the output size."""
        mgl = self._mgl
        self._upload_background(image)
        self.fbo.use()
        self.fbo.scissor = None
        self.ctx.viewport = (0, 0, *self.size)
        self.ctx.disable(mgl.BLEND | mgl.DEPTH_TEST)
        self.bg_tex.use(0)
        self.quad_vao.render(mgl.TRIANGLE_STRIP)
        src = self.fbo
        if self.resolve_fbo is not None:
            self.ctx.copy_framebuffer(self.resolve_fbo, self.fbo)
            src = self.resolve_fbo
        out = np.empty((self.size[1], self.size[0], 4), np.uint8)
        src.read_into(out, components=4, alignment=1)
        return np.ascontiguousarray(out[:, :, :3])

    def draw(
        self,
        positions: np.ndarray,
        normals: np.ndarray | None,
        clear_color: tuple[float, float, float, float],
        background_image: np.ndarray | None,
        *,
        readback: bool = True,
        straight: bool = False,
        out: np.ndarray | None = None,
        full_frame: bool = False,
        reuse_out: bool = False,
    ) -> np.ndarray | None:
        """Draw one frame; return straight-alpha RGBA when ``straight`` else premultiplied.

        ``out``, when given, is the (H, W, 4) uint8 C-contiguous array to fill;
        ``reuse_out``: it is unchanged since this backend last filled it (see
        :meth:`Renderer.render`).
        """
        mgl = self._mgl
        ctx = self.ctx
        w, h = self.size
        bg = background_image
        same_size_bg = bg is not None and bg.shape[0] == h and bg.shape[1] == w
        if full_frame or (bg is not None and not same_size_bg):
            rect = (0, 0, w, h)
        else:
            rect = self._bbox(positions)
        rx, ry, rw, rh = rect
        full = rect == (0, 0, w, h)
        fill = 0
        if not full and bg is None and readback:
            # before drawing: finding the value the first time clears a pixel of the fbo
            fill = self._clear_pixel(clear_color, straight)

        if rw > 0 and rh > 0:
            self.pos_buf.write(positions)
            if normals is not None:
                self.nrm_buf.write(normals)
            self.fbo.use()
            ctx.viewport = (0, 0, w, h)
            self.fbo.scissor = None if full else rect
            r, g, b, a = clear_color
            # premultiplied clear colour; clear() honours the framebuffer's scissor box
            self.fbo.clear(r * a, g * a, b * a, a, depth=1.0, viewport=None if full else rect)
            if bg is not None:
                ctx.disable(mgl.BLEND | mgl.DEPTH_TEST)
                if full:
                    self._upload_background(bg)
                else:  # only the texels the box samples (one more on each side)
                    self._upload_background_rect(bg, rect)
                self.bg_tex.use(0)
                self.quad_vao.render(mgl.TRIANGLE_STRIP)
            flags = mgl.BLEND | (mgl.DEPTH_TEST if self.use_depth else 0)
            ctx.enable_only(flags)
            ctx.blend_func = mgl.ONE, mgl.ONE_MINUS_SRC_ALPHA  # premultiplied "over"
            ctx.depth_func = "<"
            if self.tex is not None:
                self.tex.use(0)
            if self._nogil.ok:
                self._nogil.draw_triangles(self.prog, self.vao, self._n_indices)
            else:
                self.vao.render(mgl.TRIANGLES)
            if not full:
                self.fbo.scissor = None
        src = self.fbo
        if self.resolve_fbo is not None and rw > 0 and rh > 0:
            ctx.copy_framebuffer(self.resolve_fbo, self.fbo)
            src = self.resolve_fbo
        if self._nogil.ok:  # wait for the rasteriser without the GIL; the readback copies
            self._nogil.finish()
        if not readback:
            ctx.finish()
            return None

        if out is None:
            out = np.empty((h, w, 4), dtype=np.uint8)
            reuse_out = False
        if not full:  # the CPU side of the frame: what the GL would have left there
            if bg is None and reuse_out:
                self._fill_outside(out, fill, rect)
            elif bg is None:
                self._filled.pop(id(out), None)
                out.view(np.uint32).fill(fill)
            else:
                self._filled.pop(id(out), None)
                cv2.cvtColor(bg, cv2.COLOR_RGB2RGBA, dst=out)
        else:
            self._filled.pop(id(out), None)
        if rw > 0 and rh > 0:
            if rx == 0 and rw == w:  # whole rows: read straight into the output
                region = out[ry : ry + rh]
                src.read_into(region, viewport=rect, components=4, alignment=1)
            else:
                region = self._rect_buf[: rw * rh * 4].reshape(rh, rw, 4)
                src.read_into(region, viewport=rect, components=4, alignment=1)
                if straight and bg is None:
                    unpremultiply(region)
                out[ry : ry + rh, rx : rx + rw] = region
                return out
            if straight and bg is None:
                unpremultiply(region)
        return out

    def release(self) -> None:
        for obj in reversed(self._objects):
            obj.release()
        self._objects.clear()
        if self.bg_tex is not None:
            self.bg_tex.release()
            self.bg_tex = None


# --------------------------------------------------------------------------------------
# the public renderer
# --------------------------------------------------------------------------------------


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
            from .lod import mesh_lod, picture_lod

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
            from .raster import CpuRasterizer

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
