"""Touching parts: edges with three or more faces split into manifold surfaces."""

import numpy as np
import pytest
import trimesh

from crosslift.core.topology import edge_topology
from crosslift.errors import MeshError
from crosslift.mesh.load import from_arrays
from crosslift.mesh.nonmanifold import split_fans


def _box(offset=(0.0, 0.0, 0.0), subdivisions=2, turn=False):
    b = trimesh.creation.box((1.0, 1.0, 1.0))
    for _ in range(subdivisions):
        b = b.subdivide()
    V = np.asarray(b.vertices) + offset
    F = np.asarray(b.faces)
    if turn:  # the same box with its triangles' diagonals the other way on the quads
        F = F[:, [1, 2, 0]]
    return V, F


def _merged(*parts):
    m = trimesh.util.concatenate([trimesh.Trimesh(V, F, process=False) for V, F in parts])
    m.merge_vertices()
    return np.asarray(m.vertices), np.asarray(m.faces)


def _components(mesh):
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    F = mesh.F
    rows = np.repeat(np.arange(len(F)), 3)
    g = sp.coo_matrix((np.ones(3 * len(F)), (rows, F.ravel())), shape=(len(F), len(mesh.V)))
    n, label = connected_components(sp.bmat([[None, g], [g.T, None]]), directed=False)
    return [np.flatnonzero(label[: len(F)] == k) for k in range(n) if np.any(label[: len(F)] == k)]


def _euler(V, F):
    topo = edge_topology(F, len(V))
    return len(np.unique(F)) - len(topo.edges) + len(F), int(np.count_nonzero(topo.boundary))


def test_two_boxes_touching_along_an_edge_become_two_closed_boxes():
    V, F = _merged(_box(), _box((1.0, 1.0, 0.0)))
    m = from_arrays(V, F)
    assert any("split 4 non-manifold edges" in r for r in m.repairs)
    parts = _components(m)
    assert len(parts) == 2 and all(len(p) == len(F) // 2 for p in parts)
    chi, boundary = _euler(m.V, m.F)
    assert (chi, boundary) == (4, 0)  # two spheres: Euler characteristic 2 each, no boundary edge
    # the geometry is kept: the split vertices are copies at the same places
    # (one copy of each of the 5 vertices of the shared edge, 4 segments long)
    assert len(m.V) == len(V) + 5 and np.allclose(np.unique(m.V, axis=0), np.unique(V, axis=0))


def test_two_boxes_sharing_a_face_of_other_triangles_become_two_closed_boxes():
    # the shared square is triangulated differently on each side: every grid edge in it has four
    # faces, two of each box, coplanar
    V, F = _merged(_box(), _box((1.0, 0.0, 0.0), turn=True))
    m = from_arrays(V, F)
    assert any("non-manifold edges" in r for r in m.repairs)
    assert len(_components(m)) == 2
    assert _euler(m.V, m.F) == (4, 0)


def test_three_pages_on_one_spine_keep_two_together_and_one_apart():
    # three flat sheets meeting at the edge x = 0 (an odd count: one page gets its own edge)
    ys = np.linspace(0, 1, 4)
    V, F = [], []
    for angle in (0.0, 2.0, 4.0):
        d = np.array([np.cos(angle), 0.0, np.sin(angle)])
        base = len(V)
        for t in (0.0, 0.5, 1.0):
            for y in ys:
                V.append(t * d + [0.0, y, 0.0])
        n = len(ys)
        for row in range(2):
            for i in range(n - 1):
                a, b = base + row * n + i, base + row * n + i + 1
                c, e = a + n, b + n
                F += [[a, c, b], [b, c, e]]
    V, F = _merged((np.array(V), np.array(F)))
    m = from_arrays(V, F)
    assert any("split 3 non-manifold edges" in r for r in m.repairs)
    # two pages make one sheet through the spine, the third is a sheet of its own
    parts = sorted(len(p) for p in _components(m))
    assert parts == [12, 24]
    # boundaries: the joined 4 x 3 sheet has 14 edges, the lone 2 x 3 page 10 (its spine among them)
    assert _euler(m.V, m.F)[1] == 14 + 10


def test_a_soup_of_edges_with_many_faces_is_refused():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(MeshError, match="non-manifold edges.*not a surface"):
        from_arrays(V, F)


def test_split_fans_of_a_bow_tie():
    # two triangles touching in one vertex: it gets a copy
    F = np.array([[0, 1, 2], [0, 3, 4]])
    F2, source, n = split_fans(F, 5)
    assert n == 1 and len(source) == 6 and source[5] == 0
    assert F2[0, 0] != F2[1, 0] and {F2[0, 0], F2[1, 0]} == {0, 5}


def test_a_cube_and_a_tetrahedron_in_one_corner_come_apart_into_surfaces():
    # trimesh's two_objects.obj: the tetrahedron's three faces at the corner lie in the cube's
    # sides, so 3 edges have 4 faces, on more than half of the 16 faces; split, the faces pair
    # up into closed surfaces (not a soup of pieces of a face or two), so it is meshed
    c = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    Fc = np.array([[0, 6, 4], [0, 2, 6], [0, 3, 2], [0, 1, 3], [2, 7, 6], [2, 3, 7], [4, 6, 7], [4, 7, 5],
                   [0, 4, 5], [0, 5, 1], [1, 5, 7], [1, 7, 3]])
    t = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    Ft = np.array([[0, 2, 1], [0, 3, 2], [1, 3, 0], [1, 2, 3]]) + 8
    m = from_arrays(np.vstack([c, t]), np.vstack([Fc, Ft]))
    assert any("split 3 non-manifold edges" in r for r in m.repairs)
    assert len(m.F) == 16 and min(len(p) for p in _components(m)) >= 4
    assert _euler(m.V, m.F)[1] == 0  # closed: no boundary edge


def test_a_soup_of_unrelated_triangles_is_refused_in_one_line():
    rng = np.random.default_rng(0)
    V = rng.random((60, 3))
    with pytest.raises(MeshError, match=r"20 of 20 faces lie in pieces of 2 faces or fewer .*soup of unrelated "
                                        r"triangles, not a surface; weld its vertices"):
        from_arrays(V, np.arange(60).reshape(-1, 3))
    # one or two lone triangles are a surface
    assert len(from_arrays(V[:6], np.arange(6).reshape(-1, 3)).F) == 2
