import json
import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from crosslift.cli import main
from crosslift.io.fieldfiles import load_field, read_rosy


@pytest.fixture(scope="module")
def sphere_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("m") / "sphere.obj"
    trimesh.creation.icosphere(3).export(p)
    return str(p)


def test_field_smooth_writes_files_and_poincare_hopf(sphere_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["field", sphere_file, "-o", str(out), "--prior", "smooth", "--quiet"]) == 0
    for f in ("field.npz", "field.rosy", "field.rawfield", "field.png", "diagnostics.json"):
        assert (out / f).exists(), f
    fd = load_field(out / "field.npz")
    assert np.allclose(np.abs(fd.power), 1)
    assert np.allclose(np.linalg.norm(fd.face_dirs, axis=1), 1)
    assert fd.singular_indices.sum() == pytest.approx(2.0)
    assert len(fd.singular_vertices) == 8  # the smoothest cross field on a sphere: 8 x (+1/4)
    assert np.allclose(read_rosy(out / "field.rosy"), fd.face_dirs, atol=1e-8)
    diag = json.loads((out / "diagnostics.json").read_text())
    assert diag["prior"] == "smooth" and diag["singularities"]["index_sum"] == pytest.approx(2.0)
    assert not [p for p in os.listdir(out) if p.endswith(".tmp")]


def test_field_curvature_with_sharp_edges_writes_sharp_file(tmp_path):
    box = trimesh.creation.box().subdivide().subdivide()
    p = tmp_path / "box.obj"
    box.export(p)
    out = tmp_path / "o"
    assert main(["field", str(p), "-o", str(out), "--prior", "curvature", "--sharp-edges", "35", "--quiet"]) == 0
    lines = (out / "field.sharp").read_text().split()
    assert int(lines[0]) == len(lines) - 1 > 0
    t, f, e = map(int, lines[1].split(","))
    assert t == 1 and 0 <= e < 3  # a box has convex sharp edges only
    fd = load_field(out / "field.npz")
    # crosses of faces on sharp edges follow the box axes
    d = np.abs(fd.face_dirs)
    assert np.mean(np.max(d, axis=1) > 0.999) > 0.95


@pytest.fixture(scope="module")
def box_file(tmp_path_factory):
    box = trimesh.creation.box(extents=(2.0, 1.0, 1.5))
    for _ in range(4):  # 16 mesh edges along every rim
        box = box.subdivide()
    p = tmp_path_factory.mktemp("box") / "box.obj"
    box.export(p)
    return str(p)


def test_field_constrains_box_rims_by_default_and_says_so(box_file, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["field", box_file, "-o", str(out), "--prior", "smooth"]) == 0
    line = "12 sharp chains (192 edges) constrained by default; --sharp-edges 0 turns it off"
    assert line in capsys.readouterr().err
    diag = json.loads((out / "diagnostics.json").read_text())
    assert diag["sharp_features"]["mode"] == "auto" and diag["sharp_features"]["chains"] == 12
    assert diag["sharp_features"]["line"] == line and diag["sharp_edges"] == 192
    fd = load_field(out / "field.npz")
    assert fd.feature_edges.shape == (192, 2)
    # the edges recorded are the box's rims: both ends on two faces of the box
    P = fd.V[fd.feature_edges.ravel()]
    half = np.array([1.0, 0.5, 0.75])
    assert np.all(np.sum(np.isclose(np.abs(P), half, atol=1e-9), axis=1) >= 2)
    assert int((out / "field.sharp").read_text().split()[0]) == 192
    assert line in (out / "diagnostics.json").read_text()


def test_sharp_edges_zero_turns_the_default_off(box_file, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["field", box_file, "-o", str(out), "--prior", "smooth", "--sharp-edges", "0"]) == 0
    assert "constrained by default" not in capsys.readouterr().err
    diag = json.loads((out / "diagnostics.json").read_text())
    assert diag["sharp_features"] == {"mode": "off", "angle": 0.0, "edges": 0} and diag["sharp_edges"] == 0
    assert len(load_field(out / "field.npz").feature_edges) == 0
    assert not (out / "field.sharp").exists()


def test_noisy_sphere_gets_no_default_sharp_edges(tmp_path, capsys):
    s = trimesh.creation.icosphere(3)
    rng = np.random.default_rng(0)
    s.vertices = s.vertices + s.vertex_normals * rng.normal(0, 0.02, (len(s.vertices), 1))
    p = tmp_path / "noisy.obj"
    s.export(p)
    out = tmp_path / "o"
    assert main(["field", str(p), "-o", str(out), "--prior", "smooth"]) == 0
    assert "constrained by default" not in capsys.readouterr().err
    diag = json.loads((out / "diagnostics.json").read_text())
    assert diag["sharp_features"]["sharp_edges_found"] > 50 and diag["sharp_features"]["edges"] == 0
    assert len(load_field(out / "field.npz").feature_edges) == 0
    # the paper's rule, asked for, still pins every edge above the angle
    out2 = tmp_path / "o2"
    assert main(["field", str(p), "-o", str(out2), "--prior", "smooth", "--sharp-edges", "35", "--quiet"]) == 0
    diag = json.loads((out2 / "diagnostics.json").read_text())
    assert diag["sharp_features"]["mode"] == "angle" and diag["sharp_edges"] > 50


@pytest.mark.parametrize("argv,msg,code", [
    (["--prior", "nonsense"], "unknown prior 'nonsense'", 2),
    (["--prior", "wireframe"], "needs --reference", 2),
    (["--prior", "images"], "needs --images", 2),
    ([], "--prior is required", 2),
    (["--prior", "wireframe", "--reference", "r.obj", "--prior-option", "nonexist=3"], "has no option nonexist", 2),
    (["--prior", "wireframe", "--reference", "r.obj", "--prior-option", "novalue"], "takes KEY=VALUE", 2),
    (["--prior", "wireframe", "--reference", "x.obj", "--views", "9"], "--views must be 0..6", 2),
    (["--prior", "curvature", "--curvature-smoothing", "-1"], "--curvature-smoothing must be a finite number >= 0", 2),
])
def test_field_errors_are_one_line(sphere_file, tmp_path, capsys, argv, msg, code):
    assert main(["field", sphere_file, "-o", str(tmp_path / "o")] + argv) == code
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("crosslift: error")]
    assert len(lines) == 1 and msg in lines[0] and "Traceback" not in err


def test_missing_mesh_exit_code_via_console_script(tmp_path):
    r = subprocess.run([sys.executable, "-m", "crosslift", "field", str(tmp_path / "none.obj"), "-o",
                        str(tmp_path / "o"), "--prior", "smooth"], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("crosslift: error: mesh file not found")
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o" / "field.npz").exists()


@pytest.mark.slow
def test_config_file_gives_the_same_as_flags(sphere_file, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('prior = "curvature"\nlambda-c = 0.5\n')
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["field", sphere_file, "-o", str(a), "--config", str(cfg), "--quiet"]) == 0
    assert main(["field", sphere_file, "-o", str(b), "--prior", "curvature", "--lambda-c", "0.5", "--quiet"]) == 0
    assert np.array_equal(load_field(a / "field.npz").power, load_field(b / "field.npz").power)
    bad = tmp_path / "bad.toml"
    bad.write_text("no-such-option = 1\n")
    assert main(["field", sphere_file, "-o", str(a), "--config", str(bad)]) == 2


def test_curvature_smoothing_zero_is_the_per_face_field(tmp_path):
    import trimesh

    from crosslift.field.constraints import curvature_constraints
    from crosslift.field.power_field import PowerFieldSolver, rosy_angle_difference

    # an ellipsoid: anisotropic curvature everywhere but at its four umbilics
    sph = trimesh.creation.icosphere(3)
    sph.vertices = sph.vertices * [2.0, 1.0, 0.6]
    mesh_file = str(tmp_path / "ellipsoid.obj")
    sph.export(mesh_file)
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["field", mesh_file, "-o", str(a), "--prior", "curvature", "--curvature-smoothing", "0",
                 "--quiet"]) == 0
    assert main(["field", mesh_file, "-o", str(b), "--prior", "curvature", "--quiet"]) == 0
    fa, fb = load_field(a / "field.npz"), load_field(b / "field.npz")
    c = curvature_constraints(fa.V, fa.F)
    ref = PowerFieldSolver(fa.V, fa.F).solve(c.faces, c.values, c.weights).field
    assert np.rad2deg(rosy_angle_difference(fa.power, ref)).max() < 1e-6
    # the default smooths: a different field
    assert np.rad2deg(rosy_angle_difference(fa.power, fb.power)).max() > 1e-3


@pytest.mark.slow
def test_field_extra_views_auto_writes_the_coverage(tmp_path, capsys):
    data = os.path.join(os.path.dirname(__file__), "..", "..", "src", "crosslift", "data")
    out = tmp_path / "auto"
    assert main(["field", os.path.join(data, "spot_remeshed.obj"), "-o", str(out), "--prior", "wireframe",
                 "--reference", os.path.join(data, "spot_quadrangulated.obj"), "--resolution", "128",
                 "--extra-views", "auto", "--view-budget", "2"]) == 0
    printed = capsys.readouterr().out
    assert "coverage: " in printed and "without guidance" in printed and "view planning: 2 views added" in printed
    assert (out / "coverage.png").exists()
    diag = json.loads((out / "diagnostics.json").read_text())
    cov = diag["coverage_report"]
    assert cov["no_guidance"] + cov["weak_guidance"] + cov["covered"] == pytest.approx(1.0)
    assert cov["weak_threshold"] == 0.25
    plan = diag["view_plan"]
    assert plan["added"] == 2 and plan["stopped"] == "budget"
    assert plan["weak_area_after"] < plan["weak_area_before"]
    cams = json.loads((out / "cameras.json").read_text())["cameras"]
    assert [c["name"] for c in cams][6:] == ["auto00", "auto01"]


@pytest.mark.parametrize("value", ["-1", "many", "2.5"])
def test_field_extra_views_rejects_bad_values(sphere_file, tmp_path, capsys, value):
    assert main(["field", sphere_file, "-o", str(tmp_path / "x"), "--prior", "smooth", "--extra-views", value]) == 2
    assert "--extra-views takes a count >= 0 or 'auto'" in capsys.readouterr().err
