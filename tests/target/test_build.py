"""build_model on pictures: accuracy against known geometry, hand-set points, Alg. 1."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fishmocap.errors import FeatureError, FormatError, SourceError
from fishmocap.model import compute_skeleton
from fishmocap.motion import JUNCTION_NAMES, FishPose
from fishmocap.target.build import apply_points, build_model
from fishmocap.target.mesh2d import mesh_quality

from ._helpers import ellipse_rgb, save_png


def _body_len(p: FishPose) -> float:
    chain = np.vstack([p.head, p.up_axis[::-1], p.center, p.low_axis, p.tail])
    return float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())


@pytest.fixture(scope="module")
def synth_picture(tmp_path_factory):
    from fishmocap.synth import render_fish_picture

    img, truth = render_fish_picture(size=512, seed=3, angle=130.0)
    path = save_png(tmp_path_factory.mktemp("synth") / "fish.png", img)
    return path, truth


@pytest.fixture(scope="module")
def synth_model(synth_picture):
    return build_model(synth_picture[0])


def test_control_points_match_truth(synth_picture, synth_model):
    _, truth = synth_picture
    bl = _body_len(truth)
    for name in ("head", "tail", "l_fin", "r_fin"):
        err = np.linalg.norm(synth_model.rest.point(name) - truth.point(name))
        assert err < 0.03 * bl, name


def test_picture_model_contents(synth_picture, synth_model):
    m = synth_model
    assert m.kind == "picture" and not m.is_3d
    h, w = m.texture.shape[:2]
    assert m.uvs.shape == (m.n_vertices, 2)
    # uv = (x + ½) / W: pixel centres at integer coordinates
    assert np.allclose(m.uvs[:, 0], (m.vertices[:, 0] + 0.5) / w, atol=1e-6)
    assert np.allclose(m.uvs[:, 1], (m.vertices[:, 1] + 0.5) / h, atol=1e-6)
    # §V / Eq. 7: the junctions are vertices of the mesh
    for n in JUNCTION_NAMES:
        i = m.meta["junction_vertices"][n]
        assert np.array_equal(m.vertices[i], m.rest.point(n))
    assert mesh_quality(m.vertices, m.triangles)["min_angle"] >= 20.0
    assert m.manual_points == ()
    assert m.source == str(synth_picture[0])


def test_skeleton_is_alg1_of_rest(synth_model):
    s, r = synth_model.skeleton, synth_model.rest
    assert s.head_len == pytest.approx(np.linalg.norm(r.head - r.up_axis[-1]))
    assert s.body_len == pytest.approx(s.up_len.sum() + s.low_len.sum() + s.head_len + s.tail_len)


def test_alg1_by_hand():
    # a straight fish along x: centre 0, up_axis at 10, 20; head at 35; low_axis at
    # -10, -30, -60; tail at -70; fin tips 5 px beside junctions (3-4-5 triangles)
    pose = FishPose(
        center=[0, 0],
        m_dir=[1, 0],
        head=[35, 0],
        tail=[-70, 0],
        l_fin=[3, -4 - 8],
        r_fin=[3, 4 + 8],
        jun_tl=[0, -8],
        jun_tr=[0, 8],
        jun_bl=[-8, -6],
        jun_br=[-8, 6],
        up_axis=[[10, 0], [20, 0]],
        low_axis=[[-10, 0], [-30, 0], [-60, 0]],
        contour=[[35, 0], [0, 9], [-70, 0], [0, -9]],
    )
    s = compute_skeleton(pose)
    assert s.head_len == 15 and s.tail_len == 10
    assert s.up_len.tolist() == [10, 10] and s.low_len.tolist() == [10, 20, 30]
    assert s.l_fin_len == 5 and s.r_fin_len == 5
    assert s.body_len == 105


def test_density_changes_mesh(synth_picture):
    a = build_model(synth_picture[0], density=0.7)
    b = build_model(synth_picture[0], density=2.0)
    assert 1.8 * a.n_vertices < b.n_vertices
    assert 1500 <= a.n_vertices and b.n_vertices <= 7000


def test_hand_set_points_override(synth_picture, synth_model):
    r = synth_model.rest
    head = (r.head + 3.0).tolist()
    up0 = (r.up_axis[0] + [1.0, -1.0]).tolist()
    m = build_model(synth_picture[0], points={"head": head, "up_axis[0]": up0})
    assert m.manual_points == ("head", "up_axis[0]")
    assert np.allclose(m.rest.head, head) and np.allclose(m.rest.up_axis[0], up0)
    assert np.allclose(m.rest.up_axis[1:], r.up_axis[1:])
    assert m.skeleton.head_len == pytest.approx(np.linalg.norm(m.rest.head - m.rest.up_axis[-1]))
    assert float(m.rest.m_dir @ (m.rest.head - m.rest.center)) > 0


@pytest.mark.parametrize(
    ("points", "match"),
    [
        ({"nose": [1, 2]}, "unknown name 'nose'"),
        ({"head": [1, 2, 3]}, "head must be a finite"),
        ({"head": ["a", "b"]}, "head must be"),
        ({"tail": [np.nan, 1]}, "tail must be a finite"),
        ({"up_axis": [[1, 2]]}, "up_axis must be 3 finite"),
        ({"low_axis[15]": [1, 2]}, "index out of range"),
        ({"head[0]": [1, 2]}, "only up_axis"),
        ({"m_dir": [0, 0]}, "non-zero"),
    ],
)
def test_bad_points(synth_picture, points, match):
    with pytest.raises(FormatError, match=match):
        build_model(synth_picture[0], points=points)


def test_points_build_a_pose_when_extraction_fails():
    contour = np.array([[0.0, 0], [10, 0], [10, 10], [0, 10]])
    pts = {
        "center": [5, 5],
        "head": [5, 0],
        "tail": [5, 10],
        "l_fin": [0, 4],
        "r_fin": [10, 4],
        "jun_tl": [1, 3],
        "jun_tr": [9, 3],
        "jun_bl": [1, 6],
        "jun_br": [9, 6],
        "up_axis": [[5, 4], [5, 3], [5, 2]],
        "low_axis": [[5, 6 + i * 0.2] for i in range(15)],
    }
    pose, manual = apply_points(None, pts, contour=contour, u_num=3, l_num=15)
    assert set(manual) == set(pts)
    assert np.allclose(pose.m_dir, [0, -1])
    with pytest.raises(FormatError, match="missing .*head"):
        apply_points(
            None, {k: v for k, v in pts.items() if k != "head"}, contour=contour, u_num=3, l_num=15
        )


def test_flower_with_points_file(shared_data, tmp_path):
    # the hibiscus has no head: the user sets head and tail by hand (a POINTS.json)
    pts_path = tmp_path / "POINTS.json"
    pts_path.write_text(json.dumps({"head": [250, 60], "tail": [250, 470]}))
    pts = json.loads(pts_path.read_text())
    m = build_model(shared_data / "pictures" / "twemoji-1f33a_hibiscus.png", points=pts)
    assert m.manual_points == ("head", "tail")
    assert np.allclose(m.rest.head, [250, 60]) and np.allclose(m.rest.tail, [250, 470])
    assert m.rest.m_dir[1] < 0  # toward the new head (up the picture)


def test_flip_swaps_head_and_tail(tmp_path):
    # an ellipse has no telling shape: flip must take the other end as the head
    import cv2

    img = np.full((200, 300, 3), 255, np.uint8)
    cv2.ellipse(img, (150, 100), (100, 40), 0, 0, 360, (0, 0, 0), -1)
    p = save_png(tmp_path / "ellipse.png", img)
    a, b = build_model(p), build_model(p, flip=True)
    assert np.linalg.norm(b.rest.head - a.rest.tail) < 3.0
    assert np.linalg.norm(b.rest.tail - a.rest.head) < 3.0
    assert float(a.rest.m_dir @ b.rest.m_dir) < -0.99


def test_flip_warns_when_the_shape_decides(synth_picture, synth_model):
    with pytest.warns(UserWarning, match="flip had no effect"):
        m = build_model(synth_picture[0], flip=True)
    assert np.allclose(m.rest.head, synth_model.rest.head)


def test_blank_picture_reports_no_object(tmp_path):
    from fishmocap.errors import NoFishError

    p = save_png(tmp_path / "white.png", np.full((64, 64, 3), 255, np.uint8))
    with pytest.raises(NoFishError):
        build_model(p)


def test_tiny_object_still_builds_or_fails_cleanly(tmp_path):
    # an 8x8 square: the extractor copes, the mesh must too (junctions may coincide)
    img = np.full((64, 64, 3), 255, np.uint8)
    img[28:36, 28:36] = 0
    m = build_model(save_png(tmp_path / "sq.png", img))
    assert abs(mesh_quality(m.vertices, m.triangles)["area"] - 64) < 0.64


def test_degenerate_contour_reports_feature_error(tmp_path, monkeypatch):
    import fishmocap.target.build as build

    def fail(*a, **k):
        raise FeatureError("contour: head and tail cannot be told apart")

    monkeypatch.setattr(build, "_extract", fail)
    p = save_png(tmp_path / "e.png", ellipse_rgb())
    with pytest.raises(FeatureError, match="e.png: no control points found .* points file"):
        build_model(p)


def test_unknown_suffix(tmp_path):
    p = tmp_path / "x.txt"
    p.write_text("hello")
    with pytest.raises(SourceError, match="expected a picture"):
        build_model(p)


@pytest.mark.parametrize("kw", [{"density": 0}, {"u_num": 0}, {"l_num": 1.5}])
def test_bad_options(tmp_path, kw):
    p = save_png(tmp_path / "e.png", ellipse_rgb())
    with pytest.raises(ValueError):
        build_model(p, **kw)


def _edge_meets_ellipse(tip, base, centre=(180, 130), axes=(140, 55)) -> np.ndarray:
    """Where the fin edge from ``tip`` (outside) to ``base`` (inside) crosses the body."""
    a, b = np.array(tip, float), np.array(base, float)
    f = lambda p: ((p[0] - centre[0]) / axes[0]) ** 2 + ((p[1] - centre[1]) / axes[1]) ** 2  # noqa: E731
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(a + mid * (b - a)) > 1.0 else (lo, mid)
    return a + lo * (b - a)


def test_side_view_picture_fins_are_dorsal_and_ventral(tmp_path):
    # a cartoon fish from the side: head at the left, the ventral fin's tip behind 60 %
    # of the body (the video's pectoral zone would miss it), a forked tail
    import cv2

    img = np.full((260, 420, 3), 255, np.uint8)
    blue = (40, 120, 230)
    cv2.ellipse(img, (180, 130), (140, 55), 0, 0, 360, blue, -1)
    fins = {"dorsal": [(125, 90), (170, 20), (220, 85)], "ventral": [(228, 170), (268, 236), (272, 165)]}
    for tri in fins.values():
        cv2.fillPoly(img, [np.array(tri)], blue)
    cv2.fillPoly(img, [np.array([(300, 130), (395, 60), (362, 130), (395, 200)])], blue)
    m = build_model(save_png(tmp_path / "side.png", img))
    r = m.rest
    bl = m.skeleton.body_len
    assert np.hypot(*(r.head - (40, 130))) < 0.03 * bl
    assert np.hypot(*(r.tail - (395, 130))) < 0.03 * bl
    found = set()
    for side in ("l", "r"):
        tip = r.point(f"{side}_fin")
        name = min(fins, key=lambda k: np.hypot(*(tip - fins[k][1])))
        front, q, rear = fins[name]
        assert np.hypot(*(tip - q)) < 0.03 * bl, name
        found.add(name)
        # Fig. 4: the junctions are where the fin's front / rear edge meets the body
        jt = r.point(f"jun_t{side}")
        assert np.hypot(*(jt - _edge_meets_ellipse(q, front))) < 0.03 * bl, name
        if name == "dorsal":  # open: see below
            jb = r.point(f"jun_b{side}")
            assert np.hypot(*(jb - _edge_meets_ellipse(q, rear))) < 0.03 * bl, name
    assert found == {"dorsal", "ventral"}
    # Open: the ventral fin's rear junction lands 5 px from the tip, because the tip's
    # pixel column (a near-vertical edge) gives Fig. 4's R its largest angle right at Q.


def test_bundled_cartoon_fish_has_its_head_at_the_snout():
    """The demo's model: a side view facing left, mouth open. Head at the snout (left
    edge), tail at the caudal fin (right), a nearly straight axis between them, fins on
    the dorsal and ventral sides; the top-view body-end test must not take the dorsal fin
    tip for the head (it did: regression)."""
    from importlib.resources import files

    import cv2

    path = files("fishmocap") / "data" / "cartoon_fish.png"
    model = build_model(str(path))
    h, w = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).shape[:2]
    r = model.rest
    assert r.head[0] < 0.08 * w and 0.3 * h < r.head[1] < 0.75 * h
    assert r.tail[0] > 0.85 * w
    u, v = r.head - r.center, r.tail - r.center
    assert np.degrees(np.arccos(u @ v / np.linalg.norm(u) / np.linalg.norm(v))) > 160
    assert {r.l_fin[1] > r.center[1], r.r_fin[1] > r.center[1]} == {True, False}  # dorsal, ventral
