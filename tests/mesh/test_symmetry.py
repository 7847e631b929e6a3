"""Mirror planes: exact surface moments, detection on a symmetric shape with an asymmetric
triangulation, the one-line refusal on an asymmetric one, and the cut along the plane."""

import numpy as np
import pytest
from synthetic import mirror_shape

from crosslift.core.geometry import face_areas
from crosslift.core.topology import edge_topology
from crosslift.errors import InputError
from crosslift.mesh.symmetry import (
    cut_along_plane,
    mirror_error,
    mirror_plane,
    reflect_points,
    reflect_vectors,
    surface_moments,
)


def fan_square():
    """The square [-1, 1]^2 fanned from an interior vertex off its centre (no symmetric triangles)."""
    V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0], [0.37, -0.21, 0.0]], float)
    F = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    return V, F


def test_surface_moments_are_the_integrals_whatever_the_triangulation():
    area, centroid, cov = surface_moments(*fan_square())
    assert area == pytest.approx(4.0)
    np.testing.assert_allclose(centroid, 0.0, atol=1e-14)
    # the mean of x^2 over [-1, 1]^2 is 1/3
    np.testing.assert_allclose(cov, np.diag([1 / 3, 1 / 3, 0.0]), atol=1e-14)


def test_reflection_is_an_involution_and_keeps_the_plane():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(20, 3))
    n = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    c = np.array([0.3, -0.1, 2.0])
    np.testing.assert_allclose(reflect_points(reflect_points(P, c, n), c, n), P, atol=1e-12)
    np.testing.assert_allclose((reflect_points(P, c, n) - c) @ n, -((P - c) @ n), atol=1e-12)
    np.testing.assert_allclose(reflect_vectors(n[None], n), -n[None], atol=1e-15)


def test_auto_finds_the_mirror_plane_of_a_symmetric_shape():
    V, F = mirror_shape(shift=0.25)
    p = mirror_plane(V, F, "auto")
    assert abs(abs(p.normal[0]) - 1) < 1e-9
    assert p.point[0] == pytest.approx(0.25, abs=1e-3)
    assert p.error < 1e-3
    assert p.label in ("x", "principal axis 1 (~x)", "principal axis 2 (~x)", "principal axis 3 (~x)")
    # the other axes do not fit
    assert mirror_plane(V, F, "y").error > 10 * p.error
    assert "mirror error" in p.describe() and p.to_dict()["normal"] == list(p.normal)


def test_auto_refuses_an_asymmetric_shape_in_one_line_saying_by_how_much():
    V, F = mirror_shape(symmetric=False)
    with pytest.raises(InputError) as exc:
        mirror_plane(V, F, "auto")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("no mirror plane fits: the best (")
    best = float(msg.split("leaves the mirror image ")[1].split(" %")[0])
    assert best > 0.5  # percent of the diagonal, above the 0.5 % tolerance
    # a looser tolerance accepts the same best plane
    p = mirror_plane(V, F, "auto", tolerance=0.5)
    assert 100 * p.error == pytest.approx(best, rel=0.06)


def test_an_axis_asked_for_is_fitted_and_measured_not_refused():
    V, F = mirror_shape(symmetric=False)
    p = mirror_plane(V, F, "z")
    np.testing.assert_allclose(p.normal, [0, 0, 1])
    assert p.error == pytest.approx(mirror_error(V, F, p.point, p.normal)[0])


@pytest.mark.parametrize("kw, words", [({"symmetry": "w"}, "--symmetry must be one of x, y, z, auto, got 'w'"),
                                       ({"tolerance": 0.0}, "--symmetry-tolerance must be a positive"),
                                       ({"tolerance": float("nan")}, "--symmetry-tolerance must be a positive")])
def test_bad_arguments_are_refused(kw, words):
    V, F = mirror_shape(sub=1)
    with pytest.raises(InputError, match=words):
        mirror_plane(V, F, **kw)


def test_the_cut_puts_the_plane_on_edges_and_keeps_the_area():
    V, F = mirror_shape()
    p = mirror_plane(V, F, "x")
    half = cut_along_plane(V, F, p, snap=0.0)
    other = cut_along_plane(V, F, type(p)(p.point, -p.normal, "-x", p.error, p.max_error), snap=0.0)
    # the two halves tile the surface exactly (no snapping: the split keeps every triangle's area)
    assert face_areas(half.V, half.F).sum() + face_areas(other.V, other.F).sum() == pytest.approx(
        face_areas(V, F).sum(), rel=1e-12)
    assert np.all(p.signed_distance(half.V) >= -1e-12)
    e = half.plane_edges
    assert np.all(np.abs(p.signed_distance(half.V[e.ravel()])) < 1e-12)
    # the plane is a closed chain of boundary edges (the section of a sphere is one loop)
    topo = edge_topology(half.F, len(half.V))
    assert topo.boundary.sum() == len(e) and np.all(np.bincount(e.ravel())[np.unique(e)] == 2)
    # the vector area of the open half is that of its boundary loop, which lies in the plane x = c:
    # along x (a hole or a boundary off the plane would give it y or z components)
    va = 0.5 * np.cross(half.V[half.F[:, 1]] - half.V[half.F[:, 0]], half.V[half.F[:, 2]] - half.V[half.F[:, 0]]).sum(0)
    np.testing.assert_allclose(va[1:], 0.0, atol=1e-12)
    assert abs(va[0]) > 1.0
    # every triangle inside its input face: the same normal
    n_half = np.cross(half.V[half.F[:, 1]] - half.V[half.F[:, 0]], half.V[half.F[:, 2]] - half.V[half.F[:, 0]])
    n_in = np.cross(V[F[half.parent, 1]] - V[F[half.parent, 0]], V[F[half.parent, 2]] - V[F[half.parent, 0]])
    cos = np.einsum("ij,ij->i", n_half, n_in) / np.linalg.norm(n_half, axis=1) / np.linalg.norm(n_in, axis=1)
    assert cos.min() > 1 - 1e-9


def test_snapping_leaves_no_sliver():
    V, F = mirror_shape()
    half = cut_along_plane(V, F, mirror_plane(V, F, "x"))
    A = face_areas(half.V, half.F)
    assert A.min() > 1e-3 * np.median(A)


def test_a_plane_that_misses_the_mesh_is_refused():
    V, F = mirror_shape(sub=2)
    p = mirror_plane(V, F, "x")
    far = type(p)(p.point + np.array([5.0, 0, 0]), p.normal, "x", p.error, p.max_error)
    with pytest.raises(InputError, match=r"does not cut the mesh into two halves \(0 faces"):
        cut_along_plane(V, F, far)


def test_input_edges_map_to_edges_of_the_half():
    V, F = mirror_shape(sub=2)
    p = mirror_plane(V, F, "x")
    half = cut_along_plane(V, F, p, snap=0.0)
    E = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    H = half.map_edges(E)
    half_edges = {tuple(e) for e in np.sort(np.concatenate([half.F[:, [0, 1]], half.F[:, [1, 2]],
                                                            half.F[:, [2, 0]]]), axis=1).tolist()}
    assert {tuple(e) for e in np.sort(H, axis=1).tolist()} <= half_edges
    s = p.signed_distance(V)
    # every edge with an end on the + side is there, whole or as its + piece
    assert len(H) == int(np.sum((s[E[:, 0]] > 0) | (s[E[:, 1]] > 0)))
    assert len(half.map_edges(np.zeros((0, 2), np.int64))) == 0
