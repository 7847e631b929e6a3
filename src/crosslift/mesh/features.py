"""Feature lines of a mesh's attributes: material borders, UV seams, boundaries.

``--feature-lines materials,seams,boundaries`` makes these edges hard constraints like sharp
edges: the cross field follows them (:func:`crosslift.field.constraints.edge_constraints`) and
the seamless map puts them on integer iso-lines, so they become quad edges
(``feature_edges`` of :func:`crosslift.quad.seamless.parameterize`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from crosslift.core.topology import edge_topology
from crosslift.errors import InputError

FEATURE_LINES = ("materials", "seams", "boundaries")


def parse_feature_lines(spec) -> tuple[str, ...]:
    """``"materials,seams"`` (or a sequence of names) -> ``("materials", "seams")``; empty or
    None -> ``()``.

    Raises
    ------
    InputError
        A name that is not one of :data:`FEATURE_LINES`.
    """
    if spec is None:
        return ()
    names = [s.strip().lower() for s in (spec.split(",") if isinstance(spec, str) else spec)]
    names = [n for n in names if n]
    bad = [n for n in names if n not in FEATURE_LINES]
    if bad:
        raise InputError(f"unknown feature line kind '{bad[0]}' in --feature-lines; use a comma-separated list "
                         f"of {', '.join(FEATURE_LINES)}")
    return tuple(dict.fromkeys(names))


def edge_corners(F, topo):
    """For every interior edge ``e`` (of ``topo``): its faces ``f0, f1`` and, per face, the local
    corners holding its lower and its higher vertex: ``(f0, f1, lo0, hi0, lo1, hi1)``, each (l,)
    int64 (interior edges only, in the order of ``np.flatnonzero(topo.interior)``)."""
    F = np.asarray(F, dtype=np.int64)
    ei = np.flatnonzero(topo.interior)
    f0, f1 = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    lo, hi = topo.edges[ei, 0], topo.edges[ei, 1]
    lo0 = np.argmax(F[f0] == lo[:, None], axis=1)
    hi0 = np.argmax(F[f0] == hi[:, None], axis=1)
    lo1 = np.argmax(F[f1] == lo[:, None], axis=1)
    hi1 = np.argmax(F[f1] == hi[:, None], axis=1)
    return ei, f0, f1, lo0, hi0, lo1, hi1


def uv_seam_edges(F, uv, topo=None, tol: float = 1e-9) -> np.ndarray:
    """(k,) int64 interior edges whose two faces give one of its vertices different UVs.

    Parameters
    ----------
    F : (m, 3) int64
    uv : (m, 3, 2) float64, per-corner texture coordinates
    """
    F = np.asarray(F, dtype=np.int64)
    uv = np.asarray(uv, dtype=np.float64)
    topo = topo or edge_topology(F)
    ei, f0, f1, lo0, hi0, lo1, hi1 = edge_corners(F, topo)
    d = np.maximum(np.abs(uv[f0, lo0] - uv[f1, lo1]).max(1), np.abs(uv[f0, hi0] - uv[f1, hi1]).max(1))
    return ei[d > tol]


def material_border_edges(F, face_label, topo=None) -> np.ndarray:
    """(k,) int64 interior edges between faces of different ``face_label`` (m,)."""
    topo = topo or edge_topology(np.asarray(F, dtype=np.int64))
    lab = np.asarray(face_label)
    ei = np.flatnonzero(topo.interior)
    return ei[lab[topo.edge_faces[ei, 0]] != lab[topo.edge_faces[ei, 1]]]


def uv_charts(F, uv, topo=None) -> np.ndarray:
    """(m,) int64 UV chart of every face: the faces reached without crossing a UV seam."""
    F = np.asarray(F, dtype=np.int64)
    topo = topo or edge_topology(F)
    ei = np.flatnonzero(topo.interior)
    keep = np.ones(len(topo.edges), dtype=bool)
    keep[uv_seam_edges(F, uv, topo)] = False
    e = ei[keep[ei]]
    m = len(F)
    g = sp.coo_matrix((np.ones(len(e)), (topo.edge_faces[e, 0], topo.edge_faces[e, 1])), shape=(m, m))
    return connected_components(g, directed=False)[1].astype(np.int64)


def feature_line_edges(mesh, kinds, topo=None) -> np.ndarray:
    """(k,) int64 edges (of ``edge_topology(mesh.F)``) of the feature lines ``kinds`` (a subset of
    :data:`FEATURE_LINES`, or their comma-separated names). A kind the mesh has nothing of (no
    materials, no UVs, no boundary) adds nothing."""
    kinds = parse_feature_lines(kinds)
    topo = topo or edge_topology(mesh.F, len(mesh.V))
    parts = [np.zeros(0, np.int64)]
    if "materials" in kinds and mesh.face_material is not None:
        parts.append(material_border_edges(mesh.F, mesh.face_material, topo))
    if "seams" in kinds and mesh.uv is not None:
        parts.append(uv_seam_edges(mesh.F, mesh.uv, topo))
    if "boundaries" in kinds:
        parts.append(np.flatnonzero(topo.boundary))
    return np.unique(np.concatenate(parts)).astype(np.int64)
