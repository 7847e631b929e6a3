"""Seamless integer-grid parameterization of a per-face cross field (CrossLift Sec. 4.1).

The stages follow Mixed-Integer Quadrangulation (Bommes, Zimmer, Kobbelt 2009, "MIQ"):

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
   lie on integer points; boundary edges lie on integer iso-lines of the coordinate they run
   across.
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

import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

from crosslift.core.geometry import (
    angle_defect,
    edge_transport,
    face_areas,
    tangent_basis,
    to_complex,
)
from crosslift.core.linsolve import HermitianSolver
from crosslift.core.topology import edge_topology
from crosslift.errors import InputError, SolveError, TimeLimitError
from crosslift.quad.curl import conformal_scale
from crosslift.quad.prepare import align_to_boundary, cancel_close_dipoles
from crosslift.quad.size import target_edge_length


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
        Combed frame direction ``X_f`` (unit, face basis of :func:`crosslift.geometry.tangent_basis`).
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
    timings: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)

    @property
    def uv_complex(self) -> np.ndarray:
        """Per-corner parameter coordinates as complex numbers ``u + i v``, (m, 3)."""
        return self.uv[..., 0] + 1j * self.uv[..., 1]


class _Clock:
    def __init__(self, limit, progress):
        self.t0 = time.perf_counter()
        self.last = self.t0
        self.limit = limit
        self.timings = {}
        self.progress = progress

    def check(self, stage: str):
        if self.limit is not None and time.perf_counter() - self.t0 > self.limit:
            raise TimeLimitError(
                f"quad meshing passed its time limit of {self.limit:g} s during '{stage}'; the field "
                f"is kept; raise --time-limit or use a coarser --scale"
            )

    def done(self, stage: str):
        now = time.perf_counter()
        self.timings[stage] = now - self.last
        self.last = now
        if self.progress is not None:
            self.progress(f"{stage}: {self.timings[stage]:.2f} s")
        self.check(stage)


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


def _local_edge_index(F, topo):
    """``loc[e, side]``: local index of edge e in face ``edge_faces[e, side]`` (-1 if none)."""
    m = len(F)
    loc = np.full((len(topo.edges), 2), -1, dtype=np.int64)
    a = F
    b = np.roll(F, -1, axis=1)
    side = (a > b).astype(np.int64)
    loc[topo.face_edges.ravel(), side.ravel()] = np.tile(np.arange(3), m)
    return loc


def _path_sums(parent, delta):
    """Sum of ``delta`` over every node and its ancestors up to its root (``parent[root] ==
    root``, ``delta[root] == 0``), by pointer doubling: log(depth) numpy passes."""
    acc = np.asarray(delta, dtype=np.int64).copy()
    anc = np.asarray(parent, dtype=np.int64).copy()
    while np.any(anc[anc] != anc):
        acc = acc + acc[anc]
        anc = anc[anc]
    return acc


class _Eliminator:
    """Exact elimination of homogeneous linear equality constraints with small integer
    coefficients, keeping integer unknowns integer.

    Every constraint ``sum_i c_i x_i = 0`` is reduced by the earlier ones and solved for one
    unknown (the pivot): a continuous one when there is any, otherwise an integer one with
    coefficient +-1, so that an eliminated integer unknown is an integer combination of free
    integer unknowns.
    """

    def __init__(self, is_int):
        self.is_int = is_int
        self.expr: dict[int, dict[int, float]] = {}
        self.users: dict[int, set] = defaultdict(set)
        self.nonintegral = 0

    def add(self, terms):
        acc: dict[int, float] = {}
        for v, c in terms:
            e = self.expr.get(v)
            if e is None:
                acc[v] = acc.get(v, 0.0) + c
            else:
                for v2, c2 in e.items():
                    acc[v2] = acc.get(v2, 0.0) + c * c2
        acc = {v: c for v, c in acc.items() if abs(c) > 1e-9}
        if not acc:
            return
        cont = [v for v in acc if not self.is_int[v]]
        if cont:
            cand = cont
        else:
            cand = [v for v in acc if abs(abs(acc[v]) - 1.0) < 1e-9]
            if not cand:
                cand = list(acc)
                self.nonintegral += 1
        # prefer unit coefficients, then unknowns referenced by few expressions (less fill)
        p = min(cand, key=lambda v: (abs(abs(acc[v]) - 1.0) > 1e-9, len(self.users.get(v, ()))))
        cp = acc.pop(p)
        e = {v: -c / cp for v, c in acc.items()}
        for q in self.users.pop(p, ()):
            eq = self.expr[q]
            cq = eq.pop(p)
            for v, c in e.items():
                nv = eq.get(v, 0.0) + cq * c
                if abs(nv) < 1e-9:
                    if v in eq:
                        del eq[v]
                        self.users[v].discard(q)
                else:
                    eq[v] = nv
                    self.users[v].add(q)
        self.expr[p] = e
        for v in e:
            self.users[v].add(p)

    def matrix(self, n):
        """``x = P z``: (n, k) sparse P over the k free unknowns; returns (P, free)."""
        free = np.array([v for v in range(n) if v not in self.expr], dtype=np.int64)
        col = np.full(n, -1, dtype=np.int64)
        col[free] = np.arange(len(free))
        rows, cols, vals = list(free), list(range(len(free))), [1.0] * len(free)
        for v, e in self.expr.items():
            for w, c in e.items():
                rows.append(v)
                cols.append(col[w])
                vals.append(c)
        P = sp.csr_matrix((vals, (rows, cols)), shape=(n, len(free)))
        return P, free


def _greedy_round(S, r, clock, ridge):
    """Greedy rounding (MIQ): minimise ``1/2 z' S z - r' z`` over integer ``z``, fixing one
    unknown at a time (the one whose relaxed value is closest to an integer) and updating the
    relaxed optimum of the rest exactly (conditional mean / covariance updates)."""
    n = len(r)
    if n == 0:
        return np.zeros(0)
    S = S + ridge * np.eye(n)
    Sig = np.linalg.inv(S)
    Sig = 0.5 * (Sig + Sig.T)
    z = Sig @ r
    free = np.ones(n, dtype=bool)
    out = np.zeros(n)
    while np.any(free):
        idx = np.flatnonzero(free)
        zi = z[idx]
        err = np.abs(zi - np.round(zi))
        # unknowns already within 1e-6 of an integer are fixed together (no change in the rest)
        batch = idx[err < 1e-6]
        if len(batch) == 0:
            # closest to an integer first (measured better here than least energy increase)
            batch = idx[[int(np.argmin(err))]]
        val = np.round(z[batch])
        d = val - z[batch]
        SJ = Sig[:, batch]
        SJJ = Sig[np.ix_(batch, batch)]
        try:
            coef = np.linalg.solve(SJJ, d)
        except np.linalg.LinAlgError:
            coef = np.linalg.lstsq(SJJ, d, rcond=None)[0]
        z = z + SJ @ coef
        if len(batch) < len(idx):
            try:
                Sig = Sig - SJ @ np.linalg.solve(SJJ, SJ.T)
            except np.linalg.LinAlgError:
                Sig = Sig - SJ @ np.linalg.lstsq(SJJ, SJ.T, rcond=None)[0]
        z[batch] = val
        out[batch] = val
        free[batch] = False
        clock.check("greedy rounding")
    return out


def _collapse_close_pairs(V, topo, loc, cut_vertex, singular, index, on_boundary, limit, elim):
    """Constrain pairs of singular vertices closer than ``limit`` (along edges) to one point.

    Pairs are matched greedily by path length; a pair is skipped when its path touches the
    boundary or another singularity, or when the merged index would be +3/4 or more.
    Returns the number of pairs.
    """
    from scipy.sparse.csgraph import dijkstra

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
    # edge id and a face holding it, for the per-face chart of each path edge
    key = {(int(a), int(b)): k for k, (a, b) in enumerate(e)}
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
            k = key[(min(u_, w_), max(u_, w_))]
            side = 0 if topo.edge_faces[k, 0] >= 0 else 1
            f_ = topo.edge_faces[k, side]
            j_ = loc[k, side]
            c1, c2 = int(cut_vertex[f_, j_]), int(cut_vertex[f_, (j_ + 1) % 3])
            elim.add([(2 * c1, 1.0), (2 * c2, -1.0)])
            elim.add([(2 * c1 + 1, 1.0), (2 * c2 + 1, -1.0)])
        count += 1
    return count


def parameterize(
    V,
    F,
    power_field,
    scale: float | None = None,
    target_quads: int | None = None,
    time_limit: float | None = 600.0,
    curl_reduction: bool = True,
    stiffening_iterations: int = 5,
    h: float | None = None,
    progress=None,
    collapse_radius: float = 0.5,
    dipole_radius: float = 1.0,
    boundary_alignment: bool = True,
) -> Parameterization:
    """Seamless integer-grid map of a cross field (MIQ, Bommes et al. 2009; CrossLift Sec. 4.1).

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
        Consistently oriented manifold triangle mesh (as :func:`crosslift.mesh.load_mesh` gives).
    power_field : (m,) complex128
        Cross field as power values ``u**4`` in the face bases of
        :func:`crosslift.geometry.tangent_basis` (``FieldData.power``).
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
    stiffening_iterations : int
        How many times flipped triangles are stiffened and the map solved again.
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
    clock = _Clock(time_limit, progress)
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
    n, m = len(V), len(F)
    if h is None:
        h = target_edge_length(V, F, scale, target_quads)
    h = float(h)
    n_dipoles = 0
    if boundary_alignment:
        P4 = align_to_boundary(V, F, P4, h)
    if dipole_radius and dipole_radius > 0:
        P4, n_dipoles = cancel_close_dipoles(V, F, P4, h, dipole_radius)

    topo = edge_topology(F, n)
    bx, by, _ = tangent_basis(V, F)
    area = face_areas(V, F)
    ei = np.flatnonzero(topo.interior)
    f0, f1 = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    ef, eg = edge_transport(V, F, topo, bx, by)
    loc = _local_edge_index(F, topo)

    # --- 1. comb -------------------------------------------------------------------------
    u0 = np.where(np.abs(P4) > 0, np.exp(1j * np.angle(P4) / 4), 1.0 + 0j)
    w0 = np.conj(u0[f1]) * eg * u0[f0] * np.conj(ef)
    k0 = np.mod(np.round(np.angle(w0) / (np.pi / 2)).astype(np.int64), 4)

    adj = sp.coo_matrix((np.ones(len(ei)), (f0, f1)), shape=(m, m))
    adj = (adj + adj.T).tocsr()
    n_comp, comp = connected_components(adj, directed=False)
    parent = np.arange(m)
    in_tree = np.zeros(m, dtype=bool)
    for c in range(n_comp):
        root = int(np.flatnonzero(comp == c)[0])
        order, pred = breadth_first_order(adj, root, directed=False, return_predecessors=True)
        child = order[1:]
        parent[child] = pred[child]
        in_tree[order] = True
    # the tree edge of every non-root face: the edge (f0, f1) with {f0, f1} = {child, parent}
    is_tree = np.zeros(len(ei), dtype=bool)
    cand = np.flatnonzero((parent[f1] == f0) & (f1 != f0))
    cand = cand[np.unique(f1[cand], return_index=True)[1]]
    is_tree[cand] = True
    cand2 = np.flatnonzero((parent[f0] == f1) & (f1 != f0))
    cand2 = cand2[np.unique(f0[cand2], return_index=True)[1]]
    # a child may appear in both lists only if there are two edges between the same faces
    taken = np.zeros(m, dtype=bool)
    taken[f1[cand]] = True
    cand2 = cand2[~taken[f0[cand2]]]
    is_tree[cand2] = True
    # k(f0 -> f1) = k0 + r_f0 - r_f1 must vanish on tree edges
    delta = np.zeros(m, dtype=np.int64)
    delta[f1[cand]] = k0[cand]       # child f1: r_f1 = r_f0 + k0
    delta[f0[cand2]] = -k0[cand2]    # child f0: r_f0 = r_f1 - k0
    rot = np.mod(_path_sums(parent, delta), 4)
    X = u0 * (1j ** rot)
    w = np.conj(X[f1]) * eg * X[f0] * np.conj(ef)
    kq = np.round(np.angle(w) / (np.pi / 2)).astype(np.int64)
    rho = np.angle(w * (1j ** (-kq)))
    k_int = np.mod(kq, 4)
    if np.any(k_int[is_tree] != 0):  # pragma: no cover - a bug guard
        raise SolveError("internal error: combing left a non-zero matching on the spanning tree")

    # singular vertices: index = (sum of field jumps + angle defect) / 2 pi, with the jump of the
    # power field delta_e = -4 rho_e as in crosslift.fields.vertex_indices
    a_e, b_e = topo.edges[ei, 0], topo.edges[ei, 1]
    dlt = -4.0 * rho
    s_ = np.bincount(b_e, weights=dlt, minlength=n) - np.bincount(a_e, weights=dlt, minlength=n)
    K = angle_defect(V, F, topo)
    index = np.round(4.0 * (s_ / (8 * np.pi) + K / (2 * np.pi))) / 4.0
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[topo.edges[topo.boundary].ravel()] = True
    index[on_boundary] = 0.0
    used = np.zeros(n, dtype=bool)
    used[F.ravel()] = True
    singular = used & (np.abs(index) > 1e-9)
    clock.done("comb field, matchings, singularities")

    # --- 2. cut graph --------------------------------------------------------------------
    cut = topo.boundary.copy()
    cut[ei[~is_tree]] = True
    edges = topo.edges
    deg = np.bincount(edges[cut].ravel(), minlength=n)
    keep_end = singular | on_boundary
    while True:
        ce = np.flatnonzero(cut & topo.interior)
        d0, d1 = deg[edges[ce, 0]], deg[edges[ce, 1]]
        dangling = ((d0 == 1) & ~keep_end[edges[ce, 0]]) | ((d1 == 1) & ~keep_end[edges[ce, 1]])
        if not np.any(dangling):
            break
        rem = ce[dangling]
        cut[rem] = False
        deg = np.bincount(edges[cut].ravel(), minlength=n)
    # non-cut interior edges must have matching 0 (true by construction: a pruned vertex is regular)
    cut_int = cut[ei]
    bad = ~cut_int & (k_int != 0)
    if np.any(bad):
        cut[ei[bad]] = True
        cut_int = cut[ei]

    # cut-mesh vertices: corners joined across non-cut interior edges
    j0, j1 = loc[ei, 0], loc[ei, 1]
    nc = ~cut_int
    # face f0 runs a -> b on its local edge j0; f1 runs b -> a on j1
    ca_f0 = 3 * f0 + j0
    cb_f0 = 3 * f0 + (j0 + 1) % 3
    cb_f1 = 3 * f1 + j1
    ca_f1 = 3 * f1 + (j1 + 1) % 3
    rows = np.concatenate([ca_f0[nc], cb_f0[nc]])
    cols = np.concatenate([ca_f1[nc], cb_f1[nc]])
    g = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * m, 3 * m))
    n_copies, corner_copy = connected_components(g, directed=False)
    corner_copy = corner_copy.astype(np.int64)
    copy_vertex = np.zeros(n_copies, dtype=np.int64)
    copy_vertex[corner_copy] = F.ravel()
    cut_vertex = corner_copy.reshape(m, 3)
    clock.done(f"cut to disk ({int(np.sum(cut & topo.interior))} cut edges)")

    # --- 3. constraints and elimination ----------------------------------------------------
    ce = np.flatnonzero(cut_int)
    n_t = len(ce)
    n_full = 2 * n_copies + 2 * n_t
    is_int = np.zeros(n_full, dtype=bool)
    sing_copies = np.flatnonzero(singular[copy_vertex])
    is_int[2 * sing_copies] = True
    is_int[2 * sing_copies + 1] = True
    is_int[2 * n_copies:] = True
    # boundary edges: the coordinate they run across is constant and integer
    be = np.flatnonzero(topo.boundary)
    bf = np.where(topo.edge_faces[be, 0] >= 0, topo.edge_faces[be, 0], topo.edge_faces[be, 1])
    bside = np.where(topo.edge_faces[be, 0] >= 0, 0, 1)
    bj = loc[be, bside]
    evec = to_complex(V[F[bf, (bj + 1) % 3]] - V[F[bf, bj]], bx[bf], by[bf])
    wpar = np.conj(X[bf]) * evec
    bcoord = np.where(np.abs(wpar.real) >= np.abs(wpar.imag), 1, 0)  # along u -> v constant
    bca = cut_vertex[bf, bj]
    bcb = cut_vertex[bf, (bj + 1) % 3]
    is_int[2 * bca + bcoord] = True
    is_int[2 * bcb + bcoord] = True

    elim = _Eliminator(is_int)
    # Singularities closer than half a quad (by default) are put on one integer point, with the
    # vertices of the shortest path between them (the faces along it collapse, which the extraction
    # handles): a +1/4 / -1/4 pair cancels into a regular grid vertex, two +1/4 make a valence-2
    # vertex that the extraction merges away, two -1/4 a valence-6 vertex. Rounded apart, they
    # get two grid points a unit apart, far more than their distance, or the same point with
    # folded faces in between.
    n_pairs = 0
    if collapse_radius > 0 and np.any(singular):
        n_pairs = _collapse_close_pairs(V, topo, loc, cut_vertex, singular, index, on_boundary,
                                        collapse_radius * h, elim)
    for i in range(len(be)):
        elim.add([(2 * bca[i] + bcoord[i], 1.0), (2 * bcb[i] + bcoord[i], -1.0)])
    # transitions across cut edges: uv(copy in f1) = i^k uv(copy in f0) + t
    rotm = {0: ((1, 0), (0, 1)), 1: ((0, -1), (1, 0)), 2: ((-1, 0), (0, -1)), 3: ((0, 1), (-1, 0))}
    kc = k_int[ce]
    for q in range(n_t):
        e = ce[q]
        R = rotm[int(kc[q])]
        tvar = 2 * n_copies + 2 * q
        for cg, cf in ((ca_f1[e], ca_f0[e]), (cb_f1[e], cb_f0[e])):
            cg_, cf_ = int(corner_copy[cg]), int(corner_copy[cf])
            for r_ in range(2):
                terms = [(2 * cg_ + r_, 1.0), (tvar + r_, -1.0)]
                for c_ in range(2):
                    if R[r_][c_]:
                        terms.append((2 * cf_ + c_, -float(R[r_][c_])))
                elim.add(terms)
        if q % 256 == 0:
            clock.check("seam constraints")
    Pm, free = elim.matrix(n_full)
    free_int = is_int[free]
    clock.done(f"seam constraints ({len(free)} unknowns, {int(free_int.sum())} integer)")

    # --- 4. energy, rounding, stiffening ---------------------------------------------------
    grad = face_gradient_operator(V, F, bx, by)
    rr = np.repeat(np.arange(m), 3)
    Gc = sp.csr_matrix((grad.ravel(), (rr, cut_vertex.ravel())), shape=(m, n_copies))
    Pu = Pm[0:2 * n_copies:2].tocsr()
    Pv = Pm[1:2 * n_copies:2].tocsr()
    weights = np.ones(m)
    wscale = 1.0 / max(area.sum(), 1e-300)
    uvc = None
    flipped = np.zeros(m, dtype=bool)
    diagnostics = dict(
        n_copies=int(n_copies), n_cut_edges=int(np.sum(cut & topo.interior)),
        n_unknowns=int(len(free)), n_integer=int(free_int.sum()), nonintegral_pivots=elim.nonintegral,
        n_singular=int(singular.sum()), cancelled_pairs=n_pairs, field_dipoles_removed=n_dipoles,
        h=h, components=int(n_comp),
    )
    # integer unknowns that nothing depends on (e.g. translations of pruned cycles) stay 0
    ref = np.asarray(abs(Pu).sum(0) + abs(Pv).sum(0)).ravel() > 0
    ci = np.flatnonzero(~free_int)
    ii = np.flatnonzero(free_int & ref)
    Bu = Gc @ Pu
    Bv = Gc @ Pv
    BuH = Bu.conj().T.tocsr()
    BvH = Bv.conj().T.tocsr()
    face_scale = np.ones(m)
    if curl_reduction:
        face_scale = conformal_scale(V, F, topo, ei, rho)
    diagnostics["scale_range"] = (float(face_scale.min()), float(face_scale.max()))
    tu = face_scale * X / h
    tv = 1j * face_scale * X / h

    def assemble(wts):
        Wd = sp.diags(wts * area * wscale)
        Kz = sp.csr_matrix((BuH @ Wd @ Bu).real + (BvH @ Wd @ Bv).real)
        rz = (BuH @ (Wd @ tu)).real + (BvH @ (Wd @ tv)).real
        Kcc = Kz[ci][:, ci]
        ridge = 1e-9 * (float(np.abs(Kcc.diagonal()).mean()) if len(ci) else 1.0)
        try:
            solver = HermitianSolver(sp.csr_matrix(Kcc + sp.identity(len(ci)) * ridge))
        except Exception as exc:  # noqa: BLE001 - report a failed factorization as one line
            raise SolveError(f"the seamless-map system could not be factored ({exc})") from exc
        clock.check("factorization")
        return Kz, rz, solver, Kz[ci][:, ii].tocsc()

    def flips_of(z):
        """Inverted faces, and faces collapsed because two of their corners are integer points
        (singularities, boundary corners) rounded to the same place: no stiffening can open
        those, so they are not counted as flips (the extraction handles collapsed faces)."""
        uv_ = (Pu @ z) + 1j * (Pv @ z)
        c_ = uv_[cut_vertex]
        ar = (np.conj(c_[:, 1] - c_[:, 0]) * (c_[:, 2] - c_[:, 0])).imag
        # corners that coincide exactly do so by a constraint, never by chance
        same = np.abs(np.roll(c_, -1, axis=1) - c_) < 1e-12
        forced = (np.abs(ar) < 1e-12) & same.any(1)
        return uv_, (ar <= 0) & ~forced

    def stiffen(wts, fl):
        # flipped faces and their neighbours weigh more in the next solve (MIQ's stiffening)
        grow = fl.copy()
        grow[np.concatenate([f0[fl[f1]], f1[fl[f0]]])] = True
        wts = wts.copy()
        wts[grow] *= 3.0
        wts[fl] *= 2.0
        # bounded, so that the system stays well conditioned
        return np.minimum(wts, 1e4)

    best = None
    n_rounding = 3
    inner = max(0, int(stiffening_iterations))
    passes = 0
    for rp in range(n_rounding):
        Kz, rz, solver, Kci = assemble(weights)
        Kii = Kz[ii][:, ii].toarray()
        # Schur complement of the integer unknowns, in column blocks to bound memory
        S = Kii.copy()
        rhs_c = solver.solve(rz[ci])
        rI = rz[ii] - Kci.T @ rhs_c
        for s0 in range(0, len(ii), 64):
            Y = solver.solve(Kci[:, s0:s0 + 64].toarray())
            S[:, s0:s0 + 64] -= Kci.T @ Y
            clock.check("Schur complement")
        S = 0.5 * (S + S.T)
        s_scale = float(np.abs(np.diag(S)).mean()) if len(ii) else 1.0
        zI = _greedy_round(S, rI, clock, 1e-9 * max(s_scale, 1e-300))
        z = np.zeros(len(free))
        z[ii] = zI
        for it in range(inner + 1):
            if it > 0:
                weights = stiffen(weights, flipped)
                Kz, rz, solver, Kci = assemble(weights)
            z[ci] = solver.solve(rz[ci] - Kci @ zI)
            uvc, flipped = flips_of(z)
            passes += 1
            if best is None or flipped.sum() < best[1].sum():
                best = (uvc, flipped)
            if not np.any(flipped):
                break
        clock.done(f"solve, rounding pass {rp + 1}, stiffening ({int(flipped.sum())} flipped)")
        if not np.any(flipped):
            break
    uvc, flipped = best
    diagnostics["stiffening_passes"] = passes
    diagnostics["flipped"] = int(flipped.sum())

    # --- transitions per face edge ---------------------------------------------------------
    cuv = uvc[cut_vertex]
    neighbor = np.full((m, 3), -1, dtype=np.int64)
    neighbor_edge = np.full((m, 3), -1, dtype=np.int64)
    erot = np.zeros((m, 3), dtype=np.int64)
    etr = np.zeros((m, 3), dtype=np.complex128)
    neighbor[f0, j0] = f1
    neighbor[f1, j1] = f0
    neighbor_edge[f0, j0] = j1
    neighbor_edge[f1, j1] = j0
    erot[f0, j0] = k_int
    erot[f1, j1] = np.mod(-k_int, 4)
    # t from the solved coordinates of the shared endpoint a: uv_f1(a) = i^k uv_f0(a) + t
    t01 = cuv[f1, (j1 + 1) % 3] - (1j ** k_int) * cuv[f0, j0]
    t01 = np.where(cut_int, np.round(t01.real) + 1j * np.round(t01.imag), 0)
    etr[f0, j0] = t01
    etr[f1, j1] = -(1j ** (-k_int)) * t01
    seam_err = np.abs(cuv[f1, (j1 + 1) % 3] - ((1j ** k_int) * cuv[f0, j0] + t01))
    seam_err = np.maximum(seam_err, np.abs(cuv[f1, j1] - ((1j ** k_int) * cuv[f0, (j0 + 1) % 3] + t01)))
    diagnostics["seam_error"] = float(seam_err.max()) if len(seam_err) else 0.0
    sv = np.flatnonzero(singular)
    sing_uv = uvc[sing_copies] if len(sing_copies) else np.zeros(0, complex)
    off = np.abs(sing_uv - np.round(sing_uv.real) - 1j * np.round(sing_uv.imag))
    diagnostics["singular_offgrid"] = float(off.max()) if len(off) else 0.0
    cut_full = cut.copy()
    matching = np.zeros(len(topo.edges), dtype=np.int64)
    matching[ei] = k_int
    return Parameterization(
        V=V, F=F, uv=np.stack([cuv.real, cuv.imag], axis=-1), cut_vertex=cut_vertex, frame=X,
        matching=matching, cut_edges=cut_full, singular_vertices=sv, singular_indices=index[sv],
        edge_rotation=erot, edge_translation=etr, neighbor=neighbor, neighbor_edge=neighbor_edge,
        h=h, flipped=flipped, timings=clock.timings, diagnostics=diagnostics,
    )
