"""Power-field solver (CrossLift Sec. 3.4): analytic answers, invariants and solver back ends."""

import os

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh

from crosslift.core.geometry import (
    directions_to_power,
    face_normals,
    field_directions,
    tangent_basis,
)
from crosslift.core.linsolve import BACKENDS, HermitianSolver, available_backends
from crosslift.core.topology import edge_topology
from crosslift.errors import SolveError
from crosslift.field.power_field import (
    PowerFieldSolver,
    power_field,
    rosy_angle_difference,
    smoothest_field,
)
from crosslift.field.singularities import vertex_indices
from crosslift.mesh.load import from_arrays, load_mesh


def grid(nx, ny, size=(1.0, 1.0)):
    """Flat (nx x ny)-cell grid in the z=0 plane with alternating diagonals."""
    x, y = np.meshgrid(np.linspace(0, size[0], nx + 1), np.linspace(0, size[1], ny + 1), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    i, j = i.ravel(), j.ravel()
    a, b, c, d = i * (ny + 1) + j, (i + 1) * (ny + 1) + j, (i + 1) * (ny + 1) + j + 1, i * (ny + 1) + j + 1
    alt = (i + j) % 2 == 0
    F1 = np.where(alt[:, None], np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    F2 = np.where(alt[:, None], np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    return V, np.concatenate([F1, F2])


from synthetic import open_cylinder  # noqa: E402  (shared test geometry)


def world_power(V, F, direction):
    """Power field of one world direction projected into every face."""
    n = face_normals(V, F)
    d = np.broadcast_to(np.asarray(direction, float), n.shape)
    d = d - np.einsum("ij,ij->i", d, n)[:, None] * n
    return directions_to_power(V, F, d)


def test_flat_patch_one_constraint_gives_constant_field():
    V, F = grid(8, 6)
    d = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    target = world_power(V, F, d)
    r = power_field(V, F, [5], [target[5]], [1.0])
    assert np.all(rosy_angle_difference(r.field, target) < 1e-8)
    assert np.allclose(np.abs(r.field), 1) and len(r.near_zero) == 0
    assert np.all(vertex_indices(V, F, r.field) == 0)


def test_cylinder_axial_constraint_gives_axial_field():
    V, F = open_cylinder()
    axial = world_power(V, F, [0, 0, 1])
    r = power_field(V, F, [0], [axial[0]], [1.0])
    assert np.rad2deg(rosy_angle_difference(r.field, axial)).max() < 1.0


def test_smoothest_field_on_thin_torus_has_no_singularities():
    tm = trimesh.creation.torus(1.0, 0.2, major_sections=96, minor_sections=24)
    m = from_arrays(tm.vertices, tm.faces)
    r = smoothest_field(m.V, m.F)
    idx = vertex_indices(m.V, m.F, r.field)
    assert r.smoothest_components == 1
    assert np.count_nonzero(idx) == 0


@pytest.mark.parametrize("n", [1, 2, 4, 6])
def test_smoothest_field_sphere_indices_sum_to_two(n):
    tm = trimesh.creation.icosphere(3)
    r = smoothest_field(tm.vertices, tm.faces, n=n)
    idx = vertex_indices(tm.vertices, tm.faces, r.field, n=n)
    assert idx.sum() == pytest.approx(2.0)
    # the smoothest n-RoSy on a round sphere: 2n regular singularities of index +1/n
    assert np.count_nonzero(idx) == 2 * n and np.allclose(idx[idx != 0], 1 / n)
    assert np.allclose(np.abs(r.field), 1)


def test_poincare_hopf_curvature_field_on_shared_mesh(shared_meshes):
    from crosslift.field.constraints import curvature_constraints

    m = load_mesh(os.path.join(shared_meshes, "bunny.off"))
    c = curvature_constraints(m.V, m.F)
    r = power_field(m.V, m.F, c.faces, c.values, c.weights)
    idx = vertex_indices(m.V, m.F, r.field)
    assert idx.sum() == pytest.approx(2.0) and np.allclose(idx * 4, np.round(idx * 4))


def test_poincare_hopf_genus_four(shared_meshes):
    m = load_mesh(os.path.join(shared_meshes, "fertility.off"))
    r = smoothest_field(m.V, m.F)
    idx = vertex_indices(m.V, m.F, r.field)
    assert idx.sum() == pytest.approx(-6.0)  # chi = 2 - 2 * 4
    assert np.allclose(idx * 4, np.round(idx * 4))


def test_smoothest_field_is_deterministic():
    tm = trimesh.creation.icosphere(2)
    a = smoothest_field(tm.vertices, tm.faces).field
    b = smoothest_field(tm.vertices, tm.faces).field
    assert np.array_equal(a, b)


def test_rotating_the_mesh_rotates_the_field(shared_meshes):
    m = load_mesh(os.path.join(shared_meshes, "woody.obj"))
    rng = np.random.default_rng(0)
    faces = rng.choice(len(m.F), 20, replace=False)
    n = face_normals(m.V, m.F)[faces]
    d = rng.normal(size=(20, 3))
    d -= np.einsum("ij,ij->i", d, n)[:, None] * n
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))  # a proper rotation keeps the orientation
    V2 = m.V @ Q.T * 7.5 + [3, -2, 10]  # and scale/translation must not matter either
    vals1 = directions_to_power(m.V, m.F[faces], d)
    vals2 = directions_to_power(V2, m.F[faces], d @ Q.T)
    r1 = power_field(m.V, m.F, faces, vals1, np.ones(20))
    r2 = power_field(V2, m.F, faces, vals2, np.ones(20))
    d1 = field_directions(m.V, m.F, r1.field) @ Q.T
    assert np.rad2deg(rosy_angle_difference(directions_to_power(V2, m.F, d1), r2.field)).max() < 1e-5


def test_several_constraints_per_face_average():
    V, F = grid(4, 4)
    rng = np.random.default_rng(1)
    z1, z2 = np.exp(1j * rng.uniform(0, 2 * np.pi, 2))
    w1, w2 = 0.3, 1.7
    s = PowerFieldSolver(V, F)
    both = s.solve([3, 3, 10], [z1, z2, 1j], [w1, w2, 1.0])
    merged = s.solve([3, 10], [(w1 * z1 + w2 * z2) / (w1 + w2), 1j], [w1 + w2, 1.0])
    # E_c of the two constraints equals that of their weighted mean up to a constant
    assert np.allclose(both.raw, merged.raw, atol=1e-10)
    one = power_field(V[:3], np.array([[0, 1, 2]]), [0, 0], [z1, z2], [w1, w2])
    assert one.raw[0] == pytest.approx((w1 * z1 + w2 * z2) / (w1 + w2))


def test_hard_constraints_are_met_exactly(shared_meshes):
    m = load_mesh(os.path.join(shared_meshes, "woody.obj"))
    rng = np.random.default_rng(2)
    hf = rng.choice(len(m.F), 15, replace=False)
    hv = np.exp(1j * rng.uniform(0, 2 * np.pi, 15))
    r = power_field(m.V, m.F, [0], [1.0 + 0j], [1.0], hard_faces=hf, hard_values=hv)
    assert np.array_equal(r.field[hf], hv)
    assert np.allclose(np.abs(r.field), 1)


def test_edge_mask_cuts_the_smoothness():
    V, F = grid(8, 4)
    topo = edge_topology(F, len(V))
    ev = V[topo.edges]
    cut = np.all(np.isclose(ev[:, :, 0], 0.5), axis=1)  # the edges on the line x = 0.5
    left = V[F].mean(1)[:, 0] < 0.5
    a = world_power(V, F, [1, 0, 0])
    b = world_power(V, F, [np.cos(0.4), np.sin(0.4), 0])
    fa, fb = np.flatnonzero(left)[0], np.flatnonzero(~left)[0]
    r = power_field(V, F, [fa, fb], [a[fa], b[fb]], [1.0, 1.0], edge_mask=cut)
    assert np.all(rosy_angle_difference(r.field[left], a[left]) < 1e-8)
    assert np.all(rosy_angle_difference(r.field[~left], b[~left]) < 1e-8)
    # without the mask the two constraints compete and neither half is constant
    r2 = power_field(V, F, [fa, fb], [a[fa], b[fb]], [1.0, 1.0])
    assert rosy_angle_difference(r2.field[left], a[left]).max() > 1e-3


def test_component_without_constraints_gets_the_smoothest_field():
    Vg, Fg = grid(4, 4)
    # an ellipsoid with three different axes: a unique smoothest field (up to a rotation)
    e = trimesh.creation.icosphere(2)
    w = from_arrays(e.vertices * [1.0, 0.7, 0.45], e.faces)
    V = np.concatenate([Vg, w.V + [5, 0, 0]])
    F = np.concatenate([Fg, w.F + len(Vg)])
    r = power_field(V, F, [0], [1.0 + 0j], [1.0])
    assert r.smoothest_components == 1
    on_w = np.arange(len(Fg), len(F))
    alone = smoothest_field(w.V, w.F).field
    # the smoothest field is defined up to a global rotation
    rel = r.field[on_w] * np.conj(alone)
    assert np.allclose(rel, rel[0], atol=1e-6)
    assert vertex_indices(V, F, r.field)[len(Vg):].sum() == pytest.approx(2.0)
    # and it is smoother than any other unit field there, e.g. a constrained one
    s = PowerFieldSolver(w.V, w.F)
    L = s.smoothness_matrix()
    other = s.solve([0, 100], [1.0, 1j], [1.0, 1.0]).field
    energy = lambda z: np.real(np.vdot(z, L @ z)) / np.sum(s.areas * np.abs(z) ** 2)  # noqa: E731
    assert energy(alone) < energy(other)


def test_inactive_faces_get_zero_and_do_not_take_part():
    V, F = grid(6, 2)
    active = V[F].mean(1)[:, 0] < 0.5
    r = power_field(V, F, [0], [1j], [1.0], active=active)
    assert np.all(r.field[~active] == 0) and np.allclose(np.abs(r.field[active]), 1)


def test_near_zero_faces_are_reported_not_nan():
    # two opposite constraints on one face average to exactly 0
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    r = power_field(V, np.array([[0, 1, 2]]), [0, 0], [1.0, -1.0], [1.0, 1.0])
    assert list(r.near_zero) == [0]
    assert np.all(np.isfinite(r.field)) and abs(r.field[0]) == pytest.approx(1.0)


def test_bad_constraint_arguments():
    V, F = grid(2, 2)
    s = PowerFieldSolver(V, F)
    with pytest.raises(ValueError, match="same length"):
        s.solve([0, 1], [1.0], [1.0])
    with pytest.raises(ValueError, match="out of range"):
        s.solve([99], [1.0], [1.0])
    with pytest.raises(ValueError, match="finite"):
        s.solve([0], [np.nan], [1.0])
    with pytest.raises(ValueError, match="edge_mask"):
        s.solve([0], [1.0], [1.0], edge_mask=np.zeros(3, bool))
    with pytest.raises(ValueError, match="one value per hard face"):
        s.solve(hard_faces=[0, 1], hard_values=[1.0])
    with pytest.raises(ValueError, match="hard constraint face index"):
        s.solve(hard_faces=[50], hard_values=[1.0])
    with pytest.raises(ValueError, match="active must have one entry per face"):
        s.solve([0], [1.0], [1.0], active=np.ones(2, bool))


def test_directions_power_round_trip(shared_meshes):
    m = load_mesh(os.path.join(shared_meshes, "woody.obj"))
    rng = np.random.default_rng(3)
    p = np.exp(1j * rng.uniform(-np.pi, np.pi, len(m.F)))
    d = field_directions(m.V, m.F, p)
    bx, by, n = tangent_basis(m.V, m.F)
    assert np.allclose(np.einsum("ij,ij->i", d, n), 0, atol=1e-12)
    assert np.allclose(directions_to_power(m.V, m.F, d), p)
    # the four rotations of a cross have the same power
    assert np.allclose(directions_to_power(m.V, m.F, np.cross(n, d)), p)


# ----------------------------------------------------------------------- linear solvers


@pytest.mark.parametrize("backend", available_backends())
def test_backends_solve_a_hermitian_system(backend):
    rng = np.random.default_rng(4)
    n = 60
    B = sp.random(n, n, density=0.05, random_state=5) + 1j * sp.random(n, n, density=0.05, random_state=6)
    A = (B @ B.conj().T + sp.eye(n)).tocsr()
    b = rng.normal(size=(n, 2)) + 1j * rng.normal(size=(n, 2))
    s = HermitianSolver(A, backend)
    assert s.backend == backend
    for rhs in (b, b[:, 0]):
        x = s.solve(rhs)
        assert x.shape == rhs.shape and np.allclose(A @ x, rhs)


@pytest.mark.parametrize("backend", available_backends())
def test_backends_solve_a_real_symmetric_system_in_real_arithmetic(backend):
    rng = np.random.default_rng(7)
    n = 60
    B = sp.random(n, n, density=0.05, random_state=8)
    A = (B @ B.T + sp.eye(n)).tocsr()
    s = HermitianSolver(A, backend)
    assert s.real
    b = rng.normal(size=(n, 3))
    for rhs in (b, b[:, 0]):
        x = s.solve(rhs)
        assert x.dtype == np.float64 and x.shape == rhs.shape and np.allclose(A @ x, rhs)
    # a complex right-hand side is solved part by part
    z = s.solve(b[:, 0] + 1j * b[:, 1])
    assert np.allclose(A @ z, b[:, 0] + 1j * b[:, 1])
    # an empty system (every unknown fixed) solves to nothing
    assert HermitianSolver(sp.csr_matrix((0, 0)), backend).solve(np.zeros((0, 2))).shape == (0, 2)


def test_auto_backend_and_unknown_backend():
    assert HermitianSolver(sp.eye(3), "auto").backend == available_backends()[0]
    assert set(available_backends()) <= set(BACKENDS)
    with pytest.raises(ValueError, match="unknown solver backend"):
        HermitianSolver(sp.eye(3), "magic")


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("dtype", [complex, float])
def test_every_backend_refuses_an_indefinite_matrix(backend, dtype):
    # the smoothest-field iteration tests its shift by this refusal
    A = sp.diags([1.0, -1.0, 2.0]).astype(dtype)
    with pytest.raises(SolveError, match="could not be factored"):
        HermitianSolver(A, backend)
    B = sp.random(40, 40, density=0.1, random_state=3)
    B = B + B.T + sp.diags(np.r_[np.full(39, 10.0), -30.0])  # one negative pivot direction
    with pytest.raises(SolveError):
        HermitianSolver(B.astype(dtype), backend)


@pytest.mark.parametrize("backend", available_backends())
def test_smoothest_field_is_the_same_with_every_backend(shared_meshes, backend):
    m = load_mesh(os.path.join(shared_meshes, "woody.obj"))
    ref = smoothest_field(m.V, m.F, backend="superlu").field
    got = smoothest_field(m.V, m.F, backend=backend).field
    # the smoothest field is defined up to one global rotation (the energy is phase invariant)
    phase = np.vdot(got, ref)
    got = got * phase / abs(phase)
    assert np.max(rosy_angle_difference(ref, got)) < 1e-3


def test_factorization_is_reused_for_new_targets(shared_meshes):
    m = load_mesh(os.path.join(shared_meshes, "woody.obj"))
    s = PowerFieldSolver(m.V, m.F)
    faces, w = np.arange(0, len(m.F), 7), np.ones(len(range(0, len(m.F), 7)))
    s.solve(faces, np.ones(len(faces), complex), w)
    first = s._cache
    r = s.solve(faces, 1j * np.ones(len(faces), complex), w)
    assert s._cache is first  # same weights: same matrix, factor kept
    # a global rotation of all targets rotates the solution
    r0 = power_field(m.V, m.F, faces, np.ones(len(faces), complex), w)
    assert np.allclose(r.raw, 1j * r0.raw)


def test_curvature_field_on_woody_does_not_break_the_eigen_solver(shared_meshes):
    """woody.obj (flat, open) sends a component through the smoothest-field path, whose
    subspace iteration loses block columns; it must still give a unit field."""
    import os

    from crosslift.field.constraints import curvature_constraints
    from crosslift.mesh.load import load_mesh

    path = os.path.join(shared_meshes, "woody.obj")
    m = load_mesh(path)
    c = curvature_constraints(m.V, m.F)
    r = PowerFieldSolver(m.V, m.F).solve(c.faces, c.values, c.weights)
    assert np.allclose(np.abs(r.field), 1)
