"""§IV B, head or tail: one frame's cues weighed against continuity with the last.

Where the paper is silent (it takes the farthest contour point from the barycentre as the
tail). :func:`decide_ends` gets the cues :func:`~.features.extract_pose` measures — the
grey image's end contrast, the end nearer the previous head, the previous ``m_dir``, the
body's travel and the width/fork shape score — and returns which end is the head and how
it was decided (:class:`Ends`), whose ``confidence`` is the decision's share of the frame's
confidence (``MotionFrame.confidence``, docs/capture.md).
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Ends", "decide_ends"]

# Head/tail against continuity (issue 12): continuity (the previous head, else the previous
# m_dir) outvotes a strong image score unless the image is decisive, or the body's travel
# or its shape agrees with it. A larva's head stands out 0.7-0.9 from its faint tail; a
# dark fish's head about 0.5 (126 against 65 grey levels), and a weak frame 0.3-0.4.
SHAPE_MIN = 0.08  # |shape score| below this is no evidence: the paper's far-point rule
SHAPE_STRONG = 0.65  # |shape score| above this overrules a confident prev_m_dir
PREV_CONF = 0.3  # |cos| between prev_m_dir and the head-tail heading needed to trust it
IMAGE_STRONG = 0.3  # (head - tail)/max contrast above this decides head vs tail
IMAGE_DECISIVE = 0.6  # an image score this strong swaps the ends against continuity alone
#: The body's travel (``travel=``, when it moved enough: features) counts within acos(this)
#: of the head-tail heading, either way ...
TRAVEL_CONF = 0.5
TRAVEL_STRONG = 0.8  # ... within acos(this) against continuity, unopposed: it swaps the ends
# The decision's share of a frame's confidence (MotionFrame.confidence, docs/capture.md):
CONF_AGAINST = 0.5  # a swap against continuity, or continuity kept against a strong image
SHAPE_DOUBT = 0.3  # continuity kept while the shape says otherwise by this much (uncurled) ...
CONF_DOUBT = 0.7  # ... and the image does not back it
CONF_NO_PRIOR = {"image": 0.8, "travel": 0.7, "shape": 0.6, "rule": 0.4}  # no continuity


class Ends(NamedTuple):
    """How one frame's head and tail were told apart (:func:`decide_ends`).

    ``cue``: what decided: ``"image"`` (the grey image's end contrast), ``"continuity"``
    (the previous head), ``"heading"`` (the previous ``m_dir``), ``"travel"`` (the body's
    travel), ``"shape"`` or ``"rule"`` (the paper's: the farthest point is the tail).
    ``against``: the head was put against continuity, or continuity was kept against a
    strong image score. ``confidence``: the decision's factor in [0, 1] of the frame's
    confidence (1: continuity and every strong cue agree).
    """

    cue: str
    against: bool
    confidence: float


def decide_ends(
    *,
    image: float,
    near: int,
    prev: float | None,
    travel: float | None,
    shape: float,
    curled: bool,
) -> tuple[bool, Ends]:
    """§IV B, head or tail, from the cues of one frame and continuity with the last.

    Parameters (for "end a is the head"; signs toward end a)
    ----------
    image : float
        The grey image's end contrast, (a - b) / max in [-1, 1] (0: none or too faint).
    near : {-1, 0, 1}
        +1: end a is clearly nearer the previous head (-1: end b; 0: neither, or none).
    prev : float or None
        cos between the previous ``m_dir`` and the head-tail heading toward a.
    travel : float or None
        cos between the body's recent travel and that heading (None: not moving enough,
        curled, or no history).
    shape : float
        The width/fork score (> 0: a looks like the head).
    curled : bool
        Head-tail chord below ``_CURLED``×L (the shape then says nothing against the head).

    Continuity (``near``, else ``prev`` when clearly aligned) is the prior, and a swap
    against it needs strong evidence that the travel does not oppose (a fish swims head
    first; the travel is not used on a curled body): a strong image score against it swaps
    the ends when the travel agrees with it, or when it is decisive (``IMAGE_DECISIVE``)
    or a strong shape agrees; a strong shape alone when the image does not back
    continuity; the travel alone when it runs clearly against continuity
    (``TRAVEL_STRONG``) and the image does not back it. Otherwise continuity holds, and a
    strong image or the travel against it marks the frame (``against``), a shape that
    doubts it lowers its confidence less. Without
    continuity: the image when strong, then the travel, the shape, the paper's rule.
    """
    img_strong = abs(image) >= IMAGE_STRONG
    img_head = image > 0.0
    trav = None if travel is None or abs(travel) < TRAVEL_CONF else travel > 0.0
    prior: bool | None = None
    cue = ""
    if near != 0:
        prior, cue = near > 0, "continuity"
    elif prev is not None and abs(prev) >= PREV_CONF:
        prior, cue = prev > 0.0, "heading"
    if prior is not None:
        shape_against = abs(shape) >= SHAPE_STRONG and (shape > 0.0) != prior and not (curled and near != 0)
        img_against = img_strong and img_head != prior
        img_for = img_strong and img_head == prior
        trav_for = trav is not None and trav == prior
        trav_against = trav is not None and trav != prior
        if img_against and (
            trav_against or (not trav_for and (abs(image) >= IMAGE_DECISIVE or shape_against))
        ):
            return img_head, Ends("image", True, CONF_AGAINST)
        if shape_against and not img_for and not trav_for:
            return not prior, Ends("shape", True, CONF_AGAINST)
        if trav_against and travel is not None and abs(travel) >= TRAVEL_STRONG and not img_for:
            return not prior, Ends("travel", True, CONF_AGAINST)
        contradicted = img_against or trav_against
        if contradicted:
            return prior, Ends(cue, True, CONF_AGAINST)
        doubt = abs(shape) >= SHAPE_DOUBT and (shape > 0.0) != prior and not curled and not img_for
        return prior, Ends(cue, False, CONF_DOUBT if doubt else 1.0)
    if img_strong:
        return img_head, Ends("image", False, CONF_NO_PRIOR["image"])
    if trav is not None:
        return trav, Ends("travel", False, CONF_NO_PRIOR["travel"])
    if abs(shape) >= SHAPE_MIN:
        return shape > 0.0, Ends("shape", False, CONF_NO_PRIOR["shape"])
    return False, Ends("rule", False, CONF_NO_PRIOR["rule"])  # the farthest point is the tail
