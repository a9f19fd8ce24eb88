"""The live window (Tk, from the standard library): source + overlay beside the model.

Keys: space pause/resume, r reselect (then click the fish), s start/stop recording,
q or Esc quit. A click on the source half selects the fish under the pointer.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class LiveWindow:
    def __init__(self, pipe: Any, *, title: str = "fishmocap live") -> None:
        import tkinter as tk

        from PIL import ImageTk  # noqa: F401  (fail early if Pillow lacks Tk support)

        self.pipe = pipe
        self.recording = True
        self._root = tk.Tk()
        self._root.title(title)
        self._label = tk.Label(self._root)
        self._label.pack()
        self._status = tk.Label(self._root, anchor="w", justify="left", font=("TkFixedFont", 9))
        self._status.pack(fill="x")
        self._photo: Any = None
        self._img_w = 1
        self._src_w = max(int(pipe.source.width), 1)
        self._root.bind("<Key>", self._on_key)
        self._label.bind("<Button-1>", self._on_click)
        self._root.protocol("WM_DELETE_WINDOW", pipe.stop)
        self._closed = False

    def _on_key(self, ev: Any) -> None:
        k = (ev.keysym or "").lower()
        if k in ("q", "escape"):
            self.pipe.stop()
        elif k == "space":
            self.pipe.toggle_pause()
        elif k == "s":
            self.recording = not self.recording
        elif k == "r":
            self._status.config(text="click the fish to select it")

    def _on_click(self, ev: Any) -> None:
        # The left half is the source at its own scale in the side-by-side layout.
        scale = self._src_w / max(self._img_w / 2, 1)
        if ev.x <= self._img_w / 2:
            self.pipe.reselect(ev.x * scale, ev.y * scale)

    def show(self, img: np.ndarray, stats: Any) -> None:
        from PIL import Image, ImageTk

        rgb = img[..., :3] if img.shape[2] == 4 else img
        self._img_w = rgb.shape[1]
        self._photo = ImageTk.PhotoImage(Image.fromarray(np.ascontiguousarray(rgb)))
        self._label.config(image=self._photo)
        st = stats.stages
        parts = [f"{stats.fps:5.1f} FPS" if stats.wall_s else ""]
        for k in ("background", "filter", "features", "retarget", "render"):
            if st.get(k):
                parts.append(f"{k} {np.median(st[k][-30:]):.1f} ms")
        parts.append("REC" if self.recording else "")
        self._status.config(text="  ".join(p for p in parts if p))

    def poll(self) -> None:
        if not self._closed:
            self._root.update()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._root.destroy()
