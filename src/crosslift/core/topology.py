"""core.topology."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


@dataclass
class EdgeTopology:
    """Undirected edges and their faces.

    Attributes
    ----------
    edges : (l, 2) int64, sorted per row
    edge_faces : (l, 2) int64, see the module docstring (-1 where missing)
    face_edges : (m, 3) int64, undirected edge index of edge k of each face
    boundary, interior : (l,) bool
    """

    edges: np.ndarray
    edge_faces: np.ndarray
    face_edges: np.ndarray
    boundary: np.ndarray
    interior: np.ndarray


def edge_topology(F: np.ndarray, n_vertices: int | None = None) -> EdgeTopology:
    """Build the undirected edge list and the edge-face incidence of a manifold mesh."""
    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    if n_vertices is None:
        n_vertices = int(F.max()) + 1
    a = F.ravel()
    b = np.roll(F, -1, axis=1).ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * n_vertices + hi
    uniq, inv = np.unique(key, return_inverse=True)
    edges = np.stack([uniq // n_vertices, uniq % n_vertices], axis=1)
    face_of = np.repeat(np.arange(m), 3)
    side = (a > b).astype(np.int64)  # 0: traverses lo -> hi
    edge_faces = np.full((len(uniq), 2), -1, dtype=np.int64)
    edge_faces[inv, side] = face_of
    boundary = np.any(edge_faces < 0, axis=1)
    return EdgeTopology(edges, edge_faces, inv.reshape(m, 3), boundary, ~boundary)


@dataclass
class PolygonCorners:
    """Flat layout of the corners of a polygon mesh.

    Attributes
    ----------
    vertex : (k,) int64
        Vertex of every corner, faces one after the other, in face order.
    face : (k,) int64
        Face of every corner.
    next, prev : (k,) int64
        Index (into the corner arrays) of the next / previous corner of the same face.
    sizes : (m,) int64
        Number of corners of every face.
    start : (m,) int64
        Index of the first corner of every face.
    """

    vertex: np.ndarray
    face: np.ndarray
    next: np.ndarray
    prev: np.ndarray
    sizes: np.ndarray
    start: np.ndarray

    @property
    def n_faces(self) -> int:
        return len(self.sizes)


# polygon faces: an (m, k) int array or a list of int sequences (k_i each); Faces: or their corners
PolygonFaces: TypeAlias = np.ndarray | Sequence
Faces: TypeAlias = PolygonFaces | PolygonCorners


def polygon_corners(faces: PolygonFaces, n_vertices: int | None = None) -> PolygonCorners:
    """Flatten polygon faces into a :class:`PolygonCorners` layout.

    Parameters
    ----------
    faces : (m, k) int array or list of int sequences
    n_vertices : int, optional
        When given, indices must lie in ``[0, n_vertices)``.

    Raises
    ------
    ValueError
        A face with fewer than 3 corners, or an index out of range.
    """
    if isinstance(faces, np.ndarray) and faces.ndim == 2:
        F = np.asarray(faces, dtype=np.int64)
        m, k = F.shape
        sizes = np.full(m, k, dtype=np.int64)
        flat = F.ravel()
    else:
        polys = [np.asarray(f, dtype=np.int64).ravel() for f in faces]
        sizes = np.array([len(p) for p in polys], dtype=np.int64)
        flat = np.concatenate(polys) if polys else np.zeros(0, np.int64)
    if len(sizes) and sizes.min() < 3:
        raise ValueError(f"a face has {int(sizes.min())} corners; every face needs at least 3")
    if n_vertices is not None and len(flat) and (flat.min() < 0 or flat.max() >= n_vertices):
        raise ValueError(f"face indices must lie in [0, {n_vertices}), found {flat.min()}..{flat.max()}")
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if len(sizes) else sizes
    face = np.repeat(np.arange(len(sizes), dtype=np.int64), sizes)
    local = np.arange(len(flat), dtype=np.int64) - start[face]
    size_c = sizes[face]
    nxt = start[face] + (local + 1) % size_c
    prv = start[face] + (local - 1) % size_c
    return PolygonCorners(flat, face, nxt, prv, sizes, start)


def as_corners(faces: Faces, n_vertices: int | None = None) -> PolygonCorners:
    return faces if isinstance(faces, PolygonCorners) else polygon_corners(faces, n_vertices)


def undirected_edges(c: PolygonCorners) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique undirected edges (l, 2), the edge of every corner's outgoing side (k,), and the
    number of faces on every edge (l,)."""
    a = c.vertex
    b = c.vertex[c.next]
    key = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    edges, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return edges, inv.ravel(), counts


def vertex_valences(faces: Faces, n_vertices: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Valence (number of distinct incident edges) and boundary flag of every vertex.

    Returns
    -------
    valence : (n,) int64
    boundary : (n,) bool
        True for vertices on an edge used by exactly one face.
    used : (n,) bool
        True for vertices used by some face.
    """
    c = as_corners(faces, n_vertices)
    edges, _, counts = undirected_edges(c)
    valence = np.bincount(edges.ravel(), minlength=n_vertices).astype(np.int64)
    boundary = np.zeros(n_vertices, dtype=bool)
    boundary[edges[counts == 1].ravel()] = True
    used = np.zeros(n_vertices, dtype=bool)
    used[c.vertex] = True
    return valence, boundary, used


def triangulate_polygons(faces: Faces) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons: triangles (t, 3) int64 and the polygon of every triangle (t,).

    A quad ``(a, b, c, d)`` becomes ``(a, b, c), (a, c, d)``.
    """
    c = as_corners(faces)
    # corner j >= 1 and j <= size-2 of each face starts a fan triangle (v0, v_j, v_{j+1})
    local = np.arange(len(c.vertex)) - c.start[c.face]
    sel = (local >= 1) & (local <= c.sizes[c.face] - 2)
    j = np.flatnonzero(sel)
    T = np.stack([c.vertex[c.start[c.face[j]]], c.vertex[j], c.vertex[c.next[j]]], axis=1)
    return T.astype(np.int64), c.face[j]


def edge_indices(topo: EdgeTopology, pairs: np.ndarray) -> np.ndarray:
    """Indices into ``topo.edges`` of the vertex pairs ``pairs`` (k, 2); non-edges are dropped."""
    pairs = np.sort(np.asarray(pairs, dtype=np.int64).reshape(-1, 2), axis=1)
    n = int(topo.edges.max()) + 1 if len(topo.edges) else 1
    keys = topo.edges[:, 0] * n + topo.edges[:, 1]
    order = np.argsort(keys)
    want = pairs[:, 0] * n + pairs[:, 1]
    pos = np.clip(np.searchsorted(keys[order], want), 0, max(len(keys) - 1, 0))
    hit = (pairs.max(1) < n) & (keys[order][pos] == want) if len(keys) else np.zeros(len(want), bool)
    return order[pos[hit]]


def corner_fans(faces: Faces, n_vertices: int) -> np.ndarray:
    """Fan label of every corner, (k,) int64 in :class:`PolygonCorners` order.

    Two corners of one vertex are in one fan when their faces share an edge through that vertex
    (on either side of the corner); a vertex whose corners carry more than one label is a
    non-manifold ("bow-tie") vertex. The one fan test of the package: mesh repair splits such
    vertices, quad repair splits pinched ones, and the quality measures count them.
    """
    c = as_corners(faces, n_vertices)
    v = c.vertex
    k = len(v)
    n = max(int(n_vertices), 1)
    # corner at v touches the edges (v, next) and (v, prev): one key per (vertex, edge) side
    keys = np.concatenate([v * n + v[c.next], v * n + v[c.prev]])
    corner = np.concatenate([np.arange(k), np.arange(k)])
    # any order of equal keys links the same corners (the components do not depend on it): the
    # default sort, much faster than a stable one on the tens of millions of keys of a large scan
    order = np.argsort(keys)
    sk, sc = keys[order], corner[order]
    same = sk[1:] == sk[:-1]
    g = sp.coo_matrix((np.ones(int(same.sum())), (sc[:-1][same], sc[1:][same])), shape=(k, k))
    return connected_components(g, directed=False)[1]
