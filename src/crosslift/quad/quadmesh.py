"""The quad mesh the extraction returns, and its manifold and orientation check."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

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
    attributes : crosslift.quad.attributes.QuadAttributes or None
        The input's UVs, colours, materials and groups on the quads (set by the pipeline).
    finish : callable or None
        See below.
    """

    Vq: np.ndarray
    Q: np.ndarray
    is_pure_quad: bool
    is_manifold: bool
    diagnostics: dict = field(default_factory=dict)
    vertex_face: np.ndarray | None = None
    V_extracted: np.ndarray | None = None
    has_holes: bool = False
    attributes: object = None
    #: set on quads extracted with ``defer_improvement``: makes the improvement steps and returns
    #: the finished QuadMesh (:func:`crosslift.quad.extract.extract_quads`); None once finished
    finish: Callable[[], QuadMesh] | None = field(default=None, repr=False, compare=False)


def check_quad_mesh(Q: np.ndarray, n_vertices: int) -> dict:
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


def face_components(F: np.ndarray, n_vertices: int) -> np.ndarray:
    """(m,) int64 connected component (through shared vertices) of every face of ``F``."""
    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    rows = np.repeat(np.arange(m), 3)
    g = sp.coo_matrix((np.ones(3 * m), (rows, F.ravel())), shape=(m, n_vertices)).tocsr()
    _, label = connected_components(g @ g.T, directed=False)
    return label.astype(np.int64)


def uncovered_components(F: np.ndarray, n_vertices: int, q: QuadMesh) -> list[np.ndarray]:
    """The faces of every input component that no quad vertex lies on (components smaller than
    a quad, which the extraction leaves out), as one (k,) int64 array of face indices each."""
    label = face_components(F, n_vertices)
    vf = np.asarray(q.vertex_face, dtype=np.int64)
    covered = np.zeros(label.max() + 1 if len(label) else 0, dtype=bool)
    covered[label[vf[vf >= 0]]] = True
    return [np.flatnonzero(label == c) for c in np.flatnonzero(~covered)]


def append_quads(q: QuadMesh, parts: list) -> QuadMesh:
    """``q`` with the quads of ``parts`` (QuadMesh objects whose ``vertex_face`` already indexes
    the input faces) added as further components."""
    Vq, Q = [q.Vq], [q.Q]
    vf: list[Any] = [q.vertex_face]
    Vx: list[Any] = [q.V_extracted]
    n = len(q.Vq)
    manifold, holes = q.is_manifold, q.has_holes
    for p in parts:
        Vq.append(p.Vq)
        Q.append(p.Q + n)
        vf.append(p.vertex_face)
        Vx.append(p.V_extracted)
        n += len(p.Vq)
        manifold &= p.is_manifold
        holes |= p.has_holes
    diag = dict(q.diagnostics)
    return QuadMesh(Vq=np.vstack(Vq), Q=np.vstack(Q).astype(np.int64), is_pure_quad=q.is_pure_quad or bool(parts),
                    is_manifold=bool(manifold), diagnostics=diag, vertex_face=np.concatenate(vf),
                    V_extracted=np.vstack(Vx), has_holes=bool(holes))
