"""Integer unknowns (MIQ steps 3-4): exact elimination, greedy rounding, stiffening, and integer
singular vertices in the final map."""

import itertools

import numpy as np
import pytest

from crosslift.field.power_field import smoothest_field
from crosslift.progress import Deadline
from crosslift.quad.rounding import Eliminator, greedy_round, stiffen
from crosslift.quad.seamless import parameterize
from quad.helpers import icosphere, shared_mesh


def test_eliminator_satisfies_every_constraint_and_keeps_integer_unknowns_integer():
    # x0, x1 continuous; x2..x5 integer; constraints with small integer coefficients
    is_int = np.array([False, False, True, True, True, True])
    cons = [[(0, 1.0), (2, -1.0), (3, -1.0)], [(2, 1.0), (4, -1.0)], [(1, 1.0), (0, 1.0), (5, 1.0)],
            [(3, 1.0), (5, -1.0), (4, 1.0)], [(2, 1.0), (4, -1.0)]]  # the last repeats the second
    el = Eliminator(is_int)
    for c in cons:
        el.add(c)
    P, free = el.matrix(len(is_int))
    rng = np.random.default_rng(1)
    for _ in range(5):
        z = rng.integers(-5, 5, len(free)).astype(float)
        z[~is_int[free]] = rng.normal(size=int((~is_int[free]).sum()))
        x = P @ z
        for c in cons:
            assert abs(sum(coef * x[v] for v, coef in c)) < 1e-12
        # integer unknowns come out integer whenever the free integer unknowns are
        assert np.allclose(x[is_int], np.round(x[is_int]), atol=0)
    assert el.nonintegral == 0
    # rows of integer unknowns use integer coefficients of integer free unknowns only
    rows = P.toarray()[is_int]
    assert np.all(rows[:, ~is_int[free]] == 0) and np.all(rows == np.round(rows))


def test_greedy_rounding_of_a_separable_energy_rounds_each_unknown():
    S = np.diag([1.0, 2.0, 4.0])
    r = np.array([0.3, 2.9, -6.2])
    z = greedy_round(S, r, Deadline(None), ridge=0.0)
    assert np.array_equal(z, np.round(r / np.diag(S)))


def test_greedy_rounding_fixes_the_nearest_first_and_reoptimises_the_rest():
    S = np.array([[2.0, 1.0], [1.0, 2.0]])
    r = np.array([2.2, 1.1])
    z0 = np.linalg.solve(S, r)  # (1.1, 0.0): x1 is already integer and is fixed first
    z = greedy_round(S, r, Deadline(None), ridge=0.0)
    i = int(np.argmin(np.abs(z0 - np.round(z0))))
    j = 1 - i
    # the other unknown is the rounded conditional optimum given the first
    assert z[i] == np.round(z0[i])
    assert z[j] == np.round((r[j] - S[j, i] * z[i]) / S[j, j])
    # and no integer point nearby has lower energy here
    energy = lambda x: 0.5 * x @ S @ x - r @ x  # noqa: E731
    best = min(itertools.product(range(-3, 4), repeat=2), key=lambda x: energy(np.array(x, float)))
    assert energy(z) == pytest.approx(energy(np.array(best, float)))


def test_stiffening_weighs_flipped_faces_and_their_neighbours():
    f0, f1 = np.array([0, 1, 2]), np.array([1, 2, 3])  # a strip of four faces
    w = stiffen(np.ones(4), np.array([False, True, False, False]), f0, f1)
    assert np.array_equal(w, [3.0, 6.0, 3.0, 1.0])
    assert stiffen(np.full(4, 9e3), np.ones(4, bool), f0, f1).max() == 1e4


@pytest.mark.parametrize("surface", ["sphere", "3holes"])
def test_singular_vertices_land_exactly_on_integer_points(surface, request):
    if surface == "sphere":
        V, F = icosphere(3)
        kw = {}
    else:
        m = shared_mesh(request.getfixturevalue("shared_meshes"), "3holes.off")
        V, F, kw = m.V, m.F, dict(target_quads=1000)
    p = parameterize(V, F, smoothest_field(V, F).field, **kw)
    assert len(p.singular_vertices) > 0
    corners = np.isin(p.F, p.singular_vertices)
    uv = p.uv[corners]
    assert np.array_equal(uv, np.round(uv))
    # translations across the cut are integers, exactly
    t = p.edge_translation
    assert np.array_equal(t, np.round(t.real) + 1j * np.round(t.imag))
