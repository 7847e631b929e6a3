"""Rescaling a cross field per face towards a curl-free field before integration (a linear
stand-in for the curl reduction of Meekes and Vaxman 2021)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from crosslift.core.geometry import dual_edge_weights, face_areas
from crosslift.core.topology import EdgeTopology


def conformal_scale(V: np.ndarray, F: np.ndarray, topo: EdgeTopology, ei: np.ndarray, rho: np.ndarray,
                    clamp: float = 4.0) -> np.ndarray:
    """Per-face isotropic scale ``exp(sigma)`` that makes the scaled cross field as close to
    curl free as a scale can (a linear stand-in for curl reduction, Meekes and Vaxman 2021).

    A map ``u + i v`` with ``grad u = e^sigma X`` is conformal, so ``log`` of its derivative,
    ``sigma - i theta``, is holomorphic: ``grad sigma = J grad theta`` (Cauchy-Riemann), with
    ``theta`` the frame angle relative to parallel transport. Discretely the frame turns by
    ``-rho_e`` across the dual of edge ``e`` (from ``edge_faces[e, 0]`` to ``[e, 1]``), which
    asks ``sigma_b - sigma_a = w_e (-rho_e)`` along the primal edge ``a -> b``
    (``w_e = |e| / |e*|``); ``sigma`` solves that in least squares (weights ``1 / w_e``), is
    clamped to ``[1/clamp, clamp]`` in scale (near singularities the exact ``sigma`` has a
    logarithmic pole) and normalised to an area-weighted mean square of 1, so that the number
    of quads stays that of the unscaled field.

    Returns
    -------
    (m,) float64
    """
    n = len(V)
    w = dual_edge_weights(V, F, topo)
    a, b = topo.edges[ei, 0], topo.edges[ei, 1]
    target = w * (-rho)
    c = 1.0 / np.maximum(w, 1e-12)
    rows = np.r_[np.arange(len(a)), np.arange(len(a))]
    D = sp.csr_matrix((np.r_[-np.ones(len(a)), np.ones(len(a))], (rows, np.r_[a, b])), shape=(len(a), n))
    L = (D.T @ sp.diags(c) @ D).tocsc()
    rhs = D.T @ (c * target)
    L = L + sp.identity(n) * (1e-8 * float(L.diagonal().mean()))
    sigma = spla.spsolve(L, rhs)
    sf = sigma[F].mean(1)
    area = face_areas(V, F)
    sf -= np.sum(area * sf) / area.sum()
    sf = np.clip(sf, -np.log(clamp), np.log(clamp))
    scale = np.exp(sf)
    # the quad count goes with the integral of scale^2: keep it as without the scaling
    return scale / np.sqrt(np.sum(area * scale**2) / area.sum())
