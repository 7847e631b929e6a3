"""Topology repair of an extracted quad mesh: holes and notches a fold leaves, overlapping and
valence-2 quads, pinched vertices, and grid vertices that belong on the input boundary."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from crosslift.core.topology import corner_fans
from crosslift.evaluate.quality import face_scaled_jacobian


def split_pinched_vertices(Q, k):
    """Give every fan but the first of a vertex with several fans (two cones of quads touching
    at one grid vertex, which a merge across a fold can leave) its own copy of the vertex.

    Returns (Q, parent): the new quads and, for each vertex of the result, the vertex it copies
    (``parent[:k]`` is ``arange(k)``)."""
    Q = np.asarray(Q, dtype=np.int64)
    if len(Q) == 0:
        return Q, np.arange(k)
    lab = corner_fans(Q, k)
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


def boundary_half_edges(Q, k):
    """The half-edges ``a -> b`` of the quads whose edge no other quad has: (ba, bb) arrays."""
    a = np.asarray(Q, dtype=np.int64).ravel()
    b = np.roll(np.asarray(Q, dtype=np.int64), -1, axis=1).ravel()
    nk = max(k, 1)
    _, inv, cnt = np.unique(np.minimum(a, b) * nk + np.maximum(a, b), return_inverse=True, return_counts=True)
    on_b = cnt[inv.ravel()] == 1
    return a[on_b], b[on_b]


def boundary_vertices(Q, k):
    ba, bb = boundary_half_edges(Q, k)
    out = np.zeros(k, dtype=bool)
    out[ba] = True
    out[bb] = True
    return out


def drop_overlaps(Q, k):
    """Remove the quads that use a directed edge another quad uses too (on an edge of more
    than two quads, some direction is always doubled); their correctly paired neighbours stay.
    Returns (Q, count)."""
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    _, di, dc = np.unique(a * k + b, return_inverse=True, return_counts=True)
    bad = (dc[di] > 1).reshape(-1, 4).any(1)
    return Q[~bad], int(bad.sum())


class HoleBoundary:
    """The boundary loops of a quad mesh walked as hole faces: for every boundary half-edge
    ``a -> b`` the hole runs ``b -> a``. Keeps which vertices are done (``seen``) and the
    merges decided so far (``remap``: vertex -> vertex it merges into)."""

    def __init__(self, Q, k, input_boundary):
        ba, bb = boundary_half_edges(Q, k)
        self.ba, self.bb = ba, bb
        self.input_boundary = input_boundary
        self.out_deg = np.bincount(bb, minlength=k)
        self.succ = np.full(k, -1, dtype=np.int64)
        self.succ[bb] = ba
        self.seen = np.zeros(k, dtype=bool)
        self.remap: dict[int, int] = {}
        self.outs: dict[int, list[int]] = {}
        for x, y in zip(bb.tolist(), ba.tolist()):
            self.outs.setdefault(x, []).append(y)

    def short_loop(self, start, max_loop):
        """Depth-first search for a hole loop of at most ``max_loop`` vertices back to ``start``
        that stays off the input boundary; branching only happens at pinch vertices (two holes
        touching at a vertex). Returns the loop or None."""
        stack = [[start]]
        while stack:
            path = stack.pop()
            for y in self.outs.get(path[-1], ()):
                if y == start and len(path) >= 3:
                    return path
                if (y in path or len(path) >= max_loop or self.input_boundary[y]
                        or (self.seen[y] and self.out_deg[y] == 1)):
                    continue
                stack.append(path + [y])
        return None


def shares_quad(Q, x, y):
    """Whether grid vertices ``x`` and ``y`` are corners of one quad."""
    return bool(np.any(np.isin(Q[np.any(Q == x, axis=1)], y)))


def collapse_shortest_edge(Vq, Q, loop, remap):
    """Odd holes (around a singular grid vertex) cannot be tiled by quads: merge the ends of
    their shortest edge that no quad spans (3 -> closed, 5 -> a 4-edge hole, ...), recorded in
    ``remap``. Returns the shorter loop, or None when no edge may collapse."""
    best = None
    for i in range(len(loop)):
        x, y = loop[i], loop[(i + 1) % len(loop)]
        if shares_quad(Q, x, y) or x in remap or y in remap:
            continue
        d = float(np.linalg.norm(Vq[x] - Vq[y]))
        if best is None or d < best[0]:
            best = (d, i)
    if best is None:
        return None
    i = best[1]
    x, y = loop[i], loop[(i + 1) % len(loop)]
    remap[y] = x
    return [w for w in loop if w != y]


def tile_even_hole(Vq, loop):
    """Quads closing an even hole: clip the best-shaped "ear" quad (four consecutive hole
    vertices, by scaled Jacobian) until one quad is left."""
    group = []
    while len(loop) >= 6:
        ears = [[loop[(i + j) % len(loop)] for j in range(4)] for i in range(len(loop))]
        score = face_scaled_jacobian(Vq, np.array(ears))
        i = int(np.argmax(score))
        group.append(ears[i])
        drop = {ears[i][1], ears[i][2]}
        loop = [w for w in loop if w not in drop]
    if len(loop) == 4:
        group.append(loop)
    return group


def close_inner_holes(Vq, Q, hb, max_loop):
    """Quads (one group per hole) closing the hole loops of 3 to ``max_loop`` edges away from
    the input boundary."""
    new = []
    tried = np.zeros(len(Vq), dtype=bool)  # searched, no short hole loop (may still be a notch)
    for start in np.unique(hb.bb):
        if hb.seen[start] or tried[start] or hb.out_deg[start] != 1 or hb.input_boundary[start]:
            continue
        loop = hb.short_loop(int(start), max_loop)
        if loop is None:
            tried[start] = True
            continue
        loop = [int(w) for w in loop]
        hb.seen[[w for w in loop if hb.out_deg[w] == 1]] = True
        if len(loop) % 2:
            loop = collapse_shortest_edge(Vq, Q, loop, hb.remap)
            if loop is None:
                continue
        new.append(tile_even_hole(Vq, loop))
    return new


def close_notch(Vq, Q, hb, s0, to_boundary):
    """The quads (a group, possibly empty) closing a notch that starts at input-boundary vertex
    ``s0``, or None where there is none: a missing square on the boundary leaves a path
    ``s -> x -> y -> e`` with ``s, e`` on the input boundary and ``x, y`` inside; the square
    ``[s, x, y, e]`` closes it. With one vertex ``x`` inside, it merges into the nearer end
    that shares no quad with it, or, if none may, is appended to ``to_boundary``."""
    ib, succ, out_deg, seen, remap = hb.input_boundary, hb.succ, hb.out_deg, hb.seen, hb.remap
    x = succ[s0]
    if x < 0 or ib[x] or seen[x] or out_deg[x] != 1:
        return None
    y = succ[x]
    if y >= 0 and ib[y] and y != s0 and x not in remap:
        opts = [w for w in (int(s0), int(y)) if w not in remap and not shares_quad(Q, x, w)]
        if opts:
            remap[int(x)] = min(opts, key=lambda o: float(np.linalg.norm(Vq[o] - Vq[x])))
        elif to_boundary is not None:
            to_boundary.append(int(x))
        else:
            return None
        seen[x] = True
        return []
    if y < 0 or ib[y] or seen[y] or out_deg[y] != 1:
        return None
    e0 = succ[y]
    if e0 < 0 or not ib[e0] or e0 == s0:
        return None
    seen[[x, y]] = True
    return [[int(s0), int(x), int(y), int(e0)]]


def fill_small_holes(Vq, Q, input_boundary, to_boundary=None):
    """Close holes of 3 to 16 boundary edges away from the input boundary, and one-square
    notches at it (CrossLift's own clean-up: the holes a fold leaves, which QEx, Ebke et al.
    2013, avoids in the parameter domain, closed on the quad mesh).

    A hole appears where the map folds (two singularities rounded onto one grid point leave a
    unit square whose centre no triangle covers); it is one missing square, or a few. Holes
    with an odd number of edges first lose their shortest edge (:func:`collapse_shortest_edge`);
    even holes are tiled by :func:`tile_even_hole`. The new quads run against the orientation
    of the boundary half-edges, so they fit consistently. Vertices merged away are left unused.
    A vertex just inside the input boundary between two boundary vertices it shares quads with
    (a fold beside the boundary) cannot merge into either; it is appended to ``to_boundary`` (a
    list) for the caller to move onto the boundary. Returns ``(Q, number of holes closed)``.
    """
    if len(Q) == 0:
        return Q, 0
    k = len(Vq)
    hb = HoleBoundary(Q, k, input_boundary)
    if len(hb.ba) == 0:
        return Q, 0
    # a fold on a coarse map can leave a hole of a dozen edges
    new = close_inner_holes(Vq, Q, hb, max_loop=16)
    for s0 in np.unique(hb.bb[input_boundary[hb.bb]]):
        if hb.out_deg[s0] == 1:
            group = close_notch(Vq, Q, hb, s0, to_boundary)
            if group is not None:
                new.append(group)
    if not new:
        return Q, 0
    add = np.array([q for group in new for q in group], dtype=np.int64).reshape(-1, 4)
    out = np.concatenate([Q, add])
    if hb.remap:
        lut = np.arange(k)
        for y, x in hb.remap.items():
            lut[y] = x
        out = lut[out]
    return out, len(new)


def move_onto_boundary(Vq, idx, on_boundary, input_boundary, reach):
    """Move the grid vertices ``idx`` that lie within ``reach`` of the input boundary onto it
    (``on_boundary``: a :class:`ClosestPoints` of the boundary edges) and mark them as boundary
    vertices, in place. Returns how many moved."""
    idx = np.asarray(idx, dtype=np.int64)
    if len(idx) == 0:
        return 0
    d2, C = on_boundary.squared_distance(Vq[idx])
    near = d2 <= reach**2
    Vq[idx[near]] = C[near]
    input_boundary[idx[near]] = True
    return int(near.sum())


def boundary_detours(Q, k, input_boundary):
    """Quad-boundary vertices off the input boundary on a boundary loop of the quads that also
    runs along the input boundary: the loop is the input boundary with a detour inside (a fold
    beside the boundary dropped a few squares), not a hole of its own."""
    ba, bb = boundary_half_edges(Q, k)
    # boundary loops of the quads as connected groups of their boundary edges
    _, loop = connected_components(coo_matrix((np.ones(len(ba)), (ba, bb)), shape=(k, k)), directed=False)
    in_bnd = np.zeros(k, dtype=bool)
    in_bnd[ba] = True
    touches = np.zeros(loop.max() + 1, dtype=bool)
    touches[loop[in_bnd & input_boundary]] = True
    return np.flatnonzero(in_bnd & ~input_boundary & touches[loop])


def remove_valence_two(Q, k, input_boundary):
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


def boundary_corners(V, bedges, angle_deg: float) -> np.ndarray:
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
