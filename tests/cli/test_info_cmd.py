"""`crosslift info`: the report, and a one-line message with a non-zero exit on bad input."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from crosslift.cli import main


def _obj(path, V, F):
    with open(path, "w") as fh:
        fh.writelines(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in np.asarray(V, float))
        fh.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)
    return str(path)


def _moebius(n=20):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t), np.zeros(n)], 1)
    off = np.stack([np.cos(t / 2) * np.cos(t), np.cos(t / 2) * np.sin(t), np.sin(t / 2)], 1) * 0.3
    V = np.concatenate([ring - off, ring + off])
    F = []
    for i in range(n):
        j = (i + 1) % n
        c, d = (j, n + j) if j else (n + j, j)
        F += [[i, c, d], [i, d, n + i]]
    return V, F


def test_info_report(shared_meshes, capsys):
    assert main(["info", os.path.join(shared_meshes, "fertility.off")]) == 0
    out = capsys.readouterr().out
    assert "faces           9000" in out and "genus           4" in out
    assert "repairs         none" in out and "closed          yes" in out


def test_info_json_and_repairs(tmp_path, capsys):
    tm = trimesh.creation.icosphere(1)
    p = tmp_path / "s.stl"
    tm.export(p)
    assert main(["info", str(p), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["n_faces"] == 80 and rep["genus"] == 0 and rep["n_components"] == 1
    assert any("merged" in r for r in rep["repairs"])


def _bad_inputs(tmp):
    V3 = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    cases = {
        "missing file": (str(tmp / "nope.obj"), "mesh file not found"),
        "unsupported extension": (str(tmp / "m.blend"), "unsupported mesh format '.blend'"),
        "empty file": (str(tmp / "empty.obj"), "is empty"),
        "NaN coordinates": (_obj(tmp / "nan.obj", [[0, 0, 0], [1, 0, 0], [float("nan"), 1, 0]], [[0, 1, 2]]),
                            "NaN or infinite"),
        "out-of-range index": (_obj(tmp / "oor.obj", V3, [[0, 1, 5]]), "index out of range"),
        "non-manifold edge": (_obj(tmp / "nm.obj", V3 + [[0, -1, 0], [0, 0, 1]],
                                   [[0, 1, 2], [1, 0, 3], [0, 1, 4]]), "non-manifold edges"),
        "Moebius strip": (_obj(tmp / "moebius.obj", *_moebius()), "not orientable"),
        "corrupt binary": (str(tmp / "corrupt.ply"), "cannot read mesh"),
    }
    (tmp / "m.blend").write_text("x")
    (tmp / "empty.obj").write_text("")
    (tmp / "corrupt.ply").write_bytes(b"\x00\xff" * 500)
    return cases


@pytest.mark.parametrize("case", ["missing file", "unsupported extension", "empty file", "NaN coordinates",
                                  "out-of-range index", "non-manifold edge", "Moebius strip", "corrupt binary"])
def test_info_bad_input_one_line_nonzero_exit(case, tmp_path, capsys):
    path, msg = _bad_inputs(tmp_path)[case]
    code = main(["info", path])
    err = capsys.readouterr().err
    assert code == 2  # InputError
    assert err.startswith("crosslift: error: ") and msg in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_info_console_script_exit_code(tmp_path):
    # the real process: exit status and a single stderr line, no traceback
    p = tmp_path / "empty.off"
    p.write_text("")
    r = subprocess.run([sys.executable, "-m", "crosslift", "info", str(p)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().count("\n") == 0 and "is empty" in r.stderr
