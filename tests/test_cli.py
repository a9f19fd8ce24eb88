"""The command line: bad input gets a one-line error, a non-zero exit and no output file."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fishmocap.cli import main


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "fishmocap.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def _one_line_error(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode != 0, proc.stdout + proc.stderr
    err = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert "Traceback" not in proc.stderr, proc.stderr
    return err[-1]


def test_version_and_help() -> None:
    proc = run_cli("--version")
    assert proc.returncode == 0 and "fishmocap" in proc.stdout
    for cmd in ("capture", "model", "retarget", "live", "edit", "demo", "synth"):
        h = run_cli(cmd, "--help")
        assert h.returncode == 0 and "usage" in h.stdout.lower(), cmd


def test_no_command_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "capture" in capsys.readouterr().out


def test_missing_video(tmp_path: Path) -> None:
    out = tmp_path / "m.motion.json"
    line = _one_line_error(run_cli("capture", str(tmp_path / "nope.mp4"), "-o", str(out)))
    assert "nope.mp4" in line
    assert not out.exists()


def test_unreadable_video(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"this is not a video at all" * 100)
    out = tmp_path / "m.motion.json"
    line = _one_line_error(run_cli("capture", str(bad), "-o", str(out)))
    assert "bad.mp4" in line
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [bad]  # no temp files left behind


def test_empty_image_folder(tmp_path: Path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    out = tmp_path / "m.motion.json"
    line = _one_line_error(run_cli("capture", str(folder), "-o", str(out)))
    assert "frames" in line
    assert not out.exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--u-num", "0"], "u-num"),
        (["--l-num", "abc"], "l-num"),
        (["--harmonics", "-3"], "harmonics"),
        (["--scale", "0"], "scale"),
        (["--select", "12"], "select"),
        (["--background", "nonsense"], "nonsense"),
    ],
)
def test_nonsense_capture_options(tmp_path: Path, args: list[str], needle: str) -> None:
    video = tmp_path / "v.mp4"
    video.write_bytes(b"")
    out = tmp_path / "m.motion.json"
    proc = run_cli("capture", str(video), "-o", str(out), *args)
    assert proc.returncode != 0
    assert needle in proc.stderr
    assert not out.exists()


def test_output_folder_missing(tmp_path: Path) -> None:
    line = _one_line_error(
        run_cli("capture", str(tmp_path), "-o", str(tmp_path / "no" / "such" / "m.motion.json"))
    )
    assert "does not exist" in line


def test_unknown_output_extension(tmp_path: Path) -> None:
    line = _one_line_error(run_cli("capture", str(tmp_path), "-o", str(tmp_path / "m.txt")))
    assert "extension" in line


def test_retarget_unknown_extension_and_missing_inputs(tmp_path: Path) -> None:
    line = _one_line_error(
        run_cli(
            "retarget",
            str(tmp_path / "a.json"),
            str(tmp_path / "b.fishmodel"),
            "-o",
            str(tmp_path / "x.avi2"),
        )
    )
    assert "extension" in line
    line = _one_line_error(
        run_cli(
            "retarget", str(tmp_path / "a.json"), str(tmp_path / "b.fishmodel"), "-o", str(tmp_path / "x.mp4")
        )
    )
    assert "a.json" in line


def test_model_from_empty_picture(tmp_path: Path) -> None:
    from PIL import Image

    pic = tmp_path / "blank.png"
    Image.fromarray(np.full((64, 64, 4), 0, np.uint8)).save(pic)
    out = tmp_path / "m.fishmodel"
    line = _one_line_error(run_cli("model", str(pic), "-o", str(out)))
    assert "blank.png" in line
    assert not out.exists()


@pytest.fixture(scope="module")
def small_job(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A tiny captured motion and two models: one that matches it, one that does not."""
    from importlib import resources

    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.synth import generate_fish_video
    from fishmocap.workflows import capture_to_files, model_to_files

    d = tmp_path_factory.mktemp("job")
    video = generate_fish_video(d / "v.mp4", width=320, height=192, seconds=1.5, seed=2)
    capture_to_files(video.path, CaptureParams(), d / "m.motion.json", progress=False)
    with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as pic:
        model_to_files(pic, d / "ok.fishmodel", density=0.3)
        model_to_files(pic, d / "l25.fishmodel", density=0.3, l_num=25, harmonics=8)
    return {"dir": d, "motion": d / "m.motion.json", "ok": d / "ok.fishmodel", "l25": d / "l25.fishmodel"}


def test_retarget_motion_and_model_that_do_not_belong_together(small_job: dict[str, Path]) -> None:
    out = small_job["dir"] / "x.mp4"
    line = _one_line_error(
        run_cli("retarget", str(small_job["motion"]), str(small_job["l25"]), "-o", str(out))
    )
    assert "l_num" in line or "15" in line
    assert not out.exists()


def test_retarget_empty_motion(small_job: dict[str, Path]) -> None:
    from fishmocap.io.motionfile import load_motion, save_motion
    from fishmocap.motion import Motion, MotionFrame

    m = load_motion(small_job["motion"])
    empty = Motion(source=m.source, params=m.params, frames=[MotionFrame(f.index, f.time) for f in m.frames])
    path = small_job["dir"] / "empty.motion.json"
    save_motion(empty, path)
    out = small_job["dir"] / "e.json"
    line = _one_line_error(run_cli("retarget", str(path), str(small_job["ok"]), "-o", str(out)))
    assert "track" in line.lower()
    assert not out.exists()


def test_retarget_writes_every_format(small_job: dict[str, Path]) -> None:
    import json

    d = small_job["dir"]
    for name in ("a.json", "a.glb", "a.gif"):
        proc = run_cli(
            "retarget",
            str(small_job["motion"]),
            str(small_job["ok"]),
            "-o",
            str(d / name),
            "--interp",
            "1",
            "--no-progress",
        )
        assert proc.returncode == 0, proc.stderr
        assert (d / name).stat().st_size > 0
    doc = json.loads((d / "a.json").read_text())
    assert doc["format"] == "fishmocap.controls"
    n_src = len(json.loads(small_job["motion"].read_text())["frames"])
    assert len(doc["frames"]) == (n_src - 1) * 2 + 1  # --interp 1: one frame between each pair
    assert {"center", "head", "tail", "l_fin", "r_fin", "jun_tl", "up_axis", "low_axis"} <= set(
        doc["frames"][0]
    )
    assert len(doc["frames"][0]["low_axis"]) == 15
