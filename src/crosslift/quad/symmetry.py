"""Mirror-symmetric quad meshes (``--symmetry``): the quads of one half, mirrored.

The half is cut along the mirror plane (:func:`crosslift.mesh.symmetry.cut_along_plane`), so the
plane is part of its boundary; the seamless parameterization makes every boundary edge an
integer iso-line (:func:`crosslift.quad.seamless.integer_unknowns`), so the quads of the half
have a chain of edges on the plane. :func:`mirror_quads` snaps those vertices exactly onto the
plane, mirrors the rest and welds the two halves along the chain: the result is symmetric by
construction, with quad edges on the plane.

At coarse quads the half is narrower than the whole where a part crosses the plane, and its
extraction leaves what the clean-up here handles symmetrically: quads lying on the plane (a
tail) dropped, holes filled before mirroring, a notch at the plane closed by one quad that is
its own mirror image, the two 180-degree quads at a corner of the half merged into a kite, and
the quads at the plane untangled with their mirror images following. The notch quads and kites
are the only places where the plane runs along a quad's diagonal instead of its edges;
``diagnostics["symmetry"]`` counts them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.mesh.symmetry import MirrorPlane, closest_points, reflect_points
from crosslift.quad.extract import compact
from crosslift.quad.quadmesh import QuadMesh, check_quad_mesh
from crosslift.quad.relax import ClosestPoints, untangle_quads
from crosslift.quad.repair import (
    boundary_half_edges,
    boundary_vertices,
    fill_small_holes,
    remove_valence_two,
)

__all__ = ["close_plane_notches", "drop_flat_quads", "hole_vertices", "mirror_quads", "plane_quad_edges",
           "plane_vertices", "quad_mirror_error", "untangle_symmetric"]


def plane_vertices(Vq, Q, plane_segments, other_segments, reach: float):
    """Boundary vertices of the half's quads that belong on the plane, and their places there.

    A boundary vertex is on the plane when the chain of plane edges of the half
    (``plane_segments`` (p, 2, 3)) is within ``reach`` and nearer than the half's other boundary
    edges (``other_segments``, the input's own boundary). Extracted on the half itself they lie on
    the chain up to rounding; on a working mesh (:mod:`crosslift.quad.working_mesh`) the
    simplification and the projection back onto the surface leave them near it. Returns
    ``(on (k,) bool, closest points on the chain (k, 3))``.
    """
    k = len(Vq)
    on = np.zeros(k, dtype=bool)
    C = np.asarray(Vq, dtype=np.float64).copy()
    b = np.flatnonzero(boundary_vertices(Q, k))
    if len(b) == 0 or len(plane_segments) == 0:
        return on, C
    d_plane, Cb = _closest_on_segments(plane_segments, Vq[b])
    d_other = np.full(len(b), np.inf)
    if len(other_segments):
        d_other, _ = _closest_on_segments(other_segments, Vq[b])
    hit = (d_plane <= reach) & (d_plane <= d_other)
    on[b[hit]] = True
    C[b[hit]] = Cb[hit]
    return on, C


def _near_segments(P, segments, tol: float) -> np.ndarray:
    """(k,) bool points within ``tol`` of the segments (p, 2, 3) (none when there are none)."""
    if segments is None or len(segments) == 0:
        return np.zeros(len(P), dtype=bool)
    return _closest_on_segments(segments, P)[0] <= tol


def _closest_on_segments(segments, P):
    S = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    closest = ClosestPoints(S.reshape(-1, 3), np.arange(2 * len(S)).reshape(-1, 2))
    d2, C = closest.squared_distance(P)
    return np.sqrt(np.maximum(d2, 0.0)), C


def drop_flat_quads(Q, on, sj, rounds: int = 10):
    """The half's quads without those that would fold onto their mirror image.

    A quad edge with both ends on the plane must be a boundary edge of the half, so that the
    mirrored copy takes the other side of it. Where a part of the input is thinner than a quad
    and lies on the plane (a tail, a fin along the plane), the half's quads across it have all
    their vertices on the plane, and interior edges do too. Those quads are dropped: of the two
    quads of every interior edge on the plane the one with more vertices on the plane (then the
    worse scaled Jacobian ``sj``), and every quad with all four on it, until no such edge is left.
    Returns ``(Q, dropped count)``.
    """
    Q = np.asarray(Q, dtype=np.int64)
    keep = np.ones(len(Q), dtype=bool)
    n_on = on[Q].sum(1)
    keep &= n_on < 4
    for _ in range(rounds):
        idx = np.flatnonzero(keep)
        e = np.sort(np.stack([Q[idx].ravel(), np.roll(Q[idx], -1, axis=1).ravel()], axis=1), axis=1)
        face = np.repeat(idx, 4)
        _, inv, cnt = np.unique(e, axis=0, return_inverse=True, return_counts=True)
        inv = inv.ravel()
        bad = (cnt[inv] > 1) & on[e[:, 0]] & on[e[:, 1]]
        if not np.any(bad):
            break
        # per bad edge the worse of its quads: more vertices on the plane, then the lower SJ
        score = n_on[face] - np.clip(sj[face], -1.0, 1.0) / 4
        order = np.lexsort((-score[bad], inv[bad]))
        first = np.r_[True, np.diff(inv[bad][order]) != 0]
        keep[face[bad][order][first]] = False
    return Q[keep], int((~keep).sum())


def close_plane_notches(Q, k, on, copy):
    """Quads over the holes of four vertices that a notch of the half at the plane leaves.

    Where a part crossing the plane is narrower than about two quads (suzanne's nose bridge
    between its eye holes at 1500 quads), the half is narrower than one and its quads leave a
    notch: the boundary runs from a plane vertex ``p`` to a vertex ``x`` off the plane and back
    to the next plane vertex ``r``. Welded to its mirror image that is a hole ``p, x, r, x'``,
    which one quad closes; it is its own mirror image, with the plane along its diagonal ``p r``
    (the only place where the plane runs across a quad instead of along its edges). Returns
    ``(Q, count)``; ``copy`` maps each vertex to its mirror image.
    """
    ba, bb = boundary_half_edges(Q, k)
    # the hole runs against the boundary half-edges: b -> a (as repair.HoleBoundary walks it)
    succ: dict[int, list[int]] = {}
    for a, b in zip(ba.tolist(), bb.tolist()):
        succ.setdefault(b, []).append(a)
    new, seen = [], set()
    for p in np.flatnonzero(on).tolist():
        for x in succ.get(p, []):
            if on[x]:
                continue
            for r in succ.get(x, []):
                if r == p or not on[r]:
                    continue
                for y in succ.get(r, []):
                    if p in succ.get(y, []) and not on[y] and (copy[x] == y or copy[y] == x):
                        key = frozenset((p, x, r, y))
                        if key not in seen:
                            seen.add(key)
                            new.append([p, x, r, y])
    if not new:
        return Q, 0
    return np.vstack([Q, np.asarray(new, dtype=np.int64)]), len(new)


def mirror_quads(q: QuadMesh, plane: MirrorPlane, V: np.ndarray, F: np.ndarray, parent: np.ndarray, tol: float,
                 plane_segments: np.ndarray | None = None, other_segments: np.ndarray | None = None) -> QuadMesh:
    """The quads of the half ``q`` and their mirror image, welded on the plane.

    Parameters
    ----------
    q : QuadMesh of the half; its ``vertex_face`` indexes the half's triangles
    plane : MirrorPlane
    V, F : the input mesh (the mirrored vertices' ``vertex_face`` is their closest input face)
    parent : (m_h,) int64 input face of every triangle of the half
    tol : float
        Without ``plane_segments``: boundary vertices of the half closer to the plane than this
        are on it. With them, those within ``tol`` of the chain of the half's plane edges and
        nearer to it than to ``other_segments`` (:func:`plane_vertices`). Either way they are
        snapped exactly onto the plane and shared by both halves.
    plane_segments, other_segments : (p, 2, 3) float64, optional
        The half's boundary edges on the plane and its other boundary edges.

    Returns
    -------
    QuadMesh on the whole input, ``diagnostics["symmetry"]`` saying how many vertices and edges
    lie on the plane and the mirror error of the result.
    """
    Vq = np.asarray(q.Vq, dtype=np.float64).copy()
    Q = np.asarray(q.Q, dtype=np.int64)
    k = len(Vq)
    if plane_segments is None:
        on = boundary_vertices(Q, k) & (np.abs(plane.signed_distance(Vq)) <= tol)
    else:
        on, C = plane_vertices(Vq, Q, plane_segments, np.zeros((0, 2, 3)) if other_segments is None
                               else other_segments, tol)
        Vq[on] = C[on]
    Vq[on] -= plane.signed_distance(Vq[on])[:, None] * plane.normal
    Vx = np.asarray(q.V_extracted if q.V_extracted is not None else q.Vq, dtype=np.float64).copy()
    Vx[on] -= plane.signed_distance(Vx[on])[:, None] * plane.normal
    vface = np.asarray(q.vertex_face, dtype=np.int64)
    Q, n_flat = drop_flat_quads(Q, on, face_scaled_jacobian(Vq, Q))
    # holes of the half away from the plane and the input's boundary (the extraction leaves one
    # where it took a vertex of the hole for a boundary vertex), filled
    # before mirroring so that the fill is mirrored too
    Q, n_filled = fill_small_holes(Vq, Q, on | _near_segments(Vq, other_segments, tol))
    if n_flat or n_filled:
        Q, Vq, Vx, vface, on = compact(Q, k, Vq, Vx, vface, on)
        k = len(Vq)
    # the mirror copy of vertex i: itself on the plane, else a new vertex after the half's
    copy = np.where(on, np.arange(k), k + np.cumsum(~on) - 1)
    off = np.flatnonzero(~on)
    Vm = reflect_points(Vq[off], plane.point, plane.normal)
    # mirroring reverses the orientation: the mirrored quads run the other way round
    Qm = copy[Q[:, ::-1]]
    _, vf_mirror, _ = closest_points(V, F, Vm)
    on_all = np.r_[on, np.zeros(len(off), dtype=bool)]
    mirror_of = np.r_[copy, off]  # vertex -> its mirror image, over the welded vertices
    Qall, n_notch = close_plane_notches(np.vstack([Q, Qm]), len(on_all), on_all, mirror_of)
    # a corner of the half on a straight stretch of the plane (a plane vertex of one quad, often
    # beside a notch) welds into two quads of 180 degrees there (SJ ~0): they merge into one
    # (repair.remove_valence_two), a kite that is its own mirror image with the plane along its
    # diagonal. Only below SJ 0.3: where the plane bends at the corner the pair is fine (suzanne's
    # at the default size has SJ 0.41, its kite 0.37)
    Vw = np.vstack([Vq, Vm])
    worst = np.full(len(on_all), np.inf)
    np.minimum.at(worst, Qall.ravel(), np.repeat(face_scaled_jacobian(Vw, Qall), 4))
    keep_vertex = ~on_all | boundary_vertices(Qall, len(on_all)) | (worst >= 0.3)
    Qall, n_kites = remove_valence_two(Qall, len(on_all), keep_vertex)
    used = np.zeros(len(on_all), dtype=bool)
    used[Qall.ravel()] = True
    mirror_of = (np.cumsum(used) - 1)[mirror_of[used]]  # a used vertex's mirror image is used too
    Qall, Vall, Vxall, vf, on_all = compact(
        Qall, len(on_all), Vw, np.vstack([Vx, reflect_points(Vx[off], plane.point, plane.normal)]),
        np.r_[np.asarray(parent, dtype=np.int64)[vface], vf_mirror], on_all)
    Vall, untangled = untangle_symmetric(Vall, Qall, on_all, mirror_of, plane, V, F, plane_segments)
    chk = check_quad_mesh(Qall, len(Vall))
    diag = dict(q.diagnostics, **chk)
    holes = int(hole_vertices(Vall, Qall, other_segments, plane, tol).sum())
    diag["hole_vertices"] = holes
    # the welded vertices lie on the plane up to rounding
    plane_edges = plane_quad_edges(Vall, Qall, plane, 1e-9 * float(np.linalg.norm(Vall.max(0) - Vall.min(0))))
    diag["symmetry"] = dict(plane.to_dict(), plane_vertices=int(on_all.sum()), plane_edges=len(plane_edges),
                            dropped_flat_quads=n_flat, filled_holes=n_filled, closed_notches=n_notch,
                            merged_kites=n_kites,
                            untangled=untangled,
                            quad_mirror_error=quad_mirror_error(Vall, Qall, plane))
    return QuadMesh(Vq=Vall, Q=Qall, is_pure_quad=len(Qall) > 0, is_manifold=bool(chk["manifold"]),
                    diagnostics=diag, vertex_face=vf, V_extracted=Vxall, has_holes=holes > 0)


def untangle_symmetric(Vq, Q, on, mirror_of, plane: MirrorPlane, V, F, plane_segments, threshold: float = 0.3,
                       rounds: int = 20):
    """Mirror-symmetric untangling of the quads below ``threshold`` SJ at the plane (the kites
    of :func:`close_plane_notches` fold over a ridge the plane crosses).

    Plane vertices slide along the chain of plane edges (each is its own mirror image, so
    symmetry holds exactly); then the vertices on the + side move on the surface
    (:func:`crosslift.quad.relax.untangle_quads`) and their mirror images follow. Kept only
    where the smallest SJ rises. Returns ``(Vq, moved)``.
    """
    sj = face_scaled_jacobian(Vq, Q)
    if sj.min() >= threshold or plane_segments is None or len(plane_segments) == 0:
        return Vq, False
    S = np.asarray(plane_segments, dtype=np.float64).reshape(-1, 3)
    chain = ClosestPoints(S, np.arange(len(S)).reshape(-1, 2))
    out = untangle_quads(Vq, Q, chain.V, chain.F, fixed=~on, threshold=threshold, rounds=rounds, closest=chain)
    out[on] -= plane.signed_distance(out[on])[:, None] * plane.normal
    plus = np.flatnonzero(~on)
    plus = plus[plane.signed_distance(out[plus]) > 0]
    fixed = np.ones(len(Vq), dtype=bool)
    fixed[plus] = False
    out = untangle_quads(out, Q, V, F, fixed=fixed, threshold=threshold, rounds=rounds)
    out[mirror_of[plus]] = reflect_points(out[plus], plane.point, plane.normal)
    if face_scaled_jacobian(out, Q).min() <= sj.min():
        return Vq, False
    return out, True


def hole_vertices(Vq: np.ndarray, Q: np.ndarray, boundary_segments: np.ndarray | None, plane: MirrorPlane,
                  tol: float) -> np.ndarray:
    """(k,) bool boundary vertices of the mirrored quads farther than ``tol`` from the input's
    boundary (``boundary_segments`` of the half and their mirror image; none on a closed input).

    The extraction counts a boundary vertex as on the input boundary by the mesh element it was
    found on, wherever its polish leaves it: on suzanne's eye holes at 1000 quads the half's has
    some 0.3 quads off the boundary polyline, while the vertices of a hole (a missing quad) are
    a quad from it; ``tol`` (half a quad in the pipeline) separates the two."""
    Vq = np.asarray(Vq, dtype=np.float64)
    b = boundary_vertices(Q, len(Vq))
    if boundary_segments is None or len(boundary_segments) == 0 or not np.any(b):
        return b
    S: np.ndarray = np.asarray(boundary_segments, dtype=np.float64).reshape(-1, 3)
    S = np.vstack([S, reflect_points(S, plane.point, plane.normal)]).reshape(-1, 2, 3)
    d, _ = _closest_on_segments(S, Vq[b])
    out = np.zeros(len(Vq), dtype=bool)
    out[np.flatnonzero(b)[d > tol]] = True
    return out


def plane_quad_edges(Vq: np.ndarray, Q: np.ndarray, plane: MirrorPlane, tol: float) -> np.ndarray:
    """Undirected quad edges (p, 2) with both ends within ``tol`` of the plane."""
    Q = np.asarray(Q, dtype=np.int64)
    e = np.sort(np.stack([Q.ravel(), np.roll(Q, -1, axis=1).ravel()], axis=1), axis=1)
    e = np.unique(e, axis=0)
    near = np.abs(plane.signed_distance(Vq)) <= tol
    return e[near[e[:, 0]] & near[e[:, 1]]]


def quad_mirror_error(Vq: np.ndarray, Q: np.ndarray, plane: MirrorPlane) -> float:
    """How far the quads are from their mirror image, over the diagonal of the quads: the
    largest distance of a mirrored vertex from the nearest vertex, or 1.0 when the mirrored quads
    are not the same faces (a mirrored quad whose vertices are not the nearest ones of a quad)."""
    Vq = np.asarray(Vq, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.int64)
    if len(Q) == 0:
        return 0.0
    diag = float(np.linalg.norm(Vq.max(0) - Vq.min(0)))
    d, near = cKDTree(Vq).query(reflect_points(Vq, plane.point, plane.normal))
    faces = {tuple(sorted(f)) for f in Q.tolist()}
    mirrored = {tuple(sorted(f)) for f in near[Q].tolist()}
    if faces != mirrored:
        return 1.0
    return float(d.max() / max(diag, 1e-300))
