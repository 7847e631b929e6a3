"""Combing a cross field, its matchings and its singular vertices (MIQ step 1).

Bommes, Zimmer, Kobbelt 2009, "Mixed-Integer Quadrangulation": cross fields with period
jumps, which are zeroed along a spanning tree of the dual graph. The
*matching* of an interior edge is the number of quarter turns ``k`` that take the frame of one
face onto the frame of the other after parallel transport across the edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

from crosslift.core.geometry import angle_defect
from crosslift.core.topology import EdgeTopology
from crosslift.errors import SolveError


@dataclass
class CombedField:
    """A cross field combed along a dual spanning tree.

    Attributes
    ----------
    frame : (m,) complex128
        Unit representative ``X_f`` of the cross of every face (face bases of
        :func:`crosslift.core.geometry.tangent_basis`).
    matching : (l_i,) int64
        Quarter turns in ``0..3`` from ``edge_faces[e, 0]`` to ``edge_faces[e, 1]`` over the
        interior edges ``ei`` (0 on every tree edge).
    rho : (l_i,) float64
        The rest of the transported angle difference after the quarter turns, in ``(-pi/4, pi/4]``.
    is_tree : (l_i,) bool
        Interior edges crossed by the dual spanning tree.
    n_components : int
    """

    frame: np.ndarray
    matching: np.ndarray
    rho: np.ndarray
    is_tree: np.ndarray
    n_components: int


def path_sums(parent: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Sum of ``delta`` over every node and its ancestors up to its root (``parent[root] ==
    root``, ``delta[root] == 0``), by pointer doubling: log(depth) numpy passes."""
    acc = np.asarray(delta, dtype=np.int64).copy()
    anc = np.asarray(parent, dtype=np.int64).copy()
    while np.any(anc[anc] != anc):
        acc = acc + acc[anc]
        anc = anc[anc]
    return acc


def quarter_turns(X: np.ndarray, f0: np.ndarray, f1: np.ndarray, ef: np.ndarray, eg: np.ndarray) -> tuple[np.ndarray,
                  np.ndarray]:
    """Transported angle difference of ``X`` across the edges ``(f0, f1)`` as quarter turns ``k``
    (unreduced) and rest ``rho``: ``conj(X_f1) e_g X_f0 conj(e_f) = i^k exp(i rho)`` (MIQ's period jump)."""
    w = np.conj(X[f1]) * eg * X[f0] * np.conj(ef)
    kq = np.round(np.angle(w) / (np.pi / 2)).astype(np.int64)
    return kq, np.angle(w * (1j ** (-kq)))


def dual_spanning_forest(f0: np.ndarray, f1: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Breadth-first spanning tree of the dual graph of every component.

    Returns ``(parent, is_tree, n_components)``: the parent face of every face (itself at a
    root) and which of the interior edges ``(f0, f1)`` the trees cross.
    """
    adj = sp.coo_matrix((np.ones(len(f0)), (f0, f1)), shape=(m, m))
    adj = (adj + adj.T).tocsr()
    n_comp, comp = connected_components(adj, directed=False)
    parent = np.arange(m)
    for c in range(n_comp):
        root = int(np.flatnonzero(comp == c)[0])
        order, pred = breadth_first_order(adj, root, directed=False, return_predecessors=True)
        child = order[1:]
        parent[child] = pred[child]
    # the tree edge of every non-root face: the edge (f0, f1) with {f0, f1} = {child, parent}
    is_tree = np.zeros(len(f0), dtype=bool)
    down = np.flatnonzero((parent[f1] == f0) & (f1 != f0))
    down = down[np.unique(f1[down], return_index=True)[1]]
    is_tree[down] = True
    up = np.flatnonzero((parent[f0] == f1) & (f1 != f0))
    up = up[np.unique(f0[up], return_index=True)[1]]
    # a child may appear in both lists only if there are two edges between the same faces
    taken = np.zeros(m, dtype=bool)
    taken[f1[down]] = True
    up = up[~taken[f0[up]]]
    is_tree[up] = True
    return parent, is_tree, n_comp


def comb_field(P4: np.ndarray, f0: np.ndarray, f1: np.ndarray, ef: np.ndarray, eg: np.ndarray) -> CombedField:
    """Comb the cross field ``P4 = u**4`` (m,) so that the matching is 0 across the dual
    spanning tree (MIQ, Bommes et al. 2009: period jumps fixed to 0 on a tree).

    ``f0, f1`` are the faces of the interior edges and ``ef, eg`` the unit edge directions in
    their bases (:func:`crosslift.core.geometry.edge_transport`). Returns a :class:`CombedField`.
    """
    m = len(P4)
    u0 = np.where(np.abs(P4) > 0, np.exp(1j * np.angle(P4) / 4), 1.0 + 0j)
    k0 = np.mod(quarter_turns(u0, f0, f1, ef, eg)[0], 4)
    parent, is_tree, n_comp = dual_spanning_forest(f0, f1, m)
    # k(f0 -> f1) = k0 + r_f0 - r_f1 must vanish on tree edges: r of a face is the sum of the
    # turns along its tree path to the root
    delta = np.zeros(m, dtype=np.int64)
    down = is_tree & (parent[f1] == f0) & (f1 != f0)
    up = is_tree & ~down
    delta[f1[down]] = k0[down]       # child f1: r_f1 = r_f0 + k0
    delta[f0[up]] = -k0[up]          # child f0: r_f0 = r_f1 - k0
    rot = np.mod(path_sums(parent, delta), 4)
    X = u0 * (1j ** rot)
    kq, rho = quarter_turns(X, f0, f1, ef, eg)
    k_int = np.mod(kq, 4)
    if np.any(k_int[is_tree] != 0):  # pragma: no cover - a bug guard
        raise SolveError("internal error: combing left a non-zero matching on the spanning tree")
    return CombedField(frame=X, matching=k_int, rho=rho, is_tree=is_tree, n_components=int(n_comp))


@dataclass
class Singularities:
    """Vertex indices of a combed cross field.

    Attributes
    ----------
    index : (n,) float64
        Index in turns (multiples of 1/4: +1/4 valence 3, -1/4 valence 5; 0 on the boundary).
    on_boundary : (n,) bool
    singular : (n,) bool
        Vertices used by a face whose index is not 0.
    """

    index: np.ndarray
    on_boundary: np.ndarray
    singular: np.ndarray

    @property
    def vertices(self) -> np.ndarray:
        return np.flatnonzero(self.singular)


def find_singularities(V: np.ndarray, F: np.ndarray, topo: EdgeTopology, ei: np.ndarray,
                       rho: np.ndarray) -> Singularities:
    """Singular vertices of a combed field from the rests ``rho`` of its interior edges ``ei``.

    Discrete Poincaré–Hopf (Ray, Vallet, Li, Lévy 2008, "N-symmetry direction field design"):
    index = (sum of the field jumps around the vertex + angle defect) / 2 pi, with the
    jump of the power field ``delta_e = -4 rho_e`` as in
    :func:`crosslift.field.singularities.vertex_indices`. Boundary vertices get index 0 (the
    field is aligned to the boundary there). Returns :class:`Singularities`.
    """
    n = len(V)
    a_e, b_e = topo.edges[ei, 0], topo.edges[ei, 1]
    dlt = -4.0 * rho
    s_ = np.bincount(b_e, weights=dlt, minlength=n) - np.bincount(a_e, weights=dlt, minlength=n)
    K = angle_defect(V, F, topo)
    index = np.round(4.0 * (s_ / (8 * np.pi) + K / (2 * np.pi))) / 4.0
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[topo.edges[topo.boundary].ravel()] = True
    index[on_boundary] = 0.0
    used = np.zeros(n, dtype=bool)
    used[F.ravel()] = True
    return Singularities(index=index, on_boundary=on_boundary, singular=used & (np.abs(index) > 1e-9))
