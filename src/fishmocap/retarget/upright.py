"""Upright characters: a side-view picture that keeps its belly down as the fish turns.

The capture is a top view; a picture model is usually a side view (the bundled cartoon
fish, the twemoji fish). Retargeting rotates the picture in the image plane with the
fish's heading (Alg. 2–3), so whenever the fish heads the other way from the picture's
own heading the character is drawn upside down (mouth above the eye).

``upright="mirror"`` (the default for pictures, :func:`resolve_upright`) keeps the belly
down: the model is also retargeted as its mirror image (reflected across its body axis,
``l_*`` and ``r_*`` points swapped so each fin still follows its own side), and each
output frame shows the version whose belly points down on screen. The switch happens
with hysteresis (15° past the vertical) and as a smooth turn: over ``turn_seconds`` the
vertices go linearly from one version to the other, so the body narrows to its axis and
opens the other way, as a fish turning seen from the side. ``upright="rotate"`` draws
the rotation as it is (paper behaviour; 3D models, which are top views, always).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Literal

import numpy as np

from ..animation import Animation
from ..model import TargetModel, compute_skeleton

__all__ = ["UPRIGHT_MODES", "belly_below", "mirror_model", "resolve_upright", "upright_blend"]

UPRIGHT_MODES = ("mirror", "rotate")
Upright = Literal["mirror", "rotate"]
#: past the vertical by this much before the other version is taken (no flicker)
_HYSTERESIS = np.sin(np.radians(15.0))


def resolve_upright(model: TargetModel, upright: str | None) -> Upright:
    """``None`` → the default: ``mirror`` for picture models, ``rotate`` for 3D ones."""
    if upright is None:
        return "mirror" if model.kind == "picture" else "rotate"
    if upright not in UPRIGHT_MODES:
        raise ValueError(f"upright: expected one of {UPRIGHT_MODES}, got {upright!r}")
    return "rotate" if model.kind != "picture" else upright  # type: ignore[return-value]


def _axis_reflection(model: TargetModel) -> np.ndarray:
    """The 2x3 affine reflection across the rest pose's body axis (centre, tail → head)."""
    r = model.rest
    d = np.asarray(r.head, float) - np.asarray(r.tail, float)
    d = d / max(float(np.hypot(*d)), 1e-12)
    m = 2.0 * np.outer(d, d) - np.eye(2)
    c = np.asarray(r.center, float)
    return np.column_stack([m, c - m @ c])


def mirror_model(model: TargetModel) -> TargetModel:
    """``model`` reflected across its body axis, left and right points swapped.

    Same vertices (order, texture coordinates, texture), so an animation of it can be
    blended vertex by vertex with one of ``model``.
    """
    a = _axis_reflection(model)
    v = np.asarray(model.vertices, np.float64).copy()
    v[:, :2] = v[:, :2] @ a[:, :2].T + a[:, 2]
    rest = model.rest.transformed(a)
    rest = replace(
        rest,
        l_fin=rest.r_fin,
        r_fin=rest.l_fin,
        jun_tl=rest.jun_tr,
        jun_tr=rest.jun_tl,
        jun_bl=rest.jun_br,
        jun_br=rest.jun_bl,
    )
    return replace(
        model,
        vertices=v,
        rest=rest,
        skeleton=compute_skeleton(rest),
        meta={**model.meta, "mirrored": True},
    )


def _down_y(model: TargetModel, anim: Animation) -> np.ndarray:
    """Per output frame, the screen y (down +) of the picture's "down" after the frame's rotation.

    The rotation is the body axis's (tail → head) turn from the rest pose; > 0: upright.
    """
    r = model.rest
    rest_ang = np.arctan2(*(np.asarray(r.head, float) - np.asarray(r.tail, float))[::-1])
    d = anim.controls["head"] - anim.controls["tail"]
    theta = np.arctan2(d[:, 1], d[:, 0]) - rest_ang
    return np.cos(theta)  # R(θ)·(0, 1) has y = cos θ


def upright_blend(
    model: TargetModel, anim: Animation, mirrored: Animation, *, turn_seconds: float = 0.3
) -> Animation:
    """Per frame the version (``anim`` of ``model``, or ``mirrored`` of its mirror) drawn belly down.

    Switches with hysteresis, blended over ``turn_seconds`` around each switch.
    """
    if mirrored.n_frames != anim.n_frames or mirrored.n_vertices != anim.n_vertices:
        raise ValueError("upright_blend: the two animations must have the same frames and vertices")
    down = _down_y(model, anim)
    state = np.zeros(anim.n_frames)
    s = 1.0 if down[0] < 0 else 0.0
    for i, dy in enumerate(down):
        if s == 0.0 and dy < -_HYSTERESIS:
            s = 1.0
        elif s == 1.0 and dy > _HYSTERESIS:
            s = 0.0
        state[i] = s
    n = max(1, int(round(turn_seconds * anim.fps)))
    if n > 1 and state.min() != state.max():
        pad = np.concatenate([np.full(n, state[0]), state, np.full(n, state[-1])])
        ramp = np.convolve(pad, np.ones(n) / n, mode="same")[n:-n]  # linear over n frames
        alpha = np.clip(ramp, 0.0, 1.0)
    else:
        alpha = state
    w = alpha[:, None, None]
    verts = (1 - w) * anim.vertices.astype(np.float64) + w * mirrored.vertices.astype(np.float64)
    a1 = alpha[:, None]
    controls = {
        k: (1 - a1) * v + a1 * mirrored.controls[k]
        for k, v in anim.controls.items()
        if k in mirrored.controls
    }
    meta: dict[str, Any] = {
        **anim.meta,
        "upright": "mirror",
        "mirrored_frames": int((alpha > 0.5).sum()),
        "turns": int(np.count_nonzero(np.diff(state))),
    }
    return replace(anim, vertices=verts.astype(np.float32), controls=controls, meta=meta)


def belly_below(model: TargetModel, anim: Animation) -> np.ndarray:
    """Per frame, whether the picture's lower half is drawn below its upper half on screen.

    The picture's lower half: the vertices below its rest axis line (picture y down);
    compared by their mean screen y with the upper half's (meaningful while the body is
    not upright on screen). Returns (N,) bool.
    """
    r = model.rest
    v0 = np.asarray(model.vertices, np.float64)[:, :2]
    d = np.asarray(r.head, float) - np.asarray(r.tail, float)
    n = np.array([-d[1], d[0]]) / np.hypot(*d)
    side = (v0 - np.asarray(r.center, float)) @ n
    if n[1] < 0:  # make +side the picture's down (y grows downward)
        side = -side
    lower, upper = side > 0, side < 0
    vv = anim.vertices[..., :2].astype(np.float64)
    return vv[:, lower, 1].mean(axis=1) > vv[:, upper, 1].mean(axis=1)
