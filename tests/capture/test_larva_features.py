"""extract_features with the grey image (``image=``, ``prev_head=``) on analytic larvae.

A larval zebrafish seen from above: a blunt, dark head (eyes, brain), a paler trunk, and a
last third of tail only ``faint`` grey levels off the background, which a threshold does
not segment. The larva is drawn (4x supersampled, then noise) along a circular-arc midline
of known total turn, so its snout and tail tip are known exactly; the silhouette is the
thresholded image's largest component, as the capture's segmentation gives it.
Errors are in % of the body length (BL).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fishmocap.capture.features import extract_features
from fishmocap.capture.pipeline import CaptureParams
from fishmocap.io.videocapture import capture_video
from fishmocap.synth import SCENES, generate_fish_video
from fishmocap.synth.score import score_capture


def _arc_chord(turn: float) -> float:
    """Head-to-tail distance of a circular arc of unit length and total turn ``turn``."""
    return 1.0 if turn == 0 else 2.0 * np.sin(turn / 2.0) / turn


def draw_larva(
    *,
    bl: float = 120.0,
    turn: float = 0.0,
    angle: float = 0.3,
    dark: bool = True,
    faint: float = 30.0,
    noise: float = 4.0,
    size: int = 320,
    seed: int = 0,
    head_at: tuple[float, float] | None = None,
    floor: np.ndarray | None = None,
    faint_from: float = 0.66,
    eyes: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(grey image, silhouette contour (K, 2), snout, tail tip) of a larva.

    ``turn``: the midline's total turn (radians; a C-bend); ``faint``: grey levels
    between the last third of the tail and the background; ``dark``: a dark larva on a
    light background (backlit dish) or a bright one on a dark background; ``head_at``:
    the snout there (default: the larva centred); ``faint_from``: where the faint part
    starts (fraction of the body from the snout); ``eyes``: the head as a larva's two
    dark eyes either side of the midline with pale tissue between and ahead of them (the
    silhouette two lobes and a notch; the returned snout is then the midline at the eyes'
    front edges, as the real clips are labelled); ``floor``: (size, size) float32 grey
    levels added to the background (a texture), the larva drawn over it.
    """
    z = 4
    u = np.linspace(0.0, 1.0, 400)
    phi = angle + turn * u
    step = np.diff(u, prepend=0.0) * bl
    mid = np.cumsum(np.c_[np.cos(phi) * step, np.sin(phi) * step], axis=0)
    if head_at is None:
        mid += np.array([size / 2, size / 2]) - 0.5 * (mid.min(0) + mid.max(0))
    else:
        mid += np.asarray(head_at, np.float64) - mid[0]
    nrm = np.c_[-np.sin(phi), np.cos(phi)]
    w_head = 0.075 * bl  # half-width of the head (eyes included)
    half = np.where(
        u < 0.08,
        w_head * np.sqrt(np.clip(1 - ((0.08 - u) / 0.08) ** 2, 0.05, 1)),  # blunt rounded snout
        np.interp(u, [0.08, 0.22, 0.3, 0.66, 1.0], [w_head, w_head, 0.05 * bl, 0.02 * bl, 0.012 * bl]),
    )
    bg, body, head = (215.0, 120.0, 45.0) if dark else (25.0, 150.0, 230.0)
    tail_level = bg - faint if dark else bg + faint
    level = np.where(u < 0.22, head, np.where(u < faint_from, body, tail_level))
    img = np.full((size * z, size * z), bg, np.float32)
    cover = np.zeros_like(img)
    for i in range(len(u) - 1):
        quad = np.array(
            [
                mid[i] + half[i] * nrm[i],
                mid[i + 1] + half[i + 1] * nrm[i + 1],
                mid[i + 1] - half[i + 1] * nrm[i + 1],
                mid[i] - half[i] * nrm[i],
            ]
        )
        q = np.round(quad * z * 16).astype(np.int32)
        cv2.fillConvexPoly(img, q, float(level[i]), cv2.LINE_8, 4)
        cv2.fillConvexPoly(cover, q, 1.0, cv2.LINE_8, 4)
    if eyes:  # pale tissue ahead of and between two dark eyes
        pale = bg - 0.25 * (bg - body) if dark else bg + 0.25 * (body - bg)
        ue, re = 0.075, 0.035  # the eyes' centre along the body, their radius (×bl)
        k = int(np.searchsorted(u, ue))
        for i in range(k):
            quad = np.array(
                [
                    mid[i] + half[i] * nrm[i],
                    mid[i + 1] + half[i + 1] * nrm[i + 1],
                    mid[i + 1] - half[i + 1] * nrm[i + 1],
                    mid[i] - half[i] * nrm[i],
                ]
            )
            cv2.fillConvexPoly(img, np.round(quad * z * 16).astype(np.int32), float(pale), cv2.LINE_8, 4)
        ie = int(np.searchsorted(u, ue))
        for side in (1.0, -1.0):
            ctr = mid[ie] + side * 0.045 * bl * nrm[ie]
            cv2.circle(
                img,
                tuple(int(v) for v in np.round(ctr * z * 16)),
                int(re * bl * z * 16),
                float(head),
                -1,
                cv2.LINE_8,
                4,
            )
        front = mid[int(np.searchsorted(u, ue - re))].copy()
    img = cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)
    if floor is not None:  # the floor shows where the larva does not cover it
        img += floor * (1.0 - cv2.resize(cover, (size, size), interpolation=cv2.INTER_AREA))
    img += np.random.default_rng(seed).normal(0.0, noise, img.shape).astype(np.float32)
    gray = np.clip(np.round(img), 0, 255).astype(np.uint8)
    # The segmentation's silhouette: half way between background and trunk (the faint
    # tail stays out), opened like the capture's mask.
    thr = 0.5 * (bg + body)
    mask = ((gray < thr) if dark else (gray > thr)).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3)))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask)
    keep = (lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)
    cs, _ = cv2.findContours(keep, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(cs, key=cv2.contourArea)[:, 0, :].astype(np.float64)
    return gray, contour, front if eyes else mid[0].copy(), mid[-1].copy()


def _err(p: np.ndarray, q: np.ndarray, bl: float) -> float:
    return float(np.hypot(*(p - q))) / bl


@pytest.mark.parametrize(
    ("bl", "dark"),
    [(120.0, True), (56.0, False)],  # the real C-start clip's larva; the bright 56 px one
)
@pytest.mark.parametrize("faint", [20.0, 40.0])
def test_faint_tail_is_followed_to_its_tip(bl, dark, faint):
    head_err, tail_err = [], []
    for k, turn in enumerate((0.0, 0.0, 1.5, 1.5)):
        gray, contour, snout, tip = draw_larva(
            bl=bl, turn=turn, dark=dark, faint=faint, seed=k, angle=0.3 + k
        )
        p = extract_features(contour, image=gray)
        # without the grey image the tail stops where the silhouette does, a third short
        short = extract_features(contour)
        assert _err(short.tail, tip, bl) > 0.2
        head_err.append(_err(p.head, snout, bl))
        tail_err.append(_err(p.tail, tip, bl))
        # the medial axis runs on to the tip: its length is the body's
        axis_len = float(np.sum(np.hypot(*np.diff(p.medial_axis, axis=0).T)))
        assert abs(axis_len / bl - 1.0) < 0.08, (k, axis_len)
    assert np.median(tail_err) < 0.035 and max(tail_err) < 0.06, np.round(tail_err, 3)
    assert np.median(head_err) < 0.03 and max(head_err) < 0.05, np.round(head_err, 3)


def test_head_on_the_snout_at_the_midline():
    # The blunt head's far point is a corner of the outline; the head point is the snout
    # on the midline (straight larva, many orientations).
    errs = []
    for k, angle in enumerate(np.linspace(0.0, 2 * np.pi, 12, endpoint=False)):
        gray, contour, snout, tip = draw_larva(angle=angle, seed=k, faint=60.0)
        p = extract_features(contour, image=gray)
        errs.append(_err(p.head, snout, 120.0))
    assert np.median(errs) < 0.015 and max(errs) < 0.04, np.round(errs, 3)


def test_c_bend_down_to_head_tail_0_4_bl_keeps_the_head():
    """A C-start: the larva curls from straight to head-to-tail 0.4 BL and back, frame by
    frame as the capture passes prev_m_dir and prev_head; the head stays on the snout."""
    bl = 120.0
    turns = np.r_[np.linspace(0.0, 4.25, 12), np.linspace(4.25, 0.0, 8)[1:]]
    assert _arc_chord(4.25) < 0.41
    prev_m = prev_h = None
    errs = []
    for i, turn in enumerate(turns):
        gray, contour, snout, tip = draw_larva(bl=bl, turn=float(turn), angle=0.3 - 0.5 * turn, seed=i)
        p = extract_features(contour, image=gray, prev_m_dir=prev_m, prev_head=prev_h)
        errs.append(_err(p.head, snout, bl))
        assert errs[-1] < 0.07, (i, turn, p.head, snout)  # on the head, never the curled tail
        assert _err(p.tail, snout, bl) > 0.3, (i, turn)
        prev_m, prev_h = p.m_dir, p.head
    assert np.median(errs) < 0.04, np.round(errs, 3)  # 1.5 % is the target: not met when curled (the report)


def test_c_bend_without_the_image_keeps_the_head_by_continuity():
    # The same C-start, contours only (pictures, or a caller without frames): the head
    # still does not jump onto the curled tail, by continuity of its position.
    bl = 120.0
    turns = np.linspace(0.0, 4.25, 14)
    prev_m = prev_h = None
    for i, turn in enumerate(turns):
        _, contour, snout, tip = draw_larva(
            bl=bl, turn=float(turn), angle=0.3 - 0.5 * turn, seed=i, faint=80.0
        )
        p = extract_features(contour, prev_m_dir=prev_m, prev_head=prev_h)
        assert _err(p.head, snout, bl) < 0.1, (i, turn, p.head, snout)  # a swap: > 0.4
        prev_m, prev_h = p.m_dir, p.head


def test_bad_image_and_prev_head_raise_value_error():
    gray, contour, _, _ = draw_larva()
    with pytest.raises(ValueError, match="image"):
        extract_features(contour, image=gray.astype(np.float32))
    with pytest.raises(ValueError, match="image"):
        extract_features(contour, image=np.dstack([gray] * 3))
    with pytest.raises(ValueError, match="prev_head"):
        extract_features(contour, prev_head=np.array([np.nan, 1.0]))


def _textured(bl: float, dark: bool, amp: float, faint: float, k: int):
    """A larva over a mottled floor (``amp`` grey levels, blotches ~2 px: the dish's fixed
    pattern in the real clips at scale 0.5) and that floor alone, as a seeded background
    model holds it (the floor plus a little noise)."""
    rng = np.random.default_rng(100 + k)
    z = cv2.GaussianBlur(rng.standard_normal((320, 320)).astype(np.float32), (0, 0), 2.0)
    z *= amp / z.std()
    gray, contour, snout, tip = draw_larva(
        bl=bl, turn=(0.0, 1.2, -1.5)[k % 3], angle=0.3 + k, faint=faint, seed=k, floor=z, dark=dark
    )
    base = 215.0 if dark else 25.0
    bg = np.clip(np.round(base + z + rng.normal(0.0, 1.0, z.shape)), 0, 255).astype(np.uint8)
    return gray, bg, contour, snout, tip


@pytest.mark.parametrize(
    ("bl", "dark", "faint"),
    [(120.0, True, 20.0), (60.0, False, 30.0)],  # the C-start's larva; a bright one at half scale
)
def test_faint_tail_over_a_textured_floor_is_traced_against_the_background(bl, dark, faint):
    # On a mottled floor (±12 grey levels) the ridge of a faint tail (20-30 levels) is
    # within the floor's own ridges: traced on the frame alone it stops at the silhouette
    # (a third of the body short). Traced on the frame's difference from the background
    # model (``background=``, what the capture passes), the floor is gone and the tail
    # is followed to its tip. (Before issue 12's larva work: no ``background``, tails
    # cut short on cstart-full-1024 and 3fish, 13.7 and 19.1 % BL in the median.)
    plain, traced = [], []
    for k in range(6):
        gray, bg, contour, snout, tip = _textured(bl, dark, 12.0, faint, k)
        plain.append(_err(extract_features(contour, image=gray).tail, tip, bl))
        p = extract_features(contour, image=gray, background=bg)
        traced.append(_err(p.tail, tip, bl))
        assert _err(p.head, snout, bl) < 0.06, k
    assert np.median(plain) > 0.2, np.round(plain, 3)
    assert np.median(traced) < 0.035 and max(traced) < 0.06, np.round(traced, 3)


def test_background_of_another_size_raises_value_error():
    gray, contour, _, _ = draw_larva()
    with pytest.raises(ValueError, match="background"):
        extract_features(contour, image=gray, background=gray[:-1])


@pytest.mark.parametrize("faint", [60.0, 150.0])
def test_head_between_the_eyes_on_the_midline(faint):
    # A larva's two dark eyes make the silhouette's head two lobes with a notch between
    # them: its far point is a lobe's corner, 4-7 % BL off the snout. The head is the
    # midline at the eyes' front edges (how the real clips are labelled), also when the
    # tail end is about as dark as the head (``faint`` 150: the grey image cannot say
    # which end is the head, as on stytra's head-restrained larva). Before (issue 12):
    # 4.3-6.7 % BL with the dark tail, the head-restrained clip's head 3.8 % in the median.
    errs = []
    for k, angle in enumerate(np.linspace(0.0, 2 * np.pi, 12, endpoint=False)):
        gray, contour, snout, _ = draw_larva(angle=angle, seed=k, faint=faint, eyes=True)
        errs.append(_err(extract_features(contour, image=gray).head, snout, 120.0))
    assert np.median(errs) < 0.015 and max(errs) < 0.025, np.round(errs, 3)


@pytest.mark.parametrize(
    "cell",
    [
        "larva",
        pytest.param(
            "larva-c-bend",
            marks=pytest.mark.xfail(
                strict=True,
                reason=(
                    "issue 12, open: head median 1.57 % BL against 1.5 % (p95 3.7 %, no swaps): the "
                    "snout's line is the chord of a bent head; 1.44 % with the plain median seed"
                ),
            ),
        ),
    ],
)
def test_generated_larva_head_and_tail_on_the_truth(cell, tmp_path):
    # The scene matrix's larva (bright, 56 px, its last third of tail 20-40 grey levels
    # over a dark dish; straight swimming and C-bends), captured as a user would and scored
    # against the generator's exact snout and tail tip. Before (issue 12, seed 731, 4 s):
    # head 8.2 % BL median: in colour, the larva's 1-2 % tint against the dark floor made
    # the acquisition call it "coloured" and follow it as a dark fish, whose mask was the
    # dark floor around it with the larva a filled hole (twice its area); tails 1.6 px
    # short of the tip (the trace stopped where its look-ahead window left the tail).
    sc = SCENES[cell]
    video = generate_fish_video(
        tmp_path / f"{cell}.mp4",
        width=320,
        height=320,
        seconds=2.0,
        seed=923,
        body_length=sc.body_length,
        scene=sc,
    )
    motion = capture_video(str(video.path), CaptureParams(background="median"), progress=False)
    s = score_capture(motion, video.truth, body_length=video.body_length, skip_seconds=0.5)
    assert s.tracked_fraction >= 0.99 and s.head_tail_swaps == 0, s
    assert s.head_median <= 0.015 and s.head_p95 <= 0.04, s
    assert s.tail_median <= 0.015 and s.tail_p95 <= 0.04, s


@pytest.mark.parametrize("angle", [0.0, 0.5, 2.0])
def test_trace_ends_on_the_tip(angle):
    # A faint straight tail (1.5 px wide, 25 grey levels over a dark dish, sensor noise 2)
    # traced from inside: the trace ends on its tip, where the ridge falls to half its
    # height. Before: 1.2-1.8 px short (its look-ahead window of 8 px left the tail first).
    from fishmocap.capture.tailtrace import grey_crop, trace_tail

    z, size = 8, 96
    u = np.array([np.cos(angle), np.sin(angle)])
    start = np.array([48.0, 48.0]) - 25.0 * u
    tip = start + 50.0 * u
    big = np.zeros((size * z, size * z), np.float32)
    n = 0.75 * np.array([-u[1], u[0]])  # a square-ended band 1.5 px wide
    quad = np.array([start + n, tip + n, tip - n, start - n])
    cv2.fillConvexPoly(big, np.round(((quad + 0.5) * z - 0.5) * 16).astype(np.int32), 25.0, cv2.LINE_8, 4)
    errs = []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        img = 25.0 + cv2.resize(big, (size, size), interpolation=cv2.INTER_AREA)
        gray = np.clip(np.round(img + rng.normal(0, 2.0, img.shape)), 0, 255).astype(np.uint8)
        bg = np.clip(np.round(25.0 + rng.normal(0, 0.5, img.shape)), 0, 255).astype(np.uint8)
        from_ = start + 10.0 * u
        crop = grey_crop(
            gray, np.array([from_, tip + 10 * u]), 14.0, from_[None], polarity=-1.0, background=bg
        )
        pts = trace_tail(crop, from_, u, axis_length=60.0, half_width=1.0)
        errs.append(float((pts[-1] - tip) @ u))
    assert max(abs(e) for e in errs) < 0.7, np.round(errs, 2)
