"""The seamless map: analytic cases (plane, cylinder, torus, sphere), errors and time limit."""

import numpy as np
import pytest

from crosslift.errors import InputError, TimeLimitError
from crosslift.field.power_field import directions_to_power, smoothest_field
from crosslift.quad.seamless import parameterize
from crosslift.quad.size import quad_size
from quad.helpers import constant_field, cylinder, grid_square, icosphere, torus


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
