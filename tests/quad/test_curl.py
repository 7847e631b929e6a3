"""Conformal rescaling of the cross towards a curl-free field."""

import numpy as np

from crosslift.core.geometry import directions_to_power
from quad.helpers import annulus


def test_conformal_scale_of_the_radial_field_is_one_over_r():
    # the radial cross field on a flat annulus integrates conformally to log z: |grad u| = 1/r
    from crosslift.core.geometry import edge_transport, tangent_basis
    from crosslift.core.topology import edge_topology
    from crosslift.quad.curl import conformal_scale

    V, F = annulus()
    c = V[F].mean(1)
    P = directions_to_power(V, F, np.c_[c[:, 0], c[:, 1], np.zeros(len(c))])
    topo = edge_topology(F, len(V))
    bx, by, _ = tangent_basis(V, F)
    ef, eg = edge_transport(V, F, topo, bx, by)
    ei = np.flatnonzero(topo.interior)
    u = np.exp(1j * np.angle(P) / 4)
    w = np.conj(u[topo.edge_faces[ei, 1]]) * eg * u[topo.edge_faces[ei, 0]] * np.conj(ef)
    rho = np.angle(w * 1j ** (-np.round(np.angle(w) / (np.pi / 2))))
    s = conformal_scale(V, F, topo, ei, rho, clamp=100.0)
    r = np.linalg.norm(c, axis=1)
    prod = s * r
    assert np.std(prod) / np.mean(prod) < 0.05
