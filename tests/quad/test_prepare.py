"""Field preparation: close dipoles removed, field turned to the boundary."""

import numpy as np

from crosslift.core.geometry import directions_to_power
from crosslift.field.power_field import smoothest_field
from quad.helpers import grid_square, icosphere


def test_cancel_close_dipoles_removes_a_close_pair_and_keeps_the_rest():
    from crosslift.field.singularities import vertex_indices
    from crosslift.quad.prepare import cancel_close_dipoles

    V, F = grid_square(24)
    c = V[F].mean(1)
    z = c[:, 0] + 1j * c[:, 1]
    z1, z2 = 0.46 + 0.51j, 0.56 + 0.49j
    theta = (np.angle(z - z1) - np.angle(z - z2)) / 4
    P = directions_to_power(V, F, np.c_[np.cos(theta), np.sin(theta), np.zeros(len(F))])
    idx = vertex_indices(V, F, P)
    assert sorted(idx[idx != 0]) == [-0.25, 0.25]
    P2, k = cancel_close_dipoles(V, F, P, h=0.2)
    assert k == 1
    assert np.all(vertex_indices(V, F, P2) == 0)
    far = np.abs(z - 0.5 - 0.5j) > 0.35
    assert np.allclose(P2[far], P[far])
    # a pair farther apart than the radius stays
    P3, k3 = cancel_close_dipoles(V, F, P, h=0.02)
    assert k3 == 0 and np.allclose(P3, P)
    # a pair where the field follows something (alignment weight 1 around it) is needed: kept
    protect = (np.abs(z - 0.5 - 0.5j) < 0.3).astype(float)
    P4, k4 = cancel_close_dipoles(V, F, P, h=0.2, protect=protect)
    assert k4 == 0 and np.allclose(P4, P)
    # ... and cancelled where the weight is low
    P5, k5 = cancel_close_dipoles(V, F, P, h=0.2, protect=0.2 * protect)
    assert k5 == 1 and np.all(vertex_indices(V, F, P5) == 0)


def test_align_to_boundary_turns_the_field_to_the_edges_and_keeps_the_interior():
    from crosslift.core.topology import edge_topology
    from crosslift.field.power_field import rosy_angle_difference
    from crosslift.quad.prepare import align_to_boundary

    V, F = grid_square(20)
    a = np.deg2rad(30)
    P = directions_to_power(V, F, np.tile([np.cos(a), np.sin(a), 0], (len(F), 1)))
    P2 = align_to_boundary(V, F, P, h=0.05)
    topo = edge_topology(F, len(V))
    bf = np.unique(topo.edge_faces[topo.boundary].ravel())
    bf = bf[bf >= 0]
    axis = directions_to_power(V, F, np.tile([1.0, 0, 0], (len(F), 1)))
    assert np.allclose(rosy_angle_difference(P2[bf], axis[bf]), 0, atol=1e-9)
    c = V[F].mean(1)
    centre = np.all(np.abs(c[:, :2] - 0.5) < 0.2, axis=1)
    assert np.all(rosy_angle_difference(P2[centre], P[centre]) < np.deg2rad(3))
    # closed meshes are left alone
    Vs, Fs = icosphere(2)
    Ps = smoothest_field(Vs, Fs).field
    assert np.allclose(align_to_boundary(Vs, Fs, Ps, h=0.1), Ps)


def test_a_disc_whose_resolve_does_not_lower_its_count_keeps_its_field():
    from crosslift.field.singularities import vertex_indices
    from crosslift.quad.prepare import cancel_close_dipoles

    V, F = grid_square(24)
    c = V[F].mean(1)
    z = c[:, 0] + 1j * c[:, 1]
    # two close pairs, one on each half of the square
    a1, a2, b1, b2 = 0.21 + 0.51j, 0.31 + 0.49j, 0.71 + 0.51j, 0.81 + 0.49j
    theta = (np.angle(z - a1) - np.angle(z - a2) + np.angle(z - b1) - np.angle(z - b2)) / 4
    P = directions_to_power(V, F, np.c_[np.cos(theta), np.sin(theta), np.zeros(len(F))])
    idx = vertex_indices(V, F, P)
    assert sorted(idx[idx != 0]) == [-0.25, -0.25, 0.25, 0.25]
    # the faces around both singularities of the right pair never change: its re-solve cannot
    # remove them, so that disc keeps its field exactly, and the left pair is cancelled
    held = np.flatnonzero((np.abs(z - b1) < 0.06) | (np.abs(z - b2) < 0.06))
    P2, k = cancel_close_dipoles(V, F, P, h=0.2, fixed=held)
    assert k == 1
    right = np.abs(z - 0.76 - 0.5j) < 0.3
    assert np.array_equal(P2[right], P[right])
    idx2 = vertex_indices(V, F, P2)
    assert sorted(idx2[idx2 != 0]) == [-0.25, 0.25]
    assert np.all(V[idx2 != 0, 0] > 0.6)
