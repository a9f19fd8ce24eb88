"""Pose files from other trackers drive a character: mapping, derived points, retargeting."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fishmocap.cli import main
from fishmocap.errors import FormatError
from fishmocap.io.modelfile import save_model
from fishmocap.io.motionfile import save_motion
from fishmocap.motion import POINT_NAMES
from fishmocap.science.export import export_motion
from fishmocap.science.poseimport import load_pose_file, map_keypoints

from ..retarget._fish import fish_model

pytest.importorskip("movement")

BODY = (*POINT_NAMES, "up_axis", "low_axis")


def _same_points(a, b):
    assert [f.index for f in a.frames] == [f.index for f in b.frames]
    assert [f.tracked for f in a.frames] == [f.tracked for f in b.frames]
    for fa, fb in zip(a.frames, b.frames, strict=True):
        if fa.pose is not None:
            for n in BODY:
                np.testing.assert_array_equal(getattr(fa.pose, n), getattr(fb.pose, n), err_msg=n)


def _polyline_distance(p, poly):
    a, b = poly[:-1], poly[1:]
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.einsum("ij,ij->i", d, d), 0, 1)
    return float(np.min(np.hypot(*(a + t[:, None] * d - p).T)))


@pytest.mark.parametrize("name", ["fishDLC.h5", "fishDLC.csv"])
def test_deeplabcut_import_retargets_like_the_original(motion, tmp_path, name):
    from fishmocap.retarget.twolevel import retarget_motion

    path = export_motion(motion, tmp_path / name, "dlc")
    back = load_pose_file(path, fps=motion.source.fps)
    _same_points(motion, back)  # every body point equals the motion file's
    np.testing.assert_array_equal(back.confidence, motion.confidence)
    assert back.source.fps == motion.source.fps and back.params["imported_from"] == "DeepLabCut"
    # m_dir is not a keypoint: re-derived as the heading from center to head, the
    # capture's definition and the truth's (head minus the body's centre on the spine).
    for fa, fb in zip(motion.tracked_frames, back.tracked_frames, strict=True):
        np.testing.assert_allclose(fb.pose.m_dir, fa.pose.m_dir, atol=1e-3)
    model = fish_model(n_vertices=300)
    a = retarget_motion(motion, model, interp=0, smooth="none", progress=False)
    b = retarget_motion(back, model, interp=0, smooth="none", progress=False)
    assert b.tracked.tolist() == a.tracked.tolist()
    for n in ("center", "head", "tail", "up_axis[0]", "low_axis[14]", "l_fin", "jun_br"):
        np.testing.assert_allclose(b.controls[n], a.controls[n], atol=1e-6, err_msg=n)
    np.testing.assert_allclose(b.vertices, a.vertices, atol=1e-4)


@pytest.mark.parametrize("name", ["fish.nc", "fish.analysis.h5", "fish.nwb", "fish.slp", "fish.csv"])
def test_every_format_imports_back(motion, tmp_path, name):
    path = export_motion(motion, tmp_path / name)
    # movement, NWB and our CSV state the frame rate; DeepLabCut and SLEAP files do not.
    back = load_pose_file(path, fps=None if name.endswith((".nc", ".nwb", ".csv")) else motion.source.fps)
    _same_points(motion, back)
    assert back.source.fps == motion.source.fps
    np.testing.assert_allclose([f.time for f in back.frames], [f.time for f in motion.frames], atol=1e-6)
    np.testing.assert_allclose(back.confidence, motion.confidence, atol=1e-6)


def test_cli_retargets_a_pose_file(motion, tmp_path, capsys):
    model_path = tmp_path / "fish.fishmodel"
    save_model(fish_model(n_vertices=300), model_path)
    src = tmp_path / "m.motion.json"
    save_motion(motion, src)
    dlc = export_motion(motion, tmp_path / "fishDLC.h5")
    args = ["--interp", "0", "--smooth", "none", "--no-progress"]
    assert main(["retarget", str(src), str(model_path), "-o", str(tmp_path / "a.json"), *args]) == 0
    more = ["--pose-fps", "30", "--source-size", "320x240"]
    assert main(["retarget", str(dlc), str(model_path), "-o", str(tmp_path / "b.json"), *more, *args]) == 0
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads((tmp_path / "b.json").read_text())
    assert b["world_size"] == a["world_size"] and len(b["frames"]) == len(motion.frames)
    for fa, fb in zip(a["frames"], b["frames"], strict=True):
        assert fa["tracked"] == fb["tracked"]
        for n in ("center", "head", "tail", "l_fin", "jun_br", "low_axis"):
            np.testing.assert_allclose(fb[n], fa[n], atol=2e-3, err_msg=n)
    # A DeepLabCut file states no frame rate: one line asking for it.
    assert main(["retarget", str(dlc), str(model_path), "-o", str(tmp_path / "c.json"), *args]) == 1
    err = capsys.readouterr().err
    assert "states no frame rate; give --pose-fps" in err and err.count("\n") == 1


def _alias_file(motion, tmp_path, names, pick, *, suffix=".h5"):
    """A DeepLabCut file written by movement with other trackers' keypoint names."""
    from movement.io import load_poses, save_poses

    pos = np.full((len(motion.frames), 2, len(names), 1), np.nan)
    for k, f in enumerate(motion.frames):
        if f.pose is not None:
            pos[k, :, :, 0] = np.array([pick(f.pose, n) for n in names]).T
    ds = load_poses.from_numpy(
        pos,
        np.ones(pos.shape[:1] + pos.shape[2:]),
        keypoint_names=names,
        individual_names=["id_0"],
        fps=motion.source.fps,
    )
    path = tmp_path / f"alias{suffix}"
    save_poses.to_dlc_file(ds, path, split_individuals=False)
    return path


def test_aliases_and_a_spine_chain_derive_the_rest(motion, tmp_path):
    from fishmocap.retarget.twolevel import retarget_motion

    # A zebrafish-style project: snout, four spine points, tail base, tail tip; no fins.
    def pick(pose, n):
        mid = np.vstack([pose.head, pose.up_axis[::-1], pose.center, pose.low_axis, pose.tail])
        return {
            "snout": pose.head,
            "Tail Tip": pose.tail,
            "tail_base": pose.low_axis[12],
            "spine1": mid[2],
            "spine2": pose.center,
            "spine3": pose.low_axis[3],
            "spine4": pose.low_axis[8],
        }[n]

    names = ["snout", "spine1", "spine3", "spine2", "spine4", "tail_base", "Tail Tip"]
    roles = map_keypoints(names)
    assert roles["head"] == "snout" and roles["tail"] == "Tail Tip" and roles["tail_base"] == "tail_base"
    assert [roles[f"spine_{k}"] for k in range(4)] == ["spine1", "spine2", "spine3", "spine4"]
    back = load_pose_file(_alias_file(motion, tmp_path, names, pick), fps=30.0, u_num=3, l_num=10)
    assert back.params["keypoint_map"]["head"] == "snout"
    assert [f.tracked for f in back.frames] == [f.tracked for f in motion.frames]
    errs = []
    for fa, fb in zip(motion.tracked_frames, back.tracked_frames, strict=True):
        pa, pb = fa.pose, fb.pose
        np.testing.assert_array_equal(pb.head, pa.head)
        np.testing.assert_array_equal(pb.tail, pa.tail)
        chain = np.vstack(
            [pick(pa, n) for n in ("snout", "spine1", "spine2", "spine3", "spine4", "tail_base", "Tail Tip")]
        )
        # Centre at half the chain's arc length; axis samples on the chain, l_num of them.
        cum = np.r_[0, np.cumsum(np.hypot(*np.diff(chain, axis=0).T))]
        half = np.array([np.interp(cum[-1] / 2, cum, chain[:, i]) for i in (0, 1)])
        np.testing.assert_allclose(pb.center, half, atol=2e-3)
        assert pb.u_num == 3 and pb.l_num == 10
        for p in (*pb.up_axis, *pb.low_axis):
            assert _polyline_distance(p, chain) < 2e-3
        # Derived fins on the fish's own sides: left = (m_dir.y, -m_dir.x).
        left = np.array([pb.m_dir[1], -pb.m_dir[0]])
        assert (pb.l_fin - pb.center) @ left > 0 > (pb.r_fin - pb.center) @ left
        assert (pb.jun_tl - pb.jun_bl) @ pb.m_dir > 0  # t nearer the head
        # The truth fish has the generator's default proportions, so the junctions derived
        # from them land where the truth's are (up to the chain's coarser midline).
        for n in ("jun_tl", "jun_tr", "jun_bl", "jun_br"):
            err = np.hypot(*(getattr(pb, n) - getattr(pa, n))) / cum[-1]
            errs.append(err)
        base = 0.5 * (pb.jun_tl + pb.jun_bl)
        assert 0.12 < np.hypot(*(pb.l_fin - base)) / cum[-1] < 0.18  # 0.15 BL from its base
    assert np.median(errs) < 0.02 and max(errs) < 0.04, (np.median(errs), max(errs))  # of BL
    anim = retarget_motion(back, fish_model(n_vertices=300, l_num=10), interp=0, progress=False)
    assert anim.tracked.sum() == len(motion.tracked_frames)


def test_our_names_with_other_axis_counts_are_resampled(motion, tmp_path):
    back = load_pose_file(export_motion(motion, tmp_path / "f.nc"), u_num=2, l_num=6)
    for fa, fb in zip(motion.tracked_frames, back.tracked_frames, strict=True):
        pa, pb = fa.pose, fb.pose
        np.testing.assert_array_equal(pb.center, pa.center)  # given points are kept
        np.testing.assert_array_equal(pb.l_fin, pa.l_fin)
        chain = np.vstack([pa.head, pa.up_axis[::-1], pa.center, pa.low_axis, pa.tail])
        assert pb.up_axis.shape == (2, 2) and pb.low_axis.shape == (6, 2)
        for p in (*pb.up_axis, *pb.low_axis):
            assert _polyline_distance(p, chain) < 2e-3


def test_unmappable_keypoints_are_one_line_listing_what_is_needed(motion, tmp_path, capsys):
    path = _alias_file(motion, tmp_path, ["ear_l", "ear_r", "tailbase"], lambda p, n: p.center)
    with pytest.raises(FormatError) as exc:
        load_pose_file(path, fps=30)
    msg = str(exc.value)
    assert "ear_l, ear_r, tailbase do not map onto a fish" in msg
    assert "need head (or snout" in msg and "tail (or tail_tip" in msg and "\n" not in msg
    model_path = tmp_path / "m.fishmodel"
    save_model(fish_model(n_vertices=300), model_path)
    assert main(["retarget", str(path), str(model_path), "-o", str(tmp_path / "o.json"), "--pose-fps", "30"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("fishmocap: error: ") and err.count("\n") == 1
    assert not (tmp_path / "o.json").exists()


def test_size_from_option_or_extent(motion, tmp_path):
    path = export_motion(motion, tmp_path / "f.nc")
    assert (load_pose_file(path, size=(640, 480)).source.width, 480) == (640, 480)
    back = load_pose_file(path)
    xy = motion.keypoint_array()
    assert np.nanmax(xy[..., 0]) < back.source.width < np.nanmax(xy[..., 0]) + 12
    assert np.nanmax(xy[..., 1]) < back.source.height < np.nanmax(xy[..., 1]) + 12


def test_multi_animal_centroid_alias_and_no_scores(motion, tmp_path):
    """Two animals (the better-tracked one is taken), a `centroid` put on the spine chain,
    given fins kept and their junctions derived, and no confidence scores (→ 1)."""
    from movement.io import load_poses

    names = ["nose", "centroid", "spine1", "spine2", "tailtip", "left_fin", "right_fin"]

    def pick(pose, n):
        return {
            "nose": pose.head,
            "centroid": pose.center,
            "spine1": pose.up_axis[1],
            "spine2": pose.low_axis[7],
            "tailtip": pose.tail,
            "left_fin": pose.l_fin,
            "right_fin": pose.r_fin,
        }[n]

    pos = np.full((len(motion.frames), 2, len(names), 2), np.nan)
    for k, f in enumerate(motion.frames):
        if f.pose is not None:
            pos[k, :, :, 1] = np.array([pick(f.pose, n) for n in names]).T
            if k < 3:
                pos[k, :, :, 0] = pos[k, :, :, 1] + 40.0  # a second fish, seen in 3 frames
    ds = load_poses.from_numpy(
        pos, None, keypoint_names=names, individual_names=["a", "b"], fps=30, source_software="x"
    )
    path = tmp_path / "two.nc"
    ds.to_netcdf(path)
    back = load_pose_file(path)
    assert back.params["individual"] == "b"
    assert np.all(back.confidence[[f.tracked for f in back.frames]] == 1.0)
    for fa, fb in zip(motion.tracked_frames, back.tracked_frames, strict=True):
        pa, pb = fa.pose, fb.pose
        np.testing.assert_array_equal(pb.center, pa.center)
        np.testing.assert_array_equal(pb.l_fin, pa.l_fin)
        np.testing.assert_array_equal(pb.r_fin, pa.r_fin)
        # The centre splits the chain: up_axis between centre and head, low_axis after it
        # (along the tail -> head chord; m_dir, the heading, yaws with the bend).
        chord = pb.head - pb.tail
        assert np.all((pb.up_axis - pb.center) @ chord > 0)
        assert np.all((pb.low_axis - pb.center) @ chord < 0)
        np.testing.assert_allclose(pb.m_dir, pa.m_dir, atol=1e-3)  # points kept to 3 decimals
    with pytest.raises(FormatError, match="individual 'c' not in the file"):
        load_pose_file(path, individual="c")
