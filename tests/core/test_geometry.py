"""Per-face geometry: bases, edge topology, transport, weights, dihedral angles, angle defect."""

import numpy as np
import pytest
import trimesh

from crosslift.core.geometry import (
    angle_defect,
    corner_angles,
    dihedral_angles,
    dual_edge_weights,
    edge_transport,
    face_areas,
    face_normals,
    tangent_basis,
    to_complex,
    to_world,
)
from crosslift.core.topology import edge_topology
from crosslift.mesh.load import from_arrays


def test_tangent_basis_is_orthonormal_and_right_handed():
    tm = trimesh.creation.icosphere(2)
    V, F = tm.vertices * [1, 2, 3], tm.faces
    bx, by, n = tangent_basis(V, F)
    for a in (bx, by, n):
        assert np.allclose(np.linalg.norm(a, axis=1), 1)
    assert np.allclose(np.einsum("ij,ij->i", bx, by), 0)
    assert np.allclose(np.cross(bx, by), n)
    e0 = V[F[:, 1]] - V[F[:, 0]]
    assert np.allclose(np.cross(bx, e0), 0)
    assert np.all(np.einsum("ij,ij->i", bx, e0) > 0)
    z = np.random.default_rng(0).normal(size=len(F)) * (1 + 1j)
    assert np.allclose(to_complex(to_world(z, bx, by), bx, by), z)


def test_normals_point_outward_and_areas_sum():
    tm = trimesh.creation.icosphere(3)
    n = face_normals(tm.vertices, tm.faces)
    c = tm.vertices[tm.faces].mean(1)
    assert np.all(np.einsum("ij,ij->i", n, c) > 0)
    assert face_areas(tm.vertices, tm.faces).sum() == pytest.approx(tm.area)


def test_edge_topology_conventions():
    tm = trimesh.creation.icosphere(1)
    F = tm.faces
    t = edge_topology(F, len(tm.vertices))
    assert np.all(t.edges[:, 0] < t.edges[:, 1])
    assert len(t.edges) == 3 * len(F) // 2 and not np.any(t.boundary)
    # edge_faces[e, 0] traverses a -> b, edge_faces[e, 1] traverses b -> a
    for side, (u, v) in ((0, (0, 1)), (1, (1, 0))):
        f = t.edge_faces[:, side]
        a, b = t.edges[:, u], t.edges[:, v]
        k = np.argmax(F[f] == a[:, None], axis=1)
        assert np.array_equal(F[f, (k + 1) % 3], b)
    # face_edges[f, k] is the edge from F[f, k] to F[f, k+1]
    for k in range(3):
        e = t.edges[t.face_edges[:, k]]
        pair = np.sort(np.stack([F[:, k], F[:, (k + 1) % 3]], 1), axis=1)
        assert np.array_equal(e, pair)


def test_edge_topology_boundary():
    t = edge_topology(np.array([[0, 1, 2], [1, 3, 2]]), 4)
    assert t.boundary.sum() == 4 and t.interior.sum() == 1
    assert np.all((t.edge_faces[t.boundary] < 0).sum(1) == 1)


def test_edge_transport_is_consistent_on_a_flat_mesh():
    # In a plane, the same world vector seen from both faces of an edge, relative to the edge,
    # is the same complex number: z_f conj(e_f) == z_g conj(e_g).
    rng = np.random.default_rng(1)
    V = np.concatenate([rng.random((30, 2)), np.zeros((30, 1))], 1)
    from scipy.spatial import Delaunay

    F = Delaunay(V[:, :2]).simplices
    m = from_arrays(V, F)
    t = edge_topology(m.F, len(m.V))
    bx, by, _ = tangent_basis(m.V, m.F)
    ef, eg = edge_transport(m.V, m.F, t, bx, by)
    assert np.allclose(np.abs(ef), 1) and np.allclose(np.abs(eg), 1)
    w = np.array([0.3, -0.7, 0.0])
    ei = np.flatnonzero(t.interior)
    f, g = t.edge_faces[ei, 0], t.edge_faces[ei, 1]
    zf, zg = to_complex(np.tile(w, (len(ei), 1)), bx[f], by[f]), to_complex(np.tile(w, (len(ei), 1)), bx[g], by[g])
    assert np.allclose(zf * np.conj(ef), zg * np.conj(eg))


def test_dual_edge_weights_equilateral_and_scale_invariant():
    h = np.sqrt(3) / 2
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, h, 0], [0.5, -h, 0]])
    F = np.array([[0, 1, 2], [1, 0, 3]])
    t = edge_topology(F, 4)
    # w = |e| / |e*| with the barycentre distances h/3 on both sides: 1 / (2 h / 3) = sqrt(3)
    assert dual_edge_weights(V, F, t) == pytest.approx([np.sqrt(3)])
    assert dual_edge_weights(V * 1e5, F, t) == pytest.approx([np.sqrt(3)])
    tm = trimesh.creation.icosphere(2)
    w = dual_edge_weights(tm.vertices, tm.faces, edge_topology(tm.faces))
    assert np.all(w > 0)


def test_dihedral_angles_of_a_cube_convex_positive():
    box = trimesh.creation.box()
    m = from_arrays(box.vertices, box.faces)
    t = edge_topology(m.F, len(m.V))
    ang = np.rad2deg(dihedral_angles(m.V, m.F, t))
    e = m.V[t.edges[:, 1]] - m.V[t.edges[:, 0]]
    axis_edge = np.sum(np.abs(e) > 1e-9, axis=1) == 1
    assert np.allclose(ang[axis_edge], 90) and axis_edge.sum() == 12
    assert np.allclose(ang[~axis_edge], 0)  # the face diagonals are flat
    # seen from inside (reversed orientation), the same edges are concave
    ang_in = np.rad2deg(dihedral_angles(m.V, m.F[:, ::-1], edge_topology(m.F[:, ::-1], len(m.V))))
    assert np.allclose(np.sort(ang_in), np.sort(-ang))


def test_dihedral_angle_of_a_concave_fold():
    # a V-shaped valley (opening upward, normals up) is concave: negative angle
    V = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 1], [-1, 0, 1.0]])
    F = np.array([[0, 2, 1], [0, 1, 3]])
    t = edge_topology(F, 4)
    assert np.all(face_normals(V, F)[:, 2] > 0)
    ang = dihedral_angles(V, F, t)
    assert ang[t.interior] == pytest.approx([-np.pi / 2])


def test_corner_angles_and_gauss_bonnet():
    for tm, chi in ((trimesh.creation.icosphere(2), 2),
                    (trimesh.creation.torus(1, 0.3, major_sections=20, minor_sections=8), 0)):
        m = from_arrays(tm.vertices, tm.faces)
        ca = corner_angles(m.V, m.F)
        assert np.allclose(ca.sum(1), np.pi)
        assert angle_defect(m.V, m.F).sum() == pytest.approx(2 * np.pi * chi)
    # a disk: defects (geodesic curvature on the boundary) sum to 2 pi
    tm = trimesh.creation.icosphere(2)
    cap = from_arrays(tm.vertices, tm.faces[tm.triangles_center[:, 2] > 0.3])
    assert angle_defect(cap.V, cap.F).sum() == pytest.approx(2 * np.pi)
