"""Batch reliability, second sweep: a results.jsonl with a byte that is not UTF-8 on --resume,
an OS error (a full disk) in a worker recorded as the one line ``crosslift run`` prints, and a
cluster address that nothing listens on refused at once."""

from __future__ import annotations

import argparse
import errno
import json
import os
import socket
import time

import pytest

from crosslift.batch.inputs import Job
from crosslift.batch.results import ResultsFile
from crosslift.cli import main, memory_line, os_error_message
from crosslift.errors import InputError


def test_a_line_that_is_not_utf8_is_left_out_not_a_crash(tmp_path):
    path = tmp_path / "results.jsonl"
    good = json.dumps({"name": "a", "status": "ok"}).encode()
    bad = json.dumps({"name": "b", "status": "ok"}).encode().replace(b'"b"', b'"\xff\xfe"')
    path.write_bytes(good + b"\n" + bad + b"\n" + good.replace(b'"a"', b'"c"') + b"\n")
    res = ResultsFile(path)
    assert [r["name"] for r in res.read()] == ["a", "c"] and res.torn == 1


def test_resume_over_a_results_file_with_a_bad_byte(tmp_path, capsys):
    from quad.helpers import icosphere

    V, F = icosphere(1)
    mesh = tmp_path / "ico.obj"
    mesh.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n"
                                                                          for a, b, c in F))
    out = tmp_path / "out"
    opts = ["--prior", "smooth", "--quads", "60", "--resolution", "32", "--picture-resolution", "32",
            "--jobs", "1", "--quiet"]
    assert main(["batch", str(mesh), "-o", str(out), *opts]) == 0
    results = out / "results.jsonl"
    results.write_bytes(results.read_bytes().replace(b'"status"', b'"st\xffatus"', 1))
    capsys.readouterr()
    assert main(["batch", str(mesh), "-o", str(out), "--resume", *opts]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and "UnicodeDecodeError" not in err, err
    rows = [json.loads(line) for line in results.read_text().splitlines() if line.strip()]
    assert [r["status"] for r in rows] == ["ok"]  # the unreadable row's mesh ran again


def _job(tmp_path) -> Job:
    args = argparse.Namespace(out=str(tmp_path / "m"), mesh=str(tmp_path / "m.obj"), time_limit=None)
    return Job("m", str(tmp_path / "m.obj"), args, "m.obj", "h", content_hash="c")


def test_a_full_disk_in_a_worker_is_the_line_run_prints(tmp_path, monkeypatch):
    from crosslift.batch import worker

    exc = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp_path / "m" / "quads.obj"))

    def full(*a, **k):
        raise exc

    monkeypatch.setattr(worker, "run_job", full)
    row = worker.run_one(_job(tmp_path))
    assert row["status"] == "failed" and row["error"] == os_error_message(exc)
    assert "internal error" not in row["error"] and "disk is full" in row["error"]


def test_out_of_memory_in_a_worker_names_the_batch_options(tmp_path, monkeypatch):
    from crosslift.batch import worker

    def oom(*a, **k):
        raise MemoryError()

    monkeypatch.setattr(worker, "run_job", oom)
    row = worker.run_one(_job(tmp_path))
    assert row["error"] == memory_line("batch") and "--task-memory" in row["error"]


def test_memory_line_names_only_the_commands_options():
    assert "--resolution" not in memory_line("info") and "--scale" not in memory_line("info")
    assert "--quads" in memory_line("quad") and "--resolution" in memory_line("render")


def test_cluster_endpoints():
    from crosslift.batch.ray_backend import cluster_endpoint

    assert cluster_endpoint("127.0.0.1:1") == ("127.0.0.1", 1)
    assert cluster_endpoint("ray://10.0.0.5:10001") == ("10.0.0.5", 10001)
    assert cluster_endpoint("[::1]:6379") == ("::1", 6379)
    assert cluster_endpoint("local") is None and cluster_endpoint("host-without-port") is None


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_cluster_address_where_nothing_listens_is_refused_at_once(tmp_path, capsys):
    pytest.importorskip("ray")
    from quad.helpers import icosphere

    V, F = icosphere(1)
    mesh = tmp_path / "ico.obj"
    mesh.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n"
                                                                          for a, b, c in F))
    t0 = time.monotonic()
    rc = main(["batch", str(mesh), "-o", str(tmp_path / "out"), "--ray", f"127.0.0.1:{_closed_port()}",
               "--prior", "smooth", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and time.monotonic() - t0 < 30, err
    lines = [ln for ln in err.splitlines() if ln.startswith("crosslift: error:")]
    assert len(lines) == 1 and "cannot connect to the Ray cluster" in lines[0] and "GCS" not in err


def test_probe_refuses_an_unresolvable_host():
    from crosslift.batch.ray_backend import probe_cluster

    with pytest.raises(InputError, match="cannot connect to the Ray cluster"):
        probe_cluster("no-such-host.invalid:6379", timeout=2)
