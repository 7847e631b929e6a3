"""Quads by splitting triangles: the fallback for a component the seamless map gives no quads.

A component can be far larger than a quad and still get none from the map: a lone triangle
(its three sides are boundary, which the map holds on integer iso-lines, and no three lines of
a square grid bound a triangle with its angles), a strip one triangle wide. Rather than leave a
surface out, such a component is split the classical way: every triangle into three quads
(its corner, the midpoints of its two sides there and its centroid), every quad then into four
(side midpoints and centre) while their number stays within 1.5 times the area's count. The quads lie on the
input triangles, are convex (so their scaled Jacobian is positive), share the input's
boundary and holes, and are manifold where the input is; their layout follows the triangles,
not a field (the map's layout is what this falls back from).
"""

from __future__ import annotations

import numpy as np

from crosslift.quad.quadmesh import QuadMesh, check_quad_mesh

__all__ = ["split_into_quads"]


def _midpoints(E: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges of the (k, 2) sides ``E`` and the index of each side's edge."""
    key = np.minimum(E[:, 0], E[:, 1]) * n + np.maximum(E[:, 0], E[:, 1])
    uk, inv = np.unique(key, return_inverse=True)
    return np.stack([uk // n, uk % n], axis=1), inv


def split_into_quads(V: np.ndarray, F: np.ndarray, h: float) -> QuadMesh:
    """Quads of about the count ``area / h**2`` on the triangles ``(V, F)`` (see the module).

    Returns a :class:`QuadMesh` whose ``vertex_face`` indexes ``F``."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    n, m = len(V), len(F)
    # triangle -> 3 quads: corner, side midpoint, centroid, side midpoint
    sides = np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2)  # side j: F[j] -> F[j+1]
    E, side_edge = _midpoints(sides, n)
    side_edge = side_edge.reshape(m, 3)
    mid = n + side_edge  # midpoint vertex of side j (F[j], F[j+1])
    cen = n + len(E) + np.arange(m)
    Vs = np.vstack([V, V[E].mean(axis=1), V[F].mean(axis=1)])
    vface = np.concatenate([np.full(n, -1), np.zeros(len(E), np.int64) - 1, np.arange(m)])
    Q = np.concatenate([np.stack([F[:, j], mid[:, j], cen, mid[:, (j + 2) % 3]], axis=1) for j in range(3)])
    qface = np.tile(np.arange(m), 3)
    # each quad into four while that stays within 1.5 times the count of the area (A / h^2)
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    target = 0.5 * float(np.linalg.norm(np.cross(e1, e2), axis=1).sum()) / h**2
    for _ in range(12):
        if 4 * len(Q) > 1.5 * target:
            break
        k = len(Vs)
        qs = np.stack([Q, np.roll(Q, -1, axis=1)], axis=2).reshape(-1, 2)
        Eq, qe = _midpoints(qs, k)
        qe = k + qe.reshape(-1, 4)
        c = k + len(Eq) + np.arange(len(Q))
        Vs = np.vstack([Vs, Vs[Eq].mean(axis=1), Vs[Q].mean(axis=1)])
        vface = np.concatenate([vface, np.full(len(Eq), -1), qface])
        Q = np.concatenate([np.stack([Q[:, j], qe[:, j], c, qe[:, (j + 3) % 4]], axis=1) for j in range(4)])
        qface = np.tile(qface, 4)
    # every vertex on an input triangle: the face of one quad it is a corner of
    first = np.full(len(Vs), -1, dtype=np.int64)
    first[Q.ravel()[::-1]] = np.repeat(qface, 4)[::-1]
    vface = np.where(vface >= 0, vface, first)
    chk = check_quad_mesh(Q, len(Vs))
    return QuadMesh(Vq=Vs, Q=Q.astype(np.int64), is_pure_quad=len(Q) > 0, is_manifold=bool(chk["manifold"]),
                    diagnostics=dict(split_triangles=m, **chk), vertex_face=vface, V_extracted=Vs.copy())
