"""io.off: the one OFF reader (input meshes and polygon meshes)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import trimesh

from crosslift.errors import InputError, MeshError
from crosslift.io.off import parse_off, read_off
from crosslift.io.polymesh import read_polygon_mesh
from crosslift.mesh.load import load_mesh


@pytest.mark.parametrize("name", ["bunny", "3holes"])
def test_shared_off_reads_like_trimesh(shared_meshes, name):
    path = os.path.join(shared_meshes, f"{name}.off")
    d = read_off(path)
    tm = trimesh.load(path, process=False)
    assert np.allclose(d.V, tm.vertices) and np.array_equal(d.corners.reshape(-1, 3), tm.faces)
    assert np.all(d.sizes == 3)


def test_comments_colours_counts_on_the_header_and_polygons():
    text = (b"COFF 5 3 0 # header with counts\n# a comment line\n\n"
            b"0 0 0 1 0 0 1\n1 0 0 1 0 0 1\n1 1 0 1 0 0 1 # a trailing comment\n0 1 0 1 0 0 1\n"
            b"0.5 0.5 1 0 1 0 1\n4 0 1 2 3 255 0 0\n3 0 1 4\n3 1 2 4 0.5 0.5 0.5\n")
    d = parse_off(text)
    assert d.V.shape == (5, 3) and np.allclose(d.V[4], [0.5, 0.5, 1])
    assert d.sizes.tolist() == [4, 3, 3]
    assert d.corners.tolist() == [0, 1, 2, 3, 0, 1, 4, 1, 2, 4]


def test_polygon_and_triangle_readers_agree(tmp_path):
    p = tmp_path / "quads.off"
    p.write_bytes(b"OFF\n6 2 0\n0 0 0\n1 0 0\n2 0 0\n0 1 0\n1 1 0\n2 1 0\n4 0 1 4 3\n4 1 2 5 4\n")
    V, Q = read_polygon_mesh(p)
    assert Q.tolist() == [[0, 1, 4, 3], [1, 2, 5, 4]]
    m = load_mesh(p)
    # two quads fanned into four triangles, each mapped back to its quad
    assert m.n_faces == 4 and np.isclose(trimesh.Trimesh(m.V, m.F).area, 2.0)
    assert sorted(np.asarray(m.face_map).tolist()) == [0, 0, 1, 1]


@pytest.mark.parametrize("data, message", [
    (b"", "empty"),
    (b"OF\n1 0 0\n", "missing OFF header"),
    (b"OFF\n", "counts line"),
    (b"OFF\n3 1 0\n0 0 0\n", "truncated file"),
    (b"OFF 3 1 0\n0 0 0\n1 0 x\n0 1 0\n3 0 1 2\n", "not a number"),
    (b"OFF 3 1 0\n0 0 0\n1 0\n0 1 0\n3 0 1 2\n", "fewer than 3 coordinates"),
    (b"OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n", "out of range"),
    (b"OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n", "announces 4 corners"),
    (b"OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1.5 2\n", "whole number"),
    (b"4OFF\n3 1 0\n", "not 3D"),
    (b"OFF BINARY\n", "binary OFF"),
])
def test_bad_files_name_the_problem(data, message):
    with pytest.raises(MeshError, match=message):
        parse_off(data)


def test_polygon_reader_refuses_short_faces(tmp_path):
    p = tmp_path / "short.off"
    p.write_bytes(b"OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n2 0 1\n")
    with pytest.raises(InputError, match="fewer than 3 vertices"):
        read_polygon_mesh(p)
    # the mesh reader skips it and says so
    assert any("skipped 1 faces" in r for r in load_mesh(p).repairs)


def test_polygon_ply_keeps_its_quads(tmp_path):
    p = tmp_path / "quads.ply"
    p.write_text("ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\nproperty float z\n"
                 "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
                 "0 0 0\n1 0 0\n2 0 0\n0 1 0\n1 1 0\n2 1 0\n4 0 1 4 3\n4 1 2 5 4\n")
    V, Q = read_polygon_mesh(p)
    assert V.shape == (6, 3) and Q.tolist() == [[0, 1, 4, 3], [1, 2, 5, 4]]


def test_a_vertex_count_glued_to_the_keyword_is_read():
    # trimesh's whitespace.off: leading tabs and "OFF8 6 12" (8 vertices, 6 faces)
    cube = "\n".join(f"{x} {y} {z}" for x in (0, 1) for y in (0, 1) for z in (0, 1))
    faces = "4 0 1 3 2\n4 4 6 7 5\n4 0 4 5 1\n4 2 3 7 6\n4 0 2 6 4\n4 1 5 7 3\n"
    glued = parse_off(("\t  OFF8 6 12 # or nah\n" + cube + "\n" + faces).encode())
    plain = parse_off(("OFF\n8 6 12\n" + cube + "\n" + faces).encode())
    np.testing.assert_array_equal(glued.V, plain.V)
    assert len(glued.V) == 8
    with pytest.raises(MeshError, match="missing OFF header"):
        parse_off(b"OFFX 8 6 12\n")


def test_face_records_written_over_several_lines_are_read():
    # libigl's inspired_mesh_quads_Smooth.off: "4 a" then b, c, d on lines of their own
    cube = "\n".join(f"{x} {y} {z}" for x in (0, 1) for y in (0, 1) for z in (0, 1))
    faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    spread = "".join(f"4 {f[0]}\n{f[1]}\n{f[2]}\n{f[3]}\n\n" for f in faces)
    got = parse_off(("OFF\n8 6 0\n" + cube + "\n" + spread).encode())
    np.testing.assert_array_equal(got.corners, np.ravel(faces))
    np.testing.assert_array_equal(got.sizes, [4] * 6)
    with pytest.raises(MeshError, match="face 0 announces 4 corners"):
        parse_off(("OFF\n8 6 0\n" + cube + "\n" + spread[:-8]).encode())  # a corner short
