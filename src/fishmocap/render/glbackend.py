"""The GL backend of :class:`~fishmocap.render.gl.Renderer`: moderngl over EGL.

One EGL context is created per thread, on first use, and shared by every renderer of that
thread (:func:`_shared_context`); each :class:`_GLBackend` allocates its programs, buffers
and framebuffers once and only *writes* them per frame. The long GL calls go through
ctypes, which releases the GIL (:class:`_NoGil`).
"""

from __future__ import annotations

import threading
from typing import Any

import cv2
import numpy as np

from ..errors import FishmocapError, MissingDependencyError, RenderError
from .shading import AMBIENT, LIGHT_DIR, unpremultiply

__all__ = ["gl_available"]

#: Pixels of margin around the projected bounding box of the vertices (see _GLBackend.draw).
BBOX_PAD = 2

# --------------------------------------------------------------------------------------
# shared EGL context
# --------------------------------------------------------------------------------------

_ctx_lock = threading.Lock()
_ctx_local = threading.local()  # one context per thread: an EGL context is current in one thread only
_ctx_error: str | None = None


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
            ctx = moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]  # the stub says dict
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
