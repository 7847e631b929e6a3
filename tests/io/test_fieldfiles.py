"""Field files: field.npz round trip, QuadWild .rosy/.sharp, Directional .rawfield, atomic writes."""

import os

import numpy as np
import pytest
import trimesh

from crosslift.core.geometry import face_normals, field_directions
from crosslift.errors import InputError
from crosslift.field.power_field import smoothest_field
from crosslift.field.singularities import vertex_indices
from crosslift.io.atomic import atomic_write
from crosslift.io.fieldfiles import (
    FieldData,
    load_field,
    read_rawfield,
    read_rosy,
    save_field,
    write_rawfield,
    write_rosy,
    write_sharp,
)


@pytest.fixture(scope="module")
def field():
    tm = trimesh.creation.icosphere(2)
    V, F = tm.vertices, tm.faces
    r = smoothest_field(V, F)
    idx = vertex_indices(V, F, r.field)
    sv = np.flatnonzero(idx)
    return FieldData(V, F, field_directions(V, F, r.field), r.field, sv, idx[sv], 4,
                     np.arange(len(F))[::-1].copy())


def test_npz_round_trip_is_exact(field, tmp_path):
    p = tmp_path / "field.npz"
    save_field(p, field)
    back = load_field(p)
    for k in ("V", "F", "face_dirs", "power", "singular_vertices", "singular_indices", "face_map"):
        a, b = getattr(field, k), getattr(back, k)
        assert np.array_equal(a, b) and b.dtype == np.asarray(a).dtype, k
    assert back.n == 4 and back.F.dtype == np.int64 and back.V.dtype == np.float64
    assert back.singular_indices.sum() == pytest.approx(2.0)
    assert os.listdir(tmp_path) == ["field.npz"]  # no temporary file left


def test_npz_without_power_recomputes_it(field, tmp_path):
    p = tmp_path / "old.npz"
    np.savez(p, V=field.V, F=field.F, face_dirs=field.face_dirs)
    back = load_field(p)
    assert np.allclose(back.power, field.power) and back.n == 4 and back.face_map is None
    assert len(back.singular_vertices) == 0


def test_rosy_format(field, tmp_path):
    p = tmp_path / "f.rosy"
    write_rosy(p, field.face_dirs)
    lines = p.read_text().splitlines()
    assert lines[0] == str(len(field.F)) and lines[1] == "4"
    assert len(lines) == 2 + len(field.F) and all(len(ln.split()) == 3 for ln in lines[2:])
    assert np.allclose(read_rosy(p), field.face_dirs, atol=1e-8)


def test_rawfield_format(field, tmp_path):
    p = tmp_path / "f.rawfield"
    n = face_normals(field.V, field.F)
    write_rawfield(p, field.face_dirs, n)
    assert p.read_text().splitlines()[0] == f"4 {len(field.F)}"
    N, rows = read_rawfield(p)
    u = field.face_dirs
    v = np.cross(n, u)
    assert N == 4 and rows.shape == (len(field.F), 12)
    # u, v, -u, -v: counter-clockwise about the normal
    assert np.allclose(rows, np.concatenate([u, v, -u, -v], 1), atol=1e-8)


def test_sharp_format(tmp_path):
    p = tmp_path / "f.sharp"
    write_sharp(p, [(1, 4, 0), (0, 7, 2)])
    assert p.read_text() == "2\n1,4,0\n0,7,2\n"


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    p = tmp_path / "out.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(p) as fh:
            fh.write("half")
            raise RuntimeError("boom")
    assert p.read_text() == "old" and os.listdir(tmp_path) == ["out.txt"]
    with atomic_write(tmp_path / "sub" / "new.bin", "wb") as fh:
        fh.write(b"x")
    assert (tmp_path / "sub" / "new.bin").read_bytes() == b"x"


def test_feature_edges_round_trip_and_are_absent_in_older_files(field, tmp_path):
    from dataclasses import replace

    pairs = np.asarray(field.F[:5, :2], np.int64)
    p = tmp_path / "field.npz"
    save_field(p, replace(field, feature_edges=pairs))
    back = load_field(p)
    assert np.array_equal(back.feature_edges, pairs) and back.feature_edges.dtype == np.int64
    save_field(p, field)  # a field without them (as files before sharp features by default)
    assert load_field(p).feature_edges is None
    bad = tmp_path / "bad_features.npz"
    np.savez(bad, V=field.V, F=field.F, face_dirs=field.face_dirs, feature_edges=np.array([[0, len(field.V)]]))
    with pytest.raises(InputError, match="feature_edges"):
        load_field(bad)


def test_load_field_errors(field, tmp_path):
    with pytest.raises(InputError, match="field file not found"):
        load_field(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file at all")
    with pytest.raises(InputError, match="cannot read field file"):
        load_field(bad)
    nokeys = tmp_path / "nokeys.npz"
    np.savez(nokeys, V=field.V)
    with pytest.raises(InputError, match="lacks F, face_dirs"):
        load_field(nokeys)
    incons = tmp_path / "incons.npz"
    np.savez(incons, V=field.V, F=field.F, face_dirs=field.face_dirs[:-1])
    with pytest.raises(InputError, match="inconsistent"):
        load_field(incons)


def test_read_rosy_errors(tmp_path):
    p = tmp_path / "short.rosy"
    p.write_text("3\n4\n1 0 0\n0 1 0\n")
    with pytest.raises(InputError, match="expected 3 directions"):
        read_rosy(p)
    p.write_text("x\n")
    with pytest.raises(InputError, match="cannot read"):
        read_rosy(p)
