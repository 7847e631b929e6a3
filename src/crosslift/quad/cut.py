"""The cut graph: cutting a mesh to one topological disk per component (MIQ step 2).

Bommes, Zimmer, Kobbelt 2009, "Mixed-Integer Quadrangulation", cut graph: the edges that the dual
spanning tree does not cross form a cut graph that leaves a disk; its dangling branches are
pruned unless they end at a singularity (which must lie on the cut, so that the map may turn
around it). Boundary edges always stay cut. This works for any genus, several components and
boundaries. Cutting duplicates the vertices on the cut: every copy is one *cut-mesh vertex*.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from crosslift.core.topology import EdgeTopology


@dataclass
class CutMesh:
    """The mesh cut open along a cut graph.

    Attributes
    ----------
    cut : (l,) bool
        Edges of the cut graph (boundary edges included).
    cut_interior : (l_i,) bool
        The same over the interior edges ``ei``.
    cut_vertex : (m, 3) int64
        Cut-mesh vertex of every corner.
    copy_vertex : (c,) int64
        Mesh vertex of every cut-mesh vertex.
    corners : tuple of four (l_i,) int64
        Flat corner ids ``3 f + j`` on both sides of every interior edge ``a -> b``:
        ``(a in f0, b in f0, a in f1, b in f1)``.
    """

    cut: np.ndarray
    cut_interior: np.ndarray
    cut_vertex: np.ndarray
    copy_vertex: np.ndarray
    corners: tuple

    @property
    def n_copies(self) -> int:
        return len(self.copy_vertex)


def local_edge_index(F: np.ndarray, topo: EdgeTopology) -> np.ndarray:
    """``loc[e, side]``: local index of edge e in face ``edge_faces[e, side]`` (-1 if none)."""
    m = len(F)
    loc = np.full((len(topo.edges), 2), -1, dtype=np.int64)
    a = F
    b = np.roll(F, -1, axis=1)
    side = (a > b).astype(np.int64)
    loc[topo.face_edges.ravel(), side.ravel()] = np.tile(np.arange(3), m)
    return loc


def cut_graph(topo: EdgeTopology, is_tree: np.ndarray, matching: np.ndarray, keep_end: np.ndarray) -> np.ndarray:
    """(l,) bool cut edges: the interior edges the dual tree does not cross plus the boundary,
    with dangling branches pruned unless their end is in ``keep_end`` (n,) bool (singular and
    boundary vertices); MIQ, Bommes et al. 2009 (cut graph).

    ``is_tree`` and ``matching`` are over the interior edges. An edge with a non-zero matching
    always stays cut (true by construction: a pruned branch ends at a regular vertex).
    """
    n = len(keep_end)
    ei = np.flatnonzero(topo.interior)
    cut = topo.boundary.copy()
    cut[ei[~is_tree]] = True
    edges = topo.edges
    deg = np.bincount(edges[cut].ravel(), minlength=n)
    while True:
        ce = np.flatnonzero(cut & topo.interior)
        d0, d1 = deg[edges[ce, 0]], deg[edges[ce, 1]]
        dangling = ((d0 == 1) & ~keep_end[edges[ce, 0]]) | ((d1 == 1) & ~keep_end[edges[ce, 1]])
        if not np.any(dangling):
            break
        cut[ce[dangling]] = False
        deg = np.bincount(edges[cut].ravel(), minlength=n)
    bad = ~cut[ei] & (matching != 0)
    if np.any(bad):
        cut[ei[bad]] = True
    return cut


def cut_open(F: np.ndarray, topo: EdgeTopology, loc: np.ndarray, cut: np.ndarray) -> CutMesh:
    """Cut the mesh along ``cut``: corners joined across non-cut interior edges are one cut-mesh
    vertex (a connected component of the corner graph). Returns a :class:`CutMesh`."""
    m = len(F)
    ei = np.flatnonzero(topo.interior)
    f0, f1 = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    cut_int = cut[ei]
    j0, j1 = loc[ei, 0], loc[ei, 1]
    nc = ~cut_int
    # face f0 runs a -> b on its local edge j0; f1 runs b -> a on j1
    ca_f0 = 3 * f0 + j0
    cb_f0 = 3 * f0 + (j0 + 1) % 3
    cb_f1 = 3 * f1 + j1
    ca_f1 = 3 * f1 + (j1 + 1) % 3
    rows = np.concatenate([ca_f0[nc], cb_f0[nc]])
    cols = np.concatenate([ca_f1[nc], cb_f1[nc]])
    g = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * m, 3 * m))
    n_copies, corner_copy = connected_components(g, directed=False)
    corner_copy = corner_copy.astype(np.int64)
    copy_vertex = np.zeros(n_copies, dtype=np.int64)
    copy_vertex[corner_copy] = F.ravel()
    return CutMesh(cut=cut, cut_interior=cut_int, cut_vertex=corner_copy.reshape(m, 3),
                   copy_vertex=copy_vertex, corners=(ca_f0, cb_f0, ca_f1, cb_f1))
