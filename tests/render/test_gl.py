"""Renderer: top-view mapping, alpha, background frames, depth, lighting, GL vs CPU."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from fishmocap.model import TargetModel, compute_skeleton
from fishmocap.motion import FishPose
from fishmocap.render import gl as glmod
from fishmocap.render import glbackend
from fishmocap.render.gl import AMBIENT, DEFAULT_MESH_COLOR, LIGHT_DIR, Renderer, RenderError

HAS_GL = glmod.gl_available()
needs_gl = pytest.mark.skipif(not HAS_GL, reason="no EGL / OpenGL 3.3 context on this machine")
BACKENDS = [pytest.param("gl", marks=needs_gl), "cpu"]


# ----------------------------------------------------------------------------- fixtures
# (also used by test_gltf.py)


def rest_pose(cx: float, cy: float, length: float, width: float) -> FishPose:
    """A straight fish along +x (head at +x) centred at (cx, cy)."""
    half = length / 2
    up = np.column_stack([cx + np.linspace(half / 4, half * 0.75, 3), np.full(3, cy)])
    low = np.column_stack([cx - np.linspace(half / 15, half * 0.9, 15), np.full(15, cy)])
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    contour = np.column_stack([cx + half * np.cos(t), cy + width / 2 * np.sin(t)])
    return FishPose(
        center=(cx, cy),
        m_dir=(1, 0),
        head=(cx + half, cy),
        tail=(cx - half, cy),
        l_fin=(cx, cy - width * 0.7),
        r_fin=(cx, cy + width * 0.7),
        jun_tl=(cx + 5, cy - width / 2),
        jun_tr=(cx + 5, cy + width / 2),
        jun_bl=(cx - 5, cy - width / 2),
        jun_br=(cx - 5, cy + width / 2),
        up_axis=up,
        low_axis=low,
        contour=contour,
    )


def grid_picture_model(texture: np.ndarray, n: int = 12) -> TargetModel:
    """A picture model: an n×n quad grid covering the whole texture (picture px)."""
    h, w = texture.shape[:2]
    xs, ys = np.meshgrid(np.linspace(0, w, n + 1), np.linspace(0, h, n + 1))
    verts = np.column_stack([xs.ravel(), ys.ravel()])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, :-1].ravel(),
        idx[1:, 1:].ravel(),
    )
    tris = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, c, d])])
    rest = rest_pose(w / 2, h / 2, w * 0.8, h * 0.4)
    return TargetModel(
        kind="picture",
        vertices=verts,
        triangles=tris,
        rest=rest,
        skeleton=compute_skeleton(rest),
        uvs=verts / [w, h],
        texture=texture,
    )


def mesh3d_model(vertices: np.ndarray, faces: np.ndarray, *, colors: np.ndarray | None = None) -> TargetModel:
    """A 3D model in its own frame (vertices as given), with a nominal rest pose."""
    v = np.asarray(vertices, dtype=np.float64)
    c = v[:, :2].mean(axis=0)
    rest = rest_pose(float(c[0]), float(c[1]), float(np.ptp(v[:, 0])), float(np.ptp(v[:, 1])))
    return TargetModel(
        kind="mesh3d",
        vertices=v,
        triangles=faces,
        rest=rest,
        skeleton=compute_skeleton(rest),
        colors=colors,
    )


def quadrant_texture(h: int = 64, w: int = 96) -> np.ndarray:
    """Four opaque colours: top-left red, top-right green, bottom-left blue, bottom-right white."""
    tex = np.zeros((h, w, 4), np.uint8)
    tex[..., 3] = 255
    tex[: h // 2, : w // 2, :3] = (255, 0, 0)
    tex[: h // 2, w // 2 :, :3] = (0, 255, 0)
    tex[h // 2 :, : w // 2, :3] = (0, 0, 255)
    tex[h // 2 :, w // 2 :, :3] = (255, 255, 255)
    return tex


def sphere(radius: float, centre: tuple[float, float, float], subdivisions: int = 3):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(s.vertices) + centre, np.asarray(s.faces)


# ----------------------------------------------------------------------------- 2D


@pytest.mark.parametrize("backend", BACKENDS)
def test_world_rectangle_maps_onto_output_y_down(backend: str) -> None:
    tex = quadrant_texture()
    model = grid_picture_model(tex, n=2)
    # world 200x100 → output 400x200 (2 px per unit); put the picture at x 40..136, y 20..84
    verts = model.vertices + (40, 20)
    r = Renderer(model, size=(400, 200), world_size=(200, 100), background=(0, 0, 0), backend=backend)
    img = r.render(verts)
    assert img.shape == (200, 400, 4) and img.dtype == np.uint8
    # quadrant centres in output px: x = 2 * (40 + 24 | 40 + 72), y = 2 * (20 + 16 | 20 + 48)
    assert tuple(img[72, 128, :3]) == (255, 0, 0)  # top-left stays top-left (y down)
    assert tuple(img[72, 224, :3]) == (0, 255, 0)
    assert tuple(img[136, 128, :3]) == (0, 0, 255)
    assert tuple(img[136, 224, :3]) == (255, 255, 255)
    assert tuple(img[10, 10]) == (0, 0, 0, 255)  # outside the mesh: the background
    # the picture's extent: columns 80..271, rows 40..167
    covered = img[..., :3].any(axis=2)
    rows, cols = np.nonzero(covered)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (40, 167, 80, 271)
    r.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_picture_at_one_to_one_scale_reproduces_its_texture(backend: str, rng) -> None:
    tex = rng.integers(0, 256, size=(48, 80, 4), dtype=np.uint8)
    tex[..., 3] = 255
    model = grid_picture_model(tex, n=5)
    r = Renderer(model, size=(80, 48), world_size=(80, 48), backend=backend)
    img = r.render(model.vertices)
    np.testing.assert_array_less(np.abs(img.astype(int) - tex).max(), 2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_straight_alpha_edges_have_no_dark_fringe(backend: str) -> None:
    # a red texture whose alpha ramps 0 → 255: magnified, every partly transparent output
    # pixel must still be red (filtering straight alpha naively would darken it)
    tex = np.zeros((8, 8, 4), np.uint8)
    tex[..., 0] = 255
    tex[:, 4:, 3] = 255  # transparent left half (its RGB is red but must not matter)
    tex[:, :4, :3] = 0  # and a transparent texel's colour is black, as PNGs often store
    model = grid_picture_model(tex, n=1)
    r = Renderer(model, size=(128, 128), world_size=(8, 8), backend=backend, samples=0)
    img = r.render(model.vertices)
    a = img[..., 3]
    part = (a > 20) & (a < 235)
    assert part.sum() >= 64  # a filtered ramp exists
    assert img[..., 0][part].min() >= 250 and img[..., 1:3][part].max() <= 3
    assert (img[a == 0][:, :3] == 0).all()  # fully transparent → (0, 0, 0, 0)
    assert a[:, :40].max() == 0 and a[:, 90:].min() == 255


@pytest.mark.parametrize("backend", BACKENDS)
def test_background_image_per_frame(backend: str, rng) -> None:
    tex = quadrant_texture(16, 16)
    model = grid_picture_model(tex, n=1)
    bg = rng.integers(0, 256, size=(60, 90, 3), dtype=np.uint8)
    r = Renderer(model, size=(90, 60), world_size=(90, 60), background=(1.0, 1.0, 1.0), backend=backend)
    img = r.render(model.vertices + (50, 30), background_image=bg)
    assert (img[..., 3] == 255).all()
    np.testing.assert_array_equal(img[:30, :, :3], bg[:30])  # above the picture: the frame
    np.testing.assert_array_equal(img[:, :50, :3], bg[:, :50])
    assert tuple(img[35, 55, :3]) == (255, 0, 0)
    # without a frame the renderer's own background comes back
    img2 = r.render(model.vertices + (50, 30))
    assert tuple(img2[5, 5]) == (255, 255, 255, 255)


def test_colour_conventions_and_bad_input() -> None:
    model = grid_picture_model(quadrant_texture(8, 8), n=1)
    r = Renderer(model, size=(8, 8), world_size=(8, 8), background=(0, 128, 255), backend="cpu")
    assert tuple(r.render(model.vertices + 100)[0, 0]) == (0, 128, 255, 255)  # ints: 0..255
    r = Renderer(model, size=(8, 8), world_size=(8, 8), background=(0.0, 0.5, 1.0, 1.0), backend="cpu")
    assert tuple(r.render(model.vertices + 100)[0, 0]) == (0, 128, 255, 255)  # floats: 0..1
    with pytest.raises(RenderError, match="vertices"):
        r.render(np.zeros((3, 2)))
    with pytest.raises(RenderError, match="non-finite"):
        r.render(np.full((4, 2), np.nan))
    with pytest.raises(RenderError, match="background"):
        Renderer(model, size=(8, 8), world_size=(8, 8), background=(2.0, 0.0, 0.0), backend="cpu")
    with pytest.raises(RenderError, match="size"):
        Renderer(model, size=(0, 8), world_size=(8, 8), backend="cpu")
    with pytest.raises(RenderError, match="world_size"):
        Renderer(model, size=(8, 8), world_size=(8, -1), backend="cpu")
    with pytest.raises(RenderError, match="backend"):
        Renderer(model, size=(8, 8), world_size=(8, 8), backend="vulkan")  # type: ignore[arg-type]


def test_auto_falls_back_to_cpu_with_one_warning(monkeypatch) -> None:
    def broken() -> None:
        raise RenderError("cannot create an OpenGL 3.3 EGL context: test")

    monkeypatch.setattr(glbackend, "_shared_context", broken)
    monkeypatch.setattr(glmod, "_warned_fallback", False)
    model = grid_picture_model(quadrant_texture(8, 8), n=1)
    with pytest.warns(RuntimeWarning, match="CPU"):
        r = Renderer(model, size=(8, 8), world_size=(8, 8))
    assert r.backend == "cpu"
    assert tuple(r.render(model.vertices)[0, 0, :3]) == (255, 0, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Renderer(model, size=(8, 8), world_size=(8, 8)).backend == "cpu"  # once only
    with pytest.raises(RenderError, match="EGL"):
        Renderer(model, size=(8, 8), world_size=(8, 8), backend="gl")


# ----------------------------------------------------------------------------- 3D


def _expected_shade(normal: np.ndarray) -> float:
    n = normal / np.linalg.norm(normal)
    return AMBIENT + (1 - AMBIENT) * abs(float(n @ LIGHT_DIR))


@pytest.mark.parametrize("backend", BACKENDS)
def test_lambert_shading_follows_the_deformed_normals(backend: str) -> None:
    # a flat 3D square, then the same square tilted (z = −0.8 x): its normal changes and so
    # must its brightness, since normals are recomputed from the deformed vertices
    verts = np.array([[0, 0, 0], [40, 0, 0], [0, 40, 0], [40, 40, 0]], float)
    model = mesh3d_model(verts, np.array([[0, 1, 3], [0, 3, 2]]))
    r = Renderer(model, size=(100, 100), world_size=(100, 100), background=(0, 0, 0), backend=backend)
    base = np.asarray(DEFAULT_MESH_COLOR[:3]) * 255
    flat = r.render(verts + (30, 30, 0))
    np.testing.assert_allclose(flat[50, 50, :3], base * _expected_shade(np.array([0, 0, 1.0])), atol=2)
    tilted = verts + (30, 30, 0)
    tilted[:, 2] = -0.8 * (tilted[:, 0] - 30)
    img = r.render(tilted)
    want = base * _expected_shade(np.array([0.8, 0, 1.0]))
    np.testing.assert_allclose(img[50, 50, :3], want, atol=2)
    assert abs(float(img[50, 50, 0]) - float(flat[50, 50, 0])) > 10


@pytest.mark.parametrize("backend", BACKENDS)
def test_depth_test_shows_the_nearer_surface(backend: str) -> None:
    # two overlapping spheres, the red one nearer the viewer (larger z) but drawn first
    v1, f1 = sphere(20, (50, 50, 30))
    v2, f2 = sphere(20, (60, 50, 0))
    verts = np.vstack([v1, v2])
    faces = np.vstack([f1, f2 + len(v1)])
    colors = np.zeros((len(verts), 4), np.uint8)
    colors[:, 3] = 255
    colors[: len(v1), 0] = 255
    colors[len(v1) :, 2] = 255
    model = mesh3d_model(verts, faces, colors=colors)
    r = Renderer(model, size=(100, 100), world_size=(100, 100), background=(0, 0, 0), backend=backend)
    img = r.render(verts)
    assert img[50, 55, 0] > 100 and img[50, 55, 2] == 0  # overlap: red wins
    assert img[50, 76, 2] > 60 and img[50, 76, 0] == 0  # only the blue one there
    # the sphere centre faces the viewer: colour × (ambient + (1 − ambient) L_z), up to the
    # icosphere's faceting
    np.testing.assert_allclose(img[50, 50, 0], 255 * _expected_shade(np.array([0, 0, 1.0])), atol=5)
    # swap depths: now blue is in front at the overlap
    swapped = verts.copy()
    swapped[: len(v1), 2] -= 60
    img = r.render(swapped)
    assert img[50, 55, 2] > 100 and img[50, 55, 0] == 0


# ----------------------------------------------------------------------------- GL vs CPU


def _swim_picture(model: TargetModel, world: tuple[float, float]) -> np.ndarray:
    v = model.vertices - model.vertices.mean(axis=0)
    th = np.deg2rad(25)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    v = v * 0.7 @ rot.T + np.asarray(world) / 2
    v[:, 1] += 12 * np.sin(v[:, 0] / 40)
    return v


@needs_gl
@pytest.mark.parametrize("samples", [0, 4])
def test_gl_and_cpu_render_the_same_frame(samples: int, rng) -> None:
    tex = np.zeros((128, 192, 4), np.uint8)
    yy, xx = np.mgrid[:128, :192]
    inside = ((xx - 96) / 90) ** 2 + ((yy - 64) / 50) ** 2 <= 1
    tex[..., 0] = xx * 255 // 191
    tex[..., 1] = yy * 2
    tex[..., 2] = 128
    tex[..., 3] = np.where(inside, 255, 0)
    model = grid_picture_model(tex, n=16)
    world = (320.0, 180.0)
    v = _swim_picture(model, world)
    imgs = [
        Renderer(
            model,
            size=(320, 180),
            world_size=world,
            background=(0.1, 0.2, 0.3),
            backend=b,
            samples=samples,
        ).render(v)
        for b in ("gl", "cpu")
    ]
    diff = np.abs(imgs[0].astype(int) - imgs[1].astype(int))
    assert diff.mean() < (0.3 if samples == 0 else 1.0)
    assert np.abs(imgs[0][..., :3].astype(int) - 26).max() > 100  # the fish is there


@needs_gl
def test_gl_and_cpu_agree_on_a_shaded_sphere() -> None:
    v, f = sphere(30, (50, 40, 0), subdivisions=2)
    model = mesh3d_model(v, f)
    imgs = [
        Renderer(model, size=(100, 80), world_size=(100, 80), backend=b, samples=0).render(v)
        for b in ("gl", "cpu")
    ]
    assert np.abs(imgs[0].astype(int) - imgs[1].astype(int)).mean() < 0.5
    assert (imgs[0][..., 3] == 255).sum() > 0.8 * np.pi * 30**2


# ----------------------------------------------------------------------------- real pictures


def test_twemoji_picture_and_blub(shared_data, tmp_path) -> None:
    import trimesh
    from PIL import Image

    tex = np.asarray(Image.open(shared_data / "pictures" / "twemoji-1f41f_fish.png").convert("RGBA"))
    model = grid_picture_model(tex, n=20)
    r = Renderer(model, size=(512, 512), world_size=(512, 512))
    img = r.render(model.vertices)
    # 1:1 placement reproduces the picture, alpha included
    assert np.abs(img.astype(int) - tex.astype(int))[tex[..., 3] == 255].mean() < 1.0
    assert abs((img[..., 3] > 127).mean() - (tex[..., 3] > 127).mean()) < 0.002

    mesh = trimesh.load(shared_data / "models3d" / "blub" / "fish_low_resolution.obj", process=False)
    v = np.asarray(mesh.vertices)
    v = (v - v.mean(axis=0)) * (200 / np.ptp(v, axis=0).max()) + (160, 120, 0)
    blub = mesh3d_model(v, np.asarray(mesh.faces))
    out = Renderer(blub, size=(320, 240), world_size=(320, 240), background=(1.0, 1.0, 1.0)).render(v)
    body = (out[..., :3] != 255).any(axis=2)
    assert body.mean() > 0.05
    lum = out[..., :3].mean(axis=2)[body]
    assert lum.std() > 5  # shaded, not a flat silhouette


# ----------------------------------------------------------------------------- bounding-box path


def _alpha_ramp_model() -> TargetModel:
    tex = np.zeros((64, 96, 4), np.uint8)
    yy, xx = np.mgrid[:64, :96]
    tex[..., 0] = xx * 255 // 95
    tex[..., 1] = yy * 4
    tex[..., 2] = 90
    inside = ((xx - 48) / 46) ** 2 + ((yy - 32) / 30) ** 2 <= 1
    tex[..., 3] = np.where(inside, np.clip(xx * 6, 0, 255), 0)  # partly transparent too
    return grid_picture_model(tex, n=8)


@needs_gl
@pytest.mark.parametrize("samples", [0, 4])
@pytest.mark.parametrize(
    "background", [(0.2, 0.4, 0.6), None, (1.0, 0.5, 0.0, 0.5)], ids=["opaque", "none", "half"]
)
def test_bbox_render_is_pixel_identical_to_the_full_frame(samples: int, background) -> None:
    model = _alpha_ramp_model()
    world = (320.0, 180.0)
    r = Renderer(
        model, size=(330, 190), world_size=world, background=background, backend="gl",
        samples=samples,
    )  # fmt: skip
    out = np.empty((190, 330, 4), np.uint8)
    base = _swim_picture(model, world)
    # inside, touching the left/top edges, half outside on the right, and off-screen
    for shift in [(0, 0), (-120, -60), (150, 40), (1000, 0)]:
        v = base + shift
        full = r.render(v, full_frame=True)
        box = r.render(v)
        np.testing.assert_array_equal(box, full)
        assert r.render(v, out=out) is out
        np.testing.assert_array_equal(out, full)
    r.close()


@needs_gl
@pytest.mark.parametrize(
    "background", [(0.2, 0.4, 0.6), None, (1.0, 0.5, 0.0, 0.5)], ids=["opaque", "none", "half"]
)
def test_reused_output_ring_is_pixel_identical_to_fresh_frames(background) -> None:
    """reuse_out repaints only the previous box of each buffer of a ring: every frame is
    still exactly the full-frame render, whichever way the model moves between them."""
    model = _alpha_ramp_model()
    world = (320.0, 180.0)
    r = Renderer(model, size=(330, 190), world_size=world, background=background, backend="gl")
    ring = [np.empty((190, 330, 4), np.uint8) for _ in range(2)]
    base = _swim_picture(model, world)
    shifts = [(0, 0), (-120, -60), (150, 40), (1000, 0), (10, 5), (-20, 30), (0, 0), (90, -80)]
    for i, shift in enumerate(shifts):
        v = base + shift
        out = ring[i % 2]
        assert r.render(v, out=out, reuse_out=True) is out
        np.testing.assert_array_equal(out, r.render(v, full_frame=True))
    r.close()


def test_unpremultiply_matches_the_float_formula(rng) -> None:
    rgba = rng.integers(0, 256, size=(64, 80, 4), dtype=np.uint8)
    rgba[..., 3][::7] = 0
    rgba[..., 3][1::9] = 255
    rgba[..., :3] = np.minimum(rgba[..., :3], rgba[..., 3:4])  # valid premultiplied values
    a = rgba[..., 3:4].astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        want = np.clip(rgba[..., :3].astype(np.float32) * (255.0 / a) + 0.5, 0, 255).astype(np.uint8)
    want = np.where(a == 255, rgba[..., :3], want)
    want = np.where(a == 0, 0, want)
    got = glmod.unpremultiply(rgba.copy())
    np.testing.assert_array_equal(got[..., :3], want)
    np.testing.assert_array_equal(got[..., 3], rgba[..., 3])


@needs_gl
def test_bbox_render_of_a_3d_mesh_is_pixel_identical() -> None:
    v, f = sphere(25, (60, 40, 0), subdivisions=3)
    model = mesh3d_model(v, f)
    r = Renderer(model, size=(200, 120), world_size=(200, 120), background=(1.0, 1.0, 1.0))
    for shift in [(0, 0, 0), (90, 30, 5), (-70, 0, 0)]:
        w = v + shift
        w[:, 2] += 3 * np.sin(w[:, 0] / 9)
        np.testing.assert_array_equal(r.render(w), r.render(w, full_frame=True))
    r.close()


@needs_gl
def test_bbox_render_over_background_frames_is_pixel_identical(rng) -> None:
    model = _alpha_ramp_model()
    world = (320.0, 180.0)
    frame = rng.integers(0, 256, size=(180, 320, 3), dtype=np.uint8)
    small = rng.integers(0, 256, size=(45, 80, 3), dtype=np.uint8)  # stretched 4x
    v = _swim_picture(model, world) + (30, 10)
    r = Renderer(model, size=(320, 180), world_size=world, background=(0, 0, 0))
    for _ in range(2):  # the second frame reuses the background texture
        np.testing.assert_array_equal(
            r.render(v, background_image=frame), r.render(v, background_image=frame, full_frame=True)
        )
        frame = frame[::-1].copy()
        v = v - (40, 20)
    # a fixed background picture of another size is stretched once; each frame's pixels
    # are those of stretching it every frame (as before)
    fixed = Renderer(model, size=(320, 180), world_size=world, background=small)
    np.testing.assert_array_equal(fixed.render(v), r.render(v, background_image=small))
    r.close()
    fixed.close()


def test_out_argument_is_checked_and_filled_on_the_cpu_backend() -> None:
    model = grid_picture_model(quadrant_texture(8, 8), n=1)
    r = Renderer(model, size=(8, 8), world_size=(8, 8), backend="cpu")
    out = np.empty((8, 8, 4), np.uint8)
    assert r.render(model.vertices, out=out) is out
    np.testing.assert_array_equal(out, r.render(model.vertices))
    with pytest.raises(RenderError, match="out"):
        r.render(model.vertices, out=np.empty((8, 8, 3), np.uint8))


@needs_gl
@pytest.mark.parametrize("samples", [0, 4])
def test_first_bbox_render_at_the_origin_is_right(samples: int) -> None:
    # the first box render of a colour finds its RGBA8 value by clearing a pixel: that
    # must not touch a model drawn over pixel (0, 0)
    model = _alpha_ramp_model()
    v = _swim_picture(model, (320.0, 180.0)) - (150, 80)
    kw = dict(size=(320, 180), world_size=(320.0, 180.0), background=(0.3, 0.2, 0.1))
    box = Renderer(model, **kw, samples=samples).render(v)
    full = Renderer(model, **kw, samples=samples).render(v, full_frame=True)
    assert full[0, 0, 3] == 255 and tuple(full[0, 0, :3]) != (77, 51, 26)  # the model
    np.testing.assert_array_equal(box, full)
