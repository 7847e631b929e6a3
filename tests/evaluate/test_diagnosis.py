"""crosslift.evaluate.diagnosis: each cause on a case where it holds by construction."""

from __future__ import annotations

import numpy as np
import pytest

from crosslift.core.geometry import face_areas
from crosslift.evaluate import diagnosis as dg
from crosslift.evaluate.alignment import layout_floor, nearest_polygon
from crosslift.views.cameras import Camera, look_at
from crosslift.views.raycast import Raycaster


def grid_quads(n, h=1.0):
    """An n x n grid of square quads of side h in the z = 0 plane, centred at the origin."""
    x = (np.arange(n + 1) - n / 2) * h
    X, Y = np.meshgrid(x, x, indexing="ij")
    V = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    Q = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()], axis=1)
    return V, Q


def quads_to_tris(Q):
    return np.concatenate([Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]])


def camera(eye, target=(0, 0, 0), up=(0, 1, 0), f=500.0, size=512):
    return Camera("c", size, size, f, f, size / 2, size / 2, look_at(np.asarray(eye, float), np.asarray(target, float),
                                                                      np.asarray(up, float)))


def box(sx, sy, sz):
    """A closed axis-aligned box (12 triangles, outward normals) centred at the origin."""
    V = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)], dtype=float) / 2
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                  [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return V, F


def test_projected_line_spacing_face_on_is_focal_times_side_over_depth():
    V, Q = grid_quads(4, h=0.1)
    cam = camera((0, 0, 5.0), f=800.0)
    s = dg.projected_line_spacing(cam, V, Q, np.arange(len(Q)))
    # the centre quads, seen face-on: f h / z (perspective changes the outer ones by < 1 %)
    np.testing.assert_allclose(s, 800.0 * 0.1 / 5.0, rtol=0.01)


def test_projected_line_spacing_shrinks_with_the_cosine_of_the_tilt():
    V, Q = grid_quads(2, h=0.01)
    eye = 100.0 * np.array([0.0, np.sin(np.radians(60)), np.cos(np.radians(60))])
    cam = camera(eye, up=(0, 0, 1), f=1e5)
    s = dg.projected_line_spacing(cam, V, Q, np.arange(len(Q)))
    np.testing.assert_allclose(s, 1e5 * 0.01 / 100.0 * 0.5, rtol=0.01)  # cos 60 = 0.5


def test_projected_line_spacing_is_nan_where_no_quad():
    V, Q = grid_quads(2)
    s = dg.projected_line_spacing(camera((0, 0, 5.0)), V, Q, np.array([-1, 0]))
    assert np.isnan(s[0]) and np.isfinite(s[1])


def test_irregular_vertices_of_a_grid_and_a_cube():
    V, Q = grid_quads(3)
    assert len(dg.irregular_vertices(Q, len(V))) == 0  # interior 4, boundary 3, corners 2
    cube = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    np.testing.assert_array_equal(dg.irregular_vertices(cube, 8), np.arange(8))  # valence 3 everywhere
    # a grid with one interior vertex of valence 3: merge two quads around vertex 5 of the 3x3 grid
    assert set(dg.irregular_vertices([[0, 1, 2, 3], [0, 3, 4], [0, 4, 5, 1]], 6)) >= {0}


def test_best_view_takes_the_most_frontal_defined_view():
    V, Q = grid_quads(1)
    F = quads_to_tris(Q)
    front, side = np.array([0.0, 0.0, 10.0]), np.array([10.0, 0.0, 10.0])
    w, k = dg.best_view(V, F, [side, front], np.ones((2, 2), bool))
    c = V[F].mean(axis=1)
    cos2 = lambda eye: ((eye - c)[:, 2] / np.linalg.norm(eye - c, axis=1)) ** 2  # noqa: E731 - normals +z
    np.testing.assert_array_equal(k, [1, 1])
    np.testing.assert_allclose(w, cos2(front))
    w, k = dg.best_view(V, F, [side, front], np.array([[True, True], [False, False]]))
    np.testing.assert_array_equal(k, [0, 0])
    np.testing.assert_allclose(w, cos2(side))  # about 45 degrees: 1/2
    w, k = dg.best_view(V, F, [front], np.zeros((1, 2), bool))
    np.testing.assert_array_equal(k, [-1, -1])
    np.testing.assert_array_equal(w, 0.0)


def test_face_pixel_mean_and_contour_distance():
    fid = np.array([[0, 0, -1], [1, 1, 1]])
    vals = np.array([[1.0, 3.0, 9.0], [2.0, 4.0, 6.0]])
    np.testing.assert_allclose(dg.face_pixel_mean(fid, vals, 3), [2.0, 4.0, np.nan])
    c = np.zeros((9, 9), bool)
    c[4, 4] = True
    d = dg.contour_distance(c)
    assert d[4, 4] == 0 and d[4, 7] == pytest.approx(3.0, abs=0.05) and d[0, 4] == pytest.approx(4.0, abs=0.05)
    assert np.isinf(dg.contour_distance(np.zeros((3, 3), bool))).all()


def test_shape_diameter_of_a_thin_box():
    V, F = box(2.0, 2.0, 0.1)
    t = dg.shape_diameter(V, F, Raycaster(V, F))
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    big = np.abs(N[:, 2]) > 0  # the two large sides
    np.testing.assert_allclose(t[big], 0.1, rtol=1e-3)
    np.testing.assert_allclose(t[~big], 2.0, rtol=1e-3)


def test_near_points_per_point_radius():
    V, Q = grid_quads(4)
    F = quads_to_tris(Q)
    c = V[F].mean(axis=1)
    near = dg.near_points(V, F, np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]), np.array([1.0, 100.0]))
    np.testing.assert_array_equal(near, (np.linalg.norm(c, axis=1) <= 1.0) | (np.linalg.norm(c - [10, 0, 0], axis=1)
                                                                              <= 100.0))
    assert not dg.near_points(V, F, np.zeros((0, 3)), 1.0).any()


def test_classify_causes_first_cause_wins_and_table_adds_up():
    V, Q = grid_quads(2)
    F = quads_to_tris(Q)  # 8 triangles of equal area
    err = np.arange(8, dtype=float)
    masks = {"weak": np.array([1, 0, 0, 0, 0, 0, 0, 0], bool),
             "silhouette": np.array([1, 1, 0, 0, 0, 0, 0, 0], bool),
             "dense": np.array([0, 1, 1, 1, 0, 0, 0, 0], bool),
             "thin": np.array([0, 0, 0, 1, 1, 0, 0, 0], bool)}
    label, rows = dg.cause_table(V, F, err, masks)
    names = [dg.CAUSES[k] for k in label]
    assert names == ["weak", "silhouette", "dense", "dense", "thin", "other", "other", "other"]
    by = {r.cause: r for r in rows}
    assert sum(r.area for r in rows) == pytest.approx(1.0)
    assert sum(r.error_share for r in rows) == pytest.approx(1.0)
    a = face_areas(V, F)
    assert sum(r.contribution for r in rows) == pytest.approx(np.average(err, weights=a))
    assert by["dense"].mean == pytest.approx(2.5) and by["dense"].area == pytest.approx(0.25)
    assert by["dense"].holds == pytest.approx(3 / 8) and by["silhouette"].holds == pytest.approx(0.25)
    assert np.isnan(by["singular"].mean) and by["singular"].holds == 0.0


def test_layout_floor_is_half_the_corner_skew():
    # a parallelogram quad whose corners are 60 and 120 degrees: each side 15 degrees off the bisector cross
    Vq = np.array([[0, 0, 0], [1, 0, 0], [1.5, np.sqrt(3) / 2, 0], [0.5, np.sqrt(3) / 2, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    np.testing.assert_allclose(layout_floor(Vq, F, Vq, [[0, 1, 2, 3]]), 15.0, atol=1e-6)
    V, Q = grid_quads(2)
    np.testing.assert_allclose(layout_floor(V, quads_to_tris(Q), V, Q), 0.0, atol=1e-6)
    np.testing.assert_array_equal(nearest_polygon(V, quads_to_tris(Q), V, Q), np.tile(np.arange(4), 2))
