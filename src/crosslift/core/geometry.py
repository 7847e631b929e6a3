"""Per-face geometry of a triangle mesh: normals, areas, tangent bases, edges and transport.

Conventions (used by every module):

* Edge ``k`` of face ``f`` runs from ``F[f, k]`` to ``F[f, (k + 1) % 3]``.
* :func:`edge_topology` stores every undirected edge once as ``(a, b)`` with ``a < b``;
  ``edge_faces[e, 0]`` is the face that traverses it as ``a -> b`` and ``edge_faces[e, 1]`` the
  face that traverses it as ``b -> a`` (``-1`` on the boundary side). Consistent orientation
  (which :mod:`crosslift.mesh` guarantees) means each side holds at most one face.
* A tangent vector of face ``f`` is the complex number ``x + i y`` in the orthonormal basis
  ``(bx[f], by[f])``, with ``bx`` along the face's first edge and ``by = n x bx``.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np

from crosslift.core.topology import EdgeTopology, Faces, as_corners, edge_topology

#: per-face tangent frames ``(bx, by, n)``, each (m, 3) float64 (:func:`tangent_basis`)
Basis: TypeAlias = tuple[np.ndarray, np.ndarray, np.ndarray]


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis of (..., 3) arrays (np.cross without its overhead, on the
    many small arrays of the corner-SJ evaluations: crosslift.evaluate.quality,
    crosslift.quad.relax.VertexStar)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis of (..., 3) arrays."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unit face normals, (m, 3) float64 (zero for degenerate faces)."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Face areas, (m,) float64."""
    return 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)


def tangent_basis(V: np.ndarray, F: np.ndarray) -> Basis:
    """Orthonormal per-face tangent bases.

    Returns
    -------
    bx, by, n : (m, 3) float64 each
        ``bx`` along edge 0 of the face, ``by = n x bx``, ``n`` the unit normal.
    """
    n = face_normals(V, F)
    e0 = V[F[:, 1]] - V[F[:, 0]]
    bx = e0 / np.linalg.norm(e0, axis=1, keepdims=True)
    by = np.cross(n, bx)
    return bx, by, n


def to_complex(vectors: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    """World vectors (m, 3) -> tangent complex numbers (m,) in the bases ``(bx, by)``."""
    return np.einsum("ij,ij->i", vectors, bx) + 1j * np.einsum("ij,ij->i", vectors, by)


def to_world(z: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    """Tangent complex numbers (m,) -> world vectors (m, 3)."""
    return z.real[:, None] * bx + z.imag[:, None] * by


def edge_transport(V: np.ndarray, F: np.ndarray, topo: EdgeTopology, bx: np.ndarray,
                   by: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit complex representation of every interior edge in the bases of its two faces.

    Returns
    -------
    ef, eg : (k,) complex128
        Edge direction ``V[b] - V[a]`` (``edges[e] = (a, b)``) in the basis of face
        ``edge_faces[e, 0]`` and of ``edge_faces[e, 1]``, for the interior edges in order.
        ``conj(ef)`` and ``conj(eg)`` are the edge terms of CrossLift's E_s (Sec. 3.4): a field
        value ``z_f`` is expressed relative to the edge as ``z_f * conj(ef)``.
    """
    ei = np.flatnonzero(topo.interior)
    e = V[topo.edges[ei, 1]] - V[topo.edges[ei, 0]]
    e = e / np.linalg.norm(e, axis=1, keepdims=True)
    f, g = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    return to_complex(e, bx[f], by[f]), to_complex(e, bx[g], by[g])


def dual_edge_weights(V: np.ndarray, F: np.ndarray, topo: EdgeTopology, areas: np.ndarray | None = None) -> np.ndarray:
    """Dual-edge ("harmonic") weights of the interior edges, (k,) float64.

    Following Brandt et al. 2018 (face-based Dirichlet energy), ``w_e = |e| / |e*|`` with the
    dual edge ``e*`` joining the two face barycentres, whose length is approximated by the sum of
    the barycentre-to-edge distances ``2 A_f / (3 |e|) + 2 A_g / (3 |e|)``. Hence
    ``w_e = 3 |e|^2 / (2 (A_f + A_g))``, scale invariant and positive on any triangulation (unlike
    cotangent weights).
    """
    if areas is None:
        areas = face_areas(V, F)
    ei = np.flatnonzero(topo.interior)
    l2 = np.sum((V[topo.edges[ei, 1]] - V[topo.edges[ei, 0]]) ** 2, axis=1)
    f, g = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    return 3.0 * l2 / (2.0 * (areas[f] + areas[g]))


def dihedral_angles(V: np.ndarray, F: np.ndarray, topo: EdgeTopology, normals: np.ndarray | None = None) -> np.ndarray:
    """Signed dihedral angle of every edge, (l,) float64 in radians (0 on the boundary).

    Positive for convex edges, negative for concave ones; 0 means flat.
    """
    if normals is None:
        normals = face_normals(V, F)
    ang = np.zeros(len(topo.edges))
    ei = np.flatnonzero(topo.interior)
    f, g = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    nf, ng = normals[f], normals[g]
    e = V[topo.edges[ei, 1]] - V[topo.edges[ei, 0]]
    e = e / np.linalg.norm(e, axis=1, keepdims=True)
    # f traverses a -> b (counter-clockwise seen from outside), so at a convex edge the normal
    # turns from nf to ng in the positive sense about e: (nf x ng) . e > 0
    sin = np.einsum("ij,ij->i", np.cross(nf, ng), e)
    cos = np.clip(np.einsum("ij,ij->i", nf, ng), -1.0, 1.0)
    ang[ei] = np.arctan2(sin, cos)
    return ang


def corner_angles(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Interior angle at every corner, (m, 3) float64."""
    out = np.empty(F.shape)
    for k in range(3):
        a = V[F[:, (k + 1) % 3]] - V[F[:, k]]
        b = V[F[:, (k + 2) % 3]] - V[F[:, k]]
        out[:, k] = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
    return out


def angle_defect(V: np.ndarray, F: np.ndarray, topo: EdgeTopology | None = None) -> np.ndarray:
    """Angle defect ``2 pi - sum of corner angles`` per vertex (discrete Gaussian curvature),
    (n,) float64; boundary vertices get ``pi - sum`` (geodesic curvature), so that the defects
    sum to ``2 pi chi`` (Gauss-Bonnet)."""
    if topo is None:
        topo = edge_topology(F, len(V))
    s = np.bincount(F.ravel(), weights=corner_angles(V, F).ravel(), minlength=len(V))
    on_boundary = np.zeros(len(V), dtype=bool)
    on_boundary[topo.edges[topo.boundary].ravel()] = True
    return np.where(on_boundary, np.pi, 2 * np.pi) - s


def newell_normals(V: np.ndarray, faces: Faces) -> np.ndarray:
    """Unit Newell normals ``sum_i v_i x v_(i+1)`` of polygons, (m, 3) float64; 0 where the
    vector area vanishes. For a planar polygon this is its normal; for a non-planar quad the
    normal of its best-fit plane in the sense of the vector area (Newell 1972)."""
    V = np.asarray(V, dtype=np.float64)
    c = as_corners(faces, len(V))
    P = V[c.vertex]
    # Subtract each face's first vertex: the same normal, less cancellation far from the origin.
    P = P - V[c.vertex[c.start[c.face]]]
    cr = np.cross(P, P[c.next])
    N = np.zeros((c.n_faces, 3))
    np.add.at(N, c.face, cr)
    L = np.linalg.norm(N, axis=1, keepdims=True)
    # Vanishing vector area, relative to the face's squared size (both are length^2).
    size2 = np.bincount(c.face, np.einsum("ij,ij->i", P, P), c.n_faces)
    ok = (L[:, 0] > 1e-12 * size2) & (L[:, 0] > 0)
    return np.divide(N, L, out=np.zeros_like(N), where=ok[:, None])


def field_directions(V: np.ndarray, F: np.ndarray, field: np.ndarray, n: int = 4) -> np.ndarray:
    """Representative world direction of each face's n-RoSy, (m, 3) float64 unit vectors."""
    bx, by, _ = tangent_basis(V, F)
    u = np.exp(1j * np.angle(field) / n)
    return to_world(u, bx, by)


def directions_to_power(V: np.ndarray, F: np.ndarray, dirs: np.ndarray, n: int = 4) -> np.ndarray:
    """World tangent directions (m, 3) -> unit power field (m,) complex128."""
    bx, by, _ = tangent_basis(V, F)
    z = to_complex(np.asarray(dirs, dtype=np.float64), bx, by)
    mag = np.abs(z)
    z = np.divide(z, mag, out=np.ones_like(z), where=mag > 0)
    return z**n
