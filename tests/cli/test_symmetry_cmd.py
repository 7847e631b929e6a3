"""``--symmetry`` on the command line (issue 15): run and quad give mirror-symmetric quads and
say the plane, auto refuses an asymmetric mesh in one line before any stage, bad values and
config keys are refused like every other option."""

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree
from synthetic import mirror_shape

from crosslift.cli import main
from crosslift.field.symmetry import mirrored_power
from crosslift.io.fieldfiles import load_field
from crosslift.io.polymesh import read_polygon_mesh
from crosslift.mesh.symmetry import reflect_points

FAST = ["--prior", "smooth", "--picture-resolution", "32", "--quiet", "--quads", "200"]


def write_obj(path, V, F):
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
                    + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F.tolist()))
    return path


@pytest.fixture(scope="module")
def shapes(tmp_path_factory):
    d = tmp_path_factory.mktemp("sym")
    return (write_obj(d / "sym.obj", *mirror_shape(sub=3, shift=0.3)),
            write_obj(d / "asym.obj", *mirror_shape(sub=2, symmetric=False)))


def error_line(capsys):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("crosslift: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_run_with_symmetry_auto_writes_symmetric_quads_and_field(tmp_path, shapes, capsys):
    out = tmp_path / "o"
    assert main(["run", str(shapes[0]), "-o", str(out), "--symmetry", "auto", *FAST]) == 0
    assert "mirror plane: " in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    sym = metrics["symmetry"]
    assert sym["point"][0] == pytest.approx(0.3, abs=1e-3) and sym["quad_mirror_error"] < 1e-12
    assert sym["plane_edges"] > 8
    assert json.loads((out / "diagnostics.json").read_text())["symmetry"]["label"] == sym["label"]
    V = read_polygon_mesh(str(out / "quads.obj"))[0]
    d, _ = cKDTree(V).query(reflect_points(V, np.array(sym["point"]), np.array(sym["normal"])))
    assert d.max() < 1e-4 * np.linalg.norm(V.max(0) - V.min(0))
    # the field written is the merged one: its mirror image is itself up to the sampling
    assert np.median(asymmetry(load_field(out / "field.npz"), sym)) < np.deg2rad(3)


def test_auto_refuses_an_asymmetric_mesh_before_the_field(tmp_path, shapes, capsys):
    out = tmp_path / "o"
    assert main(["run", str(shapes[1]), "-o", str(out), "--symmetry", "auto", *FAST]) == 2
    line = error_line(capsys)
    assert "no mirror plane fits" in line and "% of the diagonal" in line and "--symmetry x|y|z" in line
    assert not (out / "field.npz").exists()


def asymmetry(fd, sym):
    """Angles (rad, per face) between a field file's crosses and its mirror image's."""
    back = mirrored_power(fd.V, fd.F, fd.power, np.array(sym["point"]), np.array(sym["normal"]), fd.V, fd.F)
    return np.abs(np.angle(back * np.conj(fd.power))) / 4


def test_field_command_writes_the_merged_field(tmp_path, shapes, capsys):
    out = tmp_path / "f"
    assert main(["field", str(shapes[0]), "-o", str(out), "--prior", "curvature", "--symmetry", "x"]) == 0
    assert "mirror plane: x" in capsys.readouterr().out
    sym = json.loads((out / "diagnostics.json").read_text())["symmetry"]
    merged = asymmetry(load_field(out / "field.npz"), sym)
    assert np.median(merged) < np.deg2rad(3)
    # without --symmetry the curvature field of the asymmetric triangulation is further from its mirror image
    plain = tmp_path / "p"
    assert main(["field", str(shapes[0]), "-o", str(plain), "--prior", "curvature", "--quiet"]) == 0
    assert asymmetry(load_field(plain / "field.npz"), sym).mean() > merged.mean()


def test_quad_command_says_the_plane(tmp_path, shapes, capsys):
    field = tmp_path / "f"
    assert main(["field", str(shapes[0]), "-o", str(field), "--prior", "smooth", "--quiet"]) == 0
    capsys.readouterr()
    rc = main(["quad", str(shapes[0]), "--field", str(field / "field.npz"), "-o", str(tmp_path / "q.obj"),
               "--symmetry", "x", "--quads", "200", "--no-pictures", "--quiet"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "symmetry         x: " in text and "quad edges on the plane" in text and "manifold         yes" in text


@pytest.mark.parametrize("args, words", [
    (["--symmetry", "w"], "invalid choice: 'w'"),
    (["--symmetry-tolerance", "0.02"], "--symmetry-tolerance needs --symmetry"),
    (["--symmetry", "auto", "--symmetry-tolerance", "2"], "--symmetry-tolerance"),
    (["--symmetry", "auto", "--symmetry-tolerance", "0"], "--symmetry-tolerance"),
])
def test_bad_values_are_one_line(tmp_path, shapes, capsys, args, words):
    try:
        rc = main(["run", str(shapes[0]), "-o", str(tmp_path / "o"), *FAST, *args])
    except SystemExit as exc:  # argparse's own refusal (a choice it does not know)
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_config_file_keys(tmp_path, shapes, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('prior = "smooth"\nsymmetry = "auto"\nsymmetry-tolerance = 0.001\n')
    out = tmp_path / "o"
    # the asymmetric mesh misses a 0.1 % tolerance, as said in the config
    assert main(["run", str(shapes[1]), "-o", str(out), "--config", str(cfg), "--quiet"]) == 2
    assert "tolerance 0.1 %" in error_line(capsys)
    cfg.write_text('prior = "smooth"\nsymmetry = "v"\n')
    assert main(["run", str(shapes[0]), "-o", str(out), "--config", str(cfg), "--quiet"]) == 2
    assert "'symmetry' in config file" in error_line(capsys)
