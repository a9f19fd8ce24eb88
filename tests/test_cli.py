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
        capture_output=True, text=True, cwd=cwd, timeout=300,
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
        run_cli("retarget", str(tmp_path / "a.json"), str(tmp_path / "b.fishmodel"), "-o", str(tmp_path / "x.avi2"))
    )
    assert "extension" in line
    line = _one_line_error(
        run_cli("retarget", str(tmp_path / "a.json"), str(tmp_path / "b.fishmodel"), "-o", str(tmp_path / "x.mp4"))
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
