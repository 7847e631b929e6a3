"""Quad extraction: regular grids on the plane, cylinder and torus, the 8 valence-3 vertices of
the cube-like sphere field, and manifold / orientation checks of every result."""

import numpy as np
import pytest

from crosslift.fields import directions_to_power, smoothest_field
from crosslift.metrics import face_scaled_jacobian, manifoldness, vertex_valences
from crosslift.parameterization import parameterize
from crosslift.quad_extraction import check_quad_mesh, extract_quads

from test_parameterization import cylinder, grid_square, icosphere, torus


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
