"""The editor refuses other web pages and absurd input (issue 16): token, Host, Origin,
content types, decompression bombs, held connections, absurd edits."""

from __future__ import annotations

import hashlib
import http.client
import socket
import time
from pathlib import Path
from typing import Any

import pytest

from .test_server import call, get, still_serving


def _project_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


EDIT = {"frame": 5, "point": "head", "space": "capture", "target": [100.0, 90.0], "span": 2}


def test_hostile_requests_are_refused_and_the_project_untouched(server: Any, project_dir: Path) -> None:
    st, _, _ = call(server, "POST", "/api/edits", EDIT)
    assert st == 201
    (project_dir / "exports").mkdir(exist_ok=True)
    before = _project_digest(project_dir)
    own = f"http://127.0.0.1:{server.server_address[1]}"
    hostile: list[tuple[str, str, Any, dict[str, str | None]]] = [
        # a cross-site page: text/plain "simple" requests, with and without the cookie
        ("POST", "/api/undo", None, {"Content-Type": "text/plain", "Origin": "http://evil.example"}),
        ("POST", "/api/undo", None, {"Content-Type": "text/plain"}),
        ("POST", "/api/edits", EDIT, {"Content-Type": "text/plain;charset=UTF-8"}),
        ("POST", "/api/edits", EDIT, {"Origin": "http://evil.example"}),
        ("POST", "/api/edits", EDIT, {"Origin": "null"}),
        ("POST", "/api/edits", EDIT, {"Origin": None, "Referer": "http://evil.example/page"}),
        ("DELETE", "/api/edits/0", None, {"Origin": "http://evil.example"}),
        ("POST", "/api/export", {"model": "carp", "format": "gif"}, {"Origin": "http://evil.example"}),
        ("PUT", "/api/session", {"frame": 3}, {"Content-Type": "application/x-www-form-urlencoded"}),
        # DNS rebinding: evil.example resolves to 127.0.0.1; the token does not help it
        ("GET", "/api/frame/3.jpg", None, {"Host": "evil.example"}),
        ("GET", "/api/project", None, {"Host": f"evil.example:{server.server_address[1]}"}),
        ("POST", "/api/undo", None, {"Host": "evil.example", "Origin": "http://evil.example"}),
        # no token (a page that guessed the port), or a wrong one
        ("GET", "/api/frame/3.jpg", None, {"X-Fishmocap-Token": None}),
        ("GET", "/", None, {"X-Fishmocap-Token": None}),
        ("GET", "/api/project", None, {"X-Fishmocap-Token": "guess"}),
        ("POST", "/api/undo", None, {"X-Fishmocap-Token": None, "Origin": own}),
        # the cookie alone, with no Origin or Referer to show where the request came from
        (
            "POST",
            "/api/undo",
            None,
            {"X-Fishmocap-Token": None, "Cookie": f"{server.guard.cookie_name}={server.token}"},
        ),
    ]
    for method, path, body, headers in hostile:
        st, r, ctype = call(server, method, path, body, headers=headers)
        assert st == 403, (method, path, headers, st, r)
        assert "json" in ctype and r["error"]
    assert _project_digest(project_dir) == before
    png = _bomb_png()
    st, r, _ = call(server, "POST", "/api/models/bomb", raw=png, headers={"Content-Type": "text/plain"})
    assert st == 403
    assert get(server, "/api/edits")["can_undo"] and len(get(server, "/api/edits")["edits"]) == 1
    still_serving(server)


def test_the_page_and_writes_from_it_still_work(server: Any) -> None:
    """The token URL sets a cookie and redirects; same-origin writes with it pass."""
    host, port = server.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=30)
    conn.request("GET", "/?token=" + server.token)
    r = conn.getresponse()
    r.read()
    assert r.status == 303 and r.getheader("Location") == "/"
    cookie = r.getheader("Set-Cookie")
    assert cookie and "HttpOnly" in cookie and "SameSite=Strict" in cookie and server.token in cookie
    conn.close()
    jar = {"X-Fishmocap-Token": None, "Cookie": cookie.split(";")[0]}
    st, html, _ = call(server, "GET", "/", headers=jar)
    assert st == 200 and b"/static/app.js" in html
    conn = http.client.HTTPConnection(host, port, timeout=30)
    conn.request("GET", "/", headers={"Cookie": cookie.split(";")[0]})
    r = conn.getresponse()
    r.read()
    csp = r.getheader("Content-Security-Policy") or ""
    assert "frame-ancestors 'none'" in csp and r.getheader("X-Frame-Options") == "DENY"
    conn.close()
    own = {**jar, "Origin": f"http://127.0.0.1:{port}"}
    st, r, _ = call(server, "POST", "/api/edits", EDIT, headers=own)
    assert st == 201
    st, r, _ = call(server, "POST", "/api/undo", headers={**jar, "Referer": f"http://127.0.0.1:{port}/"})
    assert st == 200 and r["done"]
    for name in ("localhost", "127.0.0.1"):
        st, _, _ = call(server, "GET", "/api/project", headers={"Host": f"{name}:{port}"})
        assert st == 200


def _bomb_png(side: int = 9000) -> bytes:
    """A PNG of ~80 kB that decodes to side² pixels (81 Mpx: under Pillow's own bomb limit)."""
    import struct
    import zlib

    row = b"\x00" + b"\x00" * side  # filter byte + one grey byte per pixel
    comp = zlib.compressobj(9)
    body = b"".join(comp.compress(row) for _ in range(side)) + comp.flush()

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", body) + chunk(b"IEND", b"")


def test_decompression_bomb_upload_is_refused_quickly(server: Any, project_dir: Path) -> None:
    png = _bomb_png()
    assert len(png) < 1 << 20
    t0 = time.perf_counter()
    st, r, _ = call(server, "POST", "/api/models/bomb", raw=png, headers={"Content-Type": "image/png"})
    assert st == 400 and "Mpx" in r["error"], r
    assert time.perf_counter() - t0 < 5
    assert not list(project_dir.glob("bomb*"))
    still_serving(server)


@pytest.mark.parametrize(
    "edit",
    [
        {"frame": 5, "point": "head", "target": [1e308, 1e308]},
        {"frame": 5, "point": "head", "space": "model", "target": [1e308, 1e308]},
        {"frame": 5, "point": "head", "target": [1e7, 10]},
        {"frame": True, "point": "head", "target": [10, 10]},
        {"frame": 5, "point": "head", "target": [True, 10]},
        {"frame": 5, "point": "head", "target": [10, 10], "span": False},
        {"frame": 5, "point": "head", "target": [10, 10], "span": 1e300},
    ],
)
def test_absurd_edits_are_refused(server: Any, edit: dict[str, Any]) -> None:
    st, r, _ = call(server, "POST", "/api/edits", edit)
    assert st == 400 and r["error"], r
    assert get(server, "/api/edits")["edits"] == []
    assert call(server, "GET", "/api/frame/3.jpg")[0] == 200


def test_held_connections_time_out_and_are_bounded(project_dir: Path, monkeypatch: Any) -> None:
    import threading

    from fishmocap.web import server as server_mod

    monkeypatch.setattr(server_mod.EditorHandler, "timeout", 0.5)
    srv = server_mod.make_server(project_dir)
    srv._slots = threading.BoundedSemaphore(4)  # type: ignore[attr-defined]
    t = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    t.start()
    try:
        held = [socket.create_connection(srv.server_address[:2], timeout=5) for _ in range(8)]
        for s in held:
            s.sendall(b"GET /api/project HTTP/1.1\r\n")  # and never finish the request
        t0 = time.perf_counter()
        for s in held:  # each is closed by the server: timed out, or refused over the bound
            assert s.recv(1024) == b""
            s.close()
        assert time.perf_counter() - t0 < 3
        time.sleep(0.2)
        assert get(srv, "/api/project")["models"]
    finally:
        srv.shutdown()
        srv.server_close()
        t.join(5)
