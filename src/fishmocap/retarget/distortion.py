"""How much a retargeted character's picture is distorted: per-triangle area and angle change.

Against the rest mesh, on every output frame: the area ratio world / rest of each
triangle (signed; ≤ 0 is a folded, turned-over triangle) and the largest change of its
three angles. :func:`distortion_report` summarises them over the clip; ``fishmocap
retarget`` prints it. For 3D models the (x, y) projection of the triangles facing the top
view (projected area ≥ half their own at rest) is measured: what the top view shows.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..animation import Animation
from ..model import TargetModel
from ..motion import Motion, MotionFrame
from .params import ANGLE_MODES  # in the order pick_angles prefers on a tie (Alg. 2-3 first)
from .twolevel import retarget_motion

__all__ = ["Distortion", "distortion_report", "pick_angles", "triangle_changes"]



@dataclass(frozen=True)
class Distortion:
    """Summary over every triangle of every output frame.

    Attributes
    ----------
    median_area_change : float
        Median |area ratio − 1| (0.05: triangles typically grow or shrink by 5 %).
    p95_area_change : float
        Its 95th percentile.
    median_angle_change_deg : float
        Median over triangles and frames of the largest change of a triangle's angles.
    folded_triangles : int
        Triangle-frames turned over (signed area ratio ≤ 0), all frames together.
    folded_frames : int
        Output frames with at least one folded triangle.
    frames : int
        Output frames measured.
    """

    median_area_change: float
    p95_area_change: float
    median_angle_change_deg: float
    folded_triangles: int
    folded_frames: int
    frames: int

    def summary(self) -> str:
        return (
            f"shape: triangle area change median {100 * self.median_area_change:.1f} % "
            f"(p95 {100 * self.p95_area_change:.1f} %), angle change median "
            f"{self.median_angle_change_deg:.1f}°, {self.folded_triangles} folded triangle-frames "
            f"in {self.folded_frames} of {self.frames} frames"
        )


def _signed_area(p: np.ndarray, tris: np.ndarray) -> np.ndarray:
    a, b, c = p[..., tris[:, 0], :], p[..., tris[:, 1], :], p[..., tris[:, 2], :]
    return 0.5 * (
        (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
    )


def _angles(p: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """The three angles (radians) of each triangle: (..., T, 3)."""
    out = []
    for i in range(3):
        a = p[..., tris[:, i], :]
        b = p[..., tris[:, (i + 1) % 3], :]
        c = p[..., tris[:, (i + 2) % 3], :]
        u, v = b - a, c - a
        cos = np.einsum("...i,...i->...", u, v) / np.maximum(
            np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-300
        )
        out.append(np.arccos(np.clip(cos, -1.0, 1.0)))
    return np.stack(out, axis=-1)


def _measured(model: TargetModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The triangles measured (those with an area, and for 3D those facing the top view),
    their rest signed areas and rest angles."""
    tris = np.asarray(model.triangles, np.int64)
    rest = np.asarray(model.vertices, np.float64)[:, :2]
    a0 = _signed_area(rest, tris)
    ok = np.abs(a0) > 1e-9 * max(float(np.median(np.abs(a0))), 1e-300)
    if model.is_3d:
        # only triangles facing the top view (projected area ≥ half their own): those near
        # the silhouette turn over in projection as the body bends, without any fold
        v3 = np.asarray(model.vertices, np.float64)
        e1, e2 = v3[tris[:, 1]] - v3[tris[:, 0]], v3[tris[:, 2]] - v3[tris[:, 0]]
        ok &= np.abs(a0) >= 0.25 * np.linalg.norm(np.cross(e1, e2), axis=1)
    tris, a0 = tris[ok], a0[ok]
    return tris, a0, _angles(rest, tris)


def triangle_changes(
    model: TargetModel, anim: Animation, frames: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle of the given output frames: the signed area ratio world / rest, (F, T)
    (≤ 0: folded), and the largest change of its angles in degrees, (F, T)."""
    tris, a0, ang0 = _measured(model)
    sel = np.asarray(frames, np.int64)
    ratios, dang = [], []
    for f0 in range(0, len(sel), 64):
        p = anim.vertices[sel[f0 : f0 + 64], :, :2].astype(np.float64)
        ratios.append(_signed_area(p, tris) / a0)
        dang.append(np.abs(_angles(p, tris) - ang0).max(axis=-1))
    r = np.concatenate(ratios) if ratios else np.zeros((0, len(tris)))
    # a 3D model's frame is y up, the world's y down: the top view is a mirror image of it
    if r.size:
        r *= np.sign(np.median(r[0])) or 1.0
    d = np.concatenate(dang) if dang else np.zeros((0, len(tris)))
    return r, np.degrees(d)


def distortion_report(model: TargetModel, anim: Animation, *, max_frames: int = 200) -> Distortion:
    """Area and angle change of every triangle against the rest mesh (at most ``max_frames``
    evenly spread output frames are measured)."""
    n = anim.n_frames
    sel = np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int))
    r, d = triangle_changes(model, anim, sel)
    change = np.abs(r - 1.0)
    folded = r <= 0
    return Distortion(
        median_area_change=float(np.median(change)),
        p95_area_change=float(np.percentile(change, 95)),
        median_angle_change_deg=float(np.median(d)),
        folded_triangles=int(folded.sum()),
        folded_frames=int(folded.any(axis=1).sum()),
        frames=len(sel),
    )


def _probe_motion(motion: Motion, max_frames: int) -> Motion:
    """Every k-th frame of ``motion`` (at most ``max_frames``), renumbered as consecutive
    frames: the same poses, cheap to retarget."""
    k = max(1, -(-len(motion.frames) // max_frames))
    if k == 1:
        return motion
    frames = [
        MotionFrame(index=i, time=i * k / motion.source.fps, pose=f.pose, confidence=f.confidence)
        for i, f in enumerate(motion.frames[::k])
    ]
    return replace(motion, source=replace(motion.source, fps=motion.source.fps / k), frames=frames)


def pick_angles(
    motion: Motion, model: TargetModel, *, max_frames: int = 300, deform: str = "rigid"
) -> tuple[str, dict[str, Distortion]]:
    """The ``angles`` mode that distorts ``model`` least on ``motion``, and each mode's
    :class:`Distortion`.

    Both modes retarget (at most ``max_frames`` evenly spread source frames, no
    interpolation); the one with fewer folded triangle-frames wins, then the lower median
    area change (within 1 %: the first of :data:`ANGLE_MODES`). The probe retargets with
    ``deform`` and the other defaults (no edits: they name frames of the full motion).
    """
    probe = _probe_motion(motion, max_frames)
    reports = {
        mode: distortion_report(
            model,
            retarget_motion(probe, model, interp=0, progress=False, deform=deform, angles=mode),  # type: ignore[arg-type]
        )
        for mode in ANGLE_MODES
    }

    def key(mode: str) -> tuple[int, float]:
        r = reports[mode]
        return r.folded_triangles, round(r.median_area_change, 2)

    return min(ANGLE_MODES, key=key), reports
