"""Quad mesh extraction from an integer-grid map (CrossLift Sec. 4.1, in the spirit of QEx,
Ebke, Bommes, Campen, Kobbelt 2013).

Every quad of the output is a unit square ``[i, i+1] x [j, j+1]`` of the parameter domain in the
chart of some triangle. Its centre ``(i + 1/2, j + 1/2)`` is never an integer point, so (since
singularities lie on integer points) it lies inside exactly one triangle of a fold-free map, up
to the copies of seam triangles. We therefore

1. find all half-integer points inside the positively oriented parameter triangles (quad
   centres);
2. walk from each centre along the four half-diagonals to the square's corners, straight
   through the triangles, applying the transition function ``uv_g = i^k uv_f + t`` whenever the
   walk crosses a seam (this is where QEx traces iso-lines across the cut);
3. identify every corner by the mesh element that holds it (a mesh vertex, a point on a mesh
   edge, or an integer point inside a triangle), so that corners found from different charts
   merge exactly, and place it on the input surface by barycentric interpolation;
4. drop walks that leave the surface or do not arrive (fold-overs, degenerate triangles) and
   duplicated squares; where a fold left overlapping squares, drop them; close the small holes
   folds leave (3 to 16 edges, one-square notches at the boundary); merge the two quads around
   a valence-2 vertex (two +1/4 singularities on one grid point); where that clean-up meets
   another fold and doubles an edge, drop the quads on it and close again; give each fan of a
   pinched vertex its own copy; put grid vertices of a boundary detour (a fold beside the
   boundary, within two quads of it) onto the boundary;
5. relax the badly shaped quads tangentially on the input surface (:func:`relax_quads`), then
   move the vertices of the quads still below SJ 0.5 to where their worst quad is best
   (:func:`untangle_quads`), and check the result for manifoldness, orientation and holes.

The walk is vectorised over all corners at once (one numpy pass per triangle crossed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry import edge_topology

__all__ = ["QuadMesh", "extract_quads", "check_quad_mesh", "relax_quads", "untangle_quads"]


@dataclass
class QuadMesh:
    """A quad mesh on the input surface.

    Attributes
    ----------
    Vq : (k, 3) float64
        Vertices (on the input triangles).
    Q : (q, 4) int64
        Quads, counter-clockwise seen from outside (the input orientation).
    is_pure_quad : bool
        True when every face is a quad and there is at least one (always quads here, but False
        if extraction produced nothing).
    is_manifold : bool
        Edge- and vertex-manifold and consistently oriented.
    diagnostics : dict
        Counts of failed walks, dropped squares, non-manifold elements, hole vertices.
    vertex_face : (k,) int64
        Input triangle holding each vertex as extracted.
    V_extracted : (k, 3) float64
        Vertex positions before :func:`relax_quads`.
    has_holes : bool
        The quad mesh has boundary where the input has none (squares that could not be built).
    """

    Vq: np.ndarray
    Q: np.ndarray
    is_pure_quad: bool
    is_manifold: bool
    diagnostics: dict = field(default_factory=dict)
    vertex_face: np.ndarray | None = None
    V_extracted: np.ndarray | None = None
    has_holes: bool = False


def check_quad_mesh(Q, n_vertices: int) -> dict:
    """Manifoldness and orientation of a quad mesh.

    Parameters
    ----------
    Q : (q, 4) int
    n_vertices : int

    Returns
    -------
    dict
        ``edge_manifold`` (every edge in 1 or 2 quads), ``oriented`` (no directed edge twice),
        ``vertex_manifold`` (the quads around every vertex form a single fan), the counts
        ``nonmanifold_edges``, ``misoriented_edges``, ``nonmanifold_vertices`` and
        ``manifold`` (all three).
    """
    Q = np.asarray(Q, dtype=np.int64).reshape(-1, 4)
    q = len(Q)
    if q == 0:
        return dict(edge_manifold=True, oriented=True, vertex_manifold=True, nonmanifold_edges=0,
                    misoriented_edges=0, nonmanifold_vertices=0, manifold=False)
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    n = max(int(n_vertices), int(Q.max()) + 1)
    directed = a * n + b
    _, dcount = np.unique(directed, return_counts=True)
    misoriented = int(np.sum(dcount > 1))
    und = np.minimum(a, b) * n + np.maximum(a, b)
    uk, uinv, ucount = np.unique(und, return_inverse=True, return_counts=True)
    nonman_e = int(np.sum(ucount > 2))
    lab = _corner_fans(Q, n)
    fans = np.unique(np.stack([a, lab], axis=1), axis=0)
    per_vertex = np.bincount(fans[:, 0], minlength=n)
    nonman_v = int(np.sum(per_vertex > 1))
    em, orr, vm = nonman_e == 0, misoriented == 0, nonman_v == 0
    return dict(edge_manifold=em, oriented=orr, vertex_manifold=vm, nonmanifold_edges=nonman_e,
                misoriented_edges=misoriented, nonmanifold_vertices=nonman_v, manifold=em and orr and vm)


def _corner_fans(Q, n):
    """Fan label of every corner ``4 f + s`` (quad ``f``, slot ``s``): corners of a vertex are
    linked when consecutive around it (the quads before and after share the edge to the same
    neighbour); one connected group of a vertex's corners is one fan."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    q = len(Q)
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    directed = a * n + b
    corner = np.arange(4 * q)
    # corner c = (quad f, slot s) at vertex Q[f, s]; its outgoing half-edge (a -> b) has index c
    out_he = corner
    # a half-edge a->b paired with b->a: corner of a in the opposite quad has incoming edge b->a
    order = np.argsort(directed, kind="stable")
    sd = directed[order]
    rev = b * n + a
    pos = np.searchsorted(sd, rev)
    pos = np.clip(pos, 0, len(sd) - 1)
    has = sd[pos] == rev
    twin = np.where(has, order[pos], -1)  # half-edge index of b->a
    # corner at a of the half-edge a->b (slot s) and the corner at a of the twin's quad, whose
    # incoming half-edge is the twin (b->a): that corner is the slot after the twin
    ok = twin >= 0
    tw = twin[ok]
    tw_corner = (tw // 4) * 4 + (tw % 4 + 1) % 4
    g = coo_matrix((np.ones(int(ok.sum())), (out_he[ok], tw_corner)), shape=(4 * q, 4 * q))
    _, lab = connected_components(g, directed=False)
    return lab


def _split_pinched_vertices(Q, k):
    """Give every fan but the first of a vertex with several fans (two cones of quads touching
    at one grid vertex, which a merge across a fold can leave) its own copy of the vertex.

    Returns (Q, parent): the new quads and, for each vertex of the result, the vertex it copies
    (``parent[:k]`` is ``arange(k)``)."""
    Q = np.asarray(Q, dtype=np.int64)
    if len(Q) == 0:
        return Q, np.arange(k)
    lab = _corner_fans(Q, k)
    a = Q.ravel()
    pairs, first = np.unique(np.stack([a, lab], axis=1), axis=0, return_index=True)
    # the fan of a vertex met first keeps the vertex; the others get copies k, k + 1, ...
    order = np.lexsort((first, pairs[:, 0]))
    pairs = pairs[order]
    lead = np.r_[True, pairs[1:, 0] != pairs[:-1, 0]]
    extra = np.flatnonzero(~lead)
    if len(extra) == 0:
        return Q, np.arange(k)
    new_id = {(int(pairs[i, 0]), int(pairs[i, 1])): k + j for j, i in enumerate(extra)}
    flat = a.copy()
    for c in np.flatnonzero(np.isin(a, pairs[extra, 0])):
        flat[c] = new_id.get((int(a[c]), int(lab[c])), flat[c])
    parent = np.r_[np.arange(k), pairs[extra, 0]]
    return flat.reshape(-1, 4), parent


class _Closest:
    """Closest points on triangles (or segments) ``(V, F)``, with one libigl AABB tree built
    once for the many queries of the relaxation and untangling rounds."""

    def __init__(self, V, F):
        import igl

        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        self.tree = igl.AABB()
        self.tree.init(self.V, self.F)

    def squared_distance(self, P):
        """Squared distances (p,) and closest points (p, 3) of the points ``P``."""
        d2, _, C = self.tree.squared_distance(self.V, self.F, np.asarray(P, dtype=np.float64).reshape(-1, 3))
        return d2, C

    def __call__(self, P):
        return self.squared_distance(P)[1]


def _closest_of(V, F, closest):
    return closest if closest is not None else _Closest(V, F)


def relax_quads(Vq, Q, V, F, fixed=None, iterations: int = 10, step: float = 0.5, rings: int = 2,
                threshold: float = 0.95, closest=None):
    """Tangential smoothing of the badly shaped part of a quad mesh, kept on the input surface.

    The vertices of quads whose minimum corner scaled Jacobian is below ``threshold``, grown by
    ``rings`` vertex rings, move ``step`` of the way to the mean of their edge neighbours, in
    the tangent plane, and are then projected back to the closest point of the input triangles
    (so they stay on the surface). Elsewhere the extracted grid, and so its alignment to the
    field, is left as it is. The quads near singularities of a non-integrable field are the
    ones this evens out.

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
    import scipy.sparse as sp

    from .metrics import face_scaled_jacobian

    Vq = np.asarray(Vq, dtype=np.float64).copy()
    Q = np.asarray(Q, dtype=np.int64)
    k = len(Vq)
    if len(Q) == 0 or iterations <= 0:
        return Vq
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    A = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(k, k))
    A = ((A + A.T) > 0).astype(np.float64).tocsr()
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
    closest = _closest_of(V, F, closest)
    sj_prev = sj
    for _ in range(iterations):
        # quad normals (two-triangle sums) accumulated at the vertices
        nq = np.cross(Vq[Q[:, 2]] - Vq[Q[:, 0]], Vq[Q[:, 3]] - Vq[Q[:, 1]])
        nv = np.zeros_like(Vq)
        for c in range(4):
            np.add.at(nv, Q[:, c], nq)
        nv /= np.maximum(np.linalg.norm(nv, axis=1, keepdims=True), 1e-300)
        mean = (A @ Vq) / np.maximum(deg, 1)[:, None]
        d = mean - Vq
        d -= np.sum(d * nv, axis=1, keepdims=True) * nv
        P = Vq[move] + step * d[move]
        C = closest(P)
        Vprev = Vq.copy()
        Vq[move] = C
        # never make a quad worse than it was (moves across creases, projections onto another
        # sheet): undo this step's move at the corners of quads that got worse
        for _ in range(4):
            sj_new = face_scaled_jacobian(Vq, Q)
            worse = sj_new < np.minimum(sj_prev, 0.5) - 1e-9
            if not np.any(worse):
                break
            back = np.zeros(k, dtype=bool)
            back[Q[worse].ravel()] = True
            Vq[back] = Vprev[back]
        sj_prev = face_scaled_jacobian(Vq, Q)
    return untangle_quads(Vq, Q, V, F, fixed=fixed, closest=closest)


def untangle_quads(Vq, Q, V, F, fixed=None, threshold: float = 0.5, rounds: int = 40, seed: int = 0,
                   objective: str = "min", gain: float = 1e-3, closest=None):
    """Move the vertices of the worst quads to where the worst of their quads is best.

    Laplacian smoothing cannot open every badly shaped quad (a quad between two adjacent
    valence-3 vertices, a quad folded over a crease): its vertices are pulled back by their other
    neighbours. Here every vertex of a quad with minimum corner SJ below ``threshold`` (and not
    ``fixed``) tries a few positions (its place, the mean of its edge neighbours, the mean of the
    points that make each of its quads a parallelogram, and the midpoints of those), projected
    onto the input surface, and keeps the one with the largest minimum SJ over its own quads, if
    that beats the present one. Each round moves an independent set of vertices (no two in one
    quad: the one with the worst quads wins, ties broken by a seeded random priority), so every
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
    import scipy.sparse as sp

    from .metrics import face_scaled_jacobian

    if objective not in ("min", "sum"):
        raise ValueError(f"objective must be 'min' or 'sum', got {objective!r}")
    Vq = np.asarray(Vq, dtype=np.float64).copy()
    Q = np.asarray(Q, dtype=np.int64)
    k, nq = len(Vq), len(Q)
    if nq == 0:
        return Vq
    fixed = np.zeros(k, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    rng = np.random.default_rng(seed)
    tie = rng.random(k) * 1e-6
    Mq = sp.csr_matrix((np.ones(4 * nq), (Q.ravel(), np.repeat(np.arange(nq), 4))), shape=(k, nq))
    a, b = Q.ravel(), np.roll(Q, -1, axis=1).ravel()
    A = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(k, k))
    A = ((A + A.T) > 0).astype(np.float64).tocsr()
    deg = np.maximum(np.asarray(A.sum(1)).ravel(), 1)
    # sum of the parallelogram points (prev + next - opposite) of a vertex's corners
    para = np.zeros((k, 3))
    closest = _closest_of(V, F, closest)
    for _ in range(rounds):
        sj = face_scaled_jacobian(Vq, Q)
        bad = sj < threshold
        if not np.any(bad):
            break
        cand = np.zeros(k, dtype=bool)
        cand[Q[bad].ravel()] = True
        cand &= ~fixed
        if not np.any(cand):
            break
        # the worst quad at every vertex, and the independent set of this round
        worst = np.full(k, np.inf)
        np.minimum.at(worst, Q.ravel(), np.repeat(sj, 4))
        prio = np.where(cand, (1.0 - worst) + tie, -np.inf)
        qmax = prio[Q].max(1)
        vmax = np.full(k, -np.inf)
        np.maximum.at(vmax, Q.ravel(), np.repeat(qmax, 4))
        S = np.flatnonzero(cand & (prio >= vmax))
        if len(S) == 0:
            break
        lap = (A @ Vq) / deg[:, None]
        para[:] = 0.0
        for c in range(4):
            np.add.at(para, Q[:, c], Vq[Q[:, (c + 3) % 4]] + Vq[Q[:, (c + 1) % 4]] - Vq[Q[:, (c + 2) % 4]])
        cnt = np.maximum(np.bincount(Q.ravel(), minlength=k), 1)
        pm = para / cnt[:, None]
        cur = Vq[S]
        options = [lap[S], pm[S], 0.5 * (cur + lap[S]), 0.5 * (cur + pm[S]), 0.5 * (lap[S] + pm[S])]
        C = closest(np.concatenate(options))
        C = C.reshape(len(options), len(S), 3)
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
        best_pos = cur.copy()
        for o in range(len(options)):
            Vt = Vq.copy()
            Vt[S] = C[o]
            mn, sm = score(face_scaled_jacobian(Vt, Q[quads]))
            if objective == "min":
                val, better = mn, mn > best_val + 1e-9
            else:
                val, better = sm, (sm > best_val + gain) & (mn >= floor)
            best_val[better] = val[better]
            best_pos[better] = C[o][better]
        moved = np.any(best_pos != cur, axis=1)
        # a vertex no option improves is left out of the next rounds
        fixed = fixed.copy()
        fixed[S[~moved]] = True
        Vq[S] = best_pos
    return Vq


def _bary(q, p):
    """Barycentric coordinates of points ``p`` (w,) in triangles ``q`` (w, 3) complex."""
    def cross(x, y):
        return (np.conj(x) * y).imag

    D = cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0])
    D = np.where(np.abs(D) > 1e-300, D, 1e-300)
    l0 = cross(q[:, 2] - q[:, 1], p - q[:, 1]) / D
    l1 = cross(q[:, 0] - q[:, 2], p - q[:, 2]) / D
    return np.stack([l0, l1, 1.0 - l0 - l1], axis=1)


def _walk(param, face, start, target, max_steps=10000, eps=1e-9, carry=None):
    """Straight-line walks in the parameter domain from ``start`` (inside ``face``) to
    ``target``, crossing seams with the transition functions.

    Returns
    -------
    end_face : (w,) int64 (-1 where the walk failed)
    end_uv : (w,) complex128, the target in the chart of ``end_face``
    carried : (w,) complex128
        ``carry`` (points given in the start charts) carried through the same transitions.
    """
    uvc = param.uv_complex
    w = len(face)
    face = face.copy()
    p = start.astype(np.complex128).copy()
    t = target.astype(np.complex128).copy()
    cr = np.zeros(w, dtype=np.complex128) if carry is None else np.asarray(carry, np.complex128).copy()
    entered = np.full(w, -1, dtype=np.int64)
    done = np.zeros(w, dtype=bool)
    failed = np.zeros(w, dtype=bool)
    active = np.arange(w)
    rot = 1j ** np.arange(4)
    Dface = ((np.conj(uvc[:, 1] - uvc[:, 0])) * (uvc[:, 2] - uvc[:, 0])).imag
    degenerate = np.abs(Dface) <= 1e-13
    for _ in range(max_steps):
        if len(active) == 0:
            break
        # degenerate (zero-area) triangles are segments in the parameter domain: the walk sits on
        # the edge it came in by and leaves through the other edge that holds the same point
        dg = degenerate[face[active]]
        if np.any(dg):
            ad = active[dg]
            f = face[ad]
            q = uvc[f]
            best_e = np.full(len(ad), -1, dtype=np.int64)
            best_d = np.full(len(ad), np.inf)
            for le_ in range(3):
                a_ = q[:, le_]
                b_ = q[:, (le_ + 1) % 3]
                L2 = np.abs(b_ - a_) ** 2
                sp_ = ((p[ad] - a_) * np.conj(b_ - a_)).real / np.where(L2 > 0, L2, 1.0)
                dist = np.abs(p[ad] - (a_ + np.clip(sp_, 0, 1) * (b_ - a_)))
                ok_ = (L2 > 1e-24) & (entered[ad] != le_) & (param.neighbor[f, le_] >= 0)
                better = ok_ & (dist < best_d)
                best_e = np.where(better, le_, best_e)
                best_d = np.where(better, dist, best_d)
            fail = (best_e < 0) | (best_d > 1e-6)
            failed[ad[fail]] = True
            ad, f, le = ad[~fail], f[~fail], best_e[~fail]
            R = rot[param.edge_rotation[f, le]]
            tr = param.edge_translation[f, le]
            p[ad] = R * p[ad] + tr
            t[ad] = R * t[ad] + tr
            cr[ad] = R * cr[ad] + tr
            entered[ad] = param.neighbor_edge[f, le]
            face[ad] = param.neighbor[f, le]
            active = np.concatenate([active[~dg], ad])
        f = face[active]
        q = uvc[f]
        lt = _bary(q, t[active])
        inside = np.all(lt >= -eps, axis=1) & ~degenerate[f]
        done[active[inside]] = True
        act = active[~inside]
        if len(act) == 0:
            active = act
            break
        lt = lt[~inside]
        f = face[act]
        dgn = degenerate[f]
        lp = _bary(uvc[f], p[act])
        # parameter at which the segment p -> t leaves through the edge opposite corner i
        with np.errstate(divide="ignore", invalid="ignore"):
            s = lp / (lp - lt)
        s = np.where(lt < 0, np.maximum(s, 0.0), np.inf)
        ent = entered[act]
        # never leave through the edge we came in by (opposite corner (entered + 2) % 3)
        has_ent = ent >= 0
        s[has_ent, (ent[has_ent] + 2) % 3] = np.inf
        i = np.argmin(s, axis=1)
        smin = s[np.arange(len(act)), i]
        bad = ~np.isfinite(smin)
        le = (i + 1) % 3
        g = param.neighbor[f, le]
        # degenerate faces are handled at the top of the next pass
        keep = dgn
        fail = (bad | (g < 0)) & ~keep
        failed[act[fail]] = True
        go = ~fail & ~keep
        nxt_keep = act[keep]
        act, f, le, g, smin = act[go], f[go], le[go], g[go], smin[go]
        pe = p[act] + np.minimum(smin, 1.0) * (t[act] - p[act])
        R = rot[param.edge_rotation[f, le]]
        tr = param.edge_translation[f, le]
        p[act] = R * pe + tr
        t[act] = R * t[act] + tr
        cr[act] = R * cr[act] + tr
        entered[act] = param.neighbor_edge[f, le]
        face[act] = g
        active = np.concatenate([act, nxt_keep])
    failed[active] = True
    end_face = np.where(done & ~failed, face, -1)
    return end_face, t, cr


def _boundary_half_edges(Q, k):
    """The half-edges ``a -> b`` of the quads whose edge no other quad has: (ba, bb) arrays."""
    a = np.asarray(Q, dtype=np.int64).ravel()
    b = np.roll(np.asarray(Q, dtype=np.int64), -1, axis=1).ravel()
    nk = max(k, 1)
    _, inv, cnt = np.unique(np.minimum(a, b) * nk + np.maximum(a, b), return_inverse=True, return_counts=True)
    on_b = cnt[inv.ravel()] == 1
    return a[on_b], b[on_b]


def _boundary_vertices(Q, k):
    ba, bb = _boundary_half_edges(Q, k)
    out = np.zeros(k, dtype=bool)
    out[ba] = True
    out[bb] = True
    return out


def _drop_overlaps(Q, k):
    """Remove the quads that use a directed edge another quad uses too (on an edge of more
    than two quads, some direction is always doubled); their correctly paired neighbours stay.
    Returns (Q, count)."""
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    _, di, dc = np.unique(a * k + b, return_inverse=True, return_counts=True)
    bad = (dc[di] > 1).reshape(-1, 4).any(1)
    return Q[~bad], int(bad.sum())


def _fill_small_holes(Vq, Q, input_boundary, to_boundary=None):
    """Close holes of 3 to 16 boundary edges away from the input boundary.

    A hole appears where the map folds (two singularities rounded onto one grid point leave a
    unit square whose centre no triangle covers); it is one missing square, or a few. Holes
    with an odd number of edges first lose their shortest edge (its two vertices merge); even
    holes are tiled by clipping the best-shaped quad of four consecutive hole vertices until
    one quad is left. The new quads run against the orientation of the boundary half-edges, so
    they fit consistently. Vertices merged away are left unused. A vertex just inside the input
    boundary between two boundary vertices it shares quads with (a fold beside the boundary)
    cannot merge into either; it is appended to ``to_boundary`` (a list) for the caller to move
    onto the boundary.
    """
    from .metrics import face_scaled_jacobian

    if len(Q) == 0:
        return Q, 0
    k = len(Vq)
    ba, bb = _boundary_half_edges(Q, k)
    if len(ba) == 0:
        return Q, 0
    # the hole face runs b -> a for every boundary half-edge a -> b
    out_deg = np.bincount(bb, minlength=k)
    succ = np.full(k, -1, dtype=np.int64)
    succ[bb] = ba
    seen = np.zeros(k, dtype=bool)
    new = []
    remap: dict[int, int] = {}
    outs: dict[int, list[int]] = {}
    for x, y in zip(bb.tolist(), ba.tolist()):
        outs.setdefault(x, []).append(y)

    # a fold on a coarse map can leave a hole of a dozen edges (fertility at 1000 quads: 14)
    max_loop = 16

    def short_cycle(start):
        # depth-first search for a hole loop of at most max_loop vertices back to ``start``; branching
        # only happens at pinch vertices (two holes touching at a vertex)
        stack = [[start]]
        while stack:
            path = stack.pop()
            for y in outs.get(path[-1], ()):
                if y == start and len(path) >= 3:
                    return path
                if y in path or len(path) >= max_loop or input_boundary[y] or (seen[y] and out_deg[y] == 1):
                    continue
                stack.append(path + [y])
        return None

    tried = np.zeros(k, dtype=bool)  # searched, no short hole loop (may still be a notch)
    for start in np.unique(bb):
        if seen[start] or tried[start] or out_deg[start] != 1 or input_boundary[start]:
            continue
        loop = short_cycle(int(start))
        if loop is None:
            tried[start] = True
            continue
        loop = [int(w) for w in loop]
        seen[[w for w in loop if out_deg[w] == 1]] = True
        if len(loop) % 2:
            # odd holes (around a singular grid vertex) cannot be tiled by quads: collapse their
            # shortest edge that no quad spans (3 -> closed, 5 -> a 4-edge hole, ...)
            best = None
            for i in range(len(loop)):
                x, y = loop[i], loop[(i + 1) % len(loop)]
                if np.any(np.isin(Q[np.any(Q == x, axis=1)], y)) or x in remap or y in remap:
                    continue
                d = float(np.linalg.norm(Vq[x] - Vq[y]))
                if best is None or d < best[0]:
                    best = (d, i)
            if best is None:
                continue
            i = best[1]
            x, y = loop[i], loop[(i + 1) % len(loop)]
            remap[y] = x
            loop = [w for w in loop if w != y]
        group = []
        # even holes: clip the best-shaped "ear" quad (four consecutive hole vertices) until one
        # quad is left
        while len(loop) >= 6:
            ears = [[loop[(i + j) % len(loop)] for j in range(4)] for i in range(len(loop))]
            score = face_scaled_jacobian(Vq, np.array(ears))
            i = int(np.argmax(score))
            group.append(ears[i])
            drop = {ears[i][1], ears[i][2]}
            loop = [w for w in loop if w not in drop]
        if len(loop) == 4:
            group.append(loop)
        new.append(group)
    # notches: a missing square on the boundary leaves a path s -> x -> y -> e with s, e on the
    # input boundary and x, y inside; the square [s, x, y, e] closes it
    for s0 in np.unique(bb[input_boundary[bb]]):
        if out_deg[s0] != 1:
            continue
        x = succ[s0]
        if x < 0 or input_boundary[x] or seen[x] or out_deg[x] != 1:
            continue
        y = succ[x]
        if y >= 0 and input_boundary[y] and y != s0 and x not in remap:
            # one vertex inside: merge it into the nearer end that shares no quad with it
            opts = [w for w in (int(s0), int(y))
                    if w not in remap and not np.any(np.isin(Q[np.any(Q == x, axis=1)], w))]
            if opts:
                w = min(opts, key=lambda o: float(np.linalg.norm(Vq[o] - Vq[x])))
                remap[int(x)] = w
                seen[x] = True
                new.append([])
            elif to_boundary is not None:
                to_boundary.append(int(x))
                seen[x] = True
                new.append([])
            continue
        if y < 0 or input_boundary[y] or seen[y] or out_deg[y] != 1:
            continue
        e0 = succ[y]
        if e0 < 0 or not input_boundary[e0] or e0 == s0:
            continue
        seen[[x, y]] = True
        new.append([[int(s0), int(x), int(y), int(e0)]])
    if not new:
        return Q, 0
    add = np.array([q for group in new for q in group], dtype=np.int64).reshape(-1, 4)
    out = np.concatenate([Q, add])
    if remap:
        lut = np.arange(k)
        for y, x in remap.items():
            lut[y] = x
        out = lut[out]
    return out, len(new)


def _move_onto_boundary(Vq, idx, on_boundary, input_boundary, reach):
    """Move the grid vertices ``idx`` that lie within ``reach`` of the input boundary onto it
    (``on_boundary``: a :class:`_Closest` of the boundary edges) and mark them as boundary
    vertices, in place. Returns how many moved."""
    idx = np.asarray(idx, dtype=np.int64)
    if len(idx) == 0:
        return 0
    d2, C = on_boundary.squared_distance(Vq[idx])
    near = d2 <= reach**2
    Vq[idx[near]] = C[near]
    input_boundary[idx[near]] = True
    return int(near.sum())


def _boundary_detours(Q, k, input_boundary):
    """Quad-boundary vertices off the input boundary on a boundary loop of the quads that also
    runs along the input boundary: the loop is the input boundary with a detour inside (a fold
    beside the boundary dropped a few squares), not a hole of its own."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    ba, bb = _boundary_half_edges(Q, k)
    # boundary loops of the quads as connected groups of their boundary edges
    _, loop = connected_components(coo_matrix((np.ones(len(ba)), (ba, bb)), shape=(k, k)), directed=False)
    in_bnd = np.zeros(k, dtype=bool)
    in_bnd[ba] = True
    touches = np.zeros(loop.max() + 1, dtype=bool)
    touches[loop[in_bnd & input_boundary]] = True
    return np.flatnonzero(in_bnd & ~input_boundary & touches[loop])


def _remove_valence_two(Q, k, input_boundary):
    """Merge the two quads around every interior vertex of valence 2.

    Such a vertex (two +1/4 singularities rounded onto one grid point, index +1/2) has two
    corners of 180 degrees; dropping it and joining ``[v, a, b, c]`` and ``[v, c, d, a]`` into
    ``[a, b, c, d]`` keeps the mesh pure quad and consistently oriented.
    """
    Q = np.asarray(Q, dtype=np.int64).copy()
    merged = 0
    for _ in range(3):
        if len(Q) == 0:
            break
        val = np.bincount(Q.ravel(), minlength=k)
        cand = np.flatnonzero((val == 2) & ~input_boundary)
        if len(cand) == 0:
            break
        alive = np.ones(len(Q), dtype=bool)
        where = np.flatnonzero(np.isin(Q, cand).any(1))
        faces_of: dict[int, list[int]] = {}
        for f in where:
            for v in Q[f]:
                if val[v] == 2 and not input_boundary[v]:
                    faces_of.setdefault(int(v), []).append(int(f))
        add = []
        touched = set()
        for v, fs in faces_of.items():
            if len(fs) != 2 or fs[0] in touched or fs[1] in touched:
                continue
            q1 = np.roll(Q[fs[0]], -int(np.flatnonzero(Q[fs[0]] == v)[0]))
            q2 = np.roll(Q[fs[1]], -int(np.flatnonzero(Q[fs[1]] == v)[0]))
            a, b, c = q1[1], q1[2], q1[3]
            if q2[1] != c or q2[3] != a:
                continue
            d = q2[2]
            if len({int(a), int(b), int(c), int(d)}) < 4:
                continue
            touched.update(fs)
            alive[fs] = False
            add.append([a, b, c, d])
        if not add:
            break
        merged += len(add)
        Q = np.concatenate([Q[alive], np.array(add, dtype=np.int64)])
    return Q, merged


def _boundary_corners(V, bedges, angle_deg: float) -> np.ndarray:
    """Input vertices where the boundary turns by more than ``angle_deg`` degrees (and vertices
    on more than two boundary edges), (n,) bool."""
    n = len(V)
    ends = np.concatenate([bedges, bedges[:, ::-1]])  # (vertex, neighbour) both ways
    ends = ends[np.argsort(ends[:, 0], kind="stable")]
    count = np.bincount(ends[:, 0], minlength=n)
    out = count > 2
    start = np.cumsum(count) - count
    two = np.flatnonzero(count == 2)
    p, q = ends[start[two], 1], ends[start[two] + 1, 1]
    d0, d1 = V[two] - V[p], V[q] - V[two]
    c = np.einsum("ij,ij->i", d0, d1) / np.maximum(np.linalg.norm(d0, axis=1) * np.linalg.norm(d1, axis=1), 1e-300)
    out[two] = c < np.cos(np.deg2rad(angle_deg))
    return out


def extract_quads(param, snap: float = 1e-6, relax_iterations: int = 10,
                  sharp_angle: float = 60.0, polish: float = 0.98, boundary_corner: float = 30.0,
                  polish_rounds: int = 20) -> "QuadMesh":
    """Extract the quads of an integer-grid map.

    Parameters
    ----------
    param : crosslift.parameterization.Parameterization
    snap : float
        Barycentric tolerance below which a corner counts as lying on a mesh edge / vertex.
    relax_iterations : int
        Iterations of :func:`relax_quads` on the badly shaped quads (0: the grid as extracted).
        Vertices on the boundary and on sharp input edges (dihedral angle above
        ``sharp_angle`` degrees) stay where they are.
    sharp_angle : float
    polish : float
        After the relaxation, vertices of quads below this SJ move (interior ones on the
        surface, boundary ones along the boundary) where that raises the SJ sum of their quads
        without lowering their minimum below 0.5 (:func:`untangle_quads` with
        ``objective="sum"``; 0: off). Boundary vertices at corners (a turn of more than
        ``boundary_corner`` degrees) stay.
    boundary_corner : float
    polish_rounds : int
        Rounds of each of the three polish passes.

    Returns
    -------
    QuadMesh
    """
    V, F = param.V, param.F
    uvc = param.uv_complex
    topo = edge_topology(F, len(V))
    D = ((np.conj(uvc[:, 1] - uvc[:, 0])) * (uvc[:, 2] - uvc[:, 0])).imag
    pos = np.flatnonzero(np.abs(D) > 1e-13)
    # mesh vertices joined by an edge of zero parameter length (e.g. two singularities rounded
    # to the same integer point) are one grid vertex
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    elen = np.abs(np.roll(uvc, -1, axis=1) - uvc)
    zero = elen < 1e-9
    za, zb = F[zero], np.roll(F, -1, axis=1)[zero]
    _, vgroup = connected_components(coo_matrix((np.ones(len(za)), (za, zb)), shape=(len(V), len(V))),
                                     directed=False)
    # --- 1. quad centres: half-integer points in positive triangles
    q = uvc[pos]
    lo_u = np.ceil(q.real.min(1) - 0.5).astype(np.int64)
    hi_u = np.floor(q.real.max(1) - 0.5).astype(np.int64)
    lo_v = np.ceil(q.imag.min(1) - 0.5).astype(np.int64)
    hi_v = np.floor(q.imag.max(1) - 0.5).astype(np.int64)
    nu = np.maximum(hi_u - lo_u + 1, 0)
    nv = np.maximum(hi_v - lo_v + 1, 0)
    cnt = nu * nv
    tot = int(cnt.sum())
    fc = np.repeat(np.arange(len(pos)), cnt)
    off = np.arange(tot) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cu = lo_u[fc] + off // np.maximum(nv[fc], 1)
    cv = lo_v[fc] + off % np.maximum(nv[fc], 1)
    centre = (cu + 0.5) + 1j * (cv + 0.5)
    lam = _bary(q[fc], centre)
    inside = np.all(lam >= -1e-12, axis=1)
    cface = pos[fc[inside]]
    centre = centre[inside]
    nq = len(centre)
    # --- 2. walks to the four corners (counter-clockwise in the chart)
    offs = np.array([-0.5 - 0.5j, 0.5 - 0.5j, 0.5 + 0.5j, -0.5 + 0.5j])
    wf = np.repeat(cface, 4)
    ws = np.repeat(centre, 4)
    wt = ws + np.tile(offs, nq)
    end_face, end_uv, _ = _walk(param, wf, ws, wt)
    ok = end_face >= 0
    # Straight walks that run into a fold-over get two more tries along the two L-shaped
    # paths (first along u, then v, or the other way round), which often pass beside the fold.
    for first_u in (True, False):
        bad = np.flatnonzero(~ok)
        if len(bad) == 0:
            break
        mid = np.where(first_u, wt[bad].real + 1j * ws[bad].imag, ws[bad].real + 1j * wt[bad].imag)
        f1_, m1_, c1_ = _walk(param, wf[bad], ws[bad], mid, carry=wt[bad])
        good1 = f1_ >= 0
        f2_, t2_, _ = _walk(param, f1_[good1], m1_[good1], c1_[good1])
        good2 = f2_ >= 0
        idx = bad[good1][good2]
        end_face[idx] = f2_[good2]
        end_uv[idx] = t2_[good2]
        ok[idx] = True
    # --- 3. corner identities
    ef = np.where(ok, end_face, 0)
    lam = _bary(uvc[ef], end_uv)
    lam = np.clip(lam, 0.0, None)
    lam /= np.maximum(lam.sum(1, keepdims=True), 1e-300)
    small = lam < snap
    nsmall = small.sum(1)
    key = np.zeros((len(ef), 4), dtype=np.int64)
    # on a vertex
    isv = nsmall >= 2
    iv = np.argmax(lam, axis=1)
    key[isv, 0] = 0
    key[isv, 1] = vgroup[F[ef[isv], iv[isv]]]
    # on an edge: the edge opposite the vanishing coordinate, position from its lower vertex
    ise = nsmall == 1
    io = np.argmin(lam, axis=1)
    le = (io + 1) % 3
    va = F[ef, le]
    vb = F[ef, (le + 1) % 3]
    la = lam[np.arange(len(ef)), le]
    lb = lam[np.arange(len(ef)), (le + 1) % 3]
    frac_hi = np.where(va > vb, la, lb) / np.maximum(la + lb, 1e-300)
    key[ise, 0] = 1
    key[ise, 1] = topo.face_edges[ef[ise], le[ise]]
    key[ise, 2] = np.round(frac_hi[ise] * 2**24).astype(np.int64)
    isf = nsmall == 0
    key[isf, 0] = 2
    key[isf, 1] = ef[isf]
    key[isf, 2] = np.round(end_uv[isf].real).astype(np.int64)
    key[isf, 3] = np.round(end_uv[isf].imag).astype(np.int64)
    # snap the coordinates to the classified element for the position
    lam[isv] = 0.0
    lam[isv, iv[isv]] = 1.0
    lam[ise, io[ise]] = 0.0
    lam /= np.maximum(lam.sum(1, keepdims=True), 1e-300)
    P3 = np.einsum("wk,wkd->wd", lam, V[F[ef]])
    quad_ok = ok.reshape(nq, 4).all(1)
    n_failed_walks = int((~ok).sum())
    sel = np.repeat(quad_ok, 4)
    ukeys, first, inv = np.unique(key[sel], axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()
    Vq = P3[sel][first]
    vface = ef[sel][first]
    Q = inv.reshape(-1, 4).astype(np.int64)
    # --- 4. clean-up: degenerate and duplicate squares
    srt = np.sort(Q, axis=1)
    degenerate = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
    Q = Q[~degenerate]
    if len(Q):
        r = np.argmin(Q, axis=1)
        Qc = np.stack([Q[np.arange(len(Q)), (r + k) % 4] for k in range(4)], axis=1)
        Qc, idx = np.unique(Qc, axis=0, return_index=True)
        Q = Q[np.sort(idx)]
    # drop vertices no quad uses
    used = np.zeros(len(Vq), dtype=bool)
    used[Q.ravel()] = True
    remap = np.cumsum(used) - 1
    Vq = Vq[used]
    vface = vface[used]
    vkey = ukeys[used]
    Q = remap[Q] if len(Q) else np.zeros((0, 4), dtype=np.int64)
    chk = check_quad_mesh(Q, len(Vq))
    # where every grid vertex sits on the input: on its boundary, on a sharp edge
    on_bnd_v = np.zeros(len(V), dtype=bool)
    on_bnd_v[topo.edges[topo.boundary].ravel()] = True
    from .constraints import sharp_edges

    sharp = np.zeros(len(topo.edges), dtype=bool)
    sharp[sharp_edges(V, F, sharp_angle, topo)] = True
    on_sharp_v = np.zeros(len(V), dtype=bool)
    on_sharp_v[topo.edges[sharp].ravel()] = True
    is_v, is_e = vkey[:, 0] == 0, vkey[:, 0] == 1
    vid = np.where(is_v, vkey[:, 1], 0)
    eid = np.where(is_e, vkey[:, 1], 0)
    # a merged grid vertex (collapsed singularities) is keyed by one vertex of its group
    input_boundary = (is_v & on_bnd_v[vid]) | (is_e & topo.boundary[eid])
    bedges = topo.edges[topo.boundary]
    # closest points on the input boundary (one tree for every query below)
    on_boundary = _Closest(V, bedges) if len(bedges) else None
    if on_boundary is not None and len(Q):
        # also by position: a merged or snapped grid vertex may be keyed by an interior element
        cand = np.flatnonzero(_boundary_vertices(Q, len(Vq)) & ~input_boundary)
        if len(cand):
            d2, _ = on_boundary.squared_distance(Vq[cand])
            diag = float(np.linalg.norm(V.max(0) - V.min(0)))
            input_boundary[cand[d2 <= (1e-9 * diag) ** 2]] = True
    on_feature = (is_v & on_sharp_v[vid]) | (is_e & sharp[eid])
    n_overlap = 0
    if not (chk["edge_manifold"] and chk["oriented"]):
        # overlapping squares from a fold: drop the quads on doubly directed edges; the hole
        # filling below closes the gap they leave
        Q, n_overlap = _drop_overlaps(Q, len(Vq))
    # grid vertices up to two quad lengths inside the boundary that belong on it (lilium's smooth
    # field left one at 1.26 h); farther than that it is not a notch of the boundary
    reach = 2.0 * param.h

    def fill(Q_):
        # holes, and the vertices beside the boundary that belong on it
        snap_ = []
        Q_, n_ = _fill_small_holes(Vq, Q_, input_boundary, snap_ if on_boundary is not None else None)
        if snap_:
            _move_onto_boundary(Vq, snap_, on_boundary, input_boundary, reach)
        return Q_, n_

    Q, n_filled = fill(Q)
    Q, n_merged = _remove_valence_two(Q, len(Vq), input_boundary)
    for _ in range(3):
        # the hole filling and merging can meet another fold and double an edge: drop the quads
        # on doubled edges and fill again, until the mesh is manifold (or nothing changes)
        if not (n_filled or n_merged):
            break
        chk = check_quad_mesh(Q, len(Vq))
        if chk["manifold"]:
            break
        Q, dropped = _drop_overlaps(Q, len(Vq))
        Q, filled = fill(Q)
        Q, merged = _remove_valence_two(Q, len(Vq), input_boundary)
        n_overlap, n_filled, n_merged = n_overlap + dropped, n_filled + filled, n_merged + merged
        if not (dropped or filled or merged):
            break
    chk = check_quad_mesh(Q, len(Vq))
    n_split = 0
    if chk["edge_manifold"] and chk["oriented"] and not chk["vertex_manifold"]:
        Q, parent = _split_pinched_vertices(Q, len(Vq))
        n_split = len(parent) - len(Vq)
        Vq, vface, vkey = Vq[parent], vface[parent], vkey[parent]
        input_boundary, on_feature = input_boundary[parent], on_feature[parent]
    if n_merged or n_filled or n_overlap or n_split:
        used = np.zeros(len(Vq), dtype=bool)
        used[Q.ravel()] = True
        remap = np.cumsum(used) - 1
        Vq, vface, vkey = Vq[used], vface[used], vkey[used]
        input_boundary, on_feature = input_boundary[used], on_feature[used]
        Q = remap[Q]
    if n_filled or n_merged or n_split:
        chk = check_quad_mesh(Q, len(Vq))
    quad_boundary = _boundary_vertices(Q, len(Vq))
    n_snapped = 0
    if on_boundary is not None and np.any(quad_boundary & ~input_boundary):
        n_snapped = _move_onto_boundary(Vq, _boundary_detours(Q, len(Vq), input_boundary), on_boundary,
                                        input_boundary, reach)
    hole_vertices = int(np.sum(quad_boundary & ~input_boundary))
    Vraw = Vq
    if relax_iterations > 0 and len(Q):
        # feature vertices stay put, unless a quad they belong to is inverted: a folded quad is
        # worse than a feature line bent by a fraction of a quad
        from .metrics import face_scaled_jacobian

        folded = np.zeros(len(Vq), dtype=bool)
        folded[Q[face_scaled_jacobian(Vq, Q) <= 0].ravel()] = True
        fixed = quad_boundary | (on_feature & ~folded)
        on_surface = _Closest(V, F)
        Vq = relax_quads(Vq, Q, V, F, fixed=fixed, iterations=relax_iterations, closest=on_surface)
        if polish > 0:
            # raise the SJ of the quads below ``polish``: interior vertices on the surface, the
            # boundary ones along the input boundary (its corners and sharp features stay)
            slide = quad_boundary & input_boundary & ~on_feature
            if on_boundary is not None:
                corner = _boundary_corners(V, bedges, boundary_corner)
                slide &= ~((vkey[:, 0] == 0) & corner[np.where(vkey[:, 0] == 0, vkey[:, 1], 0)])
            for _ in range(3):
                if on_boundary is not None and np.any(slide):
                    Vq = untangle_quads(Vq, Q, V, bedges, fixed=~slide, threshold=polish, rounds=polish_rounds,
                                        objective="sum", gain=1e-4, closest=on_boundary)
                Vq = untangle_quads(Vq, Q, V, F, fixed=fixed, threshold=polish, rounds=polish_rounds,
                                    objective="sum", gain=1e-4, closest=on_surface)
    diag = dict(
        centres=int(nq), failed_walks=n_failed_walks, dropped_squares=int((~quad_ok).sum()),
        degenerate_squares=int(degenerate.sum()), flipped_triangles=int(np.sum(D <= 0)),
        hole_vertices=hole_vertices, dropped_overlaps=n_overlap, filled_holes=n_filled,
        merged_valence2=n_merged, split_vertices=n_split, snapped_to_boundary=n_snapped,
        relax_iterations=int(relax_iterations), **chk,
    )
    return QuadMesh(Vq=Vq, Q=np.asarray(Q, dtype=np.int64), is_pure_quad=len(Q) > 0,
                    is_manifold=bool(chk["manifold"]), diagnostics=diag, vertex_face=vface,
                    V_extracted=Vraw, has_holes=hole_vertices > 0)
