"""A working mesh for the quad stages whose resolution follows the quads, not the input.

The seamless parameterization costs far more than linearly in the number of triangles (its
integer unknowns grow with the length of the cut graph, in edges), while the quads only need a
few triangles each. For a large input the quad stages therefore run on a simplified copy:

1. **Simplify** (:func:`simplify_mesh`) to ``triangles_per_quad`` triangles per target quad
   with quadric edge collapses (Garland-Heckbert). ``fast-simplification`` (MIT) keeps sharp
   edges and, with ``preserve_border``, the boundary, and is fast, but leaves many slivers
   (triangles with an angle below 10 degrees), which cost the quads quality; libigl's ``qslim``
   leaves few and gives the full-resolution quads but is many times slower
   (benchmarks/README.md, "Choices, measured"). So the first simplifier, ``fast-then-qslim``, does the bulk
   of the collapses with the fast one, down to 4 times the target, and the last ones with
   qslim. Zero-area triangles (two vertices placed on one point) are opened by moving their
   vertices to the mean of their neighbours on the input surface. A result is accepted only
   with the input's topology (Euler characteristic, components, boundary loops) and no
   degenerate triangle; otherwise the next simplifier is tried: ``fast-simplification``,
   ``qslim``, then libigl's ``decimate`` (shortest edges: topology-safe, loses sharp edges).
   The accepted mesh is smoothed tangentially on the input (:func:`smooth_working`, three
   rounds, boundary and sharp edges fixed): collapses leave needles, on which the field turns
   by chance (a subdivided fertility lost much of its mean SJ without). The comparison is in
   ``benchmarks/README.md`` (section Scale).
2. **Transfer the field** (:func:`transfer_field`): every input face adds its cross, carried
   to the working face under its centroid by the rotation between the two normals (discrete
   parallel transport across nearly parallel planes), as an area-weighted power ``u^4``; the
   sum per working face is normalised. Working faces that no input centroid lands on take the
   cross of the input face closest to their own centroid.
3. After extraction, **project** the quad vertices onto the input surface
   (:func:`project_to_surface`, one libigl AABB tree).

Where the input is already small the working mesh is not made: nothing changes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import igl
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from crosslift.core.geometry import Basis, face_areas, tangent_basis, to_complex, to_world
from crosslift.core.topology import edge_topology
from crosslift.errors import DependencyError, MeshError
from crosslift.field.constraints import sharp_edges
from crosslift.mesh.repair import repair_mesh
from crosslift.mesh.simplify import decimate
from crosslift.mesh.types import Mesh
from crosslift.quad.relax import ClosestPoints

__all__ = ["WorkingMesh", "working_face_count", "simplify_mesh", "tried_line", "transfer_field", "project_to_surface",
           "topology_signature", "quad_count", "TRIANGLES_PER_QUAD", "METHODS"]

# benchmarks/scale.py --quality (the 16 benchmark meshes): 4 triangles per quad keep the quads
# of the full-resolution path within the bounds asked (benchmarks/README.md, "Working mesh against
# full resolution"); 8 cost twice the solve
TRIANGLES_PER_QUAD = 4
METHODS = ("fast-then-qslim", "fast-simplification", "qslim", "decimate")


@dataclass
class WorkingMesh:
    """A simplified copy of the input for the quad stages.

    Attributes
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    method : str, the simplifier that made it
    tried : list of str, what each simplifier gave before (rejected ones and why)
    singularities : (int, int), the field's singular vertices on the input and on this mesh
    """

    V: np.ndarray
    F: np.ndarray
    method: str
    tried: list = field(default_factory=list)
    #: singular vertices of the field on the input and on this mesh (when counted)
    singularities: tuple = ()


def working_face_count(n_quads: float, triangles_per_quad: float = TRIANGLES_PER_QUAD) -> int:
    """Triangles of the working mesh for about ``n_quads`` quads."""
    return int(max(2000, round(triangles_per_quad * n_quads)))


def topology_signature(V: np.ndarray, F: np.ndarray) -> tuple[int, int, int]:
    """(Euler characteristic, connected components, boundary loops) of a triangle mesh."""

    F = np.asarray(F, dtype=np.int64)
    topo = edge_topology(F, len(V))
    used = np.unique(F)
    chi = len(used) - len(topo.edges) + len(F)
    e = topo.edges
    n = len(V)
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    n_comp, label = connected_components(g, directed=False)
    n_comp = len(np.unique(label[used]))
    be = e[topo.boundary]
    loops = 0
    if len(be):
        gb = coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n))
        _, lb = connected_components(gb, directed=False)
        loops = len(np.unique(lb[np.unique(be)]))
    return int(chi), int(n_comp), int(loops)


def _open_degenerate(V, F, closest, tol, rounds: int = 10):
    """Move the vertices of zero-area triangles to the mean of their neighbours, on the input
    surface (``closest``), until no triangle is below ``tol`` (twice the area)."""
    V = V.copy()
    topo = edge_topology(F, len(V))
    e = topo.edges
    for _ in range(rounds):
        a2 = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
        bad = a2 <= tol
        if not bad.any():
            return V, 0
        move = np.zeros(len(V), dtype=bool)
        move[F[bad].ravel()] = True
        s = np.zeros_like(V)
        c = np.zeros(len(V))
        for a, b in ((0, 1), (1, 0)):
            np.add.at(s, e[:, a], V[e[:, b]])
            np.add.at(c, e[:, a], 1.0)
        idx = np.flatnonzero(move)
        V[idx] = closest(s[idx] / np.maximum(c[idx], 1)[:, None])
    a2 = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    return V, int((a2 <= tol).sum())


def _simplify_with(method, V, F, target):
    if method == "fast-then-qslim":
        # the bulk of the collapses by the fast one, the last ones (which shape the triangles) by qslim
        if len(F) > 4 * target:
            V, F = decimate(V, F, 4 * target, compact=True)
        return _simplify_with("qslim", V, F, target)
    if method == "fast-simplification":
        Vw, Fw = decimate(V, F, target)
    else:

        fn = igl.qslim if method == "qslim" else igl.decimate
        out = fn(V, F.astype(np.int32), int(target))
        Vw, Fw = out[0], out[1]
    return np.asarray(Vw, dtype=np.float64), np.asarray(Fw, dtype=np.int64)


def tried_line(tried: list, method: str) -> str:
    """The line that says which simplifiers were passed over (and why) and which was used."""
    return f"working mesh: {'; '.join(tried)}; used {method}"


def simplify_mesh(V: np.ndarray, F: np.ndarray, target_faces: int, methods: Sequence[str] = METHODS,
                  closest: ClosestPoints | None = None, progress: Callable[[str], Any] | None = None) -> WorkingMesh:
    """Simplify ``(V, F)`` to about ``target_faces`` triangles, keeping its topology.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64, a repaired mesh (:func:`crosslift.mesh.repair_mesh`)
    target_faces : int
    methods : sequence of str, tried in this order (see :data:`METHODS`)
    closest : crosslift.quad.relax.ClosestPoints of the input, optional (made when needed)
    progress : callable(str), optional

    Returns
    -------
    WorkingMesh

    Raises
    ------
    MeshError
        No simplifier kept the topology (the caller then uses the input as it is).
    """

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    want = topology_signature(V, F)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    tol = 2e-12 * diag**2
    tried = []
    for method in methods:
        if method not in METHODS:
            raise ValueError(f"unknown simplifier '{method}'; use one of {', '.join(METHODS)}")
        try:
            Vw, Fw = _simplify_with(method, V, F, target_faces)
        except DependencyError as exc:
            tried.append(f"{method}: {exc}")
            continue
        if Fw.ndim != 2 or Fw.shape[1] != 3 or len(Fw) == 0:
            # libigl's qslim and decimate return empty arrays when they give up (e.g. on an
            # input they find not edge-manifold): the next simplifier is tried
            tried.append(f"{method}: returned no triangles")
            continue
        used = np.zeros(len(Vw), dtype=bool)
        used[Fw.ravel()] = True
        remap = np.cumsum(used) - 1
        Vw, Fw = Vw[used], remap[Fw]
        if closest is None:
            closest = ClosestPoints(V, F)
        Vw, n_bad = _open_degenerate(Vw, Fw, closest, tol)
        if n_bad:
            tried.append(f"{method}: {n_bad} zero-area triangles")
            continue
        got = topology_signature(Vw, Fw)
        if got != want:
            tried.append(f"{method}: topology (chi, components, boundary loops) {got}, input {want}")
            continue
        try:
            # no merging: two sheets close together must stay two sheets
            m = repair_mesh(Mesh(Vw, Fw), merge_tolerance=0.0)
        except MeshError as exc:
            tried.append(f"{method}: {exc}")
            continue
        if m.repairs or len(m.F) != len(Fw):
            tried.append(f"{method}: needed repairs ({'; '.join(m.repairs)})")
            continue
        if progress is not None and tried:
            progress(tried_line(tried, method))
        Vs = smooth_working(m.V, m.F, closest)
        # a vertex whose move folds or closes a triangle goes back (a few rounds: reverting one
        # can fold a neighbour)
        n0 = np.cross(m.V[m.F[:, 1]] - m.V[m.F[:, 0]], m.V[m.F[:, 2]] - m.V[m.F[:, 0]])
        for _ in range(10):
            n1 = np.cross(Vs[m.F[:, 1]] - Vs[m.F[:, 0]], Vs[m.F[:, 2]] - Vs[m.F[:, 0]])
            bad = (np.einsum("ij,ij->i", n0, n1) <= 0) | (np.linalg.norm(n1, axis=1) <= tol)
            if not bad.any():
                m.V = Vs
                break
            back = np.unique(m.F[bad])
            Vs[back] = m.V[back]
        return WorkingMesh(m.V, m.F, method, tried)
    raise MeshError("no simplifier kept the topology of the mesh (" + "; ".join(tried) + ")")


def _rotate_between(d, n_from, n_to):
    """Rotate vectors ``d`` (k, 3) by the smallest rotation taking unit ``n_from`` to ``n_to``."""
    axis = np.cross(n_from, n_to)
    s = np.linalg.norm(axis, axis=1)
    c = np.einsum("ij,ij->i", n_from, n_to)
    k = axis / np.maximum(s, 1e-300)[:, None]
    # Rodrigues: d cos + (k x d) sin + k (k . d)(1 - cos)
    kd = np.einsum("ij,ij->i", k, d)
    out = d * c[:, None] + np.cross(k, d) * s[:, None] + k * (kd * (1 - c))[:, None]
    return np.where((s > 1e-12)[:, None], out, d)


def _cross_directions(power, bx, by, n):
    """(m, 3) world direction of one branch of each face's n-RoSy (unit power field ``power``)."""
    return to_world(np.exp(1j * np.angle(power) / n), bx, by)


def _unit_powers(d, n_from, n_to, bx, by, n):
    """Directions ``d`` (k, 3) of faces with normals ``n_from`` turned into the faces with
    normals ``n_to`` and frames ``bx, by`` (the smallest rotation), as unit n-th powers."""
    z = to_complex(_rotate_between(d, n_from, n_to), bx, by)
    return (z / np.maximum(np.abs(z), 1e-300)) ** n


def carry_field_to_finer(Vc: np.ndarray, Fc: np.ndarray, power: np.ndarray, V: np.ndarray, F: np.ndarray, n: int = 4,
                         frames: Basis | None = None) -> np.ndarray:
    """Carry a unit n-RoSy power field from a coarser copy ``(Vc, Fc)`` to the finer mesh
    ``(V, F)`` it was made from: each face takes the cross of the copy face closest to its
    centre, turned into its plane. Cheaper than :func:`transfer_field` in this direction (one
    tree, of the copy, and one query per face). ``frames``: ``tangent_basis(V, F)`` when already
    computed."""
    Vc = np.asarray(Vc, dtype=np.float64)
    Fc = np.asarray(Fc, dtype=np.int64)
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    bxc, byc, nc = tangent_basis(Vc, Fc)
    bx, by, nrm = frames if frames is not None else tangent_basis(V, F)
    d = _cross_directions(power, bxc, byc, n)
    _, pick, _ = ClosestPoints(Vc, Fc).closest_faces(V[F].mean(axis=1))
    return _unit_powers(d[pick], nc[pick], nrm, bx, by, n)


def transfer_field(V: np.ndarray, F: np.ndarray, power: np.ndarray, Vw: np.ndarray, Fw: np.ndarray, n: int = 4,
                   closest_input: ClosestPoints | None = None) -> np.ndarray:
    """Carry a unit n-RoSy power field from ``(V, F)`` to the working mesh ``(Vw, Fw)``.

    Parameters
    ----------
    V, F : the input mesh; power : (m,) complex128 in its :func:`tangent_basis` frames
    Vw, Fw : the working mesh
    closest_input : ClosestPoints of (V, F), optional

    Returns
    -------
    (mw,) complex128 unit power field in the working mesh's face frames
    """

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    bx, by, nrm = tangent_basis(V, F)
    bxw, byw, nw = tangent_basis(Vw, Fw)
    d = _cross_directions(power, bx, by, n)
    # every input face into the working face under its centroid
    _, wf, _ = ClosestPoints(Vw, Fw).closest_faces(V[F].mean(axis=1))
    acc = np.zeros(len(Fw), dtype=np.complex128)
    np.add.at(acc, wf, face_areas(V, F) * _unit_powers(d, nrm, nw[wf], bxw[wf], byw[wf], n))
    weight = np.bincount(wf, weights=face_areas(V, F), minlength=len(Fw))
    # faces no centroid landed on (or whose crosses cancelled): the input cross nearest their centre
    empty = np.flatnonzero(np.abs(acc) <= 1e-3 * np.maximum(weight, 1e-300))
    if len(empty):
        tree = closest_input if closest_input is not None else ClosestPoints(V, F)
        _, fi, _ = tree.closest_faces(Vw[Fw[empty]].mean(axis=1))
        acc[empty] = _unit_powers(d[fi], nrm[fi], nw[empty], bxw[empty], byw[empty], n)
    return acc / np.maximum(np.abs(acc), 1e-300)


def project_to_surface(P: np.ndarray, closest: ClosestPoints) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (p, 3) on the input surface and the input face of each, (p,)."""
    _, fi, C = closest.closest_faces(P)
    return np.asarray(C, dtype=np.float64), fi


def quad_count(V: np.ndarray, F: np.ndarray, h: float) -> float:
    """Quads of edge ``h`` that cover the surface."""
    return float(face_areas(V, F).sum() / (h * h))



def smooth_working(Vw, Fw, closest, iterations: int = 3, feature_angle: float = 35.0):
    """Tangential smoothing of the working mesh on the input surface: every vertex off the
    boundary and off sharp edges moves to the mean of its neighbours, then onto the input.

    Quadric collapses leave needles (4 % of fertility's working triangles below 2 degrees),
    where the discrete field turns by chance: half of the spurious singularities sat on one."""

    Vw = np.asarray(Vw, dtype=np.float64).copy()
    topo = edge_topology(Fw, len(Vw))
    e = topo.edges
    fixed = np.zeros(len(Vw), dtype=bool)
    fixed[e[topo.boundary].ravel()] = True
    fixed[e[sharp_edges(Vw, Fw, feature_angle, topo)].ravel()] = True
    free = np.flatnonzero(~fixed)
    deg = np.bincount(e.ravel(), minlength=len(Vw)).astype(np.float64)
    for _ in range(iterations):
        s = np.zeros_like(Vw)
        np.add.at(s, e[:, 0], Vw[e[:, 1]])
        np.add.at(s, e[:, 1], Vw[e[:, 0]])
        Vw[free] = closest(s[free] / np.maximum(deg[free], 1)[:, None])
    return Vw
