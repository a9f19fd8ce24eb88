"""RenderProcess: the renderer in a child process gives the in-process pixels."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.render.gl import Renderer, RenderError
from fishmocap.render.process import RenderProcess

from .test_gl import HAS_GL, _alpha_ramp_model, _swim_picture

pytestmark = pytest.mark.skipif(not HAS_GL, reason="no EGL / OpenGL 3.3 context on this machine")

WHITE = (1.0, 1.0, 1.0, 1.0)


@pytest.fixture(scope="module")
def model():
    return _alpha_ramp_model()


def test_frames_equal_the_in_process_renderer(model) -> None:
    world = (320.0, 180.0)
    base = _swim_picture(model, world)
    local = Renderer(model, size=(330, 190), world_size=world, background=WHITE)
    with RenderProcess(model, size=(330, 190), world_size=world, background=WHITE, ring=2) as rp:
        assert rp.backend == "gl"
        for shift in [(0, 0), (-120, -60), (150, 40), (1000, 0), (10, 5), (0, 0)]:
            v = base + shift
            got = rp.render(v)
            assert got.shape == (190, 330, 4) and got.dtype == np.uint8
            np.testing.assert_array_equal(got, local.render(v, full_frame=True))
        # Eq. 11's scale changes: another world rectangle on the same output
        rp.set_world_size((160.0, 90.0))
        other = Renderer(model, size=(330, 190), world_size=(160.0, 90.0), background=WHITE)
        np.testing.assert_array_equal(rp.render(base / 2), other.render(base / 2))
        with pytest.raises(RenderError, match="vertices"):
            rp.render(base[:5])
    local.close()
    other.close()
    rp.close()  # idempotent
    with pytest.raises(RenderError, match="closed"):
        rp.render(base)


def test_a_dead_child_is_a_clear_error(model) -> None:
    rp = RenderProcess(model, size=(64, 48), world_size=(320.0, 180.0), background=WHITE)
    rp._proc.kill()
    rp._proc.wait()
    with pytest.raises(RenderError, match="render process"):
        rp.render(_swim_picture(model, (320.0, 180.0)))
    rp.close()


def test_bad_arguments(model) -> None:
    with pytest.raises(ValueError, match="ring"):
        RenderProcess(model, size=(64, 48), world_size=(64, 48), ring=1)
    with pytest.raises(RenderError, match="size"):
        RenderProcess(model, size=(0, 48), world_size=(64, 48))
