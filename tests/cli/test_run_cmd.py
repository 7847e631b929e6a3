"""End-to-end: crosslift run with the wireframe prior on a small sphere (issue 7)."""

import json
import os

import numpy as np
import pytest
import trimesh
from synthetic import cube_sphere_quads

from crosslift.cli import main
from crosslift.io.atomic import atomic_write
from crosslift.io.fieldfiles import load_field
from crosslift.io.polymesh import read_polygon_mesh, write_polygon_obj
from crosslift.views.cameras import load_cameras

RES = "128"


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    mesh = d / "sphere.obj"
    trimesh.creation.icosphere(3).export(mesh)  # its edges do not follow the reference quads
    V, Q = cube_sphere_quads(6)
    ref = d / "ref.obj"
    write_polygon_obj(str(ref), V, Q)
    out = d / "out"
    argv = ["run", str(mesh), "-o", str(out), "--prior", "wireframe", "--reference", str(ref),
            "--resolution", RES, "--quads", "300"]
    code = main(argv)
    return dict(dir=d, mesh=str(mesh), ref=str(ref), out=out, argv=argv, code=code)


def test_every_promised_file_exists_and_loads(case):
    out = case["out"]
    assert case["code"] == 0
    cams = load_cameras(out / "cameras.json")
    assert [c.name for c in cams] == ["left", "right", "front", "back", "top", "bottom"]
    for c in cams:
        for kind in ("depth", "normal", "render", "guidance", "directions", "field"):
            assert (out / "views" / f"{c.name}_{kind}.png").exists(), (c.name, kind)
    fd = load_field(out / "field.npz")
    assert np.allclose(np.abs(fd.power), 1) and fd.singular_indices.sum() == pytest.approx(2.0)
    Vq, faces = read_polygon_mesh(str(out / "quads.obj"))
    assert len(faces) > 100 and all(len(f) == 4 for f in faces)
    for f in ("field.rosy", "field.rawfield", "field.png", "quads.png", "quads_sj.png", "quads_area.png",
              "metrics.json", "diagnostics.json", "config.toml", "report.html", "coverage.png"):
        assert (out / f).stat().st_size > 0, f
    diag = json.loads((out / "diagnostics.json").read_text())
    assert len(diag["views"]) == 6 and all(v["constraints"] > 0 for v in diag["views"])
    assert "timings" in diag


def test_report_contains_its_images(case):
    html = (case["out"] / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 6 * 3 + 3
    assert "sj_mean" in html and "Timings" in html and "Parameters" in html
    # the coverage report: the picture and the shares in words
    assert "Coverage: best view weight" in html and "gets no guidance" in html
    diag = json.loads((case["out"] / "diagnostics.json").read_text())
    cov = diag["coverage_report"]
    # a sphere: the 6 views reach every face, a few (towards the cube corners) only at w < 0.25
    assert cov["no_guidance"] == 0 and 0.8 < cov["covered"] < 1


def test_metrics_match_eval(case, capsys):
    out = case["out"]
    capsys.readouterr()
    assert main(["eval", str(out / "quads.obj"), "--input", case["mesh"], "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    met = json.loads((out / "metrics.json").read_text())
    for k in ("faces", "quads", "iv_pct"):
        assert ev[k] == met[k], k
    # quads.obj stores 9 significant digits
    assert ev["sj_mean"] == pytest.approx(met["sj_mean"], abs=1e-7)
    assert ev["dist_max"] == pytest.approx(met["dist_max"], abs=1e-8)
    assert met["pure_quad"] and met["manifold"] and met["sj_min"] > 0


@pytest.mark.slow
def test_second_run_reuses_renders_and_gives_the_same_field(case, capsys):
    before = load_field(case["out"] / "field.npz").power
    capsys.readouterr()
    assert main(case["argv"]) == 0
    err = capsys.readouterr().err
    assert "reusing the renders" in err
    assert np.array_equal(load_field(case["out"] / "field.npz").power, before)


@pytest.mark.slow
def test_config_file_gives_the_same_result_as_flags(case, tmp_path):
    cfg = case["out"] / "config.toml"
    out2 = tmp_path / "again"
    assert main(["run", case["mesh"], "-o", str(out2), "--config", str(cfg), "--quiet"]) == 0
    a = load_field(case["out"] / "field.npz").power
    b = load_field(out2 / "field.npz").power
    assert np.array_equal(a, b)
    assert (out2 / "quads.obj").read_bytes() == (case["out"] / "quads.obj").read_bytes()


def _one_error_line(capsys):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("crosslift: error")]
    assert len(lines) == 1 and "Traceback" not in err
    return lines[0]


def test_bad_mesh_fails_cleanly(tmp_path, capsys, case):
    bad = tmp_path / "nan.obj"
    bad.write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    out = tmp_path / "o"
    assert main(["run", str(bad), "-o", str(out), "--prior", "wireframe", "--reference", case["ref"]]) == 2
    assert "NaN" in _one_error_line(capsys)
    assert not (out / "field.npz").exists()


def test_bad_images_folder(tmp_path, capsys, case):
    d = tmp_path / "imgs"
    d.mkdir()
    (d / "front_guidance.png").write_bytes(b"not a png")
    assert main(["run", case["mesh"], "-o", str(tmp_path / "o"), "--prior", "images", "--images", str(d),
                 "--resolution", RES]) == 2
    line = _one_error_line(capsys)
    assert "guidance" in line


def test_time_limit_keeps_the_field_and_says_where(tmp_path, capsys, case):
    out = tmp_path / "o"
    code = main(["run", case["mesh"], "-o", str(out), "--prior", "smooth", "--time-limit", "0.000001"])
    assert code == 5
    line = _one_error_line(capsys)
    assert "time" in line.lower()
    assert load_field(out / "field.npz").F.shape[1] == 3
    assert "quad stage failed" in (out / "report.html").read_text()


def test_interrupt_leaves_no_partial_file(tmp_path):
    target = tmp_path / "x.txt"
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(target) as fh:
            fh.write("half")
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []


def test_field_follows_the_reference_layout(case):
    """The whole chain on the wireframe of a known quad layout recovers that layout."""
    from crosslift.evaluate.alignment import (
        alignment_errors,
        reference_power_field,
        summarize_alignment,
    )

    fd = load_field(case["out"] / "field.npz")
    Vq, faces = read_polygon_mesh(case["ref"])
    ref = reference_power_field(fd.V, fd.F, Vq, faces)
    s = summarize_alignment(fd.V, fd.F, alignment_errors(fd.power, ref))
    assert s.mean < 5.0 and s.p90 < 10.0, s


def test_extra_views_are_used(case, tmp_path):
    out = tmp_path / "x"
    assert main(["field", case["mesh"], "-o", str(out), "--prior", "wireframe", "--reference", case["ref"],
                 "--resolution", "96", "--views", "front,back", "--extra-views", "3", "--quiet"]) == 0
    diag = json.loads((out / "diagnostics.json").read_text())
    assert [v["view"] for v in diag["views"]] == ["front", "back", "fib00", "fib01", "fib02"]
    assert all(v["constraints"] > 0 for v in diag["views"])


def rim_crossings(Vq, Q):
    """Quads of a barber pole (radius 1, caps at z = +-2) with a corner on a cap off the rim and
    one on the side: 0 when the rims are quad edges, a sawtooth otherwise."""
    Vq, Q = np.asarray(Vq), np.asarray(Q)
    z, r = np.abs(Vq[:, 2]), np.hypot(Vq[:, 0], Vq[:, 1])
    cap = (np.abs(z - 2) < 1e-6) & (r < 0.998)  # 0.998: below the chords of the rim polygon
    side = np.abs(z - 2) > 1e-6
    return int(np.sum(cap[Q].any(1) & side[Q].any(1)))


def rim_length_on_quad_edges(Vq, Q):
    Vq, Q = np.asarray(Vq), np.asarray(Q)
    rim = (np.abs(np.abs(Vq[:, 2]) - 2) < 1e-6) & (np.hypot(Vq[:, 0], Vq[:, 1]) > 0.998)
    e = np.unique(np.sort(np.stack([Q, np.roll(Q, -1, 1)], -1).reshape(-1, 2), 1), axis=0)
    e = e[rim[e].all(1)]
    return float(np.linalg.norm(Vq[e[:, 0]] - Vq[e[:, 1]], axis=1).sum())


@pytest.mark.slow
def test_barber_pole_rims_are_quad_edges_by_default(tmp_path, capsys):
    from crosslift.examples import barber_pole, write_textured_obj

    pole = write_textured_obj(str(tmp_path / "pole.obj"), *barber_pole())
    out = tmp_path / "out"
    assert main(["run", pole, "-o", str(out), "--prior", "geometry", "--picture-resolution", "64"]) == 0
    assert "2 sharp chains (128 edges) constrained by default" in capsys.readouterr().err
    Vq, faces = read_polygon_mesh(str(out / "quads.obj"))
    Q = np.asarray(faces)
    assert rim_crossings(Vq, Q) == 0
    # both rims (64-gons of radius 1) run along quad edges all the way round
    assert rim_length_on_quad_edges(Vq, Q) == pytest.approx(2 * 2 * np.pi, rel=0.01)
    # --sharp-edges 0: the old sawtooth
    off = tmp_path / "off"
    assert main(["run", pole, "-o", str(off), "--prior", "geometry", "--picture-resolution", "64",
                 "--sharp-edges", "0", "--quiet"]) == 0
    Vq, faces = read_polygon_mesh(str(off / "quads.obj"))
    assert rim_crossings(Vq, np.asarray(faces)) > 20


@pytest.mark.slow
def test_demo_runs_both_examples(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path), "--resolution", "160", "--quiet"]) == 0
    out = capsys.readouterr().out
    for name in ("spot", "barber_pole"):
        assert (tmp_path / name / "report.html").exists()
        assert f"{name}: pure quad, manifold" in out
    # the barber pole keeps its cap rims sharp (the texture prior, sharp features by default)
    Vq, faces = read_polygon_mesh(str(tmp_path / "barber_pole" / "quads.obj"))
    assert rim_crossings(Vq, np.asarray(faces)) == 0


def test_run_density_options_reach_diagnostics_and_config(tmp_path, capsys):
    mesh = tmp_path / "sphere.obj"
    trimesh.creation.icosphere(3).export(mesh)
    out = tmp_path / "dens"
    rc = main(["run", str(mesh), "-o", str(out), "--quads", "200", "--adaptive", "1", "--density", "vertex-colors",
               "--picture-resolution", "64", "--quiet"])
    assert rc == 2 and "no vertex colours" in capsys.readouterr().err  # refused before any stage
    rc = main(["run", str(mesh), "-o", str(out), "--quads", "200", "--adaptive", "1",
               "--picture-resolution", "64", "--quiet", "--overwrite"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "200 asked" in text
    diag = json.loads((out / "diagnostics.json").read_text())
    assert diag["quad_count"]["asked"] == 200 and abs(diag["quad_count"]["error"]) <= 0.05
    assert diag["quad_density"]["adaptive"] == 1.0 and diag["quad_density"]["painted"] is None
    assert "adaptive = 1.0" in (out / "config.toml").read_text()
    cfg = tmp_path / "bad.toml"
    cfg.write_text("adaptive = 1.5\n")
    assert main(["run", str(mesh), "-o", str(tmp_path / "bad"), "--config", str(cfg), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "'adaptive' in config file" in err and "<= 1" in err


def test_no_pictures_writes_the_meshes_and_metrics_and_says_so(tmp_path, capsys):
    mesh = tmp_path / "sphere.obj"
    trimesh.creation.icosphere(3).export(mesh)
    out = tmp_path / "plain"
    rc = main(["run", str(mesh), "-o", str(out), "--quads", "200", "--no-pictures", "--quiet"])
    text = capsys.readouterr().out
    assert rc == 0, text
    written = {p.name for p in out.iterdir()}
    assert {"quads.obj", "metrics.json", "field.npz", "field.rosy", "diagnostics.json", "report.html"} <= written
    assert not [n for n in written if n.endswith(".png")]
    Vq, faces = read_polygon_mesh(str(out / "quads.obj"))
    assert len(faces) > 100 and all(len(f) == 4 for f in faces)
    assert "pictures skipped" in (out / "report.html").read_text()
    assert "pictures skipped" in text
    assert "no-pictures = true" in (out / "config.toml").read_text()  # a config key too
