"""The map's HTTP server: the page, its static files and the live stream; read-only.

Standard library only (``ThreadingHTTPServer``): one thread per browser, each holding a
Server-Sent Events stream (a snapshot on connect, then deltas at most ``MAX_UPDATES_HZ`` a
second). It answers GET and HEAD and nothing else, so a page can send no command. Bound to
127.0.0.1 by default; bound anywhere else, every request needs the access token (in the URL,
then in a cookie the page keeps), or gets 401.
"""

from __future__ import annotations

import hmac
import json
import secrets
import threading
import time
from http import HTTPStatus
from http.cookies import SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from ftpgcs.errors import InputError
from ftpgcs.web.live import LiveMap

MAX_UPDATES_HZ = 10.0
KEEPALIVE_S = 10.0
"""A comment line this often on a quiet stream, so that a closed browser is noticed."""
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
_COOKIE = "ftpgcs_token"
_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".txt": "text/plain; charset=utf-8",
}


def parse_bind(text: str | None) -> tuple[str, int]:
    """``--web [HOST:]PORT`` (None or "": a free port on 127.0.0.1).

    >>> parse_bind("8080"), parse_bind("0.0.0.0:8080"), parse_bind(None)
    (('127.0.0.1', 8080), ('0.0.0.0', 8080), ('127.0.0.1', 0))
    """
    if not text:
        return "127.0.0.1", 0
    host, _, port = text.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise InputError(f"--web {text}: expected [HOST:]PORT with PORT in 0..65535")
    return host, int(port)


def read_token(path: str | Path) -> str:
    """The access token in ``--web-token FILE`` (its first line, at least 16 characters)."""
    try:
        token = Path(path).read_text(encoding="utf-8").strip().splitlines()
    except OSError as error:
        raise InputError(f"--web-token {path}: {error.strerror or error}") from None
    if not token or len(token[0].strip()) < 16 or not token[0].strip().isprintable():
        raise InputError(f"--web-token {path}: the token must be one line of >= 16 characters")
    return token[0].strip()


class MapServer:
    """The page and its stream of ``live``, served from a thread until ``close``.

    ``token`` None: no token asked for, allowed only on a loopback address; on any other
    address a token is required (generated if not given).
    """

    def __init__(
        self,
        live: LiveMap,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        token: str | None = None,
        require_token: bool | None = None,
    ) -> None:
        self.live = live
        loopback = host in LOOPBACK_HOSTS
        if require_token is None:
            require_token = not loopback or token is not None
        if not require_token and not loopback:
            raise InputError(f"--web {host}: a non-loopback address needs an access token")
        self.token = (token or secrets.token_urlsafe(24)) if require_token else None
        self._stopping = threading.Event()
        handler = type("_Handler", (_Handler,), {"map_server": self})
        try:
            self._httpd = ThreadingHTTPServer((host, port), handler)
        except OSError as error:
            raise InputError(f"--web {host}:{port}: cannot listen: {error.strerror}") from None
        self._httpd.daemon_threads = True
        self.host = host
        self.port = int(self._httpd.server_address[1])
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, name="ftpgcs-web", daemon=True
        )
        self._thread.start()

    @property
    def url(self) -> str:
        """What to open in a browser (with the token, where one is needed)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        query = f"?token={self.token}" if self.token else ""
        return f"http://{host}:{self.port}/{query}"

    @property
    def stopping(self) -> bool:
        return self._stopping.is_set()

    def close(self) -> None:
        """Stop serving; open streams end within a second. Twice is once."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        self.live.close()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> MapServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def allowed(self, query_token: str | None, cookie_header: str | None) -> bool:
        if self.token is None:
            return True
        given = query_token
        if given is None and cookie_header:
            cookie = SimpleCookie()
            try:
                cookie.load(cookie_header)
            except Exception:  # a malformed cookie header is no token
                return False
            if _COOKIE in cookie:
                given = cookie[_COOKIE].value
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())

    def csp(self) -> str:
        """'self' only; a --tiles URL adds its origin for images."""
        img = "'self' data:"
        tiles = self.live.tiles
        if tiles:
            # Leaflet's "{s}" subdomains become a CSP wildcard.
            parts = urlsplit(str(tiles).replace("{s}", "SUBDOMAIN"))
            if parts.scheme in ("http", "https") and parts.netloc:
                img += f" {parts.scheme}://{parts.netloc.replace('SUBDOMAIN', '*')}"
        return (
            "default-src 'self'; script-src 'self'; style-src 'self'; "
            f"img-src {img}; connect-src 'self'; object-src 'none'; base-uri 'none'; "
            "frame-ancestors 'none'; form-action 'none'"
        )


class _Handler(BaseHTTPRequestHandler):
    map_server: MapServer
    server_version = "ftpgcs"
    sys_version = ""
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:
        """Quiet: the terminal belongs to the flight's view."""

    def do_HEAD(self) -> None:
        self._serve(body=False)

    def do_GET(self) -> None:
        self._serve(body=True)

    def _refuse(self) -> None:
        self._send(HTTPStatus.METHOD_NOT_ALLOWED, b"read-only\n", "text/plain", allow=True)

    do_POST = do_PUT = do_DELETE = do_PATCH = _refuse

    def _send(
        self,
        status: HTTPStatus,
        payload: bytes,
        kind: str,
        *,
        body: bool = True,
        cookie: str | None = None,
        allow: bool = False,
    ) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(payload)))
        self._common_headers()
        if allow:
            self.send_header("Allow", "GET, HEAD")
        if cookie:
            self.send_header("Set-Cookie", cookie)
        self.end_headers()
        if body:
            self.wfile.write(payload)

    def _common_headers(self) -> None:
        self.send_header("Content-Security-Policy", self.map_server.csp())
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("Cache-Control", "no-store")

    def _serve(self, body: bool) -> None:
        parts = urlsplit(self.path)
        query = parse_qs(parts.query)
        token = query.get("token", [None])[0]
        server = self.map_server
        if not server.allowed(token, self.headers.get("Cookie")):
            self._send(HTTPStatus.UNAUTHORIZED, b"401: access token needed\n", "text/plain")
            return
        cookie = None
        if server.token is not None and token is not None:
            # The page's own requests (scripts, the stream) then carry the token themselves.
            cookie = f"{_COOKIE}={server.token}; Path=/; HttpOnly; SameSite=Strict"
        path = parts.path
        if path in ("/", "/index.html"):
            self._static("index.html", body, cookie)
        elif path.startswith("/static/"):
            self._static(path[len("/static/") :], body, cookie)
        elif path == "/snapshot.json":
            payload = json.dumps(server.live.snapshot(), allow_nan=False).encode()
            self._send(HTTPStatus.OK, payload, "application/json", body=body, cookie=cookie)
        elif path == "/events":
            self._stream(body)
        else:
            self._send(HTTPStatus.NOT_FOUND, b"404\n", "text/plain", body=body)

    def _static(self, name: str, body: bool, cookie: str | None) -> None:
        root = resources.files("ftpgcs.web").joinpath("static")
        parts = name.split("/")
        if not name or any(p in ("", ".", "..") for p in parts):
            self._send(HTTPStatus.NOT_FOUND, b"404\n", "text/plain", body=body)
            return
        target = root.joinpath(*parts)
        suffix = "." + parts[-1].rpartition(".")[2]
        if not target.is_file() or suffix not in _TYPES:
            self._send(HTTPStatus.NOT_FOUND, b"404\n", "text/plain", body=body)
            return
        self._send(HTTPStatus.OK, target.read_bytes(), _TYPES[suffix], body=body, cookie=cookie)

    def _stream(self, body: bool) -> None:
        """Server-Sent Events: ``snapshot`` once, then ``delta`` whenever the map changed."""
        server, live = self.map_server, self.map_server.live
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self._common_headers()
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        if not body:
            return
        try:
            snapshot = live.snapshot()
            self._event("snapshot", snapshot)
            since = snapshot["version"]
            last_sent = time.monotonic()
            while not server.stopping:
                version = live.wait(since, KEEPALIVE_S if not live.closed else 1.0)
                if server.stopping:
                    break
                if version == since:
                    self.wfile.write(b": keepalive\n\n")
                    self.wfile.flush()
                    if live.closed:
                        # Nothing more will come; wait for the page to go (or the server).
                        time.sleep(1.0)
                    continue
                # At most MAX_UPDATES_HZ: what changes meanwhile is merged into one delta.
                pause = last_sent + 1.0 / MAX_UPDATES_HZ - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
                delta = live.delta(since)
                since = delta["version"]
                self._event("delta", delta)
                last_sent = time.monotonic()
        except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError):
            return  # the browser went away

    def _event(self, name: str, doc: dict[str, Any]) -> None:
        data = json.dumps(doc, allow_nan=False, separators=(",", ":"))
        self.wfile.write(f"event: {name}\ndata: {data}\n\n".encode())
        self.wfile.flush()


__all__ = ["LOOPBACK_HOSTS", "MAX_UPDATES_HZ", "MapServer", "parse_bind", "read_token"]
