"""Signed errors of the real clips' captured head and tail against their hand labels (issue 12).

``benchmarks/real_clips.py`` gives the distance of each captured point from its label;
this splits it, per labelled frame, into the component **along** the body (positive:
the captured point lies beyond the label, ahead of the snout / past the tail's end) and
**across** it (positive: to the fish's left in the image, i.e. the body axis turned 90°
counter-clockwise on screen), in % of the clip's body length, so a systematic offset
(always ahead, always to one side) shows apart from noise. The body axis is the
labelled tail → head chord (the capture's where the frame has no tail label). The last
line per clip is the median of each signed component and the median chord length of
the capture and of the labels (in BL).

Optionally ``--sheet DIR`` writes ``signed-<clip>-<point>.png``: every labelled frame
cropped around the label at 6× (nearest neighbour, contrast-stretched), the label as a
green ring, the capture as a red cross.

    python benchmarks/real_clips_signed.py [--data ../shared/data] [--clips stytra-arena ...] [--sheet /tmp/x]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from real_clips import LABELS, capture_clip  # noqa: E402

from fishmocap.io.sources import open_source  # noqa: E402
from fishmocap.synth.score import load_labels  # noqa: E402


def signed_rows(lab, motion) -> list[dict[str, float]]:
    """Per labelled, tracked frame: along/across components of head and tail, % BL."""
    got = {f.index: f for f in motion.frames}
    bl = lab.body_length
    rows = []
    for i, pts in sorted(lab.points.items()):
        f = got.get(i)
        if f is None or f.pose is None or "head" not in pts:
            continue
        p = f.pose
        ax = pts["head"] - pts["tail"] if "tail" in pts else p.head - p.tail
        ax = ax / np.hypot(*ax)
        left = np.array([ax[1], -ax[0]])  # image y down: (x, y) → (y, -x) turns it left on screen
        row: dict[str, float] = {"frame": i}
        dh = p.head - pts["head"]
        row["head_along"], row["head_across"] = 100 * (dh @ ax) / bl, 100 * (dh @ left) / bl
        if "tail" in pts:
            dt = p.tail - pts["tail"]
            row["tail_along"], row["tail_across"] = -100 * (dt @ ax) / bl, 100 * (dt @ left) / bl
            row["len_capture"] = float(np.hypot(*(p.head - p.tail))) / bl
            row["len_label"] = float(np.hypot(*(pts["head"] - pts["tail"]))) / bl
        rows.append(row)
    return rows


def eyes_point(gray: np.ndarray, head: np.ndarray, heading: np.ndarray, length: float) -> np.ndarray | None:
    """LABELS.md's larval head, from the pixels alone (not the capture's silhouette): on
    the midline between the two eyes, 1 px ahead of their front edges.

    The eyes: of the blobs darker than half way (else 0.6, 0.7, 0.8 of the way) from the
    background (the window's border median) to the window's darkest pixel, within
    0.22 L of a point 0.08 L behind ``head``, the largest pair side by side across
    ``heading`` (|cos| < 0.6), of alike size (area ratio < 3), 0.06-0.3 L apart; their
    front edge the farthest blob pixel along ``heading`` plus half a pixel. None where
    no such pair is found. ``head``/``heading`` only place the window and give the
    direction (here the hand label and the labelled chord).
    """
    r = max(6.0, 0.22 * length)
    c = head - 0.08 * length * heading
    h, w = gray.shape
    x0, y0 = max(int(c[0] - r), 0), max(int(c[1] - r), 0)
    x1, y1 = min(int(c[0] + r) + 1, w), min(int(c[1] + r) + 1, h)
    img = cv2.GaussianBlur(gray[y0:y1, x0:x1].astype(np.float32), (0, 0), 0.7)
    border = np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]])
    v = float(np.median(border)) - img
    for level in _EYE_LEVELS:
        q = _eye_pair(v, level, length, heading, (x0, y0))
        if q is not None:
            return q
    return None


_EYE_LEVELS = (0.5, 0.6, 0.7, 0.8)  # the first that parts the eyes from each other and the trunk


def _eye_pair(v: np.ndarray, level: float, length: float, heading: np.ndarray, o: tuple[int, int]):
    x0, y0 = o
    mask = (v >= level * float(v.max())).astype(np.uint8)
    n, lbl, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    best = None
    for i in range(1, n):
        for j in range(i + 1, n):
            a0, a1 = int(stats[i, cv2.CC_STAT_AREA]), int(stats[j, cv2.CC_STAT_AREA])
            if min(a0, a1) < 2 or max(a0, a1) > 3 * min(a0, a1):
                continue
            sep = cents[j] - cents[i]
            d = float(np.hypot(*sep))
            if not 0.06 * length <= d <= 0.3 * length or abs(float(sep @ heading)) / d > 0.6:
                continue
            if best is None or a0 + a1 > best[0]:
                best = (a0 + a1, i, j)
    if best is None:
        return None
    ys, xs = np.nonzero((lbl == best[1]) | (lbl == best[2]))
    front = float((np.c_[xs + x0, ys + y0] @ heading).max()) + 0.5 + 1.0
    mid = 0.5 * (cents[best[1]] + cents[best[2]]) + (x0, y0)
    return mid + (front - float(mid @ heading)) * heading


def eyes_rows(data: Path, lab, motion) -> list[tuple[int, float, float, float, float]]:
    """Per labelled frame: (frame, label→eyes point along, across, capture→eyes point along,
    across), % BL, the axis the labelled chord (the capture's where no tail label). The
    label is the hand reading (``head_hand`` where the head was re-placed, :func:`relabel`)."""
    got = {f.index: f for f in motion.frames}
    bl = lab.body_length
    out = []
    src = open_source(str(data / lab.source))
    try:
        for fr in src:
            pts = lab.points.get(fr.index)
            f = got.get(fr.index)
            if not pts or "head" not in pts or f is None or f.pose is None:
                continue
            p = f.pose
            ax = pts["head"] - pts["tail"] if "tail" in pts else p.head - p.tail
            ax = ax / np.hypot(*ax)
            left = np.array([ax[1], -ax[0]])
            g = fr.image if fr.image.ndim == 2 else cv2.cvtColor(fr.image, cv2.COLOR_RGB2GRAY)
            hand = pts.get("head_hand", pts["head"])  # the hand reading, where re-placed since
            q = eyes_point(g, hand, ax, bl)
            if q is None:
                continue
            dl, dc = hand - q, p.head - q
            out.append((fr.index, *(100 * np.array([dl @ ax, dl @ left, dc @ ax, dc @ left]) / bl)))
    finally:
        src.close()
    return out


def relabel(data: Path, lab, motion) -> None:
    """Rewrite ``<clip>.json``: each head label where the eyes' point is found moves to it
    (the hand reading stays, as ``head_hand``); ``body_length_px`` is recomputed as
    LABELS.md defines it (the 90th percentile of the labelled head-to-tail distance)."""
    path = LABELS / f"{lab.clip}.json"
    doc = json.loads(path.read_text())
    got = {f.index: f for f in motion.frames}
    src = open_source(str(data / lab.source))
    eyes: dict[int, np.ndarray] = {}
    try:
        for fr in src:
            pts = lab.points.get(fr.index)
            f = got.get(fr.index)
            if not pts or "head" not in pts:
                continue
            ref = (
                pts["tail"]
                if "tail" in pts
                else (f.pose.tail if f is not None and f.pose is not None else None)
            )
            if ref is None:
                continue
            ax = (pts["head"] - ref) / np.hypot(*(pts["head"] - ref))
            g = fr.image if fr.image.ndim == 2 else cv2.cvtColor(fr.image, cv2.COLOR_RGB2GRAY)
            q = eyes_point(g, pts["head"], ax, lab.body_length)
            if q is not None:
                eyes[fr.index] = q
    finally:
        src.close()
    out = []
    for e in doc["labels"]:
        if e["point"] == "head_hand":
            continue
        if e["point"] == "head" and e["frame"] in eyes:
            hand = lab.points[e["frame"]].get("head_hand", np.array([e["x"], e["y"]]))
            q = eyes[e["frame"]]
            out.append(
                {"frame": e["frame"], "point": "head", "x": round(float(q[0]), 1), "y": round(float(q[1]), 1)}
            )
            out.append({"frame": e["frame"], "point": "head_hand", "x": float(hand[0]), "y": float(hand[1])})
        else:
            out.append(e)
    doc["labels"] = out
    heads = {e["frame"]: np.array([e["x"], e["y"]]) for e in out if e["point"] == "head"}
    tails = {e["frame"]: np.array([e["x"], e["y"]]) for e in out if e["point"] == "tail"}
    chords = [float(np.hypot(*(heads[i] - tails[i]))) for i in heads if i in tails]
    doc["body_length_px"] = round(float(np.percentile(chords, 90)), 1)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(path)
    print(
        f"  {path.name}: {len(eyes)} head labels re-placed at the eyes' point, body_length_px "
        f"{lab.body_length:.1f} -> {doc['body_length_px']:.1f}"
    )


def sheet(data: Path, lab, motion, point: str, out: Path, *, half: int = 16, zoom: int = 6) -> None:
    got = {f.index: f for f in motion.frames}
    tiles = []
    src = open_source(str(data / lab.source))
    try:
        for fr in src:
            pts = lab.points.get(fr.index)
            if not pts or point not in pts:
                continue
            img = fr.image if fr.image.ndim == 3 else cv2.cvtColor(fr.image, cv2.COLOR_GRAY2RGB)
            c = pts[point]
            x0, y0 = max(int(c[0]) - half, 0), max(int(c[1]) - half, 0)
            crop = img[y0 : y0 + 2 * half, x0 : x0 + 2 * half].astype(np.float32)
            g = crop.mean(axis=2)
            lo, hi = np.percentile(g, 1), np.percentile(g, 99)
            crop = np.clip((crop - lo) / (hi - lo + 1e-6) * 255, 0, 255).astype(np.uint8)
            big = cv2.resize(crop, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_NEAREST)

            def at(p: np.ndarray, x0: int = x0, y0: int = y0) -> tuple[int, int]:
                return (int(round((p[0] - x0 + 0.5) * zoom)), int(round((p[1] - y0 + 0.5) * zoom)))

            cv2.circle(big, at(c), 6, (0, 220, 0), 1, cv2.LINE_AA)
            f = got.get(fr.index)
            if f is not None and f.pose is not None:
                cv2.drawMarker(big, at(getattr(f.pose, point)), (255, 0, 0), cv2.MARKER_CROSS, 12, 1)
            cv2.putText(big, str(fr.index), (2, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1)
            tiles.append(cv2.copyMakeBorder(big, 0, 2, 0, 2, cv2.BORDER_CONSTANT, value=(255, 255, 255)))
    finally:
        src.close()
    if not tiles:
        return
    h = max(t.shape[0] for t in tiles)
    w = max(t.shape[1] for t in tiles)
    tiles = [cv2.copyMakeBorder(t, 0, h - t.shape[0], 0, w - t.shape[1], cv2.BORDER_CONSTANT) for t in tiles]
    while len(tiles) % 5:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.vstack([np.hstack(tiles[r : r + 5]) for r in range(0, len(tiles), 5)])
    cv2.imwrite(str(out / f"signed-{lab.clip}-{point}.png"), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--data", type=Path, default=Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
    )
    ap.add_argument("--clips", nargs="+", default=["stytra-arena", "stytra-free-swim-crop"])
    ap.add_argument("--sheet", type=Path, default=None)
    ap.add_argument("--eyes", action="store_true", help="larvae: both against the eyes' point too")
    ap.add_argument(
        "--relabel",
        action="store_true",
        help="with --eyes: re-place the clip's head labels at the eyes' point (the hand reading kept "
        "as head_hand, a reference point), recompute body_length_px, rewrite the label file",
    )
    args = ap.parse_args(argv)
    keys = ("head_along", "head_across", "tail_along", "tail_across", "len_capture", "len_label")
    for clip in args.clips:
        lab = load_labels(LABELS / f"{clip}.json")
        if not (args.data / lab.source).exists():
            print(f"{clip}: {args.data / lab.source} missing, skipped")
            continue
        motion = capture_clip(args.data, lab)
        rows = signed_rows(lab, motion)
        print(f"{clip} (BL {lab.body_length:.1f} px), % BL:  frame  " + "  ".join(keys))
        for r in rows:
            print(f"  {int(r['frame']):5d}  " + "  ".join(f"{r.get(k, np.nan):+11.2f}" for k in keys))
        med = [np.nanmedian([r.get(k, np.nan) for r in rows]) for k in keys]
        print("  median " + "  ".join(f"{m:+11.2f}" for m in med))
        if args.eyes:
            er = eyes_rows(args.data, lab, motion)
            print(
                f"  the eyes' point (LABELS.md's larval head), found in {len(er)} frames, % BL: "
                "frame  hand-label along across  capture along across"
            )
            for r in er:
                print(f"  {r[0]:5d}  " + "  ".join(f"{v:+7.2f}" for v in r[1:]))
            if er:
                a = np.array([r[1:] for r in er])
                print(
                    f"  median |label - eyes| {np.median(np.hypot(a[:, 0], a[:, 1])):.2f}  "
                    f"|capture - eyes| {np.median(np.hypot(a[:, 2], a[:, 3])):.2f}"
                )
            if args.relabel:
                relabel(args.data, lab, motion)
        if args.sheet:
            args.sheet.mkdir(parents=True, exist_ok=True)
            for point in ("head", "tail"):
                sheet(args.data, lab, motion, point, args.sheet)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
