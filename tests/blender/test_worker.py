"""The parts of the Blender extension that need no Blender: the strokes prior, explicit feature
edges, and the background job (blender/crosslift_blender/job.py and worker.py) run with this
environment's Python. The add-on inside Blender is tested by tests/blender/."""

import importlib.util
import json
import os
import sys
import time

import numpy as np
import pytest

from crosslift.core.topology import edge_indices
from crosslift.errors import ImageError
from crosslift.mesh.load import from_arrays
from crosslift.pipeline import (
    FieldOptions,
    compute_field,
    geometric_field,
)
from crosslift.priors.strokes import StrokesPrior, resample_polyline, snap_strokes

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def load_job_module():
    path = os.path.join(ROOT, "blender", "crosslift_blender", "job.py")
    spec = importlib.util.spec_from_file_location("crosslift_blender_job", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def icosphere(level=4):
    import trimesh

    s = trimesh.creation.icosphere(level)
    return np.asarray(s.vertices, float), np.asarray(s.faces, np.int64)


def front_lines(angle_deg, count=7, samples=40):
    """Strokes on the unit sphere's front (-Y) cap: lines at ``angle_deg`` from X in the X-Z plane,
    pushed onto the sphere along Y."""
    a = np.radians(angle_deg)
    d = np.array([np.cos(a), 0, np.sin(a)])
    n = np.array([-np.sin(a), 0, np.cos(a)])
    out = []
    for off in np.linspace(-0.6, 0.6, count):
        p = off * n + np.linspace(-0.75, 0.75, samples)[:, None] * d
        r2 = (p ** 2).sum(1)
        p = p[r2 < 0.95]
        p[:, 1] = -np.sqrt(1 - (p ** 2).sum(1))
        out.append(p)
    return out


def cap_deviation(V, F, face_dirs, angle_deg):
    """Mean 4-RoSy angle (degrees) of the crosses on the front cap to ``angle_deg`` in X-Z."""
    c = V[F].mean(1)
    cap = c[:, 1] < -0.85
    t = np.degrees(np.arctan2(face_dirs[cap, 2], face_dirs[cap, 0]))
    r = (t - angle_deg) % 90
    return float(np.minimum(r, 90 - r).mean())


@pytest.mark.parametrize("angle", [0.0, 30.0])
def test_strokes_prior_turns_the_field(angle):
    V, F = icosphere()
    mesh = from_arrays(V, F)
    fr = compute_field(mesh, StrokesPrior(front_lines(angle)), FieldOptions(resolution=256, up="z"))
    assert cap_deviation(mesh.V, mesh.F, fr.face_dirs, angle) < 5.0
    assert cap_deviation(mesh.V, mesh.F, fr.face_dirs, 30.0 - angle) > 20.0


def test_strokes_behind_the_surface_are_not_drawn():
    from crosslift.pipeline import render_stage

    V, F = icosphere(3)
    mesh = from_arrays(V, F)
    views = render_stage(mesh, FieldOptions(resolution=128, up="z")).views
    g = StrokesPrior(front_lines(0.0)).guidance(views)
    names = {views[k].name for k in g.view}
    # the front cap is seen from the front and the sides, never from the back
    assert "front" in names and "back" not in names
    with pytest.raises(ImageError, match="none of the strokes"):
        StrokesPrior([np.array([[0, 0, 0.0], [0.1, 0, 0]])]).guidance(views)  # inside the sphere


def test_snap_strokes_projects_and_splits():
    V, F = icosphere(3)
    s = front_lines(0.0, count=1)[0] * 1.02  # just off the surface
    s[len(s) // 2] = [0, -3.0, 0]  # one point far away splits the stroke
    pieces = snap_strokes(V, F, [s], max_distance=0.1)
    assert len(pieces) == 2 and sum(len(p) for p in pieces) == len(s) - 1
    r = np.linalg.norm(np.concatenate(pieces), axis=1)
    assert np.all(np.abs(r - 1) < 0.02)  # on the (faceted) unit sphere
    assert len(resample_polyline(np.array([[0, 0, 0], [1, 0, 0.0]]), 0.1)) == 11


def flat_grid(n=8):
    x, y = np.meshgrid(np.arange(n + 1.0), np.arange(n + 1.0))
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F, idx


def test_feature_edges_are_hard_constraints():
    V, F, idx = flat_grid()
    mesh = from_arrays(V, F)
    diag = np.stack([np.diag(idx)[:-1], np.diag(idx)[1:]], 1)  # the diagonal edges, at 45 degrees
    fr = geometric_field(mesh, "smooth", FieldOptions(feature_edges=diag))
    assert len(fr.hard_faces) == 2 * len(diag)  # both faces of each interior diagonal edge
    t = np.degrees(np.arctan2(fr.face_dirs[fr.hard_faces, 1], fr.face_dirs[fr.hard_faces, 0])) % 90
    assert np.allclose(t, 45.0, atol=1e-6)
    # pairs that are not edges are ignored
    from crosslift.core.topology import edge_topology

    topo = edge_topology(mesh.F, mesh.n_vertices)
    assert len(edge_indices(topo, [[0, idx[2, 2]], [0, 1]])) == 1
    plain = geometric_field(mesh, "smooth", FieldOptions())
    assert plain.hard_faces is None


def sphere_job_arrays(level=3):
    V, F = icosphere(level)
    return dict(V=V * [2.0, 1.0, 1.0], F=F, material=(V[F].mean(1)[:, 0] > 0).astype(np.int64))


def test_job_runs_the_worker_and_keeps_materials():
    job_mod = load_job_module()
    arrays = sphere_job_arrays(4)
    arrays["uv"] = arrays["V"][arrays["F"]][:, :, :2] * 0.25 + 0.5
    arrays["vertex_colors"] = np.clip(arrays["V"] * 0.25 + 0.5, 0, 1)
    job = job_mod.RemeshJob(arrays, dict(prior="geometry", quads=600, sharp_mode="AUTO", resolution=128),
                            python=sys.executable)
    seen = []
    assert job.wait(120, callback=lambda j: seen.append(j.percent))
    res = job.result()
    job.cleanup()
    assert res["Q"].shape[1] == 4 and abs(len(res["Q"]) - 600) < 120
    assert sorted(set(res["material"].tolist())) == [0, 1]
    # quads on the +x side take material 1
    cx = res["Vq"][res["Q"]].mean(1)[:, 0]
    assert np.mean(res["material"][np.abs(cx) > 0.3] == (cx[np.abs(cx) > 0.3] > 0)) > 0.99
    assert job.percent == 100.0 and job.summary["quads"] == len(res["Q"])
    assert not os.path.exists(job.dir)
    # UVs per quad corner and colours per quad vertex, as the command line carries them
    assert res["corner_uv"].shape == (len(res["Q"]), 4, 2) and res["vertex_colors"].shape == res["Vq"].shape
    corner = res["Vq"][res["Q"]][:, :, :2] * 0.25 + 0.5
    assert np.abs(res["corner_uv"] - corner).max() < 0.02
    assert np.abs(res["vertex_colors"] - np.clip(res["Vq"] * 0.25 + 0.5, 0, 1)).max() < 0.02
    assert seen == sorted(seen)  # the bar never moves back


def test_worker_options_are_the_command_lines():
    worker = load_worker_module()
    assert worker.sharp_option({}) is None and worker.sharp_option({"sharp_mode": "OFF"}) == 0.0
    assert worker.sharp_option({"sharp_mode": "ANGLE", "sharp_angle": 40.0}) == 40.0
    data = {"density_colors": np.array([[1.0, 0, 0], [0, 0, 1.0], [1, 1, 1.0]])}
    q = worker.quad_options({"quads": 900, "symmetry": "X", "adaptive": 0.5, "time_limit": 30}, data)
    assert (q.quads, q.symmetry, q.adaptive, q.time_limit) == (900, "x", 0.5, 30.0)
    assert np.allclose(q.density, [4.0, 0.25, 1.0])
    assert worker.quad_options({"quads": 10, "symmetry": "NONE"}, {}).symmetry is None


def test_messages_name_the_panel_not_flags():
    worker = load_worker_module()
    msg = worker.panel_message("quad meshing passed its time limit of 600 s during 'map'; the field is kept; raise "
                               "--time-limit or use a coarser --scale\nmore")
    assert "--" not in msg and "Time Limit" in msg and "Quads" in msg and "\n" not in msg


def test_the_bar_moves_within_a_stage(monkeypatch):
    worker = load_worker_module()
    clock = [0.0]
    monkeypatch.setattr(worker.time, "monotonic", lambda: clock[0])
    bar = worker.StageBar(worker.GEOMETRIC_STAGES)
    for name in ("load mesh", "geometry field"):
        bar.start(name)
        bar.done(name)
    assert bar.start("parameterization") == "parameterization"
    p0 = bar.percent
    seen = []
    for t in (1.0, 10.0, 60.0, 600.0):
        clock[0] = t
        seen.append(bar.tick())
    end = 100.0 * sum(worker.STAGE_WEIGHTS[s] for s in worker.GEOMETRIC_STAGES[:4]) / bar.total
    assert p0 < seen[0] < seen[1] < seen[2] < seen[3] < end
    bar.done("parameterization")
    assert bar.start("parameterization") == "parameterization (try 2)" and bar.percent >= seen[3]


@pytest.mark.parametrize("arrays,options,words", [
    (dict(V=np.zeros((3, 3)), F=np.zeros((0, 3), np.int64), material=np.zeros(0, np.int64)),
     dict(prior="curvature", quads=100), "has no faces"),
    (None, dict(prior="images", quads=100), "needs a folder"),
    (None, dict(prior="texture", quads=100), "UV map"),
])
def test_worker_errors_are_one_line(arrays, options, words):
    job_mod = load_job_module()
    job = job_mod.RemeshJob(arrays or sphere_job_arrays(2), options, python=sys.executable)
    assert job.wait(60)
    with pytest.raises(job_mod.JobError) as exc:
        job.result()
    job.cleanup()
    msg = str(exc.value)
    assert words in msg and "\n" not in msg and "Traceback" not in msg
    assert job.proc.returncode == 2


def test_job_cancel_ends_the_process():
    job_mod = load_job_module()
    job = job_mod.RemeshJob(sphere_job_arrays(5), dict(prior="curvature", quads=30000, resolution=128),
                            python=sys.executable)
    t0 = time.time()
    while job.stage == "starting" and time.time() - t0 < 60 and not job.poll():
        time.sleep(0.05)
    t1 = time.time()
    job.cancel()
    assert time.time() - t1 < 3.0
    assert job.proc.returncode is not None and job.proc.returncode != 0
    assert job.poll() and not os.path.exists(job.dir)
    with pytest.raises(job_mod.JobError, match="cancelled"):
        job.result()


def test_api_keys_travel_only_in_the_environment(tmp_path):
    job_mod = load_job_module()
    env = job_mod.worker_environment(["/nonexistent/site-packages"], keys={"openai": "sk-test-123"})
    assert env["OPENAI_API_KEY"] == "sk-test-123" and env["PYTHONNOUSERSITE"] == "1"
    assert env["PYTHONPATH"].split(os.pathsep)[-1] == "/nonexistent/site-packages"
    job = job_mod.RemeshJob(sphere_job_arrays(2), dict(prior="openai", quads=100), keys={"openai": "sk-test-123"},
                            python=sys.executable)
    try:
        for name in ("job.json", "input.npz"):
            with open(os.path.join(job.dir, name), "rb") as fh:
                assert b"sk-test-123" not in fh.read()
        with open(os.path.join(job.dir, "job.json")) as fh:
            assert json.load(fh)["prior"] == "openai"
    finally:
        job.cancel()


def load_worker_module():
    path = os.path.join(ROOT, "blender", "crosslift_blender", "worker.py")
    spec = importlib.util.spec_from_file_location("crosslift_blender_worker", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_curvature_with_strokes_follows_both():
    """On a prolate spheroid (curvature directions along X and Z on its front and back), strokes at
    30 degrees on the front turn the field there, and the back keeps the curvature's directions."""
    from crosslift.core.geometry import field_directions
    from crosslift.progress import Progress

    worker = load_worker_module()
    V, F = icosphere(4)
    mesh = from_arrays(V * [1.6, 1.0, 1.0], F)
    pieces = snap_strokes(mesh.V, mesh.F, front_lines(30.0), 0.1)
    opts = FieldOptions(resolution=256, up="z")
    power, held = worker.curvature_with_strokes(mesh, opts, StrokesPrior(pieces), Progress(quiet=True))
    assert held is None  # a smooth spheroid has no sharp chains
    dirs = field_directions(mesh.V, mesh.F, power, 4)
    assert cap_deviation(mesh.V, mesh.F, dirs, 30.0) < 8.0
    Vb = mesh.V * [1, -1, 1]  # the back cap, as the front cap of the mirrored mesh
    assert cap_deviation(Vb, mesh.F, dirs * [1, -1, 1], 0.0) < 8.0


def test_time_limit_message_names_the_panel():
    job_mod = load_job_module()
    job = job_mod.RemeshJob(sphere_job_arrays(5), dict(prior="smooth", quads=60000, time_limit=0.01),
                            python=sys.executable)
    assert job.wait(120)
    with pytest.raises(job_mod.JobError) as exc:
        job.result()
    job.cleanup()
    msg = str(exc.value)
    assert "time limit" in msg and "Time Limit in the panel" in msg and "--" not in msg, msg
    assert job.proc.returncode == 5
