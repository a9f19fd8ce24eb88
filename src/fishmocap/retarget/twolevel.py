"""Two-level motion retargeting (paper §V A–C): Alg. 2, Alg. 3, global motion, Eq. 11.

A captured pose M is reduced to its *motion parameters* (:func:`pose_parameters`): the
centre, the heading (angle of ``M.m_dir``) and the angle of every segment the
retargeting uses, measured relative to the heading (local motion, §I). The model is
rebuilt from those angles with its own bone lengths L (Alg. 1), so bone lengths are kept
exactly and every captured segment angle is reproduced exactly, whatever is done to the
parameters in between (interpolation, Kalman filtering, bridging untracked frames).

Local frame of the model: origin at the rest centre, the rest ``m_dir`` along +x; image
orientation (x right, y down), so the fish's left is -y. 3D models (PCA-aligned, y up,
§V) are mirrored into image orientation first (``y_img = -y_model``); their z is kept.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from .._jit import warm_up
from ..animation import Animation
from ..errors import FishmocapError, NoFishError
from ..geometry import rotation, wrap_angle
from ..model import TargetModel, compute_skeleton
from ..motion import FIN_NAMES, JUNCTION_NAMES, FishPose, Motion
from . import edits as edits_mod
from . import smoothing
from .foldguard import FoldGuard
from .mls import DEFORM_KINDS, DeformKind, MLSDeformer
from .motionparams import (
    REF_L,
    REF_LOW,
    REF_R,
    REF_UP,
    control_names,
    local_angles,
    param_size,
    pose_parameters,
)
from .params import ANGLE_MODES, FIN_CLAMP_MODES, AngleMode, FinClampMode, RetargetError, RetargetParams

__all__ = [
    "FoldGuard",
    "MotionModelMismatchError",
    "RetargetError",
    "Retargeter",
    "control_names",
    "first_tracked_pose",
    "kalman_noise",
    "param_size",
    "pose_parameters",
    "RetargetParams",
    "retarget_motion",
]


class MotionModelMismatchError(RetargetError):
    """The motion's medial-axis sampling (u_num, l_num) differs from the model's rest pose."""


#: MLS steps in which a curled 2D model's rest is unrolled onto the straight fish
#: (:attr:`Retargeter.straightened`): each small enough for FoldGuard to leave no fold.
STRAIGHTEN_STEPS = 6


class Retargeter:
    """Retarget captured poses onto one target model (paper §V A–C).

    Parameters
    ----------
    model : TargetModel
        The explicit model E with rest control points and skeleton L (model units).
    deform : {"rigid", "similarity", "affine"}
        The MLS variant (ref. [25]) used for both levels. With ``"affine"`` the implicit
        level falls back to ``"similarity"`` when the body control points are (nearly)
        collinear, as for any straight fish (see :attr:`implicit_kind`).
    init_len : float
        The captured fish's medial-axis length in the first tracking frame, source px
        (Eq. 11); ``compute_skeleton(pose).body_len`` of that frame's pose.
    alpha : float
        MLS weight exponent (ref. [25]: 1). 1.5 keeps each control point's influence more
        local: fewer folds where neighbouring controls disagree (measured, docs).
    fin_margin : float or None
        Degrees: a fin bone is kept at least this far from its base chord (jun_t → jun_b,
        deformed by the body), so that it never lies on the body (see :meth:`_limit_fin`).
    fin_limit : float or None
        Degrees: a fin turns at most this far from its rest angle to its base chord.
        Within these limits the captured fin angle is reproduced exactly; beyond, it is
        held at the limit (:attr:`fin_limited` counts it). ``None`` for both: the paper's
        unconstrained Alg. 3.
    fin_clamp : {"on_fold", "always"}
        When the fin limits apply. ``"on_fold"`` (default): the captured fin angles are
        used as they are (Alg. 3) and a frame is solved again with the limits only where
        that leaves a folded triangle after the post-check and the limits fold less
        (:attr:`fin_clamped_frames`, :attr:`fin_clamp_max_deg`); 3D models, which have no
        fold check, keep the captured angles. ``"always"``: every frame is limited.
    untangle : bool
        2D models: run :class:`FoldGuard` after every deformation.
    angles : {"absolute", "relative"}
        ``"absolute"`` (paper, Alg. 2–3): each model segment takes the captured angle
        (relative to ``M.m_dir``), so a model whose rest pose is bent is straightened to
        the fish's axis. ``"relative"``: each segment takes its *rest* angle plus the
        captured angle's change since ``reference``, so a curled model keeps its curl and
        the motion is transferred as deviations; bone lengths stay exact either way.
    reference : FishPose, optional
        ``angles="relative"`` only (required there): the first tracking frame's pose, the
        one whose medial-axis length is ``init_len`` (Eq. 11). See :meth:`set_reference`.
    straighten : bool
        2D models with ``angles="absolute"`` whose rest pose is curled (the straight
        fish's pose, deformed straight from the rest, folds triangles): deform every frame
        from a *straightened rest* made once here instead (see :attr:`straightened`), so
        that a frame costs what it costs for a straight model. Models whose straight pose
        does not fold are deformed from their rest as in Alg. 3, unchanged.

    Attributes
    ----------
    scale_k : float
        ``L.body_len / init_len`` of Eq. 11 (model units per source pixel).
    names : tuple of str
        Control-point names, see :func:`control_names`.
    implicit_kind : str
        The MLS variant actually used for the implicit model I.
    rest_angles : (u_num + l_num + 4,) float
        The model's segment angles at rest, ordered and measured as in
        :func:`pose_parameters` (local frame, heading 0).
    notes : list of str
        Warnings about the model, e.g. control points that (nearly) coincide at rest.
    straightened : bool
        The final MLS (Alg. 3, line 7) deforms from the straightened rest: the mesh
        unrolled onto the straight fish (every body angle 0, the fins at their rest angle
        to their base chord) in :data:`STRAIGHTEN_STEPS` small MLS steps, each untangled
        by :class:`FoldGuard` with its offline budgets. MLS of a curled rest onto a swimming
        fish turned hundreds of triangles over in most frames (a curled shark: FoldGuard
        10-20 ms in one frame of five, 12x the cartoon fish's retarget in the live loop);
        from the straightened rest the deformation per frame is as small as for a straight
        model. Control points, bone lengths and angles are the same either way.

    Raises
    ------
    RetargetError
        Bad ``deform`` or ``init_len``, or a model whose skeleton does not match its rest pose.
    """

    def __init__(
        self,
        model: TargetModel,
        *,
        deform: DeformKind = "rigid",
        init_len: float,
        alpha: float = 1.25,
        fin_margin: float | None = 20.0,
        fin_limit: float | None = 30.0,
        untangle: bool = True,
        angles: AngleMode = "absolute",
        reference: FishPose | None = None,
        fin_clamp: FinClampMode = "on_fold",
        straighten: bool = True,
    ) -> None:
        if angles not in ANGLE_MODES:
            raise RetargetError(f"angles: expected 'absolute' or 'relative', got {angles!r}")
        if angles == "relative" and reference is None:
            raise RetargetError(
                "reference: angles='relative' needs the first tracking frame's pose (the one "
                "that sets init_len, Eq. 11)"
            )
        if deform not in DEFORM_KINDS:
            raise RetargetError(f"deform: expected one of {DEFORM_KINDS}, got {deform!r}")
        if not (isinstance(init_len, int | float) and np.isfinite(init_len) and init_len > 0):
            raise RetargetError(f"init_len: expected a positive length in pixels, got {init_len!r}")
        rest, sk = model.rest, model.skeleton
        self.u_num, self.l_num = rest.u_num, rest.l_num
        if len(sk.up_len) != self.u_num or len(sk.low_len) != self.l_num:
            raise RetargetError(
                f"model: skeleton has {len(sk.up_len)}/{len(sk.low_len)} up/low bones but the "
                f"rest pose has u_num={self.u_num}, l_num={self.l_num}"
            )
        self.model = model
        self.deform_kind: DeformKind = deform
        self.init_len = float(init_len)
        self.scale_k = float(sk.body_len) / self.init_len  # Eq. 11
        self.names = control_names(self.u_num, self.l_num)
        self._index = {n: i for i, n in enumerate(self.names)}
        self._skeleton = sk
        self._up_len = np.asarray(sk.up_len, dtype=np.float64)
        self._low_len = np.asarray(sk.low_len, dtype=np.float64)

        # Model → image orientation → local frame (rest centre at 0, rest m_dir = +x).
        flip = np.array([1.0, -1.0]) if model.kind == "mesh3d" else np.array([1.0, 1.0])
        self._flip = flip
        m_dir = rest.m_dir * flip
        centre = rest.center * flip
        r0 = rotation(-float(np.arctan2(m_dir[1], m_dir[0])))

        def local(p: np.ndarray) -> np.ndarray:
            return (np.atleast_2d(p) * flip - centre) @ r0.T

        pts = {n: local(rest.point(n))[0] for n in ("center", "head", "tail", *JUNCTION_NAMES, *FIN_NAMES)}
        rest_c = np.vstack(  # E.C in control_names() order
            [
                pts["center"],
                local(rest.up_axis),
                local(rest.low_axis),
                pts["head"],
                pts["tail"],
                *(pts[n] for n in (*JUNCTION_NAMES, *FIN_NAMES)),
            ]
        )
        self.rest_controls_local = rest_c  # (C, 2) E.C at rest, local frame
        # The model's own segment angles at rest (local frame: heading 0), in the order of
        # pose_parameters(): the base 'relative' mode adds the captured change to.
        self.rest_angles = local_angles(rest_c, self.u_num, self.l_num)
        self.angles: AngleMode = angles
        self._angle_offset: np.ndarray | None = None  # added to the captured angles
        if angles == "relative":
            self.set_reference(reference)  # type: ignore[arg-type]
        self.rest_vertices_local = local(model.vertices[:, :2])  # (V, 2) E.V
        self._z = model.vertices[:, 2].copy() if model.is_3d else None
        n_body = 1 + self.u_num + self.l_num + 2
        self._n_body = n_body
        body, junctions = rest_c[:n_body], rest_c[n_body : n_body + 4]

        # Implicit model I (Eq. 7): the junctions are ordinary vertices of I; only they are
        # needed by Alg. 3, so the fast path deforms just them (Alg. 2, line 12).
        self.implicit_kind: DeformKind = deform
        if deform == "affine":
            try:
                jd = MLSDeformer(junctions, body, kind="affine", alpha=alpha)
                if jd.affine_conditioning < 1e-3:
                    raise ValueError
            except (ValueError, FishmocapError):
                self.implicit_kind = "similarity"
        self._alpha = alpha
        self._junction_mls = MLSDeformer(junctions, body, kind=self.implicit_kind, alpha=alpha)
        self._explicit_mls = MLSDeformer(  # Alg. 3, line 7
            self.rest_vertices_local, rest_c, kind=deform, alpha=alpha
        )
        # Post-check (2D models): untangle triangles MLS turned over. A 3D mesh's top-view
        # projection overlaps itself at rest, so its projected areas say nothing.
        # Vertices that are control points (the junctions, Eq. 7) stay where MLS put them.
        on_control = np.flatnonzero(self._explicit_mls.snapped)
        self._checker = (
            None if model.is_3d else FoldGuard(self.rest_vertices_local, model.triangles, fixed=on_control)
        )
        self.guard = self._checker if untangle else None
        self.straightened = False
        self.folds_found = 0  # folded triangles met (and untangled) so far
        self.frames_untangled = 0
        self.frames_folded = 0  # frames left with a folded triangle (2D)
        # Fin limits (see _limit_fin): which side of its base chord each fin lies at rest.
        if fin_clamp not in FIN_CLAMP_MODES:
            raise RetargetError(f"fin_clamp: expected 'on_fold' or 'always', got {fin_clamp!r}")
        self.fin_clamp: FinClampMode = fin_clamp
        self.fin_limited = 0  # how many fin angles were limited so far
        self.fin_clamped_frames = 0  # on_fold: frames solved again with the fin limits
        self.fin_clamp_max_deg = 0.0  # ... and the largest change of a fin angle there
        self._fin_lim: list[tuple[float, float, float]] | None = None
        if fin_margin is not None or fin_limit is not None:
            m = float(np.deg2rad(fin_margin or 0.0))
            self._fin_lim = []
            for t, b, f in ((0, 2, 4), (1, 3, 5)):
                jt, jb, tip = junctions[t], junctions[b], rest_c[n_body + f]
                c = float(np.arctan2(*(jb - jt)[::-1]))
                beta = float(wrap_angle(np.array(float(np.arctan2(*(tip - jt)[::-1])) - c)))
                sign = 1.0 if beta >= 0 else -1.0
                beta *= sign
                lim = np.inf if fin_limit is None else float(np.deg2rad(fin_limit))
                lo = max(min(m, beta), beta - lim)
                hi = min(max(np.pi - m, beta), beta + lim)
                self._fin_lim.append((sign, lo, hi))
        if straighten and untangle and self._checker is not None and angles == "absolute":
            self._straighten(model.triangles, on_control)
        # Control points (nearly) on top of each other at rest get different targets from
        # different bones; MLS then folds the mesh between them. Say so, once.
        self.notes: list[str] = []
        d = np.linalg.norm(rest_c[:, None] - rest_c[None], axis=-1)
        close = np.argwhere(np.triu(d < 0.01 * sk.body_len, k=1))
        for i, j in close:
            self.notes.append(
                f"model: control points {self.names[i]} and {self.names[j]} are only "
                f"{d[i, j]:.2g} units apart at rest; the mesh may fold between them"
            )

    @classmethod
    def from_params(
        cls, model: TargetModel, params: RetargetParams, *, init_len: float, reference: FishPose | None = None
    ) -> Retargeter:
        """A retargeter with the options of ``params`` (``reference``: ``angles='relative'``;
        ``angles='auto'`` is resolved on a motion by :func:`retarget_motion`, not here)."""
        if params.angles == "auto":
            raise RetargetError("angles 'auto': expected 'absolute' or 'relative' (auto needs the motion)")
        return cls(
            model,
            deform=params.deform,
            init_len=init_len,
            alpha=params.alpha,
            fin_margin=params.fin_margin,
            fin_limit=params.fin_limit,
            untangle=params.untangle,
            angles=params.angles,  # type: ignore[arg-type]  # not "auto" (above)
            reference=reference,
            fin_clamp=params.fin_clamp,
            straighten=params.straighten,
        )

    def _straight_angles(self, t: float) -> np.ndarray:
        """Segment angles a fraction ``t`` of the way from the rest pose to the straight
        fish (body angles 0; each fin at its rest angle to its base chord)."""
        u, lo = self.u_num, self.l_num
        rest = self.rest_angles
        a = rest.copy()
        a[: u + lo + 2] = rest[: u + lo + 2] + t * wrap_angle(-rest[: u + lo + 2])
        body = self._body_local(np.zeros(3), a)
        jun = self._junction_mls.deform(body)
        n = self._n_body
        rj = self.rest_controls_local[n : n + 4]
        for k, (it, ib) in enumerate(((0, 2), (1, 3))):  # left fin, right fin
            chord0 = float(np.arctan2(*(rj[ib] - rj[it])[::-1]))
            chord = float(np.arctan2(*(jun[ib] - jun[it])[::-1]))
            a[u + lo + 2 + k] = rest[u + lo + 2 + k] + (chord - chord0)  # turned with its base
        return a

    def _straighten(self, triangles: np.ndarray, fixed: np.ndarray) -> None:
        """The straightened rest (see :attr:`straightened`), where the straight pose folds."""
        def controls(t: float) -> np.ndarray:
            a = self._straight_angles(t)
            return self._assemble(*self._local_parts_from(a))

        target = controls(1.0)
        assert self._checker is not None  # internal: called only for a 2D model's fold check
        if self._checker.count(self._explicit_mls.deform(target)) == 0:
            return  # a straight (or gently bent) model: Alg. 3 from its rest, as it is
        guard = FoldGuard(self.rest_vertices_local, triangles, fixed=fixed)  # offline budgets
        verts, ctrl = self.rest_vertices_local, controls(0.0)
        for step in range(1, STRAIGHTEN_STEPS + 1):
            c = controls(step / STRAIGHTEN_STEPS)
            mls = MLSDeformer(verts, ctrl, kind=self.deform_kind, alpha=self._alpha)
            verts, _ = guard.fix(mls.deform(c), inplace=True)
            ctrl = c
        self._explicit_mls = MLSDeformer(verts, ctrl, kind=self.deform_kind, alpha=self._alpha)
        self._checker = FoldGuard(verts, triangles, fixed=np.flatnonzero(self._explicit_mls.snapped))
        self.guard = self._checker
        self.straightened = True

    def _local_parts_from(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """:meth:`_local_parts` for segment angles ``a`` as :meth:`segment_angles` gives them."""
        body = self._body_local(np.zeros(3), a)
        jun = self._junction_mls.deform(body)
        u, lo = self.u_num, self.l_num
        return body, jun, float(a[u + lo + 2] + REF_L), float(a[u + lo + 3] + REF_R)

    def set_init_len(self, init_len: float) -> None:
        """Eq. 11 for another first tracking frame: only ``scale_k`` depends on ``init_len``
        (the MLS weights and the fold check depend on the rest pose alone), so the live
        loop builds the retargeter before the first frame and sets this when it comes."""
        if not (isinstance(init_len, int | float) and np.isfinite(init_len) and init_len > 0):
            raise RetargetError(f"init_len: expected a positive length in pixels, got {init_len!r}")
        self.init_len = float(init_len)
        self.scale_k = float(self._skeleton.body_len) / self.init_len  # Eq. 11

    # -- parameters → local control points ------------------------------------------------

    def check_pose(self, pose: FishPose, *, where: str = "pose") -> None:
        """Raise :class:`MotionModelMismatchError` if ``pose`` is sampled unlike the model."""
        if pose.u_num != self.u_num or pose.l_num != self.l_num:
            raise MotionModelMismatchError(
                f"{where}: captured with u_num={pose.u_num}, l_num={pose.l_num} but the model's "
                f"rest pose has u_num={self.u_num}, l_num={self.l_num}; capture again or rebuild "
                "the model with the same numbers"
            )

    def set_reference(self, pose: FishPose) -> None:
        """``angles='relative'``: measure the captured angles' change from ``pose``.

        Each model segment is then set to its rest angle plus (captured angle − the angle
        of the same segment in ``pose``), so ``pose`` itself gives the rest shape, turned
        and moved by the global transform (§V C) only.
        """
        self.check_pose(pose, where="reference")
        ref = pose_parameters(pose)[3:]
        self._angle_offset = wrap_angle(self.rest_angles - ref)

    def segment_angles(self, params: np.ndarray) -> np.ndarray:
        """The angles the model's segments are set to (local frame, before the fin limits).

        ``params[3:]`` (absolute, paper Alg. 2–3) or ``rest_angles + params[3:] −
        reference`` (``angles='relative'``).
        """
        a = params[3:]
        return a if self._angle_offset is None else a + self._angle_offset

    def _body_local(self, params: np.ndarray, a: np.ndarray | None = None) -> np.ndarray:
        """Alg. 2 lines 7–11: I.C in the local frame from bone lengths L and the angles."""
        u, lo = self.u_num, self.l_num
        if a is None:
            a = self.segment_angles(params)
        up_dir = a[:u] + REF_UP
        low_dir = a[u : u + lo] + REF_LOW
        up = np.cumsum(self._up_len[:, None] * np.stack([np.cos(up_dir), np.sin(up_dir)], 1), 0)
        low = np.cumsum(
            self._low_len[:, None] * np.stack([np.cos(low_dir), np.sin(low_dir)], 1), 0
        )  # lines 8–9: sequential construction from I.C.center = 0 (line 7)
        hd, td = a[u + lo] + REF_UP, a[u + lo + 1] + REF_LOW
        head = up[-1] + self._skeleton.head_len * np.array([np.cos(hd), np.sin(hd)])  # line 10
        tail = low[-1] + self._skeleton.tail_len * np.array([np.cos(td), np.sin(td)])  # line 11
        return np.vstack([np.zeros((1, 2)), up, low, head, tail])

    def local_controls(self, params: np.ndarray, *, clamp: bool | None = None) -> np.ndarray:
        """E.C in the local frame (Alg. 2, then Alg. 3 lines 1–6), ``(C, 2)`` model units.

        ``clamp``: apply the fin limits (:meth:`_limit_fin`); default: only with
        ``fin_clamp="always"`` (with ``"on_fold"`` :meth:`solve` decides per frame).
        """
        body, jun, lf, rf = self._local_parts(params)
        if clamp is None:
            clamp = self.fin_clamp == "always"
        if clamp:
            lf, _ = self._limit_fin(lf, jun[0], jun[2], 0)
            rf, _ = self._limit_fin(rf, jun[1], jun[3], 1)
        return self._assemble(body, jun, lf, rf)

    def _local_parts(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Body control points I.C, deformed junctions and the two requested fin angles."""
        a = self.segment_angles(params)
        body = self._body_local(params, a)
        jun = self._junction_mls.deform(body)  # Alg. 2, line 12: deformed junctions of I.V
        u, lo = self.u_num, self.l_num
        lf, rf = a[u + lo + 2] + REF_L, a[u + lo + 3] + REF_R  # Alg. 3, lines 3–4
        return body, jun, float(lf), float(rf)

    def _assemble(self, body: np.ndarray, jun: np.ndarray, lf: float, rf: float) -> np.ndarray:
        sk = self._skeleton
        l_fin = jun[0] + sk.l_fin_len * np.array([np.cos(lf), np.sin(lf)])  # Alg. 3, line 5
        r_fin = jun[1] + sk.r_fin_len * np.array([np.cos(rf), np.sin(rf)])  # line 6
        return np.vstack([body, jun, l_fin, r_fin])  # lines 1–2: body from I.C, jun from I.V

    def _limit_fin(
        self, angle: float, jun_t: np.ndarray, jun_b: np.ndarray, side: int
    ) -> tuple[float, bool]:
        """Keep a fin bone out of the body: its angle from its base chord within limits.

        The base chord runs from the fin's front junction to its rear one (deformed by the
        body, Alg. 2 line 12). A fin bone turned across that line lies on the body and
        the mesh must fold at the fin's base; ``fin_margin`` keeps it that far off the
        chord on both ends (the rest angle is always allowed). Returns ``(angle, held)``.
        """
        if self._fin_lim is None:
            return angle, False
        sign, lo, hi = self._fin_lim[side]
        c = float(np.arctan2(jun_b[1] - jun_t[1], jun_b[0] - jun_t[0]))
        b = sign * float(wrap_angle(np.array(angle - c)))  # > 0: outside the body
        if lo <= b <= hi:
            return angle, False
        below = (lo - b) % (2 * np.pi)
        above = (b - hi) % (2 * np.pi)
        return c + sign * (lo if below <= above else hi), True

    def world_transform(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """§V C: rotation (rest forward → M.m_dir) and translation k·M.center (Eq. 11).

        Returns ``(R (2, 2), t (2,))`` with ``world = local @ R.T + t``.
        """
        return rotation(float(params[2])), self.scale_k * params[:2]  # Eq. 11

    def world_controls(self, params: np.ndarray) -> np.ndarray:
        """E.C in world units, ``(C, 2)``: source px × ``scale_k``, x right, y down."""
        r, t = self.world_transform(params)
        return self.local_controls(params) @ r.T + t

    def _override_index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise RetargetError(
                f"overrides: unknown control point {name!r}; expected one of "
                f"center, head, tail, l_fin, r_fin, jun_*, up_axis[0..{self.u_num - 1}], "
                f"low_axis[0..{self.l_num - 1}]"
            ) from None

    def solve(
        self, params: np.ndarray, *, overrides: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Deform E from motion parameters; ``(vertices (V, 2|3), controls (C, 2))``, world.

        With ``fin_clamp="on_fold"`` (default) the captured fin angles are used exactly;
        only when the result keeps a folded triangle after :class:`FoldGuard` is the frame
        solved again with the fin limits, and that result is kept if it folds less
        (:attr:`fin_clamped_frames`, :attr:`fin_clamp_max_deg` record it).
        """
        body, jun, lf, rf = self._local_parts(params)
        r, t = self.world_transform(params)
        always = self.fin_clamp == "always"
        lf0, rf0 = lf, rf
        held = 0
        if always:
            lf, hl = self._limit_fin(lf, jun[0], jun[2], 0)
            rf, hr = self._limit_fin(rf, jun[1], jun[3], 1)
            held = int(hl) + int(hr)
        targets = self._apply_overrides(self._assemble(body, jun, lf, rf) @ r.T + t, overrides)
        # MLS commutes with rigid motions of the targets, so deforming the local rest pose
        # straight onto world targets is Alg. 3 line 7 followed by §V C in one product.
        if self._z is not None:  # 3D: x, y from MLS written next to the kept z
            verts = np.empty((len(self._z), 3))
            verts[:, 2] = self._z
            self.fin_limited += held
            return self._explicit_mls.deform(targets, out=verts), targets
        xy, left = self._deform_checked(targets)
        if left and not always and self._fin_lim is not None:
            # Alg. 3 with the captured fin angles folds here: try the fin limits instead.
            lf, hl = self._limit_fin(lf0, jun[0], jun[2], 0)
            rf, hr = self._limit_fin(rf0, jun[1], jun[3], 1)
            if hl or hr:
                t2 = self._apply_overrides(self._assemble(body, jun, lf, rf) @ r.T + t, overrides)
                xy2, left2 = self._deform_checked(t2)
                if left2 < left:
                    xy, targets, held, left = xy2, t2, int(hl) + int(hr), left2
                    self.fin_clamped_frames += 1
                    dev = max(abs(float(wrap_angle(np.array(lf - lf0)))), abs(float(wrap_angle(np.array(rf - rf0)))))
                    self.fin_clamp_max_deg = max(self.fin_clamp_max_deg, float(np.rad2deg(dev)))
        self.fin_limited += held
        if left:
            self.frames_folded += 1
        return xy, targets

    def _apply_overrides(self, targets: np.ndarray, overrides: Mapping[str, Any] | None) -> np.ndarray:
        if overrides:
            for name, value in overrides.items():
                p = np.asarray(value, dtype=np.float64)
                if p.shape != (2,) or not np.all(np.isfinite(p)):
                    raise RetargetError(f"overrides[{name!r}]: expected a finite (x, y) pair, got {value!r}")
                targets[self._override_index(name)] = p
        return targets

    def _deform_checked(self, targets: np.ndarray) -> tuple[np.ndarray, int]:
        """2D: the final MLS, then FoldGuard; ``(vertices, folded triangles left)``."""
        xy = self._explicit_mls.deform(targets)
        if self.guard is not None:
            xy, n_bad = self.guard.fix(xy, inplace=True)
            if n_bad:
                self.folds_found += n_bad
                self.frames_untangled += 1
            return xy, self.guard.last_left
        return xy, (self._checker.count(xy) if self._checker is not None else 0)

    def controls_dict(self, controls: np.ndarray) -> dict[str, np.ndarray]:
        """``(C, 2)`` control array → ``{name: (2,)}`` in motion-file names."""
        return {n: controls[i].copy() for i, n in enumerate(self.names)}

    def retarget_pose(
        self, pose: FishPose, *, overrides: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Retarget one captured pose (Alg. 2, Alg. 3, §V C).

        Parameters
        ----------
        pose : FishPose
            Captured pose in source pixels; its u_num/l_num must match the model's.
        overrides : dict of str to (2,) float, optional
            World-space targets for named control points (``'l_fin'``, ``'up_axis[2]'`` …),
            applied to E.C before the final MLS (interactive editing).

        Returns
        -------
        vertices : (V, 2) or (V, 3) float64
            World positions of E.V (3D models keep their z, toward the viewer).
        controls : dict of str to (2,) float64
            World positions of E.C, motion-file names (see :func:`control_names`).
        """
        self.check_pose(pose)
        verts, ctrl = self.solve(pose_parameters(pose), overrides=overrides)
        return verts, self.controls_dict(ctrl)


def kalman_noise(
    pose0: FishPose, init_len: float, params: smoothing.KalmanParams | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Process / measurement noise of the Kalman filter on the motion parameters (§V C).

    From the segment lengths of the first tracking frame's pose (source px) and Eq. 11's
    ``init_len``; :func:`retarget_motion` and the live loop both use it.
    """
    sk0 = compute_skeleton(pose0)
    seg = np.r_[sk0.up_len, sk0.low_len, sk0.head_len, sk0.tail_len, sk0.l_fin_len, sk0.r_fin_len]
    return smoothing.kalman_noise(seg, init_len, params)  # parameter order


def first_tracked_pose(motion: Motion, first_frame: int | None) -> FishPose:
    """Eq. 11's first tracking frame: frame ``first_frame`` (it must be tracked), else the
    first tracked frame; its pose is also ``angles='relative'``'s reference."""
    if first_frame is None:
        return motion.tracked_frames[0].pose  # type: ignore[return-value]
    for f in motion.frames:
        if f.index == first_frame:
            if f.pose is None:
                raise RetargetError(
                    f"first_frame: frame {first_frame} has no tracked fish; pick a tracked frame"
                )
            return f.pose
    lo, hi = motion.frames[0].index, motion.frames[-1].index
    raise RetargetError(f"first_frame: expected a frame index in {lo}..{hi}, got {first_frame}")


def retarget_motion(
    motion: Motion,
    model: TargetModel,
    params: RetargetParams | None = None,
    *,
    edits: Sequence[Any] | None = None,
    progress: bool = True,
    **options: object,
) -> Animation:
    """Retarget a whole captured motion onto a model (paper §V, Alg. 2–3, Eq. 11).

    Parameters
    ----------
    motion : Motion
        Captured motion (source px); untracked frames are allowed.
    model : TargetModel
        The target; its rest pose must have the motion's u_num and l_num.
    params : RetargetParams, optional
        Every option (interpolated frames, smoothing, MLS variant, Eq. 11's first frame,
        angles, fin limits, fold guard, …; :class:`~fishmocap.retarget.params.RetargetParams`);
        default ``RetargetParams()``. ``upright`` is for rendered outputs
        (:func:`fishmocap.workflows.retarget_to_file`) and is not used here.
    edits : sequence of :class:`~fishmocap.retarget.edits.PoseEdit` (or their dicts), optional
        User edits, applied as described in :mod:`fishmocap.retarget.edits`.
    progress : bool
        Show a tqdm progress bar.
    **options
        Shorthand for ``params.replace(**options)``: ``retarget_motion(m, model, interp=0)``.

    Returns
    -------
    Animation
        ``(len(frames) - 1) * (interp + 1) + 1`` output frames at ``fps * (interp + 1)``.

    Raises
    ------
    NoFishError
        The motion has no tracked frame.
    MotionModelMismatchError
        A pose's u_num/l_num differ from the model's rest pose.
    RetargetError
        A bad option, ``first_frame`` or edit.
    """
    p = params or RetargetParams()
    if options:
        p = p.replace(**options)
    if not motion.frames or not motion.tracked_frames:
        raise NoFishError(
            f"motion: no tracked frame ({len(motion.tracked_frames)} of {len(motion.frames)} "
            "frames has a pose); nothing to retarget"
        )
    if p.angles == "auto":
        # late: a real cycle (distortion.pick_angles probes by calling retarget_motion)
        from .distortion import pick_angles

        p = p.replace(angles=pick_angles(motion, model, deform=p.deform)[0])
    edit_list = edits_mod.coerce_edits(edits or [])
    motion = edits_mod.apply_capture_edits(motion, edit_list)
    pose0 = first_tracked_pose(motion, p.first_frame)
    init_len = compute_skeleton(pose0).body_len  # Eq. 11
    if progress:  # before the bar: a first run says it compiles (MLS, the fold check)
        warm_up(deform=p.deform)
    rt = Retargeter.from_params(model, p, init_len=init_len, reference=pose0)
    for f in motion.tracked_frames:
        rt.check_pose(f.pose, where=f"motion frame {f.index}")  # type: ignore[arg-type]

    tracked = np.array([f.pose is not None for f in motion.frames])
    params_src = _source_parameters(motion, rt, p, pose0, init_len)
    # §V C: interpolated frames between consecutive video frames. Interpolating the motion
    # parameters (not the retargeted points) keeps every bone length exact.
    out_params, pos = smoothing.interpolate_frames(params_src, p.interp)
    src_index = np.array([f.index for f in motion.frames], dtype=np.float64)
    rows = np.arange(len(motion.frames), dtype=np.float64)
    out_index = np.interp(pos, rows, src_index)
    lo = np.floor(pos + 1e-9).astype(np.int64)
    hi = np.minimum(np.ceil(pos - 1e-9).astype(np.int64), len(motion.frames) - 1)

    keys = _model_edit_keys(rt, [e for e in edit_list if e.space == "model"], params_src, src_index)
    n_out = len(out_params)
    verts = np.empty((n_out, model.n_vertices, 3 if model.is_3d else 2), dtype=np.float32)
    ctrls = np.empty((n_out, len(rt.names), 2))
    for j in tqdm(range(n_out), desc="retarget", unit="frame", disable=not progress):
        overrides = _model_overrides(rt, keys, out_params[j], out_index[j]) if keys else None
        verts[j], ctrls[j] = rt.solve(out_params[j], overrides=overrides)
    fps = float(motion.source.fps)
    return Animation(
        fps=fps * (p.interp + 1),
        times=np.interp(pos, rows, np.array([f.time for f in motion.frames], dtype=np.float64)),
        source_index=out_index,
        vertices=verts,
        controls={n: ctrls[:, i].copy() for i, n in enumerate(rt.names)},
        tracked=tracked[lo] & tracked[hi],
        world_size=(motion.source.width * rt.scale_k, motion.source.height * rt.scale_k),
        scale_k=rt.scale_k,
        meta=_animation_meta(rt, p, init_len=init_len, n_edits=len(edit_list)),
    )


def _source_parameters(
    motion: Motion, rt: Retargeter, p: RetargetParams, pose0: FishPose, init_len: float
) -> np.ndarray:
    """Motion parameters per source frame ``(N, P)``: untracked frames bridged (or held),
    smoothed (§V C); angles unwrapped through time, so that interpolation and filtering
    never cross the ±π seam."""
    tracked = np.array([f.pose is not None for f in motion.frames])
    params = np.zeros((len(motion.frames), param_size(rt.u_num, rt.l_num)))
    for i, f in enumerate(motion.frames):
        if f.pose is not None:
            params[i] = pose_parameters(f.pose)
    params[tracked, 2:] = np.unwrap(params[tracked, 2:], axis=0)
    params = smoothing.bridge_untracked(params, tracked, max_gap=p.max_gap)
    if p.smooth == "none":
        return params
    proc, meas = kalman_noise(pose0, init_len, p.kalman)
    return smoothing.kalman_smooth(  # §V C: Kalman filters on each frame's parameters
        params,
        dt=1.0 / float(motion.source.fps),
        process_noise=proc,
        measurement_noise=meas,
        backward=(p.smooth == "rts"),
    )


def _animation_meta(rt: Retargeter, p: RetargetParams, *, init_len: float, n_edits: int) -> dict[str, Any]:
    """``Animation.meta``: the options and what the retargeter counted."""
    return {
        "deform": p.deform,
        "implicit_deform": rt.implicit_kind,
        "interp": p.interp,
        "smooth": p.smooth,
        "init_len": init_len,
        "first_frame": p.first_frame,
        "max_gap": p.max_gap,
        "n_edits": n_edits,
        "notes": list(rt.notes),
        "alpha": p.alpha,
        "fin_margin": p.fin_margin,
        "fin_limit": p.fin_limit,
        "angles": p.angles,
        "fin_clamp": p.fin_clamp,
        # fin angles held at a limit (2 per output frame), frames where "on_fold" used
        # the limits (and the largest fin-angle change there, degrees), frames untangled
        "fin_limited": int(rt.fin_limited),
        "fin_clamped_frames": int(rt.fin_clamped_frames),
        "fin_clamp_max_deg": float(rt.fin_clamp_max_deg),
        "frames_folded": int(rt.frames_folded),
        "frames_untangled": int(rt.frames_untangled),
        "folds_untangled": int(rt.folds_found),
    }


def _model_edit_keys(
    rt: Retargeter, model_edits: list[Any], params: np.ndarray, src_index: np.ndarray
) -> list[tuple[Any, np.ndarray]]:
    """Each model-space edit with its offset in the fish's local frame at its key frame."""
    keys = []
    seg = np.arange(len(src_index), dtype=np.float64)
    for e in model_edits:
        if not src_index[0] <= e.frame <= src_index[-1]:
            raise RetargetError(
                f"edits: key frame {e.frame} is outside the motion's frames "
                f"{int(src_index[0])}..{int(src_index[-1])}"
            )
        rt._override_index(e.point)
        x = np.interp(e.frame, src_index, seg)
        p = np.array([np.interp(x, seg, params[:, k]) for k in range(params.shape[1])])
        r, _ = rt.world_transform(p)
        base = rt.world_controls(p)[rt._override_index(e.point)]
        keys.append((e, (np.asarray(e.target) - base) @ r))  # world offset → local frame
    return keys


def _model_overrides(
    rt: Retargeter, keys: list[tuple[Any, np.ndarray]], params: np.ndarray, index: float
) -> dict[str, np.ndarray] | None:
    """World-space overrides at one output frame: base point + blended, rotated offsets."""
    offsets: dict[str, np.ndarray] = {}
    for e, d_local in keys:
        w = edits_mod.edit_weight(e, index)
        if w > 0.0:
            offsets[e.point] = offsets.get(e.point, 0.0) + w * d_local
    if not offsets:
        return None
    r, _ = rt.world_transform(params)
    base = rt.world_controls(params)
    return {n: base[rt._override_index(n)] + d @ r.T for n, d in offsets.items()}
