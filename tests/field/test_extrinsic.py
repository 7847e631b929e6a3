"""Extrinsic smoothness (Instant Meshes' energy) of face-based cross fields (issue 19)."""

import numpy as np
import pytest
import synthetic
import trimesh

from crosslift.core.geometry import directions_to_power, face_normals, tangent_basis
from crosslift.core.topology import edge_topology
from crosslift.errors import InputError
from crosslift.field.extrinsic import ExtrinsicSmoother, color_faces, extrinsic_field, smoothed_normals
from crosslift.field.power_field import PowerFieldSolver, rosy_angle_difference, smoothest_field
from crosslift.mesh.load import from_arrays
from crosslift.pipeline import FieldOptions, geometric_field


def errors_deg(a, b):
    return np.rad2deg(rosy_angle_difference(a, b))


def axis_power(V, F, d=(0, 0, 1.0)):
    n = face_normals(V, F)
    d = np.tile(np.asarray(d, float), (len(F), 1))
    return directions_to_power(V, F, d - np.einsum("ij,ij->i", d, n)[:, None] * n)


def grid(k=12):
    """A flat k x k square of triangles in the xy plane."""
    x, y = np.meshgrid(np.linspace(0, 1, k + 1), np.linspace(0, 1, k + 1))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    a = (i * (k + 1) + j).ravel()
    F = np.r_[np.c_[a, a + 1, a + k + 2], np.c_[a, a + k + 2, a + k + 1]]
    return V, F


def brute_energy(V, F, power):
    """The energy written out: every interior edge, every pair of representatives, in space."""
    topo = edge_topology(F, len(V))
    bx, by, nrm = tangent_basis(V, F)
    from crosslift.core.geometry import dual_edge_weights

    w = dual_edge_weights(V, F, topo)
    u = np.exp(1j * np.angle(power) / 4)
    o = u.real[:, None] * bx + u.imag[:, None] * by
    reps = [o, np.cross(nrm, o), -o, -np.cross(nrm, o)]
    total = 0.0
    for e, (f, g) in enumerate(topo.edge_faces[topo.interior]):
        total += w[e] * min(np.sum((reps[k][f] - reps[q][g]) ** 2) for k in range(4) for q in range(4))
    return total


def test_energy_is_the_minimum_over_representative_pairs_in_space():
    s = trimesh.creation.icosphere(2)
    V, F = np.asarray(s.vertices), np.asarray(s.faces)
    power = np.exp(1j * np.random.default_rng(1).uniform(-np.pi, np.pi, len(F)))
    assert ExtrinsicSmoother(V, F).energy(power) == pytest.approx(brute_energy(V, F, power), rel=1e-10)


def test_colouring_is_proper_with_at_most_four_colours():
    s = trimesh.creation.icosphere(3)
    topo = edge_topology(s.faces)
    f, g = topo.edge_faces[topo.interior].T
    c = color_faces(f, g, len(s.faces), seed=3)
    assert np.all(c[f] != c[g]) and c.min() == 0 and c.max() <= 3


def test_cylinder_field_follows_the_axis_without_any_constraint():
    V, F = synthetic.open_cylinder(48, 24, 1.0, 3.0)
    ax = axis_power(V, F)
    # developable: the axis field and any constant turn of it are equally smooth intrinsically
    # (both ~0), so the intrinsic smoothest field is free to sit at 45 degrees ...
    sol = PowerFieldSolver(V, F)
    L = sol.smoothness_matrix()
    turned = ax * np.exp(4j * np.deg2rad(30))
    intrinsic = [float(np.real(np.vdot(x, L @ x))) for x in (ax, turned)]
    assert max(intrinsic) < 1e-8
    sm = ExtrinsicSmoother(V, F)
    # ... while extrinsically only the axis (or the circumference) costs nothing
    assert sm.energy(ax) < 1e-9 and sm.energy(turned) > 1.0
    for start in (turned, smoothest_field(V, F).field):
        r = sm.smooth(start, sweeps=500, linear_steps=10, tol=1e-9)
        assert errors_deg(r.power, ax).max() < 0.5
        assert r.energy[-1] < 1e-6 * r.energy[0]


def test_pipeline_extrinsic_smooth_prior_on_a_cylinder():
    m = from_arrays(*synthetic.open_cylinder(48, 24, 1.0, 3.0))
    fr = geometric_field(m, "smooth", FieldOptions(smoothness="extrinsic", extrinsic_sweeps=500))
    assert np.percentile(errors_deg(fr.power, axis_power(m.V, m.F)), 95) < 1.0
    d = fr.diagnostics["extrinsic"]
    assert d["energy"] < d["energy_intrinsic_field"] and not np.any(fr.indices != 0)


def test_plane_constant_fields_stay_and_noise_goes():
    V, F = grid(12)
    const = axis_power(V, F, (np.cos(0.3), np.sin(0.3), 0.0))  # constant in space (the bases differ)
    sm = ExtrinsicSmoother(V, F)
    r = sm.smooth(const, sweeps=50)
    assert sm.energy(const) < 1e-12 and errors_deg(r.power, const).max() < 1e-6
    # on a plane the extrinsic and intrinsic energies agree: both smooth a noisy start towards a
    # constant field
    rng = np.random.default_rng(0)
    noisy = const * np.exp(4j * np.deg2rad(rng.uniform(-20, 20, len(F))))
    r = sm.smooth(noisy, sweeps=2000, linear_steps=10, tol=1e-12)
    # constant in space: the same turn from the constant field on every face
    rel = r.power * np.conj(const)
    err = errors_deg(rel, rel[0])
    assert err.max() < 0.5 and r.energy[-1] < 1e-4 * r.energy[0]


def test_sweeps_never_raise_the_energy():
    s = trimesh.creation.icosphere(3)
    rng = np.random.default_rng(2)
    V = s.vertices * (1 + 0.05 * rng.standard_normal(len(s.vertices)))[:, None]
    F = np.asarray(s.faces)
    start = np.exp(1j * rng.uniform(-np.pi, np.pi, len(F)))
    faces = rng.choice(len(F), 40, replace=False)
    vals = np.exp(1j * rng.uniform(-np.pi, np.pi, 40))
    for steps in (0, 5):
        r = extrinsic_field(V, F, start, faces, vals, np.full(40, 0.5), sweeps=60, tol=0.0, linear_steps=steps)
        e = np.asarray(r.energy)
        assert len(e) == 1 + r.linear_steps + r.sweeps and r.sweeps == 60
        assert np.all(np.diff(e) <= 1e-9 * e[0])
        assert e[-1] < 0.5 * e[0]


def test_output_is_a_unit_power_field_and_hard_faces_keep_their_values():
    s = trimesh.creation.icosphere(2)
    V, F = np.asarray(s.vertices), np.asarray(s.faces)
    start = smoothest_field(V, F).field
    hard = np.array([0, 5, 17])
    r = extrinsic_field(V, F, start * np.exp(0.3j), hard_faces=hard, sweeps=20, linear_steps=3)
    assert r.power.shape == (len(F),) and r.power.dtype == np.complex128
    assert np.allclose(np.abs(r.power), 1.0)
    assert np.allclose(r.power[hard], (start * np.exp(0.3j))[hard])


def test_a_constraint_on_a_plane_turns_the_whole_field():
    V, F = grid(8)
    target = axis_power(V, F, (1.0, 1.0, 0.0))
    r = extrinsic_field(V, F, axis_power(V, F), [3], [target[3]], [1.0], sweeps=3000, linear_steps=10, tol=1e-12)
    assert errors_deg(r.power, target).max() < 0.5


def test_smoothed_normals_keep_a_plane_and_a_cylinder_axis():
    V, F = grid(6)
    topo = edge_topology(F)
    f, g = topo.edge_faces[topo.interior].T
    from crosslift.core.geometry import dual_edge_weights, face_areas

    w, area = dual_edge_weights(V, F, topo), face_areas(V, F)
    n = face_normals(V, F)
    assert np.allclose(smoothed_normals(n, area, f, g, w, 0.5), n)
    with pytest.raises(ValueError, match="positive"):
        smoothed_normals(n, area, f, g, w, 0.0)
    # on a cylinder the smoothed normals stay radial, so the axis still costs nothing and a
    # turned field still goes back to it
    V, F = synthetic.open_cylinder(48, 24, 1.0, 3.0)
    sm = ExtrinsicSmoother(V, F, normal_length=0.3)
    ax = axis_power(V, F)
    assert sm.energy(ax) < 1e-9
    r = sm.smooth(ax * np.exp(4j * np.deg2rad(30)), sweeps=2000, linear_steps=10, tol=1e-9)
    assert errors_deg(r.power, ax).max() < 0.5


def test_options_and_errors():
    with pytest.raises(InputError, match="smoothness"):
        FieldOptions(smoothness="sideways").validate()
    with pytest.raises(InputError, match="normal smoothing"):
        FieldOptions(extrinsic_normal_scale=-1).validate()
    with pytest.raises(ValueError, match="even symmetry"):
        ExtrinsicSmoother(*grid(2), n=3)
    from crosslift.cli import build_parser
    from crosslift.cli.options import field_options

    args = build_parser().parse_args(["field", "m.obj", "-o", "o", "--prior", "geometry", "--smoothness", "extrinsic"])
    assert field_options(args).smoothness == "extrinsic"
    assert FieldOptions().smoothness == "intrinsic"
