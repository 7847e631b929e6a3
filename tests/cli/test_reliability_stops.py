"""Reliability (issue 32, items 3 to 6 and 11): batches that lose no results, recovery after a
hard stop of any kind, no orphan process, every stop signal at every moment one line and its
exit code. The fast cases run in this process (or a fork of it); the real ``crosslift`` processes
stopped by a signal at a chosen moment are in test_reliability_signals.py (marked slow)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from cli_helpers import gone
from quad.helpers import icosphere

from crosslift import signals
from crosslift.background import Ahead
from crosslift.batch.inputs import collect_jobs, content_hash
from crosslift.batch.runner import RESULTS, run_batch
from crosslift.batch.worker import run_one
from crosslift.cli import build_parser, main
from crosslift.cli.batch_cmd import base_run_args
from crosslift.errors import InputError, Terminated
from crosslift.io.atomic import atomic_write
from crosslift.io.outdir import LOCK, MANIFEST, BesideOutput, FolderLock, OutputFolder, listed_files

FAST = ["--prior", "smooth", "--resolution", "32", "--picture-resolution", "32", "--quiet"]


def write_obj(path, sub=2):
    V, F = icosphere(sub)
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
                    + "".join(f"f {a} {b} {c}\n" for a, b, c in (F + 1).tolist()))
    return path


def error_line(capsys):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("crosslift: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def files_under(folder):
    return sorted(os.path.relpath(os.path.join(d, n), folder) for d, _, names in os.walk(folder) for n in names)


# the steps of a run's writes, each killed at (kill -9 of run, of a batch worker, of a Ray task)


def write_rosy(path):
    with atomic_write(path) as fh:
        fh.write("rosy")
    return path


_UNFINISHED = []  # kept, so that no garbage collection finishes them


def _begin(path, mode="w"):
    """An atomic write begun and never finished (its process is killed): its temporary file stays."""
    _UNFINISHED.append(atomic_write(path, mode))
    fh = _UNFINISHED[-1].__enter__()
    fh.write(b"half" if "b" in mode else "half")
    fh.flush()


STEPS = [
    lambda out: write_rosy(out / "config.toml"),
    lambda out: _begin(out / "field.npz", "wb"),
    lambda out: Ahead(write_rosy, out / "field.rosy").result(),  # a forked child's write
    lambda out: write_rosy(out / "views" / "front_depth.png"),
    lambda out: _begin(out / "views" / "front_normal.png"),
    lambda out: _begin(out / MANIFEST),
]


def killed_at(out, k):
    """Fork a process that holds ``out`` as a run does, does the first ``k`` steps and is killed."""
    pid = os.fork()
    if pid == 0:
        try:
            with OutputFolder(out, command="run"):
                for step in STEPS[:k]:
                    step(out)
                os.kill(os.getpid(), signal.SIGKILL)
        finally:
            os._exit(1)
    _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL


@pytest.mark.parametrize("k", range(len(STEPS) + 1))
def test_a_run_killed_at_any_step_leaves_a_folder_the_next_run_takes_over(tmp_path, k):
    out = tmp_path / "o"
    killed_at(out, k)
    data = json.loads((out / MANIFEST).read_text())
    assert data["status"] == "running" and isinstance(data["pid"], int)
    left = set(files_under(out)) - {LOCK, MANIFEST}
    # every file the killed run left is named in its manifest, or is the temporary file of one
    named = listed_files(out)
    assert all(f in named or os.path.basename(f).startswith(".") and f.endswith(".tmp") for f in left), (left, named)
    assert k < 3 or "field.rosy" in named  # the forked child's file too
    with OutputFolder(out, command="run"):  # no --overwrite: the folder is crosslift's
        assert files_under(out) == [LOCK, MANIFEST]
    assert files_under(out) == [MANIFEST] and json.loads((out / MANIFEST).read_text())["status"] == "complete"


def test_a_killed_quad_beside_the_users_files_leaves_files_the_next_may_replace(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    side = {"q.png", "q.mtl"}
    pid = os.fork()
    if pid == 0:
        try:
            with BesideOutput(tmp_path / "q.obj", side):
                write_rosy(tmp_path / "q.png")
                _begin(tmp_path / "q.mtl")
                os.kill(os.getpid(), signal.SIGKILL)
        finally:
            os._exit(1)
    os.waitpid(pid, 0)
    with BesideOutput(tmp_path / "q.obj", side):  # q.png is crosslift's: not refused
        assert sorted(os.listdir(tmp_path)) == [MANIFEST, "notes.txt", "q.png"]  # the half-written q.mtl went
        write_rosy(tmp_path / "q.png")
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_a_users_file_is_still_refused_after_a_killed_run(tmp_path):
    out = tmp_path / "o"
    killed_at(out, 2)
    (out / "notes.txt").write_text("mine")  # put there after the run was killed
    with pytest.raises(InputError, match="notes.txt"):
        with OutputFolder(out):
            pass
    assert (out / "notes.txt").read_text() == "mine"


def test_the_retry_of_a_killed_batch_mesh_takes_its_folder_over(tmp_path):
    mesh = write_obj(tmp_path / "m.obj")
    out = tmp_path / "out"
    commands: dict = {}
    build_parser(commands)
    base = base_run_args(commands["batch"].parse_args([str(mesh), "-o", str(out), *FAST, "--quads", "100"]))
    [job] = collect_jobs([str(mesh)], str(out), base)
    killed_at(out / job.name, 3)  # the first attempt died after config.toml and a field file
    row = run_one(job, attempt=2)
    assert row["status"] == "ok", row
    assert not [f for f in files_under(out / job.name) if f.endswith(".tmp")]
    assert json.loads((out / job.name / MANIFEST).read_text())["status"] == "complete"


def test_a_refused_run_leaves_no_lock(tmp_path, capsys):
    bad = tmp_path / "bad.obj"
    bad.write_text("v 1 2\nf garbage\n")
    out = tmp_path / "o"
    assert main(["run", str(bad), "-o", str(out), *FAST]) == 2
    error_line(capsys)
    assert not (out / LOCK).exists()


# a batch holds its OUT; its own outputs are never inputs; a resumed mesh is ok -------------------


def test_a_second_batch_into_the_same_out_is_refused(tmp_path, capsys):
    mesh = write_obj(tmp_path / "m.obj", 1)
    out = tmp_path / "out"
    with FolderLock(out):  # the first batch
        assert main(["batch", str(mesh), "-o", str(out), *FAST]) == 2
        line = error_line(capsys)
        assert "in use by another crosslift batch" in line and f"(pid {os.getpid()})" in line and "-o" in line
        assert not (out / RESULTS).exists() and os.listdir(out) == [LOCK]
    assert os.listdir(out) == []  # released, its file removed


def test_batch_dir_into_itself_takes_no_output_as_input(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    write_obj(d / "a.obj", 1)
    for folder in (d / "a", d / "old_run" / "deep"):  # a mesh folder of the first batch, a run's folder
        with OutputFolder(folder):
            write_rosy(folder / "quads.obj")
    (d / "a" / "quads.obj").write_text((d / "a.obj").read_text())
    commands: dict = {}
    build_parser(commands)
    base = base_run_args(commands["batch"].parse_args([str(d), "-o", str(d), *FAST]))
    assert [j.input for j in collect_jobs([str(d)], str(d), base)] == [str(d / "a.obj")]


def test_resume_records_a_finished_mesh_as_ok_and_resumed(tmp_path):
    mesh = write_obj(tmp_path / "m.obj", 1)
    out = tmp_path / "out"
    commands: dict = {}
    build_parser(commands)
    base = base_run_args(commands["batch"].parse_args([str(mesh), "-o", str(out), *FAST]))
    [job] = collect_jobs([str(mesh)], str(out), base)
    (out / job.name).mkdir(parents=True)
    (out / job.name / "quads.obj").write_text("done before")
    before = {"name": job.name, "input": job.input, "content_hash": content_hash(job.input),
              "options_hash": job.options_hash, "status": "ok", "quads": 123, "sj_mean": 0.9, "iv_pct": 1.0}
    (out / RESULTS).write_text(json.dumps(before) + "\n")
    res = run_batch([job], str(out), n_jobs=1, resume=True, quiet=True)
    assert [(r["status"], r["resumed"], r["quads"]) for r in res.rows] == [("ok", True, 123)]
    [row] = [json.loads(line) for line in (out / RESULTS).read_text().splitlines()]
    assert row["status"] == "ok" and row["resumed"] is True
    assert not (out / LOCK).exists()


# signals ------------------------------------------------------------------------------------------


def test_a_stop_signal_during_a_fork_is_raised_after_it():
    reached = False
    with signals.stop_on_signals():
        with pytest.raises(Terminated):
            with signals.deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(10000):  # many chances for Python to run the handler: it waits
                    pass
                reached = True
        signals.delivered()
    assert reached


def test_sighup_is_129_and_one_line(tmp_path, capsys, monkeypatch):
    def hung_up(*a, **kw):
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(5)  # never reached: the signal raises

    monkeypatch.setattr("crosslift.pipeline.job.compute_field", hung_up)
    out = tmp_path / "o"
    assert main(["run", str(write_obj(tmp_path / "m.obj", 1)), "-o", str(out), *FAST]) == 129
    err = capsys.readouterr().err
    assert err.splitlines() == ["crosslift: hung up (SIGHUP); no partial output files were left"]
    assert json.loads((out / MANIFEST).read_text())["status"] == "interrupted" and not (out / LOCK).exists()


ORPHAN = """
import multiprocessing, os, signal, sys, time
from crosslift.background import Ahead
a = Ahead(time.sleep, 60)
assert a.forked
print(multiprocessing.active_children()[0].pid, flush=True)
if sys.argv[1] == "kill":
    os.kill(os.getpid(), signal.SIGKILL)
a.cancel()
"""




@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["kill", "cancel"])
def test_a_forked_child_ends_with_its_parent_and_says_nothing(how):
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(ORPHAN), how], capture_output=True, text=True,
                          timeout=60)
    child = int(proc.stdout.split()[0])
    assert gone(child), "the child outlived its parent"
    assert proc.stderr == "", proc.stderr  # no traceback from the child, stopped or orphaned


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_ray_task_ends_with_its_driver_on_the_same_machine():
    driver = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    pid = os.fork()
    if pid == 0:  # the task: watches the driver, whose parent here is the test (a zombie once killed)
        try:
            signals.watch_process(driver.pid)
            time.sleep(30)
        finally:
            os._exit(0)
    time.sleep(0.3)
    driver.kill()
    t0 = time.monotonic()
    _, status = os.waitpid(pid, 0)
    driver.wait()
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL and time.monotonic() - t0 < 3


# the material library ---------------------------------------------------------------------------


def test_an_unreadable_material_library_only_warns(tmp_path, capsys, monkeypatch):
    mesh = write_obj(tmp_path / "m.obj", 1)
    mesh.write_text("mtllib m.mtl\n" + mesh.read_text())
    (tmp_path / "m.mtl").write_text("newmtl a\nmap_Kd t.png\n")
    import builtins

    real_open = builtins.open

    def no_permission(path, *a, **kw):
        if os.fspath(path).endswith("m.mtl"):
            raise PermissionError(13, "Permission denied", os.fspath(path))
        return real_open(path, *a, **kw)

    monkeypatch.setattr(builtins, "open", no_permission)
    assert main(["run", str(mesh), "-o", str(tmp_path / "o"), *FAST, "--no-quads"]) == 0
    err = capsys.readouterr().err
    assert "[crosslift] warning: material file" in err and "cannot be read" in err and "Traceback" not in err
