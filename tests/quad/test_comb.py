"""Combing, matchings and singularities (MIQ step 1): the combed frames agree across the tree,
and the indices obey Poincaré–Hopf on a sphere, a torus and a genus-3 surface."""

import numpy as np
import pytest

from crosslift.core.geometry import edge_transport, tangent_basis
from crosslift.core.topology import edge_topology
from crosslift.field.power_field import smoothest_field
from crosslift.field.singularities import vertex_indices
from crosslift.quad.comb import (
    comb_field,
    dual_spanning_forest,
    find_singularities,
    path_sums,
    quarter_turns,
)
from quad.helpers import concatenate, constant_field, icosphere, shared_mesh, torus


def combed(V, F, P4):
    topo = edge_topology(F, len(V))
    ei = np.flatnonzero(topo.interior)
    f0, f1 = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    bx, by, _ = tangent_basis(V, F)
    ef, eg = edge_transport(V, F, topo, bx, by)
    comb = comb_field(P4, f0, f1, ef, eg)
    return topo, ei, f0, f1, ef, eg, comb


def test_combing_turns_each_cross_by_quarter_turns_and_zeroes_the_tree_matchings():
    V, F = icosphere(3)
    P4 = smoothest_field(V, F).field
    topo, ei, f0, f1, ef, eg, comb = combed(V, F, P4)
    # the combed frame is one of the four directions of each cross
    assert np.allclose(comb.frame**4, P4 / np.abs(P4), atol=1e-12)
    assert np.all(comb.matching[comb.is_tree] == 0)
    assert comb.is_tree.sum() == len(F) - 1 and comb.n_components == 1
    # i^k e^{i rho} is the transported frame difference: rotating the frame of f0 by k quarter
    # turns makes both frames agree up to rho, the smallest rest
    kq, rho = quarter_turns(comb.frame, f0, f1, ef, eg)
    assert np.array_equal(np.mod(kq, 4), comb.matching)
    assert np.all(np.abs(rho) <= np.pi / 4 + 1e-12)
    w = np.conj(comb.frame[f1]) * eg * comb.frame[f0] * np.conj(ef)
    assert np.allclose(w, (1j ** comb.matching) * np.exp(1j * rho))


def test_dual_spanning_forest_has_one_tree_per_component():
    V, F = concatenate(icosphere(2), torus(16, 8))
    topo = edge_topology(F, len(V))
    ei = np.flatnonzero(topo.interior)
    parent, is_tree, n_comp = dual_spanning_forest(topo.edge_faces[ei, 0], topo.edge_faces[ei, 1], len(F))
    assert n_comp == 2
    assert is_tree.sum() == len(F) - 2
    roots = np.flatnonzero(parent == np.arange(len(F)))
    assert len(roots) == 2 and roots[0] < 320 <= roots[1]  # icosphere(2) has 320 faces


def test_path_sums_add_along_the_tree_to_the_root():
    parent = np.array([0, 0, 1, 2, 1, 5])  # two trees: 0-1-2-3, 1-4; and root 5
    delta = np.array([0, 1, 2, 3, 4, 0])
    assert np.array_equal(path_sums(parent, delta), [0, 1, 3, 6, 5, 0])


@pytest.mark.parametrize("surface, chi", [("sphere", 2), ("torus", 0), ("3holes", -4)])
def test_indices_sum_to_the_euler_characteristic(surface, chi, request):
    # a constant 3D direction projected to the surface has singularities wherever the normal
    # turns through it: a field with many singularities of both signs
    V, F = {"sphere": lambda: icosphere(3), "torus": lambda: torus(),
            "3holes": lambda: (lambda m: (m.V, m.F))(shared_mesh(request.getfixturevalue("shared_meshes"),
                                                                 "3holes.off"))}[surface]()
    P4 = constant_field(V, F, [1.0, 0.3, 0.2])
    topo, ei, f0, f1, ef, eg, comb = combed(V, F, P4)
    sing = find_singularities(V, F, topo, ei, comb.rho)
    assert sing.index.sum() == pytest.approx(chi)
    assert sing.singular.sum() > 0
    assert np.allclose(4 * sing.index, np.round(4 * sing.index))
    # the same indices as the field module's own count on the uncombed power field
    assert np.allclose(sing.index, vertex_indices(V, F, P4))
