"""The quad-mesh check."""

import numpy as np

from crosslift.quad.quadmesh import check_quad_mesh


def test_check_quad_mesh_finds_defects():
    good = np.array([[0, 1, 4, 3], [1, 2, 5, 4]])
    assert check_quad_mesh(good, 6)["manifold"]
    flipped = np.array([[0, 1, 4, 3], [1, 4, 5, 2]])  # shares 1->4 in the same direction
    r = check_quad_mesh(flipped, 6)
    assert not r["oriented"] and r["misoriented_edges"] == 1
    fin = np.array([[0, 1, 2, 3], [1, 0, 4, 5], [0, 1, 6, 7]])
    r = check_quad_mesh(fin, 8)
    assert not r["edge_manifold"] and r["nonmanifold_edges"] == 1
    bowtie = np.array([[0, 1, 2, 3], [0, 4, 5, 6]])
    r = check_quad_mesh(bowtie, 7)
    assert not r["vertex_manifold"] and r["nonmanifold_vertices"] == 1
