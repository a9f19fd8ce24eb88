"""Picture → silhouette → contour (paper §V): cues, main object, errors."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from fishmocap.errors import FishmocapError, NoFishError
from fishmocap.target.picture import (
    PictureError,
    extract_silhouette,
    load_picture,
    silhouette_mask,
)

from ._helpers import PICTURES, ellipse_rgb, save_png


def test_plain_background_ellipse_area(tmp_path):
    img = ellipse_rgb()
    pic = load_picture(save_png(tmp_path / "e.png", img))
    sil = extract_silhouette(pic)
    truth = np.all(img != 255, axis=2)
    assert sil.method == "edges+colour"
    assert abs(sil.area - truth.sum()) / truth.sum() < 0.01
    assert np.mean(sil.mask ^ truth) < 0.002


def test_canny_only_on_textured_background(tmp_path, rng):
    # a noisy, non-plain background: the colour test must stay off, Canny must find it
    h, w = 200, 300
    yy, xx = np.mgrid[0:h, 0:w]
    bg = np.stack([(xx * 255 // w), (yy * 255 // h), np.full_like(xx, 128)], axis=2).astype(
        np.uint8
    )
    img = bg.copy()
    cv2.ellipse(img, (150, 100), (90, 45), 0, 0, 360, (20, 20, 20), -1)
    mask, method = silhouette_mask(img)
    truth = np.all(img == 20, axis=2)
    assert method == "edges"
    assert abs(mask.sum() - truth.sum()) / truth.sum() < 0.03


def test_alpha_channel_is_used(tmp_path):
    rgba = np.zeros((100, 120, 4), np.uint8)
    rgba[..., :3] = 255  # white colour everywhere: only alpha tells the object
    cv2.circle(rgba, (60, 50), 30, (255, 255, 255, 255), -1)
    pic = load_picture(save_png(tmp_path / "a.png", rgba))
    sil = extract_silhouette(pic)
    assert sil.method == "alpha"
    assert sil.area == np.count_nonzero(rgba[..., 3] >= 128)


def test_holes_are_filled(tmp_path):
    img = ellipse_rgb()
    cv2.circle(img, (150, 100), 15, (255, 255, 255), -1)  # a hole in the middle
    sil = extract_silhouette(load_picture(save_png(tmp_path / "h.png", img)))
    assert sil.mask[100, 150]


def test_comparable_objects_warn_and_keep_largest(tmp_path):
    img = np.full((200, 400, 3), 255, np.uint8)
    cv2.circle(img, (100, 100), 60, (0, 0, 0), -1)
    cv2.circle(img, (300, 100), 50, (0, 0, 0), -1)
    pic = load_picture(save_png(tmp_path / "two.png", img))
    with pytest.warns(UserWarning, match="comparable size; kept the largest"):
        sil = extract_silhouette(pic)
    assert sil.mask[100, 100] and not sil.mask[100, 300]
    assert sil.notes


def test_small_specks_are_dropped_silently(tmp_path):
    img = ellipse_rgb()
    cv2.circle(img, (10, 10), 3, (0, 0, 0), -1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sil = extract_silhouette(load_picture(save_png(tmp_path / "s.png", img)))
    assert not sil.mask[10, 10]


def test_huge_picture_is_downscaled(tmp_path):
    img = ellipse_rgb(3000, 1500, axes=(1000, 500))
    path = save_png(tmp_path / "big.png", img)
    with pytest.warns(UserWarning, match="downscaled"):
        pic = load_picture(path, max_size=1024)
    assert max(pic.width, pic.height) == 1024
    assert pic.scale == pytest.approx(1024 / 3000, rel=1e-3)
    assert pic.original_size == (3000, 1500)


@pytest.mark.parametrize(
    ("content", "error", "match"),
    [
        (b"", PictureError, "empty"),
        (b"this is not an image at all", PictureError, "not a readable image"),
    ],
)
def test_unreadable_files(tmp_path, content, error, match):
    p = tmp_path / "bad.png"
    p.write_bytes(content)
    with pytest.raises(error, match=match):
        load_picture(p)


def test_truncated_png(tmp_path):
    good = save_png(tmp_path / "g.png", ellipse_rgb())
    bad = tmp_path / "t.png"
    bad.write_bytes(good.read_bytes()[:200])
    with pytest.raises(PictureError, match="not a readable image"):
        load_picture(bad)


def test_missing_file(tmp_path):
    with pytest.raises(PictureError, match="not found"):
        load_picture(tmp_path / "nope.png")


@pytest.mark.parametrize("kind", ["white", "transparent", "grey"])
def test_blank_pictures(tmp_path, kind):
    if kind == "white":
        img = np.full((64, 64, 3), 255, np.uint8)
    elif kind == "grey":
        img = np.full((64, 64, 3), 90, np.uint8)
    else:
        img = np.zeros((64, 64, 4), np.uint8)
    pic = load_picture(save_png(tmp_path / f"{kind}.png", img))
    with pytest.raises(NoFishError, match="no object found"):
        extract_silhouette(pic)
    assert issubclass(NoFishError, FishmocapError)


@pytest.mark.parametrize("name", PICTURES)
def test_shared_pictures(shared_data, name):
    pic = load_picture(shared_data / "pictures" / name)
    sil = extract_silhouette(pic)
    assert sil.method == ("edges+colour" if "preview" in name else "alpha")
    if sil.method == "alpha":
        # the kept object is (nearly) all the opaque picture
        opaque = np.count_nonzero(pic.image[..., 3] >= 128)
        assert sil.area >= 0.97 * opaque
    assert len(sil.contour) > 100


def test_larva_preview_matches_its_halves(shared_data):
    # the preview (opaque grey background) is the head and tail pieces side by side;
    # the colour/edge cue must find about what the pieces' alpha says
    d = shared_data / "pictures"
    parts = sum(
        np.count_nonzero(load_picture(d / f).image[..., 3] >= 128)
        for f in ("larva-template-head.png", "larva-template-tail.png")
    )
    sil = extract_silhouette(load_picture(d / "larva-template-preview.png"))
    assert abs(sil.area - parts) / parts < 0.03
