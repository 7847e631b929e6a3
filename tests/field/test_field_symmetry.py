"""Mirrored cross fields: a cross at angle t mirrors to -t about a plane normal to x (world
frame), the merge of a cross and its mirror image is symmetric, and the half's field is the
input's where the input is already symmetric."""

import numpy as np
import pytest
from synthetic import mirror_shape

from crosslift.core.geometry import directions_to_power, field_directions
from crosslift.field.power_field import rosy_angle_difference
from crosslift.field.symmetry import (
    half_field,
    merge_mirrored,
    mirrored_power,
    symmetric_field,
)
from crosslift.mesh.symmetry import cut_along_plane, mirror_plane

X = np.array([1.0, 0.0, 0.0])


def random_square(seed=0, n=60):
    """A flat square [-1, 1]^2 with a random (asymmetric) Delaunay triangulation, counter-clockwise."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    P = np.r_[rng.uniform(-1, 1, size=(n, 2)), [[-1, -1], [1, -1], [1, 1], [-1, 1]]]
    F = Delaunay(P).simplices.astype(np.int64)
    V = np.c_[P, np.zeros(len(P))]
    flip = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])[:, 2] < 0
    F[flip] = F[flip][:, ::-1]
    return V, F


def world_angle(V, F, power):
    d = field_directions(V, F, power)
    return np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi / 2)


@pytest.mark.parametrize("deg", [10.0, 30.0, 67.0])
def test_a_cross_at_angle_t_mirrors_to_minus_t(deg):
    V, F = random_square()
    t = np.deg2rad(deg)
    P = directions_to_power(V, F, np.tile([np.cos(t), np.sin(t), 0.0], (len(F), 1)))
    M = mirrored_power(V, F, P, np.zeros(3), X, V, F)
    np.testing.assert_allclose(world_angle(V, F, M), np.mod(-t, np.pi / 2), atol=1e-9)


def test_the_merge_turns_a_cross_to_the_nearer_symmetric_one_and_keeps_a_tie():
    V, F = random_square()
    for deg, expect in [(10.0, 0.0), (35.0, 45.0)]:
        t = np.deg2rad(deg)
        P = directions_to_power(V, F, np.tile([np.cos(t), np.sin(t), 0.0], (len(F), 1)))
        S = symmetric_field(V, F, P, np.zeros(3), X)
        err = rosy_angle_difference(world_angle(V, F, S), np.full(len(F), np.deg2rad(expect)))
        assert np.abs(err).max() < 1e-9
    # a cross 45 degrees from its mirror image (powers of opposite sign) is as near to both
    # symmetric crosses: the powers cancel and the face keeps its own
    own = np.exp(1j * np.linspace(0, 1, 5))
    np.testing.assert_allclose(merge_mirrored(own, -own), own)


def test_the_merged_field_is_its_own_mirror_image():
    V, F = random_square(seed=3)
    # a field that varies over the square (the angle grows with x and with y)
    c = V[F].mean(1)
    t = 0.4 * c[:, 0] + 0.3 * c[:, 1]
    P = directions_to_power(V, F, np.c_[np.cos(t), np.sin(t), np.zeros(len(F))])
    S = symmetric_field(V, F, P, np.zeros(3), X)
    back = mirrored_power(V, F, S, np.zeros(3), X, V, F)
    # sampled at the face under each centroid's mirror image: equal up to the field's change
    # across a face (0.4 rad over the square, faces about 0.25 across)
    assert np.median(np.abs(np.angle(back * np.conj(S)))) / 4 < 0.05


def test_the_half_keeps_a_field_that_is_already_symmetric():
    V, F = mirror_shape()
    plane = mirror_plane(V, F, "x")
    # the cross along x and its turned copies: symmetric about the plane normal to x
    d = np.tile(X, (len(F), 1))
    P = directions_to_power(V, F, d)
    half = cut_along_plane(V, F, plane)
    H = half_field(V, F, P, half, plane.point, plane.normal)
    # each face of the half carries its input face's cross
    own = field_directions(half.V, half.F, H)
    ref = field_directions(V, F, P)[half.parent]
    c = np.abs(np.einsum("ij,ij->i", own, ref))
    s = np.linalg.norm(np.cross(own, ref), axis=1)
    # the same cross up to a quarter turn: |cos 2a| = 1 where a is the angle between the directions
    assert np.median(np.abs(c**2 - s**2)) > 0.99
