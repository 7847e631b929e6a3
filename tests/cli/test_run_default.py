"""`crosslift run MESH` with nothing else: the geometry prior, MESH_STEM_crosslift/ beside the
mesh, a summary naming the quads and the report (issue 19)."""

import os

import pytest
import trimesh

from crosslift.cli import build_parser, main


@pytest.mark.slow
def test_run_with_no_flags_writes_beside_the_mesh_and_names_the_files(tmp_path, capsys):
    mesh = tmp_path / "ball.obj"
    trimesh.creation.icosphere(3).export(mesh)
    assert main(["run", str(mesh)]) == 0
    out = tmp_path / "ball_crosslift"
    quads, report = out / "quads.obj", out / "report.html"
    assert quads.is_file() and quads.stat().st_size > 0 and report.is_file()
    assert "geometry" in (out / "config.toml").read_text()
    printed = capsys.readouterr().out
    assert f"quads: {quads}" in printed and f"report: {report}" in printed


def test_run_defaults_and_every_prior_value_kept():
    p = build_parser()
    args = p.parse_args(["run", "m.obj"])
    assert args.prior == "geometry" and args.out is None
    for name in ("smooth", "curvature", "wireframe", "images", "texture", "flux", "sd", "gemini", "openai"):
        assert p.parse_args(["run", "m.obj", "--prior", name]).prior == name


def test_run_with_a_missing_mesh_makes_no_folder(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nothing.obj")]) == 2
    assert "crosslift: error: mesh file not found" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "nothing_crosslift")


def test_python_api_defaults_to_the_geometry_prior():
    import crosslift

    s = trimesh.creation.icosphere(2)
    res = crosslift.run(crosslift.Mesh(V=s.vertices, F=s.faces), quad=False)
    assert res.field.diagnostics["prior"] == "geometry"
    assert res.field.diagnostics["singularities"]["index_sum"] == 2.0
