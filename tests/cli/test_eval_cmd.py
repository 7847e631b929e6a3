"""``crosslift eval``: last-line format, --json round trip, one-line errors with exit codes."""

import json
import re

import numpy as np
import pytest

from crosslift.cli import main
from crosslift.core.topology import triangulate_polygons
from crosslift.evaluate.quality import quad_metrics
from crosslift.io.polymesh import write_polygon_obj


def _grid(n):
    x, y = np.meshgrid(np.arange(n + 1.0), np.arange(n + 1.0))
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    return V, np.stack([a, a + 1, a + n + 2, a + n + 1], 1)


@pytest.fixture
def quad_files(tmp_path):
    V, Q = _grid(4)
    V[6] += [0.3, 0.1, 0.2]  # one interior vertex moved: SJ below 1 somewhere
    qpath = tmp_path / "quads.obj"
    write_polygon_obj(qpath, V, Q)
    Vi, Qi = _grid(4)
    T, _ = triangulate_polygons(Qi)
    ipath = tmp_path / "input.obj"
    write_polygon_obj(ipath, Vi, T)
    return V, Q, Vi, T, qpath, ipath


def test_plain_output_last_line(quad_files, capsys):
    V, Q, _, _, qpath, _ = quad_files
    assert main(["eval", str(qpath)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    mt = re.fullmatch(r"sj_mean=(\S+) iv_pct=(\S+)", lines[-1])
    assert mt, lines[-1]
    ref = quad_metrics(V, Q)
    assert float(mt.group(1)) == pytest.approx(ref.sj_mean, abs=1e-6)
    assert float(mt.group(2)) == pytest.approx(ref.iv_pct, abs=1e-6)
    assert ref.sj_mean < 1
    assert len(lines) > 3  # a table above the last line
    # the moved vertex makes its four quads' areas differ: the size measures are printed
    area = next(line for line in lines if line.startswith("quad area"))
    assert f"CV {ref.area_cv:.3f}" in area and ref.area_cv > 0


def test_json_round_trip_with_input(quad_files, capsys):
    V, Q, Vi, T, qpath, ipath = quad_files
    assert main(["eval", str(qpath), "--input", str(ipath), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    ref = quad_metrics(V, Q, Vi, T)
    for key, val in ref.to_dict().items():
        assert d[key] == pytest.approx(val, abs=1e-12) if isinstance(val, float) else d[key] == val
    assert d["dist_max"] == pytest.approx(0.2 / np.sqrt(32))
    assert d["pure_quad"] is True and d["faces"] == 16
    assert d["area_cv"] > 0 and d["area_p99_p1"] > 1 and d["irregular"] == ref.irregular


def test_triangle_file_reports_non_quad_share(quad_files, capsys):
    *_, ipath = quad_files
    assert main(["eval", str(ipath)]) == 0
    out = capsys.readouterr().out
    assert "non-quad share       100.00 %" in out
    assert re.fullmatch(r"sj_mean=\S+ iv_pct=\S+", out.strip().splitlines()[-1])


def test_errors_are_one_line_with_exit_code(tmp_path, capsys):
    assert main(["eval", str(tmp_path / "nope.obj")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("crosslift: error:") and "not found" in err and len(err.splitlines()) == 1
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n")
    assert main(["eval", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot read OBJ" in err and len(err.splitlines()) == 1
    good = tmp_path / "good.obj"
    good.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    assert main(["eval", str(good), "--input", str(tmp_path / "missing.obj")]) == 2
    assert "not found" in capsys.readouterr().err
