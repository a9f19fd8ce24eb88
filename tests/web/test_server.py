"""The editor's JSON API against known truth, and its refusals (server only, no browser)."""

from __future__ import annotations

import http.client
import io
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fishmocap.io.modelfile import load_model
from fishmocap.io.motionfile import load_motion
from fishmocap.retarget.edits import PoseEdit
from fishmocap.retarget.twolevel import retarget_motion


def call(
    srv: Any,
    method: str,
    path: str,
    body: Any = None,
    *,
    raw: bytes | None = None,
    headers: dict[str, str] | None = None,
) -> tuple[int, Any, str]:
    host, port = srv.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=60)
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    hdrs = {"X-Fishmocap-Token": srv.token}  # what a script with the printed token sends
    if data is not None or method not in ("GET", "HEAD"):
        hdrs["Content-Type"] = "application/json"
    hdrs.update(headers or {})
    hdrs = {k: v for k, v in hdrs.items() if v is not None}  # None: leave that header out
    conn.request(method, path, body=data, headers=hdrs)
    r = conn.getresponse()
    payload = r.read()
    ctype = r.getheader("Content-Type") or ""
    conn.close()
    return r.status, (json.loads(payload) if "json" in ctype else payload), ctype


def get(srv: Any, path: str) -> Any:
    status, data, _ = call(srv, "GET", path)
    assert status == 200, (path, data)
    return data


def still_serving(srv: Any) -> None:
    assert get(srv, "/api/project")["models"]


def out_index(anim: Any, frame: int) -> int:
    return int(np.argmin(np.abs(anim.source_index - frame)))


# -- reading -------------------------------------------------------------------------------
def test_page_and_project_info(server: Any) -> None:
    html = get(server, "/")
    assert b"fishmocap" in html and b"/static/app.js" in html
    for f in ("app.js", "gl.js", "style.css"):
        assert len(get(server, f"/static/{f}")) > 500
    info = get(server, "/api/project")
    assert info["source"]["frame_count"] == 30 and info["source"]["width"] == 320
    assert list(info["models"]) == ["carp"] and info["models"]["carp"]["textured"]
    assert {"head", "tail", "l_fin", "up_axis[0]", "low_axis[14]"} <= set(info["control_points"])


def test_frame_is_the_source_frame(server: Any, project_dir: Path) -> None:
    import cv2

    from fishmocap.io.sources import open_source

    jpg = get(server, "/api/frame/4.jpg?overlay=0")
    assert jpg[:2] == b"\xff\xd8"
    img = cv2.cvtColor(cv2.imdecode(np.frombuffer(jpg, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    with open_source(project_dir / "fish.mp4") as src:
        truth = [f.image for f in src][4]
    assert img.shape == truth.shape == (240, 320, 3)
    assert np.abs(img.astype(int) - truth).mean() < 3.0  # JPEG-close to the decoded frame
    with_overlay = get(server, "/api/frame/4.jpg")
    assert with_overlay[:2] == b"\xff\xd8"
    status, err, _ = call(server, "GET", "/api/frame/30.jpg")
    assert status == 404 and "out of range" in err["error"]


def test_motion_curves_follow_the_true_motion(server: Any, project_dir: Path) -> None:
    truth = load_motion(project_dir / "fish.motion.json")
    m = get(server, "/api/motion")
    assert len(m["frames"]) == 30 and all(f["tracked"] for f in m["frames"])
    for i in (0, 11, 29):
        pose = truth.frames[i].pose
        assert m["frames"][i]["points"]["l_fin"] == pytest.approx(pose.l_fin.tolist(), abs=1e-3)
        h = math.degrees(math.atan2(-pose.m_dir[1], pose.m_dir[0]))
        assert (m["curves"]["heading"][i] - h) % 360 == pytest.approx(0, abs=1e-2) or (
            m["curves"]["heading"][i] - h
        ) % 360 == pytest.approx(360, abs=1e-2)
    c5, c4 = truth.frames[5].pose.center, truth.frames[4].pose.center
    assert m["curves"]["speed"][5] == pytest.approx(np.linalg.norm(c5 - c4) * 15.0, rel=1e-3)
    assert m["curves"]["speed"][0] is None


def test_model_mesh_and_texture(server: Any, project_dir: Path) -> None:
    from PIL import Image

    model = load_model(project_dir / "carp.fishmodel")
    mesh = get(server, "/api/model/carp")
    assert len(mesh["vertices"]) == model.n_vertices * 2
    assert np.array_equal(np.reshape(mesh["triangles"], (-1, 3)), model.triangles)
    assert np.allclose(np.reshape(mesh["uvs"], (-1, 2)), model.uvs, atol=1e-5)
    png = Image.open(io.BytesIO(get(server, "/api/model/carp/texture.png")))
    assert png.size == (model.texture.shape[1], model.texture.shape[0])
    assert call(server, "GET", "/api/model/trout")[0] == 404


def test_vertices_are_the_retargeted_animation(server: Any, project_dir: Path) -> None:
    motion = load_motion(project_dir / "fish.motion.json")
    model = load_model(project_dir / "carp.fishmodel")
    anim = retarget_motion(motion, model, progress=False)
    for frame in (0, 13, 29):
        v = get(server, f"/api/vertices/carp/{frame}")
        expect = anim.vertices[out_index(anim, frame)]
        assert np.allclose(np.reshape(v["vertices"], (-1, 2)), expect, atol=2e-3)
        assert v["controls"]["l_fin"] == pytest.approx(
            anim.controls["l_fin"][out_index(anim, frame)], abs=2e-3
        )


# -- editing -------------------------------------------------------------------------------
def test_model_edit_preview_is_the_saved_key_and_stays_in_span(server: Any) -> None:
    before = {f: np.array(get(server, f"/api/vertices/carp/{f}")["vertices"]) for f in range(30)}
    base = get(server, "/api/vertices/carp/12")
    target = (np.array(base["controls"]["l_fin"]) + [6.0, -9.0]).tolist()
    st, prev, _ = call(
        server,
        "POST",
        "/api/preview",
        {"model": "carp", "frame": 12, "point": "l_fin", "space": "model", "position": target},
    )
    assert st == 200 and prev["controls"]["l_fin"] == pytest.approx(target, abs=1e-3)
    st, state, _ = call(
        server,
        "POST",
        "/api/edits",
        {"frame": 12, "point": "l_fin", "space": "model", "target": target, "span": 4},
    )
    assert st == 201 and len(state["edits"]) == 1 and state["can_undo"]
    after = {f: np.array(get(server, f"/api/vertices/carp/{f}")["vertices"]) for f in range(30)}
    assert np.allclose(after[12], prev["vertices"], atol=2e-3)  # what the drag showed is what was saved
    changed = [f for f in range(30) if np.abs(after[f] - before[f]).max() > 1e-6]
    assert changed == [9, 10, 11, 12, 13, 14, 15]  # |f - 12| < span 4 (cosine weight > 0)
    assert get(server, "/api/vertices/carp/12")["controls"]["l_fin"] == pytest.approx(target, abs=1e-3)


def test_capture_edit_moves_the_captured_point(server: Any, project_dir: Path) -> None:
    truth = load_motion(project_dir / "fish.motion.json")
    p = truth.frames[8].pose.tail + [0.0, 7.0]
    st, state, _ = call(
        server,
        "POST",
        "/api/edits",
        {"frame": 8, "point": "tail", "space": "capture", "target": p.tolist(), "span": 3},
    )
    assert st == 201
    m = get(server, "/api/motion")
    assert m["frames"][8]["points"]["tail"] == pytest.approx(p.tolist(), abs=1e-3)
    assert m["frames"][2]["points"]["tail"] == pytest.approx(truth.frames[2].pose.tail.tolist(), abs=1e-3)
    saved = json.loads((project_dir / "edits.json").read_text())
    assert saved["format"] == "fishmocap.edits" and saved["edits"][0]["space"] == "capture"


def test_edit_list_update_delete_undo_redo(server: Any) -> None:
    e = {"frame": 3, "point": "head", "space": "model", "target": [100.0, 100.0], "span": 2}
    call(server, "POST", "/api/edits", e)
    call(server, "POST", "/api/edits", dict(e, frame=20, point="r_fin"))
    st, s, _ = call(server, "PUT", "/api/edits/1", {"span": 6})
    assert st == 200 and s["edits"][1]["span"] == 6.0 and s["edits"][1]["point"] == "r_fin"
    st, s, _ = call(server, "DELETE", "/api/edits/0")
    assert [x["frame"] for x in s["edits"]] == [20.0]
    _, s, _ = call(server, "POST", "/api/undo")
    assert [x["frame"] for x in s["edits"]] == [3.0, 20.0] and s["can_redo"]
    _, s, _ = call(server, "POST", "/api/redo")
    assert [x["frame"] for x in s["edits"]] == [20.0]
    assert call(server, "DELETE", "/api/edits/5")[0] == 404
    assert call(server, "PUT", "/api/edits/0", {"span": -2})[0] == 400
    st, sess, _ = call(server, "PUT", "/api/session", {"frame": 17, "span": 3})
    assert st == 200 and get(server, "/api/session")["frame"] == 17


def test_export_is_fishmocap_retarget_with_the_edits(server: Any, project_dir: Path) -> None:
    import av
    from PIL import Image, ImageSequence

    e = {"frame": 10, "point": "tail", "space": "model", "target": [300.0, 260.0], "span": 3}
    call(server, "POST", "/api/edits", e)
    decoded = {}
    for fmt in ("gif", "mp4"):
        st, r, _ = call(server, "POST", "/api/export", {"model": "carp", "format": fmt})
        assert st == 200 and r["file"] == f"carp.{fmt}"
        ours = project_dir / f"ours.{fmt}"
        ours.write_bytes(get(server, r["url"]))
        theirs = project_dir / f"cli.{fmt}"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "fishmocap",
                "retarget",
                str(project_dir / "fish.motion.json"),
                str(project_dir / "carp.fishmodel"),
                "-o",
                str(theirs),
                "--edits",
                str(project_dir / "edits.json"),
                "--upright",
                "rotate",  # the editor exports what it shows
                "--angles",
                "absolute",  # as the editor retargets, in the tank's frame
                "--fit",
                "none",
                "--no-progress",
            ],
            check=True,
            timeout=120,
            capture_output=True,
        )
        if fmt == "gif":
            for f in (ours, theirs):
                with Image.open(f) as im:
                    decoded[f.name] = [
                        np.asarray(x.convert("RGB"), np.int16) for x in ImageSequence.Iterator(im)
                    ]
        else:
            for f in (ours, theirs):
                with av.open(str(f)) as c:
                    decoded[f.name] = [
                        x.to_ndarray(format="rgb24").astype(np.int16) for x in c.decode(video=0)
                    ]
    # 2 s at the playable rates: GIF 50 fps (Pillow merges the held last frames), MP4 60 fps
    assert len(decoded["ours.gif"]) == len(decoded["cli.gif"]) >= 90
    assert all(np.array_equal(a, b) for a, b in zip(decoded["ours.gif"], decoded["cli.gif"], strict=True))
    # x264 is not bit-reproducible from run to run here (±1–2 levels in a few pixels)
    assert len(decoded["ours.mp4"]) == len(decoded["cli.mp4"]) == 120
    assert max(np.abs(a - b).max() for a, b in zip(decoded["ours.mp4"], decoded["cli.mp4"], strict=True)) <= 6


# -- refusals ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "path",
    [
        "/static/../server.py",
        "/static/..%2fserver.py",
        "/static/%2e%2e/project.py",
        "/api/exports/..%2f..%2fedits.json",
        "/api/exports/../edits.json",
        "/api/model/..%2fcarp",
        "/static/server.py",
        "/api/exports/.editor",
        "/static/..\\server.py",
        "/%2e%2e/%2e%2e/etc/passwd",
    ],
)
def test_no_path_traversal(server: Any, path: str) -> None:
    status, body, ctype = call(server, "GET", path)
    assert status in (400, 404) and "json" in ctype and body["error"]
    still_serving(server)


def test_oversized_malformed_and_unknown_requests(server: Any) -> None:
    host, port = server.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=30)
    conn.putrequest("POST", "/api/edits")
    conn.putheader("X-Fishmocap-Token", server.token)
    conn.putheader("Content-Type", "application/json")
    conn.putheader("Content-Length", str(5 << 20))
    conn.endheaders()
    r = conn.getresponse()
    assert r.status == 413 and "limit" in json.loads(r.read())["error"]
    conn.close()
    still_serving(server)
    for method, path, raw, want in [
        ("POST", "/api/edits", b"{not json", 400),
        ("POST", "/api/edits", b"\xff\xfe", 400),
        ("POST", "/api/edits", b"", 400),
        ("POST", "/api/edits", b"[1, 2]", 400),
        ("POST", "/api/edits", b'{"frame": 3, "point": "nose", "target": [1, 2]}', 400),
        ("POST", "/api/edits", b'{"frame": 300, "point": "head", "target": [1, 2]}', 400),
        ("POST", "/api/preview", b'{"model": "carp", "frame": 2}', 400),
        ("POST", "/api/preview", b'{"model": "carp", "frame": 2, "point": "head", "position": [1]}', 400),
        ("POST", "/api/export", b'{"model": "carp", "format": "avi"}', 400),
        ("PUT", "/api/session", b'{"frame": "x"}', 400),
        ("GET", "/api/nothing", None, 404),
        ("DELETE", "/api/project", None, 405),
        ("GET", "/api/edits/0", None, 405),
    ]:
        status, body, ctype = call(server, method, path, raw=raw)
        assert status == want, (method, path, status, body)
        assert "json" in ctype and isinstance(body["error"], str) and "\n" not in body["error"]
        still_serving(server)
    assert get(server, "/api/edits")["edits"] == []  # nothing bad got in


def test_edits_survive_a_new_server(project_dir: Path) -> None:
    import threading

    from fishmocap.web.server import make_server

    def run(fn: Any) -> None:
        srv = make_server(project_dir)
        t = threading.Thread(target=srv.serve_forever, daemon=True)
        t.start()
        try:
            fn(srv)
        finally:
            srv.shutdown()
            srv.server_close()

    run(
        lambda s: call(
            s, "POST", "/api/edits", {"frame": 5, "point": "r_fin", "space": "model", "target": [1.0, 2.0]}
        )
    )
    run(lambda s: call(s, "PUT", "/api/session", {"frame": 5}))

    def check(s: Any) -> None:
        st = get(s, "/api/edits")
        assert len(st["edits"]) == 1 and st["can_undo"]
        assert get(s, "/api/project")["session"]["frame"] == 5
        assert PoseEdit.from_dict({k: v for k, v in st["edits"][0].items() if k != "id"}).point == "r_fin"

    run(check)


def test_upload_a_picture_as_a_new_model(server: Any, base_project: Path) -> None:
    png = (base_project.parent / "carp.png").read_bytes()
    st, r, _ = call(server, "POST", "/api/models/koi", raw=png, headers={"Content-Type": "image/png"})
    assert st == 201 and r["vertices"] > 500 and r["textured"]
    assert "koi" in get(server, "/api/project")["models"]
    v = get(server, "/api/vertices/koi/3")
    assert len(v["vertices"]) == 2 * r["vertices"]
    for path, raw, want in [
        ("/api/models/koi", png, 400),  # exists already
        ("/api/models/..%2fx", png, 400),
        ("/api/models/.hidden", png, 400),
        ("/api/models/bad", b"GIF89a not accepted", 400),
    ]:
        assert call(server, "POST", path, raw=raw, headers={"Content-Type": "image/png"})[0] == want
    host, port = server.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=30)
    conn.putrequest("POST", "/api/models/huge")
    conn.putheader("X-Fishmocap-Token", server.token)
    conn.putheader("Content-Type", "image/png")
    conn.putheader("Content-Length", str(64 << 20))
    conn.endheaders()
    r2 = conn.getresponse()
    assert r2.status == 413 and "limit" in json.loads(r2.read())["error"]
    conn.close()
    still_serving(server)
