"""Head, tail tip and junctions on real footage (../shared/data; skipped when absent).

Truth comes from the frames themselves, not from the capture: a larva's eyes are the
darkest blob of the frame (the head is next to them, whatever the body's curl), the
tail tips were read off enlarged frames by hand (noted at each), and the trout's
pectoral fins sit in the front half of its body (paper Fig. 4: the junctions are on the
fin's base), so a rear junction on the caudal peduncle is wrong.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.videocapture import capture_video

pytestmark = pytest.mark.slow


def _capture(path: Path, params: CaptureParams) -> tuple[dict, dict]:
    poses: dict = {}
    grays: dict = {}

    def keep(fr, res) -> None:
        poses[fr.index] = res.pose
        grays[fr.index] = cv2.cvtColor(fr.image, cv2.COLOR_RGB2GRAY)

    capture_video(path, params, progress=False, on_frame=keep)
    return poses, grays


def _eyes(gray: np.ndarray) -> np.ndarray:
    """Midpoint of a larva's two eyes in a backlit frame: the two largest blobs of its
    darkest 0.05 % (the swim bladder and the pigment on the trunk come next)."""
    blur = cv2.GaussianBlur(gray, (0, 0), 1.5)
    mask = (blur <= np.percentile(blur, 0.05)).astype(np.uint8)
    n, lab, stats, cent = cv2.connectedComponentsWithStats(mask)
    two = 1 + np.argsort(-stats[1:, cv2.CC_STAT_AREA])[:2]
    return cent[two].mean(axis=0)


@pytest.fixture(scope="module")
def cstart(shared_data: Path):
    return _capture(shared_data / "video" / "larva-cstart", CaptureParams())


def test_larva_cstart_head_stays_on_the_head_through_the_c_bend(cstart) -> None:
    # Frames 45-54: the larva curled into a C (head-to-tail well under 0.6 BL); the
    # capture had the head on the curled tail. Then (issue 12), with the silhouette cut by
    # the segmentation: frame 45's end contrasts of 8 and 0 grey levels put the head on the
    # tail loop (features._IMAGE_MIN), and frame 47's far points, both on the loop, gave
    # way to the one thick tip (untracked: "head and tail cannot be told apart").
    poses, grays = cstart
    bl = 105.0  # snout to tail tip in frame 0, read off the frame (px)
    for i in range(40, 60):
        p = poses[i]
        assert p is not None, i
        eyes = _eyes(grays[i])
        assert np.hypot(*(p.head - eyes)) < 0.15 * bl, (i, p.head, eyes)
        # the tail tip can curl up close to the head, but never nearer to the eyes
        assert np.hypot(*(p.tail - eyes)) > np.hypot(*(p.head - eyes)), (i, p.tail, eyes)


def test_larva_cstart_tail_reaches_its_faint_tip(cstart) -> None:
    # The last third of the tail is only some 20-40 grey levels off the dish; read by eye
    # from 5x crops: the tip in frame 0 at (224, 87). In frame 54 the tail fades out over
    # some 14 px: the hand label (data/labels, LABELS.md) sits where the dark tail ends,
    # (134, 96), a by-eye reading of an 8x crop where its faint streak ends, (121, 90).
    # The tip there is anywhere on that fading stretch: within 0.08 BL of the segment
    # between the two readings, and not short of where the dark tail ends.
    poses, _ = cstart
    bl = 105.0
    p = poses[0]
    assert np.hypot(*(p.tail - np.array((224.0, 87.0)))) < 0.08 * bl, (0, p.tail)
    dark_end, faint_end = np.array((134.0, 96.0)), np.array((121.0, 90.0))
    tail = poses[54].tail
    d = faint_end - dark_end
    t = float(np.clip((tail - dark_end) @ d / (d @ d), 0.0, 1.0))
    assert np.hypot(*(tail - (dark_end + t * d))) < 0.08 * bl, (54, tail)
    body = poses[54].center - dark_end
    assert (tail - dark_end) @ body < 0.08 * bl * np.linalg.norm(body), (54, tail, "short of the dark end")


def test_stytra_head_restrained_tail_tip(shared_data: Path) -> None:
    # The head is fixed at the right, the tail beats to the left; its tip is faint. Hand
    # read by eye from a 5x crop of frame 40: the tip at (23, 50). The capture's tail sat mid-tail.
    poses, _ = _capture(shared_data / "video" / "stytra-head-restrained-tail.mp4", CaptureParams())
    p = poses[40]
    assert p is not None
    assert np.hypot(*(p.tail - np.array([23.0, 50.0]))) < 8.0, p.tail
    tracked = [q for q in poses.values() if q is not None]
    assert np.median([q.tail[0] for q in tracked]) < 35  # the tip, near the frame's left edge


def test_trout_rear_junctions_on_the_pectoral_fin_base(shared_data: Path) -> None:
    # The capture put one rear junction on the caudal peduncle in 50 of 57 frames (e.g.
    # frame 30, jun_br at (500, 292)): a rear junction lies at the rear of the pectoral
    # fin's base, within a quarter of the body length behind the fin tip.
    poses, _ = _capture(shared_data / "video" / "trout.avi", CaptureParams())
    bad = []
    for i, p in poses.items():
        if p is None:
            continue
        ht = p.tail - p.head
        for fin, jun in (("l_fin", "jun_bl"), ("r_fin", "jun_br")):
            # fraction of the way from head to tail
            a_fin, a_jun = (float((getattr(p, n) - p.head) @ ht) / float(ht @ ht) for n in (fin, jun))
            if a_jun > 0.5 or a_jun - a_fin > 0.3:
                bad.append((i, jun, round(a_fin, 2), round(a_jun, 2)))
    assert not bad, bad
    p = poses[30]
    assert min(np.hypot(*(p.jun_br - (500.0, 292.0))), np.hypot(*(p.jun_bl - (500.0, 292.0)))) > 100
    # At full scale too (the CLI default; tests/capture/test_real_clips.py checks scale
    # 0.5): the junctions on the fore body and steady. Before (issue 12): rear junctions
    # up to 0.46 of the chord back (frame 47), jumps of up to 0.26 BL between frames.
    bl = 423.3  # the labelled body length (tests/capture/data/labels/trout.json)
    names = ("jun_tl", "jun_tr", "jun_bl", "jun_br")
    for i, p in poses.items():
        ht = p.tail - p.head
        a = [float((getattr(p, n) - p.head) @ ht) / float(ht @ ht) for n in names]
        assert max(a) < 0.33, (i, a)
    pts = np.array([[getattr(poses[i], n) for n in names] for i in sorted(poses)])
    assert np.linalg.norm(np.diff(pts, axis=0), axis=2).max() / bl < 0.05
