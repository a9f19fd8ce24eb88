"""Any input → :class:`~fishmocap.model.TargetModel` (paper §III "Target Model Construction", §V).

Pictures: silhouette → contour → control points by the project's one feature extractor
(:func:`fishmocap.capture.features.extract_features`, §IV) → quality CDT mesh (ref. [24])
with the four junctions as vertices (§V, Eq. 7) → skeleton L (Alg. 1).

3D meshes: import → PCA alignment → top-view snapshot → the same extractor → control
points lifted back to the model frame at z = 0 (§V) → skeleton L (Alg. 1). The full 3D
mesh and its material stay in the model.

Control points the extractor gets wrong (a flower has no head) can be set by hand:
``points`` maps Table I names to coordinates in model units (picture pixels, or the
aligned 3D frame's x, y); they are recorded in ``TargetModel.manual_points``.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from ..capture.features import extract_features  # the project's one extractor (§IV)
from ..errors import FeatureError, FormatError, SourceError
from ..model import TargetModel, compute_skeleton
from ..motion import FIN_NAMES, JUNCTION_NAMES, L_NUM, POINT_NAMES, U_NUM, FishPose
from .mesh2d import mesh_quality, triangulate_silhouette
from .mesh3d import MESH_SUFFIXES, align_mesh, load_mesh, rotate_half_turn, top_view_snapshot
from .picture import PICTURE_SUFFIXES, extract_silhouette, load_picture, main_contour

__all__ = [
    "BODY_CONTROL_NAMES",
    "FIN_CONTROL_NAMES",
    "PICTURE_FIN_ZONE",
    "UNSURE_BELOW",
    "apply_points",
    "build_model",
    "head_is_blunt",
    "placement_confidence",
    "search_placement",
]

#: placement confidence under which ``build_model`` warns (and ``fishmocap model`` says so)
UNSURE_BELOW = 0.5

#: I.C of Eq. 8: the body control points (the implicit model's).
BODY_CONTROL_NAMES: tuple[str, ...] = ("center", "head", "tail", "up_axis", "low_axis")
#: E.C \\ I.C of Eq. 8: the junctions and fin tips (the explicit model adds them).
FIN_CONTROL_NAMES: tuple[str, ...] = (*JUNCTION_NAMES, *FIN_NAMES)
_LIST_NAMES = ("up_axis", "low_axis")


#: Where pictures' fin tips are searched (``extract_features(fin_zone=)``): the whole
#: body up to the caudal peduncle. A picture may be a side view (a cartoon fish's "fins"
#: are its dorsal and ventral fins, anywhere along the back and belly) as well as a top
#: view (pectoral fins, which still stand out farthest ahead of the peduncle). 3D models
#: are seen from the top (§V), so their snapshots keep the video's front zone.
PICTURE_FIN_ZONE = "body"


def placement_confidence(rest: FishPose, body_len: float) -> dict[str, Any]:
    """How sure the automatic head / tail / axis placement looks, from the shape alone.

    Two checks a fish's placement passes and a misplaced one fails (the tropical-fish
    picture with its head on the lower tail lobe): the medial axis (centre, ``up_axis``,
    ``low_axis``) lies inside the silhouette (within 1 % of the body length), and head and
    tail span the shape (their distance / its largest diameter). Each maps to 0 … 1
    (inside 50 → 90 %, span 50 → 85 %); ``confidence`` is the smaller.

    Returns a dict: ``confidence``, ``axis_inside`` (fraction), ``span`` (fraction).
    """
    from scipy.spatial.distance import pdist

    c = np.asarray(rest.contour, np.float32).reshape(-1, 1, 2)
    pts = np.vstack([rest.up_axis, [rest.center], rest.low_axis])
    tol = 0.01 * float(body_len)
    inside = float(
        np.mean([cv2.pointPolygonTest(c, (float(x), float(y)), True) >= -tol for x, y in pts[:, :2]])
    )
    hull = cv2.convexHull(c)[:, 0].astype(np.float64)
    diameter = float(pdist(hull).max()) if len(hull) > 1 else 0.0
    span = float(np.hypot(*(np.asarray(rest.head) - np.asarray(rest.tail))[:2]) / max(diameter, 1e-12))
    conf = min(np.clip((inside - 0.5) / 0.4, 0.0, 1.0), np.clip((span - 0.5) / 0.35, 0.0, 1.0))
    return {"confidence": round(float(conf), 3), "axis_inside": round(inside, 3), "span": round(span, 3)}


def _inscribed(contour: np.ndarray, axis: np.ndarray, fracs: np.ndarray) -> np.ndarray:
    """The silhouette's half-thickness along the medial axis (head → tail) at arc-length
    fractions: each axis point's distance to the outline (fins barely add to it)."""
    seg = np.diff(axis, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    xs = np.interp(fracs * cum[-1], cum, axis[:, 0])
    ys = np.interp(fracs * cum[-1], cum, axis[:, 1])
    c = np.asarray(contour, np.float32).reshape(-1, 1, 2)
    pts = zip(xs, ys, strict=True)
    return np.array([cv2.pointPolygonTest(c, (float(x), float(y)), True) for x, y in pts])


def head_is_blunt(pose: FishPose) -> bool:
    """Whether ``pose`` has the thicker end of its body at the head (a fish's head is
    blunt, its body tapers to the peduncle): the mean half-thickness over 10–30 % of the
    medial axis from the head against 70–90 %."""
    axis = pose.medial_axis
    if axis is None:  # a pose from points alone: its axis samples
        axis = np.vstack([[pose.head], pose.up_axis[::-1], [pose.center], pose.low_axis, [pose.tail]])
    c = np.asarray(pose.contour, np.float64)
    r = _inscribed(c, np.asarray(axis, np.float64), np.linspace(0.1, 0.9, 9))
    return bool(r[:3].mean() >= r[-3:].mean())


def _head_candidates(contour: np.ndarray, n: int = 24) -> np.ndarray:
    """Points of the outline where a head may be: the convex hull's corners, at least 1/n
    of the perimeter apart (the farthest-apart first)."""
    c = np.asarray(contour, np.float64)
    hull = cv2.convexHull(c.astype(np.float32).reshape(-1, 1, 2))[:, 0].astype(np.float64)
    seg = np.diff(np.vstack([c, c[:1]]), axis=0)
    perimeter = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
    bary = c.mean(axis=0)
    order = np.argsort(-np.hypot(*(hull - bary).T))
    picked: list[np.ndarray] = []
    for i in order:
        if all(np.hypot(*(hull[i] - q)) >= perimeter / n for q in picked):
            picked.append(hull[i])
    return np.array(picked)


def search_placement(
    contour: np.ndarray, pose: FishPose, *, u_num: int, l_num: int, harmonics: int, fin_zone: Any = None
) -> tuple[FishPose, dict[str, Any]]:
    """A better head/tail placement than the extractor's first one, when that is unsure.

    The extractor takes the two outline points farthest apart for the body's ends (§IV B);
    on a tall fish (the tropical fish: a high dorsal fin and a forked tail) that is the
    dorsal fin's tip and a tail lobe. Asked with each of the outline's corners as the
    previous head (``extract_features(prev_head=)``, the head near it, the tail half the
    perimeter round), it gives other placements; the one with the highest
    :func:`placement_confidence` is kept when it is clearly surer (by 0.25). Its head is
    the first placement's head where that is one of its ends (the extractor's head/tail
    cues held there: a curled fish), else its blunt end (:func:`head_is_blunt`). Returns
    the pose and what was done (``meta["placement_search"]``).
    """

    def conf(p: FishPose) -> float:
        return float(placement_confidence(p, compute_skeleton(p).body_len)["confidence"])

    first = conf(pose)
    best, best_c = pose, first
    kw: dict[str, Any] = dict(u_num=u_num, l_num=l_num, harmonics=harmonics, fin_zone=fin_zone)
    for ph in _head_candidates(contour):
        try:
            cand = _extract(contour, prev_head=ph, **kw)
        except FeatureError:
            continue
        cc = conf(cand)
        if cc > best_c + 1e-9:
            best, best_c = cand, cc
    info: dict[str, Any] = {"first_confidence": round(first, 3), "changed": False}
    if best is pose or best_c < first + 0.25:
        return pose, info
    # Which end is the head: where the first placement's head is one of the new ends, the
    # extractor's head/tail cues decided it there (a curled fish's axis leaves its outline,
    # but its head was right); otherwise the blunt end.
    near = 0.1 * compute_skeleton(best).body_len
    head0 = np.asarray(pose.head, np.float64)
    kept_head = float(np.hypot(*(np.asarray(best.head) - head0))) < near
    on_tail = float(np.hypot(*(np.asarray(best.tail) - head0))) < near
    turn = on_tail if (kept_head or on_tail) else not head_is_blunt(best)
    if turn:  # the same ends, the other way round
        try:
            other = _extract(contour, prev_head=np.asarray(best.tail, np.float64), **kw)
        except FeatureError:
            other = None
        if other is None or conf(other) < best_c - 0.1:
            return pose, info  # the ends only fit the other way round: keep the first
        best, best_c = other, conf(other)
    info.update(changed=True, confidence=round(best_c, 3))
    return best, info


def _unsure_note(name: str, pc: dict[str, Any]) -> str:
    return (
        f"{name}: unsure of the head/tail placement (confidence {pc['confidence']:.2f}: "
        f"{100 * (1 - pc['axis_inside']):.0f} % of the medial axis lies outside the silhouette, "
        f"head to tail spans {100 * pc['span']:.0f} % of its length); check the preview and "
        "fix it with --head X,Y / --tail X,Y (a point near that end), --flip or --points"
    )


def _check_placement(
    meta: dict[str, Any], rest: FishPose, body_len: float, manual: tuple[str, ...], name: str
) -> None:
    """Record the placement confidence in ``meta``; warn (and note) when it is low."""
    pc = placement_confidence(rest, body_len)
    meta["placement"] = pc
    if pc["confidence"] < UNSURE_BELOW and not ({"head", "tail"} & set(manual)):
        note = _unsure_note(name, pc)
        meta["notes"].append(note)
        warnings.warn(note, stacklevel=4)


def _extract(
    contour: np.ndarray,
    *,
    u_num: int,
    l_num: int,
    harmonics: int,
    fin_zone: Any = None,
    prev_head: np.ndarray | None = None,
) -> FishPose:
    return extract_features(
        contour, u_num=u_num, l_num=l_num, harmonics=harmonics, prev_head=prev_head, **_side_view(fin_zone)
    )


def _side_view(fin_zone: Any) -> dict[str, Any]:
    """extract_features options: pictures (``fin_zone="body"``) are side views, where the
    top-view body-end test takes a dorsal fin for the snout (see ``body_end``)."""
    if fin_zone is None:
        return {}
    return {"fin_zone": fin_zone, "body_end": fin_zone != "body"}


def _extract_flipped(
    contour: np.ndarray,
    pose: FishPose,
    *,
    u_num: int,
    l_num: int,
    harmonics: int,
    name: str,
    fin_zone: Any = None,
) -> FishPose:
    """Ask the extractor for the other end as head (§IV A's calibration by prev_m_dir)."""
    flipped = extract_features(
        contour, u_num=u_num, l_num=l_num, harmonics=harmonics, prev_m_dir=-pose.m_dir, **_side_view(fin_zone)
    )
    if np.linalg.norm(flipped.head - pose.head) < 1e-9:
        warnings.warn(
            f"{name}: flip had no effect (the shape clearly says which end is the head); "
            "set head and tail in a points file instead",
            stacklevel=3,
        )
    return flipped


def _point(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise FormatError(f"points: {name} must be an [x, y] pair of numbers, got {value!r}") from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise FormatError(f"points: {name} must be a finite [x, y] pair, got {value!r}")
    return arr


def _split_points(points: Mapping[str, Any], *, u_num: int, l_num: int) -> tuple[dict[str, Any], list[str]]:
    """Validate a points override; return attribute → value and the names as given."""
    if not isinstance(points, Mapping):
        raise FormatError(f"points: expected a mapping of names to [x, y], got {type(points).__name__}")
    allowed = (*POINT_NAMES, "m_dir", *_LIST_NAMES)
    counts = {"up_axis": u_num, "low_axis": l_num}
    out: dict[str, Any] = {}
    samples: dict[str, dict[int, np.ndarray]] = {"up_axis": {}, "low_axis": {}}
    names: list[str] = []
    for key, value in points.items():
        name = str(key)
        base, idx = name, None
        if "[" in name and name.endswith("]"):
            base, _, rest = name.partition("[")
            try:
                idx = int(rest[:-1])
            except ValueError:
                raise FormatError(f"points: {name!r} has a bad index (expected e.g. up_axis[0])") from None
            if base not in _LIST_NAMES:
                raise FormatError(f"points: {name!r}: only up_axis[i] / low_axis[i] take an index")
            if not 0 <= idx < counts[base]:
                raise FormatError(f"points: {name!r}: index out of range 0..{counts[base] - 1}")
        elif name not in allowed:
            raise FormatError(
                f"points: unknown name {name!r}; expected one of {', '.join(allowed)} "
                "or up_axis[i] / low_axis[i]"
            )
        if idx is not None:
            samples[base][idx] = _point(name, value)
        elif base in _LIST_NAMES:
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise FormatError(f"points: {name} must be a list of [x, y] pairs") from None
            if arr.shape != (counts[base], 2) or not np.all(np.isfinite(arr)):
                raise FormatError(
                    f"points: {name} must be {counts[base]} finite [x, y] pairs "
                    f"(u_num={u_num}, l_num={l_num}), got shape {arr.shape}"
                )
            out[base] = arr
        elif base == "m_dir":
            arr = _point(name, value)
            if np.hypot(*arr) < 1e-12:
                raise FormatError("points: m_dir must be a non-zero vector")
            out[base] = arr
        else:
            out[base] = _point(name, value)
        names.append(name)
    for base, d in samples.items():
        if d:
            out[f"{base}@"] = d  # per-sample overrides, merged onto the extracted list
    return out, names


def apply_points(
    pose: FishPose | None,
    points: Mapping[str, Any],
    *,
    contour: np.ndarray,
    u_num: int,
    l_num: int,
    name: str = "model",
) -> tuple[FishPose, tuple[str, ...]]:
    """Override named control points of ``pose`` (or build a pose wholly from ``points``).

    Parameters
    ----------
    pose : FishPose or None
        The extracted pose; None when the extractor failed (then ``points`` must name
        every point of Table I and both axis lists).
    points : mapping
        Table I names → [x, y]; ``up_axis`` / ``low_axis`` → lists of u_num / l_num
        pairs, or single samples as ``"up_axis[i]"``; optional ``m_dir``.
    contour : (K, 2) float
        Stored as the pose's contour when the pose is built from points alone.

    Returns
    -------
    pose : FishPose
    manual : tuple of str
        The names that were set, as given.

    Raises
    ------
    FormatError
        Unknown names, wrong shapes, non-finite values, or missing names when no pose
        was extracted.
    """
    vals, names = _split_points(points, u_num=u_num, l_num=l_num)
    per_sample: dict[str, dict[int, np.ndarray]] = {
        b: vals.pop(f"{b}@") for b in _LIST_NAMES if f"{b}@" in vals
    }
    if pose is None:
        missing = [n for n in (*POINT_NAMES, *_LIST_NAMES) if n not in vals]
        missing += [f"{b}[i]" for b in per_sample if b in missing]
        if missing:
            raise FormatError(
                f"{name}: the extractor found no fish, so the points must give every control "
                f"point; missing {', '.join(dict.fromkeys(missing))}"
            )
        m = vals.get("m_dir", vals["head"] - vals["center"])
        if np.hypot(*m) < 1e-12:
            raise FormatError(f"{name}: points: head and center coincide; give m_dir")
        kw = {n: vals[n] for n in (*POINT_NAMES, *_LIST_NAMES)}
        for b, d in per_sample.items():
            arr = kw[b].copy()
            for i, p in d.items():
                arr[i] = p
            kw[b] = arr
        return FishPose(**kw, m_dir=m, contour=contour), tuple(names)
    kw2: dict[str, Any] = {k: v for k, v in vals.items()}
    for b, d in per_sample.items():
        arr = np.array(kw2.get(b, getattr(pose, b)), dtype=np.float64)
        for i, p in d.items():
            arr[i] = p
        kw2[b] = arr
    new = pose.with_points(**kw2)
    if "m_dir" not in vals:
        # keep the extractor's major direction, signed toward the (possibly new) head
        toward = new.head - new.center
        if float(new.m_dir @ toward) < 0:
            new = new.with_points(m_dir=-new.m_dir)
    return new, tuple(names)


def _extract_with_ends(
    contour: np.ndarray,
    *,
    head: tuple[float, float] | None,
    tail: tuple[float, float] | None,
    u_num: int,
    l_num: int,
    harmonics: int,
    name: str,
) -> FishPose:
    """The extractor asked for the ends the user named (``--head X,Y`` / ``--tail X,Y``,
    picture pixels): the head is the outline's end nearest ``head`` (§IV B through
    ``prev_head``, the tail half the perimeter round); given only ``tail``, the end
    farthest from it. With ``tail`` too, the ends are turned when the tail came out
    nearer it as the head."""
    c = np.asarray(contour, np.float64).reshape(-1, 2)
    for what, v in (("head", head), ("tail", tail)):
        if v is not None and not (len(v) == 2 and np.all(np.isfinite(np.asarray(v, np.float64)))):
            raise FormatError(f"{name}: {what}: expected a finite X,Y pair, got {v!r}")
    if head is not None:
        hint = np.asarray(head, np.float64)
    else:
        t = np.asarray(tail, np.float64)
        hint = c[int(np.argmax(np.hypot(*(c - t).T)))]  # the outline point farthest from it
    kw: dict[str, Any] = dict(u_num=u_num, l_num=l_num, harmonics=harmonics, fin_zone=PICTURE_FIN_ZONE)
    try:
        pose = _extract(c, prev_head=hint, **kw)
        if tail is not None:
            t = np.asarray(tail, np.float64)
            if np.hypot(*(pose.head - t)) < np.hypot(*(pose.tail - t)):
                pose = _extract(c, prev_head=np.asarray(pose.tail, np.float64), **kw)
    except FeatureError as exc:
        raise FeatureError(f"{name}: no control points found with the head/tail given ({exc})") from None
    return pose


def _extract_or_none(
    contour: np.ndarray,
    *,
    have_points: bool,
    flip: bool,
    u_num: int,
    l_num: int,
    harmonics: int,
    name: str,
    fin_zone: Any = None,
) -> FishPose | None:
    """The extracted pose; None when extraction fails but hand-set points may stand in."""
    try:
        pose = _extract(contour, u_num=u_num, l_num=l_num, harmonics=harmonics, fin_zone=fin_zone)
        if flip:
            pose = _extract_flipped(
                contour,
                pose,
                u_num=u_num,
                l_num=l_num,
                harmonics=harmonics,
                name=name,
                fin_zone=fin_zone,
            )
    except FeatureError as exc:
        if not have_points:
            raise FeatureError(
                f"{name}: no control points found ({exc}); give them in a points file"
            ) from None
        return None
    return pose


def _params(density: float, u_num: int, l_num: int, harmonics: int) -> None:
    if not (isinstance(density, (int, float)) and np.isfinite(density) and density > 0):
        raise ValueError(f"density: expected a positive number, got {density!r}")
    for k, v in (("u_num", u_num), ("l_num", l_num), ("harmonics", harmonics)):
        if not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{k}: expected an integer >= 1, got {v!r}")


def build_model(
    path: str | os.PathLike[str],
    *,
    density: float = 1.0,
    points: Mapping[str, Any] | None = None,
    flip: bool = False,
    u_num: int = U_NUM,
    l_num: int = L_NUM,
    harmonics: int = 5,
    progress: bool = False,
    texture: str | os.PathLike[str] | None = None,
    flip_up: bool = False,
    max_size: int = 2048,
    head: tuple[float, float] | None = None,
    tail: tuple[float, float] | None = None,
) -> TargetModel:
    """Build the target model of a picture or a 3D mesh (§III, §V; skeleton by Alg. 1).

    Parameters
    ----------
    path : path-like
        A picture (``.png``, ``.jpg``, …) or a mesh (``.obj``, ``.glb``, ``.gltf``,
        ``.ply``, ``.stl``, ``.off``).
    density : float, keyword-only
        Picture mesh resolution, about ``3000 × density`` vertices (ignored for 3D).
    points : mapping, keyword-only
        Control points set by hand (see :func:`apply_points`); model units: picture
        pixels (x right, y down) or the aligned 3D frame's (x, y).
    flip : bool, keyword-only
        The extractor took the tail for the head: ask it for the other end.
    u_num, l_num, harmonics : int, keyword-only
        Medial-axis samples toward head / tail and elliptic Fourier harmonics (§IV C).
    progress : bool, keyword-only
        Show a tqdm progress bar.
    texture : path-like, keyword-only
        3D only: the texture for a mesh whose UVs name none.
    flip_up : bool, keyword-only
        3D only: view the model from the other side (its z was taken the wrong way).
    max_size : int, keyword-only
        Pictures only: longest side kept; larger pictures are downscaled (recorded in
        ``meta["downscale"]``; coordinates are the stored texture's pixels).
    head, tail : (x, y), keyword-only
        Pictures only: a point near the head (and/or the tail), in the stored texture's
        pixels: the extractor takes the outline's end nearest it as the head (the tail
        half the perimeter round), the fix for a placement it is unsure of.

    Raises
    ------
    SourceError
        Unknown suffix, unreadable picture or mesh (``PictureError`` / ``MeshError``).
    NoFishError
        A blank or fully transparent picture.
    FeatureError
        No control points could be extracted and ``points`` does not give them all.
    FormatError
        A bad ``points`` override.
    """
    _params(density, u_num, l_num, harmonics)
    p = Path(path)
    suffix = p.suffix.lower()
    opts: dict[str, Any] = dict(
        points=points, flip=flip, u_num=int(u_num), l_num=int(l_num), harmonics=int(harmonics)
    )
    if suffix in PICTURE_SUFFIXES:
        return _build_picture(
            p, density=density, progress=progress, max_size=max_size, ends=(head, tail), **opts
        )
    if head is not None or tail is not None:
        raise FormatError(f"{p.name}: head/tail points are for pictures; for a 3D mesh use flip or points")
    if suffix in MESH_SUFFIXES:
        return _build_mesh(p, progress=progress, texture=texture, flip_up=flip_up, **opts)
    raise SourceError(
        f"{p}: expected a picture ({' '.join(PICTURE_SUFFIXES)}) or a mesh "
        f"({' '.join(MESH_SUFFIXES)}), got {suffix or 'no suffix'}"
    )


def _build_picture(
    p: Path,
    *,
    density: float,
    progress: bool,
    max_size: int,
    points: Mapping[str, Any] | None,
    flip: bool,
    u_num: int,
    l_num: int,
    harmonics: int,
    ends: tuple[tuple[float, float] | None, tuple[float, float] | None] = (None, None),
) -> TargetModel:
    with tqdm(total=4, desc=f"model {p.name}", disable=not progress, leave=False) as bar:
        pic = load_picture(p, max_size=max_size)
        sil = extract_silhouette(pic, name=p.name)  # §V: picture → contour
        bar.update()
        pose = _extract_or_none(
            sil.contour,
            have_points=bool(points),
            flip=flip,
            u_num=u_num,
            l_num=l_num,
            harmonics=harmonics,
            name=p.name,
            fin_zone=PICTURE_FIN_ZONE,
        )  # §IV A–D on the picture's contour
        manual: tuple[str, ...] = ()
        searched: dict[str, Any] | None = None
        if ends != (None, None):  # --head / --tail: the user said which end is which
            pose = _extract_with_ends(
                sil.contour, head=ends[0], tail=ends[1], u_num=u_num, l_num=l_num, harmonics=harmonics,
                name=p.name,
            )
            manual = tuple(n for n, v in zip(("head", "tail"), ends, strict=True) if v is not None)
        elif pose is not None and not flip and not (points and {"head", "tail"} & set(points)):
            if placement_confidence(pose, compute_skeleton(pose).body_len)["confidence"] < UNSURE_BELOW:
                pose, searched = search_placement(
                    sil.contour,
                    pose,
                    u_num=u_num,
                    l_num=l_num,
                    harmonics=harmonics,
                    fin_zone=PICTURE_FIN_ZONE,
                )
        if points:
            pose, named = apply_points(
                pose, points, contour=sil.contour, u_num=u_num, l_num=l_num, name=p.name
            )
            manual = (*manual, *named)
        assert pose is not None  # noqa: S101 - _extract_or_none raises when no points
        bar.update()
        # §V / Eq. 7: the four junctions are vertices of I.V, so insert them into the mesh
        junctions = {n: pose.point(n) for n in JUNCTION_NAMES}
        mesh = triangulate_silhouette(sil.contour, density=density, points=junctions)
        rest = pose.with_points(**{n: mesh.vertices[i] for n, i in mesh.inserted.items()})
        bar.update()
        skeleton = compute_skeleton(rest)  # Alg. 1
        q = mesh_quality(mesh.vertices, mesh.triangles)
        w, h = pic.width, pic.height
        # pixel centres sit at integer coordinates, so pixel i spans [i - ½, i + ½]
        uvs = np.column_stack([(mesh.vertices[:, 0] + 0.5) / w, (mesh.vertices[:, 1] + 0.5) / h])
        meta: dict[str, Any] = {
            "picture_size": [w, h],
            "original_size": list(pic.original_size),
            "downscale": pic.scale,
            "silhouette": {"method": sil.method, "area": sil.area},
            "mesh": {
                "density": float(density),
                "spacing": mesh.spacing,
                "max_area": mesh.max_area,
                "area": q["area"],
                "min_angle": q["min_angle"],
            },
            "junction_vertices": {n: int(i) for n, i in mesh.inserted.items()},
            "params": {"u_num": u_num, "l_num": l_num, "harmonics": harmonics, "flip": flip},
            "notes": list(sil.notes),
        }
        if searched is not None:
            meta["placement_search"] = searched
        _check_placement(meta, rest, skeleton.body_len, manual, p.name)
        bar.update()
    return TargetModel(
        kind="picture",
        vertices=mesh.vertices,
        triangles=mesh.triangles,
        rest=rest,
        skeleton=skeleton,
        uvs=uvs,
        texture=pic.image,
        manual_points=manual,
        source=str(p),
        meta=meta,
    )


def _build_mesh(
    p: Path,
    *,
    progress: bool,
    texture: str | os.PathLike[str] | None,
    flip_up: bool,
    points: Mapping[str, Any] | None,
    flip: bool,
    u_num: int,
    l_num: int,
    harmonics: int,
) -> TargetModel:
    with tqdm(total=4, desc=f"model {p.name}", disable=not progress, leave=False) as bar:
        mesh = load_mesh(p, texture=texture)
        bar.update()
        aligned = align_mesh(mesh, flip_up=flip_up)  # §V: PCA, lying in x–y, centre at 0
        snap = top_view_snapshot(aligned.mesh.vertices, aligned.mesh.faces)  # §V snapshot
        _, contour, _ = main_contour(snap.mask, name=f"{p.name} top view")
        bar.update()
        # extract in snapshot pixels, lift to the model frame (z = 0); the map flips y,
        # which keeps the fish's own left and right (see mesh3d's module notes)
        pose_px = _extract_or_none(
            contour,
            have_points=bool(points),
            flip=flip,
            u_num=u_num,
            l_num=l_num,
            harmonics=harmonics,
            name=p.name,
        )
        pose = None if pose_px is None else pose_px.transformed(snap.to_model)
        if pose is not None and pose.m_dir[1] < 0:  # §V: head toward +y
            aligned = rotate_half_turn(aligned)
            pose = pose.transformed(np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]))
        manual: tuple[str, ...] = ()
        if points:
            model_contour = pose.contour if pose is not None else snap.image_to_model(contour)
            pose, manual = apply_points(
                pose, points, contour=model_contour, u_num=u_num, l_num=l_num, name=p.name
            )
        assert pose is not None  # noqa: S101 - _extract_or_none raises when no points
        bar.update()
        skeleton = compute_skeleton(pose)  # Alg. 1
        m = aligned.mesh
        meta: dict[str, Any] = {
            "transform": aligned.transform.tolist(),
            "z_axis": aligned.z_choice,
            "flip_up": bool(flip_up),
            "material": m.material,
            "snapshot": {
                "size": list(snap.mask.shape[::-1]),
                "px_per_unit": float(snap.to_image[0, 0]),
            },
            "params": {"u_num": u_num, "l_num": l_num, "harmonics": harmonics, "flip": flip},
            "notes": list(m.notes),
        }
        _check_placement(meta, pose, skeleton.body_len, manual, p.name)
        bar.update()
    return TargetModel(
        kind="mesh3d",
        vertices=m.vertices,
        triangles=m.faces,
        rest=pose,
        skeleton=skeleton,
        uvs=m.uvs,
        texture=m.texture,
        colors=m.colors,
        manual_points=manual,
        source=str(p),
        meta=meta,
    )
