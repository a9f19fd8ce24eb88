"""Side-by-side layout: common height, even sizes, captions, alpha over the background."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.render.compose import ComposeError, side_by_side


def test_common_height_even_size_and_placement() -> None:
    left = np.full((101, 150, 3), 10, np.uint8)  # the source frame sets the height
    right = np.zeros((50, 40, 4), np.uint8)
    right[..., 1] = 200
    right[..., 3] = 255
    out = side_by_side(left, right, captions=[None, None], gap=6, background=(255, 0, 255))
    # right scaled 50 → 101 rows: 40 × 101/50 = 81 columns; 150 + 6 + 81 = 237 → 238
    assert out.shape == (102, 238, 3) and out.dtype == np.uint8
    assert (out[:101, :150] == 10).all()
    assert (out[:101, 150:156] == (255, 0, 255)).all()  # the gap
    assert (out[:101, 156:237] == (0, 200, 0)).all()
    assert (out[101] == (255, 0, 255)).all() and (out[:, 237] == (255, 0, 255)).all()  # padding


def test_transparent_pixels_show_the_background() -> None:
    a = np.zeros((20, 20, 4), np.uint8)
    a[..., 0] = 255
    a[:, 10:, 3] = 128
    out = side_by_side(a, captions=[None], background=(0, 0, 255))
    assert tuple(out[5, 2]) == (0, 0, 255)
    np.testing.assert_allclose(out[5, 15], (128, 0, 127), atol=1)


def test_captions_mark_the_top_left_corner_only() -> None:
    img = np.full((200, 300, 3), 255, np.uint8)
    plain = side_by_side(img, img, captions=["", ""], gap=0)
    captioned = side_by_side(img, img, gap=0)  # default: 'capture', 'retargeted'
    changed = (plain != captioned).any(axis=2)
    rows, cols = np.nonzero(changed)
    assert rows.max() < 40
    assert changed[:, :300].any() and changed[:, 300:].any()  # one caption per panel
    assert not changed[:, 150:300].any() and not changed[:, 450:].any()


def test_errors() -> None:
    with pytest.raises(ComposeError, match="at least one"):
        side_by_side()
    with pytest.raises(ComposeError, match="captions"):
        side_by_side(np.zeros((4, 4, 3), np.uint8), captions=["a", "b"])
    with pytest.raises(ComposeError, match="uint8"):
        side_by_side(np.zeros((4, 4, 3), np.float32))


# ------------------------------------------------------------- the previous implementation
# side_by_side was rewritten to write straight into the output (integer "over", no float
# copies); this is the old float code, kept as the reference the new one must reproduce.


def _old_as_rgb(arr: np.ndarray, background: np.ndarray) -> np.ndarray:
    if arr.ndim == 2:
        return np.repeat(arr[:, :, None], 3, axis=2)
    if arr.shape[2] == 3:
        return arr
    a = arr[:, :, 3:4].astype(np.float32) / 255.0
    out = arr[:, :, :3].astype(np.float32) * a + background.astype(np.float32) * (1.0 - a)
    return (out + 0.5).astype(np.uint8)


def _old_side_by_side(*panels, captions=None, height=None, gap=8, background=(255, 255, 255)):
    import cv2

    from fishmocap.render.compose import DEFAULT_CAPTIONS, _caption

    bg = np.asarray(background, dtype=np.uint8).reshape(3)
    if captions is None:
        captions = DEFAULT_CAPTIONS if len(panels) == 2 else [None] * len(panels)
    rgb = [_old_as_rgb(np.asarray(p), bg) for p in panels]
    target_h = int(height) if height is not None else rgb[0].shape[0]
    scaled = []
    for img, cap in zip(rgb, captions, strict=True):
        h, w = img.shape[:2]
        new_w = max(1, int(round(w * target_h / h)))
        if (new_w, target_h) != (w, h):
            interp = cv2.INTER_AREA if target_h < h else cv2.INTER_LINEAR
            img = cv2.resize(img, (new_w, target_h), interpolation=interp)
        else:
            img = img.copy()
        if cap:
            _caption(img, str(cap))
        scaled.append(img)
    total_w = sum(s.shape[1] for s in scaled) + gap * (len(scaled) - 1)
    out = np.empty((target_h + target_h % 2, total_w + total_w % 2, 3), np.uint8)
    out[:] = bg
    x = 0
    for s in scaled:
        out[:target_h, x : x + s.shape[1]] = s
        x += s.shape[1] + gap
    return out


def _rgba(rng, h: int, w: int, *, opaque: bool = False) -> np.ndarray:
    img = rng.integers(0, 256, size=(h, w, 4), dtype=np.uint8)
    img[: h // 3, :, 3] = 255  # fully opaque, fully transparent and partial bands
    img[h // 3 : h // 2, :, 3] = 0
    if opaque:
        img[..., 3] = 255
    return img


@pytest.mark.parametrize(
    "case",
    [
        "frame+render",  # the animation's layout: same size, RGB then opaque RGBA
        "frame+transparent",
        "resized",
        "grey+three",
        "odd",
    ],
)
def test_same_images_as_the_previous_float_implementation(case: str, rng) -> None:
    bg = (255, 255, 255)
    kw: dict = {}
    if case == "frame+render":
        panels = [rng.integers(0, 256, (136, 240, 3), dtype=np.uint8), _rgba(rng, 136, 240, opaque=True)]
    elif case == "frame+transparent":
        panels = [rng.integers(0, 256, (136, 240, 3), dtype=np.uint8), _rgba(rng, 136, 240)]
        bg = (30, 160, 90)
    elif case == "resized":  # upscaled and downscaled RGBA panels, custom height
        panels = [_rgba(rng, 60, 90), _rgba(rng, 300, 200), rng.integers(0, 256, (80, 80, 3), np.uint8)]
        kw = dict(height=121, captions=["a", None, "third"])
    elif case == "grey+three":
        panels = [rng.integers(0, 256, (90, 120), dtype=np.uint8), _rgba(rng, 90, 50), _rgba(rng, 45, 61)]
        kw = dict(gap=0)
    else:
        panels = [rng.integers(0, 256, (77, 51, 3), dtype=np.uint8), _rgba(rng, 77, 40)]
        kw = dict(gap=3)
    new = side_by_side(*panels, background=bg, **kw)
    old = _old_side_by_side(*panels, background=bg, **kw)
    assert new.shape == old.shape
    np.testing.assert_array_equal(new, old)


def test_integer_over_is_exactly_rounded() -> None:
    from fishmocap.render.compose import over_background

    c, a = np.meshgrid(np.arange(256), np.arange(256))
    src = np.stack([c, 255 - c, c // 2, a], axis=-1).astype(np.uint8)
    for bg in [(0, 0, 0), (255, 255, 255), (17, 128, 254)]:
        out = over_background(src, bg)
        want = np.floor(
            (src[..., :3].astype(np.int64) * a[..., None] + np.asarray(bg) * (255 - a[..., None])) / 255 + 0.5
        )
        np.testing.assert_array_equal(out, want)
