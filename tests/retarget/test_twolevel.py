"""Two-level retargeting (paper §V A–C): Alg. 2, Alg. 3, global motion and Eq. 11."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fishmocap.errors import FishmocapError, NoFishError
from fishmocap.model import compute_skeleton
from fishmocap.motion import Motion, MotionFrame
from fishmocap.retarget.twolevel import (
    MotionModelMismatchError,
    Retargeter,
    RetargetError,
    pose_parameters,
    retarget_motion,
)

from ._fish import _rot, fish_model, signed_areas, swim_motion, swim_pose

PICTURE = fish_model(n_vertices=300, rest_angle=2.4)
MESH3D = fish_model(n_vertices=300, kind="mesh3d")


def _ang(d: np.ndarray) -> float:
    return float(np.arctan2(d[1], d[0]))


def _angdiff_deg(a: float, b: float) -> float:
    return abs(float(np.rad2deg((a - b + np.pi) % (2 * np.pi) - np.pi)))


def _segments(pts: dict, u: int, lo: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(bone name, start, end) for every bone of L (Eq. 10) in a dict of named points."""
    up = [pts["center"]] + [pts[f"up_axis[{i}]"] for i in range(u)]
    low = [pts["center"]] + [pts[f"low_axis[{i}]"] for i in range(lo)]
    segs = [(f"up_len[{i}]", up[i], up[i + 1]) for i in range(u)]
    segs += [(f"low_len[{i}]", low[i], low[i + 1]) for i in range(lo)]
    segs += [("head_len", up[-1], pts["head"]), ("tail_len", low[-1], pts["tail"])]
    segs += [("l_fin_len", pts["jun_tl"], pts["l_fin"]), ("r_fin_len", pts["jun_tr"], pts["r_fin"])]
    return segs


def _pose_points(pose) -> dict:
    d = {n: pose.point(n) for n in ("center", "head", "tail", "l_fin", "r_fin", "jun_tl", "jun_tr")}
    d.update({f"up_axis[{i}]": p for i, p in enumerate(pose.up_axis)})
    d.update({f"low_axis[{i}]": p for i, p in enumerate(pose.low_axis)})
    return d


def _bone(sk, name: str) -> float:
    if "[" in name:
        base, i = name[:-1].split("[")
        return float(getattr(sk, base)[int(i)])
    return float(getattr(sk, name))


def _check_bones_and_angles(controls: dict, pose, model, *, fins: bool = True) -> float:
    """Assert bone lengths (1e-6 rel) and captured angles (0.5°); return the worst angle error.

    ``fins=False``: fin angles are not compared (the default fin limits may hold them).
    """
    sk = model.skeleton
    worst = 0.0
    got = _segments(controls, pose.u_num, pose.l_num)
    want = _segments(_pose_points(pose), pose.u_num, pose.l_num)
    for (name, a, b), (_, pa, pb) in zip(got, want, strict=True):
        length = float(np.linalg.norm(b - a))
        assert length == pytest.approx(_bone(sk, name), rel=1e-6, abs=1e-9), name
        if not fins and "fin" in name:
            continue
        if np.linalg.norm(pb - pa) > 1e-9 and _bone(sk, name) > 1e-9:
            err = _angdiff_deg(_ang(b - a), _ang(pb - pa))
            assert err < 0.5, f"{name}: angle off by {err:.3f}°"
            worst = max(worst, err)
    return worst


@settings(max_examples=30, deadline=None)
@given(
    t=st.floats(0.0, 2.0),
    heading=st.floats(-np.pi, np.pi),
    amp=st.floats(0.0, 0.2),
    jitter=st.floats(0.0, 1.5),
    seed=st.integers(0, 2**31 - 1),
    kind=st.sampled_from(["rigid", "similarity", "affine"]),
    three_d=st.booleans(),
)
def test_bone_lengths_and_angles_on_any_pose(t, heading, amp, jitter, seed, kind, three_d):
    rng = np.random.default_rng(seed)
    model = MESH3D if three_d else PICTURE
    pose = swim_pose(t, heading=heading, amp=amp, rng=rng, jitter=jitter, length=80.0)
    init_len = compute_skeleton(pose).body_len
    # the paper's Alg. 3 (no fin limits): every angle exact
    rt = Retargeter(model, deform=kind, init_len=init_len, fin_margin=None, fin_limit=None)
    verts, controls = rt.retarget_pose(pose)
    _check_bones_and_angles(controls, pose, model)
    assert verts.shape == model.vertices.shape
    assert np.all(np.isfinite(verts))
    # default fin limits: body angles exact, fins exact unless held at a limit
    rt = Retargeter(model, deform=kind, init_len=init_len)
    _, controls = rt.retarget_pose(pose)
    _check_bones_and_angles(controls, pose, model, fins=rt.fin_limited == 0)


def test_rest_pose_reproduces_the_model_exactly():
    # Captured pose = the model's own rest pose, k = 1: every vertex stays where it is.
    rest = PICTURE.rest
    rt = Retargeter(PICTURE, init_len=PICTURE.skeleton.body_len)
    verts, controls = rt.retarget_pose(rest)
    assert rt.scale_k == pytest.approx(1.0)
    np.testing.assert_allclose(verts, PICTURE.vertices, atol=1e-8)
    np.testing.assert_allclose(controls["l_fin"], rest.l_fin, atol=1e-8)
    np.testing.assert_allclose(controls["jun_br"], rest.jun_br, atol=1e-8)


@pytest.mark.parametrize("kind", ["rigid", "similarity", "affine"])
def test_rigidly_moved_rest_pose_moves_the_model_rigidly(kind):
    # The rest pose turned by θ, scaled by s and moved: the model turns by θ and its centre
    # lands at k·M.center (Eq. 11) with k = L.body_len / init_len = 1/s.
    th, s, t = 1.1, 0.4, np.array([150.0, 90.0])
    m = np.hstack([s * _rot(th), t[:, None]])
    pose = PICTURE.rest.transformed(m)
    rt = Retargeter(PICTURE, deform=kind, init_len=compute_skeleton(pose).body_len)
    assert rt.scale_k == pytest.approx(1 / s)
    verts, _ = rt.retarget_pose(pose)
    c0 = PICTURE.rest.center
    expect = (PICTURE.vertices - c0) @ _rot(th).T + pose.center / s
    np.testing.assert_allclose(verts, expect, atol=1e-7)


def test_3d_model_is_mirrored_to_image_orientation_and_keeps_z():
    # Model frame: y up, head +y. A captured fish heading up the image (m_dir = (0, -1))
    # in its rest shape must give x unchanged, y_img = -y_model, z untouched.
    rest = MESH3D.rest
    flip = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    pose = rest.transformed(flip)
    assert np.allclose(pose.m_dir, [0.0, -1.0])
    rt = Retargeter(MESH3D, init_len=MESH3D.skeleton.body_len)
    verts, controls = rt.retarget_pose(pose)
    np.testing.assert_allclose(verts[:, 0], MESH3D.vertices[:, 0], atol=1e-8)
    np.testing.assert_allclose(verts[:, 1], -MESH3D.vertices[:, 1], atol=1e-8)
    np.testing.assert_array_equal(verts[:, 2], MESH3D.vertices[:, 2])
    # the left fin stays on the fish's left: left = (m.y, -m.x) = (-1, 0) ⇒ x < centre
    assert controls["l_fin"][0] < controls["center"][0] < controls["r_fin"][0]


def test_eq11_straight_swim_moves_centre_k_times():
    d = np.array([3.0, -1.5])
    motion = swim_motion(12, velocity=tuple(d), turn=0.0, amp=0.0, fin_amp=0.0)
    anim = retarget_motion(motion, PICTURE, interp=0, smooth="none", progress=False)
    pose0 = motion.frames[0].pose
    k = PICTURE.skeleton.body_len / compute_skeleton(pose0).body_len
    assert anim.scale_k == pytest.approx(k)
    c = anim.controls["center"]
    np.testing.assert_allclose(np.diff(c, axis=0), np.tile(k * d, (11, 1)), atol=1e-9)
    np.testing.assert_allclose(c[0], k * pose0.center, atol=1e-9)
    assert anim.world_size == pytest.approx((640 * k, 480 * k))


@pytest.mark.parametrize("kind", ["rigid", "similarity", "affine"])
def test_no_triangle_inverts_on_a_swimming_motion(kind):
    model = fish_model(n_vertices=900, rest_angle=-0.4)
    motion = swim_motion(30, amp=0.15, fin_amp=0.4)
    anim = retarget_motion(motion, model, interp=2, smooth="kalman", deform=kind, progress=False)
    a0 = signed_areas(model.vertices, model.triangles)
    worst = min(float((signed_areas(v, model.triangles) / a0).min()) for v in anim.vertices)
    print(f"\n[{kind}] worst signed-area ratio over {anim.n_frames} frames: {worst:.3f}")
    assert worst > 0.0


def test_overrides_move_the_named_control_and_the_mesh_follows():
    pose = swim_pose(0.3, length=70.0)
    rt = Retargeter(PICTURE, init_len=compute_skeleton(pose).body_len)
    verts0, c0 = rt.retarget_pose(pose)
    target = c0["l_fin"] + [15.0, -10.0]
    verts, c = rt.retarget_pose(pose, overrides={"l_fin": target, "up_axis[1]": c0["up_axis[1]"]})
    np.testing.assert_allclose(c["l_fin"], target)
    # The model has a vertex exactly on its rest fin tip; MLS interpolates it onto the target.
    tip = int(np.argmin(np.linalg.norm(PICTURE.vertices - PICTURE.rest.l_fin, axis=1)))
    assert np.linalg.norm(PICTURE.vertices[tip] - PICTURE.rest.l_fin) < 1e-9
    np.testing.assert_allclose(verts[tip], target, atol=1e-9)
    # The far tail barely moves.
    tail = int(np.argmin(np.linalg.norm(PICTURE.vertices - PICTURE.rest.tail, axis=1)))
    assert np.linalg.norm(verts[tail] - verts0[tail]) < 0.5
    with pytest.raises(RetargetError, match="unknown control point 'fin'"):
        rt.retarget_pose(pose, overrides={"fin": target})
    with pytest.raises(RetargetError, match="finite"):
        rt.retarget_pose(pose, overrides={"head": [np.nan, 0.0]})


def test_motion_model_mismatch_is_a_clear_error():
    pose = swim_pose(0.0, u_num=4, l_num=15)
    rt = Retargeter(PICTURE, init_len=50.0)
    with pytest.raises(MotionModelMismatchError, match=r"u_num=4, l_num=15 .* u_num=3, l_num=15"):
        rt.retarget_pose(pose)
    motion = Motion(source=swim_motion(1).source, frames=[MotionFrame(0, 0.0, pose)])
    with pytest.raises(MotionModelMismatchError, match="motion frame 0"):
        retarget_motion(motion, PICTURE, progress=False)


def test_empty_motion_and_no_tracked_frame_are_clear_errors():
    src = swim_motion(1).source
    with pytest.raises(NoFishError, match="no tracked frame"):
        retarget_motion(Motion(source=src), PICTURE, progress=False)
    untracked = Motion(source=src, frames=[MotionFrame(i, i / 30, None) for i in range(5)])
    with pytest.raises(NoFishError, match=r"0 of 5 frames"):
        retarget_motion(untracked, PICTURE, progress=False)


def test_bad_options_are_clear_errors():
    motion = swim_motion(3)
    with pytest.raises(RetargetError, match="deform"):
        retarget_motion(motion, PICTURE, deform="bendy", progress=False)  # type: ignore[arg-type]
    with pytest.raises(RetargetError, match="interp"):
        retarget_motion(motion, PICTURE, interp=-1, progress=False)
    with pytest.raises(RetargetError, match="smooth"):
        retarget_motion(motion, PICTURE, smooth="gauss", progress=False)
    with pytest.raises(RetargetError, match="init_len"):
        Retargeter(PICTURE, init_len=0.0)
    assert issubclass(RetargetError, FishmocapError)


def test_first_frame_sets_init_len():
    motion = swim_motion(10, amp=0.15, untracked=(4,))
    a = retarget_motion(motion, PICTURE, interp=0, smooth="none", first_frame=7, progress=False)
    k = PICTURE.skeleton.body_len / compute_skeleton(motion.frames[7].pose).body_len
    assert a.scale_k == pytest.approx(k)
    assert a.meta["init_len"] == pytest.approx(compute_skeleton(motion.frames[7].pose).body_len)
    with pytest.raises(RetargetError, match="frame 4 has no tracked fish"):
        retarget_motion(motion, PICTURE, first_frame=4, progress=False)
    with pytest.raises(RetargetError, match=r"0\.\.9, got 99"):
        retarget_motion(motion, PICTURE, first_frame=99, progress=False)


def test_interpolated_frames_count_timing_and_bone_lengths():
    motion = swim_motion(9, amp=0.15, fps=25.0)
    a0 = retarget_motion(motion, PICTURE, interp=0, smooth="none", progress=False)
    a5 = retarget_motion(motion, PICTURE, interp=5, smooth="none", progress=False)
    assert a0.n_frames == 9 and a5.n_frames == 8 * 6 + 1
    assert a5.fps == pytest.approx(150.0)
    np.testing.assert_allclose(a5.times, np.arange(49) / 150.0, atol=1e-12)
    np.testing.assert_allclose(a5.source_index, np.arange(49) / 6.0, atol=1e-12)
    # every 6th output frame is a source frame and equals the un-interpolated result
    np.testing.assert_allclose(a5.vertices[::6], a0.vertices, atol=1e-4)
    for n in a0.controls:
        np.testing.assert_allclose(a5.controls[n][::6], a0.controls[n], atol=1e-9)
    # each source frame reproduces its captured angles; in-between frames keep bone lengths
    for i in (0, 4, 8):
        _check_bones_and_angles(a0.frame_controls(i), motion.frames[i].pose, PICTURE)
    sk = PICTURE.skeleton
    for j in range(a5.n_frames):
        c = a5.frame_controls(j)
        assert np.linalg.norm(c["l_fin"] - c["jun_tl"]) == pytest.approx(sk.l_fin_len, rel=1e-9)
        assert np.linalg.norm(c["low_axis[14]"] - c["low_axis[13]"]) == pytest.approx(
            sk.low_len[14], rel=1e-9
        )
    # in-between frames lie between their neighbours (linear in the parameters)
    mid = a5.controls["center"][3]
    np.testing.assert_allclose(mid, 0.5 * (a0.controls["center"][0] + a0.controls["center"][1]))


def test_kalman_keeps_bone_lengths_and_follows_the_motion():
    motion = swim_motion(40, amp=0.15, jitter=0.8, rng=np.random.default_rng(3))
    a = retarget_motion(motion, PICTURE, interp=1, smooth="kalman", progress=False)
    b = retarget_motion(motion, PICTURE, interp=1, smooth="none", progress=False)
    for j in range(0, a.n_frames, 7):
        c = a.frame_controls(j)
        for name, p, q in _segments(c, 3, 15):
            assert np.linalg.norm(q - p) == pytest.approx(_bone(PICTURE.skeleton, name), rel=1e-6)
    # the filtered centre track is close to the raw one (within 3 % of the body length)
    err = np.linalg.norm(a.controls["center"] - b.controls["center"], axis=1).max()
    assert err < 0.03 * PICTURE.skeleton.body_len


def test_untracked_frames_are_bridged_or_held_never_zero():
    motion = swim_motion(
        30,
        velocity=(2.0, 0.0),
        turn=0.0,
        amp=0.0,
        fin_amp=0.0,
        untracked=(0, 1, 10, 11, 12, *range(18, 30)),
    )
    a = retarget_motion(motion, PICTURE, interp=0, smooth="none", max_gap=5, progress=False)
    k, c = a.scale_k, a.controls["center"]
    centres = {f.index: f.pose.center for f in motion.frames if f.pose is not None}
    np.testing.assert_allclose(c[0], k * centres[2])  # leading: the first tracked pose
    np.testing.assert_allclose(c[1], k * centres[2])
    for i in (10, 11, 12):  # short gap: linear between frames 9 and 13
        s = (i - 9) / 4
        np.testing.assert_allclose(c[i], k * ((1 - s) * centres[9] + s * centres[13]), atol=1e-9)
    for i in range(18, 30):  # trailing: hold the last tracked pose
        np.testing.assert_allclose(c[i], k * centres[17])
    np.testing.assert_array_equal(a.tracked, [f.pose is not None for f in motion.frames])
    assert np.all(np.linalg.norm(a.vertices.reshape(len(c), -1), axis=1) > 0)
    # a long interior gap holds the last pose
    motion2 = swim_motion(20, velocity=(2.0, 0.0), untracked=tuple(range(5, 15)))
    a2 = retarget_motion(motion2, PICTURE, interp=0, smooth="none", max_gap=3, progress=False)
    np.testing.assert_allclose(a2.controls["center"][5:15], np.tile(a2.controls["center"][4], (10, 1)))


def test_pose_parameters_of_a_straight_fish_are_zero():
    pose = swim_pose(0.0, amp=0.0, fin_amp=0.0, heading=0.9)
    p = pose_parameters(pose)
    np.testing.assert_allclose(p[:2], pose.center)
    assert p[2] == pytest.approx(0.9)
    np.testing.assert_allclose(p[3 : 3 + 3 + 15 + 2], 0.0, atol=1e-12)
