"""mypy on src/fishmocap, with pyproject.toml's ``[tool.mypy]`` settings (issue 17).

The data types, the file formats and the stage interfaces are checked, and so is the rest
of the package but for the modules ``[[tool.mypy.overrides]]`` still exempts (each to be
removed once it passes). Skips when mypy (the ``test`` extra) is absent. A cold run takes
about 15 s of CPU; mypy's cache (``.mypy_cache/``) makes a repeated run take about 2 s.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

api = pytest.importorskip("mypy.api")

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = ROOT / "pyproject.toml"

#: Never exempted: the types crossing stage boundaries and the interfaces between stages.
MUST_CHECK = (
    "fishmocap.motion", "fishmocap.model", "fishmocap.animation", "fishmocap.errors",
    "fishmocap._atomic", "fishmocap.io.sources", "fishmocap.io.motionfile",
    "fishmocap.io.modelfile", "fishmocap.io.animationfile", "fishmocap.capture.pipeline",
    "fishmocap.target.build", "fishmocap.retarget.mls", "fishmocap.render.gl",
    "fishmocap.render.gltf", "fishmocap.render.overlay", "fishmocap.science.export",
    "fishmocap.science.poseimport", "fishmocap.science.kinematics", "fishmocap.live.loop",
)  # fmt: skip


def _mypy(*args: str, monkeypatch: pytest.MonkeyPatch) -> tuple[str, int]:
    monkeypatch.chdir(ROOT)  # the config's paths (files, mypy_path) are the repo's
    out, err, status = api.run(["--config-file", str(PYPROJECT), "--no-error-summary", *args])
    return out + err, status


def test_exempt_modules_leave_the_interfaces_checked() -> None:
    conf = tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))["tool"]["mypy"]
    exempt = {m for o in conf.get("overrides", []) if o.get("ignore_errors") for m in o["module"]}
    assert conf["files"] == ["src/fishmocap"]
    assert not exempt & set(MUST_CHECK)
    assert all(m.startswith("fishmocap.") and "*" not in m for m in exempt)  # one module each


def test_mypy_passes_on_the_package(monkeypatch: pytest.MonkeyPatch) -> None:
    out, status = _mypy(monkeypatch=monkeypatch)
    assert status == 0, f"mypy found errors:\n{out}"


def test_mypy_sees_a_wrong_call(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The check can fail: an Animation's place given a motion is an error."""
    code = (
        "from fishmocap.model import TargetModel\n"
        "from fishmocap.motion import Motion\n"
        "from fishmocap.render.gltf import export_glb\n"
        "def f(model: TargetModel, motion: Motion) -> None:\n"
        "    export_glb(model, motion, 'out.glb')\n"
    )
    snippet = tmp_path / "wrong.py"
    snippet.write_text(code, encoding="utf-8")
    out, status = _mypy(str(snippet), monkeypatch=monkeypatch)
    assert status == 1 and 'incompatible type "Motion"; expected "Animation"' in out, out
