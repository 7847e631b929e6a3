"""Relaxation, untangling and polish of quads on the input surface."""

import numpy as np
import pytest

from crosslift.evaluate.quality import face_scaled_jacobian
from quad.helpers import grid_square, plane_grid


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
