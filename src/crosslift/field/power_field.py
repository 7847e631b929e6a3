"""n-RoSy power fields on faces: the smooth interpolation of CrossLift Sec. 3.4.

A cross (4-RoSy) with representative direction ``u`` (unit complex number in the face basis,
see :mod:`crosslift.core.geometry`) is stored as its power ``F = u**4``, which is the same for all
four rotations of the cross (Knoeppel et al. 2013; Azencot et al. 2017).

:class:`PowerFieldSolver` minimises ``lambda_s E_s + lambda_c E_c`` with

* ``E_s = sum_e w_e |F_f conj(e_f)^n - F_g conj(e_g)^n|^2`` over interior edges not masked out
  (``w_e`` from :func:`crosslift.core.geometry.dual_edge_weights`), and
* ``E_c = sum_c w_c |F_{f_c} - F*_c|^2`` over soft constraints,

optionally with hard constraints ``F_f = F*_f``. The minimiser solves the Hermitian system
``(lambda_s L + diag(lambda_c sum w_c)) F = lambda_c sum w_c F*_c`` (one complex unknown per
face), factored by :class:`crosslift.core.linsolve.HermitianSolver` (CHOLMOD by default, chosen by
``benchmarks/field_solve.py``). The smoothness matrix is kept per edge mask, and the
factorization is reused while the constraint weights stay the same (RANSAC, sweeps over
targets). Each connected part of the face graph without any constraint gets the smoothest
field instead of zeros: the eigenvector of the smallest eigenvalue of ``L x = lambda M x``
(Knoeppel et al. 2013, Sec. 5; ``M`` the face areas), by inverse subspace iteration. The
result is normalised per face (``F / |F|``, as in the paper); faces whose value vanished are
listed in :attr:`PowerFieldResult.near_zero` and filled from their neighbours, never NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from crosslift.core.geometry import (
    angle_defect,
    dual_edge_weights,
    edge_transport,
    face_areas,
    tangent_basis,
)
from crosslift.core.linsolve import HermitianSolver, resolve_backend
from crosslift.core.topology import EdgeTopology, edge_topology
from crosslift.errors import SolveError
from crosslift.field.singularities import IndexGeometry
from crosslift.limits import require_memory, solve_bytes


@dataclass
class PowerFieldResult:
    """Result of a power-field solve.

    Attributes
    ----------
    field : (m,) complex128
        Unit power field (``|field| = 1``) on the active faces; 0 on inactive faces.
    raw : (m,) complex128
        The minimiser before normalisation.
    near_zero : (k,) int64
        Active faces whose solved value vanished (``|raw|`` below ``zero_tol`` times the RMS);
        they got the transported mean of their unit neighbours instead of NaN.
    smoothest_components : int
        Number of connected parts without any constraint that got the smoothest field.
    n : int
        Symmetry order.
    """

    field: np.ndarray
    raw: np.ndarray
    near_zero: np.ndarray
    smoothest_components: int = 0
    n: int = 4
    active: np.ndarray | None = None


class PowerFieldSolver:
    """Smoothness operator of a mesh, assembled once; solve with many constraint sets.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    n : int
        Symmetry (4 for crosses).
    backend : str
        Sparse solver, see :class:`crosslift.core.linsolve.HermitianSolver`.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3]])
    >>> s = PowerFieldSolver(V, F)
    >>> x = directions_to_power(V, F, np.tile([1.0, 0, 0], (2, 1)))  # the x axis in each basis
    >>> r = s.solve([0], [x[0]], [1.0])  # constrain face 0 only
    >>> bool(np.allclose(r.field, x))  # the flat patch follows it everywhere
    True
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, n: int = 4, backend: str = "auto",
                 topo: EdgeTopology | None = None) -> None:
        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        # refuse before factorizing what the machine cannot hold
        require_memory(solve_bytes(len(self.F)), f"the field solve on {len(self.F):,} faces",
                       "simplify the mesh (fewer faces) or use a machine with more memory")
        self.n = int(n)
        self.backend = backend
        # a Cholesky factorization fails on an indefinite matrix, which the smoothest-field
        # iteration uses to test a shift; LU would silently factor it
        resolve_backend(backend)  # an unknown or missing back end fails here, not at the first solve
        self.m = len(self.F)
        self.topo = topo if topo is not None else edge_topology(self.F, len(self.V))
        self.bx, self.by, self.normals = tangent_basis(self.V, self.F)
        self.areas = face_areas(self.V, self.F)
        self.interior = np.flatnonzero(self.topo.interior)
        self.ef, self.eg = edge_transport(self.V, self.F, self.topo, self.bx, self.by)
        self.w = dual_edge_weights(self.V, self.F, self.topo, self.areas)
        self.f = self.topo.edge_faces[self.interior, 0]
        self.g = self.topo.edge_faces[self.interior, 1]
        # E_s term per edge: w |a x_f - b x_g|^2 with a = conj(ef)^n, b = conj(eg)^n
        self.a = np.conj(self.ef) ** self.n
        self.b = np.conj(self.eg) ** self.n
        self._cache_key: tuple | None = None
        self._cache: HermitianSolver | None = None
        self._L_key: tuple | None = None
        self._L: Any = None  # a scipy sparse matrix
        self._index_geometry: IndexGeometry | None = None

    @property
    def index_geometry(self) -> IndexGeometry:
        """What :func:`crosslift.field.singularities.vertex_indices` needs of this mesh (its
        transports are this solver's), made once for the many singularity counts of a field."""
        if self._index_geometry is None:
            boundary = np.zeros(len(self.V), dtype=bool)
            boundary[self.topo.edges[self.topo.boundary].ravel()] = True
            self._index_geometry = IndexGeometry(self.topo, self.ef, self.eg,
                                                 angle_defect(self.V, self.F, self.topo), boundary)
        return self._index_geometry

    # -------------------------------------------------------------------- operators

    def smoothness_matrix(self, edge_mask: np.ndarray | None = None) -> sp.csr_matrix:
        """Hermitian (m, m) matrix of E_s; ``edge_mask`` (interior edges, or all edges) True
        marks edges to leave out."""
        return self._matrix(self._edge_keep(edge_mask), 1.0)

    def _edge_keep(self, edge_mask):
        if edge_mask is None:
            return np.ones(len(self.interior), dtype=bool)
        edge_mask = np.asarray(edge_mask, dtype=bool)
        if len(edge_mask) == len(self.topo.edges):
            edge_mask = edge_mask[self.interior]
        if len(edge_mask) != len(self.interior):
            raise ValueError(
                f"edge_mask must have one entry per edge ({len(self.topo.edges)}) or per interior "
                f"edge ({len(self.interior)}), got {len(edge_mask)}"
            )
        return ~edge_mask

    # -------------------------------------------------------------------- solve

    def solve(
        self,
        faces: np.ndarray | None = None,
        values: np.ndarray | None = None,
        weights: np.ndarray | None = None,
        *,
        lambda_s: float = 1.0,
        lambda_c: float = 1.0,
        edge_mask: np.ndarray | None = None,
        hard_faces: np.ndarray | None = None,
        hard_values: np.ndarray | None = None,
        active: np.ndarray | None = None,
        zero_tol: float = 1e-6,
        eigen_tol: float = 1e-8,
    ) -> PowerFieldResult:
        """Minimise ``lambda_s E_s + lambda_c E_c`` (CrossLift eq. powerfields).

        Parameters
        ----------
        faces : (c,) int
            Face of each soft constraint (repeats allowed).
        values : (c,) complex
            Target power values ``F*_c`` (e.g. ``u**4``); their magnitude is kept, so a
            less confident target can be given as a shorter value.
        weights : (c,) float, > 0
        lambda_s, lambda_c : float
        edge_mask : (l,) or (k,) bool, optional
            Edges to leave out of E_s.
        hard_faces, hard_values : optional
            Faces whose value is fixed to ``hard_values`` (unit power values).
        active : (m,) bool, optional
            Faces to solve on; others get 0 and do not take part.
        zero_tol : float
            Relative magnitude below which a solved face counts as ~0.
        eigen_tol : float
            Relative change of the eigenvalue estimates at which the smoothest field's inverse
            iteration stops (components without any constraint).

        Returns
        -------
        PowerFieldResult
        """
        active = self._active(active)
        keep = self._edge_keep(edge_mask) & active[self.f] & active[self.g]
        D, rhs = self._soft_terms(faces, values, weights, lambda_c)
        hard, x = self._hard_values(hard_faces, hard_values)
        hard &= active
        comp, constrained, free = self._free_faces(keep, D, hard, active)
        if np.any(free):
            x[free] = self._solve_free(keep, lambda_s, free, D, rhs, hard, x)
        n_smooth = 0
        unit = None  # the smoothness matrix of every component, built once for all of them
        for c in np.flatnonzero(~constrained):
            cf = np.flatnonzero((comp == c) & active)
            if len(cf):
                n_smooth += 1
                unit = self._matrix(keep, 1.0) if unit is None else unit
                x[cf] = self._smoothest_on(cf, keep, eigen_tol, unit)
        field, near_zero = self._normalise(x, hard, active, keep, zero_tol)
        return PowerFieldResult(field, x.copy(), near_zero, n_smooth, self.n, active)

    def _active(self, active) -> np.ndarray:
        active = np.ones(self.m, dtype=bool) if active is None else np.asarray(active, dtype=bool).ravel()
        if len(active) != self.m:
            raise ValueError(f"active must have one entry per face ({self.m}), got {len(active)}")
        return active

    def _soft_terms(self, faces, values, weights, lambda_c):
        """The alignment term E_c (CrossLift eq. E_c) as the diagonal ``D`` and the right-hand
        side ``rhs`` of the normal equations; constraints on one face add up."""
        m = self.m
        faces = np.zeros(0, np.int64) if faces is None else np.asarray(faces, dtype=np.int64).ravel()
        values = np.zeros(0, complex) if values is None else np.asarray(values, dtype=np.complex128).ravel()
        weights = np.ones(len(faces)) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
        if not (len(faces) == len(values) == len(weights)):
            raise ValueError(
                f"faces, values and weights must have the same length, got {len(faces)}, "
                f"{len(values)}, {len(weights)}"
            )
        if len(faces) and (faces.min() < 0 or faces.max() >= m):
            raise ValueError("constraint face index out of range")
        if np.any(weights < 0) or not np.all(np.isfinite(weights)) or not np.all(np.isfinite(values)):
            raise ValueError("constraint weights must be finite and >= 0, values finite")
        D = np.bincount(faces, weights=lambda_c * weights, minlength=m).astype(np.float64)
        rhs = np.zeros(m, dtype=np.complex128)
        np.add.at(rhs, faces, lambda_c * weights * values)
        return D, rhs

    def _hard_values(self, hard_faces, hard_values):
        """(m,) bool mask of the fixed faces and (m,) complex with their values (0 elsewhere)."""
        m = self.m
        hard = np.zeros(m, dtype=bool)
        x = np.zeros(m, dtype=np.complex128)
        if hard_faces is None or not len(hard_faces):
            return hard, x
        hf = np.asarray(hard_faces, dtype=np.int64).ravel()
        hv = np.asarray(hard_values, dtype=np.complex128).ravel() if hard_values is not None else None
        if hv is None or len(hv) != len(hf):
            raise ValueError(
                f"hard_values must have one value per hard face ({len(hf)}), got "
                f"{None if hv is None else len(hv)}"
            )
        if hf.min() < 0 or hf.max() >= m:
            raise ValueError("hard constraint face index out of range")
        if not np.all(np.isfinite(hv)) or np.any(np.abs(hv) == 0):
            raise ValueError("hard constraint values must be finite and non-zero")
        hard[hf] = True
        x[hf] = hv
        return hard, x

    def _free_faces(self, keep, D, hard, active):
        """Components of the active face graph (through kept edges) and the faces to solve for:
        a component with no soft or hard constraint gets the smoothest field instead of the
        trivial zero. Returns (component per face, constrained per component, free faces)."""
        m = self.m
        gr = sp.coo_matrix((np.ones(keep.sum()), (self.f[keep], self.g[keep])), shape=(m, m))
        n_comp, comp = connected_components(gr, directed=False)
        constrained = np.zeros(n_comp, dtype=bool)
        constrained[comp[(D > 0) & active]] = True
        constrained[comp[hard]] = True
        return comp, constrained, active & ~hard & constrained[comp]

    def _solve_free(self, keep, lambda_s, free, D, rhs, hard, x) -> np.ndarray:
        """The free faces' values: ``(lambda_s L + D) x = rhs - L_fh x_h`` (CrossLift eq.
        powerfields with the hard faces eliminated), factored once per system and reused."""
        # the smoothness matrix depends only on the kept edges and lambda_s: reuse it
        lkey = (keep.tobytes(), float(lambda_s))
        if self._L_key != lkey:
            self._L, self._L_key = self._matrix(keep, lambda_s), lkey
        L = self._L
        idx = np.flatnonzero(free)
        # Slicing a 100k-face CSR matrix twice costs more than the rest of the assembly,
        # so skip it in the common case where every face is free.
        A = L if len(idx) == self.m else L[idx][:, idx]
        A = A + sp.diags(D[idx])
        b = rhs[idx]
        if np.any(hard):
            hidx = np.flatnonzero(hard)
            b = b - L[idx][:, hidx] @ x[hidx]
        # A tiny ridge keeps components with a flat (holonomy-free) connection and only
        # hard constraints far away well posed; 1e-12 relative changes nothing else.
        ridge = 1e-12 * max(float(np.abs(A.diagonal()).max()), 1e-300)
        A = A + sp.diags(np.full(len(idx), ridge))
        key = (self.backend, keep.tobytes(), free.tobytes(), D[idx].tobytes(), lambda_s)
        if self._cache_key != key:
            # another constraint set on the same free faces has the same pattern: the last
            # factorization lends its symbolic analysis (CHOLMOD; a large share of a factorization)
            self._cache = HermitianSolver(A, self.backend, reuse=self._cache)
            self._cache_key = key
        assert self._cache is not None  # made above for this key or an earlier call's
        return self._cache.solve(b)

    def _normalise(self, x, hard, active, keep, zero_tol):
        """Unit power values (Knöppel et al. 2013: normalise the solution per face); faces whose
        value is ~0 (relative to the RMS) take the transported mean of their neighbours."""
        field = np.zeros(self.m, dtype=np.complex128)
        mag = np.abs(x)
        scale = np.sqrt(np.mean(mag[active] ** 2)) if np.any(active) else 0.0
        ok = active & (mag > zero_tol * scale) & (mag > 0)
        field[ok] = x[ok] / mag[ok]
        # hard constraints are met exactly, not up to the rounding of the normalisation
        unit_hard = hard & (np.abs(mag - 1) < 1e-12)
        field[unit_hard] = x[unit_hard]
        near_zero = np.flatnonzero(active & ~ok)
        if len(near_zero):
            field[near_zero] = self._fill_from_neighbours(field, near_zero, keep)
        return field, near_zero

    def _matrix(self, keep, lambda_s):
        f, g, w = self.f[keep], self.g[keep], lambda_s * self.w[keep]
        a, b = self.a[keep], self.b[keep]
        rows = np.concatenate([f, g, f, g])
        cols = np.concatenate([f, g, g, f])
        vals = np.concatenate([w + 0j, w + 0j, -w * np.conj(a) * b, -w * a * np.conj(b)])
        return sp.csr_matrix((vals, (rows, cols)), shape=(self.m, self.m))

    def _smoothest_on(self, cf: np.ndarray, keep, tol: float = 1e-8, unit=None) -> np.ndarray:
        """Smoothest field on the faces ``cf`` of one component (Knoeppel et al. 2013, Sec. 5).

        The eigenvector of the smallest eigenvalue of ``L x = lambda M x`` (``L`` the E_s
        matrix, ``M`` the face areas), found by inverse subspace iteration with the
        factorization of :class:`~crosslift.core.linsolve.HermitianSolver` (block solves; cheaper
        and more predictable here than ARPACK's shift-invert Lanczos, whose reorthogonalisation
        dominated), scaled to ``max |x| = 1``. ``unit`` is ``self._matrix(keep, 1.0)`` when the
        caller has it (a mesh of many components would build it once per component).
        """
        k_faces = len(cf)
        if k_faces == 1:
            return np.ones(1, dtype=np.complex128)
        L = self._matrix(keep, 1.0) if unit is None else unit
        if k_faces < self.m:
            L = L[cf][:, cf]
        mass = self.areas[cf] / self.areas[cf].mean()
        M = sp.diags(mass)
        # A small negative shift makes L - sigma M positive definite even when the smallest
        # eigenvalue is 0 (a flat or developable component).
        sigma = -1e-6 * max(float(np.abs(L.diagonal()).mean()), 1e-12)
        if k_faces <= 12:
            lam, vec = _dense_eigh(L, mass)
        else:
            solver = HermitianSolver(L - sigma * M, self.backend)

            def refactor(shift):
                try:
                    return HermitianSolver(L - shift * M, self.backend)
                except SolveError:
                    return None

            lam, vec = _subspace_iteration(L, mass, solver, p=min(4, k_faces - 1), tol=tol,
                                           refactor=refactor)
        order = np.argsort(lam)
        lam, vec = lam[order], vec[:, order]
        # Symmetric shapes (tori and spheres of revolution) have degenerate smallest eigenvalues,
        # and an arbitrary vector of that eigenspace can vanish somewhere (spurious
        # singularities). Among the smoothest fields take the one closest to unit length:
        # alternate between normalising per face and projecting back onto the eigenspace.
        scale = max(abs(lam[0]), 1e-9 * float(abs(L.diagonal()).mean()), 1e-300)
        cluster = lam <= lam[0] + 1e-6 * scale + 1e-9 * abs(lam[0])
        Z = vec[:, cluster]
        w = np.sqrt(mass)[:, None]
        U, s, _ = np.linalg.svd(w * Z, full_matrices=False)
        U = U[:, s > 1e-8 * s[0]]
        v = Z[:, 0]
        if U.shape[1] > 1:
            for _ in range(50):
                target = v / np.maximum(np.abs(v), 1e-300)
                v = (U @ (U.conj().T @ (w[:, 0] * target))) / w[:, 0]
        return v / max(np.abs(v).max(), 1e-300)

    def _fill_from_neighbours(self, field, faces, keep):
        """Transported mean of the unit neighbours of each face (1 where there are none)."""
        acc = np.zeros(self.m, dtype=np.complex128)
        f, g = self.f[keep], self.g[keep]
        a, b = self.a[keep], self.b[keep]
        # value of g seen in f's frame: F_g * b / a (from a F_f = b F_g)
        np.add.at(acc, f, field[g] * b / a)
        np.add.at(acc, g, field[f] * a / b)
        out = acc[faces]
        mag = np.abs(out)
        return np.where(mag > 1e-12, out / np.where(mag > 0, mag, 1), 1.0 + 0j)


def _subspace_iteration(L, mass, solver, p: int = 4, max_iter: int = 200, tol: float = 1e-10,
                        refactor=None):
    """Smallest ``p`` eigenpairs of ``L x = lambda diag(mass) x`` by inverse subspace iteration.

    Each step solves ``(L - sigma M) Y = M X`` for the whole block (``solver`` holds that
    factorization), M-orthonormalises ``Y`` and takes the Rayleigh-Ritz vectors of ``L`` in its
    span. The start block is fixed, so the result is deterministic. Stops when the Ritz values
    of the first half of the block change by less than ``tol`` (relative).

    Convergence goes as ``(lambda_1 - sigma) / (lambda_{p+1} - sigma)`` per step, slow for a
    shift far below ``lambda_1``. So after a few steps, ``refactor(sigma)`` (when given) is asked
    for a solver with the shift ``0.8`` times the Ritz estimate of ``lambda_1`` (an upper bound,
    hence usually still below ``lambda_1``); it returns None where that factorization fails
    (the shift passed ``lambda_1``), and the old solver is kept.

    Returns
    -------
    lam : (p,) float64, ascending
    vec : (k, p) complex128, M-orthonormal
    """
    k = len(mass)
    rng = np.random.default_rng(12345)
    X = rng.standard_normal((k, p)) + 1j * rng.standard_normal((k, p))
    X[:, 0] = 1.0
    prev = None
    q = max(1, p // 2)
    for it in range(max_iter):
        Y = solver.solve(mass[:, None] * X)
        G = (Y.conj().T * mass) @ Y
        g, U = np.linalg.eigh(G)
        keep = g > 1e-14 * g.max()
        Q = Y @ (U[:, keep] / np.sqrt(g[keep]))
        H = Q.conj().T @ (L @ Q)
        lam, W = np.linalg.eigh(0.5 * (H + H.conj().T))
        X = Q @ W
        if prev is not None and len(prev) == len(lam):
            # the block can lose columns (a tiny or exactly flat component): compare what is left
            qq = min(q, len(lam))
            scale = max(abs(lam[qq - 1]), 1e-300)
            if np.max(np.abs(lam[:qq] - prev[:qq])) <= tol * scale:
                break
        prev = lam
        if it == 3 and refactor is not None and lam[0] > 0:
            better = refactor(0.8 * lam[0])
            if better is not None:
                solver = better
    return lam, X


def _dense_eigh(L, mass):
    """All eigenpairs of ``L x = lambda diag(mass) x`` for a tiny component."""

    return scipy.linalg.eigh(L.toarray(), np.diag(mass))


def power_field(V: np.ndarray, F: np.ndarray, faces: np.ndarray | None = None, values: np.ndarray | None = None,
                weights: np.ndarray | None = None, n: int = 4, **kw: Any) -> PowerFieldResult:
    """One-shot :meth:`PowerFieldSolver.solve` (see there for the parameters)."""
    return PowerFieldSolver(V, F, n=n, backend=kw.pop("backend", "auto")).solve(faces, values, weights, **kw)


def smoothest_field(V: np.ndarray, F: np.ndarray, n: int = 4, **kw: Any) -> PowerFieldResult:
    """The smoothest unit n-RoSy power field (Knoeppel et al. 2013), per connected component."""
    return power_field(V, F, n=n, **kw)


def rosy_angle_difference(a: np.ndarray, b: np.ndarray, n: int = 4) -> np.ndarray:
    """Angle between two n-RoSy given as power values, in radians, in ``[0, pi/n]``."""
    return np.abs(np.angle(a * np.conj(b))) / n
