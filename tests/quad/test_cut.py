"""The cut graph (MIQ step 2): cutting leaves one disk per component, for any genus, several
components and boundaries."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from crosslift.field.power_field import smoothest_field
from crosslift.quad.cut import cut_graph, cut_open, local_edge_index
from quad.helpers import (
    concatenate,
    cylinder,
    euler_characteristic,
    icosphere,
    shared_mesh,
    smooth_field,
    torus,
)
from quad.test_comb import combed


def cut_of(V, F, P4):
    from crosslift.quad.comb import find_singularities

    topo, ei, f0, f1, ef, eg, comb = combed(V, F, P4)
    sing = find_singularities(V, F, topo, ei, comb.rho)
    cut = cut_graph(topo, comb.is_tree, comb.matching, sing.singular | sing.on_boundary)
    loc = local_edge_index(F, topo)
    return topo, comb, sing, cut, cut_open(F, topo, loc, cut)


def surface(name, request):
    """The mesh ``name``; 3holes from the shared set (the test skips where it is absent)."""
    if name == "3holes":
        m = shared_mesh(request.getfixturevalue("shared_meshes"), "3holes.off")
        return m.V, m.F
    makers = {"sphere": lambda: icosphere(3), "torus": torus, "cylinder": cylinder,
              "sphere+torus": lambda: concatenate(icosphere(2), torus(24, 12))}
    return makers[name]()


@pytest.mark.parametrize("name, components", [("sphere", 1), ("torus", 1), ("cylinder", 1), ("3holes", 1),
                                              ("sphere+torus", 2)])
def test_cutting_gives_one_disk_per_component(name, components, request):
    V, F = surface(name, request)
    topo, comb, sing, cut, cm = cut_of(V, F, smooth_field(V, F))
    # the cut mesh: faces on the cut-mesh vertices; a disk has V - E + F = 1
    assert euler_characteristic(cm.cut_vertex) == components
    g = coo_matrix((np.ones(3 * len(F)), (np.repeat(np.arange(len(F)), 3), cm.cut_vertex.ravel())),
                   shape=(len(F), cm.n_copies))
    assert connected_components(coo_matrix(g @ g.T), directed=False)[0] == components
    assert np.array_equal(cm.copy_vertex[cm.cut_vertex], F)
    # the boundary stays cut, and every edge the map must turn across is on the cut
    assert np.all(cut[topo.boundary])
    assert np.all(comb.matching[~cm.cut_interior] == 0)


def test_cut_branches_end_only_at_singularities_or_the_boundary(shared_meshes):
    m = shared_mesh(shared_meshes, "3holes.off")
    topo, comb, sing, cut, cm = cut_of(m.V, m.F, smoothest_field(m.V, m.F).field)
    deg = np.bincount(topo.edges[cut].ravel(), minlength=len(m.V))
    leaves = np.flatnonzero(deg == 1)
    assert np.all(sing.singular[leaves] | sing.on_boundary[leaves])
    # a genus-3 surface needs 2g = 6 independent loops on the cut: E - V = 6 - 1 on the cut graph
    used = deg > 0
    assert cut.sum() - used.sum() == 6 - 1


def test_local_edge_index_names_the_edge_in_both_faces():
    V, F = torus(12, 6)
    from crosslift.core.topology import edge_topology

    topo = edge_topology(F, len(V))
    loc = local_edge_index(F, topo)
    for side in (0, 1):
        f, j = topo.edge_faces[:, side], loc[:, side]
        ends = np.sort(np.c_[F[f, j], F[f, (j + 1) % 3]], axis=1)
        assert np.array_equal(ends, np.sort(topo.edges, axis=1))
