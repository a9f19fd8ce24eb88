"""Top-view rendering of the synthetic fish: textured floor, soft offset shadow, the
fish (darker than the floor, with a dorsal stripe, scales, spots, eyes and fin rays,
supersampled for anti-aliasing) and sensor noise.

Pixel centres sit at integer coordinates (OpenCV's convention), so a polygon vertex at
``(x, y)`` lands where ``cv2.findContours`` would report it. Colours are float32 RGB in
``[0, 1]`` until the final conversion to ``uint8``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .body import FishBody

__all__ = [
    "FishLook",
    "FrameStyle",
    "SensorNoise",
    "compose_frame",
    "make_floor",
    "render_fish_layer",
]

#: Fish kinds of the scene matrix (:meth:`FishLook.of_kind`).
FISH_KINDS = ("dark", "orange", "pale", "larva")
#: Floor kinds of the scene matrix (:func:`make_floor`).
FLOOR_KINDS = ("gravel", "plain", "fine-gravel", "mottled", "dark")
#: Shadow kinds of the scene matrix (:func:`shadow_style`).
SHADOW_KINDS = ("soft", "none", "dark", "coloured", "hard")

_SHIFT = 4  # fixed-point bits for sub-pixel polygon vertices
_ONE = 1 << _SHIFT


@dataclass(frozen=True)
class FishLook:
    """Colours and markings of one fish (fixed for a video).

    Attributes
    ----------
    body_rgb, fin_rgb : (3,) float
        Base colours in ``[0, 1]``.
    fin_alpha : float
        Opacity of the fins (they are thin membranes).
    spots : (N, 4) float
        Dark blotches: ``(u, n / half-width, radius / BL, darkening)``.
    scale_shade : (R, C) float
        Brightness jitter of the scale pattern, rows across the body, columns along it.
    """

    body_rgb: np.ndarray
    fin_rgb: np.ndarray
    fin_alpha: float
    spots: np.ndarray
    scale_shade: np.ndarray
    tail_fade: tuple[float, float] | None = None
    tail_fade_rgb: np.ndarray | None = None

    @classmethod
    def of_kind(cls, kind: str, rng: np.random.Generator, *, floor_rgb: np.ndarray | None = None) -> FishLook:
        """A fish of one of the scene matrix's kinds (:data:`FISH_KINDS`).

        ``"dark"`` is :meth:`random` (the default fish). ``"orange"`` is a goldfish,
        ``"pale"`` a fish barely darker than a sand floor, ``"larva"`` a bright larva
        whose last third of the tail fades to 20–40 grey levels above ``floor_rgb`` (the
        floor's colour under it, needed for that kind).
        """
        if kind == "dark":
            return cls.random(rng)
        if kind not in FISH_KINDS:
            raise ValueError(f"fish: expected one of {FISH_KINDS}, got {kind!r}")
        look = cls.random(rng)
        jitter = rng.uniform(0.95, 1.05, 3)
        if kind == "orange":
            base = np.array([0.88, 0.47, 0.12]) * jitter
            fin = np.clip(base * 1.08 + 0.04, 0.0, 1.0)
            return cls(
                np.clip(base, 0, 1),
                fin,
                float(rng.uniform(0.55, 0.7)),
                look.spots[:2] * [1, 1, 1, 0.5],
                look.scale_shade,
            )
        if kind == "pale":
            base = np.array([0.60, 0.57, 0.50]) * jitter
            fin = np.clip(base * 1.06 + 0.03, 0.0, 1.0)
            return cls(
                base, fin, float(rng.uniform(0.45, 0.6)), look.spots[:3] * [1, 1, 1, 0.4], look.scale_shade
            )
        # larva: bright on dark, translucent fins, a faint tail tip.
        if floor_rgb is None:
            raise ValueError("fish 'larva': floor_rgb is needed (the tail fades toward it)")
        base = np.array([0.80, 0.77, 0.70]) * jitter
        above = float(rng.uniform(20.0, 40.0)) / 255.0
        return cls(
            np.clip(base, 0, 1),
            np.clip(np.asarray(floor_rgb) + 0.25, 0, 1),
            float(rng.uniform(0.35, 0.5)),
            np.zeros((0, 4)),
            look.scale_shade * 0.3,
            tail_fade=(0.55, 0.68),
            tail_fade_rgb=np.clip(np.asarray(floor_rgb, dtype=np.float64) + above, 0, 1),
        )

    @classmethod
    def random(cls, rng: np.random.Generator) -> FishLook:
        palette = np.array(
            [
                [0.24, 0.25, 0.18],  # dark olive
                [0.33, 0.22, 0.13],  # bronze
                [0.21, 0.24, 0.28],  # grey-blue
                [0.36, 0.20, 0.11],  # dark orange-brown
            ]
        )
        base = palette[rng.integers(len(palette))] * rng.uniform(0.9, 1.1)
        fin = np.clip(base * 1.35 + 0.06, 0.0, 1.0)
        k = int(rng.integers(4, 10))
        spots = np.column_stack(
            [
                rng.uniform(0.12, 0.7, k),
                rng.uniform(-0.7, 0.7, k),
                rng.uniform(0.01, 0.025, k),
                rng.uniform(0.1, 0.25, k),
            ]
        )
        shade = rng.uniform(-1.0, 1.0, (7, 34))
        return cls(
            body_rgb=base,
            fin_rgb=fin,
            fin_alpha=float(rng.uniform(0.72, 0.85)),
            spots=spots,
            scale_shade=shade,
        )


@dataclass(frozen=True)
class FrameStyle:
    """Scene options (fixed for a video).

    Attributes
    ----------
    shadow_offset : (2,) float
        Shadow displacement, pixels.
    shadow_blur : float
        Gaussian sigma of the shadow's penumbra, pixels.
    shadow_strength : float
        Fraction of the floor's light the full shadow removes (it stays lighter than the
        fish).
    flicker : float
        Relative amplitude of slow global illumination changes.
    supersample : int
        Supersampling factor of the fish (anti-aliasing).
    shadow_rgb : (3,) float or None
        Per-channel weights of the shadow's darkening (a coloured shadow); None: the
        same in every channel.
    """

    shadow_offset: np.ndarray
    shadow_blur: float
    shadow_strength: float = 0.32
    flicker: float = 0.01
    supersample: int = 3
    shadow_rgb: np.ndarray | None = None


def shadow_style(kind: str, body_length: float, light: float) -> dict[str, object]:
    """Shadow options of :class:`FrameStyle` for one of :data:`SHADOW_KINDS`.

    ``"soft"`` is the default (a proportional darkening of 32 %, never below 0.68 of
    the floor, blurred over 2.5 % BL); ``"dark"`` removes 82 % of the light (darker than
    the fish's own darkening of the floor); ``"coloured"`` darkens red and green less
    than blue (a blue-grey shadow: the floor's hue changes); ``"hard"`` has a sharp edge
    (sigma 0.4 px) and a longer offset.
    """
    if kind not in SHADOW_KINDS:
        raise ValueError(f"shadow: expected one of {SHADOW_KINDS}, got {kind!r}")
    d = np.array([np.cos(light), np.sin(light)])
    out: dict[str, object] = {
        "shadow_offset": 0.05 * body_length * d,
        "shadow_blur": max(0.8, 0.025 * body_length),
        "shadow_strength": 0.32,
    }
    if kind == "none":
        out["shadow_strength"] = 0.0
    elif kind == "dark":
        out["shadow_offset"] = 0.08 * body_length * d
        out["shadow_strength"] = 0.82
    elif kind == "coloured":
        out["shadow_strength"] = 0.5
        out["shadow_rgb"] = np.array([0.55, 0.8, 1.0])
    elif kind == "hard":
        out["shadow_offset"] = 0.08 * body_length * d
        out["shadow_blur"] = 0.4
        out["shadow_strength"] = 0.55
    return out


class SensorNoise:
    """Gaussian sensor noise, drawn cheaply: random windows of a few pre-drawn fields.

    Drawing 1.5 million normal deviates per 960x544 frame would dominate the rendering
    time; a window at a random offset into one of ``fields`` larger fields is, pixel by
    pixel, still an independent draw from frame to frame.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the fields and of the per-frame offsets.
    shape : (H, W, 3)
        Frame shape.
    sigma : float
        Standard deviation, grey levels.
    fields : int
        Number of pre-drawn fields.
    """

    _PAD = 61

    def __init__(
        self,
        rng: np.random.Generator,
        shape: tuple[int, int, int],
        sigma: float,
        *,
        fields: int = 4,
    ) -> None:
        h, w, c = shape
        self._rng = rng
        self._shape = (h, w)
        self._fields = [
            rng.standard_normal((h + self._PAD, w + self._PAD, c), dtype=np.float32) * np.float32(sigma)
            + np.float32(0.5)  # the rounding offset of the final conversion, folded in
            for _ in range(fields)
        ]

    def __call__(self) -> np.ndarray:
        """Noise (+0.5 for rounding) for one frame, ``(H, W, 3)`` float32 (a view)."""
        k, dy, dx = (int(v) for v in self._rng.integers(0, [len(self._fields), self._PAD, self._PAD]))
        h, w = self._shape
        return self._fields[k][dy : dy + h, dx : dx + w]


def make_floor(
    rng: np.random.Generator,
    width: int,
    height: int,
    *,
    kind: str = "gravel",
    vignette: float = 0.07,
    dark_to: float = 0.33,
) -> np.ndarray:
    """A smooth random gravel/sand floor with vignetting.

    Parameters
    ----------
    kind : str
        One of :data:`FLOOR_KINDS`: ``"gravel"`` (the default: sand with pebbles up to
        4.5 px), ``"plain"`` (sand, barely any texture), ``"fine-gravel"`` (dense
        pebbles of 0.6–1.8 px with more contrast), ``"mottled"`` (coarse soft blotches
        whose darkest patches reach ``dark_to`` of the sand's brightness, i.e. as dark as
        the fish), ``"dark"`` (a dark dish, ~10 % grey, for a bright larva).
    vignette : float
        Darkening at the frame's corners relative to its centre (0.07 by default).
    dark_to : float
        For ``"mottled"``: brightness of the darkest patches (about 2.5 standard
        deviations), relative to the sand.

    Returns
    -------
    (height, width, 3) float32
        RGB in ``[0, 1]``.
    """
    if kind not in FLOOR_KINDS:
        raise ValueError(f"floor: expected one of {FLOOR_KINDS}, got {kind!r}")
    if kind != "gravel":
        return _other_floor(rng, width, height, kind, vignette, dark_to)
    sand = np.array([0.74, 0.69, 0.60]) * rng.uniform(0.95, 1.05, 3)

    def blurred(sigma: float) -> np.ndarray:
        z = rng.standard_normal((height, width)).astype(np.float32)
        z = cv2.GaussianBlur(z, (0, 0), sigma)
        return z / (z.std() + 1e-9)

    light = 1.0 + 0.05 * blurred(width / 12.0) + 0.03 * blurred(6.0) + 0.02 * blurred(1.0)
    img = np.empty((height, width, 3), np.float32)
    img[:] = sand.astype(np.float32)
    img *= light[..., None]
    # Gravel: small pebbles of varied brightness and tint.
    peb = np.zeros((height, width, 3), np.float32)
    cnt = np.zeros((height, width), np.float32)
    n = width * height // 160
    xs, ys = rng.uniform(0, width, n), rng.uniform(0, height, n)
    ra = rng.uniform(1.2, 4.5, n)
    rb = ra * rng.uniform(0.5, 1.0, n)
    ang = rng.uniform(0, 180, n)
    tone = rng.normal(0.0, 0.07, n)
    tint = rng.normal(0.0, 0.007, (n, 3))
    for i in range(n):
        c = (float(xs[i] * _ONE), float(ys[i] * _ONE))
        col = tuple(float(tone[i] + tint[i, j]) for j in range(3))
        cen = (int(c[0]), int(c[1]))
        axes = (int(ra[i] * _ONE), int(rb[i] * _ONE))
        cv2.ellipse(peb, cen, axes, float(ang[i]), 0, 360, col, -1, cv2.LINE_AA, _SHIFT)
        cv2.ellipse(cnt, cen, axes, float(ang[i]), 0, 360, 1.0, -1, cv2.LINE_AA, _SHIFT)
    peb = cv2.GaussianBlur(peb, (0, 0), 0.7)
    img += peb
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    r2 = ((xx - width / 2) / (width / 2)) ** 2 + ((yy - height / 2) / (height / 2)) ** 2
    img *= (1.0 - vignette * r2)[..., None]
    return np.clip(img, 0.0, 1.0)


def _blurred(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> np.ndarray:
    z = rng.standard_normal(shape).astype(np.float32)
    z = cv2.GaussianBlur(z, (0, 0), sigma)
    return z / (z.std() + 1e-9)


def _other_floor(
    rng: np.random.Generator, width: int, height: int, kind: str, vignette: float, dark_to: float
) -> np.ndarray:
    hw = (height, width)
    if kind == "dark":
        sand = np.array([0.10, 0.10, 0.11]) * rng.uniform(0.9, 1.1)
        light = 1.0 + 0.06 * _blurred(rng, hw, width / 10.0) + 0.03 * _blurred(rng, hw, 1.0)
    else:
        sand = np.array([0.74, 0.69, 0.60]) * rng.uniform(0.95, 1.05, 3)
        light = 1.0 + 0.01 * _blurred(rng, hw, width / 12.0) + 0.005 * _blurred(rng, hw, 1.0)
        if kind == "mottled":
            # Coarse soft blotches: at -2.5 sigma the floor is as dark as the fish.
            z = _blurred(rng, hw, width / 28.0)
            # (milder on the bright side, which would saturate).
            z = np.where(z < 0, z, 0.35 * z)
            light = light + (1.0 - dark_to) / 2.5 * np.clip(z, -3.0, 3.0)
    img = np.empty((height, width, 3), np.float32)
    img[:] = sand.astype(np.float32)
    img *= light[..., None]
    if kind == "fine-gravel":
        n = width * height // 25
        xs, ys = rng.uniform(0, width, n), rng.uniform(0, height, n)
        ra = rng.uniform(0.6, 1.8, n)
        tone = rng.normal(0.0, 0.12, n)
        peb = np.zeros(hw, np.float32)
        for i in range(n):
            c = (int(xs[i] * _ONE), int(ys[i] * _ONE))
            cv2.circle(peb, c, int(ra[i] * _ONE), float(tone[i]), -1, cv2.LINE_AA, _SHIFT)
        img += cv2.GaussianBlur(peb, (0, 0), 0.5)[..., None]
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    r2 = ((xx - width / 2) / (width / 2)) ** 2 + ((yy - height / 2) / (height / 2)) ** 2
    img *= (1.0 - vignette * r2)[..., None]
    return np.clip(img, 0.0, 1.0)


def _fixed(pts: np.ndarray, origin: np.ndarray, ss: int) -> np.ndarray:
    """Pixel coordinates → fixed-point coordinates of an ``ss``-times finer crop."""
    q = ((pts - origin) + 0.5) * ss - 0.5
    return np.round(q * _ONE).astype(np.int32)


def render_fish_layer(
    body: FishBody, look: FishLook, *, origin: np.ndarray, size: tuple[int, int], ss: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """The fish's premultiplied colour and coverage over a crop of the frame.

    Parameters
    ----------
    body : FishBody
        The posed fish, frame pixels.
    look : FishLook
        Its colours and markings.
    origin : (2,) int
        Frame coordinates of the crop's top-left pixel.
    size : (width, height)
        Crop size, pixels.
    ss : int
        Supersampling factor.

    Returns
    -------
    colour : (h, w, 3) float32
        Premultiplied RGB.
    alpha : (h, w) float32
        Coverage in ``[0, 1]``.
    """
    w, h = size
    org = np.asarray(origin, dtype=np.float64)
    W, H = w * ss, h * ss
    bl = body.body_length
    sh = body.shape
    fins = np.zeros((H, W), np.uint8)
    for poly in (body.caudal, body.fins["l"], body.fins["r"]):
        cv2.fillPoly(fins, [_fixed(poly, org, ss)], 255, cv2.LINE_8, _SHIFT)
    trunk = np.zeros((H, W), np.uint8)
    cv2.fillPoly(trunk, [_fixed(body.trunk, org, ss)], 255, cv2.LINE_8, _SHIFT)

    # Smooth shading at the crop's own resolution, then upsampled: a dark dorsal stripe,
    # lighter flanks, spots and a scale pattern, all attached to the body.
    shade = np.ones((h, w), np.float32)
    hw = sh.half_width * bl
    stripe = np.zeros((h, w), np.float32)
    s = np.linspace(0.03, sh.peduncle_at, 80) * bl
    line = body.midline.point(s) - org
    cv2.polylines(
        stripe,
        [np.round(line * _ONE).astype(np.int32)],
        False,
        1.0,
        max(1, int(0.7 * hw)),
        cv2.LINE_AA,
        _SHIFT,
    )
    stripe = cv2.GaussianBlur(stripe, (0, 0), max(0.8, 0.3 * hw))
    shade *= 1.0 - 0.28 * stripe
    trunk1 = cv2.resize(trunk, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    rim = cv2.GaussianBlur(trunk1, (0, 0), max(0.8, 0.28 * hw))
    shade *= 1.0 + 0.4 * np.clip(1.0 - rim, 0.0, 1.0)
    rows, cols = look.scale_shade.shape
    uu, nn = np.meshgrid(np.linspace(0.1, 0.74, cols), np.linspace(-0.8, 0.8, rows))
    uu = uu + (np.arange(rows)[:, None] % 2) * 0.5 * (0.64 / cols)
    nw = nn * sh.body_half_width(uu.ravel()).reshape(uu.shape)
    centres = body.to_local(uu.ravel(), nw.ravel()) - org
    scale_img = np.zeros((h, w), np.float32)
    rad = max(1, int(round(0.011 * bl * _ONE)))
    for (x, y), v in zip(centres, look.scale_shade.ravel(), strict=True):
        cv2.circle(scale_img, (int(x * _ONE), int(y * _ONE)), rad, float(v), -1, cv2.LINE_AA, _SHIFT)
    shade *= 1.0 + 0.07 * cv2.GaussianBlur(scale_img, (0, 0), 0.6)
    spot_img = np.zeros((h, w), np.float32)
    for u, nf, r, dark in look.spots:
        c = body.to_local(np.array([u]), np.array([nf * sh.body_half_width(np.array([u]))[0]]))[0]
        cv2.circle(
            spot_img,
            tuple(int(v) for v in np.round((c - org) * _ONE)),
            max(1, int(r * bl * _ONE)),
            float(dark),
            -1,
            cv2.LINE_AA,
            _SHIFT,
        )
    shade *= 1.0 - cv2.GaussianBlur(spot_img, (0, 0), max(0.6, 0.006 * bl))
    shade_ss = cv2.resize(shade, (W, H), interpolation=cv2.INTER_LINEAR)

    colour = np.empty((H, W, 3), np.float32)
    is_body = trunk > 0
    colour[:] = look.fin_rgb.astype(np.float32)
    colour[is_body] = look.body_rgb.astype(np.float32)
    colour *= shade_ss[..., None]
    if look.tail_fade is not None and look.tail_fade_rgb is not None:
        colour = _fade_tail(colour, body, look, org, ss)
    # Fin rays: darker lines fanning out from each fin's base.
    ray_col = tuple(float(v) for v in look.fin_rgb * 0.88)
    thick = max(1, int(round(0.004 * bl * ss)))
    rays: list[tuple[np.ndarray, np.ndarray]] = []
    for key in ("l", "r"):
        base = 0.5 * (body.fin_front[key] + body.fin_back[key])
        edge = body.fins[key][2:24:3]
        rays += [(base, e) for e in edge]
    cbase = body.midline.point(np.array([sh.peduncle_at * bl]))[0]
    rays += [(cbase, e) for e in body.caudal[len(body.caudal) // 2 - 40 : len(body.caudal) // 2 + 40 : 6]]
    ray_img = colour.copy()
    for a, b in rays:
        pa, pb = _fixed(a[None], org, ss)[0], _fixed(b[None], org, ss)[0]
        cv2.line(
            ray_img,
            tuple(int(v) for v in pa),
            tuple(int(v) for v in pb),
            ray_col,
            thick,
            cv2.LINE_AA,
            _SHIFT,
        )
    colour = np.where(is_body[..., None], colour, ray_img)
    # Eyes: dark discs near the snout, on the body.
    for side in (1.0, -1.0):
        u = 0.075
        n = side * 0.62 * sh.body_half_width(np.array([u]))[0]
        e = _fixed(body.to_local(np.array([u]), np.array([n])), org, ss)[0]
        rad_e = max(1, int(0.015 * bl * ss * _ONE))
        cv2.circle(colour, (int(e[0]), int(e[1])), rad_e, (0.05, 0.05, 0.06), -1, cv2.LINE_AA, _SHIFT)

    alpha = np.where(is_body, 1.0, (fins > 0) * np.float32(look.fin_alpha)).astype(np.float32)
    colour *= alpha[..., None]
    colour_1 = cv2.resize(colour, (w, h), interpolation=cv2.INTER_AREA)
    alpha_1 = cv2.resize(alpha, (w, h), interpolation=cv2.INTER_AREA)
    return colour_1, alpha_1


def _fade_tail(colour: np.ndarray, body: FishBody, look: FishLook, org: np.ndarray, ss: int) -> np.ndarray:
    """Blend the colour toward ``look.tail_fade_rgb`` along the body's arc length: from
    ``u0`` on it ramps, from ``u1`` on to the tip it is that colour (a faint tail)."""
    assert look.tail_fade is not None and look.tail_fade_rgb is not None
    u0, u1 = look.tail_fade
    h, w = colour.shape[:2]
    hc, wc = max(1, h // ss), max(1, w // ss)
    nodes = body.midline.nodes[::3]
    u_nodes = np.linspace(0.0, 1.0, len(body.midline.nodes))[::3]
    # Arc-length fraction of the nearest midline node, at the crop's own resolution.
    gy, gx = np.mgrid[0:hc, 0:wc].astype(np.float64)
    px = np.stack([gx + org[0], gy + org[1]], -1)
    d2 = ((px[:, :, None, :] - nodes[None, None]) ** 2).sum(-1)
    u = u_nodes[np.argmin(d2, axis=2)].astype(np.float32)
    u = cv2.resize(u, (w, h), interpolation=cv2.INTER_LINEAR)
    m = np.clip((u - u0) / max(u1 - u0, 1e-6), 0.0, 1.0)[..., None]
    return colour * (1.0 - m) + look.tail_fade_rgb.astype(np.float32) * m


def _crop(lo: np.ndarray, hi: np.ndarray, pad: float, width: int, height: int) -> tuple[int, int, int, int]:
    x0 = max(0, int(np.floor(lo[0] - pad)))
    y0 = max(0, int(np.floor(lo[1] - pad)))
    x1 = min(width, int(np.ceil(hi[0] + pad)) + 1)
    y1 = min(height, int(np.ceil(hi[1] + pad)) + 1)
    return x0, y0, x1, y1


def compose_frame(
    floor: np.ndarray,
    body: FishBody,
    look: FishLook,
    style: FrameStyle,
    *,
    gain: float,
    noise: SensorNoise | None = None,
    others: tuple[tuple[FishBody, FishLook], ...] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """One video frame: floor × shadow, the fish over it, sensor noise.

    Parameters
    ----------
    floor : (H, W, 3) float32
        The static floor from :func:`make_floor`.
    body, look, style
        The posed fish, its looks and the scene options.
    gain : float
        Global illumination factor of this frame.
    noise : SensorNoise or None
        Sensor noise (None: a noiseless frame).
    others : tuple of (FishBody, FishLook)
        More fish drawn under the first one (the first is the one ``coverage`` shows).

    Returns
    -------
    image : (H, W, 3) uint8
        RGB frame.
    coverage : (H, W) float32
        The fish's anti-aliased silhouette (body and fins, not the shadow), ``[0, 1]``.
    """
    height, width = floor.shape[:2]
    # Work in grey levels (0–255) in place: few full-frame passes, this is the hot loop.
    img = floor * np.float32(255.0 * gain)
    fishes = ((body, look), *others)
    # Soft offset shadow of the silhouette: lighter than the fish, darker than the floor.
    off = np.asarray(style.shadow_offset, dtype=np.float64)
    pad = 3.0 * style.shadow_blur + 2.0
    for b, _ in fishes:
        lo, hi = b.contour.min(axis=0), b.contour.max(axis=0)
        x0, y0, x1, y1 = _crop(lo + off, hi + off, pad, width, height)
        if x1 > x0 and y1 > y0 and style.shadow_strength > 0:
            sm = np.zeros((y1 - y0, x1 - x0), np.float32)
            pts = np.round((b.contour + off - (x0, y0)) * _ONE).astype(np.int32)
            cv2.fillPoly(sm, [pts], 1.0, cv2.LINE_AA, _SHIFT)
            sm = cv2.GaussianBlur(sm, (0, 0), style.shadow_blur)
            if style.shadow_rgb is None:
                img[y0:y1, x0:x1] *= (1.0 - style.shadow_strength * sm)[..., None]
            else:
                w_rgb = np.asarray(style.shadow_rgb, dtype=np.float32)
                img[y0:y1, x0:x1] *= 1.0 - style.shadow_strength * sm[..., None] * w_rgb
    coverage = np.zeros((height, width), np.float32)
    for k, (b, lk) in reversed(list(enumerate(fishes))):
        lo, hi = b.contour.min(axis=0), b.contour.max(axis=0)
        x0, y0, x1, y1 = _crop(lo, hi, 2.0, width, height)
        col, alpha = render_fish_layer(
            b, lk, origin=np.array([x0, y0]), size=(x1 - x0, y1 - y0), ss=style.supersample
        )
        region = img[y0:y1, x0:x1]
        img[y0:y1, x0:x1] = region * (1.0 - alpha[..., None]) + col * np.float32(255.0)
        if k == 0:
            coverage[y0:y1, x0:x1] = alpha
    if noise is not None:
        img += noise()
    else:
        img += np.float32(0.5)
    np.clip(img, 0.0, 255.0, out=img)
    return img.astype(np.uint8), coverage
