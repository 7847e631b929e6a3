"""Geometric constraints: principal curvature directions and sharp edges."""

import numpy as np
import pytest
import synthetic
import trimesh

from crosslift.core.geometry import directions_to_power, face_normals, field_directions
from crosslift.core.topology import edge_topology
from crosslift.errors import InputError
from crosslift.field.constraints import (
    Constraints,
    curvature_constraints,
    sharp_edge_constraints,
    sharp_edges,
)
from crosslift.field.power_field import power_field, rosy_angle_difference
from crosslift.mesh.load import from_arrays


def open_cylinder(sections=48, rings=16, radius=1.0, height=3.0):
    return from_arrays(*synthetic.open_cylinder(sections, rings, radius, height))


def axis_power(V, F, axis):
    n = face_normals(V, F)
    d = np.broadcast_to(np.asarray(axis, float), n.shape)
    return directions_to_power(V, F, d - np.einsum("ij,ij->i", d, n)[:, None] * n)


def test_curvature_constraints_on_cylinder_follow_axis_or_rings():
    m = open_cylinder()
    c = curvature_constraints(m.V, m.F)
    assert isinstance(c, Constraints) and len(c) > 0.9 * len(m.F)
    assert np.all(c.weights > 0) and np.all(c.weights <= 1 + 1e-9) and np.allclose(np.abs(c.values), 1)
    # axis and rings are 90 degrees apart: the same cross in 4-RoSy
    err = np.rad2deg(rosy_angle_difference(c.values, axis_power(m.V, m.F, [0, 0, 1])[c.faces]))
    z = m.V[m.F[c.faces]].mean(1)[:, 2]
    inner = (z > 0.5) & (z < 2.5)  # the quadric fit is one-sided at the boundary rings
    assert np.percentile(err[inner], 95) < 2.0
    # the cylinder is strongly anisotropic (k2 = 0): weights near 1 there
    assert np.median(c.weights[inner]) > 0.9


def test_curvature_constraints_rotate_with_the_mesh():
    m = open_cylinder(32, 10)
    Q, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    V2 = m.V @ Q.T
    c1, c2 = curvature_constraints(m.V, m.F), curvature_constraints(V2, m.F)
    common, i1, i2 = np.intersect1d(c1.faces, c2.faces, return_indices=True)
    assert len(common) > 0.9 * len(c1)
    d1 = field_directions(m.V, m.F[common], c1.values[i1]) @ Q.T
    p1 = directions_to_power(V2, m.F[common], d1)
    assert np.rad2deg(rosy_angle_difference(p1, c2.values[i2])).max() < 1e-3


def test_sphere_has_weak_curvature_constraints():
    sph = trimesh.creation.icosphere(3)
    cs = curvature_constraints(sph.vertices, sph.faces)
    cyl = curvature_constraints(open_cylinder().V, open_cylinder().F)
    # an umbilic surface gives no reliable direction: few and weak constraints
    assert cs.weights.sum() / len(sph.faces) < 0.2 * cyl.weights.sum() / len(open_cylinder().F)


def _box(subdiv=2, Q=None):
    Q = np.eye(3) if Q is None else Q
    b = trimesh.creation.box(extents=(2.0, 1.0, 1.5))
    for _ in range(subdiv):
        b = b.subdivide()
    return from_arrays(b.vertices @ Q.T, b.faces)


def test_sharp_edges_of_a_box():
    m = _box()
    t = edge_topology(m.F, len(m.V))
    e = sharp_edges(m.V, m.F, 35.0, t)
    assert len(e) == 12 * 4  # each cube edge is split in 4 by two subdivisions
    assert len(sharp_edges(m.V, m.F, 95.0, t)) == 0


def test_sharp_edge_constraints_align_with_box_edges():
    m = _box()
    faces, values, edges = sharp_edge_constraints(m.V, m.F, 35.0)
    assert len(edges) == 48 and np.allclose(np.abs(values), 1)
    t = edge_topology(m.F, len(m.V))
    assert set(faces) == set(t.edge_faces[edges].ravel())  # both faces of each edge
    d = field_directions(m.V, m.F[faces], values)
    assert np.allclose(np.max(np.abs(d), axis=1), 1, atol=1e-9)  # along a box axis
    # as hard constraints they give the axis-aligned cross field on the whole box
    r = power_field(m.V, m.F, hard_faces=faces, hard_values=values)
    D = field_directions(m.V, m.F, r.field)
    assert np.rad2deg(np.arccos(np.clip(np.max(np.abs(D), axis=1), -1, 1))).max() < 1.0


def test_sharp_edge_constraints_rotate_with_the_mesh():
    Q, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    m1, m2 = _box(1), _box(1, Q)
    f1, v1, _ = sharp_edge_constraints(m1.V, m1.F)
    f2, v2, _ = sharp_edge_constraints(m2.V, m2.F)
    assert np.array_equal(f1, f2)
    p = directions_to_power(m2.V, m2.F[f1], field_directions(m1.V, m1.F[f1], v1) @ Q.T)
    assert np.rad2deg(rosy_angle_difference(p, v2)).max() < 1e-6


def test_smooth_mesh_has_no_sharp_edges():
    sph = trimesh.creation.icosphere(3)
    f, v, e = sharp_edge_constraints(sph.vertices, sph.faces, 35.0)
    assert len(f) == len(v) == len(e) == 0


@pytest.mark.parametrize("angle", [30.0, 60.0])
def test_conflicting_sharp_edges_give_no_hard_constraint(angle):
    # a face between two sharp edges at `angle` degrees: for 30 the two crosses are 30 degrees
    # apart (they disagree), for 60 they are 30 degrees apart too (60 = 90 - 30): both conflict,
    # while the faces with one sharp edge each keep their constraint
    a = np.deg2rad(angle)
    V = np.array([[0, 0, 0], [1, 0, 0], [np.cos(a), np.sin(a), 0],
                  [0.5, -0.5, -0.8], [0.5 * np.cos(a) - 0.5 * np.sin(a), 0.5 * np.sin(a) + 0.5 * np.cos(a), -0.8]])
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 2, 4]])
    m = from_arrays(V, F)
    faces, values, edges = sharp_edge_constraints(m.V, m.F, 20.0)
    assert len(edges) == 2 and 0 not in faces and {1, 2} <= set(faces)


def test_smoothing_length_scales_the_weights_and_never_above_one_face():
    m = open_cylinder()
    c0 = curvature_constraints(m.V, m.F)
    from crosslift.core.geometry import face_areas

    A = face_areas(m.V, m.F)[c0.faces]
    L = 2.0 * float(np.sqrt(A.mean()))
    c1 = curvature_constraints(m.V, m.F, length=L)
    assert np.array_equal(c0.faces, c1.faces) and np.allclose(c0.values, c1.values)
    assert np.allclose(c1.weights, c0.weights * A / L**2)
    # a length below the face size leaves the weights as they are
    assert np.allclose(curvature_constraints(m.V, m.F, length=1e-6).weights, c0.weights)
    with pytest.raises(InputError, match="smoothing length"):
        curvature_constraints(m.V, m.F, length=-1.0)


def test_smoothing_over_a_length_filters_bumps_below_it():
    # a cylinder with radial noise at the vertex scale: the field smoothed over a few faces
    # follows the axis more closely than the per-face one
    from crosslift.field.power_field import PowerFieldSolver

    V, F = synthetic.open_cylinder(96, 48, 1.0, 3.0)
    r = 1 + 0.01 * np.random.default_rng(0).standard_normal(len(V))
    m = from_arrays(np.c_[V[:, :2] * r[:, None], V[:, 2]], F)
    axis = axis_power(m.V, m.F, [0, 0, 1.0])
    errs = []
    for L in (None, 0.4):
        c = curvature_constraints(m.V, m.F, length=L)
        field = PowerFieldSolver(m.V, m.F).solve(c.faces, c.values, c.weights).field
        errs.append(np.rad2deg(rosy_angle_difference(field, axis)).mean())
    assert errs[1] < 0.75 * errs[0]


def test_principal_curvatures_on_a_proxy_match_the_cylinder():
    """Above ``max_faces`` the fit runs on a decimated copy; on a cylinder of radius 1 both give
    k = (1, 0) with the maximal direction around the axis, and the constraints agree."""
    from crosslift.field.constraints import principal_curvatures

    m = open_cylinder(96, 48)
    full = principal_curvatures(m.V, m.F, max_faces=None)
    proxy = principal_curvatures(m.V, m.F, max_faces=len(m.F) // 4)
    assert full.proxy_faces == len(m.F) and proxy.proxy_faces <= len(m.F) // 4 + 10
    inner = (m.V[:, 2] > 0.6) & (m.V[:, 2] < 2.4)
    for cv in (full, proxy):
        kmax = np.maximum(np.abs(cv.k1), np.abs(cv.k2))[inner]
        kmin = np.minimum(np.abs(cv.k1), np.abs(cv.k2))[inner]
        assert np.median(np.abs(kmax - 1.0)) < 0.1 and np.median(kmin) < 0.05
        # the maximal direction is horizontal (around the axis)
        assert np.median(np.abs(cv.pd1[inner, 2])) < 0.1
    a = curvature_constraints(m.V, m.F, curvatures=full)
    b = curvature_constraints(m.V, m.F, curvatures=proxy)
    both = np.intersect1d(a.faces, b.faces)
    z = m.V[m.F[both]].mean(1)[:, 2]
    mid = both[(z > 0.6) & (z < 2.4)]
    va = dict(zip(a.faces, a.values))
    vb = dict(zip(b.faces, b.values))
    err = np.rad2deg(rosy_angle_difference(np.array([va[f] for f in mid]), np.array([vb[f] for f in mid])))
    assert len(mid) > 0.5 * len(m.F) and np.percentile(err, 95) < 3.0
