"""The quad size of the paper's appendix "Quad Extraction Scale"."""

import numpy as np
import pytest

from crosslift.quad.size import quad_size, target_edge_length
from quad.helpers import grid_square, icosphere


def test_quad_size_matches_the_paper_formula_and_is_scale_invariant():
    V, F = icosphere(4)
    g = quad_size(V, F, 16)
    # sphere: sum |e| |theta| ~ 8 pi R, A = 4 pi R^2 -> k / sqrt(A) ~ 4 sqrt(pi)
    assert g == pytest.approx(16 * np.sqrt(4 * np.sqrt(np.pi)), rel=0.05)
    assert quad_size(10 * V, F, 16) == pytest.approx(g, rel=1e-9)
    assert quad_size(V, F, 32) == pytest.approx(2 * g, rel=1e-9)
    # flat mesh: k = 0, the floor gives g = 2 s
    Vs, Fs = grid_square()
    assert quad_size(Vs, Fs, 16) == pytest.approx(32.0)
    assert target_edge_length(Vs, Fs, target_quads=100) == pytest.approx(0.1)


def test_the_remembered_quad_size_follows_a_mesh_changed_in_place():
    from crosslift.quad.size import total_curvature_and_area

    V, F = icosphere(2)
    first = target_edge_length(V, F)
    assert target_edge_length(V, F) == first  # remembered
    V *= 2.0  # in place: the same arrays, another mesh
    assert target_edge_length(V, F) == pytest.approx(2.0 * first, rel=1e-12)
    # a copy gets the same answer as the arrays themselves
    assert total_curvature_and_area(V.copy(), F.copy()) == total_curvature_and_area(V, F)
