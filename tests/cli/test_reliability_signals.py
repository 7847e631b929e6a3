"""Stop signals at chosen moments of real ``crosslift`` processes (issue 32, items 4 to 6): every
signal ends with its exit code (130, 143, 129) and one line, never a traceback, leaves no
temporary file and no lock, and the next run succeeds; kill -9 of a run or a batch leaves no
process behind and a folder the next run or --resume takes over. A few seconds each: marked slow."""

import fcntl
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from cli_helpers import gone
from quad.helpers import icosphere

from crosslift.batch.runner import RESULTS
from crosslift.cli import main
from crosslift.io.outdir import LOCK, MANIFEST

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")]

OPTS = ["--prior", "smooth", "--resolution", "64", "--picture-resolution", "64"]
STOP_LINES = {signal.SIGINT: (130, "crosslift: interrupted"), signal.SIGTERM: (143, "crosslift: terminated (SIGTERM)"),
              signal.SIGHUP: (129, "crosslift: hung up (SIGHUP)")}


@pytest.fixture
def mesh(tmp_path):
    V, F = icosphere(2)  # 320 faces
    path = tmp_path / "ico.obj"
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
                    + "".join(f"f {a} {b} {c}\n" for a, b, c in (F + 1).tolist()))
    return path


def start(argv, importtime=False):
    cmd = [sys.executable] + (["-X", "importtime"] if importtime else []) + ["-m", "crosslift", *argv]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def signal_at(proc, marker: str, sig, timeout=120.0) -> list:
    """Send ``sig`` when a stderr line holds ``marker``; returns the stderr lines read so far."""
    lines, t0 = [], time.monotonic()
    for line in proc.stderr:
        lines.append(line)
        if marker in line:
            proc.send_signal(sig)
            return lines
        assert time.monotonic() - t0 < timeout, "".join(lines)
    raise AssertionError(f"no '{marker}' line: {''.join(lines)}")


def leftovers(folder):
    return [os.path.join(d, n) for d, _, names in os.walk(folder) for n in names if n.endswith(".tmp")]


def lock_is_free(folder, within=5.0) -> bool:
    path = os.path.join(folder, LOCK)
    t0 = time.monotonic()
    while time.monotonic() - t0 < within:
        try:
            with open(path) as fh:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                return True
        except FileNotFoundError:
            return True
        except BlockingIOError:
            time.sleep(0.05)
    return False




# the start (the command line's imports), the fork of the field writer, the quad stage, the
# pictures written after it
MOMENTS = [(signal.SIGINT, "crosslift.pipeline.options"), (signal.SIGTERM, "crosslift.pipeline.options"),
           (signal.SIGINT, "write field: in a second process"), (signal.SIGTERM, "smooth field: done"),
           (signal.SIGHUP, "write field: in a second process"), (signal.SIGTERM, "quad extraction ..."),
           (signal.SIGHUP, "quad pictures ...")]


@pytest.mark.parametrize("sig, marker", MOMENTS)
def test_every_stop_signal_at_every_moment_is_one_line_and_its_code(tmp_path, mesh, capsys, sig, marker):
    out = tmp_path / "o"
    proc = start(["run", str(mesh), "-o", str(out), *OPTS], importtime=marker.startswith("crosslift."))
    lines = signal_at(proc, marker, sig)
    _, rest = proc.communicate(timeout=120)
    err = [ln for ln in "".join(lines).splitlines() + rest.splitlines()
           if not ln.startswith(("[crosslift]", "import time:"))]
    code, line = STOP_LINES[sig]
    assert proc.returncode == code and len(err) == 1 and err[0].startswith(line), (proc.returncode, err)
    assert "Traceback" not in rest and "Exception ignored" not in rest
    assert not leftovers(tmp_path) and not (out / LOCK).exists()
    if (out / MANIFEST).exists():
        assert json.loads((out / MANIFEST).read_text())["status"] == "interrupted"
    assert main(["run", str(mesh), "-o", str(out), *OPTS, "--quiet"]) == 0, capsys.readouterr().err


def test_kill_9_of_run_frees_the_folder_at_once_and_the_rerun_takes_it_over(tmp_path, mesh, capsys):
    out = tmp_path / "o"
    proc = start(["run", str(mesh), "-o", str(out), *OPTS])
    signal_at(proc, "write field: in a second process", signal.SIGKILL)
    proc.communicate(timeout=60)
    assert lock_is_free(out, within=2.0), "the field writer outlived the run and holds its folder"
    assert json.loads((out / MANIFEST).read_text())["status"] == "running"
    assert main(["run", str(mesh), "-o", str(out), *OPTS, "--quiet"]) == 0, capsys.readouterr().err
    assert not leftovers(out) and (out / "quads.obj").exists()


def test_kill_9_of_a_batch_takes_its_workers_and_resume_finishes(tmp_path, mesh, capsys):
    inputs = tmp_path / "in"
    inputs.mkdir()
    for n in ("a", "b"):
        (inputs / f"{n}.obj").write_text(mesh.read_text())
    out = tmp_path / "out"
    proc = start(["batch", str(inputs), "-o", str(out), "--jobs", "2", *OPTS])
    logs = [out / n / "batch.log" for n in ("a", "b")]
    t0 = time.monotonic()
    while not all(p.exists() and "pid" in p.read_text() for p in logs):
        assert proc.poll() is None and time.monotonic() - t0 < 120, proc.communicate()
        time.sleep(0.05)
    pids = [int(p.read_text().split("pid ")[1].split(")")[0]) for p in logs]
    proc.kill()
    proc.communicate(timeout=60)
    assert all(gone(pid, within=3.0) for pid in pids), "a worker outlived its batch"
    assert main(["batch", str(inputs), "-o", str(out), "--jobs", "2", "--resume", "--quiet", *OPTS]) == 0
    rows = [json.loads(line) for line in (out / RESULTS).read_text().splitlines()]
    assert sorted((r["name"], r["status"]) for r in rows) == [("a", "ok"), ("b", "ok")]
    assert not leftovers(out) and not (out / LOCK).exists()
