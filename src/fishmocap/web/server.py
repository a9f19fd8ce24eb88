"""The editor's HTTP server: Python's stdlib ``ThreadingHTTPServer`` and a JSON API.

Bound to 127.0.0.1 unless asked otherwise. Every request needs the launch's token and
an allowed ``Host``; writes need the editor's own ``Origin`` and a JSON content type
(:mod:`fishmocap.web.security`). Every error is a JSON object
``{"error": "<one line>"}`` with a proper status code, and the server keeps serving.
Idle or slow connections are closed after :data:`REQUEST_TIMEOUT` seconds and at most
:data:`MAX_CONNECTIONS` are served at once.

API (all JSON unless stated)
----------------------------
=======  ==================================  =============================================
GET      /                                   the page (static/index.html)
GET      /static/<file>                      the page's scripts and styles
GET      /api/project                        project facts, models, control names, session
GET      /api/motion                         per-frame captured points and motion curves
GET      /api/frame/<i>.jpg[?overlay=0]      source frame JPEG with the capture overlay
GET      /api/model/<m>                      mesh: vertices, triangles, UVs, rest points
GET      /api/model/<m>/texture.png          its texture (PNG)
POST     /api/models/<m>                     upload a picture (≤ 32 MB, ≤ 16 Mpx) → model <m>
GET      /api/vertices/<m>/<i>               retargeted vertices + controls at frame i
POST     /api/preview                        {model, frame, point, space, position}
GET      /api/edits                          {edits, can_undo, can_redo, version}
POST     /api/edits                          add an edit (same point+frame replaces)
PUT      /api/edits/<id>                     change fields of an edit
DELETE   /api/edits/<id>                     delete an edit
POST     /api/undo, /api/redo                one step back / forward
GET/PUT  /api/session                        {frame, model, span, overlay}
POST     /api/export                         {model, format: mp4|gif|glb} → {file, url}
GET      /api/exports/<file>                 download an export
=======  ==================================  =============================================
"""

from __future__ import annotations

import json
import mimetypes
import os
import re
import sys
import threading
import traceback
import webbrowser
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, unquote, urlsplit

from ..errors import FishmocapError
from .project import PathRefused, Project, ProjectError, create_project, read_layout, safe_name
from .security import CSP, Guard, is_loopback

PathLike = str | os.PathLike[str]

#: Largest JSON request body accepted (edits are a few hundred bytes).
MAX_BODY = 1 << 20
#: Largest picture upload accepted (a new target model).
MAX_UPLOAD = 32 << 20
#: Seconds a connection may sit idle or take to send a request before it is closed.
REQUEST_TIMEOUT = 30.0
#: Connections served at once (one thread each); more are closed at once.
MAX_CONNECTIONS = 32

STATIC_FILES = {
    "index.html": "text/html; charset=utf-8",
    "app.js": "text/javascript; charset=utf-8",
    "gl.js": "text/javascript; charset=utf-8",
    "style.css": "text/css; charset=utf-8",
}


class ApiError(Exception):
    """An error the client caused (or a missing thing): status + one-line message."""

    def __init__(self, status: HTTPStatus, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def _static_dir() -> Path:
    return Path(str(resources.files("fishmocap.web") / "static"))


Route = tuple[str, re.Pattern[str], str]
ROUTES: list[Route] = [
    (m, re.compile(p), h)
    for m, p, h in [
        ("GET", r"^/$", "index"),
        ("GET", r"^/favicon\.ico$", "favicon"),
        ("GET", r"^/static/(?P<file>[^/]+)$", "static"),
        ("GET", r"^/api/project$", "project"),
        ("GET", r"^/api/motion$", "motion"),
        ("GET", r"^/api/frame/(?P<i>\d{1,9})(?:\.jpg)?$", "frame"),
        ("GET", r"^/api/model/(?P<m>[^/]+)$", "model"),
        ("GET", r"^/api/model/(?P<m>[^/]+)/texture\.png$", "texture"),
        ("POST", r"^/api/models/(?P<m>[^/]+)$", "model_add"),
        ("GET", r"^/api/vertices/(?P<m>[^/]+)/(?P<i>\d{1,9})$", "vertices"),
        ("POST", r"^/api/preview$", "preview"),
        ("GET", r"^/api/edits$", "edits_list"),
        ("POST", r"^/api/edits$", "edits_add"),
        ("PUT", r"^/api/edits/(?P<id>\d{1,9})$", "edits_update"),
        ("DELETE", r"^/api/edits/(?P<id>\d{1,9})$", "edits_delete"),
        ("POST", r"^/api/undo$", "undo"),
        ("POST", r"^/api/redo$", "redo"),
        ("GET", r"^/api/session$", "session_get"),
        ("PUT", r"^/api/session$", "session_put"),
        ("POST", r"^/api/export$", "export"),
        ("GET", r"^/api/exports/(?P<file>[^/]+)$", "export_get"),
    ]
]


class EditorHandler(BaseHTTPRequestHandler):
    """One request; the :class:`Project` lives on the server object."""

    server: EditorServer
    protocol_version = "HTTP/1.1"
    server_version = "fishmocap-editor"
    # headers and body go out in two writes; with Nagle + delayed ACK each reply would
    # wait ~40 ms on loopback — far too long for dragging
    disable_nagle_algorithm = True
    #: socket timeout: a held idle connection (or a slow-loris body) is closed, not kept forever
    timeout = REQUEST_TIMEOUT

    # -- plumbing ------------------------------------------------------------------------
    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
        if self.server.verbose:
            sys.stderr.write(f"[editor] {self.address_string()} {format % args}\n")

    def _send(self, status: int, body: bytes, ctype: str, *, extra: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy", CSP)
        self.send_header("X-Frame-Options", "DENY")
        self.send_header("Referrer-Policy", "same-origin")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj: Any, status: int = 200) -> None:
        body = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
        self._send(status, body, "application/json")

    def _error(self, status: HTTPStatus, message: str) -> None:
        self._json({"error": message, "status": int(status)}, int(status))

    def _body(self) -> Any:
        raw = self._raw_body(MAX_BODY)
        try:
            return json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ApiError(HTTPStatus.BAD_REQUEST, f"malformed JSON body: {exc}") from None

    def _raw_body(self, limit: int) -> bytes:
        length_h = self.headers.get("Content-Length")
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            raise ApiError(HTTPStatus.LENGTH_REQUIRED, "chunked bodies are not accepted; send Content-Length")
        try:
            length = int(length_h) if length_h is not None else 0
        except ValueError:
            raise ApiError(HTTPStatus.BAD_REQUEST, f"Content-Length {length_h!r} is not a number") from None
        if length < 0:
            raise ApiError(HTTPStatus.BAD_REQUEST, "Content-Length is negative")
        if length > limit:
            self.close_connection = True  # don't read (or keep) the oversized rest
            raise ApiError(
                HTTPStatus.REQUEST_ENTITY_TOO_LARGE,
                f"request body of {length} bytes is over the {limit}-byte limit",
            )
        raw = self.rfile.read(length) if length else b""
        if len(raw) < length:
            self.close_connection = True
            raise ApiError(HTTPStatus.BAD_REQUEST, f"body ended after {len(raw)} of {length} bytes")
        if not raw:
            raise ApiError(HTTPStatus.BAD_REQUEST, "expected a request body, got an empty one")
        return raw

    def _dispatch(self) -> None:
        try:
            url = urlsplit(self.path)
            path = unquote(url.path)
            if "\x00" in path or any(seg in ("..", ".") for seg in path.split("/")) or "\\" in path:
                raise ApiError(HTTPStatus.BAD_REQUEST, f"path {url.path!r}: no '..', '.' or '\\' segments")
            self.query = {k: v[-1] for k, v in parse_qs(url.query).items()}
            why = self.server.guard.refusal(self.command, path, self.headers, self.query)
            if why is not None:
                self.close_connection = True  # an unread body may follow
                raise ApiError(HTTPStatus.FORBIDDEN, why)
            if path == "/" and "token" in self.query and self.command in ("GET", "HEAD"):
                # swap the token in the URL for a cookie and drop it from the address bar
                cookie = self.server.guard.set_cookie()
                self._send(
                    HTTPStatus.SEE_OTHER, b"", "text/plain", extra={"Location": "/", "Set-Cookie": cookie}
                )
                return
            allowed = []
            for method, pattern, handler in ROUTES:
                m = pattern.match(path)
                if m:
                    if method == self.command or (method == "GET" and self.command == "HEAD"):
                        getattr(self, f"h_{handler}")(**m.groupdict())
                        return
                    allowed.append(method)
            if allowed:
                self.close_connection = True  # an unread body may follow
                raise ApiError(
                    HTTPStatus.METHOD_NOT_ALLOWED, f"{self.command} {path}: allowed {', '.join(allowed)}"
                )
            self.close_connection = True
            raise ApiError(HTTPStatus.NOT_FOUND, f"no such route: {self.command} {path}")
        except ApiError as exc:
            self._error(exc.status, exc.message)
        except KeyError as exc:
            self._error(HTTPStatus.NOT_FOUND, str(exc.args[0]) if exc.args else "not found")
        except PathRefused as exc:
            self._error(HTTPStatus.BAD_REQUEST, str(exc))
        except ProjectError as exc:
            self._error(HTTPStatus.NOT_FOUND, str(exc))
        except (ValueError, TypeError) as exc:
            self._error(HTTPStatus.BAD_REQUEST, str(exc))
        except FishmocapError as exc:
            self._error(HTTPStatus.UNPROCESSABLE_ENTITY, str(exc))
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True
        except Exception as exc:  # keep serving; say what went wrong
            if self.server.verbose:
                traceback.print_exc()
            msg = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
            try:
                self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"internal error: {msg}")
            except OSError:
                self.close_connection = True

    do_GET = do_HEAD = do_POST = do_PUT = do_DELETE = _dispatch  # noqa: N815

    def do_PATCH(self) -> None:  # noqa: N802
        self._dispatch()

    # -- helpers -------------------------------------------------------------------------
    @property
    def project(self) -> Project:
        return self.server.project

    def _model_name(self, m: str) -> str:
        name = unquote(m)
        if name not in self.project.models:
            raise ApiError(
                HTTPStatus.NOT_FOUND,
                f"no model named {name!r}; the project has {sorted(self.project.models)}",
            )
        return name

    @staticmethod
    def _field(body: Any, key: str, kind: type | tuple[type, ...], what: str) -> Any:
        if not isinstance(body, dict):
            raise ApiError(HTTPStatus.BAD_REQUEST, f"expected a JSON object, got {type(body).__name__}")
        if key not in body:
            raise ApiError(HTTPStatus.BAD_REQUEST, f"missing field {key!r} ({what})")
        v = body[key]
        if isinstance(v, bool) and kind is not bool or not isinstance(v, kind):
            raise ApiError(HTTPStatus.BAD_REQUEST, f"field {key!r}: expected {what}, got {v!r}")
        return v

    # -- static --------------------------------------------------------------------------
    def h_index(self) -> None:
        self.h_static("index.html")

    def h_favicon(self) -> None:
        self._send(204, b"", "image/x-icon")

    def h_static(self, file: str) -> None:
        if file not in STATIC_FILES:
            raise ApiError(HTTPStatus.NOT_FOUND, f"no static file {file!r}")
        p = _static_dir() / file
        self._send(200, p.read_bytes(), STATIC_FILES[file])

    # -- read-only API -------------------------------------------------------------------
    def h_project(self) -> None:
        self._json(self.project.info())

    def h_motion(self) -> None:
        self._json(self.project.motion_json())

    def h_frame(self, i: str) -> None:
        overlay = self.query.get("overlay", "1") not in ("0", "false", "no")
        data = self.project.frame_jpeg(int(i), overlay=overlay)
        self._send(200, data, "image/jpeg")

    def h_model(self, m: str) -> None:
        self._json(self.project.model_json(self._model_name(m)))

    def h_model_add(self, m: str) -> None:
        name = safe_name(unquote(m), "model name")
        data = self._raw_body(MAX_UPLOAD)
        self._json({"name": name, **self.project.add_model(name, data)}, 201)

    def h_texture(self, m: str) -> None:
        self._send(200, self.project.texture_png(self._model_name(m)), "image/png")

    def h_vertices(self, m: str, i: str) -> None:
        self._json(self.project.vertices_json(self._model_name(m), int(i)))

    def h_preview(self) -> None:
        b = self._body()
        name = self._model_name(self._field(b, "model", str, "a model name"))
        frame = self._field(b, "frame", int, "a frame index")
        point = self._field(b, "point", str, "a control point name")
        pos = self._field(b, "position", list, "[x, y]")
        space = b.get("space", "model")
        self._json(self.project.preview(name, frame, point, pos, space))

    # -- edits ---------------------------------------------------------------------------
    def _edits_state(self, status: int = 200, **extra: Any) -> None:
        self._send(status, self.project.edits.state_json(**extra), "application/json")

    def h_edits_list(self) -> None:
        self._edits_state()

    def _check_edit_frame(self, body: Any) -> None:
        self.project.check_edit(body)

    def h_edits_add(self) -> None:
        b = self._body()
        self._check_edit_frame(b)
        eid = self.project.edits.add(b)
        self._edits_state(201, id=eid)

    def h_edits_update(self, id: str) -> None:  # noqa: A002
        b = self._body()
        edits = self.project.edits.list()
        if isinstance(b, dict) and 0 <= int(id) < len(edits):
            self.project.check_edit(dict(edits[int(id)], **b))
        self.project.edits.update(int(id), b)
        self._edits_state()

    def h_edits_delete(self, id: str) -> None:  # noqa: A002
        self.project.edits.delete(int(id))
        self._edits_state()

    def h_undo(self) -> None:
        done = self.project.edits.undo()
        self._edits_state(done=done)

    def h_redo(self) -> None:
        done = self.project.edits.redo()
        self._edits_state(done=done)

    def h_session_get(self) -> None:
        self._json(self.project.session.get())

    def h_session_put(self) -> None:
        b = self._body()
        if isinstance(b, dict):
            if isinstance(b.get("frame"), int) and not isinstance(b.get("frame"), bool):
                self.project.check_frame(b["frame"])
            if isinstance(b.get("model"), str):
                self._model_name(b["model"])
        self._json(self.project.session.update(b))

    # -- export --------------------------------------------------------------------------
    def h_export(self) -> None:
        b = self._body()
        name = self._model_name(self._field(b, "model", str, "a model name"))
        fmt = self._field(b, "format", str, "mp4, gif, glb or json")
        out = self.project.export(name, fmt)
        self._json({"file": out.name, "url": f"/api/exports/{out.name}", "bytes": out.stat().st_size})

    def h_export_get(self, file: str) -> None:
        p = self.project.export_path(unquote(file))
        ctype = mimetypes.guess_type(p.name)[0] or "application/octet-stream"
        if p.suffix == ".glb":
            ctype = "model/gltf-binary"
        self._send(
            200, p.read_bytes(), ctype, extra={"Content-Disposition": f'attachment; filename="{p.name}"'}
        )


class EditorServer(ThreadingHTTPServer):
    """A threading HTTP server that holds one :class:`Project`."""

    daemon_threads = True
    allow_reuse_address = True

    def __init__(
        self,
        address: tuple[str, int],
        project: Project,
        *,
        verbose: bool = False,
        token: str | None = None,
        max_connections: int = MAX_CONNECTIONS,
    ) -> None:
        self.project = project
        self.verbose = verbose
        self._slots = threading.BoundedSemaphore(max_connections)
        super().__init__(address, EditorHandler)
        host, port = self.server_address[:2]
        self.guard = Guard(str(host), int(port)) if token is None else Guard(str(host), int(port), token)

    @property
    def token(self) -> str:
        """This launch's secret (in :attr:`url`)."""
        return self.guard.token

    @property
    def base_url(self) -> str:
        """The editor's address without the token."""
        host, port = self.server_address[:2]
        host = str(host)
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{port}/"

    @property
    def url(self) -> str:
        """The page's address with the token: what is printed and opened."""
        return f"{self.base_url}?token={self.token}"

    def process_request(self, request: Any, client_address: Any) -> None:
        # one thread per connection, but a bounded number of them: the rest are closed
        if not self._slots.acquire(blocking=False):
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self._slots.release()
            raise

    def process_request_thread(self, request: Any, client_address: Any) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._slots.release()


def make_server(
    project_dir: PathLike,
    *,
    port: int = 0,
    host: str = "127.0.0.1",
    video: PathLike | None = None,
    verbose: bool = False,
    token: str | None = None,
) -> EditorServer:
    """An editor server for an existing project folder, bound but not yet serving.

    Call ``serve_forever()`` (e.g. in a thread) and ``shutdown()``; ``server.url`` is the
    page's address with this launch's token (``port=0`` picks a free port), ``server.token``
    the token itself (a fresh random one unless given). ``video`` overrides the project's
    source video (when it moved).
    """
    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"port: expected 0..65535, got {port!r}")
    project = Project(project_dir, video=video)
    return EditorServer((host, port), project, verbose=verbose, token=token)


def _needs_creation(project_dir: Path) -> bool:
    if not project_dir.exists():
        return True
    try:
        read_layout(project_dir)
    except ProjectError:
        return True
    return False


def run_editor(
    project_dir: PathLike,
    *,
    port: int = 0,
    host: str = "127.0.0.1",
    open_browser: bool = True,
    video: PathLike | None = None,
    picture: PathLike | None = None,
    progress: bool = True,
    ready: Callable[[EditorServer], None] | None = None,
) -> None:
    """Serve the editor for ``project_dir`` until interrupted (Ctrl-C).

    A folder without a project is created from ``video`` + ``picture`` first (capture,
    model building, with progress printed). With both given for an existing project,
    ``video`` only overrides where its source video is.
    """
    root = Path(project_dir)
    if _needs_creation(root):
        if video is None or picture is None:
            raise ProjectError(
                f"{root} is not an editor project (no motion or model); "
                "pass --video and --picture to create it"
            )
        print(f"creating project {root} …", flush=True)
        create_project(root, video, picture, progress=progress)
        video = None
    elif picture is not None:
        print(f"note: {root} is already a project; --picture ignored", flush=True)
        video = video if video is not None and Path(video).exists() else None
    server = make_server(root, port=port, host=host, video=video)
    url = server.url
    print(f"fishmocap editor: {url}  (project {server.project.root}; Ctrl-C to stop)", flush=True)
    if not is_loopback(host):
        print(
            f"warning: the editor listens on {host}, so other machines can reach it; anyone who "
            "has the URL above (its token) can read and change this project",
            flush=True,
        )
    if ready is not None:
        ready(server)
    if open_browser:
        threading.Timer(0.3, lambda: webbrowser.open(url)).start()
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        print("\nstopping the editor (every edit is saved)", flush=True)
    finally:
        server.server_close()


def main(argv: list[str] | None = None) -> int:
    """``python -m fishmocap.web.server PROJECT [PORT]`` (used by the crash test)."""
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: python -m fishmocap.web.server PROJECT_DIR [PORT]", file=sys.stderr)
        return 2
    port = int(args[1]) if len(args) > 1 else 0
    try:
        run_editor(args[0], port=port, open_browser=False, progress=False)
    except FishmocapError as exc:
        print(f"fishmocap: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
