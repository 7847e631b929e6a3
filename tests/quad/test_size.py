"""The quad size of the paper's appendix "Quad Extraction Scale"."""

import numpy as np
import pytest

from crosslift.quad.size import outline_ratio, quad_size, target_edge_length, total_curvature_and_area
from quad.helpers import grid_square, icosphere


def test_quad_size_matches_the_paper_formula_and_is_scale_invariant():
    V, F = icosphere(4)
    g = quad_size(V, F, 16)
    # sphere: sum |e| |theta| ~ 8 pi R, A = 4 pi R^2 -> k / sqrt(A) ~ 4 sqrt(pi)
    assert g == pytest.approx(16 * np.sqrt(4 * np.sqrt(np.pi)), rel=0.05)
    assert quad_size(10 * V, F, 16) == pytest.approx(g, rel=1e-9)
    assert quad_size(V, F, 32) == pytest.approx(2 * g, rel=1e-9)
    assert target_edge_length(*grid_square(), target_quads=100) == pytest.approx(0.1)


def test_a_flat_sheet_is_sized_by_its_outline():
    # k = 0: the ratio is the outline's pi P / sqrt(2 A); unit square P = 4, A = 1
    Vs, Fs = grid_square()
    assert quad_size(Vs, Fs, 16) == pytest.approx(16 * np.sqrt(4 * np.pi / np.sqrt(2)), rel=1e-9)
    assert quad_size(7 * Vs, Fs, 16) == pytest.approx(quad_size(Vs, Fs, 16), rel=1e-9)
    # a disc of radius R: pi 2 pi R / sqrt(2 pi R^2) = pi sqrt(2 pi), whatever the triangulation
    n = 512
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    Vd = np.r_[[[0.0, 0.0, 0.0]], np.c_[np.cos(t), np.sin(t), np.zeros(n)]]
    F2 = np.c_[np.zeros(n, np.int64), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n]
    assert outline_ratio(2 * np.pi, np.pi) == pytest.approx(np.pi * np.sqrt(2 * np.pi))
    assert quad_size(Vd, F2, 16) == pytest.approx(16 * np.sqrt(np.pi * np.sqrt(2 * np.pi)), rel=1e-3)
    # a curved open shape keeps the paper's ratio where its curvature is the larger: a sphere
    # with a small hole (an open tube or a hemisphere has the longer outline: 7.9 against 3.5,
    # 5.6 against 5.0)
    V, F = icosphere(4)
    keep = ~np.all(V[F][:, :, 2] > 0.9, axis=1)
    used, Fh = np.unique(F[keep], return_inverse=True)
    Vh, Fh = V[used], Fh.reshape(-1, 3)
    k, A = total_curvature_and_area(Vh, Fh)
    assert k / np.sqrt(A) > 2 * outline_ratio(2 * np.pi * np.sqrt(1 - 0.9 ** 2), A)
    assert quad_size(Vh, Fh, 16) == pytest.approx(16 * np.sqrt(k / np.sqrt(A)), rel=1e-9)


def test_the_remembered_quad_size_follows_a_mesh_changed_in_place():
    V, F = icosphere(2)
    first = target_edge_length(V, F)
    assert target_edge_length(V, F) == first  # remembered
    V *= 2.0  # in place: the same arrays, another mesh
    assert target_edge_length(V, F) == pytest.approx(2.0 * first, rel=1e-12)
    # a copy gets the same answer as the arrays themselves
    assert total_curvature_and_area(V.copy(), F.copy()) == total_curvature_and_area(V, F)
