"""The studio's HTTP server (standard library only).

Safety on a shared machine:

* it binds 127.0.0.1 only and answers only requests whose ``Host`` is ``127.0.0.1:PORT`` or
  ``localhost:PORT`` (another name is a site's DNS rebound to this machine) and whose ``Origin``,
  when there is one, is the studio's own (any other is a request made by another site's page),
  else 403;
* every request but those of the page itself and its scripts (``/``, ``/static/``: the
  package's own files, no user data) needs the session's random token, as an
  ``X-Studio-Token`` header (the page's requests) or ``?token=`` (the printed address, and the
  page's images and downloads), else 403. The token is never a cookie: a browser sends the
  cookies of 127.0.0.1 to every port of it, to any other local server the user visits. The page
  keeps the token in its tab's ``sessionStorage`` and takes it out of the address bar;
* every reply has a Content-Security-Policy (this origin's scripts, styles, images and
  requests only), ``X-Frame-Options: DENY`` and ``Referrer-Policy: no-referrer``;
* files are served only from the output folder and the package's ``static`` folder, by a
  resolved path that must stay inside them (anything else, traversal included, is 404);
  request bodies are limited to :data:`MAX_BODY` bytes and URLs to :data:`MAX_URL`; a
  malformed request (a null byte in the URL, a number that is not ASCII digits) is a 400;
* at most :data:`MAX_CONNECTIONS` connections are served at once (one thread each; one more
  is answered 503), and one silent for :data:`IDLE_TIMEOUT` seconds is closed.

Routes
------
``GET /``                  the page
``GET /static/PATH``       its scripts, styles and the vendored three.js
``GET /files/PATH``        a file of the output folder (``?download=1``: as an attachment)
``GET /api/state``         views, strokes, priors, job and result (JSON)
``GET /api/events``        server-sent events: job progress, results, stroke changes
``GET /api/download``      ``?format=ply|off|glb``: the quads in another format of ``crosslift quad``
``GET /api/scene``         the 3D viewer's data (quads, field hatching, singularities); with
                           ``?staging=1`` the running solve's field, before its quads
``PUT /api/strokes``       store the strokes document (rasterized by the session's own thread)
``POST /api/solve``        start field + quads in a worker (409 while a job runs); the body's
                           ``options`` are the page's quad controls; ``"supersede": true`` stops a
                           running solve of older strokes and queues this one
``POST /api/surface-stroke`` ``{"points": [[x, y, z], ...], "width": W}``: a stroke drawn on the
                           3D surface, added to every view that sees it
``POST /api/density``      ``{"points": [[x, y, z], ...], "radius": R, "factor": F}``: paint the quad
                           density on the surface (``"points": null`` clears it)
``PUT /api/density-views`` ``{"version": 1, "views": {VIEW: [{"width", "points", "factor"}]}}``:
                           the quad density painted on the views, back-projected to the surface
``POST /api/cancel``       terminate the running job
``POST /api/prior``        ``{"name": PRIOR}``: a prior's guidance as the start of every view
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
import mimetypes
import os
import re
import secrets
import sys
import threading
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from crosslift.errors import CrossLiftError
from crosslift.studio.session import JobBusy, scene
from crosslift.studio.worker import STAGING

__all__ = ["IDLE_TIMEOUT", "MAX_BODY", "MAX_CONNECTIONS", "MAX_URL", "STATIC", "StudioServer", "make_server"]

MAX_BODY = 16 * 1024 * 1024  # a strokes document of MAX_POINTS points is about 6 MB
MAX_URL = 4096
MAX_CONNECTIONS = 48  # open connections (one thread each); a page holds about six
IDLE_TIMEOUT = 20.0  # seconds a connection may wait between requests or inside one
STATIC = os.path.join(os.path.dirname(__file__), "static")
HOST = "127.0.0.1"
REPORT_CSP = "sandbox; default-src 'none'; img-src data: 'self'; style-src 'unsafe-inline'"
PUBLIC = ("index", "static", "favicon_ico")  # the package's own files: no user data, no token
DIGITS = re.compile(r"[0-9]{1,15}")  # ASCII only: int() would take other scripts' digits
BUSY_TEXT = b"too many connections; try again\n"
BUSY = (b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: "
        + str(len(BUSY_TEXT)).encode() + b"\r\nConnection: close\r\n\r\n" + BUSY_TEXT)


def contained_file(root: str, rel: str) -> str | None:
    """``root/rel`` when it is an existing regular file inside ``root`` after resolving ``..``
    and symbolic links, else None."""
    root = os.path.realpath(root)
    p = os.path.realpath(os.path.join(root, rel.lstrip("/")))
    if os.path.commonpath([root, p]) != root or not os.path.isfile(p):
        return None
    return p


def inline_script_hashes(html: str) -> str:
    """The CSP sources (``'sha256-...'``) of the page's inline scripts (its import map)."""
    out = []
    for body in re.findall(r"<script[^>]*>(.*?)</script>", html, re.DOTALL):
        if body.strip():
            out.append("'sha256-" + base64.b64encode(hashlib.sha256(body.encode()).digest()).decode() + "'")
    return " ".join(out)


def security_headers() -> dict:
    """Headers of every reply: a Content-Security-Policy allowing only this origin's scripts,
    styles, images and requests, no framing, no referrer (the address of an image holds the
    token) and no reading of its replies by other origins."""
    with open(os.path.join(STATIC, "index.html"), encoding="utf-8") as fh:
        hashes = inline_script_hashes(fh.read())
    csp = ("default-src 'none'; script-src 'self' " + hashes + "; style-src 'self'; img-src 'self' data: blob:; "
           "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
    return {"Content-Security-Policy": csp, "X-Frame-Options": "DENY", "Referrer-Policy": "no-referrer",
            "X-Content-Type-Options": "nosniff", "Cross-Origin-Resource-Policy": "same-origin",
            "Cross-Origin-Opener-Policy": "same-origin"}


class StudioServer(ThreadingHTTPServer):
    """The studio's server: one thread per connection, at most ``max_connections`` of them (a
    connection over that gets a 503 at once), each closed after ``idle_timeout`` seconds of
    silence."""

    daemon_threads = True  # open event streams must not hold up the shutdown
    allow_reuse_address = False
    request_queue_size = 128  # connections waiting for accept(): a burst is answered, not left to retry

    def __init__(self, session, port: int = 0, token: str | None = None, idle_timeout: float = IDLE_TIMEOUT,
                 max_connections: int = MAX_CONNECTIONS):
        self.session = session
        self.token = token or secrets.token_urlsafe(24)
        self.idle_timeout = idle_timeout
        self.slots = threading.BoundedSemaphore(max_connections)
        self.headers = security_headers()
        super().__init__((HOST, port), Handler)
        self.port = self.server_address[1]
        self.hosts = {f"127.0.0.1:{self.port}", f"localhost:{self.port}"}
        self.origins = {f"http://{h}" for h in self.hosts}

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}/?token={self.token}"

    def process_request(self, request, client_address):
        if not self.slots.acquire(blocking=False):
            try:
                request.settimeout(1.0)
                request.sendall(BUSY)
            except OSError:
                pass
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self.slots.release()
            raise

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self.slots.release()


def make_server(session, port: int = 0, **kwargs) -> StudioServer:
    return StudioServer(session, port, **kwargs)


class BadRequest(ValueError):
    """A malformed request (answered 400 with the message)."""


def ascii_int(value, what: str) -> int | None:
    """``value`` (a header or query string) as a non-negative int, None when absent."""
    if value is None or value == "":
        return None
    if not DIGITS.fullmatch(value):
        raise BadRequest(f"{what} must be a number of ASCII digits")
    return int(value)


class Handler(BaseHTTPRequestHandler):
    server: StudioServer
    protocol_version = "HTTP/1.1"
    server_version = "crosslift-studio"

    def setup(self):
        self.timeout = self.server.idle_timeout
        super().setup()

    def log_message(self, fmt, *args):  # requests are not news on stderr
        pass

    def end_headers(self):
        for k, v in self.server.headers.items():
            if k == "Content-Security-Policy" and getattr(self, "document_csp", None):
                v, self.document_csp = self.document_csp, None
            self.send_header(k, v)
        super().end_headers()

    # ------------------------------------------------------------------ helpers

    def _send(self, code: int, body: bytes = b"", ctype: str = "text/plain; charset=utf-8", headers=None):
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj, code: int = 200):
        self._send(code, json.dumps(obj).encode(), "application/json")

    def _error(self, code: int, message: str):
        if self.command not in ("GET", "HEAD"):
            self.close_connection = True  # its body may be unread: never parse it as the next request
        self._json({"error": message}, code)

    def _authorized(self, query) -> bool:
        want = self.server.token.encode()
        given = self.headers.get("X-Studio-Token") or query.get("token", [None])[0]
        return given is not None and hmac.compare_digest(given.encode("utf-8", "replace"), want)

    def _foreign(self) -> str | None:
        """Why the request is not this studio's own page's (None when it is): a Host other
        than 127.0.0.1:PORT or localhost:PORT (a name rebound to 127.0.0.1 by another site's
        DNS), or an Origin other than the studio's (a request made by another site's page)."""
        host = (self.headers.get("Host") or "").strip().lower()
        if host not in self.server.hosts:
            return f"wrong Host {host!r}: open http://127.0.0.1:{self.server.port}/"
        origin = self.headers.get("Origin")
        if origin is not None and origin.strip().lower() not in self.server.origins:
            return f"cross-origin request from {origin!r} refused"
        site = self.headers.get("Sec-Fetch-Site")
        if self.command not in ("GET", "HEAD") and site is not None and site not in ("same-origin", "none"):
            return f"cross-site request ({site}) refused"
        return None

    def _body(self):
        """The request's JSON body (None after an error reply)."""
        n = ascii_int(self.headers.get("Content-Length"), "Content-Length")
        if n is None:
            self._error(411, "a Content-Length is required")
            return None
        if n > MAX_BODY:
            self._error(413, f"request body over {MAX_BODY} bytes")
            self.close_connection = True
            return None
        raw = self.rfile.read(n) if n else b"{}"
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
        if ctype.startswith("text/html"):
            # an output folder's page (report.html): its own styles and inline pictures, no script
            self.document_csp = REPORT_CSP
        if download:
            headers["Content-Disposition"] = f'attachment; filename="{os.path.basename(path)}"'
        self._send(200, body, ctype, headers)

    # ------------------------------------------------------------------ dispatch

    def _route(self, method: str):
        if len(self.path) > MAX_URL:
            self._error(414, "URL too long")
            return
        why = self._foreign()
        if why:
            self.close_connection = True
            self._error(403, why)
            return
        try:
            self._dispatch(method)
        except (BadRequest, UnicodeError) as exc:
            self._error(400, f"bad request: {exc}")
        except CrossLiftError as exc:
            self._error(400, str(exc))
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            self.close_connection = True
        except Exception as exc:  # noqa: BLE001 - one line on stderr and a reply, never a dead socket
            print(f"[crosslift] studio: {self.command} {self.path[:200]!r}: {type(exc).__name__}: {exc}",
                  file=sys.stderr, flush=True)
            self.close_connection = True
            self._error(500, f"internal error: {type(exc).__name__}")

    def _dispatch(self, method: str):
        url = urllib.parse.urlsplit(self.path)
        query = urllib.parse.parse_qs(url.query)
        path = urllib.parse.unquote(url.path, errors="strict")
        if "\x00" in path or any("\x00" in v for vs in query.values() for v in vs):
            raise BadRequest("a null byte in the URL")
        head = path.strip("/").split("/")[0].replace(".", "_") or "index"
        public = method == "get" and head in PUBLIC
        if not public and not self._authorized(query):
            self._error(403, "missing or wrong token: open the address that 'crosslift studio' printed")
            return
        handler = getattr(self, f"_{method}_{head}", None)
        if handler is None:
            self._error(404, "not found")
            return
        handler(path, query)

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
        self._send(200, body, "text/html; charset=utf-8")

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
            staged = query.get("staging", ["0"])[0] == "1"  # the running solve's field, before its quads
            self._json(scene(os.path.join(s.out, STAGING)) if staged else s.scene())
        elif path == "/api/events":
            self._events(query)
        elif path == "/api/download":
            self._file(s.export_quads(query.get("format", [""])[0]), download=True)
        else:
            self._error(404, "not found")

    def _events(self, query):
        """Server-sent events from the session's log; ``Last-Event-ID`` (or ``?since=``) resumes."""
        s = self.server.session
        last = ascii_int(self.headers.get("Last-Event-ID"), "Last-Event-ID")
        if last is None:
            last = ascii_int(query.get("since", [None])[0], "since")
        last = s.next_id - 1 if last is None else last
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
        if path not in ("/api/strokes", "/api/density-views"):
            self._error(404, "not found")
            return
        doc = self._body()
        if doc is None:
            return
        if path == "/api/density-views":
            self._json({"vertices": self.server.session.set_view_density(doc)})
            return
        changed, done = self.server.session.set_strokes(doc)
        self._json({"saved": True, "rasterized": changed, "pending": not done,
                    "version": self.server.session.version, "stale": self.server.session.stale()})

    def _post_api(self, path, query):
        s = self.server.session
        body = self._body()
        if body is None:
            return
        if not isinstance(body, dict):
            raise BadRequest("the body must be a JSON object")
        try:
            if path == "/api/solve":
                options = body.get("options") if isinstance(body, dict) else None
                if options is not None and not isinstance(options, dict):
                    raise BadRequest("options must be an object")
                pid = s.solve(options, supersede=body.get("supersede") is True)
                self._json({"pid": pid, "queued": pid is None})
            elif path == "/api/prior":
                self._json({"pid": s.load_prior(str(body.get("name", "")), bool(body.get("apply", True)))})
            elif path == "/api/surface-stroke":
                self._json({"views": s.surface_stroke(body.get("points"), body.get("width", 3))})
            elif path == "/api/density":
                self._json({"vertices": s.paint_density(body.get("points"), body.get("radius", 0),
                                                        body.get("factor", 1))})
            elif path == "/api/cancel":
                self._json({"cancelled": s.cancel()})
            else:
                self._error(404, "not found")
        except JobBusy as exc:
            self._error(409, str(exc))
