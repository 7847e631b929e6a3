"""The studio server without a browser: startup line, token, traversal, size limits, strokes,
one job at a time, cancel, ``--prior`` at start, Ctrl-C."""

from __future__ import annotations

import http.client
import json
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request

import numpy as np
import pytest
from studio_helpers import URL_LINE, cylinder_obj, start_studio, stop_studio

from crosslift.studio.server import MAX_BODY


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    d = tmp_path_factory.mktemp("studio_server")
    mesh = cylinder_obj(d / "cylinder.obj", sections=24, rings=8)
    out = d / "out"
    proc, base, token, line = start_studio(mesh, out, "--resolution", 64, "--quads", 60, "--prior", "curvature")
    yield {"proc": proc, "base": base, "token": token, "line": line, "out": out, "mesh": mesh}
    stop_studio(proc)


def request(studio, method, path, body=None, token=True, headers=None):
    """(status, headers, body bytes) of a raw request (no URL normalization, so ``..`` stays)."""
    u = urllib.parse.urlsplit(studio["base"])
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=30)
    if token:
        path += ("&" if "?" in path else "?") + "token=" + studio["token"]
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    conn.request(method, path, body=data, headers=headers or {})
    r = conn.getresponse()
    out = r.status, dict(r.getheaders()), r.read()
    conn.close()
    return out


def state(studio) -> dict:
    return json.loads(request(studio, "GET", "/api/state")[2])


def wait_idle(studio, timeout=60.0) -> dict:
    """The state once no job runs and the guidance images are those of the strokes."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        s = state(studio)
        if s["job"] is None and s["last_job"] and s.get("guidance_current", True):
            return s
        time.sleep(0.2)
    raise AssertionError("a job did not finish")


def test_studio_first_line_and_loopback(studio):
    m = URL_LINE.match(studio["line"])
    assert m and m.group(1).startswith("http://127.0.0.1:")
    assert len(studio["token"]) >= 24
    # 127.0.0.1 only: the port is not open on another address of the machine
    import socket

    host = socket.gethostbyname(socket.gethostname())
    if host != "127.0.0.1" and not host.startswith("127."):
        with pytest.raises(OSError):
            socket.create_connection((host, int(m.group(2))), timeout=2).close()


def test_studio_token_guards_every_request(studio):
    for path in ("/api/state", "/files/strokes.json", "/files/views/front_render.png", "/api/events", "/api/scene",
                 "/nothing"):
        assert request(studio, "GET", path, token=False)[0] == 403, path
    assert request(studio, "GET", "/api/state?token=wrong", token=False)[0] == 403
    assert request(studio, "POST", "/api/solve", body={}, token=False)[0] == 403
    assert request(studio, "GET", "/api/state", token=False, headers={"X-Studio-Token": studio["token"]})[0] == 200
    # the page and its scripts are the package's own files: served without the token, and
    # holding none
    status, _, body = request(studio, "GET", "/", token=False)
    assert status == 200 and b"<canvas" in body and studio["token"].encode() not in body
    assert request(studio, "GET", "/static/vendor/three.module.min.js", token=False)[0] == 200


def test_studio_token_is_never_a_cookie(studio):
    for path in ("/", "/api/state", "/static/app.js"):
        status, headers, _ = request(studio, "GET", path)
        assert status == 200 and not any(k.lower() == "set-cookie" for k in headers), (path, headers)
    # a cookie holding the token (an older studio's, or set by hand) authorizes nothing
    for name in ("crosslift_studio", f"crosslift_studio_{urllib.parse.urlsplit(studio['base']).port}"):
        cookie = {"Cookie": f"{name}={studio['token']}"}
        assert request(studio, "GET", "/api/state", token=False, headers=cookie)[0] == 403
        assert request(studio, "GET", "/files/strokes.json", token=False, headers=cookie)[0] == 403


def raw(studio, data: bytes, timeout=10.0) -> bytes:
    """The server's whole reply to ``data`` sent as it is on a fresh connection."""
    import socket

    u = urllib.parse.urlsplit(studio["base"])
    with socket.create_connection((u.hostname, u.port), timeout=timeout) as sock:
        sock.sendall(data)
        out = b""
        while True:
            try:
                chunk = sock.recv(65536)
            except TimeoutError:
                break
            if not chunk:
                break
            out += chunk
            if b"\r\n\r\n" in out:
                head, _, rest = out.partition(b"\r\n\r\n")
                n = [int(x.split(b":")[1]) for x in head.split(b"\r\n") if x.lower().startswith(b"content-length:")]
                if n and len(rest) >= n[0]:
                    break
    return out


@pytest.mark.parametrize("host", ["evil.example:{port}", "127.0.0.1.evil.example:{port}", "127.0.0.1:1",
                                  "localhost", "", "[::1]:{port}"])
def test_studio_refuses_other_hosts(studio, host):
    port = urllib.parse.urlsplit(studio["base"]).port
    h = host.format(port=port)
    for path in ("/", f"/api/state?token={studio['token']}"):
        reply = raw(studio, f"GET {path} HTTP/1.1\r\nHost: {h}\r\nConnection: close\r\n\r\n".encode())
        assert reply.startswith(b"HTTP/1.1 403"), (h, reply[:200])
        assert b"wrong Host" in reply
    reply = raw(studio, f"GET /api/state?token={studio['token']} HTTP/1.1\r\nConnection: close\r\n\r\n".encode())
    assert reply.startswith(b"HTTP/1.1 403")  # no Host at all
    for ok in (f"127.0.0.1:{port}", f"localhost:{port}", f"LOCALHOST:{port}"):
        assert request(studio, "GET", "/api/state", headers={"Host": ok})[0] == 200, ok


def test_studio_refuses_cross_origin_requests(studio):
    port = urllib.parse.urlsplit(studio["base"]).port
    doc = state(studio)["strokes"]
    for origin in ("http://evil.example", f"http://evil.example:{port}", "null", f"https://127.0.0.1:{port}"):
        h = {"Origin": origin}
        assert request(studio, "PUT", "/api/strokes", body=doc, headers=h)[0] == 403, origin
        assert request(studio, "POST", "/api/solve", body={}, headers=h)[0] == 403, origin
        assert request(studio, "GET", "/api/state", headers=h)[0] == 403, origin
    assert request(studio, "POST", "/api/cancel", body={}, headers={"Sec-Fetch-Site": "cross-site"})[0] == 403
    for origin in (f"http://127.0.0.1:{port}", f"http://localhost:{port}"):
        status, _, body = request(studio, "PUT", "/api/strokes", body=doc, headers={"Origin": origin,
                                                                                 "Sec-Fetch-Site": "same-origin"})
        assert status == 200, body


def test_studio_security_headers(studio):
    for path, token in (("/", False), ("/api/state", True), ("/static/app.js", False), ("/nothing", True),
                        ("/api/state", False)):
        _, headers, _ = request(studio, "GET", path, token=token)
        csp = headers.get("Content-Security-Policy", "")
        assert "default-src 'none'" in csp and "frame-ancestors 'none'" in csp, (path, headers)
        assert "script-src 'self' 'sha256-" in csp and "unsafe-inline" not in csp.split("style-src")[0]
        assert headers.get("X-Frame-Options") == "DENY" and headers.get("Referrer-Policy") == "no-referrer"
        assert headers.get("X-Content-Type-Options") == "nosniff"


@pytest.mark.parametrize("what", ["nul", "nul-query", "length", "length-letters", "event-id", "since", "utf8"])
def test_studio_malformed_requests_are_400(studio, what):
    t, port = studio["token"], urllib.parse.urlsplit(studio["base"]).port
    host = f"Host: 127.0.0.1:{port}\r\n"
    data = {
        "nul": f"GET /files/%00?token={t} HTTP/1.1\r\n{host}\r\n".encode(),
        "nul-query": f"GET /api/state?token={t}&x=%00 HTTP/1.1\r\n{host}\r\n".encode(),
        "length": f"PUT /api/strokes?token={t} HTTP/1.1\r\n{host}Content-Length: \u00b2\r\n\r\n".encode("latin-1"),
        "length-letters": f"PUT /api/strokes?token={t} HTTP/1.1\r\n{host}Content-Length: 1e3\r\n\r\n".encode(),
        "event-id": f"GET /api/events?token={t} HTTP/1.1\r\n{host}Last-Event-ID: \u0663\r\n\r\n".encode("latin-1",
                                                                                                   "replace"),
        "since": f"GET /api/events?token={t}&since=%C2%B2 HTTP/1.1\r\n{host}\r\n".encode(),
        "utf8": f"GET /files/%FF%FE?token={t} HTTP/1.1\r\n{host}\r\n".encode(),
    }[what]
    if what == "event-id":
        data = data.replace(b"Last-Event-ID: ?", "Last-Event-ID: \u00b9".encode("latin-1"))
    reply = raw(studio, data)
    assert reply.startswith(b"HTTP/1.1 400"), reply[:300]
    assert b'"error"' in reply
    with open(studio["proc"].stderr_path) as fh:
        assert "Traceback" not in fh.read()


@pytest.mark.parametrize("path", ["/files/../cylinder.obj", "/files/%2e%2e/cylinder.obj",
                                  "/files/views/../../cylinder.obj",
                                  "/files//etc/passwd", "/static/../server.py", "/static/%2e%2e/session.py",
                                  "/files/views", "/files/missing.png"])
def test_studio_serves_only_files_under_out(studio, path):
    assert request(studio, "GET", path)[0] == 404


def test_studio_serves_out_files(studio):
    status, headers, body = request(studio, "GET", "/files/views/front_render.png?download=1")
    assert status == 200 and body[:4] == b"\x89PNG" and headers["Content-Type"] == "image/png"
    assert "attachment" in headers["Content-Disposition"]


def test_studio_request_size_limits(studio):
    u = urllib.parse.urlsplit(studio["base"])
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=30)
    conn.putrequest("PUT", "/api/strokes?token=" + studio["token"])
    conn.putheader("Content-Length", str(MAX_BODY + 1))
    conn.endheaders()  # no body: the server must answer from the header alone
    assert conn.getresponse().status == 413
    conn.close()
    assert request(studio, "GET", "/api/state?x=" + "a" * 5000)[0] == 414
    assert request(studio, "PUT", "/api/strokes", body=b"not json")[0] == 400


def test_studio_prior_at_start_then_strokes(studio):
    s = wait_idle(studio)
    assert s["last_job"]["kind"] == "prior" and s["last_job"]["state"] == "done", s["last_job"]
    # --prior curvature: every view starts from the curvature hatching
    assert all(ops == [{"mode": "base", "prior": "curvature", "under": True}] for ops in s["strokes"]["views"].values())
    from crosslift.io.images import read_image

    g = read_image(os.path.join(studio["out"], "views", "front_guidance.png"))
    base = read_image(os.path.join(studio["out"], "studio", "priors", "curvature", "front.png"))
    assert np.array_equal(g, base) and g.min() < 100
    # clear the front view and draw one stroke: stored as vectors and rasterized
    doc = s["strokes"]
    doc["views"]["front"] += [{"mode": "base", "prior": None},
                              {"mode": "pen", "width": 3, "points": [[10, 32], [54, 32]]}]
    status, _, body = request(studio, "PUT", "/api/strokes", body=doc)
    assert status == 200 and json.loads(body)["rasterized"] == ["front"]
    with open(os.path.join(studio["out"], "strokes.json")) as fh:
        assert json.load(fh)["views"]["front"][-1]["points"] == [[10.0, 32.0], [54.0, 32.0]]
    wait_idle(studio)
    g = read_image(os.path.join(studio["out"], "views", "front_guidance.png"))[..., 0]
    assert g[32, 32] == 20 and g[20, 32] >= 200
    bad = dict(doc, views={"front": [{"mode": "pen", "width": 3, "points": "x"}]})
    status, _, body = request(studio, "PUT", "/api/strokes", body=bad)
    assert status == 400 and "non-empty list" in json.loads(body)["error"]


def test_studio_one_job_at_a_time_and_cancel(studio):
    wait_idle(studio)
    status, _, body = request(studio, "POST", "/api/solve", body={})
    assert status == 200
    pid = json.loads(body)["pid"]
    status, _, body = request(studio, "POST", "/api/solve", body={})
    assert status == 409 and "running" in json.loads(body)["error"]
    assert request(studio, "POST", "/api/prior", body={"name": "curvature"})[0] == 409
    status, _, body = request(studio, "POST", "/api/cancel", body={})
    assert status == 200 and json.loads(body)["cancelled"] is True
    s = wait_idle(studio)
    assert s["last_job"]["state"] == "cancelled" and s["last_job"]["pid"] == pid
    assert not os.path.exists(f"/proc/{pid}")
    assert request(studio, "POST", "/api/prior", body={"name": "wireframe"})[0] == 400  # needs --reference


def test_studio_events_stream(studio):
    u = urllib.parse.urlsplit(studio["base"])
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=30)
    conn.request("GET", f"/api/events?since=0&token={studio['token']}")
    r = conn.getresponse()
    assert r.status == 200 and r.getheader("Content-Type") == "text/event-stream"
    lines = []
    while len([x for x in lines if x.startswith("data: ")]) < 3:
        lines.append(r.fp.readline().decode().rstrip("\n"))
    events = [json.loads(x[6:]) for x in lines if x.startswith("data: ")]
    assert events[0]["event"] == "job" and events[0]["state"] == "running"
    conn.close()


def result_hashes(out) -> dict:
    import hashlib

    names = ("quads.obj", "field.npz", "metrics.json", "report.html", "field.rosy", "quads.png")
    return {n: hashlib.sha256(open(os.path.join(out, n), "rb").read()).hexdigest() for n in names
            if os.path.exists(os.path.join(out, n))}


def test_studio_ctrl_c_stops_it_cleanly_and_keeps_the_result(tmp_path):
    mesh = cylinder_obj(tmp_path / "c.obj", sections=16, rings=4)
    out = tmp_path / "out"
    proc, base, token, _ = start_studio(mesh, out, "--resolution", 32, "--quads", 40)
    st = {"base": base, "token": token}
    assert request(st, "POST", "/api/solve", body={})[0] == 200
    s = wait_idle(st, timeout=120)
    assert s["last_job"]["state"] == "done", s["last_job"]
    kept = result_hashes(out)
    assert {"quads.obj", "field.npz", "metrics.json", "report.html"} <= set(kept)
    # the quads in the other formats of 'crosslift quad -o'
    for fmt, magic in (("ply", b"ply"), ("off", b"OFF"), ("glb", b"glTF")):
        status, headers, body = request(st, "GET", f"/api/download?format={fmt}")
        assert status == 200 and body.startswith(magic) and "attachment" in headers["Content-Disposition"], fmt
    assert request(st, "GET", "/api/download?format=stl")[0] == 400
    # a failed solve (a quad count no machine holds, refused in the worker) keeps it too
    pid = json.loads(request(st, "POST", "/api/solve", body={"options": {"quads": 10 ** 10}})[2])["pid"]
    t0 = time.time()
    while not (state(st)["job"] is None and state(st)["last_job"]["state"] == "failed") and time.time() - t0 < 60:
        time.sleep(0.2)
    last = state(st)["last_job"]
    assert last["state"] == "failed" and last["pid"] == pid and "quads" in last["message"], last
    assert result_hashes(out) == kept and os.path.isdir(out / "studio" / "failed")
    # a solve in flight must not hold the shutdown up, nor cost the last result
    pid = json.loads(request(st, "POST", "/api/solve", body={})[2])["pid"]
    t0 = time.time()
    while time.time() - t0 < 30:
        job = state(st)["job"]
        if job is None or job["stage"] not in ("starting", "load mesh"):
            break
        time.sleep(0.05)
    u = urllib.parse.urlsplit(base)
    events = http.client.HTTPConnection(u.hostname, u.port, timeout=30)  # an open event stream too
    events.request("GET", f"/api/events?token={token}")
    assert events.getresponse().status == 200
    t0 = time.time()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(10) == 0
    assert time.time() - t0 < 5
    assert not os.path.exists(f"/proc/{pid}")
    with open(proc.stderr_path) as fh:
        assert "studio stopped" in fh.read()
    with pytest.raises(OSError):
        urllib.request.urlopen(f"{base}/api/state?token={token}", timeout=2)
    events.close()
    stop_studio(proc)
    assert result_hashes(out) == kept
    with open(out / "studio" / "last_job.json") as fh:
        last = json.load(fh)
    assert last["state"] in ("cancelled", "done") and last["pid"] == pid, last


def test_studio_solve_options_are_checked(studio):
    wait_idle(studio)
    for options, message in (({"quads": "many"}, "whole number"), ({"bogus": 1}, "unknown solve option"),
                             ({"adaptive": 2}, "adaptive"), ({"symmetry": "w"}, "symmetry"),
                             ({"sharp_edges": -5}, "sharp")):
        status, _, body = request(studio, "POST", "/api/solve", body={"options": options})
        assert status == 400 and message in json.loads(body)["error"], (options, body)
    assert state(studio)["job"] is None


def test_studio_model_priors_unavailable_with_a_reason(studio):
    t0 = time.time()
    while time.time() - t0 < 60:
        priors = {p["name"]: p for p in state(studio)["priors"]}
        if not any(p["reason"].startswith("checking") for p in priors.values()):
            break
        time.sleep(0.5)
    for name, envs in (("gemini", ("GEMINI_API_KEY", "GOOGLE_API_KEY")), ("openai", ("OPENAI_API_KEY",))):
        if not any(os.environ.get(e) for e in envs):
            assert not priors[name]["ready"] and ("API key" in priors[name]["reason"] or
                                                  "pip install" in priors[name]["reason"]), priors[name]
    assert priors["curvature"]["ready"] and priors["curvature"]["reason"] == ""
    status, _, body = request(studio, "POST", "/api/prior", body={"name": "openai"})
    if not priors["openai"]["ready"]:
        assert status == 400 and "not available" in json.loads(body)["error"]


@pytest.mark.slow
def test_studio_bad_input_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "crosslift", "studio", str(tmp_path / "nope.obj"), "--no-browser"],
                       check=False, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("crosslift: error: ") and len(r.stderr.strip().splitlines()) == 1
    mesh = cylinder_obj(tmp_path / "c.obj", sections=16, rings=4)
    r = subprocess.run([sys.executable, "-m", "crosslift", "studio", mesh, "-o", str(tmp_path / "o"), "--no-browser",
                        "--prior", "wireframe", "--resolution", "32"],
                       check=False, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "needs --reference" in r.stderr and r.stdout == ""


class _Idle:
    """The least of a session a server needs to answer ``/``."""

    out = "."
    closed = False


def test_studio_idle_connections_time_out_and_threads_are_bounded():
    import socket
    import threading

    from crosslift.studio.server import StudioServer

    server = StudioServer(_Idle(), idle_timeout=3.0, max_connections=4)
    t = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    t.start()
    threads = threading.active_count()
    try:
        idle = [socket.create_connection(("127.0.0.1", server.port), timeout=5) for _ in range(4)]
        time.sleep(0.1)
        extra = [socket.create_connection(("127.0.0.1", server.port), timeout=5) for _ in range(20)]
        for s in extra:  # over the bound: answered at once, and closed
            assert s.recv(200).startswith(b"HTTP/1.1 503")
        assert threading.active_count() <= threads + 4
        t0 = time.perf_counter()
        for s in idle:  # silent past the timeout: closed by the server
            assert s.recv(10) == b""
        assert time.perf_counter() - t0 < 6.0
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
        conn.request("GET", "/")
        assert conn.getresponse().status == 200
        conn.close()
        for s in idle + extra:
            s.close()
    finally:
        server.shutdown()
        server.server_close()


def test_studio_wide_strokes_rasterize_off_the_request_thread(tmp_path):
    """200 wide strokes across 1024-px views: stored at once, rasterized in about a second,
    and the other requests answered meanwhile."""
    import threading

    mesh = cylinder_obj(tmp_path / "c.obj", sections=16, rings=4)
    proc, base, token, _ = start_studio(mesh, tmp_path / "out", "--resolution", 1024)
    st = {"base": base, "token": token, "proc": proc}
    try:
        doc = state(st)["strokes"]
        rng = np.random.default_rng(0)
        doc["views"]["front"] = [{"mode": "pen", "width": 64, "points": rng.uniform(0, 1023, (2, 2)).round(1).tolist()}
                                 for _ in range(200)]
        assert len(json.dumps(doc)) < 20000
        waits = []

        def poll():
            for _ in range(10):
                t0 = time.perf_counter()
                assert request(st, "GET", "/api/state")[0] == 200
                waits.append(time.perf_counter() - t0)

        t0 = time.perf_counter()
        th = threading.Thread(target=poll)
        th.start()
        status, _, body = request(st, "PUT", "/api/strokes", body=doc)
        put = time.perf_counter() - t0
        th.join(30)
        assert status == 200 and json.loads(body)["rasterized"] == ["front"]
        assert put < 10.0, put  # 27 s before
        assert max(waits) < 2.0, waits
        deadline = time.time() + 30
        while state(st)["strokes_version"] and time.time() < deadline:
            from crosslift.io.images import read_image

            g = read_image(os.path.join(tmp_path, "out", "views", "front_guidance.png"))
            if (g[..., 0] == 20).mean() > 0.3:
                break
            time.sleep(0.2)
        else:
            raise AssertionError("the strokes were not rasterized")
    finally:
        stop_studio(proc)


def test_studio_density_painting(studio):
    wait_idle(studio)
    V = np.asarray(json.loads(request(studio, "GET", "/api/scene")[2])["mesh"]["V"])
    status, _, body = request(studio, "POST", "/api/density", body={"points": V[:2].tolist(), "radius": 1e-6,
                                                                    "factor": 4})
    assert status == 200 and json.loads(body)["vertices"] == 2
    s = state(studio)
    assert s["density"] == 2
    d = np.load(os.path.join(studio["out"], "studio", "density.npy"))
    assert d.shape == (len(V),) and (d[:2] == 4).all() and (d[2:] == 1).all()
    assert json.loads(request(studio, "GET", "/api/scene")[2])["density"][:3] == [4.0, 4.0, 1.0]
    for bad in ({"points": [[0, 0]], "radius": 1, "factor": 2}, {"points": V[:1].tolist(), "radius": 1, "factor": 99},
                {"points": V[:1].tolist(), "radius": -1, "factor": 2}):
        assert request(studio, "POST", "/api/density", body=bad)[0] == 400, bad
    assert request(studio, "POST", "/api/density", body={"points": None})[0] == 200
    assert state(studio)["density"] == 0 and not os.path.exists(os.path.join(studio["out"], "studio", "density.npy"))
