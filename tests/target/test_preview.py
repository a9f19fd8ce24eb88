"""Previews: texture under the wireframe and the labelled control points."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fishmocap.target.build import build_model
from fishmocap.target.preview import render_preview, save_preview

from ._helpers import ellipse_rgb, fish_mesh, save_png


@pytest.fixture(scope="module")
def ellipse_model(tmp_path_factory):
    p = save_png(tmp_path_factory.mktemp("pv") / "e.png", ellipse_rgb(fg=(250, 200, 0)))
    return build_model(p)


def test_picture_preview(ellipse_model, tmp_path):
    out = tmp_path / "p.png"
    save_preview(ellipse_model, out, long_side=600)
    img = cv2.cvtColor(cv2.imread(str(out)), cv2.COLOR_BGR2RGB)
    assert img.shape == (400, 600, 3)  # 300x200 picture scaled ×2
    # the texture shows inside the fish (yellow), the wireframe darkens some of it
    inside = img[190:210, 280:320].reshape(-1, 3).astype(int)
    assert np.mean((inside[:, 0] > 150) & (inside[:, 2] < 100)) > 0.3
    assert np.mean(inside.sum(axis=1) < 400) > 0.05
    # a body control point is drawn in its colour at its place
    hx, hy = np.round(ellipse_model.rest.head * 2 + 0.5).astype(int)
    patch = img[hy - 2 : hy + 3, hx - 2 : hx + 3].reshape(-1, 3).astype(int)
    assert np.any((patch[:, 2] > 180) & (patch[:, 0] < 80))


def test_mesh_preview(tmp_path):
    p = tmp_path / "f.obj"
    fish_mesh().export(p)
    m = build_model(p)
    img = render_preview(m, long_side=500)
    assert img.dtype == np.uint8 and img.ndim == 3 and max(img.shape[:2]) <= 520
    assert img.shape[0] > img.shape[1]  # a top view: head up, long along the rows
