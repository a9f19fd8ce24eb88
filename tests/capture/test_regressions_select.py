"""Issue 12: which object the capture takes as the fish (capture/select.py).

* :func:`~fishmocap.capture.select.on_the_floor` on analytic scenes: a fish on the floor
  keeps its contrast against the scene's typical grey; a slab of floor segmented against
  a dark drain beside it, or a glint in the drain, does not.
* The tracktor clip at scale 0.5: before the fix the default selection took a slab of the
  floor under the drain in frame 0 (head 188 % BL from the label) and never the fish.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.capture.select import on_the_floor
from fishmocap.io.videocapture import capture_video
from fishmocap.synth.score import label_errors, load_labels

LABELS = Path(__file__).parent / "data" / "labels"


def _scene() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A light floor (190), a dark drain (40) with a bright glint (235) in it, a dark fish
    (60) on the floor; the masks of the fish, of the glint and of a floor slab beside the
    drain."""
    g = np.full((200, 300), 190, np.uint8)
    cv2.circle(g, (80, 0), 70, 40, -1)
    masks = {k: np.zeros_like(g) for k in ("fish", "glint", "slab")}
    cv2.ellipse(masks["fish"], (220, 120), (30, 6), 20, 0, 360, 255, -1)
    cv2.ellipse(masks["glint"], (80, 30), (25, 6), 0, 0, 360, 255, -1)
    cv2.rectangle(masks["slab"], (40, 75), (120, 95), 255, -1)
    g[masks["fish"] > 0] = 60
    g[masks["glint"] > 0] = 235
    return g, masks


def test_a_fish_on_the_floor_keeps_its_contrast() -> None:
    g, m = _scene()
    assert on_the_floor(g, m["fish"], contrast=130.0) == pytest.approx(1.0)


@pytest.mark.parametrize(("what", "contrast"), [("glint", 195.0), ("slab", 150.0)])
def test_objects_that_stand_out_only_from_a_drain_do_not(what: str, contrast: float) -> None:
    # Their Otsu contrast is against the drain (40); against the floor (190) they have
    # little (the glint, 45 of 195) or none (the slab is floor).
    g, m = _scene()
    assert on_the_floor(g, m[what], contrast=contrast) < 0.25


def test_an_empty_mask_scores_nothing() -> None:
    g, _ = _scene()
    assert on_the_floor(g, np.zeros_like(g), contrast=50.0) == 0.0


@pytest.mark.slow
def test_tracktor_default_selection_takes_the_fish_at_half_scale(shared_data: Path) -> None:
    lab = load_labels(LABELS / "tracktor-faststart-overlay.json")
    path = shared_data / lab.source
    if not path.exists():
        pytest.skip(f"{path} is absent")
    motion = capture_video(str(path), CaptureParams(scale=0.5), progress=False)
    err = label_errors(motion, lab)["head"]
    slack = lab.uncertainty["head"] / lab.body_length
    assert err[0] <= 0.04 + slack, f"frame 0: head {err[0] * 100:.1f} % BL from the label"
    # Before the splash (frames 0-130): the fish all along, not the drain or the floor.
    before = {i: e for i, e in err.items() if i <= 130}
    assert max(before.values()) < 0.12, {i: round(e * 100, 1) for i, e in before.items()}
