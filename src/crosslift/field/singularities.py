"""field.singularities."""

from __future__ import annotations

import warnings

import numpy as np

from crosslift.core.geometry import angle_defect, edge_transport, tangent_basis
from crosslift.core.topology import EdgeTopology, edge_topology
from crosslift.errors import CrossLiftWarning


def vertex_indices(V, F, field: np.ndarray, n: int = 4, topo: EdgeTopology | None = None) -> np.ndarray:
    """Index of the n-RoSy field at every vertex, (n_vertices,) float64, in turns.

    For each interior edge the field jump ``delta_e = arg(F_g conj(e_g)^n / (F_f conj(e_f)^n))``
    (principal value, in the discrete Levi-Civita connection) is summed around each vertex; the
    holonomy of that connection is the angle defect ``K_v``, so
    ``index_v = (sum delta_e) / (2 pi n) + K_v / (2 pi)``: a multiple of ``1/n`` at every interior
    vertex. The indices sum to the Euler characteristic on a closed mesh (Poincare-Hopf).
    Boundary vertices get 0.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if topo is None:
        topo = edge_topology(F, len(V))
    bx, by, _ = tangent_basis(V, F)
    ef, eg = edge_transport(V, F, topo, bx, by)
    ei = np.flatnonzero(topo.interior)
    f, g = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    zf = field[f] * np.conj(ef) ** n
    zg = field[g] * np.conj(eg) ** n
    delta = np.angle(zg * np.conj(zf))
    a, b = topo.edges[ei, 0], topo.edges[ei, 1]
    # Around vertex a (counter-clockwise) the edge a->b is crossed from g into f; around b from
    # f into g (see crosslift.geometry for the orientation convention).
    s = np.bincount(b, weights=delta, minlength=len(V)) - np.bincount(a, weights=delta, minlength=len(V))
    K = angle_defect(V, F, topo)
    idx = s / (2 * np.pi * n) + K / (2 * np.pi)
    boundary = np.zeros(len(V), dtype=bool)
    boundary[topo.edges[topo.boundary].ravel()] = True
    idx[boundary] = 0.0
    # snap to the exact multiple of 1/n (the value is one up to rounding)
    snapped = np.round(idx * n) / n
    if np.any(np.abs(snapped - idx) > 1e-3):
        warnings.warn("vertex indices are not multiples of 1/n; is the field finite?", CrossLiftWarning)
    return snapped
