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

import numpy as np

from crosslift.core.topology import edge_topology
from crosslift.quad.quadmesh import QuadMesh, check_quad_mesh
from crosslift.quad.relax import ClosestPoints, relax_quads, untangle_quads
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
    from crosslift.field.constraints import sharp_edges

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
    on_boundary = ClosestPoints(V, bedges) if len(bedges) else None
    if on_boundary is not None and len(Q):
        # also by position: a merged or snapped grid vertex may be keyed by an interior element
        cand = np.flatnonzero(boundary_vertices(Q, len(Vq)) & ~input_boundary)
        if len(cand):
            d2, _ = on_boundary.squared_distance(Vq[cand])
            diag = float(np.linalg.norm(V.max(0) - V.min(0)))
            input_boundary[cand[d2 <= (1e-9 * diag) ** 2]] = True
    on_feature = (is_v & on_sharp_v[vid]) | (is_e & sharp[eid])
    n_overlap = 0
    if not (chk["edge_manifold"] and chk["oriented"]):
        # overlapping squares from a fold: drop the quads on doubly directed edges; the hole
        # filling below closes the gap they leave
        Q, n_overlap = drop_overlaps(Q, len(Vq))
    # grid vertices up to two quad lengths inside the boundary that belong on it (lilium's smooth
    # field left one at 1.26 h); farther than that it is not a notch of the boundary
    reach = 2.0 * param.h

    def fill(Q_):
        # holes, and the vertices beside the boundary that belong on it
        snap_ = []
        Q_, n_ = fill_small_holes(Vq, Q_, input_boundary, snap_ if on_boundary is not None else None)
        if snap_:
            move_onto_boundary(Vq, snap_, on_boundary, input_boundary, reach)
        return Q_, n_

    Q, n_filled = fill(Q)
    Q, n_merged = remove_valence_two(Q, len(Vq), input_boundary)
    for _ in range(3):
        # the hole filling and merging can meet another fold and double an edge: drop the quads
        # on doubled edges and fill again, until the mesh is manifold (or nothing changes)
        if not (n_filled or n_merged):
            break
        chk = check_quad_mesh(Q, len(Vq))
        if chk["manifold"]:
            break
        Q, dropped = drop_overlaps(Q, len(Vq))
        Q, filled = fill(Q)
        Q, merged = remove_valence_two(Q, len(Vq), input_boundary)
        n_overlap, n_filled, n_merged = n_overlap + dropped, n_filled + filled, n_merged + merged
        if not (dropped or filled or merged):
            break
    chk = check_quad_mesh(Q, len(Vq))
    n_split = 0
    if chk["edge_manifold"] and chk["oriented"] and not chk["vertex_manifold"]:
        Q, parent = split_pinched_vertices(Q, len(Vq))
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
    quad_boundary = boundary_vertices(Q, len(Vq))
    n_snapped = 0
    if on_boundary is not None and np.any(quad_boundary & ~input_boundary):
        n_snapped = move_onto_boundary(Vq, boundary_detours(Q, len(Vq), input_boundary), on_boundary,
                                        input_boundary, reach)
    hole_vertices = int(np.sum(quad_boundary & ~input_boundary))
    Vraw = Vq
    if relax_iterations > 0 and len(Q):
        # feature vertices stay put, unless a quad they belong to is inverted: a folded quad is
        # worse than a feature line bent by a fraction of a quad
        from crosslift.evaluate.quality import face_scaled_jacobian

        folded = np.zeros(len(Vq), dtype=bool)
        folded[Q[face_scaled_jacobian(Vq, Q) <= 0].ravel()] = True
        fixed = quad_boundary | (on_feature & ~folded)
        on_surface = ClosestPoints(V, F)
        Vq = relax_quads(Vq, Q, V, F, fixed=fixed, iterations=relax_iterations, closest=on_surface)
        if polish > 0:
            # raise the SJ of the quads below ``polish``: interior vertices on the surface, the
            # boundary ones along the input boundary (its corners and sharp features stay)
            slide = quad_boundary & input_boundary & ~on_feature
            if on_boundary is not None:
                corner = boundary_corners(V, bedges, boundary_corner)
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
