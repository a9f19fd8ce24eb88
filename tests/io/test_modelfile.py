"""The .fishmodel file: exact round trips (picture and 3D) and validated loading."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from fishmocap.errors import FormatError
from fishmocap.io.modelfile import load_model, save_model
from fishmocap.model import TargetModel, compute_skeleton
from fishmocap.motion import FishPose


def _pose(scale: float = 1.0) -> FishPose:
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    return FishPose(
        center=[0.1234567891, 0],
        m_dir=[0, 1],
        head=[0, 3],
        tail=[0, -4],
        l_fin=[-1.5, 1],
        r_fin=[1.5, 1],
        jun_tl=[-0.5, 1.2],
        jun_tr=[0.5, 1.2],
        jun_bl=[-0.5, 0.5],
        jun_br=[0.5, 0.5],
        up_axis=[[0, 1], [0, 2]],
        low_axis=[[0, -1], [0, -2], [0, -3]],
        contour=np.column_stack([np.cos(t), 4 * np.sin(t)]) * scale,
        medial_axis=[[0, 3], [0, 0], [0, -4]],
    )


def _model(kind: str = "mesh3d") -> TargetModel:
    rng = np.random.default_rng(7)
    dims = 3 if kind == "mesh3d" else 2
    v = rng.normal(size=(30, dims))
    tris = rng.integers(0, 30, size=(40, 3))
    rest = _pose()
    return TargetModel(
        kind=kind,
        vertices=v,
        triangles=tris,
        rest=rest,
        skeleton=compute_skeleton(rest),
        uvs=rng.random((30, 2)).astype(np.float32),
        texture=rng.integers(0, 256, size=(16, 24, 4), dtype=np.uint8),
        colors=rng.integers(0, 256, size=(30, 4), dtype=np.uint8) if kind == "mesh3d" else None,
        manual_points=("head", "up_axis[1]"),
        source="x.obj",
        meta={
            "transform": np.eye(4),
            "material": {"name": "m", "diffuse": [1, 2, 3, 255]},
            "n": np.int64(3),
        },
    )


@pytest.mark.parametrize("kind", ["picture", "mesh3d"])
def test_round_trip_is_exact(tmp_path, kind):
    m = _model(kind)
    p = tmp_path / "a.fishmodel"
    save_model(m, p)
    r = load_model(p)
    assert r.kind == m.kind and r.source == m.source and r.manual_points == m.manual_points
    assert np.array_equal(r.vertices, m.vertices) and np.array_equal(r.triangles, m.triangles)
    assert np.array_equal(r.uvs, m.uvs) and np.array_equal(r.texture, m.texture)
    assert (r.colors is None) == (m.colors is None)
    if m.colors is not None:
        assert np.array_equal(r.colors, m.colors)
    for n in ("center", "head", "l_fin", "jun_br"):
        assert np.array_equal(r.rest.point(n), m.rest.point(n))
    assert np.array_equal(r.rest.up_axis, m.rest.up_axis)
    assert np.array_equal(r.rest.contour, m.rest.contour)
    assert np.array_equal(r.rest.medial_axis, m.rest.medial_axis)
    assert r.skeleton.to_dict() == m.skeleton.to_dict()
    assert r.meta["transform"] == np.eye(4).tolist() and r.meta["n"] == 3
    doc = json.loads(zipfile.ZipFile(p).read("model.json"))
    assert doc["body_points"] == ["center", "head", "tail", "up_axis", "low_axis"]
    assert doc["fin_points"] == ["jun_tl", "jun_tr", "jun_bl", "jun_br", "l_fin", "r_fin"]


def test_blub_round_trip(shared_data, tmp_path):
    import warnings

    from fishmocap.target.build import build_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = build_model(shared_data / "models3d" / "blub" / "fish_control_mesh.obj")
    p = tmp_path / "blub.fishmodel"
    save_model(m, p)
    r = load_model(p)
    assert r.is_3d and np.array_equal(r.vertices, m.vertices)
    assert np.array_equal(r.triangles, m.triangles) and np.array_equal(r.uvs, m.uvs)
    assert np.array_equal(r.texture, m.texture)
    assert r.meta["material"]["texture_file"] == "fish_texture_rendered.png"


def test_failed_save_leaves_nothing(tmp_path):
    p = tmp_path / "a.fishmodel"
    m = _model()
    object.__setattr__(m, "meta", {"bad": float("nan")})  # becomes null, not a failure
    save_model(m, p)
    assert load_model(p).meta["bad"] is None
    with pytest.raises(FileNotFoundError):
        save_model(m, tmp_path / "no" / "such" / "dir.fishmodel")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.fishmodel"]


def _rewrite(src, dst, *, drop=(), replace=None):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            if name in drop:
                continue
            data = zin.read(name)
            if replace and name in replace:
                data = replace[name](data)
            zout.writestr(name, data)


def _json_edit(fn):
    def f(data):
        d = json.loads(data)
        fn(d)
        return json.dumps(d).encode()

    return f


def _npy(a):
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        ({"drop": ("model.json",)}, "missing member model.json"),
        ({"drop": ("vertices.npy",)}, "missing member vertices.npy"),
        ({"replace": {"model.json": lambda d: b"{not json"}}, "not valid JSON"),
        (
            {"replace": {"model.json": _json_edit(lambda d: d.update(format="other"))}},
            "expected format",
        ),
        (
            {"replace": {"model.json": _json_edit(lambda d: d.update(version=99))}},
            "unsupported version",
        ),
        ({"replace": {"model.json": _json_edit(lambda d: d.pop("rest"))}}, "lacks rest"),
        ({"replace": {"model.json": _json_edit(lambda d: d["rest"].pop("head"))}}, "rest pose"),
        (
            {"replace": {"model.json": _json_edit(lambda d: d["skeleton"].pop("body_len"))}},
            "skeleton",
        ),
        ({"replace": {"model.json": _json_edit(lambda d: d.update(kind="cube"))}}, "kind"),
        ({"replace": {"triangles.npy": lambda d: _npy(np.array([[0, 1, 999]]))}}, "index outside"),
        ({"replace": {"vertices.npy": lambda d: _npy(np.full((30, 3), np.nan))}}, "non-finite"),
        ({"replace": {"vertices.npy": lambda d: b"garbage"}}, "not a .npy"),
        ({"replace": {"uvs.npy": lambda d: _npy(np.zeros((3, 2)))}}, "uvs"),
        ({"replace": {"texture.png": lambda d: b"notpng"}}, "texture.png"),
    ],
)
def test_broken_files(tmp_path, edit, match):
    good = tmp_path / "good.fishmodel"
    save_model(_model(), good)
    bad = tmp_path / "bad.fishmodel"
    _rewrite(good, bad, **edit)
    with pytest.raises(FormatError, match=match):
        load_model(bad)


def test_not_a_zip(tmp_path):
    p = tmp_path / "x.fishmodel"
    p.write_text("hello")
    with pytest.raises(FormatError, match="not a .fishmodel zip"):
        load_model(p)
    with pytest.raises(FileNotFoundError):
        load_model(tmp_path / "missing.fishmodel")
