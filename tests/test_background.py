"""Work in a second process (crosslift.background): results and exceptions come back, a child
that dies or is stopped says so, and the working mesh made ahead gives the same quads as one
made in the pipeline's own process."""

import io
import os
import subprocess
import sys
import threading

import numpy as np
import pytest
import quad.test_working_mesh as working_mesh_tests
import trimesh
from quad.test_working_mesh import torus

from crosslift.background import Ahead, BackgroundError
from crosslift.errors import MeshError
from crosslift.pipeline import mesh_quads, working_key, working_mesh_ahead
from crosslift.progress import Progress
from crosslift.quad.working_mesh import simplify_mesh

# the module-scoped fixture of the working-mesh tests, used here by its name
torus_field = working_mesh_tests.torus_field


def fail(message):
    raise MeshError(message)


def child_pid():
    return os.getpid()


def test_the_result_and_the_exception_come_back_from_a_child():
    # a child only where this process has no other thread (the suite may have left some)
    single = threading.active_count() == 1
    a = Ahead(sum, [1, 2, 3])
    assert a.forked == single and a.result() == 6 and a.result() == 6  # kept after the first call
    assert (Ahead(child_pid).result() != os.getpid()) == single  # it really ran elsewhere
    with pytest.raises(MeshError, match="^no such thing$"):
        Ahead(fail, "no such thing").result()


DIES_OR_STOPPED = """
import os, signal, time
from crosslift.background import Ahead, BackgroundError

def die():
    os.kill(os.getpid(), signal.SIGKILL)

try:
    Ahead(die).result()
    print("no error")
except BackgroundError as exc:
    print("died:", exc)
a = Ahead(time.sleep, 30)
t0 = time.perf_counter()
a.cancel()
print("cancelled in", round(time.perf_counter() - t0, 1))
try:
    a.result()
except BackgroundError as exc:
    print("stopped:", exc)
"""


def test_a_child_that_dies_or_is_stopped_says_so():
    # in a fresh single-threaded process (a child here would not be made if the suite left threads)
    out = subprocess.run([sys.executable, "-c", DIES_OR_STOPPED], capture_output=True, text=True, timeout=60).stdout
    lines = out.splitlines()
    assert lines[0].startswith("died: the background process ended without a result (exit code -9)"), out
    assert float(lines[1].split()[-1]) < 5, out
    assert lines[2] == "stopped: the background work was stopped before its result was taken", out


def test_without_fork_the_work_runs_when_asked(monkeypatch):
    import multiprocessing

    def no_fork(method):
        raise ValueError("cannot find context for 'fork'")

    monkeypatch.setattr(multiprocessing, "get_context", no_fork)
    a = Ahead(pow, 3, 4)
    assert not a.forked and a.result() == 81


@pytest.mark.slow
def test_the_working_mesh_made_ahead_gives_the_same_quads(torus_field):
    m, fr = torus_field
    opts = dict(working_mesh="on", triangles_per_quad=4, quads=300)
    ahead = working_mesh_ahead(m, opts)
    assert ahead is not None and ahead.forked == (threading.active_count() == 1)
    pa, qa = mesh_quads(m.V, m.F, fr.power, ahead=ahead, **opts)
    pb, qb = mesh_quads(m.V, m.F, fr.power, **opts)
    assert pa.diagnostics["working_mesh"]["faces"] == pb.diagnostics["working_mesh"]["faces"] < len(m.F)
    assert np.array_equal(qa.Q, qb.Q) and np.allclose(qa.Vq, qb.Vq, atol=0, rtol=0)
    # no working mesh ahead where none is used: a small input in auto, off, a mirror plane, asked not to
    assert working_mesh_ahead(m, dict(opts, working_mesh="auto")) is None
    assert working_mesh_ahead(m, dict(opts, working_mesh="off")) is None
    assert working_mesh_ahead(m, dict(opts, overlap=False)) is None


def test_a_working_mesh_made_for_another_mesh_is_not_used(torus_field):
    m, fr = torus_field
    other = torus(48, 24)
    target = 1200
    stale = Ahead(simplify_mesh, other.V, other.F, 600, key=working_key(other.V, other.F, 600))
    param, q = mesh_quads(m.V, m.F, fr.power, working_mesh="on", triangles_per_quad=4, quads=300,
                          ahead=stale)
    assert param.diagnostics["working_mesh"]["faces"] > 0.8 * target
    with pytest.raises(BackgroundError):
        stale.result()  # stopped, not waited for


@pytest.mark.slow
def test_run_overlaps_the_working_mesh_and_the_field_files_unless_told_not_to(tmp_path):
    mesh = tmp_path / "torus.obj"
    t = torus(64, 32)
    trimesh.Trimesh(t.V, t.F, process=False).export(mesh)
    outs = {}
    for flag in ([], ["--no-overlap"]):
        out = tmp_path / ("serial" if flag else "overlap")
        # a fresh process: the field writer forks only where no ray was cast yet (Embree's thread
        # pool does not survive a fork), which other tests in this one have done
        proc = subprocess.run([sys.executable, "-m", "crosslift", "run", str(mesh), "-o", str(out), "--prior",
                               "curvature", "--working-mesh", "on", "--quads", "300", "--picture-resolution", "64",
                               "--no-refine-lines"] + flag, capture_output=True, text=True, timeout=300)
        err = proc.stderr
        assert proc.returncode == 0, err
        line = [ln for ln in err.splitlines() if "working mesh: done" in ln][0]
        assert ("made alongside the field" in line) == (not flag), line
        assert ("write field: in a second process" in err) == (not flag)
        assert [ln for ln in err.splitlines() if "write field: done" in ln][-1].endswith(
            "(alongside the quad stage)") == (not flag)
        field = np.load(out / "field.npz")
        outs[bool(flag)] = ((out / "quads.obj").read_text(), field["power"], (out / "field.png").stat().st_size > 0,
                            (out / "field.rosy").read_text())
        report = (out / "report.html").read_text()
        assert "field.png" in report or "data:image/png" in report
    assert outs[True][0] == outs[False][0] and np.array_equal(outs[True][1], outs[False][1])
    assert outs[True][2] and outs[False][2] and outs[True][3] == outs[False][3]


def test_the_field_files_are_written_here_once_a_ray_was_cast(tmp_path, monkeypatch):
    from crosslift import pipeline
    from crosslift.views.raycast import Raycaster

    monkeypatch.setattr(Raycaster, "scenes_built", 1)
    m = torus(32, 16)
    buf = io.StringIO()
    res = pipeline.run(m, prior="curvature", out_dir=str(tmp_path / "o"), quad_options={"quads": 100},
                       picture_resolution=48, progress=Progress(stream=buf))
    assert os.path.isfile(res.paths["field"]) and os.path.isfile(res.paths["quads"])
    assert "write field: done" in buf.getvalue() and "second process" not in buf.getvalue()


def test_a_daemonic_worker_does_the_work_itself(monkeypatch):
    import multiprocessing

    monkeypatch.setattr(multiprocessing.current_process(), "daemon", True, raising=False)
    a = Ahead(child_pid)
    assert not a.forked and a.result() == os.getpid()


def test_a_process_with_other_threads_does_not_fork():
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        a = Ahead(child_pid)
        assert not a.forked and a.result() == os.getpid()
    finally:
        stop.set()
        t.join()
