"""Even quad sizes: the per-face scale of the seamless map's target gradients corrected until
the map, solved without its integer constraints, has the quads per area that were asked for.

A cross field with singularities is not integrable at one size: the least-squares map of the
unit cross stretches over whole regions (and the curl reduction's conformal scale,
:func:`crosslift.quad.curl.conformal_scale`, makes some regions' quads several times larger
than others'). Here the relaxed map (every unknown continuous, the same seams) is solved, its
area scale ``det`` per face (map area over surface area) compared with the one asked for
(``density / h**2``), and the target scale changed by a smoothed share of the log ratio; the
system's matrix does not depend on the targets, so every round is one back substitution.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from crosslift.core.linsolve import HermitianSolver
from crosslift.core.topology import EdgeTopology
from crosslift.quad.density import face_smoother

#: rounds of the correction (each one back substitution of the relaxed map)
EQUALIZE_ROUNDS = 6
#: the share of the remaining log mismatch a round corrects (more overshoots where neighbouring
#: faces pull the map the other way)
EQUALIZE_RATE = 0.7
#: the distance, in quad edges, over which a round's correction is smoothed: the relaxed map's
#: size changes within a few quads (around singularities, where the integer rounding moves them
#: anyway) are left; a shorter smoothing follows them, asks for targets the rounding cannot meet
#: and folds triangles (benchmarks/README.md, "Even quads")
EQUALIZE_SMOOTHING = 4.0
#: the largest ratio of the target scale to its mean either way
EQUALIZE_CLAMP = 4.0


def relaxed_solver(system) -> HermitianSolver:
    """The factored normal equations of the seamless map with every free unknown continuous
    (unit weights), ``(n_free, n_free)``; a small ridge fixes the free translation."""
    Wd = sp.diags(system.area * system.wscale)
    K = sp.csr_matrix((system.BuH @ Wd @ system.Bu).real + (system.BvH @ Wd @ system.Bv).real)
    ridge = 1e-9 * float(np.abs(K.diagonal()).mean())
    return HermitianSolver(K + sp.identity(K.shape[0]) * ridge)


def map_area_scale(system, solver: HermitianSolver, tu: np.ndarray, tv: np.ndarray) -> np.ndarray:
    """(m,) float64: map area over surface area of every face of the relaxed map with target
    gradients ``tu``, ``tv`` (negative where the map folds the face)."""
    wd = system.area * system.wscale
    r = (system.BuH @ (wd * tu)).real + (system.BvH @ (wd * tv)).real
    z = solver.solve(r)
    uv = system.Pu @ z + 1j * (system.Pv @ z)
    c = uv[system.cut_vertex]
    ar = 0.5 * (np.conj(c[:, 1] - c[:, 0]) * (c[:, 2] - c[:, 0])).imag
    return ar / np.maximum(system.area, 1e-300)


def equalize_scale(system, V: np.ndarray, F: np.ndarray, topo: EdgeTopology, frame: np.ndarray,
                   face_scale: np.ndarray, h: float, share: float, density: np.ndarray | None = None,
                   rounds: int = EQUALIZE_ROUNDS, state=None) -> tuple[np.ndarray, dict]:
    """The per-face scale whose relaxed map has its quads per area closer to those asked for,
    and the system's targets set to it.

    The relaxed map of ``face_scale`` has ``det_0 / want`` times the quads per area asked for
    (``want`` the density, 1 when even); the goal is ``want (det_0 / want)**(1 - share)``: the
    log of the mismatch shrunk by ``share``. Every round moves the log scale by
    :data:`EQUALIZE_RATE` of the smoothed log ratio of the map's quads per area to the goal.

    Parameters
    ----------
    system : crosslift.quad.seamless.SeamlessSystem
        Its targets ``tu``, ``tv`` are replaced.
    V : (n, 3) float64
    F : (m, 3) int64
    topo : EdgeTopology
    frame : (m,) complex128
        The unit frame (``comb.frame``).
    face_scale : (m,) float64
        The starting scale (the curl reduction's, times ``sqrt(density)``).
    h : float
        The quad edge length.
    share : float
        0 to 1: the share of the size mismatch removed (0: the scale as it is).
    density : (m,) float64, optional
        Relative quads per area asked for (area-weighted mean 1); None: even.
    rounds : int
    state : crosslift.quad.memo.MapState, optional
        Lends the relaxed solver and the smoother of an earlier map with the same system matrix
        and edge length, or keeps this one's.

    Returns
    -------
    scale : (m,) float64
        Normalised so that the relaxed map has ``A / h**2`` quads in all.
    info : dict
        ``mismatch_before``, ``mismatch_after``: the area-weighted coefficient of variation of
        the relaxed map's quads per area over the asked ones, before and after; ``rounds``.
    """
    area = system.area
    want = np.ones(len(F)) if density is None else np.asarray(density, dtype=np.float64)
    log_s = np.log(np.maximum(face_scale, 1e-12))
    solver = None if state is None else state.relaxed
    smooth = None if state is None else state.smoother
    if solver is None:
        solver = relaxed_solver(system)
    if smooth is None:
        smooth = face_smoother(V, F, EQUALIZE_SMOOTHING * h, topo)
    if state is not None:
        state.relaxed, state.smoother = solver, smooth
    goal, cv = want, []
    n_rounds = max(int(rounds), 0) if share > 0 else 0
    for k in range(n_rounds + 1):
        s = np.exp(log_s)
        ratio = relative_area_scale(system, solver, s * frame / h, want, h)
        cv.append(float(np.sqrt(np.sum(area * (ratio - 1.0) ** 2) / area.sum())))
        if k == 0:
            goal = want * ratio ** (1.0 - share)
            goal /= np.sum(area * goal) / area.sum()
        if k == n_rounds:
            break
        # more quads per area than the goal: a smaller target scale there (and the other way)
        off = np.maximum(ratio * want, 1e-3 * goal) / goal
        step = smooth(-0.5 * np.log(off))
        log_s = log_s + EQUALIZE_RATE * step
        log_s -= np.sum(area * log_s) / area.sum()
        log_s = np.clip(log_s, -np.log(EQUALIZE_CLAMP), np.log(EQUALIZE_CLAMP))
    s = np.exp(log_s)
    # the map is linear in its targets, its area quadratic: the scale that gives the relaxed map
    # A / h^2 quads in all (the count asked for, where the mean square of the scale would not)
    det = map_area_scale(system, solver, s * frame / h, 1j * s * frame / h) * h**2
    s /= np.sqrt(max(float(np.sum(area * det) / area.sum()), 1e-12))
    system.tu, system.tv = s * frame / h, 1j * s * frame / h
    return s, {"mismatch_before": cv[0], "mismatch_after": cv[-1], "rounds": n_rounds}


def relative_area_scale(system, solver: HermitianSolver, target: np.ndarray, want: np.ndarray,
                        h: float) -> np.ndarray:
    """(m,) float64: the relaxed map's quads per area over ``want``, normalised to an
    area-weighted mean of 1 (a folded face counts as a thousandth)."""
    det = map_area_scale(system, solver, target, 1j * target) * h**2
    ratio = np.maximum(det, 1e-3 * want) / want
    return ratio / (np.sum(system.area * ratio) / system.area.sum())
