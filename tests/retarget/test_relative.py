"""angles='relative': the model's rest angles plus the captured change since the first frame."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.model import TargetModel, compute_skeleton
from fishmocap.retarget.twolevel import Retargeter, RetargetError, pose_parameters, retarget_motion

from ._fish import _rot, fish_model, signed_areas, swim_motion, swim_pose
from .test_twolevel import _ang, _angdiff_deg, _bone, _pose_points, _segments


def _bent(model: TargetModel, curl: float = 0.006) -> TargetModel:
    """``model`` (a picture) curled like the mermaid: every point moved by one smooth map,
    the rest axis bent into a parabola along its rest m_dir."""
    rest = model.rest
    c0, m = rest.center, rest.m_dir
    left = np.array([m[1], -m[0]])

    def warp(p: np.ndarray) -> np.ndarray:
        d = np.atleast_2d(p) - c0
        x, y = d @ m, d @ left
        return c0 + np.outer(x, m) + np.outer(y + curl * x**2, left)

    fields = {
        n: warp(getattr(rest, n)).reshape(np.shape(getattr(rest, n)))
        for n in (
            "head",
            "tail",
            "l_fin",
            "r_fin",
            "jun_tl",
            "jun_tr",
            "jun_bl",
            "jun_br",
            "up_axis",
            "low_axis",
            "contour",
        )
    }
    pose = type(rest)(center=c0.copy(), m_dir=m.copy(), **fields)
    return TargetModel(
        kind="picture",
        vertices=warp(model.vertices),
        triangles=model.triangles,
        rest=pose,
        skeleton=compute_skeleton(pose),
        uvs=model.uvs,
    )


BENT = _bent(fish_model(n_vertices=400, rest_angle=-0.6))


def test_bent_fixture_is_curled_and_unfolded():
    rt = Retargeter(BENT, init_len=100.0)
    low = rt.rest_angles[3:18]
    assert np.ptp(np.rad2deg(low)) > 40  # the tail curls
    assert (signed_areas(BENT.vertices, BENT.triangles) > 0).all() or (
        signed_areas(BENT.vertices, BENT.triangles) < 0
    ).all()


@pytest.mark.parametrize("kind", ["rigid", "similarity", "affine"])
def test_relative_first_frame_reproduces_the_rest_pose(kind):
    # The reference pose itself (a bent, turned swim pose): the model's rest shape, only
    # turned (rest m_dir → M.m_dir) and moved to k·M.center (§V C, Eq. 11).
    p0 = swim_pose(0.4, heading=2.2, amp=0.15, length=70.0)
    init_len = compute_skeleton(p0).body_len
    rt = Retargeter(BENT, deform=kind, init_len=init_len, angles="relative", reference=p0)
    verts, ctrl = rt.retarget_pose(p0)
    r = _rot(_ang(p0.m_dir) - _ang(BENT.rest.m_dir))
    k = rt.scale_k
    expect = (BENT.vertices - BENT.rest.center) @ r.T + k * p0.center
    scale = BENT.skeleton.body_len
    np.testing.assert_allclose(verts, expect, atol=1e-7 * scale)
    for n in ("head", "tail", "l_fin", "r_fin", "jun_bl"):
        want = (BENT.rest.point(n) - BENT.rest.center) @ r.T + k * p0.center
        np.testing.assert_allclose(ctrl[n], want, atol=1e-7 * scale)
    # absolute mode straightens the same model instead
    absolute, _ = Retargeter(BENT, deform=kind, init_len=init_len).retarget_pose(p0)
    assert np.abs(absolute - expect).max() > 0.05 * scale


@pytest.mark.parametrize("t", [0.0, 0.3, 0.9, 1.7])
def test_relative_reproduces_angle_changes_and_keeps_bones(t):
    p0 = swim_pose(0.1, heading=-0.5, amp=0.1, length=60.0)
    pose = swim_pose(t, heading=0.9, amp=0.16, length=63.0, fin_amp=0.5)
    rt = Retargeter(
        BENT,
        init_len=compute_skeleton(p0).body_len,
        angles="relative",
        reference=p0,
        fin_margin=None,
        fin_limit=None,
    )
    _, ctrl = rt.retarget_pose(pose)
    u, lo = pose.u_num, pose.l_num
    got = _segments(ctrl, u, lo)
    rest = _segments(_pose_points(BENT.rest), u, lo)
    now = _segments(_pose_points(pose), u, lo)
    ref = _segments(_pose_points(p0), u, lo)
    h_got, h_rest = _ang(pose.m_dir), _ang(BENT.rest.m_dir)
    h_now, h_ref = _ang(pose.m_dir), _ang(p0.m_dir)
    worst = 0.0
    for (name, a, b), (_, ra, rb), (_, na, nb), (_, fa, fb) in zip(got, rest, now, ref, strict=True):
        assert np.linalg.norm(b - a) == pytest.approx(_bone(BENT.skeleton, name), rel=1e-6), name
        # model: angle to its heading − rest angle to the rest heading == captured change
        d_model = (_ang(b - a) - h_got) - (_ang(rb - ra) - h_rest)
        d_fish = (_ang(nb - na) - h_now) - (_ang(fb - fa) - h_ref)
        err = _angdiff_deg(d_model, d_fish)
        assert err < 0.5, f"{name}: change off by {err:.3f}°"
        worst = max(worst, err)
    assert worst < 1e-6


def test_relative_retarget_motion_starts_at_rest_and_keeps_bones():
    motion = swim_motion(n=20)
    anim = retarget_motion(motion, BENT, angles="relative", interp=2, progress=False)
    assert anim.meta["angles"] == "relative"
    p0 = motion.tracked_frames[0].pose
    k = anim.scale_k
    r = _rot(_ang(p0.m_dir) - _ang(BENT.rest.m_dir))
    expect = (BENT.vertices - BENT.rest.center) @ r.T + k * p0.center
    np.testing.assert_allclose(anim.vertices[0], expect, atol=1e-4 * BENT.skeleton.body_len)
    for j in range(0, anim.n_frames, 7):
        c = anim.frame_controls(j)
        for name, a, b in _segments(c, p0.u_num, p0.l_num):
            assert np.linalg.norm(b - a) == pytest.approx(_bone(BENT.skeleton, name), rel=1e-5), name
    # the default stays the paper's absolute angles
    assert retarget_motion(motion, BENT, interp=0, progress=False).meta["angles"] == "absolute"


def test_relative_rest_angles_match_pose_parameters_of_the_rest_pose():
    rt = Retargeter(BENT, init_len=100.0)
    p = pose_parameters(BENT.rest)
    np.testing.assert_allclose(np.cos(rt.rest_angles - p[3:]), 1.0, atol=1e-12)


def test_relative_needs_a_reference_and_a_known_mode():
    with pytest.raises(RetargetError, match="reference"):
        Retargeter(BENT, init_len=50.0, angles="relative")
    with pytest.raises(RetargetError, match="angles"):
        Retargeter(BENT, init_len=50.0, angles="sideways")  # type: ignore[arg-type]
    with pytest.raises(RetargetError, match="angles"):
        retarget_motion(swim_motion(n=3), BENT, angles="sideways", progress=False)  # type: ignore[arg-type]


def test_cli_exposes_angles():
    from fishmocap.cli import build_parser

    args = build_parser().parse_args(
        ["retarget", "m.json", "x.fishmodel", "-o", "o.mp4", "--angles", "relative"]
    )
    assert args.angles == "relative"
    args = build_parser().parse_args(["retarget", "m.json", "x.fishmodel", "-o", "o.mp4"])
    assert args.angles == "auto"  # issue 14: picked per model by the distortion probe
