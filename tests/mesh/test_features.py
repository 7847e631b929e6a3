"""Feature lines of the attributes (material borders, UV seams, boundaries) and the attributes
kept through loading and repair."""

import numpy as np
import pytest
import textured

from crosslift.core.topology import edge_topology
from crosslift.errors import InputError
from crosslift.mesh.features import (
    feature_line_edges,
    material_border_edges,
    parse_feature_lines,
    uv_charts,
    uv_seam_edges,
)
from crosslift.mesh.load import from_arrays, load_mesh
from crosslift.mesh.report import mesh_report


def test_textured_box_loads_with_materials_uvs_colours_and_its_texture(tmp_path):
    n = 4
    path = textured.write_box_obj(str(tmp_path), n=n, colors=True)
    m = load_mesh(path)
    assert m.n_vertices == 6 * n * n + 2  # the duplicates along the cube edges merged
    assert m.materials == ["bottom", "top"] and m.material_file == str(tmp_path / "box.mtl")
    c = m.V[m.F].mean(1)
    np.testing.assert_array_equal(m.face_material, (c[:, 2] > textured.BORDER_Z).astype(np.int64))
    np.testing.assert_allclose(m.vertex_colors, m.V / 2 + 0.5, atol=1e-8)
    assert m.texture is not None and m.texture.shape == (256, 256, 3)
    lines = mesh_report(m).lines()
    assert "materials       2 (bottom, top)" in lines and "vertex colours  yes" in lines
    side = textured.side_of(c)
    for s in range(6):
        sel = side == s
        np.testing.assert_allclose(m.uv[sel].reshape(-1, 2), textured.atlas_uv(m.V[m.F[sel]].reshape(-1, 3), s),
                                   atol=1e-8)


def test_repair_keeps_attributes_with_their_faces_and_vertices():
    # an unreferenced vertex and a degenerate face are dropped: colours and materials follow
    V = np.array([[0, 0, 0], [9, 9, 9], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    F = np.array([[0, 2, 3], [2, 2, 3], [2, 4, 3]])
    m = from_arrays(V, F, vertex_colors=np.arange(15, dtype=float).reshape(5, 3) / 15,
                    face_material=np.array([0, 1, 2]), materials=["a", "b", "c"])
    assert m.n_faces == 2 and m.n_vertices == 4
    np.testing.assert_array_equal(m.face_material, [0, 2])
    np.testing.assert_allclose(m.vertex_colors * 15, [[0, 1, 2], [6, 7, 8], [9, 10, 11], [12, 13, 14]])
    with pytest.raises(Exception, match="vertex colours for"):
        from_arrays(V, F, vertex_colors=np.zeros((2, 3)))


def test_seams_borders_and_charts_of_the_box():
    n = 4
    V, F, uv, side = textured.box(n)
    top = (V[F].mean(1)[:, 2] > textured.BORDER_Z).astype(np.int64)
    m = from_arrays(V, F, uv=uv, face_material=top)
    topo = edge_topology(m.F, m.n_vertices)
    seams = uv_seam_edges(m.F, m.uv, topo)
    # every cube edge is a seam of the atlas (n mesh edges each), nothing else
    assert len(seams) == 12 * n
    P = m.V[topo.edges[seams]]
    assert np.all(np.sum(np.isclose(np.abs(P), 1.0), axis=2) >= 2)
    charts = uv_charts(m.F, m.uv, topo)
    assert len(np.unique(charts)) == 6 and all(len(np.unique(charts[side == s])) == 1 for s in range(6))
    border = material_border_edges(m.F, m.face_material, topo)
    assert len(border) == 4 * n and np.allclose(m.V[topo.edges[border]][..., 2], textured.BORDER_Z)
    both = feature_line_edges(m, "materials, seams", topo)
    assert np.array_equal(both, np.union1d(seams, border))
    assert len(feature_line_edges(m, "boundaries", topo)) == 0  # a closed box has no boundary


def test_feature_line_names_are_checked():
    assert parse_feature_lines("seams,materials,seams") == ("seams", "materials")
    assert parse_feature_lines(None) == () and parse_feature_lines("") == ()
    with pytest.raises(InputError, match="unknown feature line kind 'uvs'.*materials, seams, boundaries"):
        parse_feature_lines("materials,uvs")


@pytest.mark.parametrize("ext", ["glb", "ply"])
def test_vertex_colours_of_other_formats(tmp_path, ext):
    import trimesh

    tm = trimesh.creation.icosphere(2)
    rgb = (np.abs(tm.vertices) * 255).round().astype(np.uint8)
    tm.visual.vertex_colors = np.c_[rgb, np.full(len(rgb), 255, np.uint8)]
    tm.export(tmp_path / f"s.{ext}")
    m = load_mesh(str(tmp_path / f"s.{ext}"))
    np.testing.assert_allclose(m.vertex_colors, np.abs(m.V), atol=0.5 / 255 + 1e-6)
