"""The editor's pictures: source frames decoded once and kept as JPEG, encoders, upload checks.

Split from :mod:`fishmocap.web.project` (the project model); uses only ``io.sources``.
"""

from __future__ import annotations

import io
import threading

import cv2
import numpy as np
from PIL import Image

from ..io.sources import open_source
from .errors import ProjectError

#: Largest decoded picture accepted for a new model (pixels, not bytes: a small PNG can
#: decode to gigabytes — a decompression bomb).
MAX_UPLOAD_PIXELS = 16_000_000


def check_picture_size(data: bytes, *, max_pixels: int = MAX_UPLOAD_PIXELS) -> tuple[int, int]:
    """The (width, height) of an encoded picture, read from its header without decoding it.

    Raises ``ValueError`` when it cannot be read or has more than ``max_pixels`` pixels.
    """
    try:
        with Image.open(io.BytesIO(data)) as im:  # reads the header only
            w, h = im.size
    except Image.DecompressionBombError:
        raise ValueError(
            f"upload: the picture decodes to far more than {max_pixels / 1e6:.0f} Mpx (the editor's limit)"
        ) from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"upload: not a readable picture ({exc})") from None
    if w * h > max_pixels:
        raise ValueError(
            f"upload: the picture is {w}x{h} ({w * h / 1e6:.0f} Mpx) when decoded; "
            f"the editor takes at most {max_pixels / 1e6:.0f} Mpx"
        )
    return w, h


class FrameCache:
    """Source frames, decoded once in the background and kept as JPEG bytes.

    Scrubbing needs random access; video files decode forward. A thread walks the video
    once (``open_source``) and keeps each frame JPEG-compressed (a few tens of kB), and a
    request for frame ``i`` waits only until that frame is decoded.
    """

    def __init__(self, spec: str | None, frame_count: int, size: tuple[int, int]) -> None:
        self.spec = spec
        self.size = size
        self._frames: dict[int, bytes] = {}
        self._done = spec is None
        self._error: str | None = None if spec else "the project has no source video"
        self._cond = threading.Condition()
        self.frame_count = frame_count
        if spec is not None:
            threading.Thread(target=self._decode, name="fishmocap-frames", daemon=True).start()

    def _decode(self) -> None:
        try:
            with open_source(self.spec) as src:  # type: ignore[arg-type]
                for frame in src:
                    ok, buf = cv2.imencode(
                        ".jpg",
                        cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR),
                        [cv2.IMWRITE_JPEG_QUALITY, 92],
                    )
                    with self._cond:
                        if ok:
                            self._frames[int(frame.index)] = buf.tobytes()
                        self._cond.notify_all()
        except Exception as exc:  # reported to whoever asks for a frame
            with self._cond:
                self._error = f"source video {self.spec!r}: {exc}"
        finally:
            with self._cond:
                self._done = True
                self._cond.notify_all()

    def jpeg(self, index: int, *, timeout: float = 60.0) -> bytes | None:
        """The frame's JPEG bytes; None when the video has no such frame."""
        with self._cond:
            ok = self._cond.wait_for(lambda: index in self._frames or self._done, timeout=timeout)
            if not ok:
                raise ProjectError(f"frame {index}: still decoding the source video, try again")
            if index in self._frames:
                return self._frames[index]
            if self._error and not self._frames:
                raise ProjectError(self._error)
            return None

    def rgb(self, index: int) -> np.ndarray | None:
        data = self.jpeg(index)
        if data is None:
            return None
        bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ProjectError(f"frame {index}: its cached JPEG does not decode")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def blank_frame(size: tuple[int, int]) -> np.ndarray:
    w, h = size
    return np.full((h, w, 3), 40, np.uint8)


def encode_jpeg(rgb: np.ndarray, quality: int = 88) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ProjectError("could not encode a JPEG frame")
    return buf.tobytes()


def encode_png(rgba: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(rgba).save(buf, format="PNG")
    return buf.getvalue()
