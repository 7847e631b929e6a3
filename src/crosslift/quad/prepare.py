"""Preparing a cross field at the scale of the quads before integration: turned to follow the
boundary, and pairs of opposite singularities closer than a quad removed
(:func:`crosslift.field.dipoles.cancel_close_dipoles`)."""

from __future__ import annotations

import numpy as np

from crosslift.core.geometry import face_areas, tangent_basis, to_complex
from crosslift.core.topology import edge_topology
from crosslift.field.dipoles import cancel_close_dipoles
from crosslift.field.power_field import PowerFieldSolver

__all__ = ["align_to_boundary", "cancel_close_dipoles"]


def align_to_boundary(V, F, power_field, h: float, topo=None):
    """Make a cross field follow the boundary, as integer iso-lines along the boundary need.

    Faces with a boundary edge get that edge's direction as a hard constraint (the longest one
    where a face has two); every other face keeps its value as a soft constraint of weight
    ``mean area / h^2`` per unit area, so the field turns from the boundary direction to its
    own over about one quad (:class:`crosslift.field.power_field.PowerFieldSolver`). Meshes without
    boundary are returned unchanged.

    Returns
    -------
    (m,) complex128
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    topo = topo if topo is not None else edge_topology(F, len(V))
    P = np.asarray(power_field, dtype=np.complex128)
    be = np.flatnonzero(topo.boundary)
    if len(be) == 0:
        return P.copy()
    bx, by, _ = tangent_basis(V, F)
    side = np.where(topo.edge_faces[be, 0] >= 0, 0, 1)
    bf = topo.edge_faces[be, side]
    ev = V[topo.edges[be, 1]] - V[topo.edges[be, 0]]
    ln = np.linalg.norm(ev, axis=1)
    order = np.argsort(ln)  # the longest edge of a face is written last and wins
    z = to_complex(ev[order], bx[bf[order]], by[bf[order]])
    target = np.zeros(len(F), dtype=np.complex128)
    target[bf[order]] = (z / np.abs(z)) ** 4
    hard = np.unique(bf)
    soft = np.setdiff1d(np.arange(len(F)), hard)
    area = face_areas(V, F)
    # per unit area 1 / h^2 against the dimensionless dual-edge smoothness weights: a
    # smoothing length of about h
    w = area[soft] / h**2
    r = PowerFieldSolver(V, F, topo=topo).solve(soft, P[soft], w, hard_faces=hard,
                                                hard_values=target[hard])
    return r.field

