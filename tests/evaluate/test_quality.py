"""Quad-mesh quality measures: analytic cases (grid, cube, rhombus, folded quad), identities
(distance of a mesh to itself, to a shifted copy) and polygon OBJ round trips."""

import os

import numpy as np
import pytest

from crosslift.core.geometry import newell_normals
from crosslift.core.topology import (
    polygon_corners,
    triangulate_polygons,
    vertex_valences,
)
from crosslift.errors import InputError
from crosslift.evaluate.quality import (
    area_uniformity,
    corner_scaled_jacobians,
    face_scaled_jacobian,
    irregular_vertices,
    manifoldness,
    polygon_areas,
    quad_metrics,
    surface_distance,
)
from crosslift.io.polymesh import read_polygon_mesh, read_polygon_obj, write_polygon_obj


def grid(nx, ny, h=1.0):
    """Regular (nx x ny)-quad grid in the plane z = 0, faces counter-clockwise seen from +z."""
    x, y = np.meshgrid(np.arange(nx + 1) * h, np.arange(ny + 1) * h)
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    a = (j * (nx + 1) + i).ravel()
    Q = np.stack([a, a + 1, a + nx + 2, a + nx + 1], axis=1)
    return V, Q


def cube_quads(k):
    """Quad mesh of the surface of the cube [0, 1]^3 with k x k quads per side, outward."""
    # Build each side as a grid, map it onto the cube, then merge coincident vertices.
    Vg, Qg = grid(k, k, 1.0 / k)
    u, v = Vg[:, 0], Vg[:, 1]
    one, zero = np.ones_like(u), np.zeros_like(u)
    sides = [
        np.stack([u, v, zero], 1), np.stack([u, v, one], 1),
        np.stack([u, zero, v], 1), np.stack([u, one, v], 1),
        np.stack([zero, u, v], 1), np.stack([one, u, v], 1),
    ]
    Vs, Qs = [], []
    for s, side in enumerate(sides):
        Vs.append(side)
        Qs.append(Qg + s * len(Vg))
    V = np.concatenate(Vs)
    Q = np.concatenate(Qs)
    key = np.round(V * k * 4).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    V = V[first]
    Q = inv.ravel()[Q]
    # orient outward: flip quads whose Newell normal points to the centre
    n = newell_normals(V, Q)
    out = V[Q].mean(1) - 0.5
    flip = np.einsum("ij,ij->i", n, out) < 0
    Q[flip] = Q[flip][:, ::-1]
    return V, Q


def test_uniform_grid_has_area_cv_0_and_ratio_1():
    V, Q = grid(7, 5, h=0.3)
    assert np.allclose(polygon_areas(V, Q), 0.09)
    m = quad_metrics(V, Q)
    assert m.area_cv == pytest.approx(0.0, abs=1e-12)
    assert m.area_p99_p1 == pytest.approx(1.0)
    d = m.to_dict()
    assert d["area_cv"] == m.area_cv and d["area_p99_p1"] == m.area_p99_p1 and d["irregular"] == 4
    assert any(line.startswith("quad area") for line in m.lines())


def test_grid_with_one_row_stretched_has_the_cv_computed_by_hand():
    # 10 x 10 unit quads, the bottom row stretched to height 2: 10 quads of area 2, 90 of area 1
    V, Q = grid(10, 10)
    V[:, 1] = np.where(V[:, 1] > 0, V[:, 1] + 1.0, 0.0)
    a = polygon_areas(V, Q)
    assert np.sum(np.isclose(a, 2.0)) == 10 and np.sum(np.isclose(a, 1.0)) == 90
    mean = (10 * 2 + 90 * 1) / 100
    cv = np.sqrt((10 * 2**2 + 90 * 1**2) / 100 - mean**2) / mean  # 0.3 / 1.1
    m = quad_metrics(V, Q)
    assert m.area_cv == pytest.approx(cv) and cv == pytest.approx(0.3 / 1.1)
    # the top 10 % are the stretched quads, the bottom 1 % the unit ones
    assert m.area_p99_p1 == pytest.approx(2.0)


def test_polygon_areas_of_a_bent_quad_and_a_triangle():
    V = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0], [1, 0.5, 1.0]], float)
    a = polygon_areas(V, [[0, 1, 2, 3], [0, 1, 4]])
    # the triangle: base 2, height sqrt(0.5^2 + 1); the planar rectangle 2 x 1
    assert a == pytest.approx([2.0, np.sqrt(1.25)])
    # a quad's vector area is half the cross product of its diagonals: raising two opposite
    # corners alike leaves it at 2
    V2 = V.copy()
    V2[[1, 3], 2] = 0.5
    assert polygon_areas(V2, np.array([[0, 1, 2, 3]]))[0] == pytest.approx(2.0)
    assert area_uniformity(np.array([1.0, 1.0, 1.0])) == (0.0, 1.0)


def test_regular_grid_has_unit_sj_and_no_interior_irregularity():
    V, Q = grid(5, 4)
    sj = face_scaled_jacobian(V, Q)
    assert np.allclose(sj, 1.0)
    irr = irregular_vertices(Q, len(V))
    valence, boundary, _ = vertex_valences(Q, len(V))
    # boundary valence 3 is regular; the 4 corners of the open grid have valence 2: irregular
    assert irr.sum() == 4
    assert set(np.flatnonzero(irr)) == {0, 5, 4 * 6, 4 * 6 + 5}
    assert np.all(valence[irr] == 2) and np.all(boundary[irr])
    m = quad_metrics(V, Q)
    assert m.sj_mean == pytest.approx(1.0) and m.sj_min == pytest.approx(1.0)
    assert m.iv_pct == pytest.approx(100 * 4 / 30)
    assert m.is_pure_quad and m.is_manifold and m.sj_nonpositive_pct == 0


def test_closed_grid_torus_is_fully_regular():
    # a periodic grid (torus topology) has no boundary and no corners: 0 % irregular
    n = 6
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    idx = lambda a, b: (b % n) * n + (a % n)  # noqa: E731
    Q = np.stack([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)], -1).reshape(-1, 4)
    th = 2 * np.pi * np.arange(n) / n
    T, P = np.meshgrid(th, th)
    V = np.stack([(2 + np.cos(P)) * np.cos(T), (2 + np.cos(P)) * np.sin(T), np.sin(P)], -1).reshape(-1, 3)
    m = quad_metrics(V, Q)
    assert m.iv_pct == 0 and m.irregular == 0 and m.boundary_vertices == 0
    assert m.is_manifold


def test_cube_has_exactly_eight_valence_three_vertices():
    V, Q = cube_quads(3)
    assert len(V) == 6 * 9 + 2  # Euler: V - E + F = 2 with F = 54, E = 108
    valence, boundary, used = vertex_valences(Q, len(V))
    assert not boundary.any()
    assert np.sum(valence == 3) == 8
    assert np.all((valence == 3) | (valence == 4))
    corners = np.all((V == 0) | (V == 1), axis=1)
    assert np.array_equal(valence == 3, corners)
    m = quad_metrics(V, Q)
    assert m.irregular == 8 and m.iv_pct == pytest.approx(100 * 8 / 56)
    assert m.is_manifold and m.sj_mean == pytest.approx(1.0)


def test_rhombus_corner_sj_is_sine_of_angle():
    t = np.deg2rad(60.0)
    V = np.array([[0, 0, 0], [1, 0, 0], [1 + np.cos(t), np.sin(t), 0], [np.cos(t), np.sin(t), 0]])
    Q = np.array([[0, 1, 2, 3]])
    sj = corner_scaled_jacobians(V, Q)
    # corner 0: a = (1,0,0), b = (cos t, sin t, 0): (a x b) . z = sin t; every corner of a rhombus
    # has angle t or pi - t, both with sine sin t
    assert np.allclose(sj, np.sin(t))
    assert face_scaled_jacobian(V, Q)[0] == pytest.approx(np.sqrt(3) / 2)


def test_sj_is_invariant_to_rigid_motion_and_scale():
    rng = np.random.default_rng(0)
    V, Q = grid(3, 3)
    V = V + 0.1 * rng.standard_normal(V.shape)
    A, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    W = 7.5 * V @ A.T + np.array([1e3, -2e3, 5e2])
    assert np.allclose(face_scaled_jacobian(V, Q), face_scaled_jacobian(W, Q), atol=1e-9)


def test_folded_quad_has_nonpositive_sj():
    # a dart (0,0), (2,0), (1,2), (1,0.5): corner 3 is reflex, its cross product points
    # against the face normal
    V_dart = np.array([[0, 0, 0], [2, 0, 0], [1, 2, 0], [1, 0.5, 0.]])
    sj = corner_scaled_jacobians(V_dart, np.array([[0, 1, 2, 3]]))
    assert sj[3] < 0 and np.all(sj[:3] > 0)
    assert face_scaled_jacobian(V_dart, np.array([[0, 1, 2, 3]]))[0] <= 0
    # a bow-tie (self-intersecting) has zero vector area: SJ 0
    bow = np.array([[0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0.]])
    assert face_scaled_jacobian(bow, np.array([[0, 1, 2, 3]]))[0] <= 0
    # the fourth vertex pushed across the diagonal (0,0)-(1,1): the quad folds over itself
    fold = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 2, 0.]])
    m = quad_metrics(fold, np.array([[0, 1, 2, 3]]))
    assert m.sj_min <= 0 and m.sj_nonpositive_pct == 100


def test_nonplanar_quad_uses_newell_normal():
    # a twisted (non-planar) square: lifting opposite corners keeps the Newell normal +z
    V = np.array([[0, 0, 0.2], [1, 0, -0.2], [1, 1, 0.2], [0, 1, -0.2]])
    n = newell_normals(V, np.array([[0, 1, 2, 3]]))
    assert np.allclose(n, [[0, 0, 1]])
    sj = corner_scaled_jacobians(V, np.array([[0, 1, 2, 3]]))
    assert np.all(sj > 0) and np.all(sj < 1)
    # the corners are symmetric: all four equal
    assert np.allclose(sj, sj[0])


def test_nonmanifold_edge_vertex_and_orientation_detected():
    V, Q = grid(2, 1)
    assert manifoldness(Q, len(V))["edge_manifold"]
    # a third quad on the middle edge (1, 4) -> non-manifold edge
    V3 = np.vstack([V, [[1, 0, 1], [1, 1, 1]]])
    Q3 = np.vstack([Q, [[1, 4, 7, 6]]])
    man = manifoldness(Q3, len(V3))
    assert not man["edge_manifold"] and man["nonmanifold_edges"] == 1
    m = quad_metrics(V3, Q3)
    assert not m.is_manifold
    # two quads touching at one vertex only -> non-manifold vertex (two fans)
    Vb = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 1, 0], [2, 2, 0], [1, 2, 0.]])
    Qb = np.array([[0, 1, 2, 3], [2, 4, 5, 6]])
    man = manifoldness(Qb, len(Vb))
    assert man["edge_manifold"] and not man["vertex_manifold"] and man["nonmanifold_vertices"] == 1
    # flipping one quad of a grid -> inconsistent orientation
    Qf = Q.copy()
    Qf[1] = Qf[1][::-1]
    man = manifoldness(Qf, len(V))
    assert man["edge_manifold"] and man["vertex_manifold"] and not man["oriented"]
    assert man["misoriented_edges"] == 1


def test_distance_to_itself_is_zero_and_to_shifted_copy_is_shift():
    V, Q = cube_quads(4)
    T, _ = triangulate_polygons(Q)
    d, diag = surface_distance(V, V, T)
    assert diag == pytest.approx(np.sqrt(3))
    assert np.allclose(d, 0, atol=1e-12)
    m = quad_metrics(V, Q, V, T)
    assert m.dist_max == pytest.approx(0, abs=1e-12)
    assert quad_metrics(V, Q, reference=(V + [0, 0, 0.5], T)).dist_mean > 0
    # a plane grid shifted along its normal by s: every vertex at distance s
    Vg, Qg = grid(4, 4)
    Tg, _ = triangulate_polygons(Qg)
    s = 0.3
    m = quad_metrics(Vg + [0, 0, s], Qg, Vg, Tg)
    diag_g = np.sqrt(32)
    assert m.dist_mean == pytest.approx(s / diag_g) and m.dist_max == pytest.approx(s / diag_g)


def test_triangulate_polygons_fan():
    T, poly = triangulate_polygons([[0, 1, 2, 3], [3, 2, 4], [4, 5, 6, 7, 8]])
    assert T.tolist() == [[0, 1, 2], [0, 2, 3], [3, 2, 4], [4, 5, 6], [4, 6, 7], [4, 7, 8]]
    assert poly.tolist() == [0, 0, 1, 2, 2, 2]


def test_mixed_polygons_counts_and_corner_layout():
    c = polygon_corners([[0, 1, 2], [0, 2, 3, 4]])
    assert c.sizes.tolist() == [3, 4] and c.start.tolist() == [0, 3]
    assert c.next.tolist() == [1, 2, 0, 4, 5, 6, 3] and c.prev.tolist() == [2, 0, 1, 6, 3, 4, 5]
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [-1, 0.5, 0]])
    m = quad_metrics(V, [[0, 1, 2], [0, 2, 3, 4]])
    assert m.faces == 2 and m.quads == 1 and m.non_quads == 1 and m.non_quad_pct == 50


def test_polygon_obj_round_trip_keeps_polygons(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0.5, 0.25]])
    faces = [np.array([0, 1, 2, 3]), np.array([1, 4, 2])]
    p = tmp_path / "mixed.obj"
    write_polygon_obj(p, V, faces)
    V2, F2 = read_polygon_obj(p)
    assert np.allclose(V2, V)
    assert [f.tolist() for f in F2] == [[0, 1, 2, 3], [1, 4, 2]]
    Vg, Qg = grid(2, 2)
    write_polygon_obj(tmp_path / "q.obj", Vg, Qg)
    V3, Q3 = read_polygon_obj(tmp_path / "q.obj")
    assert isinstance(Q3, np.ndarray) and Q3.shape == (4, 4) and np.array_equal(Q3, Qg)
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


def test_obj_reader_handles_slashes_and_negative_indices(tmp_path):
    p = tmp_path / "a.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf -4/1/1 -3/1/1 -2/1/1 -1/1/1\n")
    V, Q = read_polygon_obj(p)
    assert Q.tolist() == [[0, 1, 2, 3]]


def test_shared_quad_meshes_read_as_quads(shared_meshes):
    path = os.path.join(shared_meshes, "horse_quad.obj")
    V, Q = read_polygon_mesh(path)
    m = quad_metrics(V, Q)
    assert m.faces == 2398 and m.quads == 2398 and m.is_pure_quad
    assert 0.0 < m.sj_mean <= 1.0


def test_bad_files_raise_input_error(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_polygon_mesh(tmp_path / "missing.obj")
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 zero 0\nf 1 2 3\n")
    with pytest.raises(InputError, match="cannot read OBJ"):
        read_polygon_mesh(bad)
    oor = tmp_path / "oor.obj"
    oor.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9\n")
    with pytest.raises(InputError, match="out of range"):
        read_polygon_mesh(oor)
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing\n")
    with pytest.raises(InputError, match="no faces"):
        read_polygon_mesh(empty)
    off = tmp_path / "trunc.off"
    off.write_text("OFF\n4 1 0\n0 0 0\n1 0 0\n")
    with pytest.raises(InputError, match="cannot read OFF"):
        read_polygon_mesh(off)
    (tmp_path / "x.xyz").write_text("1 2 3\n")
    with pytest.raises(InputError, match="unsupported"):
        read_polygon_mesh(tmp_path / "x.xyz")
    with pytest.raises(InputError, match="NaN"):
        quad_metrics(np.array([[0, 0, np.nan], [1, 0, 0], [1, 1, 0]]), np.array([[0, 1, 2]]))
