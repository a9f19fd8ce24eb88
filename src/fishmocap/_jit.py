"""The compiled kernels (numba): where they are cached, and compiling them before frame 1.

The per-pixel and per-vertex work (background subtraction, the tracker's segmentation,
the feature extraction, MLS and the fold check, parts of the renderer) is numba code,
compiled on its first call and cached on disk (``cache=True``). A fresh install compiles
for about a minute on two cores before its first frame (issue 15: the capture bar sat on
frame 1 for 35-65 s, saying nothing); every later run loads the cache in about a second.

:func:`configure_cache` picks the cache folder when ``fishmocap`` is imported: numba's
own (``__pycache__`` beside each module) where the package folder is writable, as in an
editable install or a user's venv; otherwise (a wheel in a read-only site-packages, a
container) ``NUMBA_CACHE_DIR`` is set to a user cache folder
(``$XDG_CACHE_HOME/fishmocap/numba``, ``~/.cache/...``), or a temporary one where even
that is read-only. A ``NUMBA_CACHE_DIR`` the user set is left as it is.

:func:`warm_up` compiles (or loads) what a stage needs ahead of its first frame, on
small generated frames, and says so the first time: ``compiling kernels, first run only
…`` with a progress bar on stderr. Only the kernels the run will call are compiled (the
chosen background method's, not every method's). With more than one core the feature
extractor's kernels (about half of the compile time) are compiled in a second process
while this one compiles the segmentation's.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the stages import this module
    from .capture.pipeline import CaptureParams

__all__ = ["cache_folder", "configure_cache", "warm_up"]

_PACKAGE = Path(__file__).resolve().parent

#: Kernel modules of each stage (their sources decide whether the cache is current).
STAGE_MODULES = {
    "capture": ("capture/background.py", "capture/segment.py", "capture/track.py",
                "capture/features.py", "capture/efd.py", "capture/pipeline.py"),
    "retarget": ("retarget/mls.py", "retarget/foldguard.py", "retarget/twolevel.py"),
}

#: Frames of the generated clip the capture is warmed up on (320x192).
WARM_FRAMES = 12

_WARMED: set[str] = set()  # stamps warmed in this process: nothing left to do


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def _user_cache_root() -> Path:
    if sys.platform == "win32":
        return Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")


def configure_cache(package: Path | None = None) -> str | None:
    """Set ``NUMBA_CACHE_DIR`` where the package folder cannot hold numba's cache.

    Returns the folder set (None: numba's in-tree default, or the user's own setting).
    Must run before the kernel modules are imported (``fishmocap/__init__.py`` calls it).
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    pkg = package or _PACKAGE
    if _writable(pkg / "capture" / "__pycache__"):
        return None
    for folder in (_user_cache_root() / "fishmocap" / "numba",
                   Path(tempfile.gettempdir()) / f"fishmocap-numba-{_uid()}"):
        if _writable(folder):
            os.environ["NUMBA_CACHE_DIR"] = str(folder)
            if "numba" in sys.modules:  # imported before us: its config has been read
                sys.modules["numba"].config.CACHE_DIR = str(folder)
            return str(folder)
    return None  # nothing writable: numba compiles in memory each run


def _uid() -> str:
    getuid = getattr(os, "getuid", None)
    return str(getuid()) if getuid is not None else os.environ.get("USERNAME", "user")


def cache_folder() -> Path:
    """Where the kernels are cached (``NUMBA_CACHE_DIR``, or beside the package's modules)."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    return Path(env) if env else _PACKAGE


def _stamp(stages: Sequence[str], key: str) -> Path:
    """A file that exists once these stages were warmed up with these sources."""
    h = hashlib.sha1(f"{sys.version_info[:2]}|{key}".encode())
    for stage in stages:
        for rel in STAGE_MODULES.get(stage, ()):
            p = _PACKAGE / rel
            try:
                st = p.stat()
            except OSError:
                continue
            h.update(f"{rel}:{st.st_mtime_ns}:{st.st_size}".encode())
    folder = cache_folder()
    folder = folder / "__pycache__" if folder == _PACKAGE else folder
    return folder / f"fishmocap-warm-{'-'.join(stages)}-{h.hexdigest()[:16]}"


def _warm_features(u_num: int, l_num: int, harmonics: int) -> None:
    """Compile the feature extractor's kernels on a generated fish (child process)."""
    import cv2
    import numpy as np

    # late: a real cycle (the stages call warm_up), and fishmocap's import stays light
    from .capture.features import extract_features
    from .capture.segment import mask_contour
    from .synth import render_fish_frames

    prev = head = None
    frames = render_fish_frames(width=320, height=192, fps=30.0, seconds=3 / 30, seed=0,
                                u_num=u_num, l_num=l_num, supersample=1, shadow=False)
    for image, _ in frames:
        grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        _, mask = cv2.threshold(grey, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
        contour = mask_contour(mask)
        if contour is None:
            continue
        try:  # with the grey frame, as the capture calls it: the tail trace's kernels too
            pose = extract_features(contour, u_num=u_num, l_num=l_num, harmonics=harmonics,
                                    prev_m_dir=prev, image=grey, prev_head=head)
        except Exception:  # noqa: BLE001 - a warm-up frame that fails compiled what it reached
            continue
        prev = np.array(pose.m_dir, dtype=np.float64)
        head = np.array(pose.head, dtype=np.float64)


def warm_up(
    params: CaptureParams | None = None,
    *,
    deform: str | None = None,
    progress: bool = True,
    parallel: bool | None = None,
) -> bool:
    """Compile (or load from the cache) the kernels a run needs, before its first frame.

    Parameters
    ----------
    params : CaptureParams, optional
        Warm the capture with these options (background method, samples); None: no capture.
    deform : {"rigid", "similarity", "affine"}, optional
        Warm the retargeting with this MLS variant (and the fold check); None: none.
    progress : bool
        Say ``compiling kernels, first run only …`` with a progress bar (stderr) when the
        cache does not hold these stages yet. Nothing is printed once it does.
    parallel : bool, optional
        Compile the feature extractor in a second process (default: with > 1 core).

    Returns
    -------
    bool
        True when this was a first run (nothing cached for these stages and sources).
    """
    stages = [s for s, on in (("capture", params is not None), ("retarget", deform is not None)) if on]
    if not stages:
        return False
    key = ""
    if params is not None:
        key += f"{params.background}|{params.u_num}|{params.l_num}|{params.harmonics}"
    key += f"|{deform}"
    stamp = _stamp(stages, key)
    if str(stamp) in _WARMED:
        return False
    first = not stamp.exists()
    steps: list[tuple[str, Any]] = []
    if params is not None:
        steps.append(("capture", lambda: _warm_capture(params, parallel=first and parallel is not False)))
    if deform is not None:
        steps.append(("retarget", lambda: _warm_retarget(deform)))
    bar = None
    if first and progress:
        from tqdm import tqdm

        print(f"fishmocap: compiling kernels, first run only (cached in {cache_folder()}) …",
              file=sys.stderr, flush=True)
        bar = tqdm(total=len(steps), desc="compiling", unit="stage", file=sys.stderr, leave=False)
    try:
        for name, step in steps:
            if bar is not None:
                bar.set_postfix_str(name)
            step()
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    _WARMED.add(str(stamp))
    if first:
        try:
            stamp.parent.mkdir(parents=True, exist_ok=True)
            stamp.touch()
        except OSError:
            pass
    return first


def _warm_capture(params: CaptureParams, *, parallel: bool) -> None:
    # late: a real cycle (the stages call warm_up), and fishmocap's import stays light
    from .capture.pipeline import CaptureSession
    from .synth import render_fish_frames

    frames = [im for im, _ in render_fish_frames(
        width=320, height=192, fps=30.0, seconds=WARM_FRAMES / 30, seed=1,
        u_num=params.u_num, l_num=params.l_num, supersample=1)]
    child = _start_features_process(params) if parallel and (os.cpu_count() or 1) > 1 else None
    session = CaptureSession(320, 192, _session_params(params), seed_frames=frames)
    segs = [session.segment(im, i) for i, im in enumerate(frames)]
    if child is not None:
        child.wait()  # its kernels are in the cache now: finish() below loads them
    for seg in segs:
        session.finish(seg)


def _start_features_process(params: CaptureParams) -> subprocess.Popen[bytes] | None:
    """A second Python compiling the feature extractor's kernels into the same cache.

    A plain interpreter (not multiprocessing, which would import the caller's ``__main__``
    again), with this process's ``sys.path`` and environment (``NUMBA_CACHE_DIR``). If it
    cannot start or fails, this process compiles whatever it left.
    """
    code = ("from fishmocap._jit import _warm_features; "
            f"_warm_features({int(params.u_num)}, {int(params.l_num)}, {int(params.harmonics)})")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    try:
        return subprocess.Popen([sys.executable, "-c", code], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def _session_params(params: CaptureParams) -> CaptureParams:
    """``params`` for the 320x192 warm-up clip: the same kernels, no selection, scale 1."""
    return dataclasses.replace(params, select=None, scale=1.0, start=0)


def _warm_retarget(deform: str) -> None:
    """MLS (this variant; 2D and 3D outputs) and both stages of the fold check, on a
    small grid: the kernels' types do not depend on the model."""
    import numpy as np

    # late: a real cycle (the stages call warm_up), and fishmocap's import stays light
    from .retarget.foldguard import FoldGuard
    from .retarget.mls import MLSDeformer

    n = 6
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float64)
    xy = np.stack([xx.ravel(), yy.ravel()], 1)
    tris = np.array([(r * n + c, r * n + c + 1, (r + 1) * n + c) for r in range(n - 1)
                     for c in range(n - 1)] + [(r * n + c + 1, (r + 1) * n + c + 1, (r + 1) * n + c)
                                               for r in range(n - 1) for c in range(n - 1)],
                    dtype=np.int64)
    ctrl = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 5.0], [0.0, 5.0], [2.5, 2.5]])
    mls = MLSDeformer(xy, ctrl, kind=deform, alpha=1.25)  # type: ignore[arg-type]
    moved = ctrl + np.array([0.3, -0.2])
    mls.deform(moved)
    out3 = np.zeros((len(xy), 3))
    mls.deform(moved, out=out3)
    folded = xy.copy()
    folded[14] = xy[21] + (xy[21] - xy[14])  # an interior vertex pulled through a neighbour
    folded[0] = xy[7] + (xy[7] - xy[0])  # and an outline one
    FoldGuard(xy, tris).fix(folded)
