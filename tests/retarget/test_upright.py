"""Upright characters (issue 14): a side-view picture keeps its belly down as the fish turns.

The bundled cartoon fish (a side view, head to the left) on an analytic swim that turns
from heading right (0.3 rad) to heading left (3.3 rad). With ``rotate`` (the paper's 2D
rotation, the previous behaviour) the picture is drawn belly up while the fish heads
right; with ``mirror`` (the default for pictures) its lower half stays below its upper
half on every frame where the body is clear of vertical, and the switch is a smooth turn
(no vertex jumps between output frames).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fishmocap
from fishmocap.retarget.twolevel import retarget_motion
from fishmocap.retarget.upright import (
    _down_y,
    belly_below,
    mirror_model,
    resolve_upright,
    upright_blend,
)

from ._fish import swim_motion

CARTOON = Path(fishmocap.__file__).parent / "data" / "cartoon_fish.png"


@pytest.fixture(scope="module")
def turning():
    from fishmocap.target.build import build_model

    model = build_model(CARTOON, density=0.3)
    motion = swim_motion(61, turn=0.05, velocity=(1.0, 0.3))
    anim = retarget_motion(motion, model, progress=False)
    mirrored = retarget_motion(motion, mirror_model(model), progress=False)
    return model, anim, mirrored


def test_rotate_draws_the_picture_belly_up_when_heading_the_other_way(turning) -> None:
    model, anim, _ = turning
    down = _down_y(model, anim)
    assert (down < -0.5).sum() > 20 and (down > 0.5).sum() > 20  # the swim covers both
    below = belly_below(model, anim)
    assert not below[down < -0.5].any()  # upside down: what users saw
    assert below[down > 0.5].all()


def test_mirror_keeps_the_belly_below_with_a_smooth_turn(turning) -> None:
    model, anim, mirrored = turning
    shown = upright_blend(model, anim, mirrored)
    down = _down_y(model, anim)
    clear = np.abs(down) > 0.5
    assert belly_below(model, shown)[clear].all()
    assert shown.meta["turns"] == 1 and shown.meta["mirrored_frames"] > 20
    # a turn, not a cut: consecutive output frames move no vertex more than 5 % BL
    # (the swim itself moves the fish by ~1 % BL per output frame)
    step = np.linalg.norm(np.diff(shown.vertices[..., :2].astype(float), axis=0), axis=2).max(axis=1)
    cut = np.linalg.norm(anim.vertices[..., :2] - mirrored.vertices[..., :2], axis=2).max(axis=1)
    body = model.skeleton.body_len
    assert step.max() < 0.05 * body < cut.max()


def test_mirror_model_is_a_reflection_with_sides_swapped() -> None:
    from fishmocap.target.build import build_model

    model = build_model(CARTOON, density=0.3)
    m = mirror_model(model)
    back = mirror_model(m)
    np.testing.assert_allclose(back.vertices, model.vertices, atol=1e-9)
    assert m.skeleton.l_fin_len == pytest.approx(model.skeleton.r_fin_len)
    assert m.skeleton.body_len == pytest.approx(model.skeleton.body_len)
    np.testing.assert_allclose(m.rest.center, model.rest.center, atol=1e-9)  # on the axis: fixed
    assert resolve_upright(model, None) == "mirror"
    with pytest.raises(ValueError, match="upright"):
        resolve_upright(model, "sideways")
