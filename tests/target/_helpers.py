"""Shared builders for the target-model tests: analytic pictures and meshes."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from PIL import Image

PICTURES = (
    "twemoji-1f41f_fish.png",
    "twemoji-1f420_tropical_fish.png",
    "twemoji-1f9dc-200d-2640-fe0f_mermaid.png",
    "twemoji-1f33a_hibiscus.png",
    "larva-template-head.png",
    "larva-template-tail.png",
    "larva-template-preview.png",
)


def save_png(path: Path, img: np.ndarray) -> Path:
    Image.fromarray(img).save(path)
    return path


def ellipse_rgb(
    w: int = 300,
    h: int = 200,
    *,
    axes: tuple[int, int] = (100, 50),
    bg: int = 255,
    fg: tuple[int, int, int] = (30, 90, 200),
) -> np.ndarray:
    img = np.full((h, w, 3), bg, np.uint8)
    cv2.ellipse(img, (w // 2, h // 2), axes, 0, 0, 360, fg, -1, lineType=cv2.LINE_8)
    return img


def fish_mesh(*, left_fin: float = 0.6, right_fin: float = 0.4):
    """A fish-like triangle mesh: head toward +X, back toward +Y, left side toward −Z.

    Body: an ellipsoid 4 long (X), 1.2 high (Y), 0.9 wide (Z), blunt head at +X; a thin
    tapering tail toward −X; two pectoral fins along ∓Z, the left (−Z) one longer.
    """
    import trimesh

    body = trimesh.creation.icosphere(subdivisions=3)
    v = body.vertices.copy()
    # head end blunt, tail end tapering: scale height/width along x
    x = v[:, 0]
    taper = np.where(x < 0, 1.0 + 0.6 * x, 1.0)  # thinner toward −x
    body.vertices = np.column_stack([2.0 * x, 0.6 * v[:, 1] * taper, 0.45 * v[:, 2] * taper])
    parts = [body]
    for side, length in ((-1.0, left_fin), (1.0, right_fin)):
        fin = trimesh.creation.box(extents=(0.35, 0.06, length))
        fin.apply_translation((0.5, -0.1, side * (0.35 + length / 2)))
        parts.append(fin)
    tail = trimesh.creation.box(extents=(1.2, 0.5, 0.08))
    tail.apply_translation((-2.3, 0.0, 0.0))
    parts.append(tail)
    return trimesh.util.concatenate(parts)
