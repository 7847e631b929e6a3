"""Relaxation, untangling and polish of quads on the input surface."""

import numpy as np
import pytest

from crosslift.evaluate.quality import face_scaled_jacobian
from quad.helpers import cube_sphere, grid_square, icosphere, plane_grid, polygon_fan


def test_relaxation_improves_a_jittered_grid_and_stays_on_the_surface():
    from crosslift.quad.relax import relax_quads

    Vq, Q = plane_grid(6)
    V, F = grid_square(12, size=6.0)
    rng = np.random.default_rng(0)
    inner = (Vq[:, 0] > 0) & (Vq[:, 0] < 6) & (Vq[:, 1] > 0) & (Vq[:, 1] < 6)
    J = Vq.copy()
    J[inner, :2] += rng.uniform(-0.3, 0.3, (inner.sum(), 2))
    before = face_scaled_jacobian(J, Q)
    after_V = relax_quads(J, Q, V, F, fixed=~inner, iterations=20)
    after = face_scaled_jacobian(after_V, Q)
    assert after.mean() > before.mean() + 0.02 and after.min() >= min(before.min(), 0.5) - 1e-9
    assert np.allclose(after_V[:, 2], 0.0)
    assert np.allclose(after_V[~inner], J[~inner])


def test_untangling_opens_a_folded_quad_and_never_lowers_a_quads_minimum():
    from crosslift.quad.relax import untangle_quads

    Vq, Q = plane_grid(6)
    V, F = grid_square(12, size=6.0)
    J = Vq.copy()
    # push an interior vertex across its neighbour: the quads around it fold over
    v = int(np.argmin(np.linalg.norm(Vq - [3.0, 3.0, 0.0], axis=1)))
    J[v, :2] += [1.4, 0.9]
    before = face_scaled_jacobian(J, Q)
    assert before.min() <= 0
    border = (Vq[:, 0] == 0) | (Vq[:, 0] == 6) | (Vq[:, 1] == 0) | (Vq[:, 1] == 6)
    out = untangle_quads(J, Q, V, F, fixed=border)
    after = face_scaled_jacobian(out, Q)
    assert after.min() > 0.5
    # every quad below the threshold got better or stayed; the good ones stay good
    assert np.all(after >= np.minimum(before, 0.5) - 1e-9)
    assert np.allclose(out[border], J[border]) and np.allclose(out[:, 2], 0.0)


def test_untangling_leaves_a_good_grid_alone():
    from crosslift.quad.relax import untangle_quads

    Vq, Q = plane_grid(4)
    V, F = grid_square(8, size=4.0)
    assert np.array_equal(untangle_quads(Vq, Q, V, F), Vq)


def test_sum_polish_raises_the_mean_and_slides_boundary_vertices_along_the_boundary():
    from crosslift.core.topology import edge_topology
    from crosslift.quad.relax import untangle_quads

    Vq, Q = plane_grid(6)
    V, F = grid_square(12, size=6.0)
    rng = np.random.default_rng(3)
    J = Vq.copy()
    inner = (Vq[:, 0] > 0) & (Vq[:, 0] < 6) & (Vq[:, 1] > 0) & (Vq[:, 1] < 6)
    J[inner, :2] += rng.uniform(-0.15, 0.15, (inner.sum(), 2))
    bottom = (Vq[:, 1] == 0) & (Vq[:, 0] > 0) & (Vq[:, 0] < 6)
    J[bottom, 0] += rng.uniform(-0.3, 0.3, bottom.sum())  # uneven spacing along the border
    before = face_scaled_jacobian(J, Q)
    out = untangle_quads(J, Q, V, F, fixed=~inner, threshold=0.999, objective="sum")
    topo = edge_topology(F, len(V))
    out = untangle_quads(out, Q, V, topo.edges[topo.boundary], fixed=~bottom, threshold=0.999, objective="sum")
    after = face_scaled_jacobian(out, Q)
    assert after.mean() > before.mean() + 0.005
    assert after.min() >= min(before.min(), 0.5) - 1e-9
    # the border vertices stayed on the border line, the corners where they were
    assert np.allclose(out[bottom, 1], 0.0) and np.allclose(out[:, 2], 0.0)
    assert np.allclose(out[~(inner | bottom)], J[~(inner | bottom)])
    with pytest.raises(ValueError, match="objective"):
        untangle_quads(J, Q, V, F, objective="mean")


def corner_angles_at(Vq, Q, v):
    """Degrees of the corners of vertex ``v`` in its quads."""
    out = []
    for q in Q[np.any(Q == v, axis=1)]:
        i = int(np.flatnonzero(q == v)[0])
        a, b = Vq[q[(i + 1) % 4]] - Vq[v], Vq[q[(i - 1) % 4]] - Vq[v]
        out.append(np.degrees(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))))
    return np.array(out)


@pytest.mark.parametrize("valence", [3, 5])
def test_squaring_moves_a_displaced_irregular_vertex_back_to_equal_corners(valence):
    from crosslift.quad.relax import square_quads

    Vq, Q, V, F = polygon_fan(valence, m=4)
    J = Vq.copy()
    J[0, :2] += [0.09, -0.06]  # the centre, a third of a quad off (for valence 3 two quads fold)
    before = face_scaled_jacobian(J, Q)
    out = square_quads(J, Q, V, F)
    after = face_scaled_jacobian(out, Q)
    assert after.min() > before.min() + 0.2 and after.mean() > before.mean() + 0.01
    # the analytic optimum at a vertex of valence n on a plane: every corner 360° / n, so the
    # best minimum SJ is sin(360° / n) (0.866 for valence 3, 0.951 for 5), reached
    assert np.allclose(corner_angles_at(out, Q, 0), 360.0 / valence, atol=1.5)
    assert np.sin(2 * np.pi / valence) - 0.005 < after.min() <= np.sin(2 * np.pi / valence) + 1e-9
    # on the surface (the plane), the polygon's border where it was, nothing folded
    assert np.allclose(out[:, 2], 0.0) and after.min() > 0
    border = np.zeros(len(Vq), dtype=bool)
    border[np.flatnonzero(np.abs(np.linalg.norm(Vq[:, :2], axis=1) - 1) < 1e-9)] = True
    assert np.allclose(out[border], J[border])


def test_squaring_keeps_the_vertices_on_a_curved_surface():
    from crosslift.quad.relax import ClosestPoints, square_quads

    # the cube's quads projected onto the sphere: eight valence-3 vertices; one pushed aside
    V, F = icosphere(3)
    Vq, Q = cube_sphere(4)
    v = int(np.argmin(np.ptp(np.abs(Vq), axis=1)))  # a cube corner
    J = Vq.copy()
    J[v] = J[v] + 0.12 * np.cross(J[v], [0.0, 0.0, 1.0])
    surface = ClosestPoints(V, F)
    J = surface(J)
    before = face_scaled_jacobian(J, Q)
    out = square_quads(J, Q, V, F, closest=surface)
    after = face_scaled_jacobian(out, Q)
    assert after.min() > before.min() + 0.02 and after.mean() > before.mean()
    assert np.max(surface.squared_distance(out)[0]) < 1e-20


def test_a_regular_grid_is_a_fixed_point_of_the_squaring():
    from crosslift.quad.relax import square_quads

    Vq, Q = plane_grid(5)
    V, F = grid_square(10, size=5.0)
    assert np.array_equal(square_quads(Vq, Q, V, F), Vq)


def test_squaring_with_keep_areas_keeps_every_quad_area_within_the_band():
    from crosslift.quad.relax import quad_areas_of, square_quads

    # a graded grid (columns 0.41 to 1.44 wide), its interior vertices shaken
    Vq, Q = plane_grid(6)
    V, F = grid_square(12, size=6.0)
    J = Vq.copy()
    J[:, 0] = 6.0 * (Vq[:, 0] / 6.0) ** 1.5
    inner = (Vq[:, 0] > 0) & (Vq[:, 0] < 6) & (Vq[:, 1] > 0) & (Vq[:, 1] < 6)
    J[inner, :2] += np.random.default_rng(3).uniform(-0.12, 0.12, (inner.sum(), 2))
    a0, sj0 = quad_areas_of(J, Q), face_scaled_jacobian(J, Q)
    free = square_quads(J, Q, V, F)
    bound = square_quads(J, Q, V, F, keep_areas=0.03)

    def change(P):
        return np.max(np.abs(np.log(quad_areas_of(P, Q) / a0)))

    # unbounded, squaring changes areas by more than 3 %; bounded, none does, and the SJ still rises
    assert change(free) > np.log(1.03)
    assert change(bound) <= np.log(1.03) + 1e-12
    sj = face_scaled_jacobian(bound, Q)
    assert sj.mean() > sj0.mean() + 0.002 and sj.min() >= sj0.min() - 1e-12


def test_squaring_slides_boundary_vertices_along_the_boundary():
    from crosslift.core.topology import edge_topology
    from crosslift.quad.relax import ClosestPoints, square_quads

    Vq, Q = plane_grid(6)
    V, F = grid_square(12, size=6.0)
    J = Vq.copy()
    bottom = (Vq[:, 1] == 0) & (Vq[:, 0] > 0) & (Vq[:, 0] < 6)
    J[bottom, 0] += np.random.default_rng(5).uniform(-0.3, 0.3, bottom.sum())
    topo = edge_topology(F, len(V))
    before = face_scaled_jacobian(J, Q)
    out = square_quads(J, Q, V, F, slide=bottom, on_boundary=ClosestPoints(V, topo.edges[topo.boundary]))
    after = face_scaled_jacobian(out, Q)
    assert after.mean() > before.mean() + 0.003 and after.min() > before.min() + 0.02
    assert np.allclose(out[bottom, 1], 0.0) and np.allclose(out[:, 2], 0.0)
    # the other border vertices (not sliding) stay
    other = ((Vq[:, 0] % 6 == 0) | (Vq[:, 1] % 6 == 0)) & ~bottom
    assert np.array_equal(out[other], J[other])


def test_the_star_scores_are_the_quality_modules_scaled_jacobians():
    import scipy.sparse as sp

    from crosslift.evaluate.quality import corner_scaled_jacobians
    from crosslift.quad.relax import VertexStar

    rng = np.random.default_rng(1)
    Vq = rng.normal(size=(200, 3))  # 50 separate non-planar quads, some folded
    Q = np.arange(200).reshape(50, 4)
    slot = rng.integers(0, 4, 50)
    S = Q[np.arange(50), slot]  # one moving vertex per quad
    Mq = sp.csr_matrix((np.ones(200), (Q.ravel(), np.repeat(np.arange(50), 4))), shape=(200, 50))
    star = VertexStar(Vq, Q, S, Mq)
    P = np.stack([Vq[S], Vq[S] + rng.normal(size=(50, 3))])
    for o in range(2):
        V2 = Vq.copy()
        V2[S] = P[o]
        want = corner_scaled_jacobians(V2, Q).reshape(50, 4)
        turned = want[np.arange(50)[:, None], (slot[:, None] + np.arange(4)) % 4]
        assert np.allclose(star.corner_sj(P)[o], turned)
    # a quad collapsed onto one point scores 0
    flat = VertexStar(np.zeros((4, 3)), Q[:1], np.array([0]), Mq[:4, :1])
    assert np.all(flat.corner_sj(np.zeros((1, 1, 3))) == 0)
