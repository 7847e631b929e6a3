"""Quad density (issue 15): normalisation, curvature, painting, and that the quads follow it."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.stats import spearmanr

from crosslift.core.geometry import face_areas
from crosslift.errors import InputError
from crosslift.field.power_field import smoothest_field
from crosslift.mesh.types import Mesh
from crosslift.quad.density import (
    MAX_DENSITY_RATIO,
    absolute_mean_curvature,
    colors_to_density,
    curvature_density,
    density_turning,
    face_density_from_vertices,
    normalized_density,
    painted_vertex_density,
    predicted_quads,
    quad_density,
    smooth_face_scalar,
)
from crosslift.quad.extract import extract_quads
from crosslift.quad.seamless import parameterize
from crosslift.quad.size import target_edge_length
from quad.helpers import grid_square, icosphere


def rounded_cube(sub=3, p=8):
    """The unit p-norm sphere: flat sides, tightly curved rims and corners."""
    V, F = icosphere(sub)
    return V / (np.sum(np.abs(V) ** p, axis=1) ** (1 / p))[:, None], F


def quad_areas(q):
    P = q.Vq[np.asarray(q.Q)]
    return 0.5 * np.linalg.norm(np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1]), axis=1), P.mean(1)


def test_normalized_density_keeps_the_predicted_count_and_clamps():
    V, F = grid_square(8)
    d = np.where(V[F].mean(1)[:, 0] < 0.5, 100.0, 1.0)
    n = normalized_density(V, F, d)
    area = face_areas(V, F)
    assert np.isclose(np.sum(area * n), area.sum())
    assert np.isclose(n.max() / n.min(), MAX_DENSITY_RATIO)
    h = 0.1
    assert np.isclose(predicted_quads(V, F, h, n), area.sum() / h**2)
    with pytest.raises(InputError, match="positive"):
        normalized_density(V, F, np.r_[0.0, np.ones(len(F) - 1)])
    with pytest.raises(InputError, match="face values"):
        normalized_density(V, F, np.ones(3))


def test_absolute_mean_curvature_of_a_sphere_is_one_over_the_radius():
    V, F = icosphere(4)
    k = absolute_mean_curvature(2.0 * V, F)
    area = face_areas(2.0 * V, F)
    assert np.sum(area * k) / area.sum() == pytest.approx(0.5, rel=0.02)
    # a plane is flat
    Vp, Fp = grid_square(6)
    assert np.allclose(absolute_mean_curvature(Vp, Fp), 0)


def test_smoothing_keeps_constants_and_the_integral():
    V, F = icosphere(3)
    x = np.random.default_rng(0).random(len(F))
    area = face_areas(V, F)
    y = smooth_face_scalar(V, F, x, 0.3)
    assert np.allclose(smooth_face_scalar(V, F, np.full(len(F), 2.5), 0.3), 2.5)
    assert np.isclose(np.sum(area * y), np.sum(area * x))
    assert y.std() < 0.5 * x.std()


def test_curvature_density_is_higher_on_the_rims_and_bounded():
    V, F = rounded_cube()
    assert np.all(curvature_density(V, F, 0.2, 0.0) == 1)
    d = curvature_density(V, F, 0.2, 1.0)
    assert d.max() / d.min() <= 16 + 1e-9
    flat = np.abs(V[F].mean(1)).max(1) > 0.97  # the middle of a side
    assert d[~flat].mean() > 2 * d[flat].mean()
    with pytest.raises(InputError, match="between 0 and 1"):
        curvature_density(V, F, 0.2, 1.5)


def test_colors_paint_four_times_red_a_quarter_blue():
    c = np.array([[1, 0, 0], [0, 0, 1], [1, 1, 1], [0, 0, 0], [0.5, 0.5, 0.5]])
    assert np.allclose(colors_to_density(c), [4, 0.25, 1, 1, 1])
    assert np.allclose(colors_to_density(np.array([[255, 0, 0, 255]], np.uint8)), [4])


def test_face_density_from_vertices_and_its_errors():
    V, F = grid_square(4)
    assert np.allclose(face_density_from_vertices(V, F, np.full(len(V), 3.0)), 3.0)
    with pytest.raises(InputError, match="vertices"):
        face_density_from_vertices(V, F, np.ones(3))
    with pytest.raises(InputError, match="vertex 0"):
        face_density_from_vertices(V, F, np.r_[-1.0, np.ones(len(V) - 1)])


def test_painted_density_follows_the_input_vertex_order(tmp_path):
    V, F = grid_square(2)
    # the mesh as repair leaves it: vertex i is input vertex vmap[i]
    vmap = np.arange(len(V))[::-1].copy()
    mesh = Mesh(V, F, vertex_map=vmap)
    per_input = np.arange(1.0, len(V) + 1)
    np.save(tmp_path / "d.npy", per_input)
    assert np.allclose(painted_vertex_density(mesh, str(tmp_path / "d.npy")), per_input[vmap])
    (tmp_path / "d.txt").write_text("# density\n" + "\n".join(map(str, per_input)))
    assert np.allclose(painted_vertex_density(mesh, str(tmp_path / "d.txt")), per_input[vmap])
    assert painted_vertex_density(mesh, None) is None
    mesh.vertex_colors = np.tile([1.0, 0.0, 0.0], (len(V), 1))
    assert np.allclose(painted_vertex_density(mesh, "vertex-colors"), 4.0)
    with pytest.raises(InputError, match="has 3 values"):
        painted_vertex_density(mesh, np.ones(3))
    with pytest.raises(InputError, match="no vertex colours"):
        painted_vertex_density(Mesh(V, F), "vertex-colors")


def test_density_turning_is_zero_for_a_uniform_density():
    V, F = icosphere(2)
    assert np.allclose(density_turning(V, F, np.full(len(F), 3.0)), 0)


def test_adaptive_one_gives_smaller_quads_where_the_curvature_is_high(solver_backend):
    V, F = rounded_cube()
    power = smoothest_field(V, F).field
    N = 300
    h = target_edge_length(V, F, target_quads=N)
    k = smooth_face_scalar(V, F, absolute_mean_curvature(V, F), h)
    tree = cKDTree(V[F].mean(1))
    corr = {}
    for a in (0.0, 1.0):
        q = extract_quads(parameterize(V, F, power, target_quads=N, density=quad_density(V, F, h, adaptive=a)))
        area, centre = quad_areas(q)
        corr[a] = spearmanr(area, k[tree.query(centre)[1]]).correlation
        assert q.is_pure_quad and q.is_manifold
    # the uniform map's own areas follow the curvature a little (its conformal scale), by a rank
    # correlation of -0.2 to -0.4 depending on how the rounding breaks ties on each back end; the
    # adaptive size makes that much stronger on both
    assert corr[1.0] < -0.6 and corr[1.0] < corr[0.0] - 0.2, corr


def test_painted_four_times_on_one_half_gives_about_four_times_the_quads_per_area():
    V, F = icosphere(3)
    power = smoothest_field(V, F).field
    N = 200
    h = target_edge_length(V, F, target_quads=N)
    painted = face_density_from_vertices(V, F, np.where(V[:, 2] > 0, 4.0, 1.0), h)
    d = quad_density(V, F, h, painted=painted)
    q = extract_quads(parameterize(V, F, power, target_quads=N, density=d, adapt_field=True))
    area, centre = quad_areas(q)
    # away from the transition (within about a quad of the equator)
    ratio = area[centre[:, 2] < -0.2].mean() / area[centre[:, 2] > 0.2].mean()
    assert 3.0 < ratio < 5.0, ratio  # 3.7 measured
    assert q.is_pure_quad and q.is_manifold


def test_smallest_eigenvalue_matches_a_dense_solve():
    import scipy.linalg
    import scipy.sparse as sp

    from crosslift.quad.density import smallest_eigenvalue

    V, F = icosphere(1)
    rng = np.random.default_rng(1)
    B = sp.random(len(F), len(F), density=0.1, random_state=1) + 1j * sp.random(len(F), len(F), density=0.1,
                                                                             random_state=2)
    L = (B.conj().T @ B + sp.identity(len(F)) * 0.01).tocsr()
    M = rng.random(len(F)) + 0.5
    exact = scipy.linalg.eigh(L.toarray(), np.diag(M), eigvals_only=True)[0]
    assert smallest_eigenvalue(L, M, iterations=60) == pytest.approx(exact, rel=1e-3)
    assert smallest_eigenvalue(L, M, iterations=60) >= exact * (1 - 1e-9)  # a Rayleigh quotient: never below
