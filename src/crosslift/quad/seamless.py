"""Seamless integer-grid parameterization of a per-face cross field (CrossLift Sec. 4.1).

This module holds the seamless system (unknowns, seam constraints, energy) and
:func:`parameterize`, which names the steps; the steps live in :mod:`crosslift.quad.comb`,
:mod:`crosslift.quad.cut` and :mod:`crosslift.quad.rounding`. The stages follow Mixed-Integer
Quadrangulation (Bommes, Zimmer, Kobbelt 2009, "MIQ"):

1. **Comb** the cross field along a spanning tree of the dual graph, so that the matching (the
   number of quarter turns between neighbouring frames) is 0 across every tree edge, and read
   off the **matchings** of all other edges and the **singular vertices** (index != 0).
2. **Cut** the mesh to a disk per component: the edges not crossed by the dual tree, pruned
   of dangling branches that do not end at a singularity; boundary edges always stay cut.
   This works for any genus, several components and boundaries.
3. **Seamless map.** Unknown ``(u, v)`` per vertex of the cut mesh. Per face the gradients
   should match the scaled frame, ``grad u = X_f / h``, ``grad v = i X_f / h`` (least squares,
   area weighted). Across a cut edge the two copies are related by the transition function
   ``uv_g = i^k uv_f + t`` (``k`` the matching, ``t`` an integer translation); singular vertices
   lie on integer points; boundary edges and feature edges (sharp rims the field was aligned
   with) lie on integer iso-lines of the coordinate they run across, so they become quad edges.
4. **Round** the integer variables greedily, one at a time, always the one closest to an
   integer, re-solving the rest exactly after each (MIQ's greedy rounding; done on the Schur
   complement of the integer unknowns so that one factorization serves all steps), and
   **stiffen** (raise the weight of) triangles that come out flipped, then solve again: up to
   three rounding passes of ``stiffening_iterations`` stiffened solves each, keeping the map
   with the fewest flipped triangles.

The linear constraints are eliminated exactly (all coefficients are small integers: quarter
turn rotations), so the seams match to rounding precision and integer unknowns stay integer.

Before integrating, the field is prepared at the scale of the quads (each step can be turned
off): it is turned to follow the boundary (:func:`align_to_boundary`), pairs of opposite
singularities closer than a quad are removed (:func:`cancel_close_dipoles`), and the cross is
rescaled per face towards a curl-free field (:func:`conformal_scale`, a linear stand-in for the
curl reduction of Meekes and Vaxman 2021). Singularities closer than half a quad are put on one
grid point, so that rounding cannot fold the triangles between them.

The quad size follows the CrossLift appendix "Quad Extraction Scale": a *gradient size*
``g = s sqrt(k / sqrt(A))`` (``k = sum_e |e| |dihedral_e|`` over interior edges, ``A`` the area).
``g`` is dimensionless; we read it, like libigl's MIQ on a mesh normalised to a unit bounding
box diagonal, as the number of quad edges per bounding-box diagonal: the target edge length is
``h = diagonal / g``. Flat meshes (``k`` close to 0) would get no quads, so
``k / sqrt(A)`` is floored at 4 (``g >= 2 s``); curved shapes are far above that (a sphere has
``4 sqrt(pi) ~ 7.1``, the shared meshes 9 to 25), so the floor only acts on near-flat input.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from crosslift.core.geometry import (
    edge_transport,
    face_areas,
    tangent_basis,
    to_complex,
)
from crosslift.core.linsolve import HermitianSolver
from crosslift.core.topology import edge_indices, edge_topology
from crosslift.errors import InputError, SolveError
from crosslift.progress import Deadline
from crosslift.quad.comb import comb_field, find_singularities
from crosslift.quad.curl import conformal_scale
from crosslift.quad.cut import cut_graph, cut_open, local_edge_index
from crosslift.quad.density import (
    DENSITY_DETREND,
    density_adapted_field,
    normalized_density,
    smooth_face_scalar,
)
from crosslift.quad.equalize import equalize_scale
from crosslift.quad.memo import MapMemo, MapState, map_key
from crosslift.quad.prepare import align_to_boundary, cancel_close_dipoles
from crosslift.quad.rounding import ROUNDING_STOP_SHARE, Eliminator, round_and_stiffen
from crosslift.quad.size import target_edge_length

#: the default ``size_uniformity`` of :func:`parameterize` (benchmarks/README.md, "Even quads"):
#: 1, the quad areas about as even as QuadriFlow's (area CV 0.7 -> 0.2-0.3 on the benchmark
#: meshes), the corners still squarer than QuadriFlow's on every one; 0 (the curl reduction's
#: sizes) keeps the squarest corners, at quads up to 10x larger in some regions
SIZE_UNIFORMITY = 1.0


@dataclass
class Parameterization:
    """A seamless (integer-grid) map of a triangle mesh.

    Attributes
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    uv : (m, 3, 2) float64
        Per-corner parameter coordinates (on the cut mesh), in units of the target edge length.
    cut_vertex : (m, 3) int64
        Vertex of the cut mesh at every corner.
    frame : (m,) complex128
        Combed frame direction ``X_f`` (unit, face basis of :func:`crosslift.core.geometry.tangent_basis`).
    matching : (l,) int64
        Quarter turns from face ``edge_faces[e, 0]`` to ``edge_faces[e, 1]`` (0 on boundary edges).
    cut_edges : (l,) bool
        Edges of the cut graph (boundary edges included).
    singular_vertices : (s,) int64
    singular_indices : (s,) float64
        Index in turns (+1/4 valence 3, -1/4 valence 5).
    edge_rotation : (m, 3) int64
        Transition across edge ``j`` of face ``f`` into its neighbour: ``uv_g = i**k uv_f + t``.
    edge_translation : (m, 3) complex128
        The ``t`` of that transition (integer valued on cut edges, 0 elsewhere).
    neighbor, neighbor_edge : (m, 3) int64
        Face across edge ``j`` of face ``f`` (-1 on the boundary) and the local index of the same
        edge in it.
    h : float
        Target edge length in world units.
    flipped : (m,) bool
        Faces with non-positive parameter area.
    feature_edges : (k,) int64
        Interior edges (indices into :func:`edge_topology`'s edges) held on integer iso-lines.
    timings : dict
        Seconds per stage.
    diagnostics : dict
    """

    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray
    cut_vertex: np.ndarray
    frame: np.ndarray
    matching: np.ndarray
    cut_edges: np.ndarray
    singular_vertices: np.ndarray
    singular_indices: np.ndarray
    edge_rotation: np.ndarray
    edge_translation: np.ndarray
    neighbor: np.ndarray
    neighbor_edge: np.ndarray
    h: float
    flipped: np.ndarray
    feature_edges: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    timings: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)

    @property
    def uv_complex(self) -> np.ndarray:
        """Per-corner parameter coordinates as complex numbers ``u + i v``, (m, 3)."""
        return self.uv[..., 0] + 1j * self.uv[..., 1]



def face_gradient_operator(V, F, bx, by):
    """Complex per-face gradient of piecewise-linear functions.

    Returns
    -------
    grad : (m, 3) complex128
        ``grad[f, j]``: gradient of the hat function of corner ``j`` in face ``f``'s basis, so the
        gradient of ``x`` is ``sum_j x[F[f, j]] grad[f, j]``.
    """
    p1 = to_complex(V[F[:, 1]] - V[F[:, 0]], bx, by)
    p2 = to_complex(V[F[:, 2]] - V[F[:, 0]], bx, by)
    p = np.stack([np.zeros_like(p1), p1, p2], axis=1)
    area2 = (np.conj(p1) * p2).imag
    area2 = np.where(np.abs(area2) > 0, area2, 1e-300)
    # the gradient of the hat function of corner j is the inward normal of the opposite edge
    # over twice the area: i (p_{j+2} - p_{j+1}) / (2A) for a counter-clockwise triangle
    return 1j * (np.roll(p, -2, axis=1) - np.roll(p, -1, axis=1)) / area2[:, None]


def collapse_close_pairs(V, topo, loc, cut_vertex, singular, index, on_boundary, limit, elim):
    """Constrain pairs of singular vertices closer than ``limit`` (along edges) to one point
    (the vertices of the shortest path between them too): equalities added to ``elim``.

    Pairs are matched greedily by path length; a pair is skipped when its path touches the
    boundary or another singularity, or when the merged index would be +3/4 or more.
    Returns the number of pairs.
    """
    n = len(V)
    e = topo.edges
    ln = np.linalg.norm(V[e[:, 1]] - V[e[:, 0]], axis=1)
    G = sp.coo_matrix((np.r_[ln, ln], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                      shape=(n, n)).tocsr()
    sv = np.flatnonzero(singular)
    dist, pred = dijkstra(G, indices=sv, limit=limit, return_predecessors=True)
    ii, jj = np.nonzero(np.isfinite(dist[:, sv]))
    keep = ii < jj
    ii, jj = ii[keep], jj[keep]
    if len(ii) == 0:
        return 0
    order = np.argsort(dist[ii, sv[jj]])
    # edge id of a vertex pair (sorted edge keys, one search per path edge), and a face holding
    # it, for the per-face chart of each path edge
    ekey = np.minimum(e[:, 0], e[:, 1]).astype(np.int64) * n + np.maximum(e[:, 0], e[:, 1])
    korder = np.argsort(ekey)
    ksorted = ekey[korder]

    def edge_id(u_, w_):
        return int(korder[np.searchsorted(ksorted, min(u_, w_) * n + max(u_, w_))])

    taken = np.zeros(n, dtype=bool)
    count = 0
    for t in order:
        i, j = ii[t], jj[t]
        a, b = sv[i], sv[j]
        if taken[a] or taken[b] or index[a] + index[b] > 0.5 + 1e-9:
            continue
        path = [int(b)]
        while path[-1] != a:
            path.append(int(pred[i, path[-1]]))
            if path[-1] < 0:
                break
        if path[-1] != a:
            continue
        inner = path[1:-1]
        if any(on_boundary[v] or singular[v] or taken[v] for v in inner) or on_boundary[a] or on_boundary[b]:
            continue
        for v in path:
            taken[v] = True
        for u_, w_ in zip(path[:-1], path[1:]):
            k = edge_id(u_, w_)
            side = 0 if topo.edge_faces[k, 0] >= 0 else 1
            f_ = topo.edge_faces[k, side]
            j_ = loc[k, side]
            c1, c2 = int(cut_vertex[f_, j_]), int(cut_vertex[f_, (j_ + 1) % 3])
            elim.add([(2 * c1, 1.0), (2 * c2, -1.0)])
            elim.add([(2 * c1 + 1, 1.0), (2 * c2 + 1, -1.0)])
        count += 1
    return count



def integer_unknowns(V, F, topo, loc, bx, by, X, cm, singular, features=None):
    """Which unknowns of the seamless map are integers (MIQ, Bommes et al. 2009, seam constraints).

    The unknowns are ``(u, v)`` of every cut-mesh vertex (``2 c``, ``2 c + 1``) followed by the
    translation ``t`` of every cut interior edge. Integer: both coordinates of singular vertices,
    every translation, and on a boundary edge the coordinate it runs across (so that the boundary
    is an integer iso-line). Interior ``features`` (edge indices) are held the same way, on the
    side of ``edge_faces[e, 0]``: across a cut the transition (a quarter turn and an integer
    translation) puts the other side on an integer iso-line too. Returns ``(is_int, boundary)``
    with ``boundary = (bca, bcb, bcoord)``: the cut-mesh vertices of every held edge and the
    coordinate (0: u, 1: v) held constant.
    """
    n_copies = cm.n_copies
    n_t = int(cm.cut_interior.sum())
    is_int = np.zeros(2 * n_copies + 2 * n_t, dtype=bool)
    sing_copies = np.flatnonzero(singular[cm.copy_vertex])
    is_int[2 * sing_copies] = True
    is_int[2 * sing_copies + 1] = True
    is_int[2 * n_copies:] = True
    be = np.flatnonzero(topo.boundary)
    if features is not None and len(features):
        be = np.union1d(be, np.asarray(features, dtype=np.int64)[topo.interior[features]])
    bf = np.where(topo.edge_faces[be, 0] >= 0, topo.edge_faces[be, 0], topo.edge_faces[be, 1])
    bside = np.where(topo.edge_faces[be, 0] >= 0, 0, 1)
    bj = loc[be, bside]
    evec = to_complex(V[F[bf, (bj + 1) % 3]] - V[F[bf, bj]], bx[bf], by[bf])
    wpar = np.conj(X[bf]) * evec
    bcoord = np.where(np.abs(wpar.real) >= np.abs(wpar.imag), 1, 0)  # along u -> v constant
    bca = cm.cut_vertex[bf, bj]
    bcb = cm.cut_vertex[bf, (bj + 1) % 3]
    is_int[2 * bca + bcoord] = True
    is_int[2 * bcb + bcoord] = True
    return is_int, (bca, bcb, bcoord)


# quarter-turn rotations i^k as integer 2 x 2 matrices
_ROTATION = {0: ((1, 0), (0, 1)), 1: ((0, -1), (1, 0)), 2: ((-1, 0), (0, -1)), 3: ((0, 1), (-1, 0))}


def seam_constraints(elim, cm, matching, boundary, deadline):
    """Add the boundary and transition constraints to the :class:`Eliminator` ``elim``.

    Boundary edges: the coordinate they run across is equal at both ends. Cut interior edges:
    the transition function ``uv_g = i^k uv_f + t`` (MIQ, Bommes et al. 2009) between the
    copies of both endpoints, ``k`` the matching and ``t`` the edge's integer translation.
    """
    bca, bcb, bcoord = boundary
    for i in range(len(bca)):
        elim.add([(2 * bca[i] + bcoord[i], 1.0), (2 * bcb[i] + bcoord[i], -1.0)])
    ca_f0, cb_f0, ca_f1, cb_f1 = cm.corners
    corner_copy = cm.cut_vertex.ravel()
    ce = np.flatnonzero(cm.cut_interior)
    kc = matching[ce]
    for q in range(len(ce)):
        e = ce[q]
        R = _ROTATION[int(kc[q])]
        tvar = 2 * cm.n_copies + 2 * q
        for cg, cf in ((ca_f1[e], ca_f0[e]), (cb_f1[e], cb_f0[e])):
            cg_, cf_ = int(corner_copy[cg]), int(corner_copy[cf])
            for r_ in range(2):
                terms = [(2 * cg_ + r_, 1.0), (tvar + r_, -1.0)]
                for c_ in range(2):
                    if R[r_][c_]:
                        terms.append((2 * cf_ + c_, -float(R[r_][c_])))
                elim.add(terms)
        if q % 256 == 0:
            deadline.check("seam constraints")


#: the share of changed face weights up to which :meth:`SeamlessSystem.assemble` updates the
#: previous matrices instead of forming them again
DELTA_SHARE = 0.25


@dataclass
class Assembled:
    """The seamless system at one set of face weights: ``K`` (all free unknowns), ``r``, the
    factored continuous block (``solver``), the blocks ``K_ci`` (continuous x integer, CSC) and
    ``K_cc`` (continuous, without the ridge) and the weights ``wd`` they were made with."""

    K: sp.csr_matrix
    r: np.ndarray
    solver: HermitianSolver
    K_ci: sp.csc_matrix
    K_cc: sp.csr_matrix
    wd: np.ndarray


class SeamlessSystem:
    """The least-squares seamless map over the free unknowns ``z`` (CrossLift Sec. 4.1; MIQ,
    Bommes et al. 2009, the seamless energy): minimise ``sum_f w_f A_f (|grad u - t_u|^2 + |grad v - t_v|^2)``
    with ``x = P z`` (the seam constraints eliminated), ``t_u = s_f X_f / h``, ``t_v = i t_u``.

    Parameters
    ----------
    P : (N, k) sparse, free : (k,) int64, is_int : (N,) bool
        From :meth:`Eliminator.matrix` and :func:`integer_unknowns`.
    grad : (m, 3) complex128
        :func:`face_gradient_operator`.
    cut_vertex : (m, 3) int64
    area : (m,) float64
    target_u, target_v : (m,) complex128
        ``s_f X_f / h`` and ``i s_f X_f / h``: the wanted gradients of ``u`` and ``v``.
    """

    def __init__(self, P, free, is_int, grad, cut_vertex, n_copies, area, target_u, target_v):
        m = len(cut_vertex)
        self.n_faces, self.n_free = m, len(free)
        self.cut_vertex = cut_vertex
        free_int = is_int[free]
        rr = np.repeat(np.arange(m), 3)
        Gc = sp.csr_matrix((grad.ravel(), (rr, cut_vertex.ravel())), shape=(m, n_copies))
        self.Pu = P[0:2 * n_copies:2].tocsr()
        self.Pv = P[1:2 * n_copies:2].tocsr()
        # integer unknowns that nothing depends on (e.g. translations of pruned cycles) stay 0
        ref = np.asarray(abs(self.Pu).sum(0) + abs(self.Pv).sum(0)).ravel() > 0
        self.ci = np.flatnonzero(~free_int)
        self.ii = np.flatnonzero(free_int & ref)
        self.n_integer = int(free_int.sum())
        self.Bu, self.Bv = Gc @ self.Pu, Gc @ self.Pv
        self.BuH, self.BvH = self.Bu.conj().T.tocsr(), self.Bv.conj().T.tocsr()
        self.area = area
        self.wscale = 1.0 / max(area.sum(), 1e-300)
        self.tu, self.tv = target_u, target_v
        #: the crosslift.quad.memo.MapState this system's target-independent pieces are kept in
        self.state: MapState | None = None

    def assemble(self, weights, deadline, previous: Assembled | None = None) -> Assembled:
        """Normal equations ``(K, r)`` for face weights ``w``, and the factorization of their
        continuous block. ``previous``, an earlier result that is no longer needed, lends its
        symbolic factorization (same pattern: the same factor, without the analysis) and, when
        few weights changed (a stiffening raises those of the flipped faces and their
        neighbours), its matrices: ``K`` is updated by ``B_S' dW B_S`` over the changed faces
        ``S`` instead of formed again (two sparse products over every face, a sizeable share of
        a large mesh's parameterization; CHANGELOG.md, session 5)."""
        wd = weights * self.area * self.wscale
        rz = (self.BuH @ (wd * self.tu)).real + (self.BvH @ (wd * self.tv)).real
        ci, ii = self.ci, self.ii
        changed = None if previous is None else np.flatnonzero(wd != previous.wd)
        if previous is not None and changed is not None and len(changed) <= DELTA_SHARE * len(wd):
            dW = sp.diags(wd[changed] - previous.wd[changed])
            Bu, Bv = self.Bu[changed], self.Bv[changed]
            dK = sp.csr_matrix((Bu.conj().T @ dW @ Bu).real + (Bv.conj().T @ dW @ Bv).real)
            dci = dK[ci]
            Kz = previous.K + dK
            Kcc = previous.K_cc + dci[:, ci]
            Kci = (previous.K_ci + dci[:, ii]).tocsc()
        else:
            Wd = sp.diags(wd)
            Kz = sp.csr_matrix((self.BuH @ Wd @ self.Bu).real + (self.BvH @ Wd @ self.Bv).real)
            # entries whose real part is 0 are not kept: the sums of the updates drop them, and
            # the factorization's symbolic reuse needs one pattern
            Kz.eliminate_zeros()
            Kzc = Kz[ci]
            Kcc, Kci = Kzc[:, ci], Kzc[:, ii].tocsc()
        ridge = 1e-9 * (float(np.abs(Kcc.diagonal()).mean()) if len(ci) else 1.0)
        try:
            solver = HermitianSolver(sp.csr_matrix(Kcc + sp.identity(len(ci)) * ridge),
                                     reuse=previous.solver if previous is not None else None)
        except Exception as exc:  # report a failed factorization as one line
            raise SolveError(f"the seamless-map system could not be factored ({exc})") from exc
        deadline.check("factorization")
        return Assembled(Kz, rz, solver, Kci, Kcc, wd)

    def solve_continuous(self, factored: Assembled, zI):
        """The continuous unknowns minimising the energy with the integer ones fixed at ``zI``."""
        return factored.solver.solve(factored.r[self.ci] - factored.K_ci @ zI)

    def flips(self, z):
        """``(uv, flipped)``: per cut-mesh vertex ``u + i v`` and the inverted faces. Faces
        collapsed because two of their corners are integer points (singularities, boundary
        corners) rounded to the same place are not counted: no stiffening can open those (the
        extraction handles collapsed faces)."""
        uv_ = (self.Pu @ z) + 1j * (self.Pv @ z)
        c_ = uv_[self.cut_vertex]
        ar = (np.conj(c_[:, 1] - c_[:, 0]) * (c_[:, 2] - c_[:, 0])).imag
        # corners that coincide exactly do so by a constraint, never by chance
        same = np.abs(np.roll(c_, -1, axis=1) - c_) < 1e-12
        forced = (np.abs(ar) < 1e-12) & same.any(1)
        return uv_, (ar <= 0) & ~forced


def edge_transitions(topo, loc, cm, matching, cuv):
    """Transition function ``uv_g = i^k uv_f + t`` across every face edge (MIQ, Bommes et al.
    2009), with ``t`` read off the solved corners ``cuv`` (m, 3) and rounded (integer on
    cut edges, 0 elsewhere).

    Returns ``(neighbor, neighbor_edge, rotation, translation, seam_error)``: the first four
    (m, 3) as in :class:`Parameterization`, and the largest seam mismatch of the solved map.
    """
    m = len(cuv)
    ei = np.flatnonzero(topo.interior)
    f0, f1 = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    j0, j1 = loc[ei, 0], loc[ei, 1]
    neighbor = np.full((m, 3), -1, dtype=np.int64)
    neighbor_edge = np.full((m, 3), -1, dtype=np.int64)
    erot = np.zeros((m, 3), dtype=np.int64)
    etr = np.zeros((m, 3), dtype=np.complex128)
    neighbor[f0, j0] = f1
    neighbor[f1, j1] = f0
    neighbor_edge[f0, j0] = j1
    neighbor_edge[f1, j1] = j0
    erot[f0, j0] = matching
    erot[f1, j1] = np.mod(-matching, 4)
    # t from the solved coordinates of the shared endpoint a: uv_f1(a) = i^k uv_f0(a) + t
    t01 = cuv[f1, (j1 + 1) % 3] - (1j ** matching) * cuv[f0, j0]
    t01 = np.where(cm.cut_interior, np.round(t01.real) + 1j * np.round(t01.imag), 0)
    etr[f0, j0] = t01
    etr[f1, j1] = -(1j ** (-matching)) * t01
    err = np.abs(cuv[f1, (j1 + 1) % 3] - ((1j ** matching) * cuv[f0, j0] + t01))
    err = np.maximum(err, np.abs(cuv[f1, j1] - ((1j ** matching) * cuv[f0, (j0 + 1) % 3] + t01)))
    return neighbor, neighbor_edge, erot, etr, float(err.max()) if len(err) else 0.0


def checked_input(V: np.ndarray, F: np.ndarray, power_field: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(V, F, P4)`` as float64 / int64 / complex128 arrays, or an :class:`InputError`."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    P4 = np.asarray(power_field, dtype=np.complex128).ravel()
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise InputError(f"need V (n, 3) and F (m, 3), got {V.shape} and {F.shape}")
    if len(P4) != len(F):
        raise InputError(
            f"the field has {len(P4)} faces but the mesh has {len(F)}; compute the field on this mesh"
        )
    if not np.all(np.isfinite(P4)):
        raise InputError("the cross field has NaN or infinite values; recompute the field")
    return V, F, P4


def prepare_field(V: np.ndarray, F: np.ndarray, P4: np.ndarray, h: float, boundary_alignment: bool,
                  dipole_radius: float, fixed: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """The field at the scale of the quads: turned to the boundary, close dipoles removed
    (:mod:`crosslift.quad.prepare`), the faces ``fixed`` (on feature edges) left as they are.
    Returns ``(P4, n_dipoles)``."""
    n_dipoles = 0
    if boundary_alignment:
        P4 = align_to_boundary(V, F, P4, h)
    if dipole_radius and dipole_radius > 0:
        P4, n_dipoles = cancel_close_dipoles(V, F, P4, h, dipole_radius, fixed=fixed)
    return P4, n_dipoles


def build_seamless_system(V, F, topo, loc, comb, cm, sing, h, collapse_radius, curl_reduction, deadline,
                          features=None, density=None, curl_rho=None, size_uniformity=0.0,
                          memo: MapMemo | None = None):
    """Unknowns, constraints and energy of the seamless map (MIQ, Bommes et al. 2009, seam constraints).

    ``density`` (m,), normalised to an area-weighted mean of 1, makes the target gradient of face
    ``f`` the frame scaled by ``sqrt(density_f) / h`` (local edge ``h / sqrt(density_f)``).
    ``size_uniformity`` > 0 corrects the curl reduction's scale towards the quads per area asked
    for (:func:`crosslift.quad.equalize.equalize_scale`; not without ``curl_reduction``).
    ``memo`` (:class:`crosslift.quad.memo.MapMemo`) lends the pieces of an earlier map with the
    same mesh, cut, matchings, integer unknowns and edge length (the same system matrix), and
    keeps this one's; ``system.state`` is the :class:`~crosslift.quad.memo.MapState` used
    (None without a memo).

    Returns ``(system, info)``, ``info`` the counts for the diagnostics.
    """
    bx, by, _ = tangent_basis(V, F)
    is_int, boundary = integer_unknowns(V, F, topo, loc, bx, by, comb.frame, cm, sing.singular, features)
    state, found = MapState(), False
    if memo is not None:
        # everything the system matrix is made of (the matchings count on the cut edges only;
        # the indices, sums of angles, in quarter turns: they are used only against a threshold
        # between quarter turns, collapse_close_pairs)
        key = map_key(V, F, is_int, *boundary, cm.cut, cm.cut_vertex, cm.copy_vertex,
                      comb.matching[cm.cut_interior], sing.singular, np.rint(4 * sing.index).astype(np.int64),
                      sing.on_boundary,
                      np.float64(h), np.float64(collapse_radius))
        state, found = memo.state(key)
    if not found:
        elim = Eliminator(is_int)
        # Singularities closer than half a quad (by default) are put on one integer point, with the
        # vertices of the shortest path between them (the faces along it collapse, which the extraction
        # handles): a +1/4 / -1/4 pair cancels into a regular grid vertex, two +1/4 make a valence-2
        # vertex that the extraction merges away, two -1/4 a valence-6 vertex. Rounded apart, they
        # get two grid points a unit apart, far more than their distance, or the same point with
        # folded faces in between.
        if collapse_radius > 0 and np.any(sing.singular):
            state.n_pairs = collapse_close_pairs(V, topo, loc, cm.cut_vertex, sing.singular, sing.index,
                                                 sing.on_boundary, collapse_radius * h, elim)
        seam_constraints(elim, cm, comb.matching, boundary, deadline)
        state.P, state.free = elim.matrix(len(is_int))
        state.nonintegral = elim.nonintegral
    free = state.free
    assert free is not None
    deadline.lap(f"seam constraints ({len(free)} unknowns, {int(is_int[free].sum())} integer"
                 f"{', kept from the last map' if found else ''})")
    face_scale = np.ones(len(F))
    if curl_reduction:
        rho = comb.rho if curl_rho is None else curl_rho
        face_scale = conformal_scale(V, F, topo, np.flatnonzero(topo.interior), rho)
    if density is not None:
        # the sizes multiply; renormalised so that the count A / h^2 stays the one asked for
        area = face_areas(V, F)
        if curl_reduction:
            # the curl reduction's scale varies over whole regions (on spot it makes the quads of
            # its upper half much larger than those of the lower one); with a density asked for, only its
            # variation within about two quads is kept (near the singularities, where it makes
            # the map integrable), so that the sizes are those of the density
            trend = smooth_face_scalar(V, F, np.log(face_scale), DENSITY_DETREND * h, topo)
            face_scale = face_scale / np.exp(trend)
        face_scale = face_scale * np.sqrt(density)
        face_scale = face_scale / np.sqrt(np.sum(area * face_scale**2) / area.sum())
    tu, tv = face_scale * comb.frame / h, 1j * face_scale * comb.frame / h
    if state.system is None:
        state.system = SeamlessSystem(state.P, free, is_int, face_gradient_operator(V, F, bx, by), cm.cut_vertex,
                                      cm.n_copies, face_areas(V, F), tu, tv)
    # the matrices are shared, the targets are this map's own
    system = copy.copy(state.system)
    system.tu, system.tv = tu, tv
    system.state = state if memo is not None else None
    even = None
    # without the curl reduction the cross is integrated as it is (the ablation): no scale at all
    if curl_reduction and size_uniformity > 0:
        face_scale, even = equalize_scale(system, V, F, topo, comb.frame, face_scale, h, size_uniformity, density,
                                          state=system.state)
        even["share"] = float(size_uniformity)
        deadline.lap(f"even sizes ({even['rounds']} rounds)")
    info = dict(n_unknowns=int(len(free)), n_integer=system.n_integer, nonintegral_pivots=state.nonintegral,
                cancelled_pairs=state.n_pairs, scale_range=(float(face_scale.min()), float(face_scale.max())),
                density_range=None if density is None else (float(density.min()), float(density.max())),
                even_sizes=even, map_kept=bool(found))
    return system, info


def parameterize(V: np.ndarray, F: np.ndarray, power_field: np.ndarray, scale: float | None = None,
                 target_quads: int | None = None, time_limit: float | None = 600.0, curl_reduction: bool = True,
                 stiffening_iterations: int = 5, h: float | None = None, progress: Callable[[str], Any] | None = None,
                 collapse_radius: float = 0.5, dipole_radius: float = 1.0, boundary_alignment: bool = True,
                 deadline: Deadline | None = None, feature_edges: np.ndarray | None = None,
                 density: np.ndarray | None = None, adapt_field: bool = False,
                 rounding_stop_share: float = ROUNDING_STOP_SHARE,
                 size_uniformity: float = SIZE_UNIFORMITY, held_faces: np.ndarray | None = None,
                 memo: MapMemo | None = None) -> Parameterization:
    """Seamless integer-grid map of a cross field (MIQ, Bommes et al. 2009; CrossLift Sec. 4.1).

    Any genus, several components and boundaries. The steps: the field prepared at the scale of
    the quads, combed (:func:`comb_field`), its singularities (:func:`find_singularities`), the
    cut graph (:func:`cut_graph`, :func:`cut_open`), the seamless system
    (:func:`build_seamless_system`), greedy rounding with stiffening
    (:func:`round_and_stiffen`) and the transition functions (:func:`edge_transitions`).

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
        Consistently oriented manifold triangle mesh (as :func:`crosslift.mesh.load_mesh` gives).
    power_field : (m,) complex128
        Cross field as power values ``u**4`` in the face bases of
        :func:`crosslift.core.geometry.tangent_basis` (``FieldData.power``).
    scale : float, optional
        The user scale ``s`` of :func:`quad_size` (16 when neither ``scale`` nor
        ``target_quads`` is given).
    target_quads : int, optional
        Aim at about this many quads instead (``h = sqrt(A / N)``).
    time_limit : float or None
        Seconds; past it a :class:`crosslift.errors.TimeLimitError` is raised.
    curl_reduction : bool
        Rescale the cross per face by :func:`conformal_scale` before integrating, so that the
        target gradients are closer to curl free (on by default: on the shared meshes with
        curvature fields it raised the mean scaled Jacobian of the extracted quads from about
        0.94 to 0.96-0.98).
    size_uniformity : float
        0 to 1: the share of the variation of the quads per area (against the density asked
        for, or even) that the target scale is corrected by before rounding
        (:func:`crosslift.quad.equalize.equalize_scale`; default :data:`SIZE_UNIFORMITY`). 0 keeps
        the scale of the curl reduction alone (the best corner angles, quad areas that vary over
        whole regions, up to 10x); 1 evens the sizes as far as the map allows (areas about as
        even as QuadriFlow's, the corners some degrees off square where the surface is curved
        between singularities). Only with ``curl_reduction`` (without it the unit cross is
        integrated as it is).
    stiffening_iterations : int
        How many times flipped triangles are stiffened and the map solved again.
    rounding_stop_share : float
        Another rounding pass (up to three) only while more than this share of the triangles
        comes out flipped (:data:`crosslift.quad.rounding.ROUNDING_STOP_SHARE`; 0: until none is).
    h : float, optional
        Explicit target edge length (overrides ``scale`` and ``target_quads``).
    progress : callable(str), optional
        Receives one line per finished stage.
    collapse_radius : float
        Put singularities closer than ``collapse_radius * h`` along the edges (and the shortest
        path between them) on one integer point (0: never).
    dipole_radius : float
        Before integration, remove opposite singularity pairs closer than ``dipole_radius * h``
        with :func:`cancel_close_dipoles` (0 keeps the field as it is).
    boundary_alignment : bool
        Before integration, turn the field to the boundary with :func:`align_to_boundary`
        (boundary edges become integer iso-lines, which a field across the boundary folds).
    deadline : crosslift.progress.Deadline, optional
        A running time limit shared with the stages after this one (the extraction); replaces
        ``time_limit`` and ``progress``.
    feature_edges : (k, 2) int64, optional
        Vertex pairs of edges that must become quad edges (the sharp rims the field was aligned
        with, ``FieldResult.feature_edges``): held on integer iso-lines like the boundary, and
        their faces kept out of the dipole removal. Pairs that are not interior edges are ignored.
    density : (m,) float64, optional
        Relative quads per unit area per face (:func:`crosslift.quad.density.quad_density`;
        normalised here to an area-weighted mean of 1): face ``f`` gets quads of edge about
        ``h / sqrt(density_f)``, and the total stays about ``A / h**2``.
    adapt_field : bool
        With ``density``: also turn the frame to the metric scaled by the density
        (:func:`crosslift.quad.density.density_adapted_field`; the curl reduction stays that of
        the field as given). It brings the quads per area closer to a painted density, at the
        cost of a frame some degrees off the field (the guidance) and one eigenvalue solve more
        (benchmarks/README.md, "Adaptive size and painted density"). ``crosslift run``
        uses it for painted densities, not for ``--adaptive`` alone (whose correlation of quad
        area and curvature it did not raise).
    held_faces : (f,) int64, optional
        Faces whose field the dipole removal leaves as it is, besides those on feature edges:
        the strips of singularity pairs by a held rim (:mod:`crosslift.field.transitions`), whose
        pairs are about a quad apart on purpose.
    memo : crosslift.quad.memo.MapMemo, optional
        Keeps what the system matrix alone gives (the seam elimination, the system, the relaxed
        and smoothing factorizations, the first rounding's Schur complement) for the next map
        of this mesh, and uses what an earlier map with the same singularities, cut, matchings
        and edge length kept: the same map, bit-identical, in less time (the studio's
        re-solve). ``diagnostics["map_kept"]`` says whether it was used.

    Returns
    -------
    Parameterization

    Raises
    ------
    InputError
        Shapes that do not match, a field that is not finite.
    TimeLimitError
        The time limit passed.
    SolveError
        The linear solve failed.
    """
    if deadline is None:
        deadline = Deadline(time_limit, progress, task="quad meshing",
                            hint="the field is kept; raise --time-limit or use a coarser --scale")
    V, F, P4 = checked_input(V, F, power_field)
    if density is not None:
        density = normalized_density(V, F, density)
    h = float(target_edge_length(V, F, scale, target_quads) if h is None else h)
    topo = edge_topology(F, len(V))
    features = np.zeros(0, np.int64)
    if feature_edges is not None and np.size(feature_edges):
        features = edge_indices(topo, feature_edges)
        features = np.unique(features[topo.interior[features]])
    fixed = [np.unique(topo.edge_faces[features])] if len(features) else []
    if held_faces is not None and np.size(held_faces):
        fixed.append(np.asarray(held_faces, dtype=np.int64).reshape(-1))
    P4, n_dipoles = prepare_field(V, F, P4, h, boundary_alignment, dipole_radius,
                                  fixed=np.unique(np.concatenate(fixed)) if fixed else None)
    loc = local_edge_index(F, topo)
    ei = np.flatnonzero(topo.interior)
    f0, f1 = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    bx, by, _ = tangent_basis(V, F)
    ef, eg = edge_transport(V, F, topo, bx, by)
    curl_rho = None
    if density is not None and adapt_field:
        # the curl reduction of the field as given, the frame turned to the scaled metric
        # (crosslift.quad.density.density_adapted_field): the frame then helps the scaled targets
        # be integrable while the sizes stay those asked for (measured in benchmarks/README.md)
        curl_rho = comb_field(P4, f0, f1, ef, eg).rho
        P4 = density_adapted_field(V, F, P4, density, h, topo=topo)

    comb = comb_field(P4, f0, f1, ef, eg)
    sing = find_singularities(V, F, topo, ei, comb.rho)
    deadline.lap("comb field, matchings, singularities")

    cut = cut_graph(topo, comb.is_tree, comb.matching, sing.singular | sing.on_boundary)
    cm = cut_open(F, topo, loc, cut)
    deadline.lap(f"cut to disk ({int(np.sum(cut & topo.interior))} cut edges)")

    system, info = build_seamless_system(V, F, topo, loc, comb, cm, sing, h, collapse_radius,
                                         curl_reduction, deadline, features, density, curl_rho, size_uniformity,
                                         memo)
    uvc, flipped, passes = round_and_stiffen(system, f0, f1, stiffening_iterations, deadline,
                                             stop_share=rounding_stop_share)
    info.update(field_dipoles_removed=n_dipoles, h=h, stiffening_passes=passes)
    param = seamless_map(V, F, topo, loc, comb, sing, cm, uvc, flipped, info, deadline.timings)
    param.feature_edges = features
    param.diagnostics["feature_edges"] = int(len(features))
    return param


def seamless_map(V, F, topo, loc, comb, sing, cm, uvc, flipped, info, timings):
    """The :class:`Parameterization` of the solved map ``uvc`` (per cut-mesh vertex): corner
    coordinates, transition functions (:func:`edge_transitions`) and diagnostics (``info``
    completed by the counts of the cut and the checks of the result)."""
    cuv = uvc[cm.cut_vertex]
    neighbor, neighbor_edge, erot, etr, seam_error = edge_transitions(topo, loc, cm, comb.matching, cuv)
    sing_uv = uvc[np.flatnonzero(sing.singular[cm.copy_vertex])]
    off = np.abs(sing_uv - np.round(sing_uv.real) - 1j * np.round(sing_uv.imag))
    diagnostics = dict(
        n_copies=cm.n_copies, n_cut_edges=int(np.sum(cm.cut & topo.interior)), n_unknowns=info["n_unknowns"],
        n_integer=info["n_integer"], nonintegral_pivots=info["nonintegral_pivots"],
        n_singular=int(sing.singular.sum()), cancelled_pairs=info["cancelled_pairs"],
        field_dipoles_removed=info["field_dipoles_removed"], h=info["h"], components=comb.n_components,
        scale_range=info["scale_range"], density_range=info.get("density_range"),
        stiffening_passes=info["stiffening_passes"],
        flipped=int(flipped.sum()), seam_error=seam_error, singular_offgrid=float(off.max()) if len(off) else 0.0,
        even_sizes=info.get("even_sizes"), map_kept=info.get("map_kept", False),
    )
    matching = np.zeros(len(topo.edges), dtype=np.int64)
    matching[np.flatnonzero(topo.interior)] = comb.matching
    sv = sing.vertices
    return Parameterization(
        V=V, F=F, uv=np.stack([cuv.real, cuv.imag], axis=-1), cut_vertex=cm.cut_vertex, frame=comb.frame,
        matching=matching, cut_edges=cm.cut.copy(), singular_vertices=sv, singular_indices=sing.index[sv],
        edge_rotation=erot, edge_translation=etr, neighbor=neighbor, neighbor_edge=neighbor_edge,
        h=info["h"], flipped=flipped, timings=timings, diagnostics=diagnostics,
    )
