"""Moving the grid vertices of an extracted quad mesh on the input surface: tangential
relaxation of the badly shaped quads and a local search that untangles (or polishes) them."""

from __future__ import annotations

import igl
import numpy as np
import scipy.sparse as sp

from crosslift.evaluate.quality import face_scaled_jacobian


class ClosestPoints:
    """Closest points on triangles (or segments) ``(V, F)``, with one libigl AABB tree built
    once for the many queries of the relaxation and untangling rounds."""

    def __init__(self, V, F):
        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        self.tree = igl.AABB()
        self.tree.init(self.V, self.F)

    def squared_distance(self, P):
        """Squared distances (p,) and closest points (p, 3) of the points ``P``."""
        d2, _, C = self.tree.squared_distance(self.V, self.F, np.asarray(P, dtype=np.float64).reshape(-1, 3))
        return d2, C

    def closest_faces(self, P):
        """Squared distances (p,), closest triangles (p,) int64 and closest points (p, 3)."""
        d2, idx, C = self.tree.squared_distance(self.V, self.F, np.asarray(P, dtype=np.float64).reshape(-1, 3))
        return d2, np.asarray(idx, dtype=np.int64).ravel(), C

    def __call__(self, P):
        return self.squared_distance(P)[1]


def closest_of(V, F, closest):
    """``closest`` when given, else a new :class:`ClosestPoints` of ``(V, F)``."""
    return closest if closest is not None else ClosestPoints(V, F)


def edge_adjacency(Q, k):
    """(k, k) float64 CSR: 1 between grid vertices joined by a quad edge."""
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    A = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(k, k))
    return ((A + A.T) > 0).astype(np.float64).tocsr()


def quad_vertex_normals(Vq, Q):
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


def relax_quads(Vq, Q, V, F, fixed=None, iterations: int = 10, step: float = 0.5, rings: int = 2,
                threshold: float = 0.95, closest=None, deadline=None):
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


def untangle_quads(Vq, Q, V, F, fixed=None, threshold: float = 0.5, rounds: int = 40, seed: int = 0,
                   objective: str = "min", gain: float = 1e-3, closest=None, deadline=None):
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
