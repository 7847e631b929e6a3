"""Test surfaces with known answers (plane, cylinder, torus, sphere, annulus, a quad grid) and
checks shared by the quad-stage tests."""

import os

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from crosslift.core.geometry import directions_to_power
from crosslift.core.topology import vertex_valences
from crosslift.evaluate.quality import face_scaled_jacobian, manifoldness
from crosslift.field.power_field import smoothest_field
from crosslift.mesh.load import load_mesh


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


def shared_mesh(folder, name):
    """A validated mesh of the shared set in ``folder`` (the ``shared_meshes`` fixture;
    ``3holes.off``: genus 3, 7200 faces)."""
    return load_mesh(os.path.join(folder, name))


def concatenate(*meshes):
    """Disjoint union of ``(V, F)`` pairs, each shifted along x so that they do not touch."""
    Vs, Fs, n, x = [], [], 0, 0.0
    for V, F in meshes:
        V = np.asarray(V, float) + [x - V[:, 0].min(), 0.0, 0.0]
        Vs.append(V)
        Fs.append(np.asarray(F, np.int64) + n)
        n += len(V)
        x = V[:, 0].max() + 1.0
    return np.concatenate(Vs), np.concatenate(Fs)


def euler_characteristic(F):
    """V - E + F of a triangle or quad mesh given by its faces (vertices: those used)."""
    F = np.asarray(F, np.int64)
    e = np.stack([F, np.roll(F, -1, axis=1)], axis=-1).reshape(-1, 2)
    E = len(np.unique(np.sort(e, axis=1), axis=0))
    return len(np.unique(F)) - E + len(F)


def smooth_field(V, F):
    """The smoothest cross field of every connected component (a smoothest field of the union
    may vanish on all but one component)."""
    n = len(V)
    g = coo_matrix((np.ones(3 * len(F)), (np.repeat(F[:, 0], 3), F.ravel())), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    P4 = np.zeros(len(F), complex)
    for c in np.unique(comp[F[:, 0]]):
        faces = np.flatnonzero(comp[F[:, 0]] == c)
        verts, Fc = np.unique(F[faces], return_inverse=True)
        P4[faces] = smoothest_field(V[verts], Fc.reshape(-1, 3)).field
    return P4


def polygon_fan(n=5, m=4):
    """A flat regular n-gon (circumradius 1, in z = 0) cut into n quads around its centre
    (centre, edge midpoints, corners), each split into m x m quads: a planar quad mesh whose
    centre (vertex 0) has valence n, and the triangles of its quads as the input surface.
    Returns ``Vq, Q, V, F``."""
    t = 2 * np.pi * np.arange(n) / n
    corner = np.c_[np.cos(t), np.sin(t)]
    mid = 0.5 * (corner + np.roll(corner, -1, axis=0))
    s = np.linspace(0, 1, m + 1)
    pts, quads, offset = [], [], 0
    for i in range(n):
        # bilinear patch centre -> mid[i-1] -> corner[i] -> mid[i] (counter-clockwise)
        c0, c1, c2, c3 = np.zeros(2), mid[i - 1], corner[i], mid[i]
        u, v = np.meshgrid(s, s, indexing="ij")
        P = ((1 - u) * (1 - v))[..., None] * c0 + (u * (1 - v))[..., None] * c3 + (u * v)[..., None] * c2 \
            + ((1 - u) * v)[..., None] * c1
        pts.append(P.reshape(-1, 2))
        g = offset + np.arange((m + 1) ** 2).reshape(m + 1, m + 1)
        offset += (m + 1) ** 2
        quads.append(np.c_[g[:-1, :-1].ravel(), g[1:, :-1].ravel(), g[1:, 1:].ravel(), g[:-1, 1:].ravel()])
    P = np.concatenate(pts)
    # the patches share their sides: one vertex per point, numbered in order of first use
    _, first, inv = np.unique(np.round(P, 9), axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    Vq = np.c_[P[first[order]], np.zeros(len(order))]
    Q = rank[inv.ravel()][np.concatenate(quads)]
    F = np.r_[Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]]
    return Vq, Q, Vq.copy(), F


def cube_sphere(n=4):
    """The surface of the cube [-1, 1]^3 cut into n x n quads per side, projected onto the unit
    sphere: a closed quad mesh, outward oriented, with eight valence-3 vertices (the cube's
    corners). Returns ``Vq (k, 3), Q (q, 4)``."""
    s = np.linspace(-1, 1, n + 1)
    pts, quads, offset = [], [], 0
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, v = np.meshgrid(s, s, indexing="ij")
            P = np.zeros(u.shape + (3,))
            P[..., axis] = sign
            P[..., (axis + 1) % 3], P[..., (axis + 2) % 3] = u, v
            g = offset + np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
            offset += (n + 1) ** 2
            q = np.c_[g[:-1, :-1].ravel(), g[1:, :-1].ravel(), g[1:, 1:].ravel(), g[:-1, 1:].ravel()]
            # (axis+1) x (axis+2) = axis: counter-clockwise seen from outside on the + side
            pts.append(P.reshape(-1, 3))
            quads.append(q if sign > 0 else q[:, ::-1])
    P = np.concatenate(pts)
    _, first, inv = np.unique(np.round(P, 9), axis=0, return_index=True, return_inverse=True)
    Vq = P[first]
    Q = inv.ravel()[np.concatenate(quads)]
    return Vq / np.linalg.norm(Vq, axis=1, keepdims=True), Q
