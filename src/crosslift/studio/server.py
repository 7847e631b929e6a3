"""The studio's HTTP server (standard library only).

Safety on a shared machine: it binds 127.0.0.1 only; every request needs the session's random
token, as ``?token=`` in the URL (the address printed at start), an ``X-Studio-Token`` header
or, for GET only, the cookie the first page load sets, else 403; files are served only from the
output folder and the package's ``static`` folder, by a resolved path that must stay inside
them (anything else, traversal included, is 404); request bodies are limited to
:data:`MAX_BODY` bytes and URLs to :data:`MAX_URL`.

Routes
------
``GET /``                  the page
``GET /static/PATH``       its scripts, styles and the vendored three.js
``GET /files/PATH``        a file of the output folder (``?download=1``: as an attachment)
``GET /api/state``         views, strokes, priors, job and result (JSON)
``GET /api/events``        server-sent events: job progress, results, stroke changes
``GET /api/scene``         the 3D viewer's data (quads, field hatching, singularities)
``PUT /api/strokes``       store and rasterize the strokes document
``POST /api/solve``        start field + quads in a worker (409 while a job runs)
``POST /api/cancel``       terminate the running job
``POST /api/prior``        ``{"name": PRIOR}``: a prior's guidance as the start of every view
"""

from __future__ import annotations

import hmac
import http.cookies
import json
import mimetypes
import os
import secrets
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from crosslift.errors import CrossLiftError
from crosslift.studio.session import JobBusy, scene

__all__ = ["MAX_BODY", "MAX_URL", "STATIC", "StudioServer", "make_server"]

MAX_BODY = 16 * 1024 * 1024  # a strokes document of MAX_POINTS points is about 6 MB
MAX_URL = 4096
STATIC = os.path.join(os.path.dirname(__file__), "static")
HOST = "127.0.0.1"


def contained_file(root: str, rel: str) -> str | None:
    """``root/rel`` when it is an existing regular file inside ``root`` after resolving ``..``
    and symbolic links, else None."""
    root = os.path.realpath(root)
    p = os.path.realpath(os.path.join(root, rel.lstrip("/")))
    if os.path.commonpath([root, p]) != root or not os.path.isfile(p):
        return None
    return p


class StudioServer(ThreadingHTTPServer):
    daemon_threads = True  # open event streams must not hold up the shutdown
    allow_reuse_address = False

    def __init__(self, session, port: int = 0, token: str | None = None):
        self.session = session
        self.token = token or secrets.token_urlsafe(24)
        super().__init__((HOST, port), Handler)
        self.port = self.server_address[1]
        self.cookie_name = f"crosslift_studio_{self.port}"  # cookies ignore ports: one name per studio

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}/?token={self.token}"


def make_server(session, port: int = 0) -> StudioServer:
    return StudioServer(session, port)


class Handler(BaseHTTPRequestHandler):
    server: StudioServer
    protocol_version = "HTTP/1.1"
    server_version = "crosslift-studio"

    def log_message(self, fmt, *args):  # requests are not news on stderr
        pass

    # ------------------------------------------------------------------ helpers

    def _send(self, code: int, body: bytes = b"", ctype: str = "text/plain; charset=utf-8", headers=None):
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj, code: int = 200):
        self._send(code, json.dumps(obj).encode(), "application/json")

    def _error(self, code: int, message: str):
        self._json({"error": message}, code)

    def _authorized(self, query, cookie_ok: bool = True) -> bool:
        want = self.server.token.encode()
        given = query.get("token", [None])[0] or self.headers.get("X-Studio-Token")
        if given is None and cookie_ok:
            jar = http.cookies.SimpleCookie()
            try:
                jar.load(self.headers.get("Cookie", ""))
            except http.cookies.CookieError:
                return False
            c = jar.get(self.server.cookie_name)
            given = c.value if c is not None else None
        return given is not None and hmac.compare_digest(given.encode(), want)

    def _body(self):
        """The request's JSON body (None after an error reply)."""
        n = self.headers.get("Content-Length")
        if n is None or not n.isdigit():
            self._error(411, "a Content-Length is required")
            return None
        if int(n) > MAX_BODY:
            self._error(413, f"request body over {MAX_BODY} bytes")
            self.close_connection = True
            return None
        raw = self.rfile.read(int(n)) if int(n) else b"{}"
        try:
            return json.loads(raw)
        except (ValueError, UnicodeDecodeError):
            self._error(400, "the body is not JSON")
            return None

    def _file(self, path: str, download: bool = False):
        ctype = mimetypes.guess_type(path)[0] or "application/octet-stream"
        if ctype.startswith("text/") or ctype in ("application/javascript", "application/json"):
            ctype += "; charset=utf-8"
        with open(path, "rb") as fh:
            body = fh.read()
        headers = {}
        if download:
            headers["Content-Disposition"] = f'attachment; filename="{os.path.basename(path)}"'
        self._send(200, body, ctype, headers)

    # ------------------------------------------------------------------ dispatch

    def _route(self, method: str):
        if len(self.path) > MAX_URL:
            self._error(414, "URL too long")
            return
        url = urllib.parse.urlsplit(self.path)
        query = urllib.parse.parse_qs(url.query)
        # a change needs the token itself, not only the cookie another local page could ride on
        if not self._authorized(query, cookie_ok=method == "get"):
            self._error(403, "missing or wrong token: open the address that 'crosslift studio' printed")
            return
        path = urllib.parse.unquote(url.path)
        try:
            head = path.strip("/").split("/")[0].replace(".", "_") or "index"
            handler = getattr(self, f"_{method}_{head}", None)
            if handler is None:
                self._error(404, "not found")
                return
            handler(path, query)
        except CrossLiftError as exc:
            self._error(400, str(exc))
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True

    def do_GET(self):
        self._route("get")

    def do_HEAD(self):
        self._route("get")

    def do_PUT(self):
        self._route("put")

    def do_POST(self):
        self._route("post")

    # ------------------------------------------------------------------ GET

    def _get_index(self, path, query):
        if path != "/":
            self._error(404, "not found")
            return
        with open(os.path.join(STATIC, "index.html"), "rb") as fh:
            body = fh.read()
        cookie = (f"{self.server.cookie_name}={self.server.token}; Path=/; HttpOnly; SameSite=Strict")
        self._send(200, body, "text/html; charset=utf-8", {"Set-Cookie": cookie})

    def _get_favicon_ico(self, path, query):
        self._send(204)

    def _get_static(self, path, query):
        p = contained_file(STATIC, path[len("/static/"):])
        if p is None:
            self._error(404, "not found")
            return
        self._file(p)

    def _get_files(self, path, query):
        p = contained_file(self.server.session.out, path[len("/files/"):])
        if p is None:
            self._error(404, "not found")
            return
        self._file(p, download=query.get("download", ["0"])[0] == "1")

    def _get_api(self, path, query):
        s = self.server.session
        if path == "/api/state":
            self._json(s.state())
        elif path == "/api/scene":
            self._json(scene(s.out))
        elif path == "/api/events":
            self._events(query)
        else:
            self._error(404, "not found")

    def _events(self, query):
        """Server-sent events from the session's log; ``Last-Event-ID`` (or ``?since=``) resumes."""
        s = self.server.session
        last = self.headers.get("Last-Event-ID") or query.get("since", [None])[0]
        last = int(last) if last and str(last).isdigit() else s.next_id - 1
        self.send_response(200)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        try:
            self.wfile.write(b"retry: 1000\n\n")
            self.wfile.flush()
            while not s.closed:
                evs = s.events_after(last, timeout=5.0)
                if not evs:
                    self.wfile.write(b": keep-alive\n\n")  # also notices a closed page
                for i, e in evs:
                    self.wfile.write(f"id: {i}\ndata: {json.dumps(e, default=str)}\n\n".encode())
                    last = i
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass

    # ------------------------------------------------------------------ PUT / POST

    def _put_api(self, path, query):
        if path != "/api/strokes":
            self._error(404, "not found")
            return
        doc = self._body()
        if doc is None:
            return
        changed = self.server.session.set_strokes(doc)
        self.server.session.emit({"event": "guidance", "views": changed})
        self._json({"saved": True, "rasterized": changed})

    def _post_api(self, path, query):
        s = self.server.session
        body = self._body()
        if body is None:
            return
        try:
            if path == "/api/solve":
                self._json({"pid": s.solve()})
            elif path == "/api/prior":
                self._json({"pid": s.load_prior(str(body.get("name", "")), bool(body.get("apply", True)))})
            elif path == "/api/cancel":
                self._json({"cancelled": s.cancel()})
            else:
                self._error(404, "not found")
        except JobBusy as exc:
            self._error(409, str(exc))
