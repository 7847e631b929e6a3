"""``crosslift quad``: files, report, exit codes."""

import numpy as np
import pytest
from quad.helpers import icosphere

from crosslift.cli import main
from crosslift.core.geometry import field_directions
from crosslift.field.power_field import smoothest_field
from crosslift.io.fieldfiles import FieldData, save_field
from crosslift.io.polymesh import read_polygon_mesh
from crosslift.mesh.load import load_mesh


def write_sphere(tmp_path):
    V, F = icosphere(3)
    path = tmp_path / "sphere.obj"
    with open(path, "w") as fh:
        fh.writelines(f"v {x} {y} {z}\n" for x, y, z in V)
        fh.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)
    mesh = load_mesh(str(path))
    r = smoothest_field(mesh.V, mesh.F)
    fpath = tmp_path / "field.npz"
    save_field(fpath, FieldData(mesh.V, mesh.F, field_directions(mesh.V, mesh.F, r.field), r.field,
                                np.zeros(0, np.int64), np.zeros(0)))
    return path, fpath, mesh


@pytest.mark.slow
def test_quad_command_writes_quads_and_pictures(tmp_path, capsys):
    mesh_path, field_path, mesh = write_sphere(tmp_path)
    out = tmp_path / "out" / "quads.obj"
    rc = main(["quad", str(mesh_path), "--field", str(field_path), "-o", str(out), "--quads", "300",
               "--quiet"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "pure quad        yes" in text and "manifold         yes" in text
    V, faces = read_polygon_mesh(str(out))[:2]
    faces = np.asarray(faces)
    assert faces.shape[1] == 4 and 200 < len(faces) < 450
    # vertices on the input sphere
    assert np.all(np.abs(np.linalg.norm(V, axis=1) - 1) < 0.02)
    assert (tmp_path / "out" / "quads_sj.png").stat().st_size > 0
    assert (tmp_path / "out" / "quads_param.png").stat().st_size > 0


def test_quad_command_errors(tmp_path, capsys):
    mesh_path, field_path, mesh = write_sphere(tmp_path)
    other = tmp_path / "other.npz"
    r = np.ones(10, complex)
    save_field(other, FieldData(mesh.V[:12], mesh.F[:10], np.tile([1.0, 0, 0], (10, 1)), r,
                                np.zeros(0, np.int64), np.zeros(0)))
    out = tmp_path / "q.obj"
    assert main(["quad", str(mesh_path), "--field", str(other), "-o", str(out)]) == 2
    assert "compute the field on this mesh" in capsys.readouterr().err
    assert main(["quad", str(mesh_path), "--field", str(tmp_path / "missing.npz"), "-o", str(out)]) == 2
    assert main(["quad", str(mesh_path), "--field", str(field_path), "-o", str(out), "--scale", "-2"]) == 2
    rc = main(["quad", str(mesh_path), "--field", str(field_path), "-o", str(out), "--time-limit", "1e-6",
               "--quiet"])
    assert rc == 5
    assert "time limit" in capsys.readouterr().err
    assert not out.exists()


def test_broken_result_is_not_written_as_the_output(tmp_path, capsys, monkeypatch):
    import crosslift.pipeline.mapping as qe

    mesh_path, field_path, mesh = write_sphere(tmp_path)
    real = qe.extract_quads

    def broken(param, **kw):
        q = real(param, **kw)
        q.Q = np.concatenate([q.Q, q.Q[:1]])  # a duplicated quad: non-manifold
        q.is_manifold = False
        q.diagnostics["nonmanifold_edges"] = 4
        return q

    monkeypatch.setattr(qe, "extract_quads", broken)
    # --quads maps and extracts through the count calibration
    monkeypatch.setattr("crosslift.quad.count.extract_quads", broken)
    out = tmp_path / "q.obj"
    rc = main(["quad", str(mesh_path), "--field", str(field_path), "-o", str(out), "--quads", "200",
               "--quiet", "--no-pictures"])
    cap = capsys.readouterr()
    assert rc == 4
    assert "manifold         no" in cap.out and "not manifold" in cap.err
    assert not out.exists() and (tmp_path / "q_broken.obj").exists()


@pytest.mark.slow
def test_no_curl_reduction_reaches_the_parameterization(tmp_path, capsys, monkeypatch):
    import crosslift.pipeline.mapping as pm

    mesh_path, field_path, mesh = write_sphere(tmp_path)
    seen = []
    real = pm.parameterize

    def spy(*a, **kw):
        seen.append(kw.get("curl_reduction", True))
        return real(*a, **kw)

    monkeypatch.setattr(pm, "parameterize", spy)
    monkeypatch.setattr("crosslift.quad.count.parameterize", spy)  # --quads: the count calibration
    for flag, expect in (([], True), (["--no-curl-reduction"], False)):
        out = tmp_path / f"q{len(seen)}.obj"
        rc = main(["quad", str(mesh_path), "--field", str(field_path), "-o", str(out), "--quads", "200",
                   "--quiet", "--no-pictures", *flag])
        assert rc == 0, capsys.readouterr()
        assert seen[-1] is expect
    # without the rescaling every face keeps the unit cross
    p = real(mesh.V, mesh.F, np.load(field_path)["power"], target_quads=200, curl_reduction=False)
    assert p.diagnostics["scale_range"] == (1.0, 1.0)


def test_quad_command_density_options(tmp_path, capsys):
    mesh_path, field_path, mesh = write_sphere(tmp_path)
    dens = tmp_path / "d.npy"
    np.save(dens, np.where(mesh.V[:, 2] > 0, 4.0, 1.0))
    out = tmp_path / "q.obj"
    rc = main(["quad", str(mesh_path), "--field", str(field_path), "-o", str(out), "--quads", "200",
               "--density", str(dens), "--adaptive", "0.5", "--quiet", "--no-pictures"])
    text = capsys.readouterr().out
    assert rc == 0, text
    line = next(x for x in text.splitlines() if x.startswith("quads asked"))
    got = int(next(x for x in text.splitlines() if x.startswith("quads ")).split()[1])
    assert "200" in line and abs(got - 200) <= 10
    Vq, faces = read_polygon_mesh(str(out))[:2]
    P = np.asarray(Vq)[np.asarray(faces)]
    area = 0.5 * np.linalg.norm(np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1]), axis=1)
    c = P.mean(1)
    assert area[c[:, 2] < -0.2].mean() > 2.5 * area[c[:, 2] > 0.2].mean()


def test_quad_command_density_errors(tmp_path, capsys):
    mesh_path, field_path, mesh = write_sphere(tmp_path)
    out = tmp_path / "q.obj"
    base = ["quad", str(mesh_path), "--field", str(field_path), "-o", str(out), "--quiet"]
    assert main(base + ["--adaptive", "1.5"]) == 2
    assert "--adaptive must be" in capsys.readouterr().err
    assert main(base + ["--density", str(tmp_path / "none.npy")]) == 2
    assert "density file not found" in capsys.readouterr().err
    assert main(base + ["--density", "vertex-colors"]) == 2
    assert "no vertex colours" in capsys.readouterr().err
    np.save(tmp_path / "short.npy", np.ones(5))
    assert main(base + ["--density", str(tmp_path / "short.npy")]) == 2
    assert "one value per vertex" in capsys.readouterr().err
    assert main(base + ["--count-reruns", "-1"]) == 2
    assert not out.exists()
