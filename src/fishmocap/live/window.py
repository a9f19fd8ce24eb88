"""The live window (Tk, from the standard library): source + overlay beside the model.

Keys: ``space`` or ``p`` pause / resume, ``r`` reselect (the largest moving object; or
click the fish), ``s`` start / stop recording, ``q`` or ``Esc`` quit. A click on the
source panel selects the fish under the pointer. The status line shows the output FPS,
the per-stage milliseconds (medians of the last 30 frames), drops, the tracker's state
and REC while recording.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import DisplayError, MissingDependencyError

__all__ = ["LiveWindow"]

_STAGES = ("background", "filter", "features", "retarget", "render")


class LiveWindow:
    """A Tk window driven from the loop's thread (:meth:`poll` between frames).

    Parameters
    ----------
    pipe : LivePipeline
        The loop it controls (pause, reselect, stop).
    recording : bool
        Whether recording is on at the start (``s`` toggles :attr:`recording`).
    title : str
        Window title.
    """

    def __init__(self, pipe: Any, *, recording: bool = False, title: str = "fishmocap live") -> None:
        try:
            import tkinter as tk

            from PIL import ImageTk  # noqa: F401  (Pillow built with Tk support)
        except ImportError as exc:
            raise MissingDependencyError(
                f"live window: needs tkinter and Pillow's ImageTk ({exc}); run with --headless"
            ) from None
        try:
            self._root = tk.Tk()
        except tk.TclError as exc:
            msg = " ".join(str(exc).split())
            raise DisplayError(f"live: cannot open a window ({msg}); run with --headless") from None
        self.pipe = pipe
        self.recording = bool(recording)
        self.message = ""
        self._root.title(title)
        self._label = tk.Label(self._root, borderwidth=0, cursor="crosshair")
        self._label.pack()
        self._status = tk.Label(self._root, anchor="w", justify="left", font="TkFixedFont")
        self._status.pack(fill="x")
        self._photo: Any = None
        self._scale = 1.0  # displayed pixels per composed-view pixel
        self._max_w = max(320, int(self._root.winfo_screenwidth() * 0.95))
        self._root.bind("<Key>", self._on_key)
        self._label.bind("<Button-1>", self._on_click)
        self._root.protocol("WM_DELETE_WINDOW", pipe.stop)
        self._closed = False

    # ------------------------------------------------------------------ input
    def _on_key(self, ev: Any) -> None:
        k = (ev.keysym or "").lower()
        if k in ("q", "escape"):
            self.pipe.stop()
        elif k in ("space", "p"):
            self.pipe.toggle_pause()
            self.message = "paused" if self.pipe.paused else ""
        elif k == "s":
            self.recording = not self.recording
            self.message = "recording" if self.recording else "recording stopped"
        elif k == "r":
            self.pipe.reselect(None)
            self.message = "reselect: the largest moving object (or click the fish)"

    def _on_click(self, ev: Any) -> None:
        """Display pixel → composed-view pixel → source pixel (the left panel is the
        source frame at its own size)."""
        x, y = ev.x / self._scale, ev.y / self._scale
        if 0 <= x < self.pipe.source.width and 0 <= y < self.pipe.source.height:
            self.pipe.reselect((x, y))
            self.message = f"select ({x:.0f}, {y:.0f})"

    # ----------------------------------------------------------------- output
    def show(self, view: np.ndarray, stats: Any) -> None:
        """Display one composed view (H, W, 3) uint8 and the status line."""
        import cv2
        from PIL import Image, ImageTk

        if self._closed:
            return
        h, w = view.shape[:2]
        self._scale = min(1.0, self._max_w / w)
        img = view
        if self._scale < 1.0:
            img = cv2.resize(view, (int(w * self._scale), int(h * self._scale)),
                             interpolation=cv2.INTER_AREA)
        self._photo = ImageTk.PhotoImage(Image.fromarray(img))
        self._label.config(image=self._photo)
        parts = [f"{stats.recent_fps():5.1f} FPS"]
        for k in _STAGES:
            ms = stats.recent_ms(k)
            if ms is not None:
                parts.append(f"{k} {ms:.1f}")
        parts.append(f"ms | dropped {stats.frames_dropped}")
        if stats.last_state:
            parts.append(stats.last_state)
        if self.recording:
            parts.append("REC")
        if self.message:
            parts.append(f"| {self.message}")
        self._status.config(text="  ".join(parts))

    def poll(self) -> None:
        """Handle pending window events (keys, clicks, redraws)."""
        if not self._closed:
            self._root.update()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._root.destroy()
            except Exception:  # noqa: BLE001 - the display may be gone already
                pass
