"""FoldGuard (post-check) and the in-place MLS output used on the per-frame path."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.retarget.mls import DeformationError, MLSDeformer
from fishmocap.retarget.twolevel import FoldGuard

from ._fish import fish_model


def _grid(n: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """A regular n x n grid of points, two triangles per cell, counter-clockwise."""
    xs, ys = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    tris = []
    for j in range(n - 1):
        for i in range(n - 1):
            a, b, c, d = j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i
            tris += [(a, b, c), (a, c, d)]
    return pts, np.array(tris)


def test_nothing_folded_returns_the_input_itself():
    pts, tris = _grid()
    g = FoldGuard(pts, tris)
    moved = pts * 2.0 + 3.0
    out, n = g.fix(moved)
    assert n == 0 and out is moved
    assert g.count(moved) == 0


def test_interior_fold_is_untangled_and_outline_kept():
    pts, tris = _grid()
    g = FoldGuard(pts, tris)
    bent = pts.copy()
    centre = 4 * 9 + 4
    bent[centre] += [1.6, 1.3]  # drags the centre vertex across its neighbours
    assert g.count(bent) > 0
    before = bent.copy()
    out, n = g.fix(bent)
    assert n > 0 and out is not bent
    np.testing.assert_array_equal(bent, before)  # not in place unless asked
    assert (g.ratios(out) > 0).all()
    outline = g._on_outline
    np.testing.assert_array_equal(out[outline], bent[outline])


def test_inplace_and_never_worse_and_bounded():
    model = fish_model(n_vertices=1200)
    rest = model.vertices[:, :2]
    g = FoldGuard(rest, model.triangles, budget=2_000)  # almost no relaxation allowed
    rng = np.random.default_rng(1)
    xy = rest + rng.normal(scale=0.02 * np.ptp(rest), size=rest.shape)  # folds everywhere
    n0 = g.count(xy)
    assert n0 > 0
    work = xy.copy()
    out, n = g.fix(work, inplace=True)
    assert out is work and n == n0
    assert g.count(out) <= n0  # keeps the best state it has seen


def test_degenerate_rest_triangle_is_never_counted():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 1.0]])
    tris = np.array([[0, 1, 2], [0, 1, 3]])  # the first has no area at rest
    g = FoldGuard(pts, tris)
    assert g.count(pts) == 0
    assert not g.usable[0] and g.usable[1]


@pytest.mark.parametrize("kind", ["affine", "similarity", "rigid"])
def test_deform_into_out_writes_xy_only(kind):
    rng = np.random.default_rng(0)
    p = rng.uniform(-5, 5, (7, 2))
    v = rng.uniform(-6, 6, (40, 2))
    q = p + rng.normal(scale=0.5, size=p.shape)
    d = MLSDeformer(v, p, kind=kind, alpha=1.5)
    out = np.empty((40, 3))
    out[:, 2] = 7.0
    got = d.deform(q, out=out)
    assert got is out
    np.testing.assert_allclose(out[:, :2], d.deform(q), atol=1e-12)
    assert (out[:, 2] == 7.0).all()
    with pytest.raises(DeformationError):
        d.deform(q, out=np.empty((40, 2), dtype=np.float32))


def test_stage2_alone_untangles_a_dragged_vertex():
    pts, tris = _grid()
    g = FoldGuard(pts, tris, grows=0)  # no relaxation: stage 2 only
    bent = pts.copy()
    centre = 4 * 9 + 4
    bent[centre] += [1.6, 1.3]
    assert (g.ratios(bent) <= 0).any()
    out, n = g.fix(bent)
    assert n > 0 and g.last_left == 0
    assert g.ratios(out).min() >= g.project_settle
    assert np.abs(out - bent).max() < 2.0  # local moves only


@pytest.mark.parametrize("drop", [2.5, 3.5])
def test_stage2_unfolds_an_outline_pushed_through_the_rows_inside(drop):
    pts, tris = _grid()
    bent = pts.copy()
    top = [8 * 9 + i for i in range(2, 7)]
    bent[top, 1] -= drop  # the outline folded over the layers inside it (a fin pressed in)
    held = FoldGuard(pts, tris, project=False)  # outline held: cannot be undone
    _, _ = held.fix(bent)
    assert held.last_left > 0
    g = FoldGuard(pts, tris)
    out, n = g.fix(bent)
    assert n > 0 and g.last_left == 0 and (g.ratios(out) > 0).all()
    fixed = FoldGuard(pts, tris, fixed=top)  # held vertices never move
    out2, _ = fixed.fix(bent)
    np.testing.assert_array_equal(out2[top], bent[top])
