"""Quad density: where the quads should be smaller or larger.

A *density* is a per-face relative number of quads per unit area, ``d_f > 0``. The seamless map
(:func:`crosslift.quad.seamless.parameterize`) then aims at the local edge length
``h_f = h / sqrt(d_f)``: the gradient target of face ``f`` is the cross frame scaled by
``1 / h_f``. Densities are normalised to an area-weighted mean of 1 (:func:`normalized_density`),
so the predicted count ``sum_f area_f / h_f**2 = A / h**2`` stays the count asked for.

Two sources, multiplied:

* **adaptive size** (:func:`curvature_density`, ``--adaptive A`` in 0..1, as Quad Remesher's and
  ZRemesher's adaptive size): smaller quads where the surface bends more, from the absolute
  mean curvature averaged over about a quad;
* **painted density** (``--density FILE`` with a per-vertex scalar, or the input's vertex
  colours through :func:`colors_to_density`), averaged to the faces by
  :func:`face_density_from_vertices`.

A size that changes from face to face makes the scaled frame non-integrable, and the least-squares
seamless solve absorbs the difference; the density is smoothed over about one quad
(:func:`smooth_face_scalar`, in log space) so that the size changes little within a quad.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from crosslift.core.geometry import dihedral_angles, dual_edge_weights, edge_transport, face_areas, tangent_basis
from crosslift.core.linsolve import HermitianSolver
from crosslift.core.topology import EdgeTopology, edge_topology
from crosslift.errors import InputError
from crosslift.io.vertex_data import read_vertex_colors, read_vertex_scalars
from crosslift.mesh.types import Mesh

__all__ = ["normalized_density", "smooth_face_scalar", "absolute_mean_curvature", "curvature_density",
           "face_density_from_vertices", "colors_to_density", "predicted_quads", "quad_density",
           "painted_vertex_density", "density_turning", "density_adapted_field", "smallest_eigenvalue",
           "VERTEX_COLORS",
           "MAX_DENSITY_RATIO", "DENSITY_DETREND"]

# density_adapted_field: the pull towards the input field and the share of the smoothest field
# of the scaled metric (measured in benchmarks/README.md, section Density)
ADAPT_WEIGHT = 0.1
ADAPT_SHIFT = 0.9

# with a density, the curl reduction's scale keeps only its variation within this many quad
# edges (quad.seamless.build_seamless_system; measured in benchmarks/README.md, section Density)
DENSITY_DETREND = 2.0

# the largest ratio of densities the map follows (16: quads 4x longer edges in the sparsest
# place than in the densest); beyond it the scaled frame is too far from integrable and the
# rounding folds the map
MAX_DENSITY_RATIO = 16.0


def normalized_density(V: np.ndarray, F: np.ndarray, density: np.ndarray) -> np.ndarray:
    """``density`` (m,) divided by its area-weighted mean, clamped to a ratio of
    :data:`MAX_DENSITY_RATIO` between its largest and smallest value.

    Raises
    ------
    InputError
        A density of the wrong length, not finite or not positive somewhere.
    """
    d = np.asarray(density, dtype=np.float64).ravel()
    if len(d) != len(F):
        raise InputError(f"the quad density has {len(d)} face values but the mesh has {len(F)} faces")
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise InputError("the quad density must be a positive finite number everywhere")
    hi = float(d.max())
    d = np.clip(d, hi / MAX_DENSITY_RATIO, hi)
    area = face_areas(V, F)
    return d / (np.sum(area * d) / area.sum())


def predicted_quads(V: np.ndarray, F: np.ndarray, h: float, density: np.ndarray | None = None) -> float:
    """``sum_f area_f d_f / h**2``: the quads of edge ``h / sqrt(d_f)`` that cover the surface."""
    area = face_areas(V, F)
    d = np.ones(len(F)) if density is None else np.asarray(density, dtype=np.float64)
    return float(np.sum(area * d) / h**2)


def smooth_face_scalar(V: np.ndarray, F: np.ndarray, x: np.ndarray, length: float,
                       topo: EdgeTopology | None = None) -> np.ndarray:
    """Heat diffusion of a per-face scalar ``x`` (m,) over about ``length``: solves
    ``(M + length**2 L) y = M x`` with ``M`` the face areas and ``L`` the dual-graph Laplacian of
    :func:`crosslift.core.geometry.dual_edge_weights` (the cotangent-like weights ``|e| / |e*|``)."""
    x = np.asarray(x, dtype=np.float64)
    if not length > 0:
        return x.copy()
    return face_smoother(V, F, length, topo)(x)


def face_smoother(V: np.ndarray, F: np.ndarray, length: float, topo: EdgeTopology | None = None):
    """:func:`smooth_face_scalar` over ``length`` (> 0) factored once: a function of ``x`` (m,)
    that returns the smoothed (m,) float64 (for the many rounds of one mesh)."""
    topo = topo or edge_topology(F, len(V))
    area = face_areas(V, F)
    ei = np.flatnonzero(topo.interior)
    w = dual_edge_weights(V, F, topo)
    a, b = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    m = len(F)
    W = sp.coo_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(m, m)).tocsr()
    L = sp.diags(np.asarray(W.sum(1)).ravel()) - W
    solve = spla.factorized((sp.diags(area) + length**2 * L).tocsc())
    return lambda x: solve(area * np.asarray(x, dtype=np.float64))


def absolute_mean_curvature(V: np.ndarray, F: np.ndarray, topo: EdgeTopology | None = None) -> np.ndarray:
    """Per-face absolute mean curvature (m,) float64, 1 / length: every interior edge gives
    ``|e| |theta_e| / 4`` (half its integrated mean curvature ``|e| theta_e / 2``) to each of its
    two faces, divided by the face area (a sphere of radius r: 1 / r on average)."""
    topo = topo or edge_topology(F, len(V))
    theta = dihedral_angles(V, F, topo)
    ei = np.flatnonzero(topo.interior)
    length = np.linalg.norm(V[topo.edges[ei, 1]] - V[topo.edges[ei, 0]], axis=1)
    k = 0.25 * length * np.abs(theta[ei])
    per_face = np.bincount(topo.edge_faces[ei, 0], k, len(F)) + np.bincount(topo.edge_faces[ei, 1], k, len(F))
    return per_face / np.maximum(face_areas(V, F), 1e-300)


def curvature_density(V: np.ndarray, F: np.ndarray, h: float, adaptive: float,
                      topo: EdgeTopology | None = None) -> np.ndarray:
    """Adaptive size: density ``(1 + k_f / k_mean) ** (2 A)`` (m,), with ``k`` the absolute mean
    curvature smoothed over one quad edge ``h`` and ``k_mean`` its area-weighted mean; the edge
    length goes down as ``(1 + k / k_mean) ** -A``. ``A = 0`` gives 1 everywhere; ``A = 1`` lets
    the edge length vary by up to 1 + 3 A (4x), the densest place at the most curved one.

    Raises
    ------
    InputError
        ``adaptive`` outside [0, 1].
    """
    if not (0.0 <= float(adaptive) <= 1.0):
        raise InputError(f"--adaptive must be between 0 and 1, got {adaptive}")
    if adaptive == 0:
        return np.ones(len(F))
    topo = topo or edge_topology(F, len(V))
    k = smooth_face_scalar(V, F, absolute_mean_curvature(V, F, topo), h, topo)
    area = face_areas(V, F)
    mean = float(np.sum(area * k) / area.sum())
    if not mean > 0:
        return np.ones(len(F))  # a flat mesh: nothing to adapt to
    d = (1.0 + np.maximum(k, 0.0) / mean) ** (2.0 * adaptive)
    return np.minimum(d, d.min() * (1.0 + 3.0 * adaptive) ** 2)


def face_density_from_vertices(V: np.ndarray, F: np.ndarray, values: np.ndarray, h: float | None = None,
                               topo: EdgeTopology | None = None) -> np.ndarray:
    """Per-face density (m,) from a per-vertex one (n,): the geometric mean of the three corners,
    smoothed (in log space) over ``h`` when given.

    Raises
    ------
    InputError
        Wrong length, values that are not finite or not positive.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    if len(v) != len(V):
        raise InputError(f"the density has {len(v)} values but the mesh has {len(V)} vertices; "
                         "give one value per vertex of the input mesh")
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        bad = int(np.flatnonzero(~np.isfinite(v) | (v <= 0))[0])
        raise InputError(f"the density must be positive and finite at every vertex (vertex {bad} has {v[bad]!r})")
    logd = np.log(v)[F].mean(1)
    if h is not None:
        logd = smooth_face_scalar(V, F, logd, h, topo)
    return np.exp(logd)


def colors_to_density(colors: np.ndarray) -> np.ndarray:
    """Painted density of vertex colours (n, 3 or 4), RGB in 0..1 (or 0..255 integers): ``4 **
    (R - B)``, as ZRemesher's polypaint: red paints 4x the quads per area, blue a quarter, and
    white, grey and black leave the size as it is."""
    c = np.asarray(colors)
    if c.ndim != 2 or c.shape[1] < 3:
        raise InputError(f"vertex colours must be (n, 3) or (n, 4), got {c.shape}")
    c = c[:, :3].astype(np.float64)
    if np.issubdtype(np.asarray(colors).dtype, np.integer) or c.max(initial=0.0) > 1.0:
        c = c / 255.0
    return 4.0 ** (c[:, 0] - c[:, 2])


def quad_density(V: np.ndarray, F: np.ndarray, h: float, adaptive: float = 0.0,
                 painted: np.ndarray | None = None) -> np.ndarray | None:
    """The density the seamless map follows (m,), normalised (:func:`normalized_density`): the
    painted per-face density (or 1) times the adaptive one (:func:`curvature_density`). None
    when both are off (uniform quads, the map exactly as without a density)."""
    if not adaptive and painted is None:
        return None
    d = np.ones(len(F)) if painted is None else np.asarray(painted, dtype=np.float64)
    if adaptive:
        d = d * curvature_density(V, F, h, adaptive)
    return normalized_density(V, F, d)


VERTEX_COLORS = "vertex-colors"


def painted_vertex_density(mesh: Mesh, spec: str | os.PathLike | np.ndarray | None) -> np.ndarray | None:
    """The painted density (n,) at the vertices of ``mesh`` (a :class:`crosslift.mesh.types.Mesh`)
    from ``spec``: None (no painting), ``"vertex-colors"`` (``mesh.vertex_colors``, else the colours
    of the file ``mesh.source``, through :func:`colors_to_density`), a path (a ``.npy`` or text
    file, :func:`crosslift.io.vertex_data.read_vertex_scalars`) or an array. File values and
    arrays of the input's vertex count are per input vertex (mapped through
    ``mesh.vertex_map``, so repairs that merge or split vertices keep the painting); an array of
    ``mesh``'s vertex count is taken as it is.

    Raises
    ------
    InputError
        No colours, an unreadable file, a wrong count, values that are not positive and finite.
    """
    if spec is None:
        return None
    n = len(mesh.V)
    vmap = np.asarray(mesh.vertex_map, dtype=np.int64)
    if isinstance(spec, str) and spec == VERTEX_COLORS:
        colors = getattr(mesh, "vertex_colors", None)
        if colors is not None:
            values = colors_to_density(colors)
            per_input = False
        elif mesh.source:
            values, per_input = colors_to_density(read_vertex_colors(mesh.source)), True
        else:
            raise InputError("the mesh has no vertex colours; give --density FILE with one value per vertex")
    elif isinstance(spec, (str, os.PathLike)):
        values, per_input = read_vertex_scalars(spec), True
    else:
        values = np.asarray(spec, dtype=np.float64).ravel()
        per_input = len(values) != n
    n_input = int(vmap.max()) + 1 if len(vmap) else 0
    if per_input:
        if len(values) < n_input:
            raise InputError(f"the density has {len(values)} values but the mesh has {n_input} vertices; "
                             "give one value per vertex of the input mesh, in its order")
        values = values[vmap]
    if len(values) != n:
        raise InputError(f"the density has {len(values)} values but the mesh has {n} vertices")
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        bad = int(np.flatnonzero(~np.isfinite(values) | (values <= 0))[0])
        raise InputError(f"the density must be positive and finite at every vertex (vertex {bad} has {values[bad]!r})")
    return values


def density_turning(V: np.ndarray, F: np.ndarray, density: np.ndarray, topo: EdgeTopology | None = None) -> np.ndarray:
    """The frame turning a density asks for across the interior edges (l_i,) float64, in the order
    of ``flatnonzero(topo.interior)``: with the log-scale ``sigma = log(density) / 2`` at the
    vertices (area-weighted over their faces), Cauchy-Riemann (a map ``grad u = e^sigma X`` is
    conformal only if ``grad theta = J grad sigma``) asks the frame to turn by
    ``(sigma_b - sigma_a) / w_e`` from ``edge_faces[e, 0]`` to ``[e, 1]`` (``a -> b`` the edge,
    ``w_e`` the dual-edge weight), the convention of :func:`crosslift.quad.curl.conformal_scale`."""
    topo = topo or edge_topology(F, len(V))
    area = face_areas(V, F)
    logd = 0.5 * np.log(np.asarray(density, dtype=np.float64))
    num = np.bincount(F.ravel(), np.repeat(area * logd, 3), len(V))
    den = np.bincount(F.ravel(), np.repeat(area, 3), len(V))
    sigma = num / np.maximum(den, 1e-300)
    ei = np.flatnonzero(topo.interior)
    return (sigma[topo.edges[ei, 1]] - sigma[topo.edges[ei, 0]]) / dual_edge_weights(V, F, topo)


def smallest_eigenvalue(L: Any, M: np.ndarray, iterations: int = 12) -> float:
    """About the smallest eigenvalue of ``L x = mu diag(M) x`` (``L`` Hermitian positive
    semi-definite): the Rayleigh quotient after ``iterations`` inverse iterations with one
    factorization of ``L + 1e-6 mean(diag L) M`` (an upper bound of the eigenvalue, within a few
    percent after a dozen steps on the shared meshes; ARPACK's shift-invert took many times
    longer)."""
    M = np.asarray(M, dtype=np.float64)
    eps = 1e-6 * float(np.real(L.diagonal()).mean())
    solver = HermitianSolver(sp.csr_matrix(L + sp.diags(eps * M)))
    x = np.random.default_rng(0).standard_normal(len(M)) + 0j
    for _ in range(iterations):
        x = solver.solve(M * x)
        x /= np.sqrt(np.real(np.vdot(x, M * x)))
    return max(float(np.real(np.vdot(x, L @ x))), 0.0)


def density_adapted_field(V: np.ndarray, F: np.ndarray, power: np.ndarray, density: np.ndarray, h: float,
                          weight: float = ADAPT_WEIGHT, shift: float = ADAPT_SHIFT,
                          topo: EdgeTopology | None = None) -> np.ndarray:
    """A cross field (m,) unit complex128 that turns as ``density`` asks (:func:`density_turning`)
    while keeping what it can of ``power``.

    The transport across every edge is turned by the density's turning: the Levi-Civita
    connection of the metric scaled by the density, whose curvature is that of the surface minus
    the Laplacian of the log-scale. The field solves Knoeppel et al. 2013's aligned smoothest
    field for it, ``(L - s (mu + c) M + c M) Y = c M P`` (``L`` the smoothness of the turned
    transport, ``M`` the face areas over ``h**2``, ``mu`` the smallest eigenvalue of ``L Y = mu M
    Y``, ``c = weight``, ``s = shift`` in [0, 1)): ``s`` near 1 lets the smoothest field of the
    scaled metric through, which moves the singularities to where the scaled metric bends and
    so lets the grid change its density (a field that merely stays close to ``power`` keeps the
    rows of the map running through the change, and only one direction scales). The defaults
    ``s = 0.9``, ``c = 0.1`` came closest to the density painted on a sphere (benchmarks/README.md,
    "Adaptive size and painted density").
    """
    topo = topo or edge_topology(F, len(V))
    P = np.asarray(power, dtype=np.complex128)
    bx, by, _ = tangent_basis(V, F)
    ef, eg = edge_transport(V, F, topo, bx, by)
    ei = np.flatnonzero(topo.interior)
    f0, f1 = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    turn = np.exp(4j * density_turning(V, F, density, topo))
    rows = np.r_[np.arange(len(ei)), np.arange(len(ei))]
    D = sp.csr_matrix((np.r_[np.conj(eg) ** 4, -turn * np.conj(ef) ** 4], (rows, np.r_[f1, f0])),
                      shape=(len(ei), len(F)))
    L = (D.conj().T @ sp.diags(dual_edge_weights(V, F, topo)) @ D).tocsc()
    M = face_areas(V, F) / h**2
    mu = smallest_eigenvalue(L, M) if shift > 0 else 0.0
    K = sp.csr_matrix(L + sp.diags((weight - shift * (mu + weight)) * M))
    try:
        Y = HermitianSolver(K).solve(weight * M * P)
    except Exception:  # noqa: BLE001 - a shift too close to the spectrum: the unshifted solve
        Y = HermitianSolver(sp.csr_matrix(L + sp.diags(weight * M))).solve(weight * M * P)
    mag = np.abs(Y)
    return np.where(mag > 1e-12 * max(float(mag.max(initial=0.0)), 1e-300), Y / np.maximum(mag, 1e-300), P)
