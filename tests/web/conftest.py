"""Editor test projects built from the synthetic fish (known truth), and a live server."""

from __future__ import annotations

import shutil
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

#: Small, fast material: 30 frames of 320x240 video and a 256 px picture (~3 k vertices).
VIDEO = {"width": 320, "height": 240, "fps": 15.0, "seconds": 2.0, "seed": 3}


def build_project(root: Path) -> Path:
    """A project folder: synthetic video, its true motion, a model built from a picture."""
    from PIL import Image

    from fishmocap.io.modelfile import save_model
    from fishmocap.io.motionfile import save_motion
    from fishmocap.synth import generate_fish_video, render_fish_picture
    from fishmocap.target.build import build_model

    root.mkdir(parents=True, exist_ok=True)
    synth = generate_fish_video(root / "fish.mp4", **VIDEO)
    save_motion(synth.truth, root / "fish.motion.json")
    picture, _ = render_fish_picture(size=256, seed=1)
    pic = root.parent / "carp.png"
    Image.fromarray(picture).save(pic)
    save_model(build_model(pic, progress=False), root / "carp.fishmodel")
    return root


@pytest.fixture(scope="session")
def base_project(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_project(tmp_path_factory.mktemp("editor-base") / "project")


@pytest.fixture
def project_dir(base_project: Path, tmp_path: Path) -> Path:
    """A fresh copy of the base project for one test (tests edit it)."""
    dst = tmp_path / "project"
    shutil.copytree(base_project, dst)
    return dst


@pytest.fixture
def server(project_dir: Path) -> Iterator[object]:
    from fishmocap.web.server import make_server

    srv = make_server(project_dir)
    t = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    t.start()
    try:
        yield srv
    finally:
        srv.shutdown()
        srv.server_close()
        t.join(5)
