"""Extrinsic smoothness of face-based n-RoSy fields (Instant Meshes, Jakob et al. 2015, Sec. 4).

The power-field solve (:mod:`crosslift.field.power_field`) compares two neighbouring crosses
after unfolding one face onto the other about their shared edge (the intrinsic, Levi-Civita
comparison): a cross at 45 degrees to a fold costs as little as one along it. Instant Meshes and
QuadriFlow compare the crosses in space instead: with ``o_f`` the unit representative of face
``f`` (a tangent vector) and ``R_k`` the rotation by ``2 pi k / n`` about the face normal, the
energy of an interior edge is

    ``w_e min_{k, l} |R_k o_f - R_l o_g|^2 = w_e (2 - 2 max_{k, l} <R_k o_f, R_l o_g>)``,

which is zero across a fold only for a cross with an arm along the fold, so the field turns to
the principal curvature directions where the surface bends in one direction (cylinders, tubes)
with nothing telling it to. ``w_e`` are the dual-edge weights of the power-field solve, and soft
alignment constraints enter as ``lambda_c w_c min_k |u_f - omega^k u_c|^2`` (``u_c`` the n-th
root of the target power): for small angles both terms are 1/n^2 of the power-field terms, so
the balance of ``lambda_s`` and ``lambda_c`` is the same as in the power-field solve.

The energy is not quadratic (the matching ``k, l`` is discrete and ``|o_f| = 1``); it is lowered
by Gauss-Seidel sweeps as in Instant Meshes: each face takes the normalised weighted sum of its
neighbours' best-matching representatives projected into its plane, which is the exact minimiser
over that face with the others fixed. Faces are updated by colour classes of a proper colouring
of the face graph (at most four colours for triangles), so a class updates at once, vectorised,
and no sweep can raise the energy. Gauss-Seidel moves smooth modes slowly on a fine mesh (Instant
Meshes uses a hierarchy); here it starts from the intrinsic field, which is smooth already, and
up to ``linear_steps`` linearised steps may come first: the quadratic energy of the current
matching, relaxed (``|o_f|`` free, as the power-field solve relaxes ``|F_f| = 1``), solved over
the whole mesh with a proximal term, then normalised; a step is kept only if it lowers the
energy, and the first that does not ends them.

On a triangle mesh every fold sits on one edge, so the energy pulls each cross towards the edges
with the largest dihedral angles, a bias of the triangulation that a fine scan has everywhere.
With ``normal_length`` the crosses are compared through face bases turned onto normals smoothed
over that length (the pipeline uses one quad edge), so the folds the energy sees are those of the
surface at the quad scale. The local descent keeps the singularities the starting field has, up
to pairs it creates or removes; it does not look for a field with fewer of them (measured in
benchmarks/README.md, "Extrinsic smoothness").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from crosslift.core.geometry import dual_edge_weights, face_areas, tangent_basis
from crosslift.core.linsolve import HermitianSolver
from crosslift.core.topology import EdgeTopology, edge_topology


@dataclass
class ExtrinsicResult:
    """Result of :meth:`ExtrinsicSmoother.smooth`.

    Attributes
    ----------
    power : (m,) complex128
        Unit power field ``u^n`` in the face bases (the representation of
        :class:`crosslift.field.power_field.PowerFieldResult`).
    energy : list of float
        The extrinsic energy before the first sweep and after every sweep (non-increasing).
    sweeps : int
    converged : bool
        The energy drop of the last sweep was below the tolerance.
    colors : int
        Colour classes of the face graph.
    """

    power: np.ndarray
    energy: list = field(default_factory=list)
    sweeps: int = 0
    converged: bool = False
    colors: int = 0
    linear_steps: int = 0


def color_faces(face_a: np.ndarray, face_b: np.ndarray, m: int, seed: int = 0) -> np.ndarray:
    """A proper colouring of the graph with edges ``face_a[i] -- face_b[i]`` on ``m`` nodes.

    Jones-Plassmann: in every round each uncoloured node whose random priority beats those of its
    uncoloured neighbours takes the smallest colour none of its neighbours has; those nodes are
    pairwise non-adjacent, so a round is one vectorised step. At most ``max degree + 1`` colours.
    """
    a = np.r_[face_a, face_b].astype(np.int64)
    b = np.r_[face_b, face_a].astype(np.int64)
    prio = np.random.default_rng(seed).permutation(m)
    color = np.full(m, -1, dtype=np.int64)
    while np.any(color < 0):
        open_b = color[b] < 0
        best = np.full(m, -1, dtype=np.int64)
        np.maximum.at(best, a[open_b], prio[b[open_b]])
        pick = (color < 0) & (prio > best)
        used = np.zeros(m, dtype=np.int64)
        done_b = ~open_b
        np.bitwise_or.at(used, a[done_b], np.left_shift(1, color[b[done_b]]))
        free = ~used & (used + 1)  # the lowest colour not used around
        color[pick] = np.log2(free[pick]).astype(np.int64)
    return color


class ExtrinsicSmoother:
    """The extrinsic energy of a mesh's face fields and its minimisation.

    Parameters
    ----------
    V : (v, 3) float64
    F : (m, 3) int64
    n : int
        Symmetry order, even (2: line fields, 4: crosses, 6).
    topo : EdgeTopology, optional
    seed : int
        Seed of the colouring's priorities.
    normal_length : float, optional
        Compare the crosses through normals smoothed over this length (world units, a screened
        smoothing) instead of the face normals: each face's basis is turned by the least rotation
        onto the plane of its smoothed normal, and the energy sees the folds at that scale, not
        the dihedral angles of single triangle edges (which on a fine scan are mostly noise).
        None: the face normals (Instant Meshes' energy on the faces themselves).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, n: int = 4, topo: EdgeTopology | None = None, seed: int = 0,
                 backend: str = "auto", normal_length: float | None = None) -> None:
        if int(n) < 2 or int(n) % 2:
            raise ValueError(f"the extrinsic energy needs an even symmetry order, got {n}")
        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        self.n = int(n)
        self.backend = backend
        self.m = len(self.F)
        self.topo = topo if topo is not None else edge_topology(self.F, len(self.V))
        self.bx, self.by, self.normals = tangent_basis(self.V, self.F)
        self.areas = face_areas(self.V, self.F)
        ei = np.flatnonzero(self.topo.interior)
        f, g = self.topo.edge_faces[ei, 0], self.topo.edge_faces[ei, 1]
        self.f, self.g = f, g
        self.w = dual_edge_weights(self.V, self.F, self.topo, self.areas)
        # every interior edge seen from both faces ("sides"): side i updates face a[i] from b[i]
        self.a, self.b = np.r_[f, g], np.r_[g, f]
        self.sw = np.r_[self.w, self.w]
        # the 2x2 map from the basis of b into the plane of a (orthogonal projection)
        A = B = (self.bx, self.by)
        if normal_length is not None:
            A = B = _turned_bases(self.bx, self.by, self.normals,
                                  smoothed_normals(self.normals, self.areas, f, g, self.w, normal_length, backend))
        self.M = np.stack([[np.einsum("ij,ij->i", A[r][self.a], B[c][self.b]) for c in range(2)]
                           for r in range(2)])  # (2, 2, sides)
        self.colors = color_faces(f, g, self.m, seed)
        self.n_colors = int(self.colors.max()) + 1 if self.m else 0
        # per colour: the sides that update its faces, and its faces
        self.by_color = [(np.flatnonzero(self.colors[self.a] == c), np.flatnonzero(self.colors == c))
                         for c in range(self.n_colors)]
        # the representatives of b that are not negatives of each other: R_l for l < n/2
        self.rot = np.exp(2j * np.pi * np.arange(self.n // 2) / self.n)

    # ------------------------------------------------------------------ representation

    def representatives(self, power: np.ndarray) -> np.ndarray:
        """Unit n-th roots ``u`` of the power values (the one of smallest argument)."""
        power = np.asarray(power, dtype=np.complex128)
        return np.exp(1j * np.angle(power) / self.n)

    def _candidates(self, u, sides):
        """(n/2, s) complex: the representatives ``R_l o_b`` of the other face, projected into
        the plane of face ``a`` and written in its basis."""
        ub = u[self.b[sides]]
        M = self.M[:, :, sides]
        # R_l o_b = cos(a_l) o_b + sin(a_l) (n_b x o_b); in b's basis n_b x (x, y) = (-y, x)
        x0, y0 = ub.real, ub.imag
        c0 = (M[0, 0] * x0 + M[0, 1] * y0) + 1j * (M[1, 0] * x0 + M[1, 1] * y0)
        c1 = (-M[0, 0] * y0 + M[0, 1] * x0) + 1j * (-M[1, 0] * y0 + M[1, 1] * x0)
        return self.rot.real[:, None] * c0[None] + self.rot.imag[:, None] * c1[None]

    def _best(self, ua, cand):
        """The rotation ``omega^-k c_l`` of the candidates closest to ``ua`` (largest dot product
        ``Re(conj(ua) t)``, the 3D dot product of the matched pair) and that dot product."""
        rel = np.conj(ua)[None] * cand
        k = np.round(np.angle(rel) * self.n / (2 * np.pi))
        t = cand * np.exp(-2j * np.pi * k / self.n)
        dot = (np.conj(ua)[None] * t).real
        pick = np.argmax(dot, axis=0)
        cols = np.arange(cand.shape[1])
        return t[pick, cols], dot[pick, cols]

    def _constraint_targets(self, u, faces, values):
        """The rotation of each constraint's representative (length ``|F*|``) closest to the face's
        current representative, and their dot product."""
        uc = np.abs(values) * np.exp(1j * np.angle(values) / self.n)
        t, dot = self._best(u[faces], uc[None])
        return t, dot

    # ------------------------------------------------------------------ energy

    def energy(self, power: np.ndarray, faces: np.ndarray | None = None, values: np.ndarray | None = None,
               weights: np.ndarray | None = None, lambda_s: float = 1.0, lambda_c: float = 1.0) -> float:
        """``lambda_s sum_e w_e min |R_k o_f - R_l o_g|^2 + lambda_c sum_c w_c min_k |u_f -
        omega^k u_c|^2`` of a unit power field."""
        u = self.representatives(power)
        half = np.arange(len(self.f))  # the sides seen from edge_faces[:, 0]: each edge once
        _, dot = self._best(u[self.a[half]], self._candidates(u, half))
        e = lambda_s * float(np.sum(self.w * (2.0 - 2.0 * dot)))
        faces, values, weights = _constraints(faces, values, weights)
        if len(faces):
            _, dc = self._constraint_targets(u, faces, values)
            e += lambda_c * float(np.sum(weights * (1.0 + np.abs(values) ** 2 - 2.0 * dc)))
        return e

    # ------------------------------------------------------------------ minimisation

    def sweep(self, u, faces, values, weights, lambda_s, lambda_c, fixed):
        """One Gauss-Seidel sweep over the colour classes (in place on ``u``)."""
        for c in range(self.n_colors):
            sides, members = self.by_color[c]
            t, _ = self._best(u[self.a[sides]], self._candidates(u, sides))
            acc = _sum_at(self.a[sides], lambda_s * self.sw[sides] * t, self.m)
            sel = np.flatnonzero(self.colors[faces] == c)
            if len(sel):
                tc, _ = self._constraint_targets(u, faces[sel], values[sel])
                acc += _sum_at(faces[sel], lambda_c * weights[sel] * tc, self.m)
            upd = members[~fixed[members]]
            mag = np.abs(acc[upd])
            upd, mag = upd[mag > 1e-300], mag[mag > 1e-300]
            u[upd] = acc[upd] / mag
        return u

    def smooth(self, power: np.ndarray, faces: np.ndarray | None = None, values: np.ndarray | None = None,
               weights: np.ndarray | None = None, *, lambda_s: float = 1.0, lambda_c: float = 1.0,
               hard_faces: np.ndarray | None = None, sweeps: int = 200, tol: float = 1e-5, linear_steps: int = 0,
               step_length: float | None = None, min_gain: float = 0.01) -> ExtrinsicResult:
        """Lower the extrinsic energy from the unit power field ``power``.

        Parameters
        ----------
        power : (m,) complex
            Starting field (e.g. the intrinsic solve's :attr:`PowerFieldResult.field`).
        faces, values, weights : soft constraints as in :meth:`PowerFieldSolver.solve`.
        hard_faces : faces that keep their starting value (sharp edges).
        sweeps : int
            Most Gauss-Seidel sweeps.
        tol : float
            Stop when a sweep lowers the energy by less than ``tol`` times the energy.
        linear_steps : int
            Linearised whole-mesh steps before the sweeps (see the module docstring).
        step_length : float, optional
            How far (world units) one linearised step moves the field (default: ten mean edge
            lengths); see :meth:`linear_step`.
        min_gain : float
            The linearised steps end after one that lowered the energy by less than this share.
        """
        u = self.representatives(power)
        faces, values, weights = _constraints(faces, values, weights)
        fixed = np.zeros(self.m, dtype=bool)
        if hard_faces is not None and len(hard_faces):
            fixed[np.asarray(hard_faces, dtype=np.int64)] = True
        args = (faces, values, weights, lambda_s, lambda_c)
        energy = [self.energy(u ** self.n, *args)]
        done = 0
        for _ in range(int(linear_steps)):
            trial = self.linear_step(u, *args, fixed, step_length)
            e = self.energy(trial ** self.n, *args)
            if not e < energy[-1]:
                break
            u, done = trial, done + 1
            energy.append(e)
            if e > (1.0 - min_gain) * energy[-2]:
                break  # not worth another factorization: the sweeps do the rest
        start = len(energy)
        converged = False
        for _ in range(int(sweeps)):
            u = self.sweep(u, *args, fixed)
            energy.append(self.energy(u ** self.n, *args))
            # relative to the energy now, with a floor for a field that reaches zero (a cylinder)
            if energy[-2] - energy[-1] <= tol * max(energy[-1], 1e-12 * energy[0], 1e-300):
                converged = True
                break
        return ExtrinsicResult(u ** self.n, energy, len(energy) - start, converged, self.n_colors, done)

    def _step_length(self, step_length):
        if step_length is None:  # ten mean edge lengths
            return 10.0 * float(np.sqrt(np.mean(self.areas) * 4 / np.sqrt(3)))
        if not (np.isfinite(step_length) and step_length > 0):
            raise ValueError(f"the step length must be a positive number, got {step_length}")
        return float(step_length)

    def linear_step(self, u, faces, values, weights, lambda_s, lambda_c, fixed, step_length=None):
        """Minimise the quadratic energy of the current matching with ``|o_f|`` free plus
        ``sum_f A_f / step_length^2 |x_f - u_f|^2`` over the whole mesh (real 2m unknowns), then
        normalise: an implicit step that moves the field over about ``step_length`` at once,
        where a sweep moves it over about a face."""
        half = np.arange(len(self.f))
        cand = self._candidates(u, half)
        ua = u[self.a[half]]
        rel = np.conj(ua)[None] * cand
        k = np.round(np.angle(rel) * self.n / (2 * np.pi))
        dot = (np.conj(ua)[None] * cand * np.exp(-2j * np.pi * k / self.n)).real
        pick = np.argmax(dot, axis=0)
        cols = np.arange(len(half))
        # matched pair: R_k o_f against R_l o_g, i.e. the map x_g -> omega^-k P_f R_l x_g
        # (real-linear, a 2x2 block B): energy w (|x_f|^2 + |x_g|^2 - 2 x_f^T B x_g)
        rl = self.rot[pick]
        rk = np.exp(-2j * np.pi * k[pick, cols] / self.n)
        B = _blocks(self.M[:, :, half], rl, rk)
        mu = self.areas / self._step_length(step_length) ** 2
        D = np.bincount(faces, weights=lambda_c * weights, minlength=self.m)
        diag = lambda_s * (np.bincount(self.f, self.w, self.m) + np.bincount(self.g, self.w, self.m)) + D + mu
        H = _assemble(self.f, self.g, lambda_s * self.w, B, diag, self.m)
        rhs = np.zeros(self.m, dtype=np.complex128)
        if len(faces):
            tc, _ = self._constraint_targets(u, faces, values)
            rhs = _sum_at(faces, lambda_c * weights * tc, self.m)
        rhs += mu * u
        r = np.r_[rhs.real, rhs.imag]
        free = np.r_[~fixed, ~fixed]
        x = np.r_[u.real, u.imag]
        if np.any(~free):
            r = r - H[:, ~free] @ x[~free]
        x[free] = HermitianSolver(H[free][:, free], self.backend).solve(r[free])
        z = x[: self.m] + 1j * x[self.m:]
        mag = np.abs(z)
        ok = mag > 1e-12
        out = u.copy()
        out[ok] = z[ok] / mag[ok]
        return out


def _blocks(M, rl, rk):
    """(2, 2, k) real blocks of ``x -> rk * (M (rl * x))`` (complex factors as rotations)."""
    def rot(z):
        return np.stack([[z.real, -z.imag], [z.imag, z.real]])
    R1, R2 = rot(rl), rot(rk)
    return np.einsum("ijk,jlk,lpk->ipk", R2, M, R1)


def _assemble(f, g, w, B, diag, m):
    """The (2m, 2m) symmetric matrix of ``sum w (|x_f|^2 + |x_g|^2 - 2 x_f^T B x_g)`` (its
    diagonal given) in the layout ``[real parts, imaginary parts]``."""
    rows, cols = [np.r_[np.arange(m), np.arange(m) + m]], [np.r_[np.arange(m), np.arange(m) + m]]
    vals = [np.r_[diag, diag]]
    for i in range(2):
        for j in range(2):
            rows += [f + i * m, g + j * m]
            cols += [g + j * m, f + i * m]
            vals += [-w * B[i, j], -w * B[i, j]]
    return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(2 * m, 2 * m)).tocsr()


def smoothed_normals(normals, areas, f, g, w, length, backend="auto"):
    """Unit face normals smoothed over ``length``: ``(L + A / length^2) x = A / length^2 n`` per
    coordinate, with the dual-edge Laplacian ``L`` of the face graph (edges ``f -- g``, weights
    ``w``), then normalised (a face whose smoothed normal vanished keeps its own)."""
    if not (np.isfinite(length) and length > 0):
        raise ValueError(f"the normal smoothing length must be a positive number, got {length}")
    m = len(normals)
    L = sp.coo_matrix((np.r_[w, w, -w, -w], (np.r_[f, g, f, g], np.r_[f, g, g, f])), shape=(m, m))
    s = areas / float(length) ** 2
    x = HermitianSolver((L + sp.diags(s)).tocsr(), backend).solve(s[:, None] * normals)
    mag = np.linalg.norm(x, axis=1)
    ok = mag > 1e-12 * max(float(mag.max(initial=0.0)), 1e-300)
    out = normals.copy()
    out[ok] = x[ok] / mag[ok, None]
    return out


def _turned_bases(bx, by, n, target):
    """``bx``, ``by`` turned by the least rotation taking each ``n`` to ``target`` (Rodrigues)."""
    axis = np.cross(n, target)
    sin = np.linalg.norm(axis, axis=1)
    cos = np.einsum("ij,ij->i", n, target)
    k = np.divide(axis, sin[:, None], out=np.zeros_like(axis), where=sin[:, None] > 1e-15)

    def turn(v):
        kv = np.einsum("ij,ij->i", k, v)[:, None]
        return v * cos[:, None] + np.cross(k, v) * sin[:, None] + k * kv * (1 - cos[:, None])
    return turn(bx), turn(by)


def _sum_at(index, values, m):
    """``np.add.at`` for complex values, by two bincounts (several times faster)."""
    return (np.bincount(index, values.real, minlength=m)
            + 1j * np.bincount(index, values.imag, minlength=m))


def _constraints(faces, values, weights):
    faces = np.zeros(0, np.int64) if faces is None else np.asarray(faces, dtype=np.int64).ravel()
    values = np.zeros(0, complex) if values is None else np.asarray(values, dtype=np.complex128).ravel()
    weights = np.ones(len(faces)) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    if not (len(faces) == len(values) == len(weights)):
        raise ValueError(f"faces, values and weights must have the same length, got {len(faces)}, "
                         f"{len(values)}, {len(weights)}")
    return faces, values, weights


def extrinsic_field(V: np.ndarray, F: np.ndarray, power: np.ndarray, faces: np.ndarray | None = None,
                    values: np.ndarray | None = None, weights: np.ndarray | None = None, n: int = 4,
                    **kw: Any) -> ExtrinsicResult:
    """One-shot :meth:`ExtrinsicSmoother.smooth` (see there for the parameters)."""
    seed = kw.pop("seed", 0)
    return ExtrinsicSmoother(V, F, n, topo=kw.pop("topo", None), seed=seed).smooth(power, faces, values, weights, **kw)
