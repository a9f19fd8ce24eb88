"""CPU fallback of :mod:`fishmocap.render.gl`: a numba triangle rasteriser.

It follows the GL path's conventions so that both give the same picture: pixel centres at
``(col + 0.5, row + 0.5)``, a top-left-style tie rule so that a pixel on a shared edge is
drawn once, premultiplied textures sampled trilinearly from a box-filtered mip pyramid
(one level of detail per triangle, exact for an orthographic view), premultiplied "over"
blending in triangle order, a z-buffer for 3D models (z toward the viewer) and per-pixel
two-sided Lambert + ambient with interpolated normals. No antialiasing.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numba
import numpy as np

from .shading import AMBIENT, LIGHT_DIR

__all__ = ["CpuRasterizer", "build_mipmaps"]


def build_mipmaps(texture: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Box-filtered mip pyramid of a premultiplied RGBA uint8 texture, packed flat.

    Returns
    -------
    flat : (S, 4) float32 in 0..1
        Texels of every level, level 0 first, each row-major.
    widths, heights, offsets : (L,) int64
        Size of each level and the index of its first texel in ``flat``.
    """
    level = texture.astype(np.float32) / 255.0
    levels = [level]
    while max(level.shape[0], level.shape[1]) > 1:
        prev = level
        h2, w2 = max(prev.shape[0] // 2, 1), max(prev.shape[1] // 2, 1)
        # a 2x2 box (a 1-texel dimension is averaged with itself)
        y0 = np.minimum(np.arange(h2) * 2, prev.shape[0] - 1)
        y1 = np.minimum(np.arange(h2) * 2 + 1, prev.shape[0] - 1)
        x0 = np.minimum(np.arange(w2) * 2, prev.shape[1] - 1)
        x1 = np.minimum(np.arange(w2) * 2 + 1, prev.shape[1] - 1)
        level = 0.25 * (prev[y0][:, x0] + prev[y1][:, x0] + prev[y0][:, x1] + prev[y1][:, x1])
        levels.append(level)
    widths = np.array([lv.shape[1] for lv in levels], dtype=np.int64)
    heights = np.array([lv.shape[0] for lv in levels], dtype=np.int64)
    sizes = widths * heights
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    flat = np.concatenate([lv.reshape(-1, 4) for lv in levels]).astype(np.float32)
    return flat, widths, heights, offsets


@numba.njit(cache=True, inline="always")
def _bilinear(tex, w, h, off, u, v, out):  # pragma: no cover - compiled
    x = u * w - 0.5
    y = v * h - 0.5
    x0 = int(np.floor(x))
    y0 = int(np.floor(y))
    fx = x - x0
    fy = y - y0
    xa = min(max(x0, 0), w - 1)
    xb = min(max(x0 + 1, 0), w - 1)
    ya = min(max(y0, 0), h - 1)
    yb = min(max(y0 + 1, 0), h - 1)
    for c in range(4):
        t00 = tex[off + ya * w + xa, c]
        t01 = tex[off + ya * w + xb, c]
        t10 = tex[off + yb * w + xa, c]
        t11 = tex[off + yb * w + xb, c]
        out[c] = (t00 * (1 - fx) + t01 * fx) * (1 - fy) + (t10 * (1 - fx) + t11 * fx) * fy


@numba.njit(cache=True, inline="always")
def _owns(dx, dy):  # pragma: no cover - compiled
    # tie rule for a pixel centre exactly on an edge: of the two triangles sharing the
    # edge (which see it in opposite directions) exactly one owns it
    return dy > 0 or (dy == 0 and dx < 0)


class _Mesh(NamedTuple):
    """The triangles to draw, in pixels (the kernel's first argument)."""

    px: np.ndarray  # (V, 2) float32 pixel x, y
    pz: np.ndarray  # (V,) float32 depth (smaller is nearer)
    tris: np.ndarray  # (T, 3) int32
    uvs: np.ndarray  # (V, 2) float32
    colors: np.ndarray  # (V, 4) float32 premultiplied RGBA 0..1
    normals: np.ndarray  # (V, 3) float32, or (1, 3) when unlit


class _Texture(NamedTuple):
    """A mip pyramid from :func:`build_mipmaps` (a dummy one when there is no texture)."""

    texels: np.ndarray  # (N, 4) float32, every level one after the other
    widths: np.ndarray  # (L,) int64
    heights: np.ndarray  # (L,) int64
    offsets: np.ndarray  # (L,) int64


class _Shading(NamedTuple):
    use_tex: bool
    use_light: bool
    use_depth: bool
    light: np.ndarray  # (3,) float32 toward the light
    ambient: np.float32


@numba.njit(cache=True)
def _rasterize(mesh, texture, shading, color_buf, zbuf):  # pragma: no cover - compiled
    px, pz, tris, uvs, colors, normals = mesh
    tex, tw, th, toff = texture
    use_tex, use_light, use_depth, light, ambient = shading
    height, width = zbuf.shape
    n_levels = tw.shape[0]
    s0 = np.empty(4, np.float32)
    s1 = np.empty(4, np.float32)
    c = np.empty(4, np.float32)
    for t in range(tris.shape[0]):
        i0 = tris[t, 0]
        i1 = tris[t, 1]
        i2 = tris[t, 2]
        x0 = px[i0, 0]
        y0 = px[i0, 1]
        x1 = px[i1, 0]
        y1 = px[i1, 1]
        x2 = px[i2, 0]
        y2 = px[i2, 1]
        area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
        if area == 0.0 or not np.isfinite(area):
            continue
        if area < 0.0:  # orient every triangle the same way
            i1, i2 = i2, i1
            x1, y1, x2, y2 = x2, y2, x1, y1
            area = -area
        inv = 1.0 / area
        xmin = max(int(np.floor(min(x0, x1, x2) - 0.5)), 0)
        xmax = min(int(np.ceil(max(x0, x1, x2) - 0.5)), width - 1)
        ymin = max(int(np.floor(min(y0, y1, y2) - 0.5)), 0)
        ymax = min(int(np.ceil(max(y0, y1, y2) - 0.5)), height - 1)
        if xmin > xmax or ymin > ymax:
            continue
        lod_a = 0
        lod_b = 0
        lod_f = 0.0
        if use_tex:
            # affine screen → texel map of this triangle: one level of detail (ortho view)
            u0 = uvs[i0, 0] * tw[0]
            v0 = uvs[i0, 1] * th[0]
            du1 = uvs[i1, 0] * tw[0] - u0
            dv1 = uvs[i1, 1] * th[0] - v0
            du2 = uvs[i2, 0] * tw[0] - u0
            dv2 = uvs[i2, 1] * th[0] - v0
            ex1 = x1 - x0
            ey1 = y1 - y0
            ex2 = x2 - x0
            ey2 = y2 - y0
            dudx = (du1 * ey2 - du2 * ey1) * inv
            dvdx = (dv1 * ey2 - dv2 * ey1) * inv
            dudy = (du2 * ex1 - du1 * ex2) * inv
            dvdy = (dv2 * ex1 - dv1 * ex2) * inv
            rho = max(np.sqrt(dudx * dudx + dvdx * dvdx), np.sqrt(dudy * dudy + dvdy * dvdy))
            lod = np.log2(rho) if rho > 1.0 else 0.0
            lod = min(lod, n_levels - 1.0)
            lod_a = int(np.floor(lod))
            lod_b = min(lod_a + 1, n_levels - 1)
            lod_f = lod - lod_a
        own0 = _owns(x2 - x1, y2 - y1)
        own1 = _owns(x0 - x2, y0 - y2)
        own2 = _owns(x1 - x0, y1 - y0)
        for row in range(ymin, ymax + 1):
            py = row + 0.5
            for col in range(xmin, xmax + 1):
                pxx = col + 0.5
                e0 = (x2 - x1) * (py - y1) - (y2 - y1) * (pxx - x1)
                e1 = (x0 - x2) * (py - y2) - (y0 - y2) * (pxx - x2)
                e2 = (x1 - x0) * (py - y0) - (y1 - y0) * (pxx - x0)
                if e0 < 0 or e1 < 0 or e2 < 0:
                    continue
                if (e0 == 0 and not own0) or (e1 == 0 and not own1) or (e2 == 0 and not own2):
                    continue
                b0 = e0 * inv
                b1 = e1 * inv
                b2 = 1.0 - b0 - b1
                if use_depth:
                    z = b0 * pz[i0] + b1 * pz[i1] + b2 * pz[i2]
                    if not z < zbuf[row, col]:
                        continue
                if use_tex:
                    u = b0 * uvs[i0, 0] + b1 * uvs[i1, 0] + b2 * uvs[i2, 0]
                    v = b0 * uvs[i0, 1] + b1 * uvs[i1, 1] + b2 * uvs[i2, 1]
                    _bilinear(tex, tw[lod_a], th[lod_a], toff[lod_a], u, v, s0)
                    if lod_f > 0.0:
                        _bilinear(tex, tw[lod_b], th[lod_b], toff[lod_b], u, v, s1)
                        for k in range(4):
                            c[k] = s0[k] * (1.0 - lod_f) + s1[k] * lod_f
                    else:
                        for k in range(4):
                            c[k] = s0[k]
                else:
                    for k in range(4):
                        c[k] = b0 * colors[i0, k] + b1 * colors[i1, k] + b2 * colors[i2, k]
                if c[3] < 0.5 / 255.0:  # as the GL shader's discard: no depth either
                    continue
                if use_depth:
                    zbuf[row, col] = z
                if use_light:
                    nx = b0 * normals[i0, 0] + b1 * normals[i1, 0] + b2 * normals[i2, 0]
                    ny = b0 * normals[i0, 1] + b1 * normals[i1, 1] + b2 * normals[i2, 1]
                    nz = b0 * normals[i0, 2] + b1 * normals[i1, 2] + b2 * normals[i2, 2]
                    nn = np.sqrt(nx * nx + ny * ny + nz * nz)
                    d = 0.0
                    if nn > 0:
                        d = abs(nx * light[0] + ny * light[1] + nz * light[2]) / nn
                    shade = ambient + (1.0 - ambient) * d
                    for k in range(3):
                        c[k] *= shade
                keep = 1.0 - c[3]
                for k in range(4):
                    color_buf[row, col, k] = c[k] + color_buf[row, col, k] * keep


class CpuRasterizer:
    """The CPU backend of :class:`~fishmocap.render.gl.Renderer` (same constructor kwargs).

    ``texture`` is premultiplied RGBA uint8, ``colors`` premultiplied RGBA float 0..1.
    """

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
    ) -> None:
        self.size = size
        self._sx = size[0] / float(world_size[0])
        self._sy = size[1] / float(world_size[1])
        self._z_scale = float(z_scale)
        self._tris = np.ascontiguousarray(triangles, dtype=np.int32)
        self._uvs = np.ascontiguousarray(uvs, dtype=np.float32)
        self._colors = np.ascontiguousarray(colors, dtype=np.float32)
        self._use_tex = texture is not None
        if texture is not None:
            self._tex, self._tw, self._th, self._toff = build_mipmaps(texture)
        else:
            self._tex = np.zeros((1, 4), np.float32)
            self._tw = self._th = np.ones(1, np.int64)
            self._toff = np.zeros(1, np.int64)
        self._use_light = bool(use_light)
        self._use_depth = bool(use_depth)
        self._light = np.asarray(LIGHT_DIR, dtype=np.float32)
        n = len(self._uvs)
        self._px = np.empty((n, 2), np.float32)
        self._pz = np.empty(n, np.float32)
        self._no_normals = np.zeros((1, 3), np.float32)
        w, h = size
        self._color = np.empty((h, w, 4), np.float32)
        self._zbuf = np.empty((h, w), np.float32)

    def draw(
        self,
        positions: np.ndarray,
        normals: np.ndarray | None,
        clear_color: tuple[float, float, float, float],
        background_image: np.ndarray | None,
        *,
        readback: bool = True,
    ) -> np.ndarray | None:
        w, h = self.size
        buf = self._color
        if background_image is not None:
            bg = background_image
            if bg.shape[1] != w or bg.shape[0] != h:
                bg = cv2.resize(bg, (w, h), interpolation=cv2.INTER_LINEAR)
            buf[..., :3] = bg.astype(np.float32) / 255.0
            buf[..., 3] = 1.0
        else:
            r, g, b, a = clear_color
            buf[:] = (r * a, g * a, b * a, a)
        self._zbuf.fill(1.0)
        self._px[:, 0] = positions[:, 0] * self._sx
        self._px[:, 1] = positions[:, 1] * self._sy
        self._pz[:] = -positions[:, 2] / self._z_scale
        mesh = _Mesh(self._px, self._pz, self._tris, self._uvs, self._colors,
                     normals if normals is not None else self._no_normals)
        texture = _Texture(self._tex, self._tw, self._th, self._toff)
        shading = _Shading(self._use_tex, self._use_light and normals is not None, self._use_depth,
                           self._light, np.float32(AMBIENT))
        _rasterize(mesh, texture, shading, buf, self._zbuf)
        if not readback:
            return None
        return (np.clip(buf, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
