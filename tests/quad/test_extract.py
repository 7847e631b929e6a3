"""Quad extraction: regular grids on the plane, cylinder and torus, the eight valence-3 vertices of
the sphere's cube field, an open wavy patch."""

import numpy as np

from crosslift.core.topology import vertex_valences
from crosslift.field.power_field import directions_to_power, smoothest_field
from crosslift.quad.extract import extract_quads
from crosslift.quad.seamless import parameterize
from quad.helpers import assert_valid, cylinder, grid_square, icosphere, interior_valences, torus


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


def test_two_triangle_square_with_only_integer_unknowns():
    # all four vertices are boundary corners: nothing continuous is left to solve
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    p = parameterize(V, F, np.ones(2, complex), target_quads=4)
    q = extract_quads(p)
    sj = assert_valid(q)
    assert len(q.Q) == 4 and np.allclose(sj, 1.0)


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
