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
