"""A curled character for the benchmarks: a Twemoji fish bent into a C (issue 15).

The twemoji shark the issue measured (3,193 vertices, its body curled at rest) is not in
../shared/data; this bends the Twemoji fish (``pictures/twemoji-1f41f_fish.png``) along
an arc of ``curl`` radians per picture width, which gives a model of the same kind (about
3,300 vertices, its medial axis turning through ~160° at rest). Written once per path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SOURCE = "pictures/twemoji-1f41f_fish.png"


def curled_picture(src: Path, out: Path, *, curl: float = 4.5) -> Path:
    """Bend the RGBA picture ``src`` into a C and write it to ``out`` (PNG)."""
    import cv2

    if out.is_file():
        return out
    img = cv2.imread(str(src), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FileNotFoundError(src)
    w = img.shape[1]
    pad = w // 2
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=(0, 0, 0, 0))
    hh, ww = img.shape[:2]
    cx, cy = ww / 2, hh / 2
    radius = w / curl  # the body's axis follows an arc of this radius
    yy, xx = np.mgrid[0:hh, 0:ww].astype(np.float32)
    dx, dy = xx - cx, yy - (cy + radius)
    map_x = (cx + np.arctan2(dx, -dy) * radius).astype(np.float32)  # arc length → x
    map_y = (cy - radius + np.hypot(dx, dy)).astype(np.float32)  # distance from the arc → y
    bent = cv2.remap(img, map_x, map_y, cv2.INTER_LINEAR, borderValue=(0, 0, 0, 0))
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), bent)
    return out
