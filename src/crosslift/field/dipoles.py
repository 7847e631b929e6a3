"""Cancelling pairs of opposite singularities closer than a given distance: around each pair the
field is re-solved in a disc with its boundary held, which removes both (a field operation, used
by the geometry prior and by the preparation of a field for the seamless map)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from crosslift.field.power_field import PowerFieldSolver
from crosslift.field.singularities import index_geometry, vertex_indices

__all__ = ["cancel_close_dipoles", "dipole_disc_faces"]


def cancel_close_dipoles(V, F, power_field, h: float, radius: float = 1.0, rounds: int = 2,
                         protect=None, max_protect: float = 0.5, fixed=None, solver: PowerFieldSolver | None = None):
    """Remove pairs of opposite singularities closer than ``radius * h`` from a cross field.

    Singularities closer than a quad edge cannot both get their own grid vertex without strong
    distortion. Around each such pair (+1/4, -1/4) the field is replaced, inside a disc that
    holds both, by the smoothest power field with the values outside fixed (a Dirichlet
    problem for E_s of :class:`crosslift.field.power_field.PowerFieldSolver`); the disc's total index is 0,
    so the interpolant generically has no singularity there. Elsewhere the field is unchanged.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    power_field : (m,) complex128
    h : float
        Target quad edge length.
    radius : float
        Pairs closer than ``radius * h`` are cancelled.
    rounds : int
        Repetitions (a cancellation can bring other pairs closer).
    protect : (m,) float, optional
        Per-face weight of what the field must follow (e.g. the alignment weight of the geometry
        prior); a pair whose disc has a mean weight above ``max_protect`` is kept: the field
        needs it there (a cylinder's cap, a fillet's end), and re-solving it would leave the
        features it follows.
    fixed : (f,) int64, optional
        Faces whose value never changes (on feature edges: a re-solve would turn them off the
        edge that must become a quad edge).
    solver : PowerFieldSolver of ``(V, F)``, optional
        Reused (its singularity geometry too) instead of made here.

    Returns
    -------
    power : (m,) complex128
    n_cancelled : int
        Number of pairs removed (the singular count drops by twice that).
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    P = np.asarray(power_field, dtype=np.complex128).copy()
    total = 0
    tree_f = cKDTree(V[F].mean(1))
    geometry = solver.index_geometry if solver is not None else index_geometry(V, F)
    for _ in range(rounds):
        idx = vertex_indices(V, F, P, geometry=geometry)
        discs = dipole_disc_faces(V, idx, tree_f, radius, h, protect, max_protect)
        if not discs:
            break
        free = np.zeros(len(F), dtype=bool)
        free[np.concatenate(discs)] = True
        if fixed is not None:
            free[np.asarray(fixed, dtype=np.int64)] = False
        if solver is None:
            solver = PowerFieldSolver(V, F)
        hard = np.flatnonzero(~free)
        if len(hard) == 0:
            break
        solved = solver.solve(hard_faces=hard, hard_values=P[hard]).field
        # each disc is kept only where its own singularities became fewer (a re-solved disc can
        # also gain some: the field around it turns more than the pair needed); the whole round
        # only where the mesh's count falls
        after_idx = vertex_indices(V, F, solved, geometry=geometry)
        take = np.zeros(len(F), dtype=bool)
        for d in discs:
            vs = np.unique(F[d])
            if np.count_nonzero(after_idx[vs]) < np.count_nonzero(idx[vs]):
                take[d] = True
        after_field = np.where(take & free, solved, P)
        before = int(np.sum(idx != 0))
        after = int(np.sum(vertex_indices(V, F, after_field, geometry=geometry) != 0))
        if after >= before:
            break
        P = after_field
        total += (before - after) // 2
    return P, total


def dipole_disc_faces(V, idx, tree_f, radius, h, protect=None, max_protect=0.5) -> list:
    """The faces of a disc around every pair of opposite singularities (+1/4 and its nearest
    -1/4) closer than ``radius * h``, the closest pairs first, each singularity in one pair at
    most: a list of (k,) int64 face arrays (empty when there is no such pair). ``tree_f``: a k-d
    tree of the face centroids. With ``protect`` (per-face weights), pairs whose disc has a mean
    weight above ``max_protect`` are left alone."""
    pos = np.flatnonzero(idx > 0)
    neg = np.flatnonzero(idx < 0)
    if len(pos) == 0 or len(neg) == 0:
        return []
    d, j = cKDTree(V[neg]).query(V[pos], distance_upper_bound=radius * h)
    ok = np.isfinite(d)
    if not np.any(ok):
        return []
    order = np.argsort(d[ok])
    pp, nn, dd = pos[ok][order], neg[j[ok]][order], d[ok][order]
    used: set[int] = set()
    discs = []
    for a, b, dist in zip(pp, nn, dd):
        if a in used or b in used:
            continue
        mid = 0.5 * (V[a] + V[b])
        disc = np.asarray(tree_f.query_ball_point(mid, 0.5 * dist + 0.5 * h), dtype=np.int64)
        if protect is not None and len(disc) and float(np.mean(protect[disc])) > max_protect:
            continue
        used.update((a, b))
        if len(disc):
            discs.append(disc)
    return discs
