"""The quad mesh the extraction returns, and its manifold and orientation check."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from crosslift.core.topology import corner_fans


@dataclass
class QuadMesh:
    """A quad mesh on the input surface.

    Attributes
    ----------
    Vq : (k, 3) float64
        Vertices (on the input triangles).
    Q : (q, 4) int64
        Quads, counter-clockwise seen from outside (the input orientation).
    is_pure_quad : bool
        True when every face is a quad and there is at least one (always quads here, but False
        if extraction produced nothing).
    is_manifold : bool
        Edge- and vertex-manifold and consistently oriented.
    diagnostics : dict
        Counts of failed walks, dropped squares, non-manifold elements, hole vertices.
    vertex_face : (k,) int64
        Input triangle holding each vertex as extracted.
    V_extracted : (k, 3) float64
        Vertex positions before :func:`relax_quads`.
    has_holes : bool
        The quad mesh has boundary where the input has none (squares that could not be built).
    """

    Vq: np.ndarray
    Q: np.ndarray
    is_pure_quad: bool
    is_manifold: bool
    diagnostics: dict = field(default_factory=dict)
    vertex_face: np.ndarray | None = None
    V_extracted: np.ndarray | None = None
    has_holes: bool = False


def check_quad_mesh(Q, n_vertices: int) -> dict:
    """Manifoldness and orientation of a quad mesh.

    Parameters
    ----------
    Q : (q, 4) int
    n_vertices : int

    Returns
    -------
    dict
        ``edge_manifold`` (every edge in 1 or 2 quads), ``oriented`` (no directed edge twice),
        ``vertex_manifold`` (the quads around every vertex form a single fan), the counts
        ``nonmanifold_edges``, ``misoriented_edges``, ``nonmanifold_vertices`` and
        ``manifold`` (all three).
    """
    Q = np.asarray(Q, dtype=np.int64).reshape(-1, 4)
    q = len(Q)
    if q == 0:
        return dict(edge_manifold=True, oriented=True, vertex_manifold=True, nonmanifold_edges=0,
                    misoriented_edges=0, nonmanifold_vertices=0, manifold=False)
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    n = max(int(n_vertices), int(Q.max()) + 1)
    directed = a * n + b
    _, dcount = np.unique(directed, return_counts=True)
    misoriented = int(np.sum(dcount > 1))
    und = np.minimum(a, b) * n + np.maximum(a, b)
    uk, uinv, ucount = np.unique(und, return_inverse=True, return_counts=True)
    nonman_e = int(np.sum(ucount > 2))
    lab = corner_fans(Q, n)
    fans = np.unique(np.stack([a, lab], axis=1), axis=0)
    per_vertex = np.bincount(fans[:, 0], minlength=n)
    nonman_v = int(np.sum(per_vertex > 1))
    em, orr, vm = nonman_e == 0, misoriented == 0, nonman_v == 0
    return dict(edge_manifold=em, oriented=orr, vertex_manifold=vm, nonmanifold_edges=nonman_e,
                misoriented_edges=misoriented, nonmanifold_vertices=nonman_v, manifold=em and orr and vm)
