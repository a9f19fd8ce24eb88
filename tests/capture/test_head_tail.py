"""Head or tail against continuity, and the decision's share of the confidence (issue 12).

Seed 731 of the default scene had 57 head/tail swaps in 4 s at confidence 0.95-1.0: a
weak image score (end contrasts 36 against 61 grey levels) decided against the previous
head, and nothing marked it. :func:`decide_ends` keeps continuity (the previous head, the
previous ``m_dir``) unless the evidence against it is strong and the body's travel does
not oppose it; every swap against continuity, or continuity kept against a strong cue,
lowers the frame's confidence, and so does a head that jumped.
"""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.capture.ends import Ends, decide_ends
from fishmocap.capture.features import extract_pose

from .test_features import BL, make_fish

CUES = dict(image=0.0, near=0, prev=None, travel=None, shape=0.0, curled=False)


def _decide(**kw: object) -> tuple[bool, Ends]:
    return decide_ends(**{**CUES, **kw})  # type: ignore[arg-type]


def test_a_weak_image_score_does_not_overrule_continuity() -> None:
    # Seed 731, frames 26-29: contrasts 36 against 61 (score -0.41) against the previous head.
    a_is_head, ends = _decide(image=-0.41, near=1, prev=0.9)
    assert a_is_head and ends.cue == "continuity"
    assert ends.against and ends.confidence <= 0.5  # marked: continuity kept against the image
    # Without the image's objection, the same continuity is sure; a shape that doubts it
    # (a tapering end where continuity puts the head) lowers the confidence less.
    assert _decide(near=1, prev=0.9) == (True, Ends("continuity", False, 1.0))
    assert _decide(near=1, shape=-0.5) == (True, Ends("continuity", False, 0.7))


def test_a_decisive_image_overrules_continuity_on_a_curled_body() -> None:
    # The larva C-start: the head stands out 0.7-0.9 from the faint tail, the body curled
    # (no travel), continuity on the curled tail.
    a_is_head, ends = _decide(image=0.8, near=-1, prev=-0.5, curled=True)
    assert a_is_head and ends.cue == "image" and ends.against and ends.confidence <= 0.5


def test_the_travel_backs_or_vetoes_a_swap() -> None:
    # A moderate image score against continuity swaps when the body travels its way ...
    assert _decide(image=0.45, near=-1, travel=0.9)[0] is True
    # ... and a decisive one does not when the travel opposes it (the orange fish's tail
    # over a dark floor patch: 0.95, the fish swimming the other way).
    a_is_head, ends = _decide(image=0.95, near=-1, travel=-0.98)
    assert not a_is_head and ends.cue == "continuity" and ends.against
    # Travel clearly against continuity, the image silent: the ends swap back.
    a_is_head, ends = _decide(near=1, prev=0.95, travel=-0.9)
    assert not a_is_head and ends.cue == "travel" and ends.confidence <= 0.5
    # ... but not when the image backs continuity.
    assert _decide(image=0.5, near=1, travel=-0.9)[0] is True


def test_without_continuity_the_cues_decide_in_order() -> None:
    assert _decide(image=-0.5, travel=0.9, shape=0.9) == (False, Ends("image", False, 0.8))
    assert _decide(image=0.1, travel=0.9, shape=-0.9) == (True, Ends("travel", False, 0.7))
    assert _decide(shape=0.3) == (True, Ends("shape", False, 0.6))
    assert _decide(shape=0.01) == (False, Ends("rule", False, 0.4))  # the farthest point is the tail


@pytest.mark.parametrize("tail", ["fork", "point"])
def test_confidence_falls_when_the_head_is_put_against_continuity(tail: str) -> None:
    f = make_fish(bend=0.6, tail=tail)
    head, tail_pt = f.truth["head"], f.truth["tail"]
    sure = extract_pose(f.contour, prev_head=head, prev_m_dir=head - tail_pt)
    assert np.hypot(*(sure.pose.head - head)) < 0.03 * BL
    assert sure.ends == Ends("continuity", False, 1.0)
    # The previous head on the tail: whichever end is taken, the frame is marked (the
    # shape swaps the ends against continuity, or doubts it; no image, no travel).
    odd = extract_pose(f.contour, prev_head=tail_pt, prev_m_dir=tail_pt - head)
    assert odd.ends.confidence <= 0.7
    # Far from both ends (a lost track's stale head): the head jumped.
    lost = extract_pose(f.contour, prev_head=head + 0.6 * BL * np.array([0.0, 1.0]))
    assert lost.ends.confidence <= 0.3
