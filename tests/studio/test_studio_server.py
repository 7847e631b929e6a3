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
    t0 = time.time()
    while time.time() - t0 < timeout:
        s = state(studio)
        if s["job"] is None and s["last_job"]:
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
    for path in ("/", "/api/state", "/static/app.js", "/files/strokes.json", "/api/events", "/nothing"):
        assert request(studio, "GET", path, token=False)[0] == 403, path
    assert request(studio, "GET", "/api/state?token=wrong", token=False)[0] == 403
    assert request(studio, "POST", "/api/solve", body={}, token=False)[0] == 403
    status, headers, body = request(studio, "GET", "/")
    assert status == 200 and b"<canvas" in body
    cookie = headers["Set-Cookie"].split(";")[0]
    assert "HttpOnly" in headers["Set-Cookie"]
    # the page's cookie serves its scripts and images, but a change needs the token itself
    assert request(studio, "GET", "/api/state", token=False, headers={"Cookie": cookie})[0] == 200
    assert request(studio, "PUT", "/api/strokes", body={"views": {}}, token=False,
                   headers={"Cookie": cookie})[0] == 403
    assert request(studio, "GET", "/static/vendor/three.module.min.js")[0] == 200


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
    assert all(ops == [{"mode": "base", "prior": "curvature"}] for ops in s["strokes"]["views"].values())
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


def test_studio_ctrl_c_stops_it_cleanly(tmp_path):
    mesh = cylinder_obj(tmp_path / "c.obj", sections=16, rings=4)
    proc, base, token, _ = start_studio(mesh, tmp_path / "out", "--resolution", 32)
    urllib.request.urlopen(f"{base}/api/state?token={token}").read()
    # a solve in flight must not hold the shutdown up
    req = urllib.request.Request(f"{base}/api/solve?token={token}", data=b"{}", method="POST")
    pid = json.load(urllib.request.urlopen(req))["pid"]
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
