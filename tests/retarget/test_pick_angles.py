"""``--angles auto`` (issue 14): the mode that folds and distorts a model least is picked.

Truth: on a straight fish both modes deform alike (the paper's absolute angles are kept);
on a curled one absolute unrolls the curl (every triangle between the curl's sides
stretched or squeezed) and relative keeps it, so relative must be picked, with the probe's
figures saying why.
"""

from __future__ import annotations

from fishmocap.retarget.distortion import _probe_motion, pick_angles

from ._fish import fish_model, swim_motion
from .test_relative import BENT


def test_straight_fish_keeps_the_papers_absolute_angles() -> None:
    mode, probe = pick_angles(swim_motion(40), fish_model(n_vertices=400))
    assert mode == "absolute"
    assert abs(probe["absolute"].median_area_change - probe["relative"].median_area_change) < 0.01


def test_curled_model_gets_relative_angles() -> None:
    mode, probe = pick_angles(swim_motion(40), BENT)
    print({m: (d.median_area_change, d.folded_triangles) for m, d in probe.items()})
    assert mode == "relative"
    a, r = probe["absolute"], probe["relative"]
    assert (a.folded_triangles, a.median_area_change) > (r.folded_triangles, r.median_area_change + 0.01)


def test_probe_thins_a_long_motion() -> None:
    m = swim_motion(100)
    p = _probe_motion(m, 30)
    assert len(p.frames) == 25 and [f.index for f in p.frames] == list(range(25))
    assert p.frames[3].pose is m.frames[12].pose and p.source.fps == m.source.fps / 4
    assert _probe_motion(m, 300) is m
