"""Outputs never destroy inputs, and OS errors are one line (issue 16, items 2, 3, 10).

Every command refuses, before any work, an output that is one of its inputs (the same
file after links), an output folder it cannot write in; an OS error during the work
(full disk, read-only file system) is ``fishmocap: error: …`` with exit 1 and the old
output intact. The file-system cases use a small tmpfs and skip where none can be mounted.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest


class Run:
    """``fishmocap ARGS`` in this process (a subprocess costs seconds of imports)."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def run_cli(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    from fishmocap.cli import main

    def run(*args: str, cwd: Path | None = None) -> Run:
        if cwd is not None:
            monkeypatch.chdir(cwd)
        argv = list(args) + (
            ["--no-progress"] if args and args[0] in ("capture", "retarget", "synth") else []
        )
        capsys.readouterr()
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse: --help, usage errors
            rc = int(exc.code or 0)
        out, err = capsys.readouterr()
        return Run(rc, out, err)

    return run


def one_line_error(proc: Run) -> str:
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("fishmocap: error: "), proc.stderr
    return lines[0]


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def job(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 1 s synthetic video, its captured motion, a picture and a model built from it."""
    from importlib import resources

    from fishmocap.capture.pipeline import CaptureParams
    from fishmocap.synth import generate_fish_video
    from fishmocap.workflows import capture_to_files, model_to_files

    d = tmp_path_factory.mktemp("outputs")
    generate_fish_video(d / "src.mp4", width=320, height=192, seconds=1.0, seed=4)
    capture_to_files(d / "src.mp4", CaptureParams(), d / "src.motion.json", progress=False)
    pic = d / "pic.png"
    pic.write_bytes((resources.files("fishmocap") / "data" / "cartoon_fish.png").read_bytes())
    model_to_files(pic, d / "f.fishmodel", density=0.3)
    return {
        "dir": d,
        "video": d / "src.mp4",
        "motion": d / "src.motion.json",
        "pic": pic,
        "model": d / "f.fishmodel",
    }


@pytest.mark.parametrize(
    "make_args, victim",
    [
        (lambda j: ["capture", "src.mp4", "-o", "m.motion.json", "--overlay", "src.mp4"], "video"),
        (lambda j: ["capture", "src.mp4", "-o", "m.motion.json", "--overlay", "link.mp4"], "video"),
        (lambda j: ["model", "pic.png", "-o", "p.fishmodel", "--preview", "pic.png"], "pic"),
        (lambda j: ["model", "pic.png", "-o", "f.fishmodel", "--preview", "link.png"], "pic"),
        (lambda j: ["retarget", "src.motion.json", "f.fishmodel", "-o", "src.motion.json"], "motion"),
        (
            lambda j: ["retarget", "src.motion.json", "f.fishmodel", "-o", "src.mp4", "--side-by-side"],
            "video",
        ),
        (lambda j: ["retarget", "src.motion.json", "f.fishmodel", "-o", "hard.mp4"], "video"),
    ],
)
def test_an_output_that_is_an_input_is_refused(job: dict[str, Path], run_cli, make_args, victim: str) -> None:  # type: ignore[no-untyped-def]
    d = job["dir"]
    for name, target in (("link.mp4", "src.mp4"), ("link.png", "pic.png")):
        if not (d / name).is_symlink():
            (d / name).symlink_to(target)
    if not (d / "hard.mp4").exists():
        os.link(d / "src.mp4", d / "hard.mp4")  # the motion's source, under another name
    before = digest(job[victim])
    t0 = time.perf_counter()
    line = one_line_error(run_cli(*make_args(job), cwd=d))
    assert "destroy the input" in line, line
    assert digest(job[victim]) == before
    assert time.perf_counter() - t0 < 30  # refused before the work


def test_model_help_example_keeps_the_picture(run_cli) -> None:  # type: ignore[no-untyped-def]
    out = run_cli("model", "--help").stdout
    example = out.split("example:")[1].split()
    picture = example[2]
    assert picture not in example[3:], example


def test_usage_errors_are_one_line_with_exit_1(run_cli) -> None:  # type: ignore[no-untyped-def]
    for args in (
        ["capture"],
        ["synth", "s.mp4", "--seed", "-1"],
        ["retarget", "--interp", "x"],
        ["nonsense"],
    ):
        one_line_error(run_cli(*args))


def test_absurd_numbers_get_one_line(job: dict[str, Path], run_cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    doc = json.loads(job["motion"].read_text())
    doc["source"]["fps"] = 1e-9
    (tmp_path / "slow.motion.json").write_text(json.dumps(doc))
    line = one_line_error(
        run_cli(
            "retarget", str(tmp_path / "slow.motion.json"), str(job["model"]), "-o", str(tmp_path / "x.mp4")
        )
    )
    assert "fps" in line
    line = one_line_error(
        run_cli("retarget", str(job["motion"]), str(job["model"]), "-o", str(tmp_path / "x.png"))
    )
    assert "numbered" in line and not list(tmp_path.glob("*.png"))


def test_non_utf8_file_names_work(job: dict[str, Path], run_cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from fishmocap.io.motionfile import load_motion

    name = os.fsdecode(b"fisch\xfe.mp4")  # a Latin-1 name on a UTF-8 system
    (tmp_path / name).write_bytes(job["video"].read_bytes())
    out = tmp_path / os.fsdecode(b"m\xff.motion.json")
    proc = run_cli("capture", name, "-o", out.name, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    m = load_motion(out)
    assert m.source.path == name and (tmp_path / m.source.path).exists() and m.tracked_frames


def test_stale_part_files_are_removed_on_the_next_write(tmp_path: Path) -> None:
    from fishmocap._atomic import STALE_PART_SECONDS, write_text_atomic

    target = tmp_path / "m.motion.json"
    stale = tmp_path / ".m.motion.json.k9xq2w1a.part.json"  # what kill -9 leaves behind
    fresh = tmp_path / ".m.motion.json.abcdefgh.part.json"  # someone writing right now
    other = tmp_path / ".other.json.k9xq2w1a.part.json"
    for p in (stale, fresh, other):
        p.write_text("half")
    old = time.time() - STALE_PART_SECONDS - 60
    for p in (stale, other):
        os.utime(p, (old, old))
    write_text_atomic(target, "{}")
    assert not stale.exists() and fresh.exists() and other.exists() and target.read_text() == "{}"


# -- read-only and full file systems: a small tmpfs ----------------------------------------
@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[Path]:
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    try:
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)], capture_output=True, timeout=30
        )
    except (OSError, subprocess.TimeoutExpired):
        pytest.skip("cannot run mount")
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode(errors='replace').strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, timeout=30)


def _fill(mnt: Path) -> None:
    fd = os.open(mnt / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError:
        pass
    finally:
        os.close(fd)


def test_read_only_output_folder_is_refused_before_the_work(
    job: dict[str, Path], run_cli, tmpfs: Path
) -> None:  # type: ignore[no-untyped-def]
    (tmpfs / "m.motion.json").write_text("old")
    subprocess.run(["mount", "-o", "remount,ro", str(tmpfs)], check=True, timeout=30)
    for args in (
        ["capture", str(job["video"]), "-o", str(tmpfs / "m.motion.json")],
        [
            "capture",
            str(job["video"]),
            "-o",
            str(job["dir"] / "ok.motion.json"),
            "--overlay",
            str(tmpfs / "o.mp4"),
        ],
        ["model", str(job["pic"]), "-o", str(tmpfs / "p.fishmodel")],
        ["retarget", str(job["motion"]), str(job["model"]), "-o", str(tmpfs / "a.glb")],
        ["synth", str(tmpfs / "s.mp4"), "--seconds", "1"],
    ):
        line = one_line_error(run_cli(*args))
        assert "read-only" in line and "errno 30" in line, line
    assert (tmpfs / "m.motion.json").read_text() == "old"
    assert not (job["dir"] / "ok.motion.json").exists()


def test_full_disk_is_one_line_and_keeps_the_old_output(job: dict[str, Path], run_cli, tmpfs: Path) -> None:  # type: ignore[no-untyped-def]
    for name in ("m.motion.json", "o.mp4", "a.glb", "c.json"):
        (tmpfs / name).write_text("old")
    _fill(tmpfs)
    for args in (
        ["capture", str(job["video"]), "-o", str(tmpfs / "m.motion.json")],
        [
            "capture",
            str(job["video"]),
            "-o",
            str(job["dir"] / "x.motion.json"),
            "--overlay",
            str(tmpfs / "o.mp4"),
        ],
        ["retarget", str(job["motion"]), str(job["model"]), "-o", str(tmpfs / "o.mp4")],
        ["retarget", str(job["motion"]), str(job["model"]), "-o", str(tmpfs / "a.glb")],
        ["retarget", str(job["motion"]), str(job["model"]), "-o", str(tmpfs / "c.json")],
    ):
        line = one_line_error(run_cli(*args))
        assert "errno 28" in line and ".part" not in line, line
    for name in ("m.motion.json", "o.mp4", "a.glb", "c.json"):
        assert (tmpfs / name).read_text() == "old"
    assert sorted(p.name for p in tmpfs.iterdir()) == ["a.glb", "c.json", "filler", "m.motion.json", "o.mp4"]
