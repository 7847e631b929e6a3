"""Moving the grid vertices of an extracted quad mesh on the input surface: tangential
relaxation of the badly shaped quads and a local search that untangles (or polishes) them."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeAlias

import igl
import numpy as np
import scipy.sparse as sp

from crosslift.core.geometry import cross3, dot3
from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.progress import Deadline

#: closest points on a surface (or a boundary): (p, 3) points to (p, 3) points
Projector: TypeAlias = Callable[[np.ndarray], np.ndarray]


class ClosestPoints:
    """Closest points on triangles (or segments) ``(V, F)``, with one libigl AABB tree built
    once for the many queries of the relaxation and untangling rounds."""

    def __init__(self, V: np.ndarray, F: np.ndarray) -> None:
        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        self.tree = igl.AABB()
        self.tree.init(self.V, self.F)

    def squared_distance(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Squared distances (p,) and closest points (p, 3) of the points ``P``."""
        d2, _, C = self.tree.squared_distance(self.V, self.F, np.asarray(P, dtype=np.float64).reshape(-1, 3))
        return d2, C

    def closest_faces(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Squared distances (p,), closest triangles (p,) int64 and closest points (p, 3)."""
        d2, idx, C = self.tree.squared_distance(self.V, self.F, np.asarray(P, dtype=np.float64).reshape(-1, 3))
        return d2, np.asarray(idx, dtype=np.int64).ravel(), C

    def __call__(self, P):
        return self.squared_distance(P)[1]


def closest_of(V: np.ndarray, F: np.ndarray, closest: Projector | None) -> Projector:
    """``closest`` when given, else a new :class:`ClosestPoints` of ``(V, F)``."""
    return closest if closest is not None else ClosestPoints(V, F)


def edge_adjacency(Q: np.ndarray, k: int) -> Any:
    """(k, k) float64 CSR: 1 between grid vertices joined by a quad edge."""
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    A = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(k, k))
    return ((A + A.T) > 0).astype(np.float64).tocsr()


def quad_vertex_normals(Vq: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """(k, 3) unit vertex normals: quad normals (diagonal cross products) summed per vertex."""
    nq = np.cross(Vq[Q[:, 2]] - Vq[Q[:, 0]], Vq[Q[:, 3]] - Vq[Q[:, 1]])
    nv = np.zeros_like(Vq)
    for c in range(4):
        np.add.at(nv, Q[:, c], nq)
    nv /= np.maximum(np.linalg.norm(nv, axis=1, keepdims=True), 1e-300)
    return nv


def undo_worse(Vq, Vprev, Q, sj_prev):
    """Never make a quad worse than it was (moves across creases, projections onto another
    sheet): undo the last move at the corners of quads whose SJ fell below
    ``min(previous, 0.5)``, a few times over, in place."""
    k = len(Vq)
    for _ in range(4):
        sj_new = face_scaled_jacobian(Vq, Q)
        worse = sj_new < np.minimum(sj_prev, 0.5) - 1e-9
        if not np.any(worse):
            break
        back = np.zeros(k, dtype=bool)
        back[Q[worse].ravel()] = True
        Vq[back] = Vprev[back]


def relax_quads(Vq: np.ndarray, Q: np.ndarray, V: np.ndarray, F: np.ndarray, fixed: np.ndarray | None = None,
                iterations: int = 10, step: float = 0.5, rings: int = 2, threshold: float = 0.95,
                closest: Projector | None = None, deadline: Deadline | None = None) -> np.ndarray:
    """Tangential smoothing of the badly shaped part of a quad mesh, kept on the input surface.

    The vertices of quads whose minimum corner scaled Jacobian is below ``threshold``, grown by
    ``rings`` vertex rings, move ``step`` of the way to the mean of their edge neighbours, in
    the tangent plane (tangential Laplacian smoothing), and are then projected back to the
    closest point of the input triangles (so they stay on the surface). Elsewhere the extracted
    grid, and so its alignment to the field, is left as it is. The quads near singularities of
    a non-integrable field are the ones this evens out. Ends with :func:`untangle_quads`.

    Parameters
    ----------
    Vq : (k, 3) float64
    Q : (q, 4) int64
    V : (n, 3) float64
    F : (m, 3) int64
        The input surface.
    fixed : (k,) bool, optional
        Vertices that must not move (boundary, sharp features).
    iterations, step, rings, threshold : see above
    closest : callable, optional
        Closest points on ``(V, F)`` (built here when not given).

    Returns
    -------
    (k, 3) float64
    """
    Vq = np.asarray(Vq, dtype=np.float64).copy()
    Q = np.asarray(Q, dtype=np.int64)
    k = len(Vq)
    if len(Q) == 0 or iterations <= 0:
        return Vq
    A = edge_adjacency(Q, k)
    deg = np.asarray(A.sum(1)).ravel()
    fixed = np.zeros(k, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    sj = face_scaled_jacobian(Vq, Q)
    move = np.zeros(k, dtype=bool)
    move[Q[sj < threshold].ravel()] = True
    for _ in range(rings):
        move |= (A @ move.astype(np.float64)) > 0
    move &= ~fixed
    if not np.any(move):
        return Vq
    closest = closest_of(V, F, closest)
    sj_prev = sj
    for _ in range(iterations):
        if deadline is not None:
            deadline.check("relaxation")
        nv = quad_vertex_normals(Vq, Q)
        mean = (A @ Vq) / np.maximum(deg, 1)[:, None]
        d = mean - Vq
        d -= np.sum(d * nv, axis=1, keepdims=True) * nv
        C = closest(Vq[move] + step * d[move])
        Vprev = Vq.copy()
        Vq[move] = C
        undo_worse(Vq, Vprev, Q, sj_prev)
        sj_prev = face_scaled_jacobian(Vq, Q)
    return untangle_quads(Vq, Q, V, F, fixed=fixed, closest=closest, deadline=deadline)


def independent_movers(sj, Q, cand, tie):
    """The vertices of one untangling round: candidates no two in one quad, the one with the
    worst quad winning (ties by the random ``tie``)."""
    k = len(cand)
    worst = np.full(k, np.inf)
    np.minimum.at(worst, Q.ravel(), np.repeat(sj, 4))
    prio = np.where(cand, (1.0 - worst) + tie, -np.inf)
    qmax = prio[Q].max(1)
    vmax = np.full(k, -np.inf)
    np.maximum.at(vmax, Q.ravel(), np.repeat(qmax, 4))
    return np.flatnonzero(cand & (prio >= vmax))


def trial_positions(Vq, Q, A, deg, S, closest):
    """(5, s, 3) trial positions of the vertices ``S`` on the surface: the mean of their edge
    neighbours, the mean of the points that make each of their quads a parallelogram, and the
    midpoints of those with each other and with the present place."""
    k = len(Vq)
    lap = (A[S] @ Vq) / deg[S, None]
    # sum of the parallelogram points (prev + next - opposite) of a vertex's corners
    X = (Vq[np.roll(Q, 1, axis=1)] + Vq[np.roll(Q, -1, axis=1)] - Vq[np.roll(Q, 2, axis=1)]).reshape(-1, 3)
    at = Q.ravel()
    cnt = np.maximum(np.bincount(at, minlength=k), 1)
    pm = np.stack([np.bincount(at, X[:, j], minlength=k) for j in range(3)], axis=1)[S] / cnt[S, None]
    cur = Vq[S]
    options = [lap, pm, 0.5 * (cur + lap), 0.5 * (cur + pm), 0.5 * (lap + pm)]
    return closest(np.concatenate(options)).reshape(len(options), len(S), 3)


def best_positions(Vq, Q, Mq, S, sj, C, objective, gain):
    """Per vertex of ``S`` the trial position of ``C`` that is best for its own quads (largest
    minimum SJ, or largest SJ sum with the minimum above ``min(old, 0.5)``), or its place."""
    k = len(Vq)
    quads = np.flatnonzero(np.asarray(Mq[S].sum(0)).ravel() > 0)
    owner = np.full(k, -1, dtype=np.int64)
    owner[S] = np.arange(len(S))
    # every such quad has exactly one vertex of S (independent set)
    qo = owner[Q[quads]].max(1)

    def score(values):
        # per vertex of S: the minimum of its quads' SJ, and their sum
        mn = np.full(len(S), np.inf)
        np.minimum.at(mn, qo, values)
        return mn, np.bincount(qo, weights=values, minlength=len(S))

    min0, sum0 = score(sj[quads])
    best_val = min0 if objective == "min" else sum0
    floor = np.minimum(min0, 0.5) - 1e-12
    best_pos = Vq[S].copy()
    for o in range(len(C)):
        Vt = Vq.copy()
        Vt[S] = C[o]
        mn, sm = score(face_scaled_jacobian(Vt, Q[quads]))
        if objective == "min":
            val, better = mn, mn > best_val + 1e-9
        else:
            val, better = sm, (sm > best_val + gain) & (mn >= floor)
        best_val[better] = val[better]
        best_pos[better] = C[o][better]
    return best_pos


def untangle_quads(Vq: np.ndarray, Q: np.ndarray, V: np.ndarray, F: np.ndarray, fixed: np.ndarray | None = None,
                   threshold: float = 0.5, rounds: int = 40, seed: int = 0, objective: str = "min", gain: float = 1e-3,
                   closest: Projector | None = None, deadline: Deadline | None = None) -> np.ndarray:
    """Move the vertices of the worst quads to where the worst of their quads is best.

    Laplacian smoothing cannot open every badly shaped quad (a quad between two adjacent
    valence-3 vertices, a quad folded over a crease): its vertices are pulled back by their other
    neighbours. Here every vertex of a quad with minimum corner SJ below ``threshold`` (and not
    ``fixed``) tries a few positions (:func:`trial_positions`), projected onto the input surface,
    and keeps the one with the largest minimum SJ over its own quads, if that beats the present
    one. Each round moves an independent set of vertices (:func:`independent_movers`), so every
    accepted move raises the minimum of the quads it touches and leaves all others as they are.

    With ``objective="sum"`` a move is taken when it raises the sum of the SJ of the vertex's
    quads instead, as long as their minimum stays above ``min(its old value, 0.5)``: a polish
    of the mean once nothing is tangled (a move must gain at least ``gain``). ``F`` may also be
    (b, 2) edges (the input boundary): the positions are then projected onto those, so boundary
    vertices slide along it.

    Returns
    -------
    (k, 3) float64
    """
    if objective not in ("min", "sum"):
        raise ValueError(f"objective must be 'min' or 'sum', got {objective!r}")
    Vq = np.asarray(Vq, dtype=np.float64).copy()
    Q = np.asarray(Q, dtype=np.int64)
    k, nq = len(Vq), len(Q)
    if nq == 0:
        return Vq
    fixed = np.zeros(k, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    tie = np.random.default_rng(seed).random(k) * 1e-6
    Mq = sp.csr_matrix((np.ones(4 * nq), (Q.ravel(), np.repeat(np.arange(nq), 4))), shape=(k, nq))
    A = edge_adjacency(Q, k)
    deg = np.maximum(np.asarray(A.sum(1)).ravel(), 1)
    closest = closest_of(V, F, closest)
    sj = face_scaled_jacobian(Vq, Q)
    for _ in range(rounds):
        if deadline is not None:
            deadline.check("untangling")
        bad = sj < threshold
        if not np.any(bad):
            break
        cand = np.zeros(k, dtype=bool)
        cand[Q[bad].ravel()] = True
        cand &= ~fixed
        if not np.any(cand):
            break
        S = independent_movers(sj, Q, cand, tie)
        if len(S) == 0:
            break
        C = trial_positions(Vq, Q, A, deg, S, closest)
        best_pos = best_positions(Vq, Q, Mq, S, sj, C, objective, gain)
        moved = np.any(best_pos != Vq[S], axis=1)
        # a vertex no option improves is left out of the next rounds
        fixed = fixed.copy()
        fixed[S[~moved]] = True
        Vq[S] = best_pos
        # only the quads of the moved vertices change
        touched = np.flatnonzero(np.asarray(Mq[S[moved]].sum(0)).ravel() > 0)
        sj[touched] = face_scaled_jacobian(Vq, Q[touched])
    return Vq


def soft_minimum(x: np.ndarray, beta: float) -> np.ndarray:
    """Smooth minimum ``-log(sum exp(-beta x)) / beta`` over the last axis of ``x``: a quad's
    score whose gradient moves every nearly-worst corner, not only the worst."""
    m = x.min(-1, keepdims=True)
    return m[..., 0] - np.log(np.exp(-beta * (x - m)).sum(-1)) / beta


def vertex_colouring(Q, k, cand, seed=0):
    """Independent sets covering ``cand`` (list of index arrays): no two vertices of one set
    share a quad, so the vertices of a set move at once and each quad sees one of them move."""
    tie = np.random.default_rng(seed).random(k)
    left = np.asarray(cand, dtype=bool).copy()
    zero = np.zeros(len(Q))
    sets = []
    while np.any(left):
        S = independent_movers(zero, Q, left, tie)
        sets.append(S)
        left[S] = False
    return sets


def boundary_tangents(Vq, Q):
    """(k, 3) unit tangents of the quad mesh's boundary at its vertices (the sum of the two
    boundary edges' directions; zero inside) and (k,) bool: the vertices on the boundary."""
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    key = np.minimum(a, b) * len(Vq) + np.maximum(a, b)
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    once = cnt[inv] == 1
    d = Vq[b[once]] - Vq[a[once]]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    t = np.zeros_like(Vq)
    np.add.at(t, a[once], d)
    np.add.at(t, b[once], d)
    on = np.zeros(len(Vq), dtype=bool)
    on[a[once]] = True
    return t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300), on


def tangent_frames(Vq, Q):
    """(k, 3), (k, 3): two unit tangents per vertex, orthogonal to its quad vertex normal."""
    nv = quad_vertex_normals(Vq, Q)
    t1 = np.cross(nv, np.eye(3)[np.argmin(np.abs(nv), axis=1)])
    t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-300)
    return t1, np.cross(nv, t1)


def mean_edge_lengths(Vq, A):
    """(k,) mean length of the quad edges at each vertex (``A`` from :func:`edge_adjacency`)."""
    C = A.tocoo()
    L = np.linalg.norm(Vq[C.row] - Vq[C.col], axis=1)
    return np.bincount(C.row, weights=L, minlength=len(Vq)) / np.maximum(np.bincount(C.row, minlength=len(Vq)), 1)


def _cross(a, b):
    """:func:`crosslift.core.geometry.cross3` on vectors given as three component arrays."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    """:func:`crosslift.core.geometry.dot3` on vectors given as three component arrays."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class VertexStar:
    """The quads of the independent vertices ``S`` (rows of the vertex-quad incidence ``Mq``,
    CSR), each turned to start at its one vertex of ``S``, with what does not depend on that
    vertex computed once: the scaled Jacobians of trial positions of ``S`` then cost three
    cross products per quad.

    With the quad's corners ``p, P1, P2, P3`` (``p`` moving), edges ``e0 = P1 - p``,
    ``e1 = P2 - P1``, ``e2 = P3 - P2``, ``e3 = p - P3`` and the vector area ``N = (P2 - p) x
    (P3 - P1)`` (the Newell normal's direction), corner ``i`` scores
    ``(e_(i-1) x e_i) . N / (|e_(i-1)| |e_i| |N|)`` (:func:`crosslift.evaluate.quality.corner_scaled_jacobians`;
    0 for a zero-length side or a vanishing vector area, as there).
    """

    def __init__(self, Vq, Q, S, Mq):
        # the rows S of the CSR incidence, gathered directly (what Mq[S] gives, without scipy's
        # fancy-indexing overhead on the many small sets)
        ptr = Mq.indptr
        cnt = ptr[S + 1] - ptr[S]
        indptr = np.concatenate([[0], np.cumsum(cnt)])
        self.start = indptr[:-1]
        self.owner = np.repeat(np.arange(len(S)), cnt)
        self.quads = Mq.indices[np.repeat(ptr[S] - self.start, cnt) + np.arange(indptr[-1])]
        QS = Q[self.quads]
        slot = np.argmax(QS == S[self.owner][:, None], axis=1)
        turned = QS[np.arange(len(QS))[:, None], (slot[:, None] + np.arange(4)) % 4]
        self.P1, self.P2, self.P3 = (Vq[turned[:, i]] for i in (1, 2, 3))
        self.e1, self.e2 = self.P2 - self.P1, self.P3 - self.P2
        self.l1, self.l2 = np.sqrt(dot3(self.e1, self.e1)), np.sqrt(dot3(self.e2, self.e2))
        self.c12 = cross3(self.e1, self.e2)
        self.d13 = self.P3 - self.P1
        # a vector area below this counts as zero (the size of the fixed corners, squared)
        self.tiny = 1e-12 * (self.l1 ** 2 + self.l2 ** 2 + dot3(self.d13, self.d13))
        # components of the fixed vectors, for corner_sj's component-wise arithmetic
        self._fixed = [tuple(a[:, i] for i in range(3)) for a in (self.P1, self.P2, self.P3, self.e1, self.e2,
                                                                  self.d13)]

    def corner_sj(self, P):
        """(o, n, 4) corner SJ of the quads (corners in the turned order) with ``S`` at the trial
        positions ``P`` (o, s, 3)."""
        # component by component, each with the very operations of cross3 and dot3 (so the same
        # bits), without their stacked temporaries: most of the squaring's time on small sets
        p = P[:, self.owner]
        px, py, pz = p[..., 0], p[..., 1], p[..., 2]
        (P1x, P1y, P1z), (P2x, P2y, P2z), (P3x, P3y, P3z), e1, e2, (dx, dy, dz) = self._fixed
        e0 = (P1x - px, P1y - py, P1z - pz)
        e3 = (px - P3x, py - P3y, pz - P3z)
        ax, ay, az = P2x - px, P2y - py, P2z - pz
        N = (ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx)
        nn = np.sqrt(_dot(N, N))
        nn = np.where(nn > self.tiny, nn, 0.0)
        l0, l3 = np.sqrt(_dot(e0, e0)), np.sqrt(_dot(e3, e3))
        c12 = (self.c12[:, 0], self.c12[:, 1], self.c12[:, 2])
        num = np.stack([_dot(_cross(e3, e0), N), _dot(_cross(e0, e1), N), _dot(c12, N),
                        _dot(_cross(e2, e3), N)], axis=-1)
        den = np.stack([l3 * l0, l0 * self.l1, np.broadcast_to(self.l1 * self.l2, l0.shape), self.l2 * l3],
                       axis=-1) * nn[..., None]
        return np.divide(num, den, out=np.zeros_like(num), where=den > 0)

    def areas(self, P):
        """(o, n) areas of the quads (half their vector area) with ``S`` at ``P`` (o, s, 3)."""
        N = cross3(self.P2 - P[:, self.owner], self.d13)
        return 0.5 * np.sqrt(dot3(N, N))

    def total(self, values):
        """(o, s): per vertex of ``S`` the sum of ``values`` (o, n) over its quads."""
        return np.add.reduceat(values, self.start, axis=1)

    def least(self, values):
        """(o, s): per vertex of ``S`` the minimum of ``values`` (o, n) over its quads."""
        return np.minimum.reduceat(values, self.start, axis=1)


def quad_areas_of(Vq: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """(q,) areas of quads: half the norm of their vector area ``(P2 - P0) x (P3 - P1)``."""
    P = Vq[Q]
    N = cross3(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    return 0.5 * np.sqrt(dot3(N, N))


def in_band(star, areas, band):
    """(o, s): whether every quad of each vertex of ``star`` has its area (o, n) within ``band``."""
    return star.least(((areas >= band[0]) & (areas <= band[1])).astype(np.int8)) > 0


def squaring_moves(Vq, star, S, frames, L, slide, project, beta, gain, floor, steps, area_band=None):
    """One gradient step of the independent vertices ``S`` (their quads in ``star``, a
    :class:`VertexStar`) on the sum of their quads' soft-minimum corner SJ.

    The gradient is a forward difference along the two tangents ``frames`` ((k, 3) each, the
    second zero for vertices on the boundary); the steps are ``steps`` times the mean edge
    length ``L`` at the vertex along it, projected back (``project(P, on_boundary)``, onto the
    boundary for the ``slide`` vertices). A vertex takes the step with the largest SJ sum of its
    quads among those that raise it by more than ``gain`` and keep their minimum at
    ``min(old minimum, floor)``, or stays. With ``area_band`` ``(lo, hi)`` ((n,) each, per quad of
    ``star``), the step must also keep every quad's area within its band. Returns the positions
    (s, 3) and the gains (s,).
    """
    P0 = Vq[S]
    eps = 1e-6 * L[S, None]
    trial = np.stack([P0] + [P0 + eps * T[S] for T in frames])
    c = star.corner_sj(trial)
    soft = star.total(soft_minimum(c, beta))
    g = sum(((soft[j + 1] - soft[0])[:, None] / eps) * T[S] for j, T in enumerate(frames))
    gn = np.linalg.norm(g, axis=1, keepdims=True)
    d = np.divide(g, gn, out=np.zeros_like(g), where=gn > 0)
    alpha = np.asarray(steps, dtype=np.float64)[:, None, None]
    P = P0[None] + alpha * L[S, None] * d[None]
    sj0 = c[:1].min(-1)
    sum0 = star.total(sj0)[0]
    floor_s = np.minimum(star.least(sj0)[0], floor) - 1e-12
    # the step chosen in the tangent plane, then projected once and checked on the surface (the
    # projection, a closest-point query, is most of the cost: one per vertex, not one per step)
    sj = star.corner_sj(P).min(-1)
    sums = star.total(sj)
    ok = (sums > sum0 + gain) & (star.least(sj) >= floor_s)
    if area_band is not None:
        ok &= in_band(star, star.areas(P), area_band)
    score = np.where(ok, sums, -np.inf)
    best = np.argmax(score, axis=0)
    pick = np.isfinite(score[best, np.arange(len(S))])
    Pb = project(P[best, np.arange(len(S))], slide[S])
    sjb = star.corner_sj(Pb[None]).min(-1)
    sb = star.total(sjb)[0]
    take = pick & (sb > sum0 + gain) & (star.least(sjb)[0] >= floor_s)
    if area_band is not None:
        take &= in_band(star, star.areas(Pb[None]), area_band)[0]
    gained = np.where(take, sb - sum0, 0.0)
    return np.where(take[:, None], Pb, P0), gained


def square_quads(Vq: np.ndarray, Q: np.ndarray, V: np.ndarray, F: np.ndarray, fixed: np.ndarray | None = None,
                 slide: np.ndarray | None = None, sweeps: int = 10, beta: float = 100.0, floor: float = 0.9,
                 gain: float = 1e-6, wake: float = 1e-4, steps: Sequence[float] = (0.15, 0.05, 0.015),
                 closest: Projector | None = None, on_boundary: Projector | None = None,
                 deadline: Deadline | None = None, keep_areas: float | None = None) -> np.ndarray:
    """Corner-angle optimization of a quad mesh on the input surface (CrossLift's own step).

    Laplacian smoothing and the parallelogram points of :func:`untangle_quads` aim every corner
    at 90°, which an irregular vertex cannot give (on a flat patch the three quads of a
    valence-3 vertex have at best 120° there, SJ 0.866), so its quads and their neighbours stay
    skewed, and the quads along the boundary keep the shape the map gave them. Here every
    vertex not ``fixed`` climbs the scaled Jacobians of its own quads (the sum of each quad's
    soft-minimum corner SJ, :func:`soft_minimum`) by gradient steps in its tangent plane, or
    along the boundary for the ``slide`` vertices, projected back onto the input surface (or
    boundary) (:func:`squaring_moves`). A step is kept only where it raises the sum of its
    quads' SJ and keeps their minimum at ``min(old minimum, floor)``: no quad folds and the
    mesh's minimum SJ does not fall (a quad above ``floor`` may give some of its SJ to a worse
    neighbour, down to ``floor``). The vertices move in independent sets
    (:func:`vertex_colouring`), each set at once; a sweep visits every set, the next one only
    the vertices of quads where a move gained more than ``wake``.

    Parameters
    ----------
    Vq : (k, 3) float64
    Q : (q, 4) int64
    V : (n, 3) float64
    F : (m, 3) int64
        The input surface.
    fixed : (k,) bool, optional
        Vertices that stay (corners, sharp features); boundary vertices not in ``slide`` stay too.
    slide : (k,) bool, optional
        Boundary vertices that move along the input boundary (``on_boundary`` projects onto it).
    sweeps, beta, floor, gain, wake : int, float, float, float, float
        Sweeps at most; sharpness of the soft minimum; see above.
    steps : sequence of float
        Step lengths tried, in mean edge lengths at the vertex.
    closest, on_boundary : callable, optional
        Closest points on the surface (built when not given) and on the input boundary.
    keep_areas : float, optional
        A move must keep the area of each of its quads within this relative change of its area
        at the start (0.1: within a factor 1.1 either way). Squaring alone evens out the quad
        sizes a little (a corner of a large quad next to a small one is straightened partly by
        growing the small one), which a density asked for (``--adaptive``, painted) must not
        lose; None: no bound (uniform quads).

    Returns
    -------
    (k, 3) float64
    """
    Vq = np.asarray(Vq, dtype=np.float64).copy()
    Q = np.asarray(Q, dtype=np.int64)
    k, nq = len(Vq), len(Q)
    if nq == 0 or sweeps <= 0:
        return Vq
    fixed = np.zeros(k, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    on_quad_boundary = boundary_tangents(Vq, Q)[1]
    slide = np.zeros(k, dtype=bool) if slide is None or on_boundary is None else np.asarray(slide, dtype=bool)
    slide = slide & on_quad_boundary
    cand = (np.bincount(Q.ravel(), minlength=k) > 0) & ~fixed & (slide | ~on_quad_boundary)
    closest = closest_of(V, F, closest)

    def project(P, on_bnd):
        P = P.copy()
        if np.any(~on_bnd):
            P[~on_bnd] = closest(P[~on_bnd])
        if np.any(on_bnd):
            P[on_bnd] = on_boundary(P[on_bnd])
        return P

    A = edge_adjacency(Q, k)
    Mq = sp.csr_matrix((np.ones(4 * nq), (Q.ravel(), np.repeat(np.arange(nq), 4))), shape=(k, nq))
    sets = vertex_colouring(Q, k, cand)
    if keep_areas is not None:
        a0 = quad_areas_of(Vq, Q)
        lo, hi = a0 / (1.0 + keep_areas), a0 * (1.0 + keep_areas)
    active = cand.copy()
    for _ in range(sweeps):
        if deadline is not None:
            deadline.check("squaring")
        t1, t2 = tangent_frames(Vq, Q)
        t1[slide], t2[slide] = boundary_tangents(Vq, Q)[0][slide], 0.0
        L = mean_edge_lengths(Vq, A)
        woke = np.zeros(k, dtype=bool)
        for S in sets:
            S = S[active[S]]
            if len(S):
                star = VertexStar(Vq, Q, S, Mq)
                band = None if keep_areas is None else (lo[star.quads], hi[star.quads])
                P, gained = squaring_moves(Vq, star, S, (t1, t2), L, slide, project, beta, gain, floor, steps,
                                           band)
                Vq[S] = P
                woke[S] = gained > wake
        if not np.any(woke):
            break
        # the next sweep: the vertices of the quads around a move that gained
        near = (Mq.T @ woke.astype(np.float64)) > 0
        active = cand & ((Mq @ near.astype(np.float64)) > 0)
    return Vq
