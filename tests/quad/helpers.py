"""Test surfaces with known answers (plane, cylinder, torus, sphere, annulus, a quad grid) and
checks shared by the quad-stage tests."""

import numpy as np

from crosslift.core.topology import vertex_valences
from crosslift.evaluate.quality import face_scaled_jacobian, manifoldness
from crosslift.field.power_field import directions_to_power


def grid_square(n=12, size=1.0):
    x, y = np.meshgrid(np.linspace(0, size, n + 1), np.linspace(0, size, n + 1))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return V, F


def cylinder(n_around=32, n_height=8, radius=1.0, height=2.0):
    t = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(0, height, n_height + 1)
    T, Z = np.meshgrid(t, z)
    V = np.c_[radius * np.cos(T.ravel()), radius * np.sin(T.ravel()), Z.ravel()]
    idx = np.arange(len(V)).reshape(n_height + 1, n_around)
    nxt = np.roll(idx, -1, axis=1)
    a, b, c, d = idx[:-1].ravel(), nxt[:-1].ravel(), nxt[1:].ravel(), idx[1:].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return V, F


def torus(n_major=48, n_minor=24, R=2.0, r=0.7):
    p = np.linspace(0, 2 * np.pi, n_major, endpoint=False)
    q = np.linspace(0, 2 * np.pi, n_minor, endpoint=False)
    P, Qq = np.meshgrid(p, q, indexing="ij")
    V = np.c_[((R + r * np.cos(Qq)) * np.cos(P)).ravel(), ((R + r * np.cos(Qq)) * np.sin(P)).ravel(),
              (r * np.sin(Qq)).ravel()]
    idx = np.arange(len(V)).reshape(n_major, n_minor)
    i1 = np.roll(idx, -1, axis=0)
    j1 = np.roll(idx, -1, axis=1)
    ij1 = np.roll(i1, -1, axis=1)
    a, b, c, d = idx.ravel(), i1.ravel(), ij1.ravel(), j1.ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return V, F


def icosphere(sub=3):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=sub)
    return np.asarray(s.vertices, float), np.asarray(s.faces, np.int64)


def constant_field(V, F, d):
    return directions_to_power(V, F, np.tile(np.asarray(d, float), (len(F), 1)))


def annulus(n_r=12, n_t=64, r0=1.0, r1=3.0):
    r = np.geomspace(r0, r1, n_r + 1)
    t = np.linspace(0, 2 * np.pi, n_t, endpoint=False)
    R, T = np.meshgrid(r, t, indexing="ij")
    V = np.c_[(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel(), np.zeros(R.size)]
    idx = np.arange(len(V)).reshape(n_r + 1, n_t)
    nxt = np.roll(idx, -1, axis=1)
    a, b, c, d = idx[:-1].ravel(), idx[1:].ravel(), nxt[1:].ravel(), nxt[:-1].ravel()
    F = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return V, F


def plane_grid(n=4):
    x, y = np.meshgrid(np.arange(n + 1, dtype=float), np.arange(n + 1, dtype=float))
    Vq = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    Q = np.c_[idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]
    return Vq, Q


def assert_valid(q):
    """Pure quad, manifold and consistently oriented (own check and crosslift.metrics)."""
    assert q.is_pure_quad and q.Q.shape[1] == 4 and len(q.Q) > 0
    assert q.is_manifold, q.diagnostics
    man = manifoldness(q.Q, len(q.Vq))
    assert man["edge_manifold"] and man["vertex_manifold"] and man["oriented"]
    # orientation agrees with the input: quad normals point like the surface normals
    return face_scaled_jacobian(q.Vq, q.Q)


def interior_valences(q):
    val, boundary, used = vertex_valences(q.Q, len(q.Vq))
    return val[used & ~boundary], val[used & boundary]
