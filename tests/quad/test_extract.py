"""Quad extraction: regular grids on the plane, cylinder and torus, the eight valence-3 vertices of
the sphere's cube field, an open wavy patch."""

import numpy as np
import pytest

from crosslift.core.geometry import directions_to_power
from crosslift.core.topology import edge_topology, vertex_valences
from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.field.power_field import smoothest_field
from crosslift.quad.extract import (
    barycentric,
    compact,
    corner_keys,
    drop_degenerate_squares,
    extract_quads,
    quad_centres,
    walk,
)
from crosslift.quad.seamless import parameterize
from quad.helpers import (
    assert_valid,
    cylinder,
    grid_square,
    icosphere,
    interior_valences,
    torus,
)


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
    # without the corner-angle step (quad.relax.square_quads): the same quads, a lower mean SJ
    plain = extract_quads(p, square_sweeps=0)
    before = face_scaled_jacobian(plain.Vq, plain.Q)
    assert np.array_equal(plain.Q, q.Q) and sj.mean() > before.mean() + 2e-4 and sj.min() >= before.min()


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
    on_edge = ((np.abs(P[:, 0]) < 1e-9) | (np.abs(P[:, 0] - 1) < 1e-9)
               | (np.abs(P[:, 1]) < 1e-9) | (np.abs(P[:, 1] - 1) < 1e-9))
    assert on_edge.all()


def flat_param(n=6, h=1.0 / 3):
    V, F = grid_square(n)
    return parameterize(V, F, directions_to_power(V, F, np.tile([1.0, 0, 0], (len(F), 1))), h=h)


def test_quad_centres_are_the_half_integer_points_of_the_positive_triangles():
    p = flat_param()
    uvc = p.uv_complex
    face, centre = quad_centres(uvc, np.arange(len(p.F)))
    # a 3 x 3 grid of unit squares: nine centres, each found in one or two triangles (its
    # centre may lie on the diagonal both triangles share)
    u0 = np.round(uvc.real.min()), np.round(uvc.imag.min())
    cells = set(zip(np.floor(centre.real - u0[0]).astype(int), np.floor(centre.imag - u0[1]).astype(int)))
    assert cells == {(i, j) for i in range(3) for j in range(3)}
    assert np.allclose(centre - np.floor(centre.real) - 1j * np.floor(centre.imag), 0.5 + 0.5j)
    lam = barycentric(uvc[face], centre)
    assert np.all(lam >= -1e-12)


def test_corner_keys_name_one_element_from_every_chart_and_round_trip_to_the_surface():
    V, F = cylinder(n_around=12, n_height=3)
    p = parameterize(V, F, directions_to_power(V, F, np.tile([0, 0, 1.0], (len(F), 1))), h=2 * np.pi / 12)
    uvc = p.uv_complex
    topo = edge_topology(F, len(V))
    vgroup = np.arange(len(V))
    m = len(F)
    # every corner of every face (a mesh vertex), seen from each face that holds it
    f = np.repeat(np.arange(m), 3)
    j = np.tile(np.arange(3), m)
    ok = np.ones(len(f), bool)
    key, lam, ef = corner_keys(uvc, F, topo.face_edges, vgroup, f, uvc[f, j], ok, 1e-6)
    assert np.all(key[:, 0] == 0) and np.array_equal(key[:, 1], F[f, j])
    assert np.allclose(np.einsum("wk,wkd->wd", lam, V[F[ef]]), V[F[f, j]])
    # the midpoint of every interior edge, from both faces (across the seam too)
    ei = np.flatnonzero(topo.interior)
    keys, points = [], []
    for side in (0, 1):
        fs = topo.edge_faces[ei, side]
        loc = np.argmax(topo.face_edges[fs] == ei[:, None], axis=1)
        mid = 0.5 * (uvc[fs, loc] + uvc[fs, (loc + 1) % 3])
        k_, lam_, ef_ = corner_keys(uvc, F, topo.face_edges, vgroup, fs, mid, np.ones(len(fs), bool), 1e-6)
        keys.append(k_)
        points.append(np.einsum("wk,wkd->wd", lam_, V[F[ef_]]))
    assert np.array_equal(keys[0], keys[1])
    assert np.all(keys[0][:, 0] == 1) and np.array_equal(keys[0][:, 1], ei) and np.all(keys[0][:, 2] == 2**23)
    assert np.allclose(points[0], points[1])
    assert np.allclose(points[0], V[topo.edges[ei]].mean(1))


def test_walks_cross_the_seam_with_the_transition_function():
    V, F = cylinder(n_around=24, n_height=4)
    h = 2 * np.pi / 12
    p = parameterize(V, F, directions_to_power(V, F, np.tile([0, 0, 1.0], (len(F), 1))), h=h)
    uvc = p.uv_complex
    # start at the centroid of every face and walk 14 units around the axis: more than once
    # around (12 units), so every walk crosses the seam
    start = uvc.mean(1)
    across = 1j if np.ptp(uvc.imag) > np.ptp(uvc.real) else 1.0
    end_face, end_uv, carried = walk(p, np.arange(len(F)), start, start + 14 * across, carry=start)
    assert np.all(end_face >= 0)
    assert np.all(barycentric(uvc[end_face], end_uv).min(1) >= -1e-9)
    # the point reached is 14 / 12 of the way around: on the surface, the start turned by 60 degrees
    P0 = np.einsum("fk,fkd->fd", barycentric(uvc, start), V[F])
    P1 = np.einsum("wk,wkd->wd", barycentric(uvc[end_face], end_uv), V[F[end_face]])
    ang = np.angle((P1[:, 0] + 1j * P1[:, 1]) / (P0[:, 0] + 1j * P0[:, 1]))
    assert np.allclose(np.abs(ang), np.pi / 3, atol=0.02)
    assert np.allclose(P1[:, 2], P0[:, 2])
    # the carried start went through the same transitions: it is 14 units behind the end
    assert np.allclose(np.abs(end_uv - carried), 14)


def test_degenerate_and_duplicate_squares_are_dropped_and_unused_vertices_compacted():
    Q = np.array([[0, 1, 2, 3], [2, 3, 0, 1], [4, 5, 5, 6], [1, 7, 8, 2]])
    Q2, n_degenerate = drop_degenerate_squares(Q)
    assert n_degenerate == 1
    assert Q2.tolist() == [[0, 1, 2, 3], [1, 7, 8, 2]]
    pos = np.arange(9.0)[:, None] * [1.0, 0, 0]
    Q3, pos3 = compact(Q2, 9, pos)
    assert Q3.max() == len(pos3) - 1 == 5
    assert np.array_equal(pos3[Q3], pos[Q2])



def test_grid_vertices_on_held_feature_edges_stay_and_the_others_square_up():
    from crosslift.examples import barber_pole
    from crosslift.field.constraints import sharp_edge_constraints
    from crosslift.field.power_field import PowerFieldSolver

    # the capped cylinder with its two rims held on grid lines by the map
    V, F, _, _ = barber_pole(sections=48, rings=24)
    hf, hv, edges = sharp_edge_constraints(V, F, 35.0)
    power = PowerFieldSolver(V, F).solve(hard_faces=hf, hard_values=hv).field
    p = parameterize(V, F, power, h=0.25, feature_edges=edge_topology(F, len(V)).edges[edges])
    q, plain = extract_quads(p), extract_quads(p, square_sweeps=0)
    rim = np.flatnonzero(np.isclose(np.abs(plain.Vq[:, 2] - V[:, 2].mean()), np.ptp(V[:, 2]) / 2, atol=1e-3)
                         & (np.linalg.norm(plain.Vq[:, :2], axis=1) > 0.9 * np.abs(V[:, :2]).max()))
    assert len(rim) > 20
    assert np.array_equal(q.Vq[rim], plain.Vq[rim])
    sj, sj0 = face_scaled_jacobian(q.Vq, q.Q), face_scaled_jacobian(plain.Vq, plain.Q)
    assert sj.mean() > sj0.mean() and sj.min() >= sj0.min()


def _toy_walks(n):
    from types import SimpleNamespace

    return SimpleNamespace(face=np.arange(n) % 5, entered=np.full(n, -1), p=np.zeros(n, complex),
                           t=np.arange(n) * (1 + 1j), cr=np.zeros(n, complex), failed=np.zeros(n, bool))


def _toy_step(st, active):
    """A walk's own state decides its next one: faces go round a cycle of 5 (with a point
    rotating by i each step: period 20 in the state), walk 0 drifts (never repeats)."""
    st.face[active] = (st.face[active] + 1) % 5
    st.entered[active] = st.face[active] % 3
    st.p[active] = 1j * st.p[active] + 0.5
    st.t[active] = 1j * st.t[active]
    st.cr[active] = st.cr[active] + np.where(active == 0, 1.0, 0.0)


@pytest.mark.parametrize("max_steps", [100, 137])
def test_cycling_walks_end_in_the_state_the_step_limit_leaves(max_steps):
    from crosslift.quad.extract import _drop_cycles

    slow, fast = _toy_walks(4), _toy_walks(4)
    active = np.arange(4)
    for _ in range(max_steps):
        _toy_step(slow, active)
    seen, active = {}, np.arange(4)
    for k in range(max_steps):
        _toy_step(fast, active)
        active = _drop_cycles(fast, active, k, max_steps, seen)
    assert active.tolist() == [0]  # the drifting walk is never dropped
    assert fast.failed.tolist() == [False, True, True, True]
    for name in ("face", "entered", "p", "t", "cr"):
        assert np.array_equal(getattr(fast, name), getattr(slow, name)), name
