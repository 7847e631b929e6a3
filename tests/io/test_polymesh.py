"""Quad meshes written by extension (OBJ, PLY, OFF; glTF/GLB as triangles) read back as written."""

import numpy as np
import pytest
import trimesh

from crosslift.errors import InputError
from crosslift.io.obj import read_obj
from crosslift.io.ply import read_ply
from crosslift.io.polymesh import check_output_format, read_polygon_mesh, write_polygon_mesh


def grid_quads(n=4):
    """A wavy n x n quad grid: (V, Q)."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    V = np.stack([x, y, 0.1 * np.sin(3 * x) * np.cos(2 * y)], -1).reshape(-1, 3)
    i = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    Q = np.stack([i[:-1, :-1], i[1:, :-1], i[1:, 1:], i[:-1, 1:]], -1).reshape(-1, 4)
    return V, Q


@pytest.mark.parametrize("ext", ["obj", "ply", "off"])
def test_quads_round_trip(tmp_path, ext):
    V, Q = grid_quads()
    path = tmp_path / f"q.{ext}"
    assert write_polygon_mesh(path, V, Q) is None  # no note: the format holds quads
    V2, Q2 = read_polygon_mesh(str(path))
    np.testing.assert_allclose(V2, V, rtol=0, atol=1e-9)
    assert np.array_equal(np.asarray(Q2), Q)
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically, nothing left behind


@pytest.mark.parametrize("ext", ["obj", "off", "ply"])
def test_mixed_polygons_round_trip(tmp_path, ext):
    V, Q = grid_quads(2)
    faces = [Q[0], Q[1], Q[2][:3], np.r_[Q[3], 0]] if ext != "ply" else np.vstack([Q[:, ::-1], Q])[:4]
    write_polygon_mesh(tmp_path / f"m.{ext}", V, faces)
    V2, faces2 = read_polygon_mesh(str(tmp_path / f"m.{ext}"))
    assert [list(f) for f in faces2] == [list(f) for f in faces]


@pytest.mark.parametrize("ext", ["glb", "gltf"])
def test_gltf_gets_triangles_and_a_note(tmp_path, ext):
    V, Q = grid_quads()
    note = write_polygon_mesh(tmp_path / f"q.{ext}", V, Q, vertex_colors=V * 0 + 0.5)
    assert note is not None and "glTF has no quads" in note and "\n" not in note
    assert f"{len(Q)} faces" in note and f"{2 * len(Q)} triangles" in note
    V2, T = read_polygon_mesh(str(tmp_path / f"q.{ext}"))
    T = np.asarray(T)
    assert T.shape == (2 * len(Q), 3)
    np.testing.assert_allclose(V2, V, atol=1e-6)  # float32 in glTF
    # the two triangles of every quad cover exactly its four corners
    for k in range(len(Q)):
        assert set(T[2 * k]) | set(T[2 * k + 1]) == set(Q[k])


def test_unknown_extension_is_one_line_before_writing(tmp_path):
    V, Q = grid_quads()
    for name in ("q.stl", "q.xyz", "q"):
        with pytest.raises(InputError) as e:
            write_polygon_mesh(tmp_path / name, V, Q)
        msg = str(e.value)
        assert "\n" not in msg and ".obj, .ply, .off, .glb, .gltf" in msg
    assert list(tmp_path.iterdir()) == []
    assert check_output_format("A/B.PLY") == ".ply"


def test_obj_keeps_corner_uvs_materials_groups_and_colours(tmp_path):
    V, Q = grid_quads(3)
    # per-corner UVs with a seam: the quads of the last column take another chart
    cuv = V[Q][..., :2].copy()
    seam = np.arange(len(Q)) % 3 == 2
    cuv[seam] += [2.0, 0.0]
    mat = (np.arange(len(Q)) >= 4).astype(np.int64)
    grp = (np.arange(len(Q)) % 2).astype(np.int64)
    col = np.clip(V, 0, 1)
    path = tmp_path / "a.obj"
    write_polygon_mesh(path, V, Q, corner_uv=cuv, vertex_colors=col, face_material=mat, materials=["m0", "m1"],
                       face_group=grp, groups=["even", "odd"], mtllib="a.mtl")
    d = read_obj(str(path))
    assert d.mtllib == "a.mtl" and d.materials == ["m0", "m1"] and d.groups == ["even", "odd"]
    assert np.array_equal(d.poly_material, mat) and np.array_equal(d.poly_group, grp)
    np.testing.assert_allclose(d.vertex_colors, col, atol=1e-6)
    # the fans of every quad carry the UVs of its corners (shared vt records where equal)
    fan = np.stack([cuv[:, [0, 1, 2]], cuv[:, [0, 2, 3]]], 1).reshape(-1, 3, 2)
    np.testing.assert_allclose(d.uv, fan, atol=1e-9)
    n_vt = sum(1 for line in open(path) if line.startswith("vt "))
    assert n_vt == len(np.unique(np.round(cuv.reshape(-1, 2), 9), axis=0)) < cuv.size // 2


def test_ply_keeps_colours_and_corner_uvs(tmp_path):
    V, Q = grid_quads(3)
    col = np.clip(V + 0.2, 0, 1)
    cuv = np.random.default_rng(0).random((len(Q), 4, 2))
    write_polygon_mesh(tmp_path / "a.ply", V, Q, vertex_colors=col, corner_uv=cuv)
    d = read_ply(str(tmp_path / "a.ply"))
    np.testing.assert_allclose(d.vertex_colors, col, atol=0.5 / 255 + 1e-9)  # 8 bits a channel
    fan = np.stack([cuv[:, [0, 1, 2]], cuv[:, [0, 2, 3]]], 1).reshape(-1, 3, 2)
    np.testing.assert_allclose(d.uv, fan, atol=1e-6)  # float32
    np.testing.assert_array_equal(d.V, V)  # doubles


def test_gltf_carries_corner_uvs_and_the_texture(tmp_path):
    V, Q = grid_quads(3)
    cuv = V[Q][..., :2].copy()
    cuv[np.arange(len(Q)) % 3 == 2] += [2.0, 0.0]  # a seam along y = 2/3: its 4 vertices get 2 UVs
    tex = np.zeros((8, 8, 3), np.uint8)
    tex[..., 0] = 200
    write_polygon_mesh(tmp_path / "t.glb", V, Q, corner_uv=cuv, texture=tex)
    tm = trimesh.load(tmp_path / "t.glb", force="mesh", process=False)
    assert len(tm.vertices) == len(V) + 4 and len(tm.faces) == 2 * len(Q)
    # every triangle corner (position, UV) is a quad corner's
    got = np.c_[np.asarray(tm.vertices)[tm.faces].reshape(-1, 3), np.asarray(tm.visual.uv)[tm.faces].reshape(-1, 2)]
    want = np.c_[np.concatenate([V[Q[:, [0, 1, 2]]], V[Q[:, [0, 2, 3]]]]).reshape(-1, 3),
                 np.concatenate([cuv[:, [0, 1, 2]], cuv[:, [0, 2, 3]]]).reshape(-1, 2)]
    np.testing.assert_allclose(got[np.lexsort(got.T)], want[np.lexsort(want.T)], atol=1e-6)
    assert np.asarray(tm.visual.material.baseColorTexture).shape[:2] == (8, 8)


def test_obj_faces_without_material_after_faces_with_one(tmp_path):
    V, Q = grid_quads(2)
    write_polygon_mesh(tmp_path / "d.obj", V, Q, face_material=np.array([-1, 0, -1, 0]), materials=["m"])
    d = read_obj(str(tmp_path / "d.obj"))
    # the first face has none (no record yet), the third gets "default" instead of inheriting "m"
    assert d.materials == ["m", "default"] and d.poly_material.tolist() == [-1, 0, 1, 0]
