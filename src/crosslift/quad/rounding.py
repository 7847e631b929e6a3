"""Integer unknowns of the seamless map: exact elimination of the seam constraints, greedy
rounding and stiffening (MIQ step 4).

Bommes, Zimmer, Kobbelt 2009, "Mixed-Integer Quadrangulation": the transition and singularity
constraints (eliminated here so that integer unknowns stay integer), greedy rounding (fix one
integer unknown at a time, the one closest to an integer, and re-solve the rest exactly) and
stiffening (raise the weight of triangles that come out flipped and solve again).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import scipy.sparse as sp

from crosslift.core.blas import one_blas_thread


class Eliminator:
    """Exact elimination of homogeneous linear equality constraints with small integer
    coefficients, keeping integer unknowns integer (MIQ, Bommes et al. 2009, seam constraints).

    Every constraint ``sum_i c_i x_i = 0`` is reduced by the earlier ones and solved for one
    unknown (the pivot): a continuous one when there is any, otherwise an integer one with
    coefficient +-1, so that an eliminated integer unknown is an integer combination of free
    integer unknowns. ``nonintegral`` counts the constraints where no such pivot existed.
    """

    def __init__(self, is_int):
        self.is_int = is_int
        self.expr: dict[int, dict[int, float]] = {}
        self.users: dict[int, set] = defaultdict(set)
        self.nonintegral = 0

    def reduce(self, terms):
        """``terms`` [(unknown, coefficient)] with the eliminated unknowns substituted."""
        acc: dict[int, float] = {}
        for v, c in terms:
            e = self.expr.get(v)
            if e is None:
                acc[v] = acc.get(v, 0.0) + c
            else:
                for v2, c2 in e.items():
                    acc[v2] = acc.get(v2, 0.0) + c * c2
        return {v: c for v, c in acc.items() if abs(c) > 1e-9}

    def pivot(self, acc):
        """The unknown a reduced constraint is solved for."""
        cont = [v for v in acc if not self.is_int[v]]
        if cont:
            cand = cont
        else:
            cand = [v for v in acc if abs(abs(acc[v]) - 1.0) < 1e-9]
            if not cand:
                cand = list(acc)
                self.nonintegral += 1
        # prefer unit coefficients, then unknowns referenced by few expressions (less fill)
        return min(cand, key=lambda v: (abs(abs(acc[v]) - 1.0) > 1e-9, len(self.users.get(v, ()))))

    def add(self, terms):
        """Add the constraint ``sum c x = 0`` given as [(unknown, coefficient)]."""
        acc = self.reduce(terms)
        if not acc:
            return
        p = self.pivot(acc)
        cp = acc.pop(p)
        e = {v: -c / cp for v, c in acc.items()}
        # substitute the new expression into every earlier one that uses the pivot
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


#: the greedy rounding runs its dense algebra on one BLAS thread up to this many integer unknowns
#: (crosslift.core.blas: there the threads' hand-offs cost more than they share; a larger
#: inverse, O(n^3), gains from them on free cores)
ONE_THREAD_MAX = 2000


def greedy_round(S, r, deadline, ridge, state=None):
    """Greedy rounding (MIQ, Bommes et al. 2009): minimise ``1/2 z' S z - r' z`` over
    integer ``z``, fixing one unknown at a time (the one whose relaxed value is closest to an
    integer) and updating the relaxed optimum of the rest exactly (conditional mean / covariance
    updates of the Gaussian with precision ``S``). ``state`` (a
    :class:`crosslift.quad.memo.MapState` whose ``schur`` is ``S``) keeps or lends the inverse."""
    n = len(r)
    if n == 0:
        return np.zeros(0)
    if n > ONE_THREAD_MAX:
        return _greedy_round(S, r, deadline, ridge, n, state)
    with one_blas_thread():
        return _greedy_round(S, r, deadline, ridge, n, state)


def _greedy_round(S, r, deadline, ridge, n, state=None):
    Sig = None if state is None else state.sigma
    if Sig is None:
        Sig = np.linalg.inv(S + ridge * np.eye(n))
        Sig = 0.5 * (Sig + Sig.T)
        if state is not None:
            state.sigma = Sig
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
        deadline.check("greedy rounding")
    return out


def schur_complement(system, factored, deadline, S=None):
    """Energy of the integer unknowns with the continuous ones solved out exactly: ``(S, r)``
    with ``S = K_II - K_CI' K_CC^-1 K_CI`` and ``r = r_I - K_CI' K_CC^-1 r_C``, so that one
    factorization of ``K_CC`` serves every greedy-rounding step (MIQ, Bommes et al. 2009, greedy rounding).
    ``S`` given (kept from a map with the same matrix): only ``r`` is computed."""
    rz, solver, Kci = factored.r, factored.solver, factored.K_ci
    ii, ci = system.ii, system.ci
    rhs_c = solver.solve(rz[ci])
    rI = rz[ii] - Kci.T @ rhs_c
    deadline.check("Schur complement")
    if S is not None:
        return S, rI
    S = factored.K[ii][:, ii].toarray().copy()
    S -= solver.inverse_form(Kci)
    deadline.check("Schur complement")
    return 0.5 * (S + S.T), rI


def stiffen(weights, flipped, f0, f1):
    """Stiffening (MIQ, Bommes et al. 2009): flipped faces and their neighbours across
    the interior edges ``(f0, f1)`` weigh more in the next solve."""
    grow = flipped.copy()
    grow[np.concatenate([f0[flipped[f1]], f1[flipped[f0]]])] = True
    weights = weights.copy()
    weights[grow] *= 3.0
    weights[flipped] *= 2.0
    # bounded, so that the system stays well conditioned
    return np.minimum(weights, 1e4)


#: another rounding pass is made only while more than this share of the triangles is flipped
#: (a pass costs a Schur complement and up to six factorizations; the extraction repairs a few
#: flips): on a large working mesh one pass leaves a few more flipped triangles than three, for
#: about the same quads in much less time (CHANGELOG.md, session 5).
ROUNDING_STOP_SHARE = 5e-4


#: the most integer unknowns whose dense Schur complement and inverse a map memo keeps
#: (crosslift.quad.memo: two (n, n) float64 matrices per kept map, 32 MB each at this size)
MEMO_DENSE_MAX = 2000


def round_and_stiffen(system, f0, f1, stiffening_iterations, deadline, rounding_passes=3,
                      stop_share: float = ROUNDING_STOP_SHARE):
    """Greedy rounding followed by stiffened solves of the continuous unknowns.

    Up to ``rounding_passes`` rounding passes of ``stiffening_iterations`` stiffened solves each
    (the stiffened weights carry over to the next pass), stopping at the first map with at most
    ``stop_share`` of its triangles flipped (0: none). Returns ``(uv, flipped, passes)``: the
    map with the fewest flipped triangles (per cut-mesh vertex), its flipped faces and the
    number of solves.
    """
    weights = np.ones(system.n_faces)
    flipped = np.zeros(system.n_faces, dtype=bool)
    best = None
    passes = 0
    factored = None
    for rp in range(rounding_passes):
        if factored is None:
            # later passes start from the last stiffened solve's system: same weights
            factored = system.assemble(weights, deadline)
        # the first pass has unit weights: its Schur complement and inverse depend on the
        # system matrix alone, which a map with the same one kept (crosslift.quad.memo)
        state = getattr(system, "state", None) if rp == 0 and len(system.ii) <= MEMO_DENSE_MAX else None
        S, rI = schur_complement(system, factored, deadline, None if state is None else state.schur)
        if state is not None:
            state.schur = S
        s_scale = float(np.abs(np.diag(S)).mean()) if len(system.ii) else 1.0
        zI = greedy_round(S, rI, deadline, 1e-9 * max(s_scale, 1e-300), state)
        z = np.zeros(system.n_free)
        z[system.ii] = zI
        for it in range(max(0, int(stiffening_iterations)) + 1):
            if it > 0:
                weights = stiffen(weights, flipped, f0, f1)
                factored = system.assemble(weights, deadline, factored)
            z[system.ci] = system.solve_continuous(factored, zI)
            uvc, flipped = system.flips(z)
            passes += 1
            if best is None or flipped.sum() < best[1].sum():
                best = (uvc, flipped)
            if not np.any(flipped):
                break
        deadline.lap(f"solve, rounding pass {rp + 1}, stiffening ({int(flipped.sum())} flipped)")
        if flipped.sum() <= stop_share * system.n_faces:
            break
    assert best is not None  # the loop above runs at least once
    return best[0], best[1], passes
