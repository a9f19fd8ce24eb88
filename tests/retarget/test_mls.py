"""MLS deformation (ref. [25]) against a slow per-point least-squares reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fishmocap.retarget.mls import DeformationError, MLSDeformer, mls_deform

KINDS = ("affine", "similarity", "rigid")


def reference_mls(v: np.ndarray, p: np.ndarray, q: np.ndarray, kind: str, alpha: float = 1.0) -> np.ndarray:
    """Per point: solve the weighted least-squares problem of Schaefer et al. directly.

    Independent of the closed forms in mls.py: the transform (with its translation as an
    unknown) is found by weighted linear least squares (affine, similarity) or by a
    weighted Procrustes fit via SVD (rigid), and then applied to the point.
    """
    out = np.empty_like(v)
    for k, x in enumerate(v):
        d = np.linalg.norm(p - x, axis=1)
        if d.min() < 1e-12:
            out[k] = q[np.argmin(d)]
            continue
        w = 1.0 / d ** (2 * alpha)
        sw = np.sqrt(w)[:, None]
        if kind == "affine":
            # q_i ≈ [p_i, 1] @ X, X (3, 2)
            a = np.hstack([p, np.ones((len(p), 1))])
            xsol, *_ = np.linalg.lstsq(sw * a, sw * q, rcond=None)
            out[k] = np.append(x, 1.0) @ xsol
        elif kind == "similarity":
            # q_i ≈ [[a, b], [-b, a]] applied to p_i (row form) + t: unknowns a, b, tx, ty
            rows, rhs = [], []
            for (px, py), (qx, qy), s in zip(p, q, np.sqrt(w), strict=True):
                rows.append(s * np.array([px, -py, 1.0, 0.0]))
                rhs.append(s * qx)
                rows.append(s * np.array([py, px, 0.0, 1.0]))
                rhs.append(s * qy)
            a_, b_, tx, ty = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
            out[k] = [a_ * x[0] - b_ * x[1] + tx, b_ * x[0] + a_ * x[1] + ty]
        else:
            pc = (w[:, None] * p).sum(0) / w.sum()
            qc = (w[:, None] * q).sum(0) / w.sum()
            h = ((p - pc) * w[:, None]).T @ (q - qc)  # sum w p̂^T q̂, row-vector form
            u, _, vt = np.linalg.svd(h)
            r = u @ vt
            if np.linalg.det(r) < 0:
                r = u @ np.diag([1.0, -1.0]) @ vt
            out[k] = (x - pc) @ r + qc
    return out


@pytest.fixture
def scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = rng.uniform(-50, 50, size=(9, 2))
    v = rng.uniform(-70, 70, size=(60, 2))
    q = p + rng.normal(scale=8.0, size=p.shape)
    return v, p, q


@pytest.mark.parametrize("kind", KINDS)
def test_identity_when_targets_are_rest(scene, kind):
    v, p, _ = scene
    out = MLSDeformer(v, p, kind=kind).deform(p)
    np.testing.assert_allclose(out, v, atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("alpha", [1.0, 1.7])
def test_matches_per_point_reference(scene, kind, alpha):
    v, p, q = scene
    fast = MLSDeformer(v, p, kind=kind, alpha=alpha).deform(q)
    slow = reference_mls(v, p, q, kind, alpha)
    np.testing.assert_allclose(fast, slow, atol=1e-7)


@pytest.mark.parametrize("kind", KINDS)
def test_rigid_motion_moves_points_rigidly(scene, kind):
    v, p, _ = scene
    th = 0.83
    r = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    t = np.array([12.5, -40.0])
    out = MLSDeformer(v, p, kind=kind).deform(p @ r.T + t)
    np.testing.assert_allclose(out, v @ r.T + t, atol=1e-8)


def test_similarity_reproduces_a_similarity(scene):
    v, p, _ = scene
    th, s = -1.2, 2.5
    m = s * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    out = MLSDeformer(v, p, kind="similarity").deform(p @ m.T + [3.0, 4.0])
    np.testing.assert_allclose(out, v @ m.T + [3.0, 4.0], atol=1e-8)


def test_affine_reproduces_an_affine_map(scene):
    v, p, _ = scene
    m = np.array([[1.3, 0.4], [-0.2, 0.7]])
    out = MLSDeformer(v, p, kind="affine").deform(p @ m.T + [-5.0, 9.0])
    np.testing.assert_allclose(out, v @ m.T + [-5.0, 9.0], atol=1e-8)


def test_rigid_does_not_scale(scene):
    # A uniform scaling of the controls: the similarity result scales, the rigid one
    # keeps every point's distance to the (scaled) weighted centroid.
    v, p, _ = scene
    sim = MLSDeformer(v, p, kind="similarity").deform(2.0 * p)
    rig = MLSDeformer(v, p, kind="rigid").deform(2.0 * p)
    np.testing.assert_allclose(sim, 2.0 * v, atol=1e-8)
    assert not np.allclose(rig, 2.0 * v, atol=1e-3)


@pytest.mark.parametrize("kind", KINDS)
def test_interpolates_control_points(scene, kind):
    # Control points queried as points map onto their targets; also near-misses.
    _, p, q = scene
    out = MLSDeformer(p, p, kind=kind).deform(q)
    np.testing.assert_allclose(out, q, atol=1e-9)
    near = MLSDeformer(p + 1e-6, p, kind=kind).deform(q)
    np.testing.assert_allclose(near, q, atol=1e-3)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    kind=st.sampled_from(KINDS),
    n_ctrl=st.integers(3, 12),
    scale=st.floats(0.01, 1000.0),
)
def test_property_matches_reference(seed, kind, n_ctrl, scale):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1, 1, size=(n_ctrl, 2)) * scale
    v = rng.uniform(-1.5, 1.5, size=(15, 2)) * scale
    q = p + rng.normal(scale=0.3 * scale, size=p.shape)
    if kind == "affine":
        ev = np.linalg.eigvalsh(np.cov(p.T))
        if ev[0] < 1e-3 * ev[1]:
            return  # nearly collinear controls: affine MLS is ill-posed (tested below)
    fast = mls_deform(v, p, q, kind=kind)
    slow = reference_mls(v, p, q, kind)
    np.testing.assert_allclose(fast, slow, atol=1e-6 * scale, rtol=1e-6)


def test_collinear_controls_rejected_for_affine_only():
    p = np.stack([np.linspace(0, 10, 5), np.zeros(5)], axis=1)
    v = np.array([[2.0, 3.0], [7.0, -1.0]])
    with pytest.raises(DeformationError, match="collinear"):
        MLSDeformer(v, p, kind="affine")
    for kind in ("similarity", "rigid"):
        # Bending a straight chain of controls is fine for the other kinds.
        q = p.copy()
        q[:, 1] = 0.05 * q[:, 0] ** 2
        out = MLSDeformer(v, p, kind=kind).deform(q)
        np.testing.assert_allclose(out, reference_mls(v, p, q, kind), atol=1e-8)


def test_bad_input_messages():
    p = np.zeros((3, 2))
    with pytest.raises(DeformationError, match="distinct"):
        MLSDeformer(np.ones((2, 2)), p)
    with pytest.raises(DeformationError, match="kind"):
        MLSDeformer(np.ones((2, 2)), np.eye(2), kind="bogus")  # type: ignore[arg-type]
    with pytest.raises(DeformationError, match="alpha"):
        MLSDeformer(np.ones((2, 2)), np.eye(2), alpha=0.0)
    with pytest.raises(DeformationError, match="rest_points"):
        MLSDeformer(np.ones((2, 3)), np.eye(2))
    d = MLSDeformer(np.ones((2, 2)), np.eye(2))
    with pytest.raises(DeformationError, match=r"targets: expected shape \(2, 2\)"):
        d.deform(np.zeros((3, 2)))
    with pytest.raises(DeformationError, match="non-finite"):
        MLSDeformer(np.array([[np.nan, 0.0]]), np.eye(2))


def test_empty_point_set():
    out = MLSDeformer(np.zeros((0, 2)), np.eye(2)).deform(np.eye(2) * 3)
    assert out.shape == (0, 2)
