"""Connected regions of an aligned face set and the singularities each one costs.

The geometry prior aligns the field to the principal directions only where the curvature is
anisotropic at the quad scale; those faces fall into connected regions (a tube, a fillet strip,
a finger-like bump). Following a region can cost singularities the smoothest field does not
have (a short bump: valence-3 vertices at its tip, valence-5 at its foot), which a long tube or
fillet, over its much larger area, does not. :func:`region_singularity_cost` counts, per region,
the singularities of the aligned field near it against those of a reference field (the
smoothest one), so a caller can drop the regions whose area per added singularity is small.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from crosslift.core.geometry import face_areas, tangent_basis, to_complex, to_world
from crosslift.core.topology import EdgeTopology
from crosslift.field.constraints import Constraints
from crosslift.field.power_field import PowerFieldResult, PowerFieldSolver
from crosslift.field.singularities import vertex_indices


@dataclass
class RegionCosts:
    """Per-region costs of an aligned face set.

    Attributes
    ----------
    labels : (m,) int64
        Region of every face (-1 where the face is not in the set).
    area : (r,) float64
        Area of each region.
    added : (r,) int64
        Singular valence defects (``n |index|`` summed) of the aligned field near the region minus
        those of the reference field there.
    vertex_labels : (n_vertices,) int64
        The region each vertex counts for (-1: none within the radius).
    """

    labels: np.ndarray
    area: np.ndarray
    added: np.ndarray
    vertex_labels: np.ndarray

    @property
    def n_regions(self) -> int:
        return int(len(self.area))


def face_regions(topo: EdgeTopology, in_set: np.ndarray) -> np.ndarray:
    """Edge-connected components of the faces where ``in_set`` is true: (m,) int64 labels,
    -1 outside the set."""
    in_set = np.asarray(in_set, dtype=bool)
    m = len(in_set)
    ei = np.flatnonzero(topo.interior)
    f, g = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    both = in_set[f] & in_set[g]
    A = sp.coo_matrix((np.ones(int(both.sum())), (f[both], g[both])), shape=(m, m)).tocsr()
    _, comp = connected_components(A, directed=False)
    labels = np.full(m, -1, dtype=np.int64)
    idx = np.flatnonzero(in_set)
    # renumber the components of the set 0..r-1 (the faces outside are singleton components)
    _, labels[idx] = np.unique(comp[idx], return_inverse=True)
    return labels


def vertex_regions(V: np.ndarray, F: np.ndarray, topo: EdgeTopology, labels: np.ndarray, radius: float) -> np.ndarray:
    """The region each vertex counts for: the region of the nearest vertex of a region's faces
    along the mesh edges, where that is at most ``radius`` away (-1 otherwise)."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    nv = len(V)
    own = np.full(nv, -1, dtype=np.int64)
    fin = np.flatnonzero(labels >= 0)
    # a vertex shared by two regions (through a corner only) counts for the larger label: rare
    np.maximum.at(own, F[fin].ravel(), np.repeat(labels[fin], 3))
    src = np.flatnonzero(own >= 0)
    if len(src) == 0:
        return own
    a, b = topo.edges[:, 0], topo.edges[:, 1]
    w = np.maximum(np.linalg.norm(V[a] - V[b], axis=1), 1e-300)
    G = sp.coo_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(nv, nv)).tocsr()
    dist, _, sources = dijkstra(G, directed=True, indices=src, limit=float(radius), min_only=True,
                                return_predecessors=True)
    out = np.full(nv, -1, dtype=np.int64)
    hit = np.isfinite(dist) & (sources >= 0)
    out[hit] = own[sources[hit]]
    return out


def region_singularity_cost(V: np.ndarray, F: np.ndarray, topo: EdgeTopology, in_set: np.ndarray, index: np.ndarray,
                            reference_index: np.ndarray, radius: float = np.inf, n: int = 4,
                            weight: np.ndarray | None = None) -> RegionCosts:
    """Regions of ``in_set`` (face mask) and the singularities each adds.

    ``index`` and ``reference_index`` are the vertex indices (in turns,
    :func:`crosslift.field.singularities.vertex_indices`) of the aligned field and of the field
    it is compared with; a vertex counts for the nearest region within ``radius`` (mesh-edge
    distance; the default, infinite, splits the whole mesh among the regions): a tube's cap or
    a bump's tip is not anisotropic, so the singularities its alignment puts there lie outside
    the aligned faces. ``weight`` (per face, optional) weights the area of each region.
    """
    labels = face_regions(topo, in_set)
    r = int(labels.max()) + 1 if len(labels) else 0
    fa = face_areas(V, F) * (1.0 if weight is None else np.asarray(weight, dtype=np.float64))
    area = np.bincount(labels[labels >= 0], weights=fa[labels >= 0], minlength=r)
    vl = vertex_regions(V, F, topo, labels, radius)
    on = vl >= 0
    defects = np.rint(n * np.abs(np.asarray(index))).astype(np.int64)
    ref = np.rint(n * np.abs(np.asarray(reference_index))).astype(np.int64)
    added = (np.bincount(vl[on], weights=defects[on], minlength=r)
             - np.bincount(vl[on], weights=ref[on], minlength=r)).astype(np.int64)
    return RegionCosts(labels, area, added, vl)


# aligned regions that add singularities get at least this much aligned area (in default quads,
# h^2) per added valence defect, or their constraints are dropped (FieldOptions.
# geometry_region_cost): the value lies between what bumpy-cube's bumps and rounded edges buy per
# defect and the least that the curvature-aligned shapes (tubes, limbs, fillets) buy;
# benchmarks/README.md, "Singularity cost of aligned regions"
REGION_COST = 80.0
# regions smaller than a 2 x 2 patch of default quads are left as they are: such a speck carries
# no singularity pattern of its own, and the singularities nearest to it belong to the shape
# around (dropping them changed the singularities of rocker-arm and spot and lowered spot's mean SJ;
# benchmarks/README.md, "Singularity cost of aligned regions")
MIN_REGION_AREA = 4.0


@dataclass
class RegionChoice:
    """The outcome of :func:`drop_costly_regions`.

    Attributes
    ----------
    result : the power-field solve kept (the input one when nothing was dropped)
    keep : (c,) bool
        The constraints kept.
    dropped_faces : (m,) bool
        Faces of the dropped regions.
    costs : RegionCosts
        Per-region area (weighted) and added defects.
    dropped : (k,) int64
        The dropped regions' labels.
    """

    result: object
    keep: np.ndarray
    dropped_faces: np.ndarray
    costs: RegionCosts
    dropped: np.ndarray


#: the smoothest field of the reference needs its singularities only: its inverse iteration stops
#: at this relative change of the eigenvalue (the solver's default is 1e-8). On the shared meshes
#: and a subdivided scan the regions dropped and the field's singularities are the same as at
#: 1e-8, in fewer block solves.
REFERENCE_EIGEN_TOL = 1e-5


#: inputs above this many faces get the reference (the smoothest field) solved on a decimated
#: copy of about this size (FieldOptions.region_reference_faces; 0: never): only its
#: singularities are used, which a copy with a dozen triangles per default quad places as well.
#: Measured with this copy against the mesh itself: the same fields, the reference several times
#: faster on a large scan, one region on the edge of REGION_COST kept where the full reference
#: drops it (benchmarks/README.md, "The reference on a decimated copy").
REFERENCE_PROXY_FACES = 250_000


def proxy_reference_index(V: np.ndarray, F: np.ndarray, proxy: tuple[np.ndarray, np.ndarray], n: int = 4,
                          hard_faces: np.ndarray | None = None, hard_values: np.ndarray | None = None,
                          eigen_tol: float = REFERENCE_EIGEN_TOL, frames: tuple[np.ndarray, np.ndarray] | None = None,
                          **solve_kw: Any) -> np.ndarray:
    """The reference of :func:`drop_costly_regions` solved on a decimated copy ``proxy``
    ``(Vp, Fp)`` of ``(V, F)``: the smoothest field there (with the hard constraints carried
    over: a copy face takes the one of the input face nearest its centre, its direction projected
    into the copy face's plane), each of its singular vertices counted at the nearest input vertex.
    ``frames``: ``(bx, by)`` of :func:`tangent_basis` of ``(V, F)`` when already computed.

    Returns
    -------
    (n_vertices,) float64
        Per input vertex the summed ``|index|`` (turns) of the copy's singularities nearest to it.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    Vp, Fp = (np.asarray(a) for a in proxy)
    sp_solver = PowerFieldSolver(Vp, Fp, n)
    hf = hv = None
    if hard_faces is not None and len(hard_faces):
        hard = np.zeros(len(F), dtype=bool)
        hard[np.asarray(hard_faces, dtype=np.int64)] = True
        value = np.zeros(len(F), dtype=np.complex128)
        value[np.asarray(hard_faces, dtype=np.int64)] = hard_values
        fi = cKDTree(V[F].mean(1)).query(Vp[Fp].mean(1))[1]
        hf = np.flatnonzero(hard[fi])
        if len(hf):
            bx, by = tangent_basis(V, F)[:2] if frames is None else frames
            src = fi[hf]
            d = to_world(np.exp(1j * np.angle(value[src]) / n), bx[src], by[src])
            z = to_complex(d, sp_solver.bx[hf], sp_solver.by[hf])
            ok = np.abs(z) > 1e-6
            hf, hv = hf[ok], (z[ok] / np.abs(z[ok])) ** n
    ref = sp_solver.solve(hard_faces=hf, hard_values=hv, eigen_tol=eigen_tol, **solve_kw).field
    idx = vertex_indices(Vp, Fp, ref, n, geometry=sp_solver.index_geometry)
    out = np.zeros(len(V))
    sing = np.flatnonzero(idx != 0)
    if len(sing):
        np.add.at(out, cKDTree(V).query(Vp[sing])[1], np.abs(idx[sing]))
    return out


def drop_costly_regions(solver: PowerFieldSolver, constraints: Constraints, weight: np.ndarray | None,
                        result: PowerFieldResult, h: float, cost: float = REGION_COST, n: int = 4,
                        reference: np.ndarray | None = None, min_area: float = MIN_REGION_AREA,
                        reference_index: Callable[[], np.ndarray | None] | None = None,
                        **solve_kw: Any) -> RegionChoice:
    """Drop the aligned regions whose area per added singularity is below ``cost * h^2``.

    ``constraints`` (faces, values, weights) gave ``result`` (a solve of ``solver``);
    ``weight`` is the per-face alignment weight (the area of a region is weighted by it). The
    reference is the field without any of these constraints (``reference``, a power field, or
    one solve of ``solver`` with ``solve_kw``, which should carry the hard constraints); each
    vertex's singularity counts for the nearest region. When some region is dropped the field
    is solved once more without its constraints. Following a long tube or a fillet strip adds
    few singularities over a large area and is kept; a short bump (tip and foot: 8 valence
    defects over about 100 h^2) is not worth following. Regions of less than ``min_area * h^2``
    are kept (:data:`MIN_REGION_AREA`). ``reference_index``, a function giving the reference's
    vertex indices (:func:`proxy_reference_index`) or None (then the solve), is called instead of
    a solve when needed.
    """
    V, F, topo = solver.V, solver.F, solver.topo
    in_set = np.zeros(solver.m, dtype=bool)
    in_set[constraints.faces] = True
    idx = vertex_indices(V, F, result.field, n, geometry=solver.index_geometry)
    ref: np.ndarray | None
    if not np.any(idx != 0):
        ref = idx  # nothing to add: no reference needed (a torus)
    else:
        ref = reference_index() if reference is None and reference_index is not None else None
        if ref is None:
            if reference is None:
                # the smoothest field (an eigenvector: several factorised solves, on symmetric
                # shapes a few more for the degenerate eigenspace)
                kw: dict[str, Any] = dict(solve_kw, eigen_tol=REFERENCE_EIGEN_TOL)
                reference = solver.solve(**kw).field
            ref = vertex_indices(V, F, reference, n, geometry=solver.index_geometry)
    rc = region_singularity_cost(V, F, topo, in_set, idx, ref, n=n, weight=weight)
    h2 = float(h) ** 2
    bad = np.flatnonzero((rc.added > 0) & (rc.area < float(cost) * h2 * rc.added) & (rc.area >= float(min_area) * h2))
    dropped_faces = np.isin(rc.labels, bad)
    keep = ~dropped_faces[constraints.faces]
    if len(bad):
        c = constraints
        result = solver.solve(c.faces[keep], c.values[keep], c.weights[keep], **solve_kw)
    return RegionChoice(result, keep, dropped_faces, rc, bad)
