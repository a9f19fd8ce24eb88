"""Analytic fixtures for the retargeting tests and benchmark: fish-shaped meshes and swims.

Canonical fish frame: centre at the origin, head toward +x, image orientation (y down),
so the fish's left side is -y (``left = (m.y, -m.x)``).
"""

from __future__ import annotations

import numpy as np
import triangle

from fishmocap.model import TargetModel, compute_skeleton
from fishmocap.motion import FishPose, Motion, MotionFrame, SourceInfo

FIN_PHI = np.deg2rad(100.0)  # fin tip direction from the centre, off the head direction
FIN_HALF = np.deg2rad(9.0)  # angular half-width of a fin bump


def _radius(phi: np.ndarray, a: float, b: float, fin: float) -> np.ndarray:
    ell = a * b / np.sqrt((b * np.cos(phi)) ** 2 + (a * np.sin(phi)) ** 2)
    bump = np.zeros_like(phi)
    for c in (FIN_PHI, -FIN_PHI):
        d = np.abs((phi - c + np.pi) % (2 * np.pi) - np.pi)
        bump += fin * 0.5 * (1 + np.cos(np.pi * np.minimum(d / FIN_HALF, 1.0)))  # a fin
    return ell + bump


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def canonical_rest(
    a: float = 100.0, b: float = 28.0, fin: float = 30.0, *, u_num: int = 3, l_num: int = 15
) -> dict[str, np.ndarray]:
    """Control points of the star-shaped fish in the canonical frame."""

    def on(phi: float) -> np.ndarray:
        return _radius(np.array([phi]), a, b, fin)[0] * np.array([np.cos(phi), np.sin(phi)])

    up = np.stack([a * np.arange(1, u_num + 1) / (u_num + 1), np.zeros(u_num)], 1)
    low = np.stack([-a * np.arange(1, l_num + 1) / (l_num + 1), np.zeros(l_num)], 1)
    return {
        "center": np.zeros(2),
        "m_dir": np.array([1.0, 0.0]),
        "head": np.array([a, 0.0]),
        "tail": np.array([-a, 0.0]),
        "l_fin": on(-FIN_PHI),
        "r_fin": on(FIN_PHI),
        "jun_tl": on(-FIN_PHI + FIN_HALF),  # nearer the head
        "jun_bl": on(-FIN_PHI - FIN_HALF),
        "jun_tr": on(FIN_PHI - FIN_HALF),
        "jun_br": on(FIN_PHI + FIN_HALF),
        "up_axis": up,
        "low_axis": low,
    }


def fish_model(
    *,
    n_vertices: int = 600,
    kind: str = "picture",
    rest_angle: float = 0.7,
    offset: tuple[float, float] = (420.0, 310.0),
    u_num: int = 3,
    l_num: int = 15,
    a: float = 100.0,
) -> TargetModel:
    """A triangulated fish (CDT, ref. [24]) with about ``n_vertices`` vertices.

    ``picture``: picture pixels, the canonical fish rotated by ``rest_angle`` and moved
    to ``offset``. ``mesh3d``: §V's frame (head toward +y, y up, z out of the plane), with
    a dome-shaped z.
    """
    b, fin = 0.28 * a, 0.3 * a
    # Outline: evenly spread angles plus the fin tips and junction angles exactly.
    k = int(np.clip(4 * np.sqrt(n_vertices), 48, 400))
    phi = np.linspace(-np.pi, np.pi, k, endpoint=False)
    special = [0.0] + [s * (FIN_PHI + d) for s in (1, -1) for d in (0.0, FIN_HALF, -FIN_HALF)]
    phi = phi[np.min(np.abs(phi[:, None] - np.array(special)[None]), axis=1) > 0.3 * np.pi / k]
    phi = np.sort(np.r_[phi, special])
    outline = _radius(phi, a, b, fin)[:, None] * np.stack([np.cos(phi), np.sin(phi)], 1)
    seg = np.stack([np.arange(len(phi)), (np.arange(len(phi)) + 1) % len(phi)], 1)
    area = np.pi * a * b
    max_area = 0.8 * area / max(n_vertices - len(phi), 10)
    tri = triangle.triangulate({"vertices": outline, "segments": seg}, f"pq28a{max_area:.6f}")
    verts, tris = tri["vertices"], tri["triangles"]
    rest = canonical_rest(a, b, fin, u_num=u_num, l_num=l_num)
    contour = outline
    if kind == "picture":
        m = np.hstack([_rot(rest_angle), np.array(offset)[:, None]])
        pose = FishPose(**rest, contour=contour).transformed(m)
        v = verts @ _rot(rest_angle).T + offset
        return TargetModel(
            kind="picture",
            vertices=v,
            triangles=tris,
            rest=pose,
            skeleton=compute_skeleton(pose),
            uvs=(v - v.min(0)) / np.ptp(v, axis=0),
        )
    # mesh3d: head +x (image) → head -y (image) → flip y → head +y (model, y up)
    to_model = np.array([[1.0, 0.0], [0.0, -1.0]]) @ _rot(-np.pi / 2)
    pose = FishPose(**rest, contour=contour).transformed(np.hstack([to_model, np.zeros((2, 1))]))
    xy = verts @ to_model.T
    z = 0.25 * b * np.clip(1 - (verts[:, 0] / a) ** 2 - (verts[:, 1] / (b + fin)) ** 2, 0, None)
    return TargetModel(
        kind="mesh3d",
        vertices=np.column_stack([xy, z]),
        triangles=tris,
        rest=pose,
        skeleton=compute_skeleton(pose),
    )


def swim_pose(
    t: float,
    *,
    length: float = 60.0,
    center: tuple[float, float] = (320.0, 240.0),
    heading: float = 0.3,
    amp: float = 0.12,
    freq: float = 2.0,
    fin_amp: float = 0.35,
    u_num: int = 3,
    l_num: int = 15,
    rng: np.random.Generator | None = None,
    jitter: float = 0.0,
) -> FishPose:
    """A captured pose of a swimming fish: travelling wave along the medial axis (source px).

    The lateral displacement is ``amp·L·(0.2 + (-s/L)²)·sin(2π(s/L·0.9 - freq·t))`` for
    arclength position s (head +L/2, tail -L/2); the pectoral fins swing by ±fin_amp rad.
    """
    half = length / 2

    def axis(s: np.ndarray) -> np.ndarray:
        x = np.asarray(s, dtype=np.float64)
        env = amp * length * (0.15 + np.clip(-x / length, 0, None) ** 2 * 3)
        y = env * np.sin(2 * np.pi * (x / length * 0.9 - freq * t))
        return np.stack([x, y], -1)

    up = axis(half * np.arange(1, u_num + 1) / (u_num + 1))
    low = axis(-half * np.arange(1, l_num + 1) / (l_num + 1))
    c0 = axis(np.array([0.0]))[0]
    head, tail = axis(np.array([half]))[0], axis(np.array([-half]))[0]
    jx = 0.25 * half
    w = 0.14 * length
    jt, jb = axis(np.array([jx]))[0], axis(np.array([jx - 0.1 * length]))[0]
    jun_tl, jun_tr = jt + [0, -w], jt + [0, w]
    jun_bl, jun_br = jb + [0, -w], jb + [0, w]
    fl = 0.18 * length
    ang = fin_amp * np.sin(2 * np.pi * freq * t * 1.3)
    l_fin = jun_tl + fl * np.array([np.cos(-2.0 + ang), np.sin(-2.0 + ang)])
    r_fin = jun_tr + fl * np.array([np.cos(2.0 + 0.7 * ang), np.sin(2.0 + 0.7 * ang)])
    side = np.linspace(-half, half, 20)
    ax = axis(side)
    contour = np.vstack([ax + [0, -w], ax[::-1] + [0, w]])
    pts = {
        "center": c0,
        "head": head,
        "tail": tail,
        "l_fin": l_fin,
        "r_fin": r_fin,
        "jun_tl": jun_tl,
        "jun_tr": jun_tr,
        "jun_bl": jun_bl,
        "jun_br": jun_br,
        "up_axis": up,
        "low_axis": low,
        "contour": contour,
    }
    if rng is not None and jitter > 0:
        pts = {k: v + rng.normal(scale=jitter, size=np.shape(v)) for k, v in pts.items()}
    m = np.hstack([_rot(heading), np.array(center)[:, None]])
    # Place the local origin at the centre so that `center` lands on `center`.
    pose = FishPose(m_dir=[1.0, 0.0], **{k: np.asarray(v) - c0 for k, v in pts.items()})
    return pose.transformed(m)


def swim_motion(
    n: int = 40,
    *,
    fps: float = 30.0,
    velocity: tuple[float, float] = (2.0, 0.5),
    turn: float = 0.01,
    untracked: tuple[int, ...] = (),
    rng: np.random.Generator | None = None,
    jitter: float = 0.0,
    start: tuple[float, float] = (200.0, 200.0),
    **kw: float,
) -> Motion:
    """``n`` frames of :func:`swim_pose` moving at ``velocity`` px/frame and turning."""
    frames = []
    for i in range(n):
        c = (start[0] + velocity[0] * i, start[1] + velocity[1] * i)
        pose = None
        if i not in untracked:
            pose = swim_pose(i / fps, center=c, heading=0.3 + turn * i, rng=rng, jitter=jitter, **kw)
        frames.append(MotionFrame(index=i, time=i / fps, pose=pose))
    src = SourceInfo(path="synthetic", width=640, height=480, fps=fps, frame_count=n)
    return Motion(source=src, params={"u_num": 3, "l_num": 15}, frames=frames)


def signed_areas(v: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Signed area of each triangle, ``(T,)``, of 2D vertices ``v``."""
    a, b, c = v[tris[:, 0], :2], v[tris[:, 1], :2], v[tris[:, 2], :2]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
