"""Import the package as it was at a git revision, beside the working tree's, for benchmarks
that time one against the other (``--baseline REV``).

The revision's ``src/fishmocap`` is extracted once per commit into the temporary folder
(``fishmocap-base-<sha>``, kept: its numba cache then survives between runs) and imported
as the package ``fishmocap_base`` (the package's own imports are relative).
"""

from __future__ import annotations

import importlib
import importlib.util
import io
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path
from types import ModuleType, SimpleNamespace

REPO = Path(__file__).resolve().parents[1]


def load_revision(rev: str, module: str) -> ModuleType:
    """``fishmocap.<module>`` of git revision ``rev`` (e.g. ``load_revision("HEAD~3",
    "capture.pipeline")``), imported as ``fishmocap_base.<module>``."""
    sha = subprocess.run(
        ["git", "rev-parse", "--verify", f"{rev}^{{commit}}"],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    root = Path(tempfile.gettempdir()) / f"fishmocap-base-{sha}"
    pkg = root / "src" / "fishmocap"
    if not (pkg / "__init__.py").is_file():
        data = subprocess.run(
            ["git", "archive", sha, "src/fishmocap"], cwd=REPO, check=True, capture_output=True
        ).stdout
        part = Path(tempfile.mkdtemp(prefix=f"fishmocap-base-{sha[:12]}-"))
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            tar.extractall(part, filter="data")
        try:
            part.rename(root)
        except OSError:  # another run extracted it meanwhile
            pass
    if "fishmocap_base" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "fishmocap_base", pkg / "__init__.py", submodule_search_locations=[str(pkg)]
        )
        mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
        sys.modules["fishmocap_base"] = mod
        spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return importlib.import_module(f"fishmocap_base.{module}")


def load_capture(rev: str) -> SimpleNamespace:
    """``CaptureParams`` and ``capture_video`` of git revision ``rev``, wherever that
    revision kept them (``capture_video`` moved from capture.pipeline to io.videocapture)."""
    params = load_revision(rev, "capture.pipeline")
    try:
        video = load_revision(rev, "io.videocapture")
    except ModuleNotFoundError:
        video = params
    return SimpleNamespace(CaptureParams=params.CaptureParams, capture_video=video.capture_video)
