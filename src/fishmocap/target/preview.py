"""A picture of a target model: texture, mesh wireframe and labelled control points.

Like the paper's Fig. 1(b) / 5(b): the texture with the triangulation over it and the
control points E.C of Eq. 8 — body points (I.C) in blue, medial-axis samples in red,
junctions in orange, fin tips in green; points set by hand are marked with ``*``. A 3D
model is shown from the top (+z, the view its control points were extracted from),
faces painted back to front and shaded by their normal.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from .._atomic import atomic_path
from ..model import TargetModel
from ..motion import FIN_NAMES, JUNCTION_NAMES

__all__ = ["render_preview", "save_preview"]

_BODY = (30, 90, 230)
_AXIS = (220, 30, 30)
_JUNCTION = (245, 140, 0)
_FIN = (20, 170, 60)
_WIRE = (40, 40, 40)
_WIRE_SPACING = 16.0  # on-screen edge length (px) at which the wire gets its full alpha


def _checker(h: int, w: int, cell: int = 16) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    light = ((yy // cell + xx // cell) % 2).astype(bool)
    out = np.full((h, w, 3), 235, np.uint8)
    out[light] = 250
    return out


def _over(bg: np.ndarray, rgba: np.ndarray) -> np.ndarray:
    a = rgba[..., 3:4].astype(np.float32) / 255.0
    return (rgba[..., :3] * a + bg * (1.0 - a)).astype(np.uint8)


def _edges(tris: np.ndarray) -> np.ndarray:
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def _draw_wire(img: np.ndarray, px: np.ndarray, tris: np.ndarray, *, alpha: float) -> None:
    """Hairline edges, fainter the denser the mesh is on screen (a 3 k-vertex mesh in a
    900 px preview has edges of ~8 px, which at full strength hide the texture)."""
    edges = _edges(tris)
    if len(edges) == 0:
        return
    seg_px = px[edges]
    mean_len = float(np.median(np.hypot(*(seg_px[:, 1] - seg_px[:, 0]).T)))
    a = alpha * float(np.clip(mean_len / _WIRE_SPACING, 0.3, 1.0))
    layer = img.copy()
    seg = np.round(seg_px * 16).astype(np.int32)
    cv2.polylines(layer, list(seg), False, _WIRE, 1, cv2.LINE_AA, shift=4)
    cv2.addWeighted(layer, a, img, 1.0 - a, 0.0, dst=img)


def _label(
    img: np.ndarray,
    text: str,
    at: tuple[int, int],
    colour: tuple[int, int, int],
    *,
    below: bool = False,
) -> None:
    """Text on a light box beside the point (above right, or below left), kept inside."""
    font, scale, thick = cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1
    (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    h, w = img.shape[:2]
    ox, oy = (-tw - 7, th + 9) if below else (7, -7)
    x = int(np.clip(at[0] + ox, 1, max(1, w - tw - 3)))
    y = int(np.clip(at[1] + oy, th + 3, max(th + 3, h - base - 2)))
    x0, y0, x1, y1 = x - 2, y - th - 2, x + tw + 2, y + base
    box = img[max(y0, 0) : y1, max(x0, 0) : x1]
    box[:] = (0.25 * box + 0.75 * 255).astype(np.uint8)
    dark = tuple(int(0.7 * c) for c in colour)
    cv2.putText(img, text, (x, y), font, scale, dark, thick, cv2.LINE_AA)


def _draw_points(img: np.ndarray, model: TargetModel, to_px: np.ndarray) -> None:
    def px(p: np.ndarray) -> tuple[int, int]:
        q = np.asarray(p, np.float64)[:2] @ to_px[:, :2].T + to_px[:, 2]
        return int(round(q[0])), int(round(q[1]))

    rest = model.rest
    manual = set(model.manual_points)
    if rest.medial_axis is not None:
        ma = np.round((rest.medial_axis @ to_px[:, :2].T + to_px[:, 2]) * 16).astype(np.int32)
        cv2.polylines(img, [ma], False, _AXIS, 1, cv2.LINE_AA, shift=4)
    for base in ("up_axis", "low_axis"):
        for i, p in enumerate(getattr(rest, base)):
            cv2.circle(img, px(p), 3, _AXIS, -1, cv2.LINE_AA)
            if i == len(getattr(rest, base)) - 1 or base in manual or f"{base}[{i}]" in manual:
                star = "*" if base in manual or f"{base}[{i}]" in manual else ""
                _label(img, f"{base}[{i}]{star}", px(p), _AXIS, below=True)
    groups = (
        (("center", "head", "tail"), _BODY),
        (JUNCTION_NAMES, _JUNCTION),
        (FIN_NAMES, _FIN),
    )
    for names, colour in groups:
        for n in names:
            c = px(rest.point(n))
            cv2.circle(img, c, 5, (255, 255, 255), -1, cv2.LINE_AA)
            cv2.circle(img, c, 4, colour, -1, cv2.LINE_AA)
            _label(img, n + ("*" if n in manual else ""), c, colour)


def _picture_preview(model: TargetModel, long_side: int) -> np.ndarray:
    tex = model.texture
    if tex is not None:
        h, w = tex.shape[:2]
    else:
        w, h = (int(v) for v in model.meta.get("picture_size", [0, 0]))
        if not w or not h:
            hi = model.vertices.max(axis=0)
            w, h = int(hi[0]) + 2, int(hi[1]) + 2
    s = float(np.clip(long_side / max(w, h), 0.25, 4.0))
    ow, oh = max(1, round(w * s)), max(1, round(h * s))
    img = _checker(oh, ow)
    if tex is not None:
        t = tex if tex.shape[2] == 4 else np.dstack([tex, np.full(tex.shape[:2], 255, np.uint8)])
        img = _over(
            img,
            cv2.resize(t, (ow, oh), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR),
        )
    # pixel centres at integer coordinates: pixel i spans [i - ½, i + ½] → scaled
    to_px = np.array([[s, 0.0, 0.5 * s - 0.5], [0.0, s, 0.5 * s - 0.5]])
    px = model.vertices[:, :2] @ to_px[:, :2].T + to_px[:, 2]
    _draw_wire(img, px, model.triangles, alpha=0.4)
    _draw_points(img, model, to_px)
    return img


def _face_colours(model: TargetModel) -> np.ndarray:
    tris = model.triangles
    if model.texture is not None and model.uvs is not None:
        tex = model.texture
        uv = model.uvs[tris].mean(axis=1)
        x = np.clip((uv[:, 0] * tex.shape[1]).astype(int), 0, tex.shape[1] - 1)
        y = np.clip((uv[:, 1] * tex.shape[0]).astype(int), 0, tex.shape[0] - 1)
        return tex[y, x, :3].astype(np.float64)
    if model.colors is not None:
        return model.colors[tris][:, :, :3].mean(axis=1).astype(np.float64)
    return np.full((len(tris), 3), 170.0)


def _mesh_preview(model: TargetModel, long_side: int) -> np.ndarray:
    v = model.vertices
    lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
    pad = 40
    s = (long_side - 2 * pad) / float(max(hi - lo))
    w = int(np.ceil((hi[0] - lo[0]) * s)) + 2 * pad
    h = int(np.ceil((hi[1] - lo[1]) * s)) + 2 * pad
    # a view from +z with y up the picture (the snapshot's map): col = x, row = −y
    to_px = np.array([[s, 0.0, pad - s * lo[0]], [0.0, -s, pad + s * hi[1]]])
    px = v[:, :2] @ to_px[:, :2].T + to_px[:, 2]
    img = _checker(h, w)
    tris = model.triangles
    p3 = v[tris]
    nrm = np.cross(p3[:, 1] - p3[:, 0], p3[:, 2] - p3[:, 0])
    nz = np.abs(nrm[:, 2]) / np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)
    col = _face_colours(model) * (0.35 + 0.65 * nz)[:, None]
    order = np.argsort(p3[:, :, 2].mean(axis=1))  # painter's algorithm: far (low z) first
    pts = np.round(px[tris] * 16).astype(np.int32)
    for i in order:
        cv2.fillConvexPoly(img, pts[i], tuple(int(c) for c in col[i]), cv2.LINE_AA, shift=4)
    top = order[-min(len(order), 4000) :] if len(tris) > 4000 else order
    _draw_wire(img, px, tris[top], alpha=0.25 if len(tris) > 4000 else 0.4)
    _draw_points(img, model, to_px)
    return img


def render_preview(model: TargetModel, *, long_side: int = 900) -> np.ndarray:
    """The preview as an RGB uint8 image (H, W, 3), its longer side about ``long_side`` px."""
    if model.is_3d:
        return _mesh_preview(model, long_side)
    return _picture_preview(model, long_side)


def save_preview(model: TargetModel, path: str | os.PathLike[str], *, long_side: int = 900) -> None:
    """Write :func:`render_preview` as a PNG, atomically."""
    img = render_preview(model, long_side=long_side)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 RGB image
        raise OSError(f"preview {path}: PNG encoding failed")
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())
