"""Who may drive the editor: a per-launch token, a Host allow-list, same-origin writes.

The editor serves a user's frames and rewrites their project, so any other web page the
user has open must not be able to read or change it (the defences Jupyter uses):

* **token** — a random secret made at each launch, in the URL the editor prints and
  opens (``http://127.0.0.1:PORT/?token=…``). The page exchanges it for a cookie
  (``HttpOnly; SameSite=Strict``) and is redirected to the bare URL; every other request
  needs the cookie, an ``Authorization: token …`` / ``X-Fishmocap-Token`` header, or
  ``?token=``. No token → 403.
* **Host allow-list** — ``Host`` must name the loopback interface (``127.0.0.1``,
  ``localhost``, ``[::1]``) or the interface the editor was bound to: a DNS-rebinding page
  (``Host: evil.example``) is refused even before the token is checked.
* **same origin for writes** — a state-changing request (POST, PUT, DELETE, PATCH) whose
  ``Origin`` (or, without one, ``Referer``) is not the editor's own is refused; without
  either header the token must come in a header or the query, not the cookie alone.
* **content types** — the API's writes must say ``application/json`` (an upload:
  ``image/png``, ``image/jpeg`` or ``image/webp``). Cross-site "simple" requests
  (``text/plain``, form posts) are refused, and a cross-origin ``fetch`` with these types
  needs a CORS preflight, which the editor never grants.
* **Content-Security-Policy** with ``frame-ancestors 'none'`` (no click-jacking frames).
"""

from __future__ import annotations

import hmac
import secrets
from collections.abc import Mapping
from dataclasses import dataclass, field
from email.message import Message
from http.cookies import CookieError, SimpleCookie
from urllib.parse import urlsplit

#: Request headers: the server's ``email.message.Message`` or a plain mapping (tests).
Headers = Mapping[str, str] | Message

#: Interfaces (as the ``Host`` header names them) that are this machine only.
LOOPBACK_HOSTS = frozenset({"127.0.0.1", "localhost", "::1", "[::1]"})
#: Methods that change state and so need a same-origin request.
WRITE_METHODS = frozenset({"POST", "PUT", "DELETE", "PATCH"})
#: Content types accepted for the picture upload route.
IMAGE_TYPES = frozenset({"image/png", "image/jpeg", "image/webp"})

CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
    "frame-ancestors 'none'"
)


def is_loopback(host: str) -> bool:
    """Whether an interface name or address is this machine only."""
    return host in LOOPBACK_HOSTS or host.startswith("127.")


def _split_host(value: str) -> tuple[str, str | None]:
    """``'[::1]:8000'`` → ``('::1', '8000')``; ``'localhost'`` → ``('localhost', None)``."""
    value = value.strip().lower()
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return value, None
        host, rest = value[1:end], value[end + 1 :]
        return host, rest[1:] if rest.startswith(":") else None
    if value.count(":") == 1:
        host, port = value.split(":")
        return host, port
    return value, None


@dataclass
class Guard:
    """The editor's request policy for one launch (one token, one bound address).

    Parameters
    ----------
    host, port : the interface and port the server is bound to.
    token : the launch's secret; a fresh ``secrets.token_urlsafe(32)`` by default.
    """

    host: str
    port: int
    token: str = field(default_factory=lambda: secrets.token_urlsafe(32))

    @property
    def cookie_name(self) -> str:
        # cookies are not separated by port: one per editor port, so two editors coexist
        return f"fishmocap-editor-{self.port}"

    @property
    def any_host(self) -> bool:
        """Bound to a wildcard or another machine's interface: any ``Host`` may arrive
        (the token then carries the whole defence)."""
        return not is_loopback(self.host.lower())

    def host_allowed(self, host_header: str | None) -> bool:
        if not host_header:
            return False
        name, port = _split_host(host_header)
        if port is not None and port != str(self.port):
            return False
        if self.any_host:
            return True
        return is_loopback(name) or name == self.host.lower().strip("[]")

    def token_ok(self, candidate: str | None) -> bool:
        return bool(candidate) and hmac.compare_digest(str(candidate).encode(), self.token.encode())

    def cookie_token(self, cookie_header: str | None) -> str | None:
        if not cookie_header:
            return None
        jar: SimpleCookie = SimpleCookie()
        try:
            jar.load(cookie_header)
        except CookieError:
            return None
        morsel = jar.get(self.cookie_name)
        return morsel.value if morsel is not None else None

    @staticmethod
    def header_token(headers: Headers) -> str | None:
        auth = headers.get("Authorization") or ""
        if auth.lower().startswith("token "):
            return auth[6:].strip()
        return headers.get("X-Fishmocap-Token")

    def set_cookie(self) -> str:
        return f"{self.cookie_name}={self.token}; Path=/; HttpOnly; SameSite=Strict"

    def refusal(
        self, method: str, path: str, headers: Headers, query: Mapping[str, str]
    ) -> str | None:
        """Why this request is refused (403), or ``None`` when it may proceed."""
        host = headers.get("Host")
        if not self.host_allowed(host):
            return f"Host {host!r} is not this editor's address (DNS rebinding refused)"
        if path == "/favicon.ico":
            return None
        strong = self.header_token(headers) or query.get("token")
        cookie = self.cookie_token(headers.get("Cookie"))
        if not (self.token_ok(strong) or self.token_ok(cookie)):
            return (
                "missing or wrong token: open the editor with the URL that `fishmocap edit` "
                "printed (…/?token=…)"
            )
        if method not in WRITE_METHODS:
            return None
        origin = headers.get("Origin")
        referer = headers.get("Referer")
        own = f"http://{host}".lower()
        if origin is not None:
            if origin.lower() != own:
                return f"cross-origin request refused (Origin {origin!r}, expected {own!r})"
        elif referer is not None:
            ref = urlsplit(referer)
            if f"{ref.scheme}://{ref.netloc}".lower() != own:
                return f"cross-origin request refused (Referer {referer!r})"
        elif not self.token_ok(strong):
            return "a request without Origin or Referer needs the token in a header, not a cookie"
        ctype = (headers.get("Content-Type") or "").split(";")[0].strip().lower()
        if path.startswith("/api/models/"):
            if ctype not in IMAGE_TYPES:
                want = ", ".join(sorted(IMAGE_TYPES))
                return f"upload Content-Type {ctype or 'none'!r}: expected one of {want}"
        elif ctype != "application/json":
            return f"Content-Type {ctype or 'none'!r}: the API takes application/json only"
        return None


__all__ = ["CSP", "Guard", "is_loopback"]
