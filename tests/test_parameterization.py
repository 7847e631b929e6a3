"""Seamless parameterization: analytic cases (plane, cylinder, torus, sphere), the quad size of
the paper's appendix, and errors."""

import numpy as np
import pytest

from crosslift.core.geometry import directions_to_power
from crosslift.errors import InputError, TimeLimitError
from crosslift.field.power_field import smoothest_field
from crosslift.quad.seamless import parameterize
from crosslift.quad.size import quad_size, target_edge_length


def grid_square(n=12, size=1.0):
    x, y = np.meshgrid(np.linspace(0, size, n + 1), np.linspace(0, size, n + 1))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return V, F


def cylinder(n_around=32, n_height=8, radius=1.0, height=2.0):
    t = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(0, height, n_height + 1)
    T, Z = np.meshgrid(t, z)
    V = np.c_[radius * np.cos(T.ravel()), radius * np.sin(T.ravel()), Z.ravel()]
    idx = np.arange(len(V)).reshape(n_height + 1, n_around)
    nxt = np.roll(idx, -1, axis=1)
    a, b, c, d = idx[:-1].ravel(), nxt[:-1].ravel(), nxt[1:].ravel(), idx[1:].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return V, F


def torus(n_major=48, n_minor=24, R=2.0, r=0.7):
    p = np.linspace(0, 2 * np.pi, n_major, endpoint=False)
    q = np.linspace(0, 2 * np.pi, n_minor, endpoint=False)
    P, Qq = np.meshgrid(p, q, indexing="ij")
    V = np.c_[((R + r * np.cos(Qq)) * np.cos(P)).ravel(), ((R + r * np.cos(Qq)) * np.sin(P)).ravel(),
              (r * np.sin(Qq)).ravel()]
    idx = np.arange(len(V)).reshape(n_major, n_minor)
    i1 = np.roll(idx, -1, axis=0)
    j1 = np.roll(idx, -1, axis=1)
    ij1 = np.roll(i1, -1, axis=1)
    a, b, c, d = idx.ravel(), i1.ravel(), ij1.ravel(), j1.ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return V, F


def icosphere(sub=3):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=sub)
    return np.asarray(s.vertices, float), np.asarray(s.faces, np.int64)


def constant_field(V, F, d):
    return directions_to_power(V, F, np.tile(np.asarray(d, float), (len(F), 1)))


def test_square_grid_map_is_affine_and_integer_on_the_boundary():
    V, F = grid_square()
    p = parameterize(V, F, constant_field(V, F, [1, 0, 0]), h=0.1)
    uv = p.uv
    # grad u = x / h, grad v = y / h: uv is an affine image of xy with unit Jacobian / h
    xy = V[F][..., :2]
    d_uv = (uv - uv[:, :1]).reshape(-1, 2)
    d_xy = (xy - xy[:, :1]).reshape(-1, 2)
    assert np.allclose(d_uv, d_xy / 0.1, atol=1e-6)
    assert len(p.singular_vertices) == 0
    assert not p.flipped.any()
    # boundary vertices lie on integer iso-lines: x = 0 and 1 -> u integer, y = 0, 1 -> v integer
    on_x = np.isclose(xy[..., 0], 0) | np.isclose(xy[..., 0], 1)
    assert np.allclose(uv[..., 0][on_x], np.round(uv[..., 0][on_x]), atol=1e-6)


def test_cylinder_seam_transition_is_integer():
    V, F = cylinder()
    p = parameterize(V, F, constant_field(V, F, [0, 0, 1]), h=2 * np.pi / 20)
    assert p.diagnostics["seam_error"] < 1e-8
    cut = p.edge_translation[p.edge_translation != 0]
    assert len(cut) > 0
    assert np.allclose(cut.real, np.round(cut.real)) and np.allclose(cut.imag, np.round(cut.imag))
    # going once around is exactly 20 quads (2 pi / h) of the coordinate across the axis
    assert np.allclose(np.sort(np.abs(np.abs(cut) - 20)), 0, atol=1e-9)


def test_sphere_smoothest_field_has_eight_quarter_singularities_on_integer_points():
    V, F = icosphere(3)
    r = smoothest_field(V, F)
    p = parameterize(V, F, r.field)
    assert len(p.singular_vertices) == 8
    assert np.allclose(p.singular_indices, 0.25)
    assert p.diagnostics["singular_offgrid"] < 1e-9
    assert p.diagnostics["seam_error"] < 1e-8
    # Poincare-Hopf on the combed matchings: indices sum to chi = 2
    assert np.isclose(p.singular_indices.sum(), 2.0)


def test_torus_principal_field_is_singularity_free():
    V, F = torus()
    c = V[F].mean(1)
    d = np.c_[-c[:, 1], c[:, 0], np.zeros(len(c))]
    p = parameterize(V, F, directions_to_power(V, F, d), h=0.35)
    assert len(p.singular_vertices) == 0
    assert not p.flipped.any()
    assert p.diagnostics["seam_error"] < 1e-8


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


def test_errors():
    V, F = grid_square(4)
    with pytest.raises(InputError, match="faces"):
        parameterize(V, F, np.ones(3, complex))
    with pytest.raises(InputError, match="NaN"):
        parameterize(V, F, np.full(len(F), np.nan + 0j))
    with pytest.raises(InputError, match="scale"):
        quad_size(V, F, -1)
    Vs, Fs = icosphere(3)
    with pytest.raises(TimeLimitError, match="time limit"):
        parameterize(Vs, Fs, smoothest_field(Vs, Fs).field, time_limit=1e-9)


def annulus(n_r=12, n_t=64, r0=1.0, r1=3.0):
    r = np.geomspace(r0, r1, n_r + 1)
    t = np.linspace(0, 2 * np.pi, n_t, endpoint=False)
    R, T = np.meshgrid(r, t, indexing="ij")
    V = np.c_[(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel(), np.zeros(R.size)]
    idx = np.arange(len(V)).reshape(n_r + 1, n_t)
    nxt = np.roll(idx, -1, axis=1)
    a, b, c, d = idx[:-1].ravel(), idx[1:].ravel(), nxt[1:].ravel(), nxt[:-1].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return V, F


def test_conformal_scale_of_the_radial_field_is_one_over_r():
    # the radial cross field on a flat annulus integrates conformally to log z: |grad u| = 1/r
    from crosslift.core.geometry import edge_transport, tangent_basis
    from crosslift.core.topology import edge_topology
    from crosslift.quad.curl import conformal_scale

    V, F = annulus()
    c = V[F].mean(1)
    P = directions_to_power(V, F, np.c_[c[:, 0], c[:, 1], np.zeros(len(c))])
    topo = edge_topology(F, len(V))
    bx, by, _ = tangent_basis(V, F)
    ef, eg = edge_transport(V, F, topo, bx, by)
    ei = np.flatnonzero(topo.interior)
    u = np.exp(1j * np.angle(P) / 4)
    w = np.conj(u[topo.edge_faces[ei, 1]]) * eg * u[topo.edge_faces[ei, 0]] * np.conj(ef)
    rho = np.angle(w * 1j ** (-np.round(np.angle(w) / (np.pi / 2))))
    s = conformal_scale(V, F, topo, ei, rho, clamp=100.0)
    r = np.linalg.norm(c, axis=1)
    prod = s * r
    assert np.std(prod) / np.mean(prod) < 0.05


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
