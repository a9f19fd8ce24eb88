"""Export round trips: every format read back by the library that reads it equals the motion file."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fishmocap.cli import main
from fishmocap.errors import FormatError, MissingDependencyError
from fishmocap.io.motionfile import save_motion
from fishmocap.motion import POINT_NAMES, keypoint_names
from fishmocap.science.export import (
    FORMATS,
    export_motion,
    format_for_path,
    skeleton_edges,
    tidy_columns,
    to_movement,
)

from .conftest import truth_motion

pd = pytest.importorskip("pandas")
xr = pytest.importorskip("xarray")
pytest.importorskip("movement")


def _truth_rows(motion):
    """(n_frames_dense, K, 2) positions and (n,) confidence, frame i on row i."""
    n = motion.frames[-1].index + 1
    pos = np.full((n, len(motion.keypoint_names), 2), np.nan)
    conf = np.zeros(n)
    for f in motion.frames:
        if f.pose is not None:
            pos[f.index] = f.pose.keypoints()
            conf[f.index] = f.confidence
    return pos, conf


def test_keypoint_order_is_the_motion_files():
    names = keypoint_names(3, 15)
    assert (
        names[:9]
        == POINT_NAMES
        == ("center", "head", "tail", "l_fin", "r_fin", "jun_tl", "jun_tr", "jun_bl", "jun_br")
    )
    assert names[9:12] == ("up_axis_0", "up_axis_1", "up_axis_2")
    assert names[12] == "low_axis_0" and names[-1] == "low_axis_14" and len(names) == 27


def test_skeleton_follows_the_fish():
    edges = skeleton_edges(3, 4)
    chain = [
        "head",
        "up_axis_2",
        "up_axis_1",
        "up_axis_0",
        "center",
        "low_axis_0",
        "low_axis_1",
        "low_axis_2",
        "low_axis_3",
        "tail",
    ]
    assert edges[: len(chain) - 1] == list(zip(chain[:-1], chain[1:], strict=True))
    assert set(edges[len(chain) - 1 :]) == {
        ("l_fin", "jun_tl"),
        ("l_fin", "jun_bl"),
        ("r_fin", "jun_tr"),
        ("r_fin", "jun_br"),
    }
    # Every keypoint is in the skeleton, and the midline is one path.
    assert {n for e in edges for n in e} == set(keypoint_names(3, 4))


def test_format_from_extension_or_option(tmp_path):
    assert format_for_path("a.csv") == "csv"
    assert format_for_path("a.CSV", "dlc") == "dlc"
    assert format_for_path("a.nc") == "movement"
    assert format_for_path("a.h5") == "dlc"
    assert format_for_path("a.analysis.h5") == "sleap"
    assert format_for_path("a.h5", "sleap") == "sleap"
    assert format_for_path("a.slp") == "sleap"
    assert format_for_path("a.nwb") == "nwb"
    with pytest.raises(FormatError, match="unknown export extension"):
        format_for_path("a.txt")
    with pytest.raises(FormatError, match="nwb file must end .nwb"):
        format_for_path("a.h5", "nwb")
    with pytest.raises(FormatError, match="expected one of"):
        format_for_path("a.h5", "trex")


def test_tidy_csv_round_trips_through_pandas(motion, tmp_path):
    out = export_motion(motion, tmp_path / "fish.csv")
    df = pd.read_csv(out)
    assert list(df.columns) == tidy_columns(motion)
    assert list(df.columns[:6]) == ["frame", "time", "tracked", "confidence", "m_dir_x", "m_dir_y"]
    assert list(df.columns[6:10]) == ["center_x", "center_y", "head_x", "head_y"]
    assert len(df) == len(motion.frames)
    np.testing.assert_array_equal(df["frame"], [f.index for f in motion.frames])
    np.testing.assert_allclose(df["time"], [f.time for f in motion.frames], atol=1e-6)
    np.testing.assert_array_equal(df["tracked"], [f.tracked for f in motion.frames])
    np.testing.assert_array_equal(df["confidence"], motion.confidence)
    xy = df[[c for c in df.columns[6:]]].to_numpy().reshape(len(df), -1, 2)
    np.testing.assert_array_equal(xy, motion.keypoint_array())  # exact: the file's 3 decimals
    m = np.array([f.pose.m_dir if f.pose is not None else [np.nan, np.nan] for f in motion.frames])
    np.testing.assert_allclose(df[["m_dir_x", "m_dir_y"]], m, atol=1e-6)
    assert df.loc[~df["tracked"], "head_x"].isna().all()
    assert (df.loc[~df["tracked"], "confidence"] == 0).all()


def test_movement_dataset_and_netcdf(motion, tmp_path):
    ds = to_movement(motion)
    assert ds.position.dims == ("time", "space", "keypoints", "individuals")
    assert ds.confidence.dims == ("time", "keypoints", "individuals")
    assert list(ds.keypoints.values) == list(motion.keypoint_names)
    assert list(ds.individuals.values) == ["fish"] and ds.attrs["fps"] == motion.source.fps
    pos, conf = _truth_rows(motion)
    np.testing.assert_array_equal(ds.position.values[..., 0].transpose(0, 2, 1), pos)
    np.testing.assert_array_equal(ds.confidence.values[:, 0, 0], conf)
    np.testing.assert_allclose(ds.time.values, np.arange(len(pos)) / motion.source.fps)
    untracked = [f.index for f in motion.frames if not f.tracked]
    assert np.isnan(ds.position.values[untracked]).all() and untracked
    assert motion.to_movement().identical(ds)  # the Motion-level helper is the same
    out = export_motion(motion, tmp_path / "fish.nc")
    back = xr.open_dataset(out).load()
    np.testing.assert_array_equal(back.position.values, ds.position.values)
    np.testing.assert_array_equal(back.confidence.values, ds.confidence.values)
    assert list(back.keypoints.values) == list(motion.keypoint_names)
    assert back.attrs["source_software"] == "fishmocap" and back.attrs["fps"] == motion.source.fps


@pytest.mark.parametrize("suffix", [".h5", ".csv"])
def test_deeplabcut_round_trips_through_movement_and_pandas(motion, tmp_path, suffix):
    from movement.io import load_poses

    out = export_motion(motion, tmp_path / f"fishDLC{suffix}", "dlc")
    ds = load_poses.from_dlc_file(out, fps=motion.source.fps)
    pos, conf = _truth_rows(motion)
    np.testing.assert_array_equal(ds.position.values[..., 0].transpose(0, 2, 1), pos)
    np.testing.assert_array_equal(ds.confidence.values[:, :, 0], np.repeat(conf[:, None], pos.shape[1], 1))
    assert list(ds.keypoints.values) == list(motion.keypoint_names)
    df = (
        pd.read_hdf(out, "df_with_missing")
        if suffix == ".h5"
        else pd.read_csv(out, header=[0, 1, 2], index_col=0)
    )
    assert list(df.columns.names) == ["scorer", "bodyparts", "coords"]  # single-animal DLC
    assert set(df.columns.get_level_values("scorer")) == {"fishmocap"}
    assert list(df.columns.get_level_values("coords")[:3]) == ["x", "y", "likelihood"]
    np.testing.assert_array_equal(df.xs("x", axis=1, level="coords").to_numpy(), pos[..., 0])


@pytest.mark.parametrize("name", ["fish.analysis.h5", "fish.slp"])
def test_sleap_round_trips_through_sleap_io(motion, tmp_path, name):
    sio = pytest.importorskip("sleap_io")
    out = export_motion(motion, tmp_path / name)
    labels = sio.load_analysis_h5(str(out)) if name.endswith(".h5") else sio.load_slp(str(out))
    names = list(motion.keypoint_names)
    assert [n.name for n in labels.skeleton.nodes] == names
    edges = {(names[a], names[b]) for a, b in labels.skeleton.edge_inds}
    assert edges == set(skeleton_edges(motion.u_num, motion.l_num))
    if name.endswith(".slp"):  # the analysis file keeps no symmetries
        assert {tuple(sorted(p)) for p in labels.skeleton.symmetry_names} == {
            ("l_fin", "r_fin"),
            ("jun_tl", "jun_tr"),
            ("jun_bl", "jun_br"),
        }
        assert labels.video.filename == motion.source.path
    pos, conf = _truth_rows(motion)
    arr = labels.numpy()  # (frames, tracks, nodes, 2)
    tracked = [f.index for f in motion.frames if f.tracked]
    frame_idx = [lf.frame_idx for lf in labels.labeled_frames]
    assert sorted(frame_idx) == tracked  # untracked frames hold no instance
    # sleap-io holds points as float32: equal to the file's 3 decimals.
    np.testing.assert_array_equal(np.round(arr[tracked, 0].astype(np.float64), 3), pos[tracked])
    scores = {lf.frame_idx: lf.instances[0].numpy(scores=True)[:, 2] for lf in labels.labeled_frames}
    for i in tracked:
        np.testing.assert_allclose(scores[i], conf[i], rtol=1e-6)


def test_nwb_has_the_skeleton_and_every_series(motion, tmp_path):
    pynwb = pytest.importorskip("pynwb")
    pytest.importorskip("ndx_pose")
    out = export_motion(motion, tmp_path / "fish.nwb")
    pos, conf = _truth_rows(motion)
    names = list(motion.keypoint_names)
    with pynwb.NWBHDF5IO(str(out), "r") as io:
        nwb = io.read()
        behavior = nwb.processing["behavior"]
        pe = behavior["PoseEstimation"]
        skel = behavior["Skeletons"].skeletons["fish"]
        assert list(skel.nodes[:]) == names
        edges = {(names[a], names[b]) for a, b in skel.edges[:]}
        assert edges == set(skeleton_edges(motion.u_num, motion.l_num))
        assert pe.skeleton.name == "fish"
        assert set(pe.pose_estimation_series) == set(names)
        assert pe.source_software == "fishmocap"
        assert list(pe.source_video.external_file[:]) == [motion.source.path]
        assert list(pe.source_video.dimension[:]) == [motion.source.width, motion.source.height]
        for k, n in enumerate(names):
            s = pe.pose_estimation_series[n]
            np.testing.assert_array_equal(s.data[:], pos[:, k])
            np.testing.assert_array_equal(s.confidence[:], conf)
            np.testing.assert_allclose(s.timestamps[:], np.arange(len(pos)) / motion.source.fps)
            assert s.unit == "pixels"


def test_skipped_frames_keep_rows_aligned_with_the_video(tmp_path):
    from movement.io import load_poses

    motion = truth_motion(tmp_path, n=10, start=4, untracked=(2,))
    assert motion.frames[0].index == 4
    ds = load_poses.from_dlc_file(export_motion(motion, tmp_path / "late.h5"), fps=30.0)
    assert ds.sizes["time"] == 14
    assert np.isnan(ds.position.values[:4]).all() and np.isnan(ds.position.values[6]).all()
    np.testing.assert_array_equal(ds.position.values[5, :, 1, 0], motion.frames[1].pose.head)


def test_cli_export_and_errors(motion, tmp_path, capsys):
    src = tmp_path / "fish.motion.json"
    save_motion(motion, src)
    assert main(["export", str(src), "-o", str(tmp_path / "fish.nwb")]) == 0
    assert "nwb: 36 frames (34 tracked), 27 keypoints" in capsys.readouterr().out
    assert main(["export", str(src), "-o", str(tmp_path / "x.csv"), "--format", "dlc"]) == 0
    assert pd.read_csv(tmp_path / "x.csv", header=[0, 1, 2], index_col=0).shape == (36, 81)
    assert main(["export", str(src), "-o", str(tmp_path / "x.txt")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("fishmocap: error: ") and "unknown export extension" in err
    assert err.count("\n") == 1
    assert not (tmp_path / "x.txt").exists()


def test_a_failing_writer_leaves_nothing_behind(motion, tmp_path, monkeypatch):
    sio = pytest.importorskip("sleap_io")

    target = tmp_path / "fish.analysis.h5"
    target.write_bytes(b"old")

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(sio, "save_analysis_h5", boom)
    with pytest.raises(RuntimeError):
        export_motion(motion, target)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir() if "fish.analysis" in p.name) == [target.name]


def test_missing_extra_is_one_line_and_fishmocap_imports_without_it(motion, tmp_path, monkeypatch, capsys):
    for mod in [m for m in sys.modules if m.split(".")[0] in ("movement", "sleap_io", "pynwb", "ndx_pose")]:
        monkeypatch.setitem(sys.modules, mod, None)
    monkeypatch.setitem(sys.modules, "movement", None)
    with pytest.raises(MissingDependencyError, match=r"install fishmocap\[science\]"):
        export_motion(motion, tmp_path / "fish.nc")
    src = tmp_path / "m.json"
    save_motion(motion, src)
    assert main(["export", str(src), "-o", str(tmp_path / "fish.nwb")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "install fishmocap[science]" in err
    assert not (tmp_path / "fish.nwb").exists()
    export_motion(motion, tmp_path / "fish.csv")  # the tidy CSV needs no extra
    # A fresh interpreter with the extras blocked imports the package and its CLI.
    code = (
        "import sys\n"
        "for m in ('movement', 'sleap_io', 'pynwb', 'ndx_pose', 'xarray', 'pandas'): sys.modules[m] = None\n"
        "import fishmocap, fishmocap.cli, fishmocap.workflows, fishmocap.science.export, "
        "fishmocap.science.poseimport\n"
        "fishmocap.cli.build_parser()\n"
    )
    env = {"PYTHONPATH": str(Path(__file__).parents[2] / "src")}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_every_format_is_written(motion, tmp_path):
    for fmt, name in zip(FORMATS, ["a.csv", "a.nc", "a.h5", "a.analysis.h5", "a.nwb"], strict=True):
        assert export_motion(motion, tmp_path / name).stat().st_size > 0
        assert format_for_path(name) == fmt


def test_the_docs_examples_run(motion, tmp_path, monkeypatch):
    """Every Python block of docs/science.md runs on files this module wrote."""
    import re

    text = (Path(__file__).parents[2] / "docs" / "science.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 6
    save_motion(motion, tmp_path / "fish.motion.json")
    for name in ("fish.csv", "fish.nc", "fishDLC.h5", "fish.analysis.h5", "fish.slp", "fish.nwb"):
        export_motion(motion, tmp_path / name)
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, "docs/science.md", "exec"), {})
