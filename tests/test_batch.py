"""Batch runs on Dask distributed: 3 tiny generated videos (one unreadable) on 2 local
workers; the summary, the atomic per-video folders, resuming, and joining a cluster."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from fishmocap.batch import BatchOptions, load_select_csv, run_batch  # noqa: E402
from fishmocap.errors import FormatError  # noqa: E402
from fishmocap.io.motionfile import load_motion  # noqa: E402
from fishmocap.synth import generate_fish_video  # noqa: E402

SECONDS = 1.5
FPS = 30.0


@pytest.fixture(scope="module")
def batch_run(tmp_path_factory):  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp("batch")
    vids = root / "videos"
    vids.mkdir()
    truth = {}
    for seed in (1, 2):
        v = generate_fish_video(
            vids / f"fish{seed}.mp4", width=192, height=144, fps=FPS, seconds=SECONDS, seed=seed
        )
        truth[f"fish{seed}"] = v
    (vids / "broken.mp4").write_bytes(b"this is not a video\n" * 10)
    # fish2 is tracked from a point on it (its first truth centre).
    c = truth["fish2"].truth.frames[0].pose.center
    sel = root / "select.csv"
    sel.write_text(f"video,x,y\nfish2.mp4,{c[0]:.1f},{c[1]:.1f}\n")
    out = root / "results"
    report = run_batch(str(vids / "*.mp4"), out, BatchOptions(select_csv=str(sel)), workers=2, progress=False)
    return root, vids, out, report, truth


@pytest.fixture(scope="module")
def cluster():  # type: ignore[no-untyped-def]
    """An existing cluster to join (one in-process worker: no process start-up)."""
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as c:
        yield c


def test_every_video_in_the_summary(batch_run) -> None:  # type: ignore[no-untyped-def]
    root, vids, out, report, truth = batch_run
    assert not report.ok  # one failed: the CLI exits 1
    rows = {r["name"]: r for r in csv.DictReader((out / "summary.csv").open())}
    assert set(rows) == {"broken", "fish1", "fish2"}
    bad = rows["broken"]
    assert bad["status"] == "failed" and "SourceError" in bad["error"] and "\n" not in bad["error"]
    for name in ("fish1", "fish2"):
        r = rows[name]
        assert r["status"] == "done", r
        assert int(r["frames"]) == round(SECONDS * FPS)
        assert float(r["tracked_percent"]) > 90.0
        bl = truth[name].body_length
        assert 0.3 * bl < float(r["mean_speed"]) < 2.0 * bl  # the generator swims ~0.9 BL/s
        assert 2.0 * 0.95 < float(r["tail_beat_hz"]) < 4.0 * 1.05  # the generator's range
        assert float(r["seconds"]) > 0 and float(r["worker_peak_rss_mb"]) > 10
        folder = out / name
        done = json.loads((folder / "done.json").read_text())
        assert done["status"] == "done" and done["frames"] == int(r["frames"])
        motion = load_motion(folder / "fish.motion.json")
        assert len(motion.frames) == int(r["frames"])
    assert not (out / "broken").exists()
    assert not list(out.glob(".*partial*"))
    assert "failed: " in report.text() and "broken.mp4" in report.text()


def test_rerun_skips_done_and_resumes(batch_run, cluster) -> None:  # type: ignore[no-untyped-def]
    root, vids, out, report, truth = batch_run
    before = (out / "fish1" / "fish.motion.json").stat().st_mtime_ns
    # As after a crash: fish2's results gone, a stale staging folder left behind.
    import shutil

    shutil.rmtree(out / "fish2")
    (out / ".fish2.partial-dead0000").mkdir()
    (out / ".fish2.partial-dead0000" / "fish.motion.json").write_text("half")
    again = run_batch(
        [str(vids / "fish1.mp4"), str(vids / "fish2.mp4")],
        out,
        scheduler=cluster.scheduler_address,
        progress=False,
    )
    status = {r.name: r.status for r in again.results}
    assert status == {"fish1": "skipped", "fish2": "done"}
    assert again.ok
    assert (out / "fish1" / "fish.motion.json").stat().st_mtime_ns == before  # untouched
    assert (out / "fish2" / "done.json").is_file()
    assert not list(out.glob(".*partial*"))


def test_joins_an_existing_cluster(batch_run, cluster, tmp_path) -> None:  # type: ignore[no-untyped-def]
    root, vids, out, report, truth = batch_run
    rep = run_batch(
        str(vids / "fish1.mp4"), tmp_path / "r", scheduler=cluster.scheduler_address, progress=False
    )
    assert rep.ok and rep.results[0].status == "done"
    assert (tmp_path / "r" / "fish1" / "done.json").is_file()
    # The work ran on that cluster's worker.
    assert rep.results[0].worker in cluster.scheduler.workers


def test_export_in_batch(batch_run, cluster, tmp_path) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("fishmocap.science.export")
    root, vids, out, report, truth = batch_run
    opts = BatchOptions(exports=("csv",))
    rep = run_batch(
        str(vids / "fish1.mp4"), tmp_path / "r", opts, scheduler=cluster.scheduler_address, progress=False
    )
    assert rep.ok
    assert (tmp_path / "r" / "fish1" / "motion.csv").stat().st_size > 0


def test_select_csv_is_checked(tmp_path) -> None:  # type: ignore[no-untyped-def]
    p = tmp_path / "s.csv"
    p.write_text("video,x,y\na.mp4,1,2\nb.mp4,3\n")
    with pytest.raises(FormatError, match="line 3"):
        load_select_csv(p)
    p.write_text("a.mp4,1.5,2\n")
    assert load_select_csv(p) == {"a.mp4": (1.5, 2.0)}


def test_bad_glob_is_one_line(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from fishmocap.cli import main

    assert main(["batch", str(tmp_path / "none*.mp4"), "-o", str(tmp_path / "r"), "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("fishmocap: error:") and "matches no file" in err
    assert not (tmp_path / "r").exists()


def test_task_writes_kinematics_and_retargeted_model(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # The worker's task itself (no cluster): a model and the kinematics report.
    pytest.importorskip("matplotlib")
    from importlib import resources

    from fishmocap.batch import process_video
    from fishmocap.workflows import model_to_files

    video = generate_fish_video(tmp_path / "short.mp4", width=192, height=144, fps=FPS, seconds=0.7, seed=3)
    pic = resources.files("fishmocap") / "data" / "cartoon_fish.png"
    with resources.as_file(pic) as p:
        model_to_files(p, tmp_path / "cartoon.fishmodel", density=0.3)
    opts = BatchOptions(models=(str(tmp_path / "cartoon.fishmodel"),), kinematics=True, px_per_mm=2.0)
    r = process_video(str(video.path), str(tmp_path), "fish1", opts)
    assert r.status == "done", r.error
    folder = tmp_path / "fish1"
    assert (folder / "cartoon.mp4").stat().st_size > 1000
    assert (folder / "kinematics" / "summary.png").is_file()
    s = json.loads((folder / "kinematics" / "summary.json").read_text())
    assert s["unit"] == "mm" and r.speed_unit == "mm/s"
    assert r.mean_speed == pytest.approx(s["mean_path_speed_mm_per_s"])
    assert json.loads((folder / "done.json").read_text())["status"] == "done"
    # A second call finds it done and does nothing.
    assert process_video(str(video.path), str(tmp_path), "fish1", opts).status == "skipped"


def test_worker_keeps_thinned_outlines_in_memory_and_whole_ones_on_disk() -> None:
    """The worker's copy of a motion (for exports, kinematics, retargeting) keeps every
    keypoint and at most LIGHT_CONTOUR_POINTS outline points; memory stays flat in length."""
    from fishmocap.batch import LIGHT_CONTOUR_POINTS, _light
    from fishmocap.motion import POINT_NAMES, MotionFrame

    from tests.io.test_motionfile import make_pose

    frame = MotionFrame(7, 0.25, make_pose(100.0, 60.0, 0.4), confidence=0.8)
    thin = _light(frame)
    assert thin.pose is not None and frame.pose is not None
    assert 3 <= len(thin.pose.contour) <= LIGHT_CONTOUR_POINTS < len(frame.pose.contour)
    for n in (*POINT_NAMES, "m_dir", "up_axis", "low_axis"):
        np.testing.assert_array_equal(getattr(thin.pose, n), getattr(frame.pose, n))
    assert (thin.index, thin.time, thin.confidence) == (7, 0.25, 0.8)
    assert _light(MotionFrame(8, 0.3, None)).pose is None
