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
   (:func:`untangle_quads`), polish the quads below SJ 0.98, optimize every vertex's corner
   angles (:func:`square_quads`), and check the result for manifoldness, orientation and holes.

The walk is vectorised over all corners at once (one numpy pass per triangle crossed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from crosslift.core.topology import edge_topology
from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.field.constraints import sharp_edges
from crosslift.progress import Deadline
from crosslift.quad.quadmesh import QuadMesh, check_quad_mesh
from crosslift.quad.relax import ClosestPoints, relax_quads, square_quads, untangle_quads
from crosslift.quad.repair import (
    boundary_corners,
    boundary_detours,
    boundary_vertices,
    drop_overlaps,
    fill_small_holes,
    move_onto_boundary,
    remove_valence_two,
    split_pinched_vertices,
)

if TYPE_CHECKING:
    from crosslift.quad.seamless import Parameterization


def barycentric(q, p):
    """Barycentric coordinates of points ``p`` (w,) in triangles ``q`` (w, 3) complex."""
    def cross(x, y):
        return (np.conj(x) * y).imag

    D = cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0])
    D = np.where(np.abs(D) > 1e-300, D, 1e-300)
    l0 = cross(q[:, 2] - q[:, 1], p - q[:, 1]) / D
    l1 = cross(q[:, 0] - q[:, 2], p - q[:, 2]) / D
    return np.stack([l0, l1, 1.0 - l0 - l1], axis=1)


_ROT = 1j ** np.arange(4)


class _Walks:
    """State of a batch of straight-line walks in the parameter domain."""

    def __init__(self, param, face, start, target, carry):
        self.param = param
        self.uvc = param.uv_complex
        w = len(face)
        self.face = face.copy()
        self.p = start.astype(np.complex128).copy()
        self.t = target.astype(np.complex128).copy()
        self.cr = np.zeros(w, dtype=np.complex128) if carry is None else np.asarray(carry, np.complex128).copy()
        self.entered = np.full(w, -1, dtype=np.int64)
        self.done = np.zeros(w, dtype=bool)
        self.failed = np.zeros(w, dtype=bool)
        uvc = self.uvc
        Dface = ((np.conj(uvc[:, 1] - uvc[:, 0])) * (uvc[:, 2] - uvc[:, 0])).imag
        self.degenerate = np.abs(Dface) <= 1e-13

    def cross(self, idx, f, le, pe):
        """Move walks ``idx`` at points ``pe`` of face ``f`` across its edge ``le`` into the
        neighbour, applying the transition ``uv_g = i^k uv_f + t`` to every carried point."""
        R = _ROT[self.param.edge_rotation[f, le]]
        tr = self.param.edge_translation[f, le]
        self.p[idx] = R * pe + tr
        self.t[idx] = R * self.t[idx] + tr
        self.cr[idx] = R * self.cr[idx] + tr
        self.entered[idx] = self.param.neighbor_edge[f, le]
        self.face[idx] = self.param.neighbor[f, le]

    def leave_degenerate(self, ad):
        """Walks ``ad`` in degenerate (zero-area) triangles, which are segments in the parameter
        domain: the walk sits on the edge it came in by and leaves through the other edge that
        holds the same point. Returns the walks that went on."""
        f = self.face[ad]
        q = self.uvc[f]
        p = self.p[ad]
        best_e = np.full(len(ad), -1, dtype=np.int64)
        best_d = np.full(len(ad), np.inf)
        for le_ in range(3):
            a_ = q[:, le_]
            b_ = q[:, (le_ + 1) % 3]
            L2 = np.abs(b_ - a_) ** 2
            sp_ = ((p - a_) * np.conj(b_ - a_)).real / np.where(L2 > 0, L2, 1.0)
            dist = np.abs(p - (a_ + np.clip(sp_, 0, 1) * (b_ - a_)))
            ok_ = (L2 > 1e-24) & (self.entered[ad] != le_) & (self.param.neighbor[f, le_] >= 0)
            better = ok_ & (dist < best_d)
            best_e = np.where(better, le_, best_e)
            best_d = np.where(better, dist, best_d)
        fail = (best_e < 0) | (best_d > 1e-6)
        self.failed[ad[fail]] = True
        ad, f, le = ad[~fail], f[~fail], best_e[~fail]
        self.cross(ad, f, le, self.p[ad])
        return ad

    def step(self, active, eps):
        """One triangle crossed by every walk in ``active``; returns the walks still going."""
        f = self.face[active]
        lt = barycentric(self.uvc[f], self.t[active])
        inside = np.all(lt >= -eps, axis=1) & ~self.degenerate[f]
        self.done[active[inside]] = True
        act = active[~inside]
        if len(act) == 0:
            return act
        lt = lt[~inside]
        f = self.face[act]
        keep = self.degenerate[f]  # handled at the top of the next pass
        lp = barycentric(self.uvc[f], self.p[act])
        # parameter at which the segment p -> t leaves through the edge opposite corner i
        with np.errstate(divide="ignore", invalid="ignore"):
            s = lp / (lp - lt)
        s = np.where(lt < 0, np.maximum(s, 0.0), np.inf)
        ent = self.entered[act]
        # never leave through the edge we came in by (opposite corner (entered + 2) % 3)
        has_ent = ent >= 0
        s[has_ent, (ent[has_ent] + 2) % 3] = np.inf
        i = np.argmin(s, axis=1)
        smin = s[np.arange(len(act)), i]
        le = (i + 1) % 3
        g = self.param.neighbor[f, le]
        fail = (~np.isfinite(smin) | (g < 0)) & ~keep
        self.failed[act[fail]] = True
        go = ~fail & ~keep
        nxt_keep = act[keep]
        act, f, le, smin = act[go], f[go], le[go], smin[go]
        self.cross(act, f, le, self.p[act] + np.minimum(smin, 1.0) * (self.t[act] - self.p[act]))
        return np.concatenate([act, nxt_keep])


#: the walks still going after this many triangles, when at most :data:`CYCLE_WALKS` are left,
#: are watched for a state they had before (:func:`_drop_cycles`); a successful walk crosses
#: at most 14 triangles on the benchmark meshes, and a walk caught in a fold cycles with a
#: period of a few steps until ``max_steps`` (10000 numpy passes for one walk, 2 s of the cow's
#: 2000 quads before)
CYCLE_AFTER = 32
CYCLE_WALKS = 16


def _drop_cycles(st: _Walks, active: np.ndarray, k: int, max_steps: int, seen: dict) -> np.ndarray:
    """The walks of ``active`` that do not repeat a state (face, edge entered by, point, target,
    carried point) they had after an earlier step; ``seen`` keeps, per walk, its states since it
    was first watched. A walk's step depends on its own state alone, so a repeated state repeats
    forever: such a walk would run until the last of the ``max_steps`` steps and fail there. It
    fails now, left in the state it would have had after that last step (the cycle's phase), so
    that the walk's results are the same bit for bit."""
    keep = np.ones(len(active), dtype=bool)
    for j, w in enumerate(active.tolist()):
        # bit patterns, so that -0.0 and 0.0 (or two NaNs) are told apart as the arithmetic would
        state = (int(st.face[w]), int(st.entered[w]), st.p[w].tobytes(), st.t[w].tobytes(), st.cr[w].tobytes())
        first, states = seen.setdefault(w, ({}, []))
        if state in first:
            a = first[state]
            last = max_steps - 1  # the last step the loop of walk() would make
            start = k - len(states)  # the step after which states[0] was recorded
            face_, entered_, p_, t_, cr_ = states[a + (last - a) % (k - a) - start]
            st.face[w], st.entered[w] = face_, entered_
            st.p[w], st.t[w], st.cr[w] = (np.frombuffer(b, dtype=np.complex128)[0] for b in (p_, t_, cr_))
            st.failed[w] = True
            keep[j] = False
            continue
        states.append(state)
        first[state] = k
    return active[keep]


def walk(param, face, start, target, max_steps=10000, eps=1e-9, carry=None, deadline=None):
    """Straight-line walks in the parameter domain from ``start`` (inside ``face``) to
    ``target``, crossing seams with the transition functions (the iso-line tracing of QEx,
    Ebke et al. 2013), vectorised over all walks: one numpy pass per triangle crossed.

    Returns
    -------
    end_face : (w,) int64 (-1 where the walk failed)
    end_uv : (w,) complex128, the target in the chart of ``end_face``
    carried : (w,) complex128
        ``carry`` (points given in the start charts) carried through the same transitions.
    """
    st = _Walks(param, face, start, target, carry)
    active = np.arange(len(face))
    seen: dict = {}
    for k in range(max_steps):
        if len(active) == 0:
            break
        if deadline is not None and k % 32 == 0:
            deadline.check("corner walks")
        dg = st.degenerate[st.face[active]]
        if np.any(dg):
            active = np.concatenate([active[~dg], st.leave_degenerate(active[dg])])
        active = st.step(active, eps)
        if len(active) == 0:
            break
        if k >= CYCLE_AFTER and len(active) <= CYCLE_WALKS:
            active = _drop_cycles(st, active, k, max_steps, seen)
    st.failed[active] = True
    end_face = np.where(st.done & ~st.failed, st.face, -1)
    return end_face, st.t, st.cr


def zero_length_groups(F, uvc, n):
    """(n,) int64 group of every mesh vertex: vertices joined by an edge of zero parameter
    length (e.g. two singularities rounded to the same integer point) are one grid vertex
    (QEx, Ebke et al. 2013, treats such degenerate triangles too)."""
    elen = np.abs(np.roll(uvc, -1, axis=1) - uvc)
    zero = elen < 1e-9
    za, zb = F[zero], np.roll(F, -1, axis=1)[zero]
    _, vgroup = connected_components(coo_matrix((np.ones(len(za)), (za, zb)), shape=(n, n)), directed=False)
    return vgroup


def quad_centres(uvc, pos):
    """Quad centres: the half-integer points ``(i + 1/2, j + 1/2)`` inside the positively
    oriented triangles ``pos`` (QEx, Ebke et al. 2013: every unit square of the grid
    has its centre in exactly one triangle of a fold-free map). Returns ``(face, centre)``."""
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
    lam = barycentric(q[fc], centre)
    inside = np.all(lam >= -1e-12, axis=1)
    return pos[fc[inside]], centre[inside]


CORNER_OFFSETS = np.array([-0.5 - 0.5j, 0.5 - 0.5j, 0.5 + 0.5j, -0.5 + 0.5j])


def walk_to_corners(param, cface, centre, deadline=None):
    """Corner walk: from every centre along the four half-diagonals to the square's corners
    (counter-clockwise in the chart; QEx, Ebke et al. 2013). Straight walks that run
    into a fold-over get two more tries along the two L-shaped paths (first along u, then v,
    or the other way round), which often pass beside the fold.

    Returns ``(end_face, end_uv, ok)`` for the ``4 len(centre)`` corners.
    """
    nq = len(centre)
    wf = np.repeat(cface, 4)
    ws = np.repeat(centre, 4)
    wt = ws + np.tile(CORNER_OFFSETS, nq)
    end_face, end_uv, _ = walk(param, wf, ws, wt, deadline=deadline)
    ok = end_face >= 0
    for first_u in (True, False):
        bad = np.flatnonzero(~ok)
        if len(bad) == 0:
            break
        mid = np.where(first_u, wt[bad].real + 1j * ws[bad].imag, ws[bad].real + 1j * wt[bad].imag)
        f1_, m1_, c1_ = walk(param, wf[bad], ws[bad], mid, carry=wt[bad], deadline=deadline)
        good1 = f1_ >= 0
        f2_, t2_, _ = walk(param, f1_[good1], m1_[good1], c1_[good1], deadline=deadline)
        good2 = f2_ >= 0
        idx = bad[good1][good2]
        end_face[idx] = f2_[good2]
        end_uv[idx] = t2_[good2]
        ok[idx] = True
    return end_face, end_uv, ok


def corner_keys(uvc, F, face_edges, vgroup, end_face, end_uv, ok, snap):
    """Identify every corner by the mesh element that holds it, so that corners found from
    different charts merge exactly (QEx, Ebke et al. 2013: grid vertices on mesh
    vertices, edges and faces).

    Keys (w, 4) int64: ``(0, grid vertex group)`` on a vertex, ``(1, edge, position along it
    from its lower vertex in units of 2**-24)`` on an edge, ``(2, face, u, v)`` inside a
    triangle (barycentric coordinates below ``snap`` count as 0). Returns ``(key, lam, face)``:
    the keys, the barycentric coordinates snapped to the element and the face they refer to.
    """
    ef = np.where(ok, end_face, 0)
    lam = barycentric(uvc[ef], end_uv)
    lam = np.clip(lam, 0.0, None)
    lam /= np.maximum(lam.sum(1, keepdims=True), 1e-300)
    small = lam < snap
    nsmall = small.sum(1)
    key = np.zeros((len(ef), 4), dtype=np.int64)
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
    key[ise, 1] = face_edges[ef[ise], le[ise]]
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
    return key, lam, ef


def merge_corners(key, P3, ef, ok):
    """Quads of the corners whose four walks arrived, with corners of equal key merged into one
    grid vertex (the vertex identification of QEx, Ebke et al. 2013). Returns
    ``(Vq, vface, vkey, Q, quad_ok)``."""
    quad_ok = ok.reshape(-1, 4).all(1)
    sel = np.repeat(quad_ok, 4)
    ukeys, first, inv = np.unique(key[sel], axis=0, return_index=True, return_inverse=True)
    Q = inv.ravel().reshape(-1, 4).astype(np.int64)
    return P3[sel][first], ef[sel][first], ukeys, Q, quad_ok


def drop_degenerate_squares(Q):
    """Remove quads with a repeated vertex and duplicated quads (the same square found from two
    charts, in any rotation). Returns ``(Q, n_degenerate)``."""
    srt = np.sort(Q, axis=1)
    degenerate = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
    Q = Q[~degenerate]
    if len(Q):
        r = np.argmin(Q, axis=1)
        Qc = np.stack([Q[np.arange(len(Q)), (r + k) % 4] for k in range(4)], axis=1)
        _, idx = np.unique(Qc, axis=0, return_index=True)
        Q = Q[np.sort(idx)]
    return Q, int(degenerate.sum())


def compact(Q, k, *per_vertex):
    """Drop the grid vertices no quad uses: ``(Q, arrays...)`` renumbered / filtered."""
    used = np.zeros(k, dtype=bool)
    used[Q.ravel()] = True
    remap = np.cumsum(used) - 1
    Q = remap[Q] if len(Q) else np.zeros((0, 4), dtype=np.int64)
    return (Q, *(a[used] for a in per_vertex))


@dataclass
class GridRoles:
    """Where the grid vertices sit on the input surface.

    Attributes
    ----------
    input_boundary : (k,) bool
        On the input boundary (by key, or within 1e-9 diagonals of it).
    on_feature : (k,) bool
        On a sharp input edge.
    bedges : (b, 2) int64
        The input's boundary edges.
    on_boundary : ClosestPoints or None
        Closest points on the input boundary (None without a boundary).
    on_held : (k,) bool
        On a feature edge the map held on an iso-line (part of ``on_feature``).
    """

    input_boundary: np.ndarray
    on_feature: np.ndarray
    bedges: np.ndarray
    on_boundary: ClosestPoints | None
    on_held: np.ndarray


def grid_roles(V, F, topo, Vq, Q, vkey, sharp_angle, feature_edges=None):
    """Classify the grid vertices: on the input boundary, on a sharp edge (dihedral angle above
    ``sharp_angle`` degrees, or one of ``feature_edges``, edge indices the map held on iso-lines).
    Returns :class:`GridRoles`."""
    on_bnd_v = np.zeros(len(V), dtype=bool)
    on_bnd_v[topo.edges[topo.boundary].ravel()] = True
    sharp = np.zeros(len(topo.edges), dtype=bool)
    sharp[sharp_edges(V, F, sharp_angle, topo)] = True
    if feature_edges is not None:
        sharp[np.asarray(feature_edges, dtype=np.int64)] = True
    held = np.zeros(len(topo.edges), dtype=bool)
    if feature_edges is not None:
        held[np.asarray(feature_edges, dtype=np.int64)] = True
    on_sharp_v = np.zeros(len(V), dtype=bool)
    on_sharp_v[topo.edges[sharp].ravel()] = True
    on_held_v = np.zeros(len(V), dtype=bool)
    on_held_v[topo.edges[held].ravel()] = True
    is_v, is_e = vkey[:, 0] == 0, vkey[:, 0] == 1
    vid = np.where(is_v, vkey[:, 1], 0)
    eid = np.where(is_e, vkey[:, 1], 0)
    # a merged grid vertex (collapsed singularities) is keyed by one vertex of its group
    input_boundary = (is_v & on_bnd_v[vid]) | (is_e & topo.boundary[eid])
    bedges = topo.edges[topo.boundary]
    # closest points on the input boundary (one tree for every query of the extraction)
    on_boundary = ClosestPoints(V, bedges) if len(bedges) else None
    if on_boundary is not None and len(Q):
        # also by position: a merged or snapped grid vertex may be keyed by an interior element
        cand = np.flatnonzero(boundary_vertices(Q, len(Vq)) & ~input_boundary)
        if len(cand):
            d2, _ = on_boundary.squared_distance(Vq[cand])
            diag = float(np.linalg.norm(V.max(0) - V.min(0)))
            input_boundary[cand[d2 <= (1e-9 * diag) ** 2]] = True
    on_feature = (is_v & on_sharp_v[vid]) | (is_e & sharp[eid])
    on_held = (is_v & on_held_v[vid]) | (is_e & held[eid])
    return GridRoles(input_boundary, on_feature, bedges, on_boundary, on_held)


def close_folds(Vq, Q, roles, reach, counts):
    """Topology repair of the folds (CrossLift's own clean-up; QEx, Ebke et al. 2013, handles
    the same fold-overs in the parameter domain): drop overlapping squares, close the small
    holes, merge the quads around valence-2 vertices, and repeat where that meets another fold
    and doubles an edge (until the mesh is manifold or nothing changes). ``Vq`` and ``roles.input_boundary``
    change in place (vertices snapped onto the boundary); ``counts`` collects the numbers."""
    k = len(Vq)

    def fill(Q_):
        # holes, and the vertices beside the boundary that belong on it
        snap_ = []
        Q_, n_ = fill_small_holes(Vq, Q_, roles.input_boundary, snap_ if roles.on_boundary is not None else None)
        if snap_:
            move_onto_boundary(Vq, snap_, roles.on_boundary, roles.input_boundary, reach)
        return Q_, n_

    chk = check_quad_mesh(Q, k)
    n_overlap = 0
    if not (chk["edge_manifold"] and chk["oriented"]):
        # overlapping squares from a fold: drop the quads on doubly directed edges; the hole
        # filling below closes the gap they leave
        Q, n_overlap = drop_overlaps(Q, k)
    Q, n_filled = fill(Q)
    Q, n_merged = remove_valence_two(Q, k, roles.input_boundary)
    for _ in range(3):
        if not (n_filled or n_merged) or check_quad_mesh(Q, k)["manifold"]:
            break
        Q, dropped = drop_overlaps(Q, k)
        Q, filled = fill(Q)
        Q, merged = remove_valence_two(Q, k, roles.input_boundary)
        n_overlap, n_filled, n_merged = n_overlap + dropped, n_filled + filled, n_merged + merged
        if not (dropped or filled or merged):
            break
    counts.update(dropped_overlaps=n_overlap, filled_holes=n_filled, merged_valence2=n_merged)
    return Q


def split_pinches(Vq, Q, vface, vkey, roles, counts):
    """Give each fan of a pinched grid vertex its own copy (on an otherwise edge-manifold,
    oriented mesh), so that the result is vertex-manifold (CrossLift's own clean-up); ``roles``
    follow the copies. Returns ``(Vq, Q, vface, vkey)``."""
    chk = check_quad_mesh(Q, len(Vq))
    n_split = 0
    if chk["edge_manifold"] and chk["oriented"] and not chk["vertex_manifold"]:
        Q, parent = split_pinched_vertices(Q, len(Vq))
        n_split = len(parent) - len(Vq)
        Vq, vface, vkey = Vq[parent], vface[parent], vkey[parent]
        roles.input_boundary, roles.on_feature = roles.input_boundary[parent], roles.on_feature[parent]
        roles.on_held = roles.on_held[parent]
    counts["split_vertices"] = n_split
    return Vq, Q, vface, vkey


def repair_topology(Vq, Q, vface, vkey, roles, reach):
    """Topology repair after the walks: folds closed (:func:`close_folds`), pinches split
    (:func:`split_pinches`), unused vertices dropped, and the grid vertices of a boundary
    detour moved onto the input boundary. Returns ``(Vq, Q, vface, vkey, counts)``."""
    counts: dict = {}
    Q = close_folds(Vq, Q, roles, reach, counts)
    Vq, Q, vface, vkey = split_pinches(Vq, Q, vface, vkey, roles, counts)
    if any(counts.values()):
        Q, Vq, vface, vkey, roles.input_boundary, roles.on_feature, roles.on_held = compact(
            Q, len(Vq), Vq, vface, vkey, roles.input_boundary, roles.on_feature, roles.on_held)
    quad_boundary = boundary_vertices(Q, len(Vq))
    n_snapped = 0
    if roles.on_boundary is not None and np.any(quad_boundary & ~roles.input_boundary):
        n_snapped = move_onto_boundary(Vq, boundary_detours(Q, len(Vq), roles.input_boundary),
                                       roles.on_boundary, roles.input_boundary, reach)
    counts["snapped_to_boundary"] = n_snapped
    return Vq, Q, vface, vkey, counts


# Squaring alone evens the quad sizes out: under a density asked for, each quad's area stays
# within this share of the map's, which keeps most of the size contrast the map made and most of
# the squaring's gain in SJ (benchmarks/README.md, "Adaptive size and painted density"). A
# parameter of extract_quads.
KEEP_AREAS = 0.03

# sweeps of the corner-angle step at most (quad.relax.square_quads stops earlier once no move
# gains): fewer leave it short of where it settles on meshes whose quads cross creases (suzanne's
# faceted head), and over the shared meshes the further sweeps raise the mean SJ and lower none
# (benchmarks/README.md, "Squaring sweeps"). Above SQUARE_LARGE_QUADS quads fewer: there the quads
# are finer than the shape's features, the further sweeps gain little for their time, and large
# inputs have a time target against QuadriFlow
SQUARE_SWEEPS = 30
SQUARE_SWEEPS_LARGE = 10
SQUARE_LARGE_QUADS = 15000


def default_square_sweeps(n_quads: int) -> int:
    """The corner-angle step's sweeps for a mesh of ``n_quads`` quads (see SQUARE_SWEEPS)."""
    return SQUARE_SWEEPS if n_quads <= SQUARE_LARGE_QUADS else SQUARE_SWEEPS_LARGE


def density_keep_areas(param, keep_areas):
    """``keep_areas`` where the map ``param`` has a non-uniform density, else None."""
    rng = param.diagnostics.get("density_range")
    if keep_areas is None or rng is None or rng[1] <= rng[0] * (1.0 + 1e-9):
        return None
    return keep_areas


def improve_quads(Vq, Q, V, F, vkey, roles, relax_iterations, polish, boundary_corner, polish_rounds,
                  deadline=None, square_sweeps=SQUARE_SWEEPS, keep_areas=None):
    """Improvement steps (CrossLift Sec. 4.1 after extraction; not part of QEx): tangential
    relaxation of the badly shaped quads (:func:`relax_quads`),
    then the polish of the quads below SJ ``polish`` (:func:`untangle_quads` with
    ``objective="sum"``): interior vertices on the surface, boundary ones along the input
    boundary (its corners and sharp features stay); last, ``square_sweeps`` sweeps of the
    corner-angle optimization of every vertex (:func:`square_quads`; the same boundary
    vertices slide, and of the feature vertices only those on edges the map held stay; with
    ``keep_areas``, no quad's area changes there by more than that share). Returns the new ``Vq``."""
    quad_boundary = boundary_vertices(Q, len(Vq))
    # feature vertices stay put, unless a quad they belong to is inverted: a folded quad is
    # worse than a feature line bent by a fraction of a quad
    folded = np.zeros(len(Vq), dtype=bool)
    folded[Q[face_scaled_jacobian(Vq, Q) <= 0].ravel()] = True
    fixed = quad_boundary | (roles.on_feature & ~folded)
    on_surface = ClosestPoints(V, F)
    Vq = relax_quads(Vq, Q, V, F, fixed=fixed, iterations=relax_iterations, closest=on_surface,
                     deadline=deadline)
    slide = quad_boundary & roles.input_boundary & ~roles.on_feature
    if roles.on_boundary is not None:
        corner = boundary_corners(V, roles.bedges, boundary_corner)
        slide &= ~((vkey[:, 0] == 0) & corner[np.where(vkey[:, 0] == 0, vkey[:, 1], 0)])
    for _ in range(3 if polish > 0 else 0):
        if roles.on_boundary is not None and np.any(slide):
            Vq = untangle_quads(Vq, Q, V, roles.bedges, fixed=~slide, threshold=polish, rounds=polish_rounds,
                                objective="sum", gain=1e-4, closest=roles.on_boundary, deadline=deadline)
        Vq = untangle_quads(Vq, Q, V, F, fixed=fixed, threshold=polish, rounds=polish_rounds,
                            objective="sum", gain=1e-4, closest=on_surface, deadline=deadline)
    if square_sweeps > 0:
        # a vertex that merely landed on a sharp edge the map does not follow may leave it: the
        # quads cross that crease anyway, and the SJ (with its non-planarity) decides
        Vq = square_quads(Vq, Q, V, F, fixed=roles.on_held | (quad_boundary & ~slide), slide=slide,
                          sweeps=square_sweeps, closest=on_surface, on_boundary=roles.on_boundary,
                          deadline=deadline, keep_areas=keep_areas)
    return Vq


def extract_quads(param: Parameterization, snap: float = 1e-6, relax_iterations: int = 10,
                  sharp_angle: float = 60.0, polish: float = 0.98, boundary_corner: float = 30.0,
                  polish_rounds: int = 20, square_sweeps: int | None = None, deadline: Deadline | None = None,
                  keep_areas: float = KEEP_AREAS, defer_improvement: bool = False) -> QuadMesh:
    """Extract the quads of an integer-grid map.

    Parameters
    ----------
    param : crosslift.quad.seamless.Parameterization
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
    square_sweeps : int, optional
        Sweeps of the corner-angle optimization after the polish (:func:`square_quads`: every
        vertex climbs the SJ of its own quads on the surface, boundary ones along the boundary,
        no quad falls below ``min(its vertex's worst quad, 0.9)``; 0: off; None: 30, or 10 above
        15000 quads, :func:`default_square_sweeps`).
    keep_areas : float
        Where the map has a density asked for (``parameterize(density=)``, not uniform), the
        corner-angle step changes no quad's area by more than this share, so that the sizes stay
        those of the density (:func:`square_quads`); uniform quads are not bound.
    deadline : crosslift.progress.Deadline, optional
        The quad stage's time limit, checked between the steps and inside the walk, repair and
        relaxation loops (a :class:`crosslift.errors.TimeLimitError` past it).
    defer_improvement : bool
        Return the quads as extracted and repaired, with ``finish`` (a callable) set: it makes
        the improvement steps on this QuadMesh in place (its ``Vq``) and returns it, the very
        QuadMesh this function returns without the flag. The improvement moves vertices only
        (the faces, the count and the topology checks are those of the extraction), so the count
        calibration finishes only the try it keeps (:func:`crosslift.quad.count.calibrate_count`):
        the improvement is about half of an extraction.

    Returns
    -------
    QuadMesh
    """
    def check(step):
        if deadline is not None:
            deadline.check(step)

    V, F = param.V, param.F
    uvc = param.uv_complex
    topo = edge_topology(F, len(V))
    D = ((np.conj(uvc[:, 1] - uvc[:, 0])) * (uvc[:, 2] - uvc[:, 0])).imag
    vgroup = zero_length_groups(F, uvc, len(V))
    cface, centre = quad_centres(uvc, np.flatnonzero(np.abs(D) > 1e-13))
    check("quad centres")
    end_face, end_uv, ok = walk_to_corners(param, cface, centre, deadline)
    check("corner walks")
    key, lam, ef = corner_keys(uvc, F, topo.face_edges, vgroup, end_face, end_uv, ok, snap)
    P3 = np.einsum("wk,wkd->wd", lam, V[F[ef]])
    Vq, vface, vkey, Q, quad_ok = merge_corners(key, P3, ef, ok)
    Q, n_degenerate = drop_degenerate_squares(Q)
    Q, Vq, vface, vkey = compact(Q, len(Vq), Vq, vface, vkey)
    roles = grid_roles(V, F, topo, Vq, Q, vkey, sharp_angle, getattr(param, "feature_edges", None))
    # grid vertices up to two quad lengths inside the boundary that belong on it (lilium's smooth
    # field left one at 1.26 h); farther than that it is not a notch of the boundary
    check("corner keys and merge")
    Vq, Q, vface, vkey, counts = repair_topology(Vq, Q, vface, vkey, roles, reach=2.0 * param.h)
    check("topology repair")
    chk = check_quad_mesh(Q, len(Vq))
    hole_vertices = int(np.sum(boundary_vertices(Q, len(Vq)) & ~roles.input_boundary))
    Vraw = Vq
    if square_sweeps is None:
        square_sweeps = default_square_sweeps(len(Q))

    q = _quad_mesh(Vraw, Q, vface, Vraw, centre, ok, quad_ok, n_degenerate, D, hole_vertices, counts,
                   relax_iterations, square_sweeps, chk)

    def finish() -> QuadMesh:
        # in place: the diagnostics and checks are those of the extraction; only Vq moves
        if relax_iterations > 0 and len(Q):
            q.Vq = improve_quads(Vraw, Q, V, F, vkey, roles, relax_iterations, polish, boundary_corner, polish_rounds,
                                 deadline, square_sweeps, keep_areas=density_keep_areas(param, keep_areas))
        check("relaxation")
        q.finish = None
        return q

    if not defer_improvement:
        return finish()
    q.finish = finish
    return q


def _quad_mesh(Vq, Q, vface, Vraw, centre, ok, quad_ok, n_degenerate, D, hole_vertices, counts, relax_iterations,
               square_sweeps, chk) -> QuadMesh:
    """The QuadMesh of :func:`extract_quads` with its diagnostics."""
    diag = dict(
        centres=int(len(centre)), failed_walks=int((~ok).sum()), dropped_squares=int((~quad_ok).sum()),
        degenerate_squares=n_degenerate, flipped_triangles=int(np.sum(D <= 0)), hole_vertices=hole_vertices,
        dropped_overlaps=counts["dropped_overlaps"], filled_holes=counts["filled_holes"],
        merged_valence2=counts["merged_valence2"], split_vertices=counts["split_vertices"],
        snapped_to_boundary=counts["snapped_to_boundary"], relax_iterations=int(relax_iterations),
        square_sweeps=int(square_sweeps) if relax_iterations > 0 else 0, **chk,
    )
    return QuadMesh(Vq=Vq, Q=np.asarray(Q, dtype=np.int64), is_pure_quad=len(Q) > 0,
                    is_manifold=bool(chk["manifold"]), diagnostics=diag, vertex_face=vface,
                    V_extracted=Vraw, has_holes=hole_vertices > 0)
