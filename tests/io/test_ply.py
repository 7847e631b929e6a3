"""PLY in every variant (ASCII, binary both byte orders, any list types, polygons, triangle
strips with restarts), written by the tests themselves, and one-line errors for broken files."""

import numpy as np
import pytest

from crosslift.errors import MeshError
from crosslift.io.ply import PlyError, read_ply, strips_to_triangles
from crosslift.mesh.load import load_mesh

# a unit cube: 8 vertices, 6 quads (outward, counter-clockwise)
CUBE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                   [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.float64)
CUBE_Q = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]

NP = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4", "uint": "u4",
      "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1", "int32": "i4", "uint32": "u4"}


def write_ply(path, V, faces, fmt="binary_little_endian", count_t="uchar", index_t="int",
              vertex_t="float", element="face", extra_vertex=(), extra_face=(), other=None):
    """A PLY file with vertices V and list rows ``faces`` (polygons or strips)."""
    head = ["ply", f"format {fmt} 1.0", "comment made by the test", f"element vertex {len(V)}"]
    head += [f"property {vertex_t} {c}" for c in "xyz"] + [f"property {t} {n}" for t, n in extra_vertex]
    if other is not None:  # an element the reader must skip, before the faces
        head += [f"element edge {len(other)}", "property int vertex1", "property list uchar int path"]
    head += [f"element {element} {len(faces)}", f"property list {count_t} {index_t} vertex_indices"]
    head += [f"property {t} {n}" for t, n in extra_face]
    head.append("end_header")
    body = b""
    o = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}[fmt]
    if o is None:
        rows = [" ".join(f"{x:.17g}" for x in v) + "".join(" 7" for _ in extra_vertex) for v in V]
        if other is not None:
            rows += [f"{a} {len(p)} " + " ".join(map(str, p)) for a, p in other]
        rows += [f"{len(f)} " + " ".join(map(str, f)) + "".join(" 5" for _ in extra_face) for f in faces]
        body = ("\n".join(rows) + "\n").encode()
    else:
        for v in V:
            body += np.asarray(v, o + NP[vertex_t]).tobytes()
            for t, _ in extra_vertex:
                body += np.asarray(7, o + NP[t]).tobytes()
        for a, p in other or []:
            body += np.asarray(a, o + "i4").tobytes() + np.asarray(len(p), "u1").tobytes()
            body += np.asarray(p, o + "i4").tobytes()
        for f in faces:
            body += np.asarray(len(f), o + NP[count_t]).tobytes() + np.asarray(f, o + NP[index_t]).tobytes()
            for t, _ in extra_face:
                body += np.asarray(5, o + NP[t]).tobytes()
    path.write_bytes(("\n".join(head) + "\n").encode() + body)
    return path


def cube_triangles():
    return [[q[0], q[1], q[2]] for q in CUBE_Q] + [[q[0], q[2], q[3]] for q in CUBE_Q]


def signed_volume(V, F):
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("count_t,index_t", [("uchar", "int"), ("int", "uint"), ("ushort", "short"),
                                             ("uint8", "int32"), ("char", "uint")])
def test_triangles_every_format_and_type(tmp_path, fmt, count_t, index_t):
    F = cube_triangles()
    p = write_ply(tmp_path / "c.ply", CUBE_V, F, fmt, count_t, index_t, vertex_t="double")
    d = read_ply(p)
    np.testing.assert_array_equal(d.V, CUBE_V)
    np.testing.assert_array_equal(d.F, np.array(F))
    assert d.n_polygons == 0


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_mixed_polygons_extra_properties_and_skipped_elements(tmp_path, fmt):
    # triangles, quads and a pentagon mixed (lists of different lengths, the offset scan), with
    # a scalar after the list and an edge element (with its own list) before the faces
    V = np.vstack([CUBE_V, [[0.5, 0.5, 1.5]]])
    faces = [CUBE_Q[0], CUBE_Q[2], CUBE_Q[3], CUBE_Q[4], CUBE_Q[5]]
    faces = [faces[0]] + [[4, 5, 8], [5, 6, 8], [6, 7, 8], [7, 4, 8]] + faces[1:]
    faces.append([0, 1, 2, 3, 0][:5])  # a degenerate pentagon is fanned too
    p = write_ply(tmp_path / "m.ply", V, faces, fmt, extra_vertex=[("uchar", "red")],
                  extra_face=[("ushort", "flags")], other=[(1, [0, 1, 2]), (2, [3])])
    d = read_ply(p)
    np.testing.assert_allclose(d.V, V)
    assert d.n_input_faces == len(faces)
    assert d.n_polygons == 1 + 4 + 1
    assert len(d.F) == sum(len(f) - 2 for f in faces)
    # every triangle is a fan triangle of its polygon
    for t, s in zip(d.F, d.face_of_tri):
        assert set(t) <= set(faces[s])
    assert d.F[0].tolist() == [0, 3, 2] and d.F[1].tolist() == [0, 2, 1]


def test_large_mixed_file_matches_reference(tmp_path):
    rng = np.random.default_rng(0)
    V = rng.random((50, 3))
    faces = [list(rng.choice(50, size=int(k), replace=False)) for k in rng.choice([3, 4, 3, 3, 6], size=3000)]
    d = read_ply(write_ply(tmp_path / "r.ply", V, faces, "binary_big_endian", "uchar", "uint"))
    ref = np.array([[f[0], f[k], f[k + 1]] for f in faces for k in range(1, len(f) - 1)])
    np.testing.assert_array_equal(d.F, ref)


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_triangle_strips_with_restarts(tmp_path, fmt):
    # a 2 x 1 quad grid strip 0 1 2 3 4 5 (6 points), then a restart and one triangle; the
    # second row is a strip on its own with a degenerate join (vertex 3 repeated)
    V = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [2, 0, 0], [2, 1, 0], [3, 0, 0]], float)
    strips = [[0, 2, 1, 3, -1, 2, 4, 3], [3, 3, 5, 4, 6]]
    p = write_ply(tmp_path / "s.ply", V, strips, fmt, "uint", "int", element="tristrips")
    d = read_ply(p)
    # the odd triangles of a strip are turned; the restart and the new row begin even again;
    # the degenerate join (3, 3, 5) is left out
    assert d.F.tolist() == [[0, 2, 1], [1, 2, 3], [2, 4, 3], [5, 3, 4], [5, 4, 6]]
    n = np.cross(V[d.F[:, 1]] - V[d.F[:, 0]], V[d.F[:, 2]] - V[d.F[:, 0]])[:, 2]
    assert np.all(n > 0)
    np.testing.assert_array_equal(d.face_of_tri, [0, 0, 0, 1, 1])


def test_strips_unroll_orientation():
    F, row = strips_to_triangles(np.array([0, 1, 2, 3, 4]))
    assert F.tolist() == [[0, 1, 2], [2, 1, 3], [2, 3, 4]]
    F, _ = strips_to_triangles(np.array([0, 1, 2, 3, -1, 5, 6, 7, 8]))
    assert F.tolist() == [[0, 1, 2], [2, 1, 3], [5, 6, 7], [7, 6, 8]]


def test_strip_cube_loads_closed_and_outward(tmp_path):
    # the cube as one strip per face pair (every strip orientation alternates)
    strips = [[q[1], q[2], q[0], q[3]] for q in CUBE_Q]
    mesh = load_mesh(write_ply(tmp_path / "cube.ply", CUBE_V, strips, element="tristrips"))
    assert mesh.n_faces == 12
    assert signed_volume(mesh.V, mesh.F) == pytest.approx(1.0)


def test_vertex_uvs(tmp_path):
    F = cube_triangles()
    p = write_ply(tmp_path / "uv.ply", CUBE_V, F, "binary_little_endian",
                  extra_vertex=[("float", "u"), ("float", "v")])
    d = read_ply(p)
    assert d.uv.shape == (12, 3, 2) and np.all(d.uv == 7)


@pytest.mark.parametrize("cut", [0.3, 0.7, 0.99])
@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian"])
def test_truncated_files_are_one_line_errors(tmp_path, fmt, cut):
    p = write_ply(tmp_path / "c.ply", CUBE_V, CUBE_Q, fmt)
    raw = p.read_bytes()
    head = raw.index(b"end_header") + 11
    p.write_bytes(raw[:head + int((len(raw) - head) * cut)])
    with pytest.raises(MeshError) as e:
        load_mesh(p)
    msg = str(e.value)
    assert "\n" not in msg and ("truncated" in msg or "corrupt" in msg), msg


@pytest.mark.parametrize("raw,words", [
    (b"plx\nformat ascii 1.0\nend_header\n", "not a PLY"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n", "end_header"),
    (b"ply\nformat binary_middle_endian 1.0\nend_header\n", "unknown format"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
     b"element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 1 2\n", "vertex 2"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
     b"end_header\n0 0 0\n", "no 'face'"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty flot x\nend_header\n", "malformed property"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
     b"element face 1\nproperty list uchar int vertex_indices\nend_header\n0 zero 0\n3 0 0 0\n", "not a number"),
])
def test_corrupt_headers_and_bodies(tmp_path, raw, words):
    p = tmp_path / "bad.ply"
    p.write_bytes(raw)
    with pytest.raises(MeshError) as e:
        load_mesh(p)
    assert words in str(e.value) and "\n" not in str(e.value) and str(p) in str(e.value)
    with pytest.raises(PlyError):
        read_ply(raw)


def test_load_mesh_polygon_ply_maps_faces(tmp_path):
    mesh = load_mesh(write_ply(tmp_path / "q.ply", CUBE_V, CUBE_Q, "ascii"))
    assert mesh.n_faces == 12
    assert any("triangulated 6 polygons" in r for r in mesh.repairs)
    assert sorted(np.bincount(mesh.face_map).tolist()) == [2] * 6
    assert signed_volume(mesh.V, mesh.F) == pytest.approx(1.0)
