"""A skeleton an animator can work with, fitted to the retargeted animation.

The two-level MLS result (paper §V, Alg. 2–3) moves every vertex on its own. For an
editable file this module fits

* **bones** on the explicit model's control points E.C (named as in the motion file):
  a root ``center``, a chain toward the head (``up_axis[0]`` … ``up_axis[u-1]``,
  ``head``) and one toward the tail (``low_axis[0]`` … ``tail``), each bone running
  from the previous point to the point it is named after, and one bone per pectoral fin
  (``l_fin``, ``r_fin``) from its front junction (``jun_tl`` / ``jun_tr``, as Alg. 1's
  fin bone) to its tip. A bone's pose
  on a frame is the rigid 2D motion (rotation about the view axis + translation) that
  puts its start on its start point and its direction along its segment; the root
  follows the body direction ``low_axis[0]`` → ``up_axis[0]``.
* **linear-blend-skinning weights**: per vertex, non-negative, summing to one, at most
  four bones, fitted by non-negative least squares to the MLS positions over (up to
  ``fit_frames``) frames, among the bones nearest the vertex at rest;
* **corrective shape keys**: the remaining error, pulled back into the bind pose (the
  inverse of the vertex's blended rotation) and compressed by PCA to ``n_correctives``
  keys with one weight per frame.

Everything is in glTF axes (metres, Y up) and 2D rotations about Z, so the bones are
exact rigid transforms that Blender and three.js apply as they are.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

__all__ = ["Rig", "RigBone", "fit_rig", "rig_bones", "rest_points"]

#: bones a vertex may be bound to (glTF's JOINTS_0 / WEIGHTS_0 hold four)
MAX_INFLUENCES = 4
#: nearest bones (by distance to the bone's segment at rest) tried per vertex
_CANDIDATES = 10


@dataclass(frozen=True)
class RigBone:
    """One bone: ``name``, ``parent`` index (-1: root), the points it runs between.

    ``start`` and ``end`` are tuples of control-point names whose mean is the point;
    the root's ``start`` is ``center`` and its
    direction runs ``end[0]`` → ``end[1]``.
    """

    name: str
    parent: int
    start: tuple[str, ...]
    end: tuple[str, ...]


def rig_bones(names: Iterable[str], u_num: int, l_num: int) -> list[RigBone]:
    """The bone list for a model with ``u_num`` / ``l_num`` axis samples (Table I names)."""
    names = set(names)
    up = [f"up_axis[{i}]" for i in range(u_num)]
    low = [f"low_axis[{i}]" for i in range(l_num)]
    need = {"center", "head", "tail", *up, *low}
    missing = sorted(need - names)
    if missing:
        raise ValueError(f"control points: expected {sorted(need)}, missing {missing}")
    front = up[0] if up else "head"
    back = low[0] if low else "tail"
    bones = [RigBone("center", -1, ("center",), (back, front))]
    for chain in (up + ["head"], low + ["tail"]):
        prev, parent = "center", 0
        for p in chain:
            bones.append(RigBone(p, parent, (prev,), (p,)))
            prev, parent = p, len(bones) - 1
    for side in ("l", "r"):
        fin, jun = f"{side}_fin", f"jun_t{side}"  # Alg. 1, line 3: the fin bone jun_t → tip
        if {fin, jun} <= names:
            bones.append(RigBone(fin, 0, (jun,), (fin,)))
    return bones


def rest_points(rest: object) -> dict[str, np.ndarray]:
    """A :class:`~fishmocap.motion.FishPose`'s control points as ``name → (2,)`` (motion-file names)."""
    out: dict[str, np.ndarray] = {}
    for n in ("center", "head", "tail", "l_fin", "r_fin", "jun_tl", "jun_tr", "jun_bl", "jun_br"):
        out[n] = np.asarray(getattr(rest, n), np.float64)[:2]
    for axis in ("up_axis", "low_axis"):
        for i, p in enumerate(np.asarray(getattr(rest, axis), np.float64)):
            out[f"{axis}[{i}]"] = p[:2]
    return out


def bone_poses(
    bones: list[RigBone], points: dict[str, np.ndarray], *, min_len: float
) -> tuple[np.ndarray, np.ndarray]:
    """World pose of every bone on every frame: start (N, B, 2) and angle (N, B).

    ``points``: name → (N, 2). A bone shorter than ``min_len`` takes its parent's
    angle (the root's: 0). Angles are unwrapped over time.
    """

    def at(names: tuple[str, ...]) -> np.ndarray:
        return np.mean([points[n] for n in names], axis=0)

    n = next(iter(points.values())).shape[0]
    start = np.empty((n, len(bones), 2))
    angle = np.empty((n, len(bones)))
    for b, bone in enumerate(bones):
        s = at(bone.start)
        d = points[bone.end[1]] - points[bone.end[0]] if bone.parent < 0 else at(bone.end) - s
        short = np.hypot(d[:, 0], d[:, 1]) < min_len
        a = np.arctan2(d[:, 1], d[:, 0])
        if short.any():
            a[short] = angle[short, bone.parent] if bone.parent >= 0 else 0.0
        start[:, b] = s
        angle[:, b] = a
    return start, np.unwrap(angle, axis=0)


@dataclass(frozen=True)
class Rig:
    """A fitted rig (glTF axes, metres).

    Attributes
    ----------
    bones : list of RigBone
    rest_start : (B, 2) float64 ; rest_angle : (B,) float64
        The bind pose (the model at rest).
    start : (N, B, 2) float64 ; angle : (N, B) float64
        Every key's bone poses (world).
    joints : (V, 4) int ; weights : (V, 4) float64
        Skin: bone indices and weights (unused slots weight 0), rows sum to 1.
    correctives : (C, V, 3) float64 ; corrective_weights : (N, C) float64
        Bind-space shape keys (the PCA of the bind-space residuals), scaled so that
        their weights lie in [-1, 1].
    error_skin, error_full : (N, V) float64
        Per key and vertex, the distance to the target without / with the correctives.
    """

    bones: list[RigBone]
    rest_start: np.ndarray
    rest_angle: np.ndarray
    start: np.ndarray
    angle: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    correctives: np.ndarray
    corrective_weights: np.ndarray
    error_skin: np.ndarray
    error_full: np.ndarray


def _rot(a: np.ndarray) -> np.ndarray:
    """(…,) angles → (…, 2, 2) rotation matrices."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p (V, 2) to segments a→b (B, 2): (V, B)."""
    ab = b - a
    ll = np.maximum(np.einsum("bi,bi->b", ab, ab), 1e-300)
    t = np.clip(np.einsum("vbi,bi->vb", p[:, None, :] - a[None], ab) / ll, 0.0, 1.0)
    q = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None, :] - q, axis=2)


def _skin_transforms(
    rig_start: np.ndarray, rig_angle: np.ndarray, rest_start: np.ndarray, rest_angle: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per key and bone, the skinning map x ↦ R x + t (bind → world): R (N, B, 2, 2), t (N, B, 2)."""
    r = _rot(rig_angle - rest_angle[None])
    t = rig_start - np.einsum("nbij,bj->nbi", r, rest_start)
    return r, t


def fit_rig(
    bind: np.ndarray,
    target: np.ndarray,
    points: dict[str, np.ndarray],
    rest: dict[str, np.ndarray],
    *,
    u_num: int,
    l_num: int,
    body_len: float,
    n_correctives: int = 12,
    fit_frames: int = 100,
    refine: int = 2,
) -> Rig:
    """Fit bones, skin weights and correctives so that the skinned ``bind`` follows ``target``.

    Parameters
    ----------
    bind : (V, 3) float64
        The mesh at rest (the skin's bind pose).
    target : (N, V, 3) float64
        The animation (the MLS result) at every key.
    points : dict of str to (N, 2)
        The control points at every key; ``rest``: name → (2,) at rest. Same axes as
        ``bind``.
    body_len : float
        Body length in the same units (degenerate bones are those under 1e-6 of it).
    n_correctives : int
        Corrective shape keys (0: none).
    fit_frames : int
        Keys (evenly spread) the skin weights are fitted on.
    refine : int
        Rounds of (bone poses refitted to the mesh, weights refitted).
    """
    bones = rig_bones(points.keys(), u_num, l_num)
    min_len = 1e-6 * body_len
    rest_start, rest_angle = bone_poses(bones, {k: v[None] for k, v in rest.items()}, min_len=min_len)
    rest_start, rest_angle = rest_start[0], rest_angle[0]
    start, angle = bone_poses(bones, points, min_len=min_len)
    # keep every key's angle within ±π of the rest angle's branch (continuity is kept)
    angle -= 2 * np.pi * np.round((angle[:1] - rest_angle[None]) / (2 * np.pi))
    n, n_v = target.shape[:2]

    # candidates: the skinning bones (all but the root) nearest each vertex at rest
    ends = np.stack(
        [
            np.mean([rest[p] for p in bone.end], axis=0) if bone.parent >= 0 else rest_start[b]
            for b, bone in enumerate(bones)
        ]
    )
    skin_bones = np.array([b for b, bone in enumerate(bones) if bone.parent >= 0])
    dist = _segment_distance(bind[:, :2], rest_start[skin_bones], ends[skin_bones])
    n_cand = min(_CANDIDATES, len(skin_bones))
    cand = skin_bones[np.argsort(dist, axis=1)[:, :n_cand]]  # (V, n_cand), nearest first

    sel = np.unique(np.linspace(0, n - 1, min(n, fit_frames)).round().astype(int))
    joints, weights = _fit_weights(
        bind, target[sel], cand, start[sel], angle[sel], rest_start, rest_angle, body_len
    )
    # the bones where the mesh is: where the fold guard relaxed a frame, or a fin was
    # limited, the mesh is not where the control points put it; each bone's pose is
    # refitted to the vertices it carries (weighted 2D Procrustes), then the weights again
    for _ in range(refine):
        start, angle = _refit_poses(bind, target, joints, weights, start, angle, rest_start, rest_angle)
        joints, weights = _fit_weights(
            bind, target[sel], cand, start[sel], angle[sel], rest_start, rest_angle, body_len
        )

    # every key: skinned positions, residual, and the residual in bind space
    skin_pos, lin = skin_positions(bind, joints, weights, start, angle, rest_start, rest_angle)
    resid = target - skin_pos
    err_skin = np.linalg.norm(resid, axis=2)
    # (N, V, 2, 2): a blend of rotations is invertible unless its bones nearly oppose
    det = lin[..., 0, 0] * lin[..., 1, 1] - lin[..., 0, 1] * lin[..., 1, 0]
    lin_safe = np.where((det > 1e-3)[..., None, None], lin, np.eye(2))
    inv = np.linalg.inv(lin_safe)
    e = resid.copy()
    e[..., :2] = np.einsum("nvij,nvj->nvi", inv, resid[..., :2])
    k = int(min(max(n_correctives, 0), n, 3 * n_v))
    if k:
        flat = e.reshape(n, -1)
        # PCA from the keys' Gram matrix (N × N; LAPACK's SVD of the wide N × 3V block took
        # 40 s for 300 keys of 3 k vertices on a shared host, this 0.1 s)
        sub = flat if n <= 2000 else flat[np.linspace(0, n - 1, 2000).round().astype(int)]
        ev, u = np.linalg.eigh(sub @ sub.T)
        keep = np.argsort(ev)[::-1][:k]
        keep = keep[ev[keep] > max(float(ev.max()), 0.0) * 1e-12]
        basis = (u[:, keep].T @ sub) / np.sqrt(ev[keep])[:, None]  # (k, 3V), orthonormal rows
        k = len(basis)
        cw = flat @ basis.T  # (N, k)
        amp = np.maximum(np.abs(cw).max(axis=0), 1e-30)
        correctives = (basis * amp[:, None]).reshape(k, n_v, 3)
        cweights = cw / amp
        d = np.einsum("nc,cvi->nvi", cweights, correctives)
        full = skin_pos.copy()
        full[..., :2] += np.einsum("nvij,nvj->nvi", lin, d[..., :2])  # the file's semantics
        full[..., 2] += d[..., 2]
        err_full = np.linalg.norm(target - full, axis=2)
    else:
        correctives = np.zeros((0, n_v, 3))
        cweights = np.zeros((n, 0))
        err_full = err_skin
    return Rig(
        bones=bones,
        rest_start=rest_start,
        rest_angle=rest_angle,
        start=start,
        angle=angle,
        joints=joints,
        weights=weights,
        correctives=correctives,
        corrective_weights=cweights,
        error_skin=err_skin,
        error_full=err_full,
    )


def _fit_weights(
    bind: np.ndarray,
    target: np.ndarray,
    cand: np.ndarray,
    start: np.ndarray,
    angle: np.ndarray,
    rest_start: np.ndarray,
    rest_angle: np.ndarray,
    body_len: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Skin weights: per vertex min Σ_f |Σ_j w_j M_j(f) x − y(f)|², w ≥ 0, Σ w = 1, ≤ 4 bones.

    Among the vertex's candidate bones ``cand`` (V, C); Σ w = 1 as a heavy row. Positions
    are taken relative to the first candidate's (Σ w = 1 makes that exact), so the
    problem is on the body's scale wherever the fish is. Returns joints (V, 4), weights (V, 4).
    """
    n_v = len(bind)
    r_all, t_all = _skin_transforms(start, angle, rest_start, rest_angle)
    lam = 10.0 * body_len * np.sqrt(len(start))
    joints = np.zeros((n_v, MAX_INFLUENCES), np.int64)
    weights = np.zeros((n_v, MAX_INFLUENCES))
    for v0 in range(0, n_v, 512):
        vs = slice(v0, min(n_v, v0 + 512))
        cb = cand[vs]  # (Vb, C)
        q = np.einsum("fvcij,vj->vcfi", r_all[:, cb], bind[vs, :2]) + t_all[:, cb].transpose(1, 2, 0, 3)
        y = target[:, vs, :2].transpose(1, 0, 2)  # (Vb, F, 2)
        ref = q[:, :1].copy()
        q -= ref
        y = y - ref[:, 0]
        # the normal equations, with Σ w = 1 as a row of weight lam: G = AᵀA + lam² 11ᵀ,
        # h = Aᵀb + lam² 1; NNLS on the Cholesky factor (min |Lᵀw − L⁻¹h|) is the same
        # problem on C × C instead of 2F × C
        a_ = q.reshape(q.shape[0], q.shape[1], -1)
        g = np.einsum("vcf,vdf->vcd", a_, a_) + lam * lam
        h = np.einsum("vcf,vf->vc", a_, y.reshape(len(y), -1)) + lam * lam
        g += np.eye(g.shape[1]) * (1e-12 * np.trace(g, axis1=1, axis2=2))[:, None, None]
        chol = np.linalg.cholesky(g)
        z = np.linalg.solve(chol, h[..., None])[..., 0]
        for i, v in enumerate(range(vs.start, vs.stop)):
            c = cb[i]
            lt = chol[i].T
            w, _ = nnls(lt, z[i], maxiter=50 * len(c))
            if np.count_nonzero(w > 1e-6) > MAX_INFLUENCES:
                keep = np.argsort(-w)[:MAX_INFLUENCES]
                gk = g[i][np.ix_(keep, keep)]
                ck = np.linalg.cholesky(gk)
                w2, _ = nnls(ck.T, np.linalg.solve(ck, h[i, keep]), maxiter=50 * len(keep))
                w = np.zeros_like(w)
                w[keep] = w2
            order = np.argsort(-w)[:MAX_INFLUENCES]
            wv = np.where(w[order] > 1e-6, w[order], 0.0)
            if wv.sum() <= 0:
                wv = np.zeros(len(order))
                wv[0] = 1.0
            joints[v, : len(order)] = c[order]
            weights[v, : len(order)] = wv / wv.sum()
    joints[weights == 0] = np.broadcast_to(joints[:, :1], joints.shape)[weights == 0]
    return joints, weights


def _refit_poses(
    bind: np.ndarray,
    target: np.ndarray,
    joints: np.ndarray,
    weights: np.ndarray,
    start: np.ndarray,
    angle: np.ndarray,
    rest_start: np.ndarray,
    rest_angle: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Each bone's pose on every key from the vertices it carries (weighted 2D Procrustes).

    A bone carrying fewer than 3 vertices with weight ≥ 0.5 keeps its pose. The rotation
    keeps the old angle's branch, so the unwrapped curves stay continuous.
    """
    start, angle = start.copy(), angle.copy()
    for b in range(start.shape[1]):
        m = np.where(joints == b, weights, 0.0).sum(axis=1)
        vs = np.flatnonzero(m >= 0.5)
        if len(vs) < 3:
            continue
        w = m[vs] ** 2
        x = bind[vs, :2]
        cx = w @ x / w.sum()
        y = target[:, vs, :2]
        cy = np.einsum("v,nvi->ni", w, y) / w.sum()
        xc, yc = x - cx, y - cy[:, None, :]
        h00 = np.einsum("v,v,nv->n", w, xc[:, 0], yc[..., 0])
        h11 = np.einsum("v,v,nv->n", w, xc[:, 1], yc[..., 1])
        h01 = np.einsum("v,v,nv->n", w, xc[:, 0], yc[..., 1])
        h10 = np.einsum("v,v,nv->n", w, xc[:, 1], yc[..., 0])
        theta = np.arctan2(h01 - h10, h00 + h11)  # the rest → key rotation
        new = theta + rest_angle[b]
        new += 2 * np.pi * np.round((angle[:, b] - new) / (2 * np.pi))
        rot = _rot(theta)
        t = cy - np.einsum("nij,j->ni", rot, cx)
        start[:, b] = np.einsum("nij,j->ni", rot, rest_start[b]) + t
        angle[:, b] = new
    return start, angle


def skin_positions(
    bind: np.ndarray,
    joints: np.ndarray,
    weights: np.ndarray,
    start: np.ndarray,
    angle: np.ndarray,
    rest_start: np.ndarray,
    rest_angle: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Linear-blend skinning of ``bind`` (V, 3) on every key: positions (N, V, 3), blended R (N, V, 2, 2)."""
    n = start.shape[0]
    pos = np.empty((n, *bind.shape))
    lin = np.empty((n, bind.shape[0], 2, 2))
    for f0 in range(0, n, 16):  # blocks of keys: (16, V, 4, 2, 2) at a time
        fs = slice(f0, min(n, f0 + 16))
        r, t = _skin_transforms(start[fs], angle[fs], rest_start, rest_angle)
        lin[fs] = np.einsum("vk,nvkij->nvij", weights, r[:, joints])
        tr = np.einsum("vk,nvki->nvi", weights, t[:, joints])
        pos[fs, :, :2] = np.einsum("nvij,vj->nvi", lin[fs], bind[:, :2]) + tr
    pos[..., 2] = bind[:, 2]
    return pos, lin
