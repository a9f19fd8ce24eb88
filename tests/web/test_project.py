"""Project folders: creation from a video + picture (capture, model), layout checks."""

from __future__ import annotations

import json
import threading
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from fishmocap.errors import FishmocapError
from fishmocap.web.project import Project, ProjectError, read_layout, safe_name
from fishmocap.web.server import run_editor


@pytest.mark.slow
def test_run_editor_creates_a_project_from_video_and_picture(
    base_project: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    seen: dict[str, Any] = {}

    def ready(srv: Any) -> None:
        def probe() -> None:
            try:
                req = urllib.request.Request(
                    srv.base_url + "api/project", headers={"X-Fishmocap-Token": srv.token}
                )
                with urllib.request.urlopen(req, timeout=30) as r:
                    seen["info"] = json.loads(r.read())
            finally:
                srv.shutdown()

        threading.Thread(target=probe, daemon=True).start()

    root = tmp_path / "new"
    run_editor(
        root,
        open_browser=False,
        video=base_project / "fish.mp4",
        picture=base_project.parent / "carp.png",
        progress=False,
        ready=ready,
    )
    out = capsys.readouterr().out
    assert "capturing" in out and "building the target model" in out and "http://127.0.0.1:" in out
    info = seen["info"]
    assert info["source"]["frame_count"] == 30 and list(info["models"]) == ["carp"]
    layout = json.loads((root / "project.json").read_text())
    assert layout["video"] == "fish.mp4" and layout["models"] == {"carp": "carp.fishmodel"}
    p = Project(root)  # the captured motion tracks the synthetic fish
    assert len(p.motion.tracked_frames) >= 27


def test_not_a_project_without_video_and_picture(tmp_path: Path) -> None:
    with pytest.raises(ProjectError, match="--video and --picture"):
        run_editor(tmp_path, open_browser=False)


def test_project_json_cannot_point_outside(project_dir: Path, tmp_path: Path) -> None:
    (project_dir / "project.json").write_text(
        json.dumps({"motion": "../outside.motion.json", "models": {"carp": "carp.fishmodel"}})
    )
    (tmp_path / "outside.motion.json").write_text("{}")
    with pytest.raises(ProjectError, match="outside the project"):
        read_layout(project_dir)
    (project_dir / "project.json").write_text(
        json.dumps({"motion": "fish.motion.json", "models": {"../x": "carp.fishmodel"}})
    )
    with pytest.raises(ProjectError, match="plain file name"):
        read_layout(project_dir)
    (project_dir / "project.json").write_text("{broken")
    with pytest.raises(FishmocapError, match="not valid JSON"):
        read_layout(project_dir)


def test_found_by_search_and_ambiguity_reported(project_dir: Path) -> None:
    lay = read_layout(project_dir)
    assert lay.motion.name == "fish.motion.json" and list(lay.models) == ["carp"]
    assert lay.video is not None and lay.video.name == "fish.mp4"
    (project_dir / "other.motion.json").write_text((project_dir / "fish.motion.json").read_text())
    with pytest.raises(ProjectError, match="several motion files"):
        read_layout(project_dir)


@pytest.mark.parametrize("bad", ["..", "../a", "a/b", ".hidden", "", "a\\b", "x" * 200, "a\x00b"])
def test_safe_name_refuses(bad: str) -> None:
    with pytest.raises(ProjectError):
        safe_name(bad)
