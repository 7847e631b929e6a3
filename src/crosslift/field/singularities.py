"""field.singularities."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from crosslift.core.geometry import Basis, angle_defect, edge_transport, tangent_basis
from crosslift.core.topology import EdgeTopology, edge_topology
from crosslift.errors import CrossLiftWarning


@dataclass
class IndexGeometry:
    """What :func:`vertex_indices` needs of the mesh alone: the edge transports ``ef, eg``
    (crosslift.core.geometry.edge_transport), the angle defects ``K`` and the boundary vertices.
    The geometry prior counts singularities up to eight times per field (the region cost, the
    dipole rule); on a large scan these are a sizeable share of each count."""

    topo: EdgeTopology
    ef: np.ndarray
    eg: np.ndarray
    K: np.ndarray
    boundary: np.ndarray


def index_geometry(V: np.ndarray, F: np.ndarray, topo: EdgeTopology | None = None,
                   frames: Basis | None = None) -> IndexGeometry:
    """The :class:`IndexGeometry` of ``(V, F)``, for many :func:`vertex_indices` calls
    (``frames``: its ``tangent_basis`` when already computed)."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if topo is None:
        topo = edge_topology(F, len(V))
    bx, by, _ = tangent_basis(V, F) if frames is None else frames
    ef, eg = edge_transport(V, F, topo, bx, by)
    boundary = np.zeros(len(V), dtype=bool)
    boundary[topo.edges[topo.boundary].ravel()] = True
    return IndexGeometry(topo, ef, eg, angle_defect(V, F, topo), boundary)


def vertex_indices(V: np.ndarray, F: np.ndarray, field: np.ndarray, n: int = 4, topo: EdgeTopology | None = None,
                   geometry: IndexGeometry | None = None) -> np.ndarray:
    """Index of the n-RoSy field at every vertex, (n_vertices,) float64, in turns.

    For each interior edge the field jump ``delta_e = arg(F_g conj(e_g)^n / (F_f conj(e_f)^n))``
    (principal value, in the discrete Levi-Civita connection) is summed around each vertex; the
    holonomy of that connection is the angle defect ``K_v``, so
    ``index_v = (sum delta_e) / (2 pi n) + K_v / (2 pi)``: a multiple of ``1/n`` at every interior
    vertex. The indices sum to the Euler characteristic on a closed mesh (Poincare-Hopf).
    Boundary vertices get 0. ``geometry`` (:func:`index_geometry`) saves recomputing what
    depends on the mesh alone when the indices of many fields on one mesh are counted.
    """
    geo = index_geometry(V, F, topo) if geometry is None else geometry
    topo, ef, eg = geo.topo, geo.ef, geo.eg
    ei = np.flatnonzero(topo.interior)
    f, g = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    zf = field[f] * np.conj(ef) ** n
    zg = field[g] * np.conj(eg) ** n
    delta = np.angle(zg * np.conj(zf))
    a, b = topo.edges[ei, 0], topo.edges[ei, 1]
    # Around vertex a (counter-clockwise) the edge a->b is crossed from g into f; around b from
    # f into g (see crosslift.core.geometry for the orientation convention).
    nv = len(geo.K)
    s = np.bincount(b, weights=delta, minlength=nv) - np.bincount(a, weights=delta, minlength=nv)
    idx = s / (2 * np.pi * n) + geo.K / (2 * np.pi)
    idx[geo.boundary] = 0.0
    # snap to the exact multiple of 1/n (the value is one up to rounding)
    snapped = np.round(idx * n) / n
    if np.any(np.abs(snapped - idx) > 1e-3):
        warnings.warn("vertex indices are not multiples of 1/n; is the field finite?", CrossLiftWarning, stacklevel=2)
    return snapped
