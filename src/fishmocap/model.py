"""Data that crosses the target-model → retarget/render boundary.

Imports nothing from the rest of the package except :mod:`fishmocap.motion`.

Model coordinates
-----------------
* picture models: the picture's own pixels (x right, y down), ``uvs`` = (x/W, y/H);
* 3D models: the PCA-aligned frame of §V (centre at the origin, lying in the x–y plane,
  head toward +y, z up out of the x–y plane). ``vertices`` then has three columns and
  the 2D control points sit at z = 0.

Either way, deformation acts on ``vertices[:, :2]`` and keeps any z (as the paper does).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .motion import FishPose


@dataclass(frozen=True, eq=False)
class Skeleton:
    """The simplified curve skeleton L of Eq. 10, built by Alg. 1 (model units)."""

    head_len: float
    tail_len: float
    up_len: np.ndarray  # (u_num,) piecewise lengths centre → head along up_axis
    low_len: np.ndarray  # (l_num,) piecewise lengths centre → tail along low_axis
    l_fin_len: float
    r_fin_len: float
    body_len: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "head_len": float(self.head_len),
            "tail_len": float(self.tail_len),
            "up_len": [float(v) for v in self.up_len],
            "low_len": [float(v) for v in self.low_len],
            "l_fin_len": float(self.l_fin_len),
            "r_fin_len": float(self.r_fin_len),
            "body_len": float(self.body_len),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Skeleton:
        return cls(
            head_len=float(d["head_len"]),
            tail_len=float(d["tail_len"]),
            up_len=np.asarray(d["up_len"], dtype=np.float64),
            low_len=np.asarray(d["low_len"], dtype=np.float64),
            l_fin_len=float(d["l_fin_len"]),
            r_fin_len=float(d["r_fin_len"]),
            body_len=float(d["body_len"]),
        )


def compute_skeleton(rest: FishPose) -> Skeleton:
    """Alg. 1: bone lengths of the explicit model's rest-pose control points."""
    up = np.vstack([rest.center, rest.up_axis])
    low = np.vstack([rest.center, rest.low_axis])
    up_len = np.linalg.norm(np.diff(up, axis=0), axis=1)  # Alg. 1, line 2
    low_len = np.linalg.norm(np.diff(low, axis=0), axis=1)
    head_len = float(np.linalg.norm(rest.head - rest.up_axis[-1]))  # line 1
    tail_len = float(np.linalg.norm(rest.tail - rest.low_axis[-1]))
    l_fin_len = float(np.linalg.norm(rest.l_fin - rest.jun_tl))  # line 3
    r_fin_len = float(np.linalg.norm(rest.r_fin - rest.jun_tr))
    body_len = float(up_len.sum() + low_len.sum() + head_len + tail_len)  # line 4
    return Skeleton(head_len, tail_len, up_len, low_len, l_fin_len, r_fin_len, body_len)


@dataclass(frozen=True, eq=False)
class TargetModel:
    """A character to animate: mesh, texture, named rest-pose control points, skeleton L.

    Attributes
    ----------
    kind : "picture" or "mesh3d"
    vertices : (V, 2) or (V, 3) float64
        Explicit-model vertices E.V in model coordinates (see module doc).
    triangles : (T, 3) int32
        Counter-clockwise in the x-right/y-up sense is *not* guaranteed; renderers cull nothing.
    uvs : (V, 2) float32 or None
        Texture coordinates, (0, 0) at the texture's top-left, v growing downward.
    texture : (H, W, 4) uint8 RGBA or None
    colors : (V, 4) uint8 or None
        Per-vertex colours for 3D meshes without a texture.
    rest : FishPose
        The control points E.C at rest, in model coordinates (z = 0 for 3D).
    skeleton : Skeleton
        L, from :func:`compute_skeleton` (Alg. 1).
    manual_points : tuple of str
        Names of control points the user set by hand (``--points``).
    source : str
        The input file the model was built from.
    meta : dict
        Anything else worth keeping (e.g. downscale factor, 3D material, PCA transform).
    """

    kind: Literal["picture", "mesh3d"]
    vertices: np.ndarray
    triangles: np.ndarray
    rest: FishPose
    skeleton: Skeleton
    uvs: np.ndarray | None = None
    texture: np.ndarray | None = None
    colors: np.ndarray | None = None
    manual_points: tuple[str, ...] = ()
    source: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        t = np.asarray(self.triangles)
        if v.ndim != 2 or v.shape[1] not in (2, 3) or len(v) < 3:
            raise ValueError(f"vertices: expected (V, 2) or (V, 3), got {v.shape}")
        if t.ndim != 2 or t.shape[1] != 3 or len(t) < 1:
            raise ValueError(f"triangles: expected (T, 3), got {t.shape}")
        if t.min() < 0 or t.max() >= len(v):
            raise ValueError("triangles: index out of range of vertices")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "triangles", t.astype(np.int32))
        if self.uvs is not None:
            uv = np.asarray(self.uvs, dtype=np.float32)
            if uv.shape != (len(v), 2):
                raise ValueError(f"uvs: expected ({len(v)}, 2), got {uv.shape}")
            object.__setattr__(self, "uvs", uv)
        if self.kind not in ("picture", "mesh3d"):
            raise ValueError(f"kind: expected 'picture' or 'mesh3d', got {self.kind!r}")

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def is_3d(self) -> bool:
        return self.vertices.shape[1] == 3
