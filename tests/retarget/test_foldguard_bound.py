"""FoldGuard's stage 2 moves are bounded (issue 14): no vertex is carried away from its
neighbours to untangle a fold (the spikes that were the rig's largest errors).

Truth: a grid with one outline vertex pulled across its neighbours (two triangles turn
over). Unbounded, stage 2 untangles it; with ``max_move`` no vertex ends farther than that
many of its mean rest edges from where MLS put it, and the stage-1-only result is never
made worse.
"""

from __future__ import annotations

import numpy as np

from fishmocap.retarget.foldguard import FOLD_MAX_MOVE, FoldGuard
from tests.render.test_gl import grid_picture_model, quadrant_texture


def _folded():
    model = grid_picture_model(quadrant_texture(60, 90), n=6)
    v = model.vertices.astype(np.float64)
    edge = 15.0  # the grid's spacing (90 / 6)
    bad = v.copy()
    top = int(np.argmin(np.abs(v[:, 0] - 45.0) + np.abs(v[:, 1])))  # the middle of the top edge
    bad[top] += (0.0, 2.5 * edge)  # pulled down through the row below
    return model, v, bad, edge


def test_stage2_moves_stay_within_the_bound() -> None:
    model, rest, bad, edge = _folded()
    free = FoldGuard(rest, model.triangles, max_move=None)
    assert free.count(bad) > 0
    out_free, found = free.fix(bad)
    assert found > 0
    for bound in (0.5, 1.0):
        g = FoldGuard(rest, model.triangles, max_move=bound)
        out, _ = g.fix(bad)
        moved = np.hypot(*(out - bad).T)
        # stage 1 keeps the outline; stage 2's moves are what the bound limits
        assert moved.max() <= bound * 1.5 * edge + 1e-9  # mean edges ≤ 1.5 spacings (diagonals)
        assert g.last_left <= free.count(bad)
    assert np.hypot(*(out_free - bad).T).max() > 0


def test_default_bound_is_generous() -> None:
    assert FOLD_MAX_MOVE is not None and FOLD_MAX_MOVE >= 70  # spikes only: a fin in the belly needs > 70
