"""Issue 15: a character curled at rest costs what a straight one costs to retarget.

The bundled cartoon fish, bent into a C (its medial axis turning through ~160°), is
deformed every frame from a *straightened rest* made once (``Retargeter.straightened``):
MLS straight from the curled rest onto a swimming fish turned hundreds of triangles over
in most frames, and the fold post-check's work (and so the frame's time) grew with them.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from fishmocap.model import compute_skeleton
from fishmocap.retarget.twolevel import FoldGuard, Retargeter, pose_parameters

from ._fish import swim_motion


def _bend(src: Path, out: Path, curl: float = 4.5) -> Path:
    """The picture bent into a C: its x along an arc of ``curl`` radians per width."""
    import cv2

    img = cv2.imread(str(src), cv2.IMREAD_UNCHANGED)
    w = img.shape[1]
    img = cv2.copyMakeBorder(img, w // 2, w // 2, w // 2, w // 2, cv2.BORDER_CONSTANT, value=(0,) * 4)
    hh, ww = img.shape[:2]
    cx, cy, r = ww / 2, hh / 2, w / curl
    yy, xx = np.mgrid[0:hh, 0:ww].astype(np.float32)
    dx, dy = xx - cx, yy - (cy + r)
    mx = (cx + np.arctan2(dx, -dy) * r).astype(np.float32)
    my = (cy - r + np.hypot(dx, dy)).astype(np.float32)
    cv2.imwrite(str(out), cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderValue=(0,) * 4))
    return out


@pytest.fixture(scope="module")
def curled(tmp_path_factory):
    from fishmocap.target.build import build_model

    with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as p:
        pic = _bend(Path(p), tmp_path_factory.mktemp("curled") / "curled.png")
    return build_model(pic)


def test_curled_model_is_straightened_once_and_folds_as_little_as_a_straight_one(curled):
    rest = curled.rest
    assert np.ptp(np.degrees(Retargeter(curled, init_len=60.0).rest_angles[:18])) > 90  # curled
    motion = swim_motion(60, length=60.0)
    poses = [f.pose for f in motion.frames]
    init_len = compute_skeleton(poses[0]).body_len
    new = Retargeter(curled, init_len=init_len)
    old = Retargeter(curled, init_len=init_len, straighten=False)
    assert new.straightened and not old.straightened
    check = FoldGuard(curled.vertices[:, :2], curled.triangles)  # against the picture
    for pose in poses:
        z = pose_parameters(pose)
        v_new, c_new = new.solve(z)
        v_old, c_old = old.solve(z)
        np.testing.assert_allclose(c_new, c_old, atol=1e-9)  # the same control points
        assert (check.ratios(v_new) > 0).all()  # every triangle the picture's way up
    # The fold check's work: a few triangles per frame instead of hundreds.
    assert new.folds_found <= 0.2 * old.folds_found, (new.folds_found, old.folds_found)
    assert new.frames_folded == 0
    assert rest.u_num == 3


def test_straight_model_is_deformed_from_its_rest_unchanged():
    from fishmocap.target.build import build_model

    with resources.as_file(resources.files("fishmocap") / "data" / "cartoon_fish.png") as p:
        model = build_model(Path(p))
    pose = swim_motion(1, length=60.0).frames[0].pose
    rt = Retargeter(model, init_len=compute_skeleton(pose).body_len)
    assert not rt.straightened  # Alg. 3 from the rest, as before
