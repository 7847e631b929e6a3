"""Non-manifold edges and vertices made manifold by splitting, keeping the geometry.

An edge with three or more faces is where parts touch (a downloaded asset's wheel against its
body, two boxes sharing an edge). Its faces are paired around the edge, in the order of their
angle about it, so that each pair is the two sides of one part's surface there (the pairing
that keeps faces of one connected part and opposite orientations together, the rule of
Guéziec et al. 2001, "Cutting and stitching"); every pair then gets its own copy of the edge's
vertices. A vertex whose faces form several fans (a "bow tie") gets one copy per fan.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = ["pair_faces_at_edges", "split_fans"]


def _side_edges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3 m,) the start and end vertex of every face side ``3 f + j``: ``F[f, j] -> F[f, j+1]``."""
    return F.ravel(), np.roll(F, -1, axis=1).ravel()


def _side_angles(V: np.ndarray, F: np.ndarray, sides: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Angle of each face side's face about its (undirected) edge, in a frame per edge group
    (the first side of a group gives the frame's zero direction)."""
    a, b = _side_edges(F)
    lo, hi = np.minimum(a[sides], b[sides]), np.maximum(a[sides], b[sides])
    third = F.ravel()[(sides // 3) * 3 + (sides % 3 + 2) % 3]
    d = V[hi] - V[lo]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    r = V[third] - V[lo]
    r -= np.einsum("ij,ij->i", r, d)[:, None] * d
    first = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    ref = np.repeat(r[first], np.diff(np.r_[first, len(group)]), axis=0)
    e1 = ref / np.maximum(np.linalg.norm(ref, axis=1, keepdims=True), 1e-300)
    e2 = np.cross(d, e1)
    return np.arctan2(np.einsum("ij,ij->i", r, e2), np.einsum("ij,ij->i", r, e1))


def _best_pairs(members: list, forward: dict, part: dict) -> list[tuple[int, int]]:
    """Pairs of neighbouring sides around one edge (``members`` in the order of their angle
    about it, counter-clockwise, a side along the edge before one against it at equal angles).

    On outward-oriented surfaces a side along the edge has its face's normal turned
    counter-clockwise, so a solid wedge runs from a side against the edge to the next side
    along it: of the two ways to pair neighbours, the one with more such pairs, then more pairs
    of opposite direction (the two sides of one oriented surface), then more pairs within one
    part wins."""
    c = len(members)
    best, best_score = [], -1
    for offset in (0, 1):
        cand = [(members[(offset + 2 * i) % c], members[(offset + 2 * i + 1) % c]) for i in range(c // 2)]
        score = sum(4 * (not forward[p] and forward[q]) + 2 * (forward[p] != forward[q]) + (part[p] == part[q])
                    for p, q in cand)
        if score > best_score:
            best, best_score = cand, score
    return best


def pair_faces_at_edges(V: np.ndarray, F: np.ndarray, side_edge: np.ndarray, edge_count: np.ndarray,
                        part: np.ndarray) -> np.ndarray:
    """A label for every face side on a non-manifold edge: the two sides of a pair share one.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    side_edge : (3 m,) int64
        The undirected edge of every face side.
    edge_count : (e,) int64
        Faces on each edge.
    part : (m,) int64
        Connected part of each face through its manifold edges.

    Returns
    -------
    (3 m,) int64
        -1 on manifold edges; else a label shared by the two sides of one pair (a side left
        unpaired, on an edge with an odd number of faces, has a label of its own).
    """
    label = np.full(3 * len(F), -1, dtype=np.int64)
    sides = np.flatnonzero(edge_count[side_edge] > 2)
    if len(sides) == 0:
        return label
    sides = sides[np.argsort(side_edge[sides], kind="stable")]
    group = side_edge[sides]
    angle = _side_angles(V, F, sides, group)
    a, _ = _side_edges(F)
    along = a[sides] == np.minimum(*_side_edges(F))[sides]
    # coplanar faces of two parts have equal angles: the side along the edge first
    order = np.lexsort((~along, np.round(angle, 9), group))
    sides, along = sides[order], along[order]
    group = side_edge[sides]
    forward = dict(zip(sides.tolist(), along.tolist()))
    face_part = dict(zip(sides.tolist(), part[sides // 3].tolist()))
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    next_label = 0
    # a loop over the non-manifold edges only (a few touching parts in an asset), not over faces
    for members in np.split(sides, starts[1:]):
        for p, q in _best_pairs(members.tolist(), forward, face_part):
            label[[p, q]] = next_label
            next_label += 1
    alone = sides[label[sides] < 0]
    label[alone] = next_label + np.arange(len(alone))
    return label


def split_fans(F: np.ndarray, n_vertices: int, side_label: np.ndarray | None = None):
    """Give every fan of faces around a vertex its own copy of the vertex.

    Two corners of one vertex are in one fan when their faces share an edge through it; with
    ``side_label`` (:func:`pair_faces_at_edges`) faces on a non-manifold edge share it only with
    their pair.

    Parameters
    ----------
    F : (m, 3) int64
    n_vertices : int
    side_label : (3 m,) int64, optional

    Returns
    -------
    F : (m, 3) int64
        The faces on the split vertices.
    source : (n',) int64
        The input vertex of every vertex (``n' >= n_vertices``, the first ``n_vertices`` are
        the input's own).
    n_split : int
        Vertices that were split.
    """
    m, n = len(F), int(n_vertices)
    corner_v = F.ravel()
    c = np.arange(3 * m)
    f, k = c // 3, c % 3
    keys_out = corner_v * n + F[f, (k + 1) % 3]  # the side (v, next) seen from the corner at v
    keys_in = corner_v * n + F[f, (k + 2) % 3]  # the side (prev, v)
    if side_label is not None:
        # a paired side links only the corners of its pair: keys of their own past n * n
        out_label, in_label = side_label[c], side_label[f * 3 + (k + 2) % 3]
        keys_out = np.where(out_label >= 0, n * n + out_label * n + corner_v, keys_out)
        keys_in = np.where(in_label >= 0, n * n + in_label * n + corner_v, keys_in)
    allkeys = np.concatenate([keys_out, keys_in])
    allc = np.concatenate([c, c])
    # any order of equal keys links the same corners (the components do not depend on it): the
    # default sort, much faster than a stable one on the tens of millions of keys of a large scan
    order = np.argsort(allkeys)
    sk, sc = allkeys[order], allc[order]
    same = sk[1:] == sk[:-1]
    g = sp.coo_matrix((np.ones(int(same.sum())), (sc[:-1][same], sc[1:][same])), shape=(3 * m, 3 * m))
    _, fan = connected_components(g, directed=False)
    # one int64 key per (vertex, fan) pair: far faster than np.unique(axis=0) on the rows
    n_fan = int(fan.max()) + 1
    ukey, which = np.unique(corner_v * n_fan + fan, return_inverse=True)
    vertex = ukey // n_fan
    fans_per_vertex = np.bincount(vertex, minlength=n)
    n_split = int(np.count_nonzero(fans_per_vertex > 1))
    # the first fan of a vertex keeps it, every other fan gets a new vertex at the same place
    is_first = np.r_[True, vertex[1:] != vertex[:-1]]
    new_ids = vertex.copy()
    extra = np.flatnonzero(~is_first)
    new_ids[extra] = n + np.arange(len(extra))
    source = np.concatenate([np.arange(n), vertex[extra]])
    return new_ids[which.ravel()].reshape(-1, 3), source, n_split
