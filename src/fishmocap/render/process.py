"""A :class:`~fishmocap.render.gl.Renderer` in a child process (the live loop's render stage).

moderngl holds the GIL through every call, including the time a software rasteriser
(llvmpipe) takes to draw and read a frame back, so a renderer in one of the live loop's
threads stalls the Python parts of every other stage (capture, features, decoding) for
3–5 ms a frame. In a child process it stalls nothing: the parent copies the vertices into
shared memory, sends one small message and waits on the pipe (without the GIL) while the
child draws straight into a ring of shared output frames.

    with RenderProcess(model, size=(960, 544), world_size=(960, 544),
                       background=(1.0, 1.0, 1.0, 1.0)) as rp:
        rgba = rp.render(vertices)   # (H, W, 4) uint8, a view of the shared ring

The frame returned stays valid until ``ring - 1`` more frames have been rendered (copy it
to keep it). Every pixel is the one :meth:`Renderer.render` gives in-process (tested).
The child is a fresh interpreter, ``python -m fishmocap.render.process`` (never a fork:
the parent has threads and possibly a GL context; and not multiprocessing's ``spawn``,
which re-imports the caller's main script, so a script without an ``if __name__ ==
"__main__"`` guard would start itself again), talking over two pipes. POSIX only (shared
memory in ``/dev/shm``); elsewhere the constructor raises and callers render in-process.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import traceback
from multiprocessing import shared_memory
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from ..errors import FishmocapError
from ..model import TargetModel
from .gl import RenderError

__all__ = ["RenderProcess"]

#: Seconds to wait for the child to start (imports, GL context) and for one frame.
START_TIMEOUT = 60.0
FRAME_TIMEOUT = 10.0


def _attach(name: str, shape: tuple[int, ...], dtype: Any) -> np.memmap:
    # /dev/shm/<name> is the POSIX segment the parent made; mapped as a file, so that this
    # process's resource tracker never adopts (and at exit unlinks) the parent's memory.
    return np.memmap(os.path.join("/dev/shm", name.lstrip("/")), dtype=dtype, mode="r+", shape=shape)


def _serve(conn: Connection) -> None:
    """The child: receive the set-up, attach the shared buffers, render on request."""
    from .gl import Renderer

    model, size, world_size, background, names, ring = pickle.loads(conn.recv_bytes())
    w, h = size
    verts = _attach(names[0], (model.n_vertices, 3), np.float64)
    frames = _attach(names[1], (ring, h, w, 4), np.uint8)
    renderer = None
    try:
        try:
            renderer = Renderer(model, size=size, world_size=world_size, background=background)
        except Exception as exc:  # noqa: BLE001 - reported to the parent, which falls back
            conn.send(("error", " ".join(str(exc).split()) or type(exc).__name__))
            return
        conn.send(("ready", renderer.backend))
        while True:
            msg = conn.recv()
            if msg is None:
                break
            kind = msg[0]
            try:
                if kind == "render":
                    _, slot, ncols = msg
                    renderer.render(verts[:, :ncols], out=frames[slot], reuse_out=True)
                    conn.send(("done", slot))
                elif kind == "world":
                    renderer.close()
                    renderer = None
                    renderer = Renderer(model, size=size, world_size=msg[1], background=background)
                    conn.send(("done", -1))
                else:
                    conn.send(("error", f"unknown request {kind!r}"))
            except Exception as exc:  # noqa: BLE001 - one bad frame is the parent's error
                text = " ".join(str(exc).split()) or type(exc).__name__
                conn.send(("error", f"{text}\n{traceback.format_exc(limit=3)}"))
    except (EOFError, KeyboardInterrupt, BrokenPipeError, ConnectionResetError):
        pass  # the parent went away
    finally:
        if renderer is not None:
            renderer.close()
        del verts, frames


def _child_main(argv: list[str]) -> int:
    """``python -m fishmocap.render.process READ_FD WRITE_FD`` (started by RenderProcess)."""
    r, w = (int(v) for v in argv)
    conn = _Duplex(Connection(r, writable=False), Connection(w, readable=False))
    _serve(conn)  # type: ignore[arg-type]
    return 0


class _Duplex:
    """Two one-way pipe connections as one (recv on one, send on the other)."""

    def __init__(self, rx: Connection, tx: Connection) -> None:
        self.rx, self.tx = rx, tx

    def recv(self) -> Any:
        return self.rx.recv()

    def recv_bytes(self) -> bytes:
        return self.rx.recv_bytes()

    def poll(self, timeout: float) -> bool:
        return self.rx.poll(timeout)

    def send(self, obj: Any) -> None:
        self.tx.send(obj)

    def send_bytes(self, data: bytes) -> None:
        self.tx.send_bytes(data)

    def close(self) -> None:
        self.rx.close()
        self.tx.close()


class RenderProcess:
    """Render one model in a child process; see the module docstring.

    Parameters
    ----------
    model : TargetModel
    size : (W, H) int
        Output size in pixels.
    world_size : (w, h) float
        The world rectangle that fills the output (as :class:`Renderer`).
    background : (r, g, b[, a]) or None
        Clear colour (as :class:`Renderer`; no per-frame background pictures here).
    ring : int
        Output frames in the shared ring (>= 2).

    Raises
    ------
    RenderError
        The child could not start or could not make a renderer (the caller may render
        in-process instead).
    """

    def __init__(
        self,
        model: TargetModel,
        *,
        size: tuple[int, int],
        world_size: tuple[float, float],
        background: Any = None,
        ring: int = 3,
    ) -> None:
        if not isinstance(model, TargetModel):
            raise FishmocapError(f"RenderProcess: model: expected a TargetModel, got {type(model).__name__}")
        if int(ring) < 2:
            raise ValueError(f"ring: expected >= 2, got {ring!r}")
        w, h = (int(v) for v in size)
        if w < 1 or h < 1:
            raise RenderError(f"size: expected positive (W, H), got {size!r}")
        self.size = (w, h)
        self.world_size = (float(world_size[0]), float(world_size[1]))
        self.ring = int(ring)
        self._n = model.n_vertices
        self._proc: Any = None
        self._conn: Any = None
        self._shm_v = shared_memory.SharedMemory(create=True, size=max(1, self._n * 3 * 8))
        self._shm_o = shared_memory.SharedMemory(create=True, size=self.ring * h * w * 4)
        self._verts = np.ndarray((self._n, 3), np.float64, buffer=self._shm_v.buf)
        self._frames = np.ndarray((self.ring, h, w, 4), np.uint8, buffer=self._shm_o.buf)
        self._slot = 0
        try:
            if os.name != "posix" or not os.path.isdir("/dev/shm"):
                raise RenderError("render process: needs POSIX shared memory (/dev/shm)")
            p_rx, c_tx = os.pipe()
            c_rx, p_tx = os.pipe()
            try:
                self._proc = subprocess.Popen(
                    [sys.executable, "-m", "fishmocap.render.process", str(c_rx), str(c_tx)],
                    pass_fds=(c_rx, c_tx),
                    stdin=subprocess.DEVNULL,
                )
            except OSError as exc:
                for fd in (p_rx, c_tx, c_rx, p_tx):
                    os.close(fd)
                raise RenderError(f"render process: cannot start ({exc})") from None
            os.close(c_rx)
            os.close(c_tx)
            self._conn = _Duplex(Connection(p_rx, writable=False), Connection(p_tx, readable=False))
            setup = (model, self.size, self.world_size, background,
                     (self._shm_v.name, self._shm_o.name), self.ring)
            self._conn.send_bytes(pickle.dumps(setup, protocol=pickle.HIGHEST_PROTOCOL))
            kind, value = self._reply(START_TIMEOUT, "start")
            if kind != "ready":
                raise RenderError(f"render process: {value}")
            #: The child's backend ("gl" or "cpu").
            self.backend: str = value
        except BaseException:
            self.close()
            raise

    def _reply(self, timeout: float, what: str) -> tuple[str, Any]:
        try:
            if not self._conn.poll(timeout):
                code = None if self._proc is None else self._proc.poll()
                raise RenderError(
                    f"render process: no answer to {what} in {timeout:g} s"
                    + ("" if code is None else f" (it exited with code {code})")
                )
            return self._conn.recv()
        except (EOFError, OSError):
            code = None if self._proc is None else self._proc.wait(timeout=5.0)
            raise RenderError(f"render process: it exited during {what} (code {code})") from None

    def _send(self, msg: Any, what: str) -> None:
        try:
            self._conn.send(msg)
        except (BrokenPipeError, OSError):
            code = None if self._proc is None else self._proc.poll()
            raise RenderError(f"render process: it has exited (code {code}); cannot send {what}") from None

    def set_world_size(self, world_size: tuple[float, float]) -> None:
        """Map another world rectangle onto the output (Eq. 11's scale changed)."""
        ws = (float(world_size[0]), float(world_size[1]))
        if ws == self.world_size:
            return
        self._send(("world", ws), "a new world size")
        kind, value = self._reply(START_TIMEOUT, "a new world size")
        if kind != "done":
            raise RenderError(f"render process: {value}")
        self.world_size = ws

    def render(self, vertices: Any) -> np.ndarray:
        """Draw the model with these vertex positions ((V, 2) or (V, 3), world units);
        returns the (H, W, 4) uint8 frame, a view of the shared ring."""
        if self._proc is None:
            raise RenderError("render process: already closed")
        v = np.asarray(vertices)
        if v.ndim != 2 or v.shape[0] != self._n or v.shape[1] not in (2, 3):
            raise RenderError(f"vertices: expected ({self._n}, 2) or ({self._n}, 3), got {v.shape}")
        ncols = v.shape[1]
        self._verts[:, :ncols] = v
        slot = self._slot
        self._slot = (slot + 1) % self.ring
        self._send(("render", slot, ncols), "a frame")
        kind, value = self._reply(FRAME_TIMEOUT, "a frame")
        if kind != "done":
            raise RenderError(f"render process: {value}")
        return self._frames[slot]

    def close(self) -> None:
        """Stop the child and free the shared memory (idempotent)."""
        proc, self._proc = self._proc, None
        if proc is not None:
            try:
                if proc.poll() is None:
                    self._conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=2.0)
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        for name in ("_verts", "_frames"):
            if hasattr(self, name):
                delattr(self, name)
        for shm in (getattr(self, "_shm_v", None), getattr(self, "_shm_o", None)):
            if shm is not None:
                shm.close()
                try:
                    shm.unlink()
                except FileNotFoundError:
                    pass
        self._shm_v = self._shm_o = None  # type: ignore[assignment]

    def __enter__(self) -> RenderProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten close(): do not leave the child behind
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
