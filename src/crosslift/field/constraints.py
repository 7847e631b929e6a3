"""Geometric constraints for power-field solves: principal curvature directions (the paper's
"curvature-aligned" baseline) and sharp edges (CrossLift appendix, "Sharp Edge Constraints")."""

from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from crosslift.core.geometry import (
    dihedral_angles,
    dual_edge_weights,
    face_areas,
    tangent_basis,
    to_complex,
)
from crosslift.core.linsolve import HermitianSolver
from crosslift.core.topology import EdgeTopology, edge_topology
from crosslift.errors import InputError
from crosslift.field.power_field import PowerFieldSolver
from crosslift.mesh.simplify import decimate


@dataclass
class Constraints:
    """Soft constraints of a power-field solve: ``faces`` (c,) int64, ``values`` (c,) complex
    unit power values, ``weights`` (c,) float64."""

    faces: np.ndarray
    values: np.ndarray
    weights: np.ndarray

    @staticmethod
    def empty() -> Constraints:
        return Constraints(np.zeros(0, np.int64), np.zeros(0, complex), np.zeros(0))

    def __len__(self) -> int:
        return len(self.faces)


# principal curvatures of inputs above this many faces are fitted on a decimated copy of this
# size: the fields that use them follow the curvature at the quad scale (twice the default quad
# edge, FieldOptions.curvature_smoothing), which a few hundred thousand faces resolve many times
# over, while the fit's time grows with the vertices (benchmarks/README.md, "Scale")
CURVATURE_PROXY_FACES = 250_000


@dataclass
class Curvatures:
    """Per-vertex principal curvatures: ``pd1`` (n, 3) direction of maximal curvature, ``k1``,
    ``k2`` (n,) the curvatures, ``proxy_faces`` the faces they were fitted on (the mesh's own
    count when not on a proxy), ``proxy`` the decimated copy ``(Vp, Fp)`` (None when not on one)."""

    pd1: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    proxy_faces: int
    proxy: tuple | None = None


def principal_curvatures(V: np.ndarray, F: np.ndarray, radius: int = 5,
                         max_faces: int | None = CURVATURE_PROXY_FACES) -> Curvatures:
    """libigl's quadric fit over a ``radius``-ring (``principal_curvature``), on a decimated copy of
    ``max_faces`` faces when the mesh has more (None or 0: never).

    On the copy, every input vertex takes the curvature of the nearest copy vertex; the direction
    is projected into the input's face planes where it is used (:func:`curvature_constraints`),
    and its sign does not matter to a power ``u^n`` of even ``n``.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if not max_faces or len(F) <= max_faces:
        pd1, _, k1, k2, _ = igl.principal_curvature(V, F, radius)
        return Curvatures(pd1, k1, k2, len(F))
    Vp, Fp = decimate(V, F, int(max_faces), compact=True)
    pd1, _, k1, k2, _ = igl.principal_curvature(Vp, Fp, radius)
    near = cKDTree(Vp).query(V)[1]
    return Curvatures(pd1[near], k1[near], k2[near], len(Fp), (Vp, Fp))


def curvature_constraints(V: np.ndarray, F: np.ndarray, n: int = 4, radius: int = 5, min_anisotropy: float = 0.05,
                          length: float | None = None, curvatures: Curvatures | None = None) -> Constraints:
    """One constraint per face along the principal curvature directions.

    The vertex directions of maximal curvature (libigl ``principal_curvature``, quadric fit over
    a ``radius``-ring) are projected into each face, raised to the n-th power and averaged.
    The weight is the curvature anisotropy ``|k1 - k2| / (|k1| + |k2|)`` (near 0 at umbilics and
    flat spots, where the directions mean nothing) times the agreement ``|mean of the unit
    powers|`` of the three vertices; faces below ``min_anisotropy`` get no constraint.

    ``length`` (world units) sets the scale the field follows the curvature at. With weights of
    one per face, the smoothness term (dimensionless, per dual edge) and the alignment balance at
    the size of a face, so a fine mesh gets a field that turns with every bump smaller than a
    quad, and a singularity pair for many of them. Multiplying the weights by
    ``min(1, A_f / length^2)`` makes the solve a screened smoothing over ``length`` instead
    (``-Laplace u + u / length^2 = c / length^2`` in the limit), never below one face.
    :func:`crosslift.pipeline.geometric.geometric_field` uses twice the default quad edge length
    (``FieldOptions.curvature_smoothing``); measured in ``benchmarks/quad_quality.py``.

    ``curvatures``: the mesh's :func:`principal_curvatures`, when already computed.
    """

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    cv = curvatures if curvatures is not None else principal_curvatures(V, F, radius)
    pd1, k1, k2 = cv.pd1, cv.k1, cv.k2
    bx, by, _ = tangent_basis(V, F)
    acc = np.zeros(len(F), dtype=np.complex128)
    for k in range(3):
        z = to_complex(pd1[F[:, k]], bx, by)
        mag = np.abs(z)
        acc += np.divide(z, mag, out=np.zeros_like(z), where=mag > 1e-12) ** n
    acc /= 3
    aniso_v = np.abs(k1 - k2) / np.maximum(np.abs(k1) + np.abs(k2), 1e-300)
    aniso = aniso_v[F].mean(1)
    mag = np.abs(acc)
    w = aniso * mag
    keep = (w >= min_anisotropy) & (mag > 1e-9)
    faces = np.flatnonzero(keep)
    w = w[keep]
    if length is not None:
        if not (np.isfinite(length) and length > 0):
            raise InputError(f"the curvature smoothing length must be a positive number, got {length}")
        w = w * np.minimum(1.0, face_areas(V, F)[faces] / float(length) ** 2)
    return Constraints(faces, acc[keep] / mag[keep], w)


def sharp_edges(V: np.ndarray, F: np.ndarray, angle_deg: float = 35.0, topo: EdgeTopology | None = None) -> np.ndarray:
    """Indices of the edges whose |dihedral angle| exceeds ``angle_deg``."""
    topo = topo if topo is not None else edge_topology(F, len(V))
    ang = dihedral_angles(V, F, topo)
    return np.flatnonzero(np.abs(ang) > np.deg2rad(angle_deg))


def sharp_edge_constraints(V: np.ndarray, F: np.ndarray, angle_deg: float = 35.0, n: int = 4,
                           topo: EdgeTopology | None = None, min_agreement: float = 0.9) -> tuple[np.ndarray,
                           np.ndarray, np.ndarray]:
    """Hard constraints aligning the crosses of both faces of every sharp edge with the edge.

    A face on several sharp edges gets the normalised mean of their power values when they
    agree (``|mean| >= min_agreement``, e.g. two edges at 90 degrees); for two edges whose crosses
    are ``t`` apart ``|mean| = |cos(2 t)|``, so the default 0.9 accepts up to about 13 degrees.
    Faces where they conflict
    (a 60-degree corner) get no hard constraint and are left to the smoothness term.

    Returns
    -------
    faces : (h,) int64
    values : (h,) complex128 unit power values
    edges : (s,) int64 indices of the sharp edges (into ``topo.edges``)
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    topo = topo if topo is not None else edge_topology(F, len(V))
    return edge_constraints(V, F, sharp_edges(V, F, angle_deg, topo), n, topo, min_agreement)


def edge_constraints(V: np.ndarray, F: np.ndarray, edges: np.ndarray, n: int = 4, topo: EdgeTopology | None = None,
                     min_agreement: float = 0.9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hard constraints aligning the crosses of both faces of the given ``edges`` (indices into
    ``topo.edges``, e.g. edges an artist marked) with them; as :func:`sharp_edge_constraints`,
    whose returns these are. Boundary edges are left out (the boundary aligns the map anyway)."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    topo = topo if topo is not None else edge_topology(F, len(V))
    edges = np.unique(np.asarray(edges, dtype=np.int64))
    edges = edges[topo.interior[edges]]
    if len(edges) == 0:
        return np.zeros(0, np.int64), np.zeros(0, complex), edges
    bx, by, _ = tangent_basis(V, F)
    e = V[topo.edges[edges, 1]] - V[topo.edges[edges, 0]]
    faces = topo.edge_faces[edges].ravel()
    z = to_complex(np.repeat(e, 2, axis=0), bx[faces], by[faces])
    z = (z / np.abs(z)) ** n
    acc = np.zeros(len(F), dtype=np.complex128)
    cnt = np.zeros(len(F))
    np.add.at(acc, faces, z)
    np.add.at(cnt, faces, 1)
    hit = np.flatnonzero(cnt > 0)
    mean = acc[hit] / cnt[hit]
    ok = np.abs(mean) >= min_agreement
    hit, mean = hit[ok], mean[ok]
    return hit, mean / np.abs(mean), edges


@dataclass
class GeometryAlignment:
    """What :func:`geometry_constraints` found: the constraints and, per face, the curvature
    averaged at the quad scale.

    Attributes
    ----------
    constraints : Constraints
    anisotropy : (m,) float64
        ``|mean of (k1 - k2) u^4| / mean of (|k1| + |k2|)`` over about ``length``: 1 where the
        principal directions are coherent and the surface curves in one direction (cylinders,
        tubes, CAD fillets), near 0 at umbilics, flat spots and where the directions are noise.
    weight : (m,) float64
        The soft threshold of ``anisotropy`` in [0, 1] (0 below ``low``, 1 above ``high``).
    direction : (m,) complex128
        Unit power of the averaged principal direction (0 where it vanished).
    """

    constraints: Constraints
    anisotropy: np.ndarray
    weight: np.ndarray
    direction: np.ndarray


def _screened_scalar(V, F, topo, values, length):
    """Scalar screened smoothing ``(L + A / length^2) x = A / length^2 values`` per face with the
    dimensionless dual-edge weights of the power-field solver (the scalar twin of its solve)."""
    area = face_areas(V, F)
    ei = np.flatnonzero(topo.interior)
    f, g = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    w = dual_edge_weights(V, F, topo, area)
    m = len(F)
    L = sp.coo_matrix((np.r_[w, w, -w, -w], (np.r_[f, g, f, g], np.r_[f, g, g, f])), shape=(m, m)).tocsc()
    s = area / length**2
    # symmetric positive definite: one Cholesky factorization (CHOLMOD when installed; a general
    # LU solve was a sizeable share of the geometry prior's time on large scans)
    return HermitianSolver(L + sp.diags(s)).solve(s * values)


def smoothstep(x: np.ndarray, low: float, high: float) -> np.ndarray:
    t = np.clip((np.asarray(x, dtype=np.float64) - low) / max(high - low, 1e-12), 0.0, 1.0)
    return t * t * (3 - 2 * t)


# the alignment weight factor of the faces anisotropic at the quad scale (geometry_constraints'
# ``strength``): 4 brings the alignment on CAD parts and tubes to the curvature baseline's while
# the organic shapes keep their singularity savings (benchmarks/README.md, "Geometry prior on
# curvature-aligned shapes")
GEOMETRY_STRENGTH = 4.0


def geometry_constraints(V: np.ndarray, F: np.ndarray, length: float, n: int = 4, radius: int = 5, low: float = 0.25,
                         high: float = 0.5, align_length: float | None = None, solver: PowerFieldSolver | None = None,
                         topo: EdgeTopology | None = None, curvatures: Curvatures | None = None,
                         strength: float = GEOMETRY_STRENGTH) -> GeometryAlignment:
    """Principal-direction constraints only where the curvature is anisotropic at the quad scale.

    Per face the traceless part of the shape operator as a 4-RoSy value ``(k1 - k2) u^4``
    (``u`` the direction of maximal curvature, libigl's quadric fit over a ``radius``-ring) and
    its size ``|k1| + |k2|`` are both averaged over about ``length`` (a screened smoothing, the
    4-RoSy one through the solver's connection). Their ratio is the anisotropy *at that scale*:
    where the principal directions are noise (nearly umbilic scans, flat parts), the 4-RoSy values
    cancel in the average and the ratio drops, where the surface bends in one direction over a
    whole quad it stays near 1. Faces get the curvature baseline's per-face direction as a soft
    constraint, with its per-face weight times ``s (1 + (strength - 1) s^2)``, ``s =
    smoothstep(anisotropy; low, high)``, times ``min(1, A_f / align_length^2)`` (the screening of
    :func:`curvature_constraints`); faces below ``low`` get none, so there the smoothness term
    alone decides: the smoothest field, bent only by the aligned parts around.

    ``strength`` (> 0; 1: the baseline's weight times ``s``) is why the aligned parts follow the
    principal directions as closely as the baseline does: there, the baseline's field is held by
    constraints on every face around, while here the unconstrained neighbours pull the kept faces
    towards the smoothest field; a stronger weight where the anisotropy is sure (``s`` near 1)
    holds them, and the ``s^2`` leaves the fringe, where the constraint fades into the free
    region, as soft as before (a factor on every kept face cost more singularities for the same
    alignment; measured in ``benchmarks/geometry_prior.py``).

    ``solver``: a :class:`crosslift.field.power_field.PowerFieldSolver` of the mesh to reuse;
    ``curvatures``: its :func:`principal_curvatures`, when already computed (fitted once for
    both uses here).
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if not (np.isfinite(length) and length > 0):
        raise InputError(f"the geometry prior's averaging length must be a positive number, got {length}")
    if not (np.isfinite(strength) and strength > 0):
        raise InputError(f"the geometry prior's alignment strength must be a positive number, got {strength}")
    solver = solver if solver is not None else PowerFieldSolver(V, F, n, topo=topo)
    cv = curvatures if curvatures is not None else principal_curvatures(V, F, radius)
    pd1, k1, k2 = cv.pd1, cv.k1, cv.k2
    acc = np.zeros(len(F), dtype=np.complex128)
    for k in range(3):
        z = to_complex(pd1[F[:, k]], solver.bx, solver.by)
        mag = np.abs(z)
        d = np.abs(k1 - k2)[F[:, k]]
        acc += d * np.divide(z, mag, out=np.zeros_like(z), where=mag > 1e-12) ** n
    acc /= 3
    size = (np.abs(k1) + np.abs(k2))[F].mean(1)
    area = solver.areas
    s = area / float(length) ** 2
    faces = np.arange(len(F))
    # scale-free: the solve is linear, so divide by a typical curvature first for conditioning
    ref = max(float(np.average(size, weights=area)), 1e-300)
    avg = solver.solve(faces, acc / ref, s).raw * ref
    avg_size = _screened_scalar(V, F, solver.topo, size, float(length))
    aniso = np.clip(np.abs(avg) / np.maximum(avg_size, 1e-300), 0.0, 1.0)
    weight = smoothstep(aniso, low, high)
    mag = np.abs(avg)
    direction = np.divide(avg, mag, out=np.zeros_like(avg), where=mag > 1e-300)
    # where the field aligns it follows the per-face directions of the paper's curvature
    # baseline (the average only decides where): on anisotropic shapes the two priors agree
    base = curvature_constraints(V, F, n, radius, min_anisotropy=0.0, curvatures=cv)
    local = np.zeros(len(F))
    local_dir = np.zeros(len(F), dtype=np.complex128)
    local[base.faces] = base.weights
    local_dir[base.faces] = base.values
    keep = (weight > 0) & (local > 0)
    fk = np.flatnonzero(keep)
    w = weight[fk] * (1 + (float(strength) - 1) * weight[fk] ** 2) * local[fk]
    if align_length is not None:
        w = w * np.minimum(1.0, area[fk] / float(align_length) ** 2)
    return GeometryAlignment(Constraints(fk, local_dir[fk], w), aniso, weight, direction)
