"""Small generated clips whose pixels encode the frame index (known truth for the sources)."""

from __future__ import annotations

import fractions
from pathlib import Path

import av
import numpy as np
import pytest

W, H = 64, 48
BG = 40
RED = (255, 0, 0)


def index_image(i: int, *, width: int = W, height: int = H) -> np.ndarray:
    """An RGB frame: grey background, an 8x8 pure red block whose left edge is at x = 2*i."""
    img = np.full((height, width, 3), BG, np.uint8)
    img[8:16, 2 * i : 2 * i + 8] = RED
    return img


def read_index(img: np.ndarray) -> float:
    """Invert :func:`index_image`: the block's centroid column → frame index."""
    r, g, b = (img[:, :, c].astype(int) for c in range(3))
    mask = (r > 150) & (g < 100) & (b < 100)
    assert mask.any(), "no red block in the frame"
    xs = np.nonzero(mask)[1]
    return (xs.mean() - 3.5) / 2.0


# container suffix → (codec, pixel format, options); all near-lossless
CODECS: dict[str, tuple[str, str, dict[str, str]]] = {
    ".mp4": ("libx264", "yuv444p", {"crf": "0"}),
    ".mkv": ("libx264", "yuv444p", {"crf": "0"}),
    ".mov": ("mpeg4", "yuv420p", {"qscale": "1"}),
    ".avi": ("mjpeg", "yuvj444p", {"q": "1"}),
}


def make_video(
    path: Path, *, n: int = 20, fps: float = 25, width: int = W, height: int = H
) -> Path:
    codec, pix, opts = CODECS[path.suffix]
    with av.open(str(path), "w") as out:
        s = out.add_stream(codec, rate=fractions.Fraction(fps).limit_denominator(1000))
        s.width, s.height, s.pix_fmt = width, height, pix
        s.options = opts
        for i in range(n):
            frame = av.VideoFrame.from_ndarray(
                index_image(i, width=width, height=height), format="rgb24"
            )
            for p in s.encode(frame):
                out.mux(p)
        for p in s.encode():
            out.mux(p)
    return path


@pytest.fixture
def clip(tmp_path: Path) -> Path:
    """A 20-frame 25 fps 64x48 H.264 mp4."""
    return make_video(tmp_path / "clip.mp4", n=20, fps=25)
