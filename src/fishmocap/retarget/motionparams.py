"""Motion parameters: a captured pose M as centre, heading and segment angles (paper §V).

A pose is reduced to the centre, the heading (angle of ``M.m_dir``) and the angle of every
segment the retargeting uses, measured relative to the heading (local motion, §I;
Alg. 2 lines 1–6, Alg. 3 lines 3–4). :mod:`~fishmocap.retarget.twolevel` rebuilds the
model from them with its own bone lengths; :mod:`~fishmocap.retarget.smoothing`
interpolates and filters them.
"""

from __future__ import annotations

import numpy as np

from ..geometry import direction_angle, wrap_angle
from ..motion import FIN_NAMES, JUNCTION_NAMES, FishPose

__all__ = [
    "REF_L",
    "REF_LOW",
    "REF_R",
    "REF_UP",
    "control_names",
    "local_angles",
    "param_size",
    "pose_parameters",
]


# Reference directions (relative to the heading) the segment angles are measured from, so
# that a straight fish has all-zero parameters and no angle sits on the ±π seam:
# toward the head 0, toward the tail π, the left fin -π/2 (left = (m.y, -m.x)), right +π/2.
REF_UP, REF_LOW, REF_L, REF_R = 0.0, np.pi, -np.pi / 2, np.pi / 2


def control_names(u_num: int, l_num: int) -> tuple[str, ...]:
    """Names of E.C (Eq. 8) in the order the retargeter stores them (motion-file names)."""
    return (
        "center",
        *(f"up_axis[{i}]" for i in range(u_num)),
        *(f"low_axis[{i}]" for i in range(l_num)),
        "head",
        "tail",
        *JUNCTION_NAMES,
        *FIN_NAMES,
    )


def param_size(u_num: int, l_num: int) -> int:
    """Length of a motion-parameter vector: centre (2), heading, u + l + 4 segment angles."""
    return 3 + u_num + l_num + 4


def pose_parameters(pose: FishPose) -> np.ndarray:
    """The motion parameters of a captured pose M (Alg. 2 lines 1–6, Alg. 3 lines 3–4).

    Parameters
    ----------
    pose : FishPose
        Captured pose, source pixels.

    Returns
    -------
    (3 + u_num + l_num + 4,) float64
        ``[center_x, center_y, heading, up_angle[0..u-1], low_angle[0..l-1], head_angle,
        tail_angle, l_fin_angle, r_fin_angle]``: the centre in source px, the heading
        ``angle(M.m_dir)`` and each segment's angle in radians *relative to the heading*
        and to its reference direction (toward head 0, toward tail π, left fin -π/2,
        right fin +π/2), wrapped to [-π, π).
    """
    th = float(np.arctan2(pose.m_dir[1], pose.m_dir[0]))
    up_prev = np.vstack([pose.center, pose.up_axis[:-1]])  # Alg. 2, line 3
    low_prev = np.vstack([pose.center, pose.low_axis[:-1]])  # line 4
    up = direction_angle(pose.up_axis - up_prev) - REF_UP  # line 5
    low = direction_angle(pose.low_axis - low_prev) - REF_LOW  # line 6
    head = direction_angle(pose.head - pose.up_axis[-1]) - REF_UP  # line 1
    tail = direction_angle(pose.tail - pose.low_axis[-1]) - REF_LOW  # line 2
    lf = direction_angle(pose.l_fin - pose.jun_tl) - REF_L  # Alg. 3, line 3
    rf = direction_angle(pose.r_fin - pose.jun_tr) - REF_R  # line 4
    rel = np.concatenate([up, low, [head, tail, lf, rf]]) - th  # local motion (§I)
    return np.concatenate([pose.center, [th], wrap_angle(rel)])


def local_angles(c: np.ndarray, u_num: int, l_num: int) -> np.ndarray:
    """Segment angles of control points ``c`` (E.C order, local frame: heading 0), as
    :func:`pose_parameters` measures them (without the centre and heading)."""
    n = 1 + u_num + l_num
    centre, up, low = c[0], c[1 : 1 + u_num], c[1 + u_num : n]
    head, tail, jtl, jtr, lf, rf = c[n], c[n + 1], c[n + 2], c[n + 3], c[n + 6], c[n + 7]
    a_up = direction_angle(up - np.vstack([centre, up[:-1]])) - REF_UP
    a_low = direction_angle(low - np.vstack([centre, low[:-1]])) - REF_LOW
    rest = [
        direction_angle(head - up[-1]) - REF_UP,
        direction_angle(tail - low[-1]) - REF_LOW,
        direction_angle(lf - jtl) - REF_L,
        direction_angle(rf - jtr) - REF_R,
    ]
    return wrap_angle(np.concatenate([a_up, a_low, rest]))
