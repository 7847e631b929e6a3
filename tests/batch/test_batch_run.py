"""End-to-end: crosslift batch on twelve small meshes (two broken), locally and on a local Ray
cluster; Ctrl-C and --resume; a killed worker; a time limit (issue 16)."""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import pytest
from batch_meshes import BROKEN, GOOD, OPTS, make_meshes

from crosslift.batch.results import ROW_FIELDS
from crosslift.batch.worker import TEST_KILL_ENV
from crosslift.cli import main

# every test here runs whole batches in worker processes (or a Ray cluster): 2 to 30 s each
pytestmark = pytest.mark.slow
NAMES = sorted(["annulus", "box", "capsule", "ellipsoid", "ico1", "ico2", "torus", "ico2-2", "torus_fat",
                "ellipsoid_tilted", "corrupt", "nan_vertex"])


def rows_of(out) -> list[dict]:
    path = os.path.join(out, "results.jsonl")
    if not os.path.exists(path):
        return []
    with open(path) as fh:
        return [json.loads(line) for line in fh if line.strip()]


def by_name(rows) -> dict:
    return {r["name"]: r for r in rows}


def make_meshes_index(root) -> dict:
    """``name -> path`` of the files make_meshes wrote at the top of ``root``."""
    return {os.path.splitext(f)[0]: os.path.join(root, f) for f in os.listdir(root)
            if os.path.isfile(os.path.join(root, f))}


def mtimes(folder) -> dict:
    return {f: os.stat(os.path.join(folder, f)).st_mtime_ns for f in sorted(os.listdir(folder))}


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    root = tmp_path_factory.mktemp("batch_meshes")
    make_meshes(root / "in")
    return root


@pytest.fixture(scope="module")
def local(meshes):
    """The twelve meshes with --jobs 2, in this process (the CLI's main)."""
    out = meshes / "out_local"
    import io
    from contextlib import redirect_stdout

    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(["batch", str(meshes / "in"), "-o", str(out), "--jobs", "2", "--quiet"] + OPTS)
    return dict(out=str(out), code=code, stdout=buf.getvalue(), rows=rows_of(out))


def test_twelve_meshes_ten_ok_two_failed_with_their_errors(local, meshes):
    assert local["code"] == 4  # some meshes failed
    rows = by_name(local["rows"])
    assert sorted(rows) == NAMES and len(local["rows"]) == 12  # one row each, names made unique
    for name, r in rows.items():
        assert set(ROW_FIELDS) <= set(r), name
        if name in BROKEN:
            assert r["status"] == "failed" and BROKEN[name] in r["error"] and "\n" not in r["error"], r
            assert r["quads"] is None
            continue
        assert r["status"] == "ok" and r["error"] is None, r
        assert 80 <= r["quads"] <= 200 and 0.9 < r["sj_mean"] <= 1.0 and 0 <= r["iv_pct"] < 15
        assert r["seconds"] > 0 and r["peak_rss_mb"] > 10
        with open(r["input"], "rb") as fh:
            assert r["content_hash"] == hashlib.sha256(fh.read()).hexdigest()
        folder = os.path.join(local["out"], name)
        for f in ("quads.obj", "field.npz", "metrics.json", "report.html", "quads.png", "config.toml"):
            assert os.path.getsize(os.path.join(folder, f)) > 0, (name, f)
        with open(os.path.join(folder, "metrics.json")) as fh:
            assert json.load(fh)["quads"] == r["quads"]
    # the two ico2.obj files: different meshes in different folders
    assert rows["ico2"]["input"].endswith(os.path.join("in", "ico2.obj"))
    assert rows["ico2-2"]["input"].endswith(os.path.join("in", "sub", "ico2.obj"))
    assert rows["ico2"]["content_hash"] != rows["ico2-2"]["content_hash"]
    assert len({r["options_hash"] for r in rows.values()}) == 1


def test_summary_table_and_html(local):
    out = local["stdout"]
    assert "12 meshes: 10 ok, 2 failed" in out
    for name in NAMES:
        assert name in out
    html_text = open(os.path.join(local["out"], "summary.html")).read()
    assert html_text.count("<svg") == 3  # SJ, IV, time
    assert "mean scaled Jacobian (n = 10)" in html_text and "time per mesh (n = 12)" in html_text
    assert "Failures (2)" in html_text
    assert '<a href="ico2-2/report.html">ico2-2</a>' in html_text  # every mesh's own report
    # the corrupt file's error quotes 'v' : escaped in the page
    assert "malformed &#x27;v&#x27; line" in html_text and "malformed 'v' line" not in html_text


def test_sigint_keeps_finished_rows_and_resume_completes_without_recomputing(meshes):
    out = str(meshes / "out_sigint")
    # ten meshes (the two broken ones among them) in a manifest: enough that a SIGINT sent when
    # three rows are there leaves some never started, however the rows arrive
    files = make_meshes_index(meshes / "in")
    names = list(BROKEN) + sorted(n for n in files if n not in BROKEN)
    assert len(names) >= 8
    manifest = meshes / "some.jsonl"
    manifest.write_text("".join(json.dumps({"path": files[n]}) + "\n" for n in names))
    cmd = [sys.executable, "-m", "crosslift", "batch", str(manifest), "-o", out, "--jobs", "2"] + OPTS
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while len(rows_of(out)) < 3:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < 120, "no three rows in 120 s"
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "--resume" in stdout + stderr
    first = rows_of(out)
    assert 3 <= len(first) < len(names)  # the running meshes finished; nothing new started
    done_ok = [r["name"] for r in first if r["status"] == "ok"]
    before = {n: mtimes(os.path.join(out, n)) for n in done_ok}

    assert main(["batch", str(manifest), "-o", out, "--jobs", "2", "--resume", "--quiet"] + OPTS) == 4
    rows = by_name(rows_of(out))
    assert sorted(rows) == sorted(names) and len(rows_of(out)) == len(names)
    for n in done_ok:
        # kept: ok as before (a filter on ok finds it), marked as resumed
        assert rows[n]["status"] == "ok" and rows[n]["resumed"] is True and rows[n]["quads"] > 0
        assert mtimes(os.path.join(out, n)) == before[n], n  # outputs untouched
    ran = sorted(n for n, r in rows.items() if r["status"] == "ok" and not r["resumed"])
    assert ran == sorted(set(names) - set(BROKEN) - set(done_ok))
    assert sorted(n for n, r in rows.items() if r["status"] == "failed") == sorted(BROKEN)


GOOD_NAMES = [n for n in NAMES if n not in BROKEN]
assert len(GOOD_NAMES) == len(GOOD) == 10


def test_killed_worker_is_retried(meshes, monkeypatch, capsys):
    out = str(meshes / "out_kill")
    monkeypatch.setenv(TEST_KILL_ENV, "ico1")
    args = ["batch", str(meshes / "in" / "ico1.obj"), str(meshes / "in" / "ico2.obj"), "-o", out, "--jobs", "2"]
    assert main(args + OPTS) == 0
    rows = by_name(rows_of(out))
    assert rows["ico1"]["status"] == "ok" and rows["ico1"]["attempts"] == 2
    assert rows["ico2"]["status"] == "ok" and rows["ico2"]["attempts"] == 1
    assert "ico1: the worker process died (killed by SIGKILL); running it again" in capsys.readouterr().err
    # without retries the mesh fails with the reason, and the others are not affected
    assert main(args + ["--retries", "0", "--quiet"] + OPTS) == 4
    rows = by_name(rows_of(out))
    assert rows["ico1"]["status"] == "failed" and "died (killed by SIGKILL)" in rows["ico1"]["error"]
    assert rows["ico2"]["status"] == "ok"


def test_mesh_over_its_time_limit_becomes_timeout(meshes, tmp_path):
    import trimesh

    big = tmp_path / "big.obj"
    trimesh.creation.icosphere(5).export(big)  # 20k faces: well over a second
    manifest = tmp_path / "m.jsonl"
    manifest.write_text(json.dumps({"path": "big.obj", "time_limit": 0.5, "quads": 4000}) + "\n"
                        + json.dumps({"path": str(meshes / "in" / "ico1.obj"), "quads": 60}) + "\n")
    out = str(tmp_path / "out")
    t0 = time.monotonic()
    assert main(["batch", str(manifest), "-o", out, "--jobs", "2", "--quiet"] + OPTS) == 4
    rows = by_name(rows_of(out))
    assert rows["big"]["status"] == "timeout" and "time limit" in rows["big"]["error"]
    assert rows["big"]["seconds"] < 5
    assert not [f for f in os.listdir(os.path.join(out, "big")) if f.endswith(".tmp")]  # no half-written file
    assert rows["ico1"]["status"] == "ok" and rows["ico1"]["quads"] < 90  # its own quads: 60, not 120
    assert time.monotonic() - t0 < 60


# ----------------------------------------------------------------------------- Ray


def _ray_bin():
    if os.environ.get("CI") != "true":
        pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'crosslift[ray]'")
    else:
        import ray  # noqa: F401 - in CI the Ray tests must run: .ci/run installs the extra
    path = os.path.join(os.path.dirname(sys.executable), "ray")
    assert os.path.exists(path), f"no ray command beside {sys.executable}"
    return path


@pytest.fixture(scope="module")
def ray_cluster():
    """A one-node Ray cluster on 127.0.0.1 with 2 CPUs and one (logical) GPU, stopped afterwards.

    Ray would advertise the machine's network address; RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0
    makes it a single-node cluster on the loopback address. A random token authenticates the
    batch to it. Everything the cluster starts is in the process group of ``ray start``, which
    is what the teardown stops."""
    ray = _ray_bin()
    tmp = tempfile.mkdtemp(prefix="crl-ray-", dir="/tmp")  # short: Ray's socket paths must fit 107 bytes
    env = dict(os.environ, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", RAY_AUTH_TOKEN=secrets.token_hex(16),
               RAY_USAGE_STATS_ENABLED="0")
    start = subprocess.Popen([ray, "start", "--head", "--port", "0", "--node-ip-address", "127.0.0.1",
                              "--num-cpus", "2", "--num-gpus", "1", "--include-dashboard", "false",
                              "--disable-usage-stats", "--temp-dir", tmp], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    pgid = start.pid  # its own session: the group outlives it and holds every Ray process
    try:
        _, err = start.communicate(timeout=180)
        assert start.returncode == 0, err[-2000:]
        with open(os.path.join(tmp, "ray_current_cluster")) as fh:
            address = fh.read().strip()
        assert address.startswith("127.0.0.1:"), address
        yield dict(address=address, env=env)
    finally:
        _stop_group(pgid)
        shutil.rmtree(tmp, ignore_errors=True)


def _stop_group(pgid: int) -> None:
    """SIGTERM the process group, SIGKILL what is left after 2 s."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2:
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)


def test_ray_cluster_gives_the_same_rows_and_retries_a_killed_worker(local, meshes, ray_cluster):
    out = str(meshes / "out_ray")
    env = dict(ray_cluster["env"], **{TEST_KILL_ENV: "capsule"})
    cmd = [sys.executable, "-m", "crosslift", "batch", str(meshes / "in"), "-o", out, "--ray",
           ray_cluster["address"], "--task-memory", "0.5", "--quiet"] + OPTS
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 4, res.stderr[-3000:]
    ray_rows, local_rows = by_name(rows_of(out)), by_name(local["rows"])
    assert sorted(ray_rows) == NAMES
    for name, r in ray_rows.items():
        assert (r["status"], r["quads"], r["content_hash"], r["options_hash"]) == (
            local_rows[name]["status"], local_rows[name]["quads"], local_rows[name]["content_hash"],
            local_rows[name]["options_hash"]), name
        if r["status"] == "ok":
            assert r["sj_mean"] == pytest.approx(local_rows[name]["sj_mean"], abs=1e-9)
    assert ray_rows["capsule"]["attempts"] == 2 and ray_rows["box"]["attempts"] == 1
    assert "12 meshes: 10 ok, 2 failed" in res.stdout


def test_ray_prior_actor_serves_every_mesh_and_passes_on_the_priors_errors(meshes, ray_cluster, tmp_path):
    ico, ell = str(meshes / "in" / "ico2.obj"), str(meshes / "in" / "ellipsoid.obj")
    import trimesh

    trimesh.creation.icosphere(5).export(tmp_path / "big.obj")
    manifest = tmp_path / "m.csv"
    # the same prior settings for all (one actor); the ellipsoid's reference is the wrong surface;
    # the big sphere has one second
    manifest.write_text(f"path,name,quads,time-limit\n{ico},a,,\n{ico},b,100,\n{ell},c,,\nbig.obj,d,4000,1\n")
    out = str(tmp_path / "out")
    cmd = [sys.executable, "-m", "crosslift", "batch", str(manifest), "-o", out, "--ray", ray_cluster["address"],
           "--task-memory", "0.5", "--prior-actors", "on", "--json"] + OPTS + ["--reference", ico]
    cmd[cmd.index("curvature")] = "wireframe"
    res = subprocess.run(cmd, env=ray_cluster["env"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 4, res.stderr[-3000:]
    rows = json.loads(res.stdout)["rows"]
    assert [(r["name"], r["status"]) for r in rows] == [("a", "ok"), ("b", "ok"), ("c", "failed"), ("d", "timeout")]
    assert "time limit of 1 s" in rows[3]["error"] and rows[3]["seconds"] < 10  # ours, or the quad stage's
    assert rows[0]["quads"] != rows[1]["quads"]  # b's own --quads
    # the guidance of both came from the one actor process, not from the tasks' processes
    assert rows[0]["prior_pid"] == rows[1]["prior_pid"] and rows[0]["prior_pid"] not in {r["pid"] for r in rows[:3]}
    assert os.path.exists(os.path.join(out, "a", "views", "front_guidance.png"))
    # the prior's own one-line message, not Ray's wrapper
    error = rows[2]["error"]
    assert error.startswith("the wireframe reference") and "does not lie on the input surface" in error


def test_second_sigint_stops_the_running_meshes_at_once(tmp_path):
    import trimesh

    for n in ("big1", "big2"):
        trimesh.creation.icosphere(5).export(tmp_path / f"{n}.obj")  # 20k faces, 4000 quads: many seconds
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "crosslift", "batch", str(tmp_path / "big1.obj"), str(tmp_path / "big2.obj"),
           "-o", str(out), "--jobs", "2"] + OPTS
    cmd[cmd.index("120")] = "4000"
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    logs = [out / "big1" / "batch.log", out / "big2" / "batch.log"]
    t0 = time.monotonic()
    while not all(p.exists() and p.stat().st_size for p in logs):
        assert proc.poll() is None and time.monotonic() - t0 < 60
        time.sleep(0.05)
    pids = [int(p.read_text().split("pid ")[1].split(")")[0]) for p in logs]
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    t1 = time.monotonic()
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130 and time.monotonic() - t1 < 10, stderr
    assert "interrupted again" in stderr
    assert rows_of(out) == []  # neither mesh finished
    for pid in pids:  # the workers are gone
        assert not os.path.exists(f"/proc/{pid}") or "zombie" in open(f"/proc/{pid}/status").read().lower()


def test_python_api_returns_the_rows_and_resumes(meshes, tmp_path):
    import crosslift

    ico1, box = str(meshes / "in" / "ico1.obj"), str(meshes / "in" / "box.off")
    opts = dict(prior="curvature", quads=60, resolution=64, picture_resolution=96)
    rows = crosslift.batch([ico1, box], tmp_path / "out", jobs=2, **opts)
    assert [(r["name"], r["status"]) for r in rows] == [("ico1", "ok"), ("box", "ok")]
    assert all(40 <= r["quads"] <= 90 for r in rows)
    again = crosslift.batch([ico1, box], tmp_path / "out", jobs=2, resume=True, **opts)
    assert [(r["status"], r["resumed"]) for r in again] == [("ok", True), ("ok", True)]
    assert [r["quads"] for r in again] == [r["quads"] for r in rows]
    # other options: both run again
    third = crosslift.batch([ico1, box], tmp_path / "out", jobs=2, resume=True, **dict(opts, quads=80))
    assert [(r["status"], r["resumed"]) for r in third] == [("ok", False), ("ok", False)]


def test_missing_ray_is_one_clear_line(meshes, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    code = main(["batch", str(meshes / "in" / "ico1.obj"), "-o", str(tmp_path / "o"), "--ray", "local"] + OPTS)
    err = capsys.readouterr().err
    assert code == 3 and "pip install 'crosslift[ray]'" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()
