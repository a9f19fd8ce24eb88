"""User edits: raised-cosine blending, both spaces, JSON round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fishmocap.errors import FormatError
from fishmocap.retarget.edits import (
    PoseEdit,
    apply_capture_edits,
    edit_weight,
    edits_from_dict,
    edits_to_dict,
    load_edits,
    save_edits,
)
from fishmocap.retarget.twolevel import RetargetError, retarget_motion

from ._fish import fish_model, swim_motion

MODEL = fish_model(n_vertices=300, rest_angle=1.0)


def test_weight_is_one_at_key_zero_outside_and_smooth():
    e = PoseEdit(frame=10, point="head", target=(0, 0), span=4)
    f = np.array([5.0, 6.0, 8.0, 10.0, 12.0, 14.0, 15.0])
    np.testing.assert_allclose(edit_weight(e, f), [0, 0, 0.5, 1, 0.5, 0, 0], atol=1e-12)
    lin = PoseEdit(frame=10, point="head", target=(0, 0), span=4, falloff="linear")
    assert edit_weight(lin, 11.0) == pytest.approx(0.75)
    key_only = PoseEdit(frame=3, point="tail", target=(1, 2), span=0)
    assert edit_weight(key_only, 3.0) == 1.0 and edit_weight(key_only, 3.2) == 0.0


def test_capture_edit_moves_the_point_blends_and_vanishes_outside_span():
    motion = swim_motion(30, amp=0.1)
    key = motion.frames[12].pose
    target = key.l_fin + np.array([6.0, -4.0])
    e = PoseEdit(frame=12, point="l_fin", target=tuple(target), span=5)
    edited = apply_capture_edits(motion, [e])
    np.testing.assert_allclose(edited.frames[12].pose.l_fin, target)
    assert motion.frames[12].pose.l_fin is key.l_fin  # the input is untouched
    for i in range(30):
        moved = np.linalg.norm(edited.frames[i].pose.l_fin - motion.frames[i].pose.l_fin)
        if abs(i - 12) >= 5:
            assert moved == 0.0, i
        else:
            # the key offset, turned with the fish, scaled by the raised cosine
            w = 0.5 * (1 + np.cos(np.pi * abs(i - 12) / 5))
            assert moved == pytest.approx(w * np.hypot(6.0, 4.0), rel=1e-9)
        np.testing.assert_array_equal(edited.frames[i].pose.head, motion.frames[i].pose.head)


def test_capture_edit_of_an_axis_sample():
    motion = swim_motion(5)
    p = motion.frames[2].pose.low_axis[7] + [0.0, 3.0]
    edited = apply_capture_edits(motion, [PoseEdit(2, "low_axis[7]", tuple(p), span=0)])
    np.testing.assert_allclose(edited.frames[2].pose.low_axis[7], p)
    np.testing.assert_array_equal(edited.frames[2].pose.low_axis[6], motion.frames[2].pose.low_axis[6])
    with pytest.raises(FormatError, match="only 15 low_axis"):
        apply_capture_edits(motion, [PoseEdit(2, "low_axis[15]", (0, 0))])


def test_retarget_with_capture_edit_changes_only_the_span():
    motion = swim_motion(20, amp=0.1)
    paper = {"fin_margin": None, "fin_limit": None}  # Alg. 3 as published: exact fin angles
    base = retarget_motion(motion, MODEL, interp=1, smooth="none", progress=False, **paper)
    pose = motion.frames[8].pose
    e = PoseEdit(frame=8, point="r_fin", target=tuple(pose.r_fin + [5.0, 5.0]), span=3)
    anim = retarget_motion(motion, MODEL, interp=1, smooth="none", edits=[e], progress=False, **paper)
    changed = np.abs(anim.vertices - base.vertices).reshape(anim.n_frames, -1).max(1) > 1e-6
    inside = np.abs(anim.source_index - 8) < 3
    np.testing.assert_array_equal(changed, inside)
    # at the key the retargeted fin points where the edited captured fin points
    c = anim.frame_controls(16)
    d_model = c["r_fin"] - c["jun_tr"]
    d_capture = np.asarray(e.target) - pose.jun_tr
    cos = d_model @ d_capture / np.linalg.norm(d_model) / np.linalg.norm(d_capture)
    assert cos == pytest.approx(1.0, abs=1e-9)


def test_model_edit_lands_on_target_at_key_and_fades():
    motion = swim_motion(20, amp=0.1)
    base = retarget_motion(motion, MODEL, interp=2, smooth="none", progress=False)
    j_key = 10 * 3
    target = base.controls["head"][j_key] + [12.0, -7.0]
    e = PoseEdit(frame=10, point="head", target=tuple(target), space="model", span=4)
    anim = retarget_motion(motion, MODEL, interp=2, smooth="none", edits=[e], progress=False)
    np.testing.assert_allclose(anim.controls["head"][j_key], target, atol=1e-9)
    # the mesh vertex on the rest head tip follows the control exactly (MLS interpolates)
    tip = int(np.argmin(np.linalg.norm(MODEL.vertices - MODEL.rest.head, axis=1)))
    np.testing.assert_allclose(anim.vertices[j_key, tip], target, atol=1e-3)
    off = np.linalg.norm(anim.controls["head"] - base.controls["head"], axis=1)
    outside = np.abs(anim.source_index - 10) >= 4
    assert np.all(off[outside] == 0.0)
    assert np.all(off[~outside] > 0.0)
    # halfway through the span the offset has halved (raised cosine), same length in world
    j_half = j_key + 2 * 3
    assert off[j_half] == pytest.approx(0.5 * np.hypot(12.0, 7.0), rel=1e-9)
    with pytest.raises(RetargetError, match="outside the motion"):
        retarget_motion(motion, MODEL, edits=[PoseEdit(99, "head", (0, 0), space="model")], progress=False)


def test_json_round_trip(tmp_path):
    edits = [
        PoseEdit(frame=3, point="up_axis[1]", target=(1.5, 2.25), space="model", span=2.5),
        PoseEdit(frame=7, point="tail", target=(10, 20), falloff="linear"),
    ]
    d = edits_to_dict(edits)
    assert json.loads(json.dumps(d)) == d
    assert edits_from_dict(d) == edits
    assert edits_from_dict(d["edits"]) == edits  # a bare list is accepted too
    path = tmp_path / "e.json"
    save_edits(edits, path)
    assert load_edits(path) == edits
    # retarget_motion accepts the dicts as well
    motion = swim_motion(10)
    a = retarget_motion(motion, MODEL, interp=0, smooth="none", edits=d["edits"], progress=False)
    b = retarget_motion(motion, MODEL, interp=0, smooth="none", edits=edits, progress=False)
    np.testing.assert_array_equal(a.vertices, b.vertices)


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"frame": 1, "point": "fin", "target": [0, 0]}, "edit point"),
        ({"frame": 1, "point": "head", "target": [0]}, "edit target"),
        ({"frame": 1, "point": "head", "target": [0, 0], "space": "world"}, "edit space"),
        ({"frame": 1, "point": "head", "target": [0, 0], "span": -1}, "edit span"),
        ({"frame": 1, "point": "head"}, "missing target"),
        ({"frame": 1, "point": "head", "target": [0, 0], "colour": 1}, "unknown field"),
        ({"frame": "x", "point": "head", "target": [0, 0]}, "bad value"),
    ],
)
def test_bad_edits_are_format_errors(bad, match):
    with pytest.raises(FormatError, match=match):
        edits_from_dict([bad])


def test_bad_files(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(FormatError, match="not valid JSON"):
        load_edits(p)
    p.write_text(json.dumps({"format": "other"}))
    with pytest.raises(FormatError, match="fishmocap.edits"):
        load_edits(p)
    with pytest.raises(FileNotFoundError, match="edits file not found"):
        load_edits(tmp_path / "missing.json")


def test_capture_edit_needs_a_tracked_key_frame():
    motion = swim_motion(6, untracked=(3,))
    with pytest.raises(FormatError, match="tracked source frame"):
        apply_capture_edits(motion, [PoseEdit(3, "head", (0, 0))])
