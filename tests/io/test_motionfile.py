"""The motion file: round trips, layout, and one-line errors for broken files."""

from __future__ import annotations

import copy
import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fishmocap.errors import FormatError
from fishmocap.io.motionfile import (
    FORMAT,
    load_motion,
    motion_from_dict,
    motion_to_dict,
    save_motion,
)
from fishmocap.motion import POINT_NAMES, FishPose, Motion, MotionFrame, SourceInfo


def make_pose(
    cx: float, cy: float, angle: float, *, length: float = 80.0, u_num: int = 3, l_num: int = 15
) -> FishPose:
    """A straight fish: centre (cx, cy), heading ``angle`` (radians, image coordinates)."""
    m = np.array([np.cos(angle), np.sin(angle)])
    left = np.array([m[1], -m[0]])  # ARCHITECTURE.md: the fish's left seen from above
    c = np.array([cx, cy])
    half = length / 2
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    contour = c + np.outer(half * np.cos(t), m) + np.outer(0.2 * length * np.sin(t), left)
    return FishPose(
        center=c,
        m_dir=m,
        head=c + half * m,
        tail=c - half * m,
        l_fin=c + 0.25 * length * m + 0.3 * length * left,
        r_fin=c + 0.25 * length * m - 0.3 * length * left,
        jun_tl=c + 0.2 * length * m + 0.15 * length * left,
        jun_tr=c + 0.2 * length * m - 0.15 * length * left,
        jun_bl=c + 0.1 * length * m + 0.15 * length * left,
        jun_br=c + 0.1 * length * m - 0.15 * length * left,
        up_axis=c + np.outer(np.linspace(1, u_num, u_num) / u_num * 0.9 * half, m),
        low_axis=c - np.outer(np.linspace(1, l_num, l_num) / l_num * 0.9 * half, m),
        contour=contour,
        smooth_contour=contour * 1.0001,
        medial_axis=c + np.outer(np.linspace(half, -half, 30), m),
    )


def make_motion(n: int = 6, *, untracked: tuple[int, ...] = (1, 4)) -> Motion:
    frames = [
        MotionFrame(
            i, i / 25, None if i in untracked else make_pose(100 + 3.1234567 * i, 50 - i, 0.3 * i)
        )
        for i in range(n)
    ]
    return Motion(
        source=SourceInfo("clips/fish.mp4", 320, 240, 25.0, n),
        params={
            "u_num": 3,
            "l_num": 15,
            "harmonics": 5,
            "background": "vibe",
            "select": (10.5, 20.0),
        },
        frames=frames,
    )


def assert_same_pose(a: FishPose, b: FishPose, *, extra: bool = False) -> None:
    for name in (*POINT_NAMES, "up_axis", "low_axis", "contour"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=5.1e-4, err_msg=name)
    np.testing.assert_allclose(b.m_dir, a.m_dir, atol=1e-6)
    if extra:
        for name in ("smooth_contour", "medial_axis"):
            np.testing.assert_allclose(
                getattr(b, name), getattr(a, name), atol=5.1e-4, err_msg=name
            )


@pytest.mark.parametrize("name", ["m.json", "m.json.gz"])
def test_round_trip(tmp_path: Path, name: str) -> None:
    motion = make_motion()
    path = tmp_path / name
    save_motion(motion, path)
    back = load_motion(path)
    assert back.source == motion.source
    assert back.params == {
        "u_num": 3,
        "l_num": 15,
        "harmonics": 5,
        "background": "vibe",
        "select": [10.5, 20.0],
    }
    assert [(f.index, f.tracked) for f in back.frames] == [
        (f.index, f.tracked) for f in motion.frames
    ]
    np.testing.assert_allclose(
        [f.time for f in back.frames], [f.time for f in motion.frames], atol=1e-6
    )
    for a, b in zip(motion.frames, back.frames, strict=True):
        if a.pose is not None:
            assert b.pose is not None
            assert_same_pose(a.pose, b.pose)
            assert b.pose.smooth_contour is None and b.pose.medial_axis is None  # not asked for
    assert (path.read_bytes()[:2] == b"\x1f\x8b") == name.endswith(".gz")
    assert list(tmp_path.iterdir()) == [path]  # no temp file left behind


def test_round_trip_with_extras_and_gzip_detected_by_content(tmp_path: Path) -> None:
    motion = make_motion()
    save_motion(motion, tmp_path / "m.gz", include_extra=True)
    (tmp_path / "m.gz").rename(tmp_path / "renamed.json")
    back = load_motion(tmp_path / "renamed.json")
    for a, b in zip(motion.tracked_frames, back.tracked_frames, strict=True):
        assert a.pose is not None and b.pose is not None
        assert_same_pose(a.pose, b.pose, extra=True)


def test_layout_is_the_documented_one(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    save_motion(make_motion(3, untracked=(1,)), path)
    lines = path.read_text().splitlines()
    assert lines[0] == '{"format": "fishmocap.motion", "version": 1,'
    assert lines[1].startswith(' "source": {"path": "clips/fish.mp4", "width": 320')
    assert lines[2].startswith(' "params": {"u_num": 3, "l_num": 15')
    assert lines[3] == ' "frames": ['
    assert lines[5] == '  {"index":1,"time":0.04,"tracked":false},'  # untracked: no attributes
    assert len(lines) == 3 + 1 + 3 + 1  # one line per frame
    doc = json.loads(path.read_text())
    f0 = doc["frames"][0]
    assert list(f0) == [
        "index", "time", "tracked", "confidence", "center", "m_dir", "head", "tail", "l_fin", "r_fin",
        "jun_tl", "jun_tr", "jun_bl", "jun_br", "up_axis", "low_axis", "contour",
    ]  # fmt: skip
    assert f0["center"] == [100.0, 50.0] and len(f0["up_axis"]) == 3 and len(f0["low_axis"]) == 15
    assert doc["frames"][2]["center"] == [106.247, 48.0]  # 3 decimals


def test_empty_motion_round_trips(tmp_path: Path) -> None:
    m = Motion(source=SourceInfo("x.avi", 10, 10, 10.0, 0), params={}, frames=[])
    save_motion(m, tmp_path / "e.json")
    back = load_motion(tmp_path / "e.json")
    assert back.frames == [] and back.params == {"u_num": 3, "l_num": 15}


@settings(max_examples=30, deadline=None)
@given(
    cx=st.floats(-5000, 5000),
    cy=st.floats(-5000, 5000),
    angle=st.floats(-np.pi, np.pi),
    length=st.floats(5, 2000),
    u_num=st.integers(1, 6),
    l_num=st.integers(1, 30),
)
def test_any_pose_round_trips_within_rounding(
    cx: float, cy: float, angle: float, length: float, u_num: int, l_num: int
) -> None:
    pose = make_pose(cx, cy, angle, length=length, u_num=u_num, l_num=l_num)
    m = Motion(
        SourceInfo("v.mp4", 64, 64, 30.0, 1),
        {"u_num": u_num, "l_num": l_num},
        [MotionFrame(0, 0.0, pose)],
    )
    back = motion_from_dict(json.loads(json.dumps(motion_to_dict(m))))
    assert back.frames[0].pose is not None
    assert_same_pose(pose, back.frames[0].pose)


# ------------------------------------------------------------------------------- errors


def test_save_refuses_what_load_would_refuse(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    save_motion(make_motion(), path)
    before = path.read_bytes()
    bad = make_motion()
    bad.params["u_num"] = 4  # the poses have 3 up_axis samples
    with pytest.raises(
        FormatError, match=r"cannot save motion to .*m\.json: frames\[0\] \(index 0\): up_axis"
    ):
        save_motion(bad, path)
    backwards = make_motion()
    backwards.frames[3] = MotionFrame(1, 0.5, None)
    with pytest.raises(FormatError, match=r"frames\[3\] \(index 1\): index: expected increasing"):
        save_motion(backwards, path)
    assert path.read_bytes() == before  # untouched
    assert list(tmp_path.iterdir()) == [path]
    with pytest.raises(FormatError, match="params.when: expected JSON data, got object"):
        save_motion(Motion(SourceInfo("x", 1, 1, 1.0, 0), {"when": object()}), path)


def test_missing_truncated_and_garbage_files(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="no such motion file"):
        load_motion(tmp_path / "nope.json")
    path = tmp_path / "m.json"
    save_motion(make_motion(), path)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(
        FormatError,
        match=r"m\.json: not valid JSON \(line \d+, column \d+: .*\); the file is truncated",
    ):
        load_motion(path)
    gz = tmp_path / "m.json.gz"
    save_motion(make_motion(), gz)
    gz.write_bytes(gz.read_bytes()[:-20])
    with pytest.raises(FormatError, match="corrupt or truncated gzip"):
        load_motion(gz)
    path.write_bytes(b"\x00\xff\xfe binary")
    with pytest.raises(FormatError, match="not a motion file"):
        load_motion(path)


def test_wrong_format_and_version(tmp_path: Path) -> None:
    path = tmp_path / "x.json"
    path.write_text(json.dumps({"format": "fishmocap.model", "version": 1}))
    with pytest.raises(
        FormatError,
        match="not a fishmocap motion file: format: expected 'fishmocap.motion', "
        "got 'fishmocap.model'",
    ):
        load_motion(path)
    path.write_text("[1, 2, 3]")
    with pytest.raises(FormatError, match="expected a JSON object at the top, got a list"):
        load_motion(path)
    doc = motion_to_dict(make_motion())
    doc["version"] = 2
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="version 2 is newer"):
        load_motion(path)


def _set(doc: dict[str, Any], keys: tuple[Any, ...], value: Any) -> None:
    for k in keys[:-1]:
        doc = doc[k]
    if value is _DELETE:
        del doc[keys[-1]]
    else:
        doc[keys[-1]] = value


_DELETE = object()
_F2 = r"frames\[2\] \(index 2\)"
BROKEN = [  # (where, new value, expected message fragment)
    (
        ("frames", 2, "up_axis"),
        [[1, 2]] * 4,
        _F2 + r": up_axis: expected a list of 3 \[x, y\] pairs, got shape \(4, 2\)",
    ),
    (("frames", 2, "low_axis"), [[1, 2]] * 14, _F2 + r": low_axis: expected a list of 15"),
    (
        ("frames", 2, "center"),
        "12,3",
        _F2 + r": center: expected an \[x, y\] pair of numbers, got '12,3'",
    ),
    (("frames", 2, "head"), [1.0, float("nan")], _F2 + r": head: expected finite numbers, got NaN"),
    (
        ("frames", 2, "l_fin"),
        [1, 2, 3],
        _F2 + r": l_fin: expected an \[x, y\] pair of numbers, got shape \(3,\)",
    ),
    (
        ("frames", 2, "jun_br"),
        [["1", 2]],
        _F2 + r": jun_br: expected an \[x, y\] pair of numbers \(numbers\)",
    ),
    (("frames", 2, "contour"), [[0, 0], [1, 1]], _F2 + r": contour: expected a list of at least 3"),
    (
        ("frames", 2, "m_dir"),
        [0.5, 0.5],
        _F2 + r": m_dir: expected a unit vector, got length 0.707",
    ),
    (("frames", 2, "tail"), _DELETE, _F2 + r": tracked frame is missing tail"),
    (("frames", 2, "color"), "red", _F2 + r": unknown field color"),
    (("frames", 2, "tracked"), "yes", _F2 + r": tracked: expected true or false, got 'yes'"),
    (
        ("frames", 1, "center"),
        [1, 2],
        r"frames\[1\] \(index 1\): untracked frame has pose fields \(center\)",
    ),
    (
        ("frames", 3, "index"),
        2,
        r"frames\[3\] \(index 2\): index: expected increasing indices \(> 2\), got 2",
    ),
    (("frames", 3, "index"), -1, r"frames\[3\]: index: expected an integer >= 0, got -1"),
    (
        ("frames", 3, "time"),
        0.01,
        r"frames\[3\] \(index 3\): time: expected >= the previous frame's 0.08, got 0.01",
    ),
    (
        ("frames", 3, "time"),
        None,
        r"frames\[3\] \(index 3\): time: expected a finite number, got None",
    ),
    (("frames", 3), [1, 2], r"frames\[3\]: frame: expected an object, got \[1, 2\]"),
    (("source", "width"), 0, r"source: width: expected an integer >= 1, got 0"),
    (("source", "fps"), -25, r"source: fps: expected a positive finite number, got -25"),
    (("source", "frame_count"), 6.5, r"source: frame_count: expected an integer >= 0, got 6.5"),
    (("params", "u_num"), _DELETE, r"params: missing u_num"),
    (("params", "l_num"), True, r"params: l_num: expected an integer >= 1, got True"),
    (("params", "harmonics"), 0, r"params: harmonics: expected an integer >= 1, got 0"),
    (("frames",), {"0": 1}, r"frames: expected a list"),
    (("extra",), 1, r"unknown top-level field extra"),
]


@pytest.mark.parametrize(
    ("keys", "value", "message"), BROKEN, ids=[".".join(map(str, b[0])) for b in BROKEN]
)
def test_broken_fields_are_named(
    tmp_path: Path, keys: tuple[Any, ...], value: Any, message: str
) -> None:
    good = motion_to_dict(make_motion())
    doc = copy.deepcopy(good)
    _set(doc, keys, value)
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(doc))  # NaN is written as NaN, as a careless writer would
    with pytest.raises(FormatError, match=r"broken\.json: " + message) as e:
        load_motion(path)
    assert "\n" not in str(e.value)
    path.write_text(json.dumps(good))
    assert len(load_motion(path).frames) == 6  # the unbroken document loads


def test_gzip_of_a_broken_document_is_validated_too(tmp_path: Path) -> None:
    doc = motion_to_dict(make_motion())
    doc["format"] = FORMAT + "2"
    path = tmp_path / "b.json.gz"
    path.write_bytes(gzip.compress(json.dumps(doc).encode()))
    with pytest.raises(FormatError, match="not a fishmocap motion file"):
        load_motion(path)


def test_the_documented_example_is_a_valid_file(tmp_path: Path) -> None:
    doc_path = Path(__file__).resolve().parents[2] / "docs" / "motion-format.md"
    text = doc_path.read_text(encoding="utf-8")
    example = text.split("```json\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "example.json"
    path.write_text(example)
    m = load_motion(path)
    assert [f.tracked for f in m.frames] == [True, False, True]
    pose = m.frames[0].pose
    assert pose is not None and pose.u_num == 3 and pose.l_num == 4
    left = np.array([pose.m_dir[1], -pose.m_dir[0]])  # the documented left
    assert np.dot(pose.l_fin - pose.center, left) > 0 > np.dot(pose.r_fin - pose.center, left)
    assert np.dot(pose.jun_tl - pose.jun_bl, pose.m_dir) > 0  # t nearer the head than b
    assert np.linalg.norm(pose.up_axis[-1] - pose.head) < np.linalg.norm(
        pose.up_axis[0] - pose.head
    )
    assert np.linalg.norm(pose.low_axis[-1] - pose.tail) < np.linalg.norm(
        pose.low_axis[0] - pose.tail
    )


def test_confidence_round_trips_and_old_files_read_as_one(tmp_path: Path) -> None:
    m = make_motion()
    frames = [
        MotionFrame(f.index, f.time, f.pose, confidence=0.25 if f.index == 2 else None)
        for f in m.frames
    ]
    m2 = Motion(source=m.source, params=m.params, frames=frames)
    path = tmp_path / "c.motion.json"
    save_motion(m2, path)
    back = load_motion(path)
    assert back.confidence.tolist() == [1.0, 0.0, 0.25, 1.0, 0.0, 1.0]
    # a file written before the field existed: tracked frames read as fully confident
    doc = json.loads(path.read_text())
    for d in doc["frames"]:
        d.pop("confidence", None)
    assert motion_from_dict(doc).confidence.tolist() == [1.0, 0.0, 1.0, 1.0, 0.0, 1.0]


@pytest.mark.parametrize("bad", [1.5, -0.1, "high", None])
def test_confidence_out_of_range_is_a_one_line_error(bad: Any) -> None:
    doc = motion_to_dict(make_motion())
    doc["frames"][0]["confidence"] = bad
    with pytest.raises(FormatError, match=r"frames\[0\].*confidence"):
        motion_from_dict(doc)


def test_an_untracked_frame_cannot_be_confident() -> None:
    doc = motion_to_dict(make_motion())
    doc["frames"][1]["confidence"] = 0.5
    with pytest.raises(FormatError, match="confidence"):
        motion_from_dict(doc)
    assert MotionFrame(3, 0.1, None, confidence=0.7).confidence == 0.0
