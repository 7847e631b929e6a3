"""Topology repair of extracted quads: holes, notches, overlaps, valence-2 vertices, pinches."""

import numpy as np

from crosslift.core.topology import vertex_valences
from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.quad.quadmesh import check_quad_mesh
from quad.helpers import plane_grid


def test_small_holes_are_closed_consistently():
    from crosslift.quad.repair import fill_small_holes

    Vq, Q = plane_grid(4)
    boundary = (Vq[:, 0] == 0) | (Vq[:, 0] == 4) | (Vq[:, 1] == 0) | (Vq[:, 1] == 4)
    holed = np.delete(Q, [5], axis=0)           # one square missing
    out, n = fill_small_holes(Vq, holed, boundary)
    assert n == 1 and len(out) == 16
    assert check_quad_mesh(out, len(Vq))["manifold"]
    assert np.allclose(face_scaled_jacobian(Vq, out), 1.0)  # same orientation as the rest
    two = np.delete(Q, [5, 6], axis=0)          # a 6-edge hole -> two quads
    out2, n2 = fill_small_holes(Vq, two, boundary)
    assert n2 == 1 and len(out2) == 16 and check_quad_mesh(out2, len(Vq))["manifold"]
    assert face_scaled_jacobian(Vq, out2).min() > 0.99
    block = np.delete(Q, [5, 6, 9, 10], axis=0)  # a 2 x 2 block: an 8-edge hole -> 3 quads
    out4, n4 = fill_small_holes(Vq, block, boundary)
    assert n4 == 1 and len(out4) == 15 and check_quad_mesh(out4, len(Vq))["manifold"]
    # three quads on eight points of a square ring: straight corners at best, never folded
    assert face_scaled_jacobian(Vq, out4).min() > -1e-12
    # the outer boundary is not a hole
    out3, n3 = fill_small_holes(Vq, Q, boundary)
    assert n3 == 0 and len(out3) == 16


def test_valence_two_vertices_are_merged_away():
    from crosslift.quad.repair import remove_valence_two

    Vq, Q = plane_grid(2)
    # split the centre vertex 4's ... build a valence-2 vertex: quads [v,a,b,c] and [v,c,d,a]
    Q2 = np.array([[9, 0, 1, 2], [9, 2, 3, 0]])
    out, n = remove_valence_two(Q2, 10, np.zeros(10, dtype=bool))
    assert n == 1 and out.tolist() == [[0, 1, 2, 3]]
    # a valence-2 vertex on the boundary stays
    out, n = remove_valence_two(Q2, 10, np.ones(10, dtype=bool))
    assert n == 0 and len(out) == 2


def test_overlapping_squares_are_dropped_and_the_gap_closed():
    from crosslift.quad.repair import drop_overlaps, fill_small_holes

    Vq, Q = plane_grid(4)
    boundary = (Vq[:, 0] == 0) | (Vq[:, 0] == 4) | (Vq[:, 1] == 0) | (Vq[:, 1] == 4)
    doubled = np.concatenate([Q, Q[[5]]])  # square 5 twice: its edges are used twice
    assert not check_quad_mesh(doubled, len(Vq))["oriented"]
    kept, n = drop_overlaps(doubled, len(Vq))
    assert n == 2 and len(kept) == 15
    out, _ = fill_small_holes(Vq, kept, boundary)
    assert len(out) == 16 and check_quad_mesh(out, len(Vq))["manifold"]


def test_two_holes_touching_at_a_vertex_are_both_closed():
    from crosslift.quad.repair import fill_small_holes

    Vq, Q = plane_grid(4)
    boundary = (Vq[:, 0] == 0) | (Vq[:, 0] == 4) | (Vq[:, 1] == 0) | (Vq[:, 1] == 4)
    # squares (1,1) and (2,2) share only the vertex (2,2): a pinch
    pinched = np.delete(Q, [5, 10], axis=0)
    assert not check_quad_mesh(pinched, len(Vq))["vertex_manifold"]
    out, n = fill_small_holes(Vq, pinched, boundary)
    assert n == 2 and len(out) == 16 and check_quad_mesh(out, len(Vq))["manifold"]


def test_a_vertex_just_inside_the_boundary_is_handed_back_to_go_onto_it():
    from crosslift.quad.repair import fill_small_holes

    Vq, Q = plane_grid(4)
    x = int(np.flatnonzero((Vq[:, 0] == 2) & (Vq[:, 1] == 4))[0])
    Vq[x, 1] = 3.6  # a fold beside the boundary pulled the grid vertex inside
    boundary = (Vq[:, 0] == 0) | (Vq[:, 0] == 4) | (Vq[:, 1] == 0) | (Vq[:, 1] == 4)
    assert not boundary[x]
    snap = []
    out, n = fill_small_holes(Vq, Q, boundary, snap)
    # it shares a quad with both boundary neighbours: no merge, no new quad, moved by the caller
    assert snap == [x] and n == 1 and np.array_equal(out, Q)


def test_a_fourteen_edge_hole_is_closed():
    from crosslift.quad.repair import fill_small_holes

    Vq, Q = plane_grid(7)
    boundary = (Vq[:, 0] == 0) | (Vq[:, 0] == 7) | (Vq[:, 1] == 0) | (Vq[:, 1] == 7)
    cx, cy = Vq[Q].mean(1)[:, 0], Vq[Q].mean(1)[:, 1]
    block = (cx > 1) & (cx < 5) & (cy > 2) & (cy < 5)  # 4 x 3 squares: a 14-edge hole
    assert block.sum() == 12
    out, n = fill_small_holes(Vq, Q[~block], boundary)
    assert n == 1 and check_quad_mesh(out, len(Vq))["manifold"]
    val, bnd, used = vertex_valences(out, len(Vq))
    assert not np.any(bnd & ~boundary)  # closed: only the outer border is boundary
    assert face_scaled_jacobian(Vq, out).min() > -1e-12


def test_pinched_vertices_are_split_into_one_per_fan():
    from crosslift.quad.repair import split_pinched_vertices

    # two 2 x 2 patches touching at one corner: vertex 4 of the first is vertex 0 of the second
    Vq, Q = plane_grid(2)
    V2 = Vq + [2.0, 2.0, 0.0]
    shared = 8  # (2, 2) of the first patch = (0, 0) of the second
    Q2 = np.where(Q == 0, shared, Q + 9)
    Qall = np.concatenate([Q, Q2])
    k = 18
    assert not check_quad_mesh(Qall, k)["vertex_manifold"]
    out, parent = split_pinched_vertices(Qall, k)
    assert check_quad_mesh(out, len(parent))["manifold"]
    assert len(parent) == k + 1 and parent[k] == shared
    # the first fan keeps the vertex, the second uses the copy; nothing else changes
    assert np.array_equal(out[:4], Q) and np.sum(out == k) == 1 and np.sum(out == shared) == 1
    Vall = np.concatenate([Vq, V2])[parent]
    assert face_scaled_jacobian(Vall, out).min() > 0.99
