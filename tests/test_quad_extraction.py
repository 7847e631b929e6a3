"""Quad extraction: regular grids on the plane, cylinder and torus, the 8 valence-3 vertices of
the cube-like sphere field, and manifold / orientation checks of every result."""

import numpy as np
import pytest
from test_parameterization import cylinder, grid_square, icosphere, torus

from crosslift.core.geometry import directions_to_power
from crosslift.core.topology import vertex_valences
from crosslift.evaluate.quality import face_scaled_jacobian, manifoldness
from crosslift.field.power_field import smoothest_field
from crosslift.quad.extract import extract_quads
from crosslift.quad.quadmesh import check_quad_mesh
from crosslift.quad.seamless import parameterize


def assert_valid(q):
    """Pure quad, manifold and consistently oriented (own check and crosslift.metrics)."""
    assert q.is_pure_quad and q.Q.shape[1] == 4 and len(q.Q) > 0
    assert q.is_manifold, q.diagnostics
    man = manifoldness(q.Q, len(q.Vq))
    assert man["edge_manifold"] and man["vertex_manifold"] and man["oriented"]
    # orientation agrees with the input: quad normals point like the surface normals
    return face_scaled_jacobian(q.Vq, q.Q)


def interior_valences(q):
    val, boundary, used = vertex_valences(q.Q, len(q.Vq))
    return val[used & ~boundary], val[used & boundary]


def test_square_gives_a_regular_grid():
    V, F = grid_square(12)
    p = parameterize(V, F, directions_to_power(V, F, np.tile([1.0, 0, 0], (len(F), 1))), h=0.1)
    q = extract_quads(p)
    sj = assert_valid(q)
    assert len(q.Q) == 100
    assert np.allclose(sj, 1.0)
    inner, bnd = interior_valences(q)
    assert np.all(inner == 4)
    assert np.sum(bnd == 2) == 4 and np.all((bnd == 3) | (bnd == 2))
    # vertices on the input plane and on the 0.1 lattice
    assert np.allclose(q.Vq[:, 2], 0)
    assert np.allclose(q.Vq[:, :2] * 10, np.round(q.Vq[:, :2] * 10), atol=1e-6)


def test_cylinder_gives_rings_of_quads():
    V, F = cylinder(n_around=40, n_height=10, height=2.0)
    h = 2 * np.pi / 24
    p = parameterize(V, F, directions_to_power(V, F, np.tile([0, 0, 1.0], (len(F), 1))), h=h)
    q = extract_quads(p)
    sj = assert_valid(q)
    inner, bnd = interior_valences(q)
    assert np.all(inner == 4) and np.all(bnd == 3)
    # rings: vertex heights take few distinct values, 24 vertices on each
    z = np.round(q.Vq[:, 2], 6)
    levels, counts = np.unique(z, return_counts=True)
    assert np.all(counts == 24)
    assert len(q.Q) == 24 * (len(levels) - 1)
    assert sj.min() > 0.9


def test_torus_gives_a_regular_grid():
    V, F = torus()
    c = V[F].mean(1)
    d = np.c_[-c[:, 1], c[:, 0], np.zeros(len(c))]
    p = parameterize(V, F, directions_to_power(V, F, d), h=0.35)
    q = extract_quads(p)
    sj = assert_valid(q)
    inner, bnd = interior_valences(q)
    assert len(bnd) == 0 and np.all(inner == 4)
    assert sj.min() > 0.8
    # closed genus 1: V - E + F = 0
    E = len(np.unique(np.sort(np.c_[q.Q.ravel(), np.roll(q.Q, -1, 1).ravel()], axis=1), axis=0))
    assert len(q.Vq) - E + len(q.Q) == 0


def test_sphere_cube_field_has_exactly_eight_valence_three_vertices():
    V, F = icosphere(4)
    p = parameterize(V, F, smoothest_field(V, F).field)
    q = extract_quads(p)
    sj = assert_valid(q)
    inner, bnd = interior_valences(q)
    assert len(bnd) == 0
    assert np.sum(inner == 3) == 8 and np.all((inner == 3) | (inner == 4))
    assert sj.min() > 0.5
    # vertices on the input surface (the unit sphere, up to the chordal error of its triangles)
    assert np.all(np.abs(np.linalg.norm(q.Vq, axis=1) - 1) < 0.01)


def test_check_quad_mesh_finds_defects():
    good = np.array([[0, 1, 4, 3], [1, 2, 5, 4]])
    assert check_quad_mesh(good, 6)["manifold"]
    flipped = np.array([[0, 1, 4, 3], [1, 4, 5, 2]])  # shares 1->4 in the same direction
    r = check_quad_mesh(flipped, 6)
    assert not r["oriented"] and r["misoriented_edges"] == 1
    fin = np.array([[0, 1, 2, 3], [1, 0, 4, 5], [0, 1, 6, 7]])
    r = check_quad_mesh(fin, 8)
    assert not r["edge_manifold"] and r["nonmanifold_edges"] == 1
    bowtie = np.array([[0, 1, 2, 3], [0, 4, 5, 6]])
    r = check_quad_mesh(bowtie, 7)
    assert not r["vertex_manifold"] and r["nonmanifold_vertices"] == 1


def plane_grid(n=4):
    x, y = np.meshgrid(np.arange(n + 1, dtype=float), np.arange(n + 1, dtype=float))
    Vq = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    Q = np.c_[idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]
    return Vq, Q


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


def test_two_triangle_square_with_only_integer_unknowns():
    # all four vertices are boundary corners: nothing continuous is left to solve
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    p = parameterize(V, F, np.ones(2, complex), target_quads=4)
    q = extract_quads(p)
    sj = assert_valid(q)
    assert len(q.Q) == 4 and np.allclose(sj, 1.0)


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


def test_open_wavy_patch_gives_quads_without_holes():
    # a height field over the unit square: open, four boundary corners, a fold beside the border
    x, y = np.meshgrid(np.linspace(0, 1, 30), np.linspace(0, 1, 30))
    V = np.c_[x.ravel(), y.ravel(), 0.1 * np.sin(6 * x.ravel()) * np.cos(4 * y.ravel())]
    idx = np.arange(900).reshape(30, 30)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    from crosslift.mesh.load import from_arrays
    from crosslift.pipeline import FieldOptions, geometric_field

    m = from_arrays(V, F)
    power = geometric_field(m, "curvature", FieldOptions()).power
    q = extract_quads(parameterize(m.V, m.F, power))
    sj = assert_valid(q)
    assert not q.has_holes and sj.min() > 0
    # every quad-boundary vertex lies on the input boundary
    val, bnd, used = vertex_valences(q.Q, len(q.Vq))
    P = q.Vq[bnd]
    on_edge = (np.abs(P[:, 0]) < 1e-9) | (np.abs(P[:, 0] - 1) < 1e-9) | (np.abs(P[:, 1]) < 1e-9) | (np.abs(P[:, 1] - 1) < 1e-9)
    assert on_edge.all()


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
