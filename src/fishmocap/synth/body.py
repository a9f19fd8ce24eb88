"""Geometry of the synthetic fish: an inextensible midline, its outline and fins, and
the exact ground-truth :class:`~fishmocap.motion.FishPose` of that geometry.

Local coordinates along the body are ``(s, n)``: ``s`` the arc length from the snout
(``s = 0``) to the tail (``s = BL``, the midpoint of the two caudal-fork tips), ``n`` the
signed offset along the fish's **left** normal. With the midline tangent ``T = dm/ds``
pointing toward the tail, the head direction is ``-T`` and the left normal is
``(-T_y, T_x)``, which equals the project's ``left = (m_dir.y, -m_dir.x)`` when ``m_dir``
is ``-T`` (image coordinates, x right, y down).

All coordinates are float64 pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..motion import L_NUM, U_NUM, FishPose

__all__ = [
    "FinState",
    "FishBody",
    "FishShape",
    "Midline",
    "polygon_moments",
    "truth_pose",
]


@dataclass(frozen=True)
class FishShape:
    """Proportions of the synthetic fish, as fractions of the body length ``BL``.

    Attributes
    ----------
    widest_at : float
        Arc-length fraction where the body is widest (the head is an ellipse up to it).
    half_width : float
        Half of the largest body width.
    peduncle_at : float
        Where the narrow caudal peduncle ends and the caudal fin begins.
    peduncle_half_width : float
        Half-width of the peduncle.
    fork_half_span : float
        Offset of each caudal-fork tip from the midline (the tips lie at ``s = BL``).
    notch_depth : float
        Depth of the fork's notch, measured back from ``s = BL`` along the midline.
    fin_front, fin_back : float
        Arc-length fractions of the pectoral fins' front and back attachment points.
    fin_length : float
        Distance from the middle of a pectoral fin's base to its tip.
    """

    widest_at: float = 0.25
    half_width: float = 0.092
    peduncle_at: float = 0.78
    peduncle_half_width: float = 0.024
    fork_half_span: float = 0.125
    notch_depth: float = 0.09
    fin_front: float = 0.205
    fin_back: float = 0.29
    fin_length: float = 0.15

    @classmethod
    def random(cls, rng: np.random.Generator) -> FishShape:
        """A fish with proportions jittered by a few per cent around the defaults."""
        d = cls()

        def j(v: float, rel: float = 0.06) -> float:
            return float(v * (1.0 + rel * rng.uniform(-1.0, 1.0)))

        return cls(
            widest_at=j(d.widest_at, 0.05),
            half_width=j(d.half_width),
            peduncle_at=j(d.peduncle_at, 0.02),
            peduncle_half_width=j(d.peduncle_half_width),
            fork_half_span=j(d.fork_half_span),
            notch_depth=j(d.notch_depth),
            fin_front=j(d.fin_front, 0.03),
            fin_back=j(d.fin_back, 0.03),
            fin_length=j(d.fin_length),
        )

    @classmethod
    def larva(cls, rng: np.random.Generator) -> FishShape:
        """A larval zebrafish's proportions: a wide head with the eyes, a thin tail
        (1–2 px wide at ~56 px BL), tiny pectoral fins, no caudal fork."""

        def j(v: float, rel: float = 0.05) -> float:
            return float(v * (1.0 + rel * rng.uniform(-1.0, 1.0)))

        return cls(
            widest_at=j(0.11),
            half_width=j(0.065),
            peduncle_at=0.97,
            peduncle_half_width=j(0.012),
            fork_half_span=0.014,
            notch_depth=0.01,
            fin_front=j(0.15, 0.03),
            fin_back=j(0.19, 0.03),
            fin_length=j(0.07),
        )

    def body_half_width(self, u: np.ndarray) -> np.ndarray:
        """Half-width of the body (head to peduncle, then the caudal lobes' outer edge).

        Parameters
        ----------
        u : (N,) float
            Arc-length fractions in ``[0, 1]``.

        Returns
        -------
        (N,) float
            Half-widths as fractions of ``BL``.
        """
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        um, up = self.widest_at, self.peduncle_at
        w_max, w_p, w_f = self.half_width, self.peduncle_half_width, self.fork_half_span
        out = np.empty_like(u)
        head = u <= um
        # Blunt rounded head: a quarter ellipse from the snout to the widest point.
        out[head] = w_max * np.sqrt(np.clip(1.0 - ((u[head] - um) / um) ** 2, 0.0, 1.0))
        body = (u > um) & (u <= up)
        r = (u[body] - um) / (up - um)
        out[body] = w_p + (w_max - w_p) * 0.5 * (1.0 + np.cos(np.pi * r**1.15))
        fin = u > up
        r = (u[fin] - up) / (1.0 - up)
        # Caudal lobes' outer edge: flares from the peduncle to the fork tips.
        out[fin] = w_p + (w_f - w_p) * r**1.1
        return out


@dataclass(frozen=True)
class Midline:
    """An inextensible midline: ``n`` straight segments of exactly ``ds`` pixels each.

    The tangent angle ``theta`` (of ``T = dm/ds``, toward the tail) is integrated from a
    curvature function, so the arc length is preserved exactly whatever the bending.

    Attributes
    ----------
    nodes : (n+1, 2) float
        Points from the snout (index 0) to the tail (index n), pixels.
    theta : (n+1,) float
        Tangent angle at the nodes, radians (image coordinates).
    ds : float
        Segment length, pixels.
    """

    nodes: np.ndarray
    theta: np.ndarray
    ds: float

    @classmethod
    def from_curvature(cls, kappa: np.ndarray, ds: float, *, origin: np.ndarray, theta0: float) -> Midline:
        """Integrate the curvature of each segment into a midline.

        Parameters
        ----------
        kappa : (n,) float
            Curvature at the segments' middles, 1/pixel (``dtheta/ds``).
        ds : float
            Segment length, pixels.
        origin : (2,) float
            Position of the snout.
        theta0 : float
            Tangent angle at the snout, radians.
        """
        kappa = np.asarray(kappa, dtype=np.float64)
        theta = theta0 + np.concatenate([[0.0], np.cumsum(kappa * ds)])
        seg = 0.5 * (theta[:-1] + theta[1:])
        steps = ds * np.stack([np.cos(seg), np.sin(seg)], axis=1)
        nodes = np.asarray(origin, dtype=np.float64) + np.vstack([[0.0, 0.0], np.cumsum(steps, 0)])
        return cls(nodes=nodes, theta=theta, ds=float(ds))

    @property
    def length(self) -> float:
        """Arc length of the midline polyline, pixels."""
        return float(np.sum(np.linalg.norm(np.diff(self.nodes, axis=0), axis=1)))

    def transformed(self, rot: float, offset: np.ndarray) -> Midline:
        """The midline rotated by ``rot`` radians about the origin, then shifted."""
        c, s = np.cos(rot), np.sin(rot)
        r = np.array([[c, -s], [s, c]])
        return Midline(nodes=self.nodes @ r.T + offset, theta=self.theta + rot, ds=self.ds)

    def _locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.nodes) - 1
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, n * self.ds)
        i = np.minimum((s / self.ds).astype(np.int64), n - 1)
        return i, s - i * self.ds

    def point(self, s: np.ndarray) -> np.ndarray:
        """Points on the polyline at arc lengths ``s`` (pixels from the snout), (N, 2)."""
        i, rest = self._locate(s)
        seg = self.nodes[i + 1] - self.nodes[i]
        return self.nodes[i] + seg * (rest / self.ds)[:, None]

    def tangent_angle(self, s: np.ndarray) -> np.ndarray:
        """Smooth tangent angle at arc lengths ``s`` (linear between nodes), radians."""
        i, rest = self._locate(s)
        return self.theta[i] + (self.theta[i + 1] - self.theta[i]) * rest / self.ds

    def frame(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points, unit tangents (toward the tail) and unit left normals at ``s``."""
        s = np.atleast_1d(np.asarray(s, dtype=np.float64))
        th = self.tangent_angle(s)
        t = np.stack([np.cos(th), np.sin(th)], axis=1)
        left = np.stack([-t[:, 1], t[:, 0]], axis=1)
        return self.point(s), t, left

    def offset(self, s: np.ndarray, n: np.ndarray) -> np.ndarray:
        """World points of local coordinates ``(s, n)`` (``n`` along the left normal)."""
        p, _, left = self.frame(s)
        return p + left * np.asarray(n, dtype=np.float64).reshape(-1, 1)

    def project(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """Closest point of the polyline to ``p``: ``(arc length, point)``."""
        a, b = self.nodes[:-1], self.nodes[1:]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        q = a + ab * t[:, None]
        k = int(np.argmin(np.einsum("ij,ij->i", q - p, q - p)))
        return float((k + t[k]) * self.ds), q[k]


@dataclass(frozen=True)
class FinState:
    """One pectoral fin's pose: angle from the rearward body axis and its length.

    Attributes
    ----------
    angle : float
        Radians between the fin's base→tip direction and the rearward tangent, measured
        outward (0 = folded back along the body, pi/2 = straight out sideways).
    length : float
        Base-middle → tip distance as a fraction of ``BL``.
    """

    angle: float
    length: float


def _bezier(p0: np.ndarray, c: np.ndarray, p1: np.ndarray, k: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, k)[:, None]
    return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * c + t**2 * p1


@dataclass(frozen=True)
class FishBody:
    """One posed fish: midline, outline parts and fins (world pixels).

    Build it with :meth:`build`; the parts are what the renderer fills, and
    :attr:`contour` is their union's outline (the true silhouette).

    Attributes
    ----------
    midline : Midline
        The posed midline, snout to tail.
    body_length : float
        ``BL``, pixels.
    contour : (K, 2) float
        The silhouette outline (body + caudal fin + pectoral fins), counter-clockwise in
        the local frame, starting at the snout and running down the left side.
    trunk : (P, 2) float
        Polygon of the body from the snout to just past the peduncle.
    caudal : (Q, 2) float
        Polygon of the forked caudal fin (overlapping the trunk a little).
    fins : dict[str, (R, 2) float]
        Polygons of the ``"l"`` and ``"r"`` pectoral fins (including their base strip).
    fin_tips, fin_front, fin_back : dict[str, (2,) float]
        Each fin's tip and its front / back attachment points on the body outline.
    fork_tips : (2, 2) float
        Left and right caudal-fork tips.
    shape : FishShape
        The proportions used.
    """

    midline: Midline
    body_length: float
    contour: np.ndarray
    trunk: np.ndarray
    caudal: np.ndarray
    fins: dict[str, np.ndarray]
    fin_tips: dict[str, np.ndarray]
    fin_front: dict[str, np.ndarray]
    fin_back: dict[str, np.ndarray]
    fork_tips: np.ndarray
    shape: FishShape

    @classmethod
    def build(
        cls,
        midline: Midline,
        shape: FishShape,
        *,
        left_fin: FinState,
        right_fin: FinState,
        samples: int = 90,
    ) -> FishBody:
        """Outline and fins of a fish whose midline is ``midline``.

        Parameters
        ----------
        midline : Midline
            Posed midline; its length is ``BL``.
        shape : FishShape
            Proportions.
        left_fin, right_fin : FinState
            The pectoral fins' current pose.
        samples : int
            Outline samples per side of the trunk (the head end is sampled densely).
        """
        bl = (len(midline.nodes) - 1) * midline.ds
        sh = shape

        def side_u(u0: float, u1: float, k: int) -> np.ndarray:
            # Cosine spacing near the snout, where the elliptic head's width changes fast.
            t = np.linspace(0.0, 1.0, k)
            if u0 == 0.0:
                t = 1.0 - np.cos(0.5 * np.pi * t)
                return u0 + (u1 - u0) * t
            return np.linspace(u0, u1, k)

        up = sh.peduncle_at
        eps = 0.012
        k_head = max(samples // 3, 8)
        u_front = np.concatenate(
            [side_u(0.0, sh.widest_at, k_head), np.linspace(sh.widest_at, up + eps, samples)[1:]]
        )
        u_lobe = np.linspace(up, 1.0, max(samples // 3, 8))
        # Notch edge: from a fork tip (u = 1) back to the notch (on the midline).
        r = np.linspace(0.0, 1.0, max(samples // 4, 6))
        notch_u = 1.0 - sh.notch_depth * np.sin(0.5 * np.pi * r)
        notch_n = sh.fork_half_span * (1.0 - r) ** 1.2

        def side(u: np.ndarray, sign: float) -> np.ndarray:
            return midline.offset(u * bl, sign * sh.body_half_width(u) * bl)

        fins: dict[str, np.ndarray] = {}
        tips: dict[str, np.ndarray] = {}
        fronts: dict[str, np.ndarray] = {}
        backs: dict[str, np.ndarray] = {}
        detours: dict[str, np.ndarray] = {}
        for key, sign, st in (("l", 1.0, left_fin), ("r", -1.0, right_fin)):
            ja = side(np.array([sh.fin_front]), sign)[0]
            jb = side(np.array([sh.fin_back]), sign)[0]
            sm = 0.5 * (sh.fin_front + sh.fin_back) * bl
            _, t, left = midline.frame(np.array([sm]))
            out_n = sign * left[0]
            base_mid = 0.5 * (ja + jb)
            d = np.cos(st.angle) * t[0] + np.sin(st.angle) * out_n
            tip = base_mid + st.length * bl * d
            # Both edges bow outward a little (a fan-like fin);
            # ``perp`` is the fin direction turned toward the head / away from the body.
            perp = -np.sin(st.angle) * t[0] + np.cos(st.angle) * out_n
            lead_c = 0.5 * (ja + tip) + 0.16 * np.linalg.norm(tip - ja) * perp
            trail_c = 0.5 * (tip + jb) - 0.07 * np.linalg.norm(tip - jb) * perp
            lead = _bezier(ja, lead_c, tip, 14)
            trail = _bezier(tip, trail_c, jb, 12)
            detour = np.vstack([lead, trail[1:]])  # ja → tip → jb
            base_u = np.linspace(sh.fin_back, sh.fin_front, 6)
            fins[key] = np.vstack([detour, side(base_u, sign)[1:-1]])
            tips[key], fronts[key], backs[key] = tip, ja, jb
            detours[key] = detour

        def side_with_fin(u: np.ndarray, sign: float, key: str) -> np.ndarray:
            pts = side(u, sign)
            before = u < sh.fin_front
            after = u > sh.fin_back
            return np.vstack([pts[before], detours[key], pts[after]])

        # Left side runs snout → tail with u increasing; the right side runs back.
        left_side = side_with_fin(u_front[u_front <= up], 1.0, "l")
        left_lobe = side(u_lobe[1:], 1.0)
        left_notch = midline.offset(notch_u * bl, notch_n * bl)
        right_notch = midline.offset(notch_u[::-1] * bl, -notch_n[::-1] * bl)
        right_lobe = side(u_lobe[::-1][:-1], -1.0)
        right_side = side_with_fin(u_front[u_front <= up], -1.0, "r")[::-1]
        contour = np.vstack(
            [
                left_side,
                left_lobe,
                left_notch[1:],
                right_notch[1:],
                right_lobe[1:],
                right_side[:-1],
            ]
        )
        trunk = np.vstack([side(u_front, 1.0), side(u_front[::-1], -1.0)[1:-1]])
        ucl = np.linspace(up - eps, 1.0, max(samples // 3, 8))
        caudal = np.vstack([side(ucl, 1.0), left_notch[1:], right_notch[1:], side(ucl[::-1], -1.0)[1:]])
        fork = np.vstack([left_notch[0], right_notch[-1]])
        return cls(
            midline=midline,
            body_length=float(bl),
            contour=contour,
            trunk=trunk,
            caudal=caudal,
            fins=fins,
            fin_tips=tips,
            fin_front=fronts,
            fin_back=backs,
            fork_tips=fork,
            shape=sh,
        )

    def to_local(self, u: np.ndarray, n: np.ndarray) -> np.ndarray:
        """World points of body-fraction coordinates (``u = s/BL``, ``n`` in BL units)."""
        bl = self.body_length
        return self.midline.offset(np.asarray(u) * bl, np.asarray(n) * bl)


def polygon_moments(poly: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Area, centroid and covariance of the region inside a simple polygon.

    Exact (Green's theorem), so it is the continuous limit of a PCA over the pixels
    inside the polygon.

    Parameters
    ----------
    poly : (K, 2) float
        Vertices, either orientation, not repeated at the end.

    Returns
    -------
    area : float
        Pixels².
    centroid : (2,) float
    cov : (2, 2) float
        Covariance of the uniform distribution over the region, pixels².
    """
    x, y = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cr = x * y1 - x1 * y
    a = 0.5 * cr.sum()
    cx = ((x + x1) * cr).sum() / (6.0 * a)
    cy = ((y + y1) * cr).sum() / (6.0 * a)
    ixx = ((x * x + x * x1 + x1 * x1) * cr).sum() / (12.0 * a)
    iyy = ((y * y + y * y1 + y1 * y1) * cr).sum() / (12.0 * a)
    ixy = ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * cr).sum() / (24.0 * a)
    cov = np.array([[ixx - cx * cx, ixy - cx * cy], [ixy - cx * cy, iyy - cy * cy]])
    return abs(float(a)), np.array([cx, cy]), cov


def truth_pose(body: FishBody, *, u_num: int = U_NUM, l_num: int = L_NUM) -> FishPose:
    """The exact :class:`FishPose` of a posed synthetic fish (the project's definitions).

    * ``head``: the snout tip (midline start); ``tail``: midpoint of the fork tips, which
      is the midline's end;
    * ``center``: the silhouette barycentre projected onto the midline;
    * ``m_dir``: the heading, taken from the spine: the unit vector from ``center`` to
      the snout (the capture's definition, from its own centre and head; not the
      silhouette's PCA, so the score of ``m_dir`` measures the heading, not the mask);
    * ``up_axis`` / ``low_axis``: midline points from the centre toward the head / tail at
      arc-length fractions ``i/(u_num+1)`` / ``i/(l_num+1)`` of those segments;
    * fins, junctions: the pectoral fins' tips and front (``t``) / back (``b``)
      attachment points; ``contour``: the silhouette; ``medial_axis``: the midline nodes.

    Parameters
    ----------
    body : FishBody
        The posed fish.
    u_num, l_num : int
        Numbers of medial-axis samples toward the head and toward the tail (>= 1).
    """
    if u_num < 1 or l_num < 1:
        raise ValueError(f"u_num and l_num: expected >= 1, got {u_num} and {l_num}")
    ml = body.midline
    head = ml.nodes[0].copy()
    tail = 0.5 * (body.fork_tips[0] + body.fork_tips[1])
    _, bary, _ = polygon_moments(body.contour)
    s_c, center = ml.project(bary)
    m_dir = (head - center) / np.linalg.norm(head - center)
    bl = body.body_length
    up_s = s_c - s_c * np.arange(1, u_num + 1) / (u_num + 1)
    low_s = s_c + (bl - s_c) * np.arange(1, l_num + 1) / (l_num + 1)
    return FishPose(
        center=center,
        m_dir=m_dir,
        head=head,
        tail=tail,
        l_fin=body.fin_tips["l"],
        r_fin=body.fin_tips["r"],
        jun_tl=body.fin_front["l"],
        jun_tr=body.fin_front["r"],
        jun_bl=body.fin_back["l"],
        jun_br=body.fin_back["r"],
        up_axis=ml.point(up_s),
        low_axis=ml.point(low_s),
        contour=body.contour.copy(),
        medial_axis=ml.nodes.copy(),
    )
