"""Mirror planes of a mesh: finding one (``--symmetry x|y|z|auto``) and cutting the mesh along it.

A mirror-symmetric quad mesh is made by meshing one half and mirroring it. This module
holds the mesh side of that: :func:`mirror_plane` finds the plane (the area-weighted surface
centroid and principal axes, refined by matching mirrored points to the surface, an ICP on the
plane), :func:`mirror_error` says how far the mirror image of the surface lies from it (relative
to the bounding-box diagonal), and :func:`cut_along_plane` splits the triangles that cross the
plane so that the plane is a chain of mesh edges and keeps the positive half.

The centroid and the second moments are integrals over the surface (each triangle's exact
moments), not vertex averages, so that a symmetric shape with an asymmetric triangulation still
has its centroid on the mirror plane and a principal axis along its normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np

from crosslift.core.geometry import face_areas
from crosslift.errors import InputError

__all__ = [
    "DEFAULT_TOLERANCE",
    "SYMMETRY_CHOICES",
    "HalfMesh",
    "MirrorPlane",
    "closest_points",
    "cut_along_plane",
    "mirror_error",
    "mirror_plane",
    "reflect_points",
    "reflect_vectors",
    "surface_moments",
]

SYMMETRY_CHOICES = ("x", "y", "z", "auto")
AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
# mean distance of the mirrored surface from the surface, relative to the diagonal, up to which
# ``auto`` accepts a plane: it separates the shared meshes that are symmetric up to a pose from
# those that are not (benchmarks/README.md, "Mirror symmetry")
DEFAULT_TOLERANCE = 0.005


@dataclass
class MirrorPlane:
    """A mirror plane ``(p - point) . normal = 0`` and how well the mesh fits it.

    Attributes
    ----------
    point : (3,) float64
    normal : (3,) float64, unit
    label : str
        ``x``, ``y``, ``z`` (the axis asked for) or what ``auto`` found (``principal axis 1 (~x)``).
    error : float
        Area-weighted mean distance of the mirrored surface from the surface, over the diagonal.
    max_error : float
        The largest such distance over the diagonal.
    """

    point: np.ndarray
    normal: np.ndarray
    label: str
    error: float
    max_error: float

    def signed_distance(self, P) -> np.ndarray:
        return (np.asarray(P, dtype=np.float64).reshape(-1, 3) - self.point) @ self.normal

    def describe(self) -> str:
        n, p = self.normal, self.point
        return (f"{self.label}: normal ({n[0]:.4f}, {n[1]:.4f}, {n[2]:.4f}) through ({p[0]:.4g}, {p[1]:.4g}, "
                f"{p[2]:.4g}), mirror error {100 * self.error:.3g} % of the diagonal "
                f"(max {100 * self.max_error:.3g} %)")

    def to_dict(self) -> dict:
        return {"label": self.label, "point": [float(x) for x in self.point],
                "normal": [float(x) for x in self.normal], "error": float(self.error),
                "max_error": float(self.max_error)}


def reflect_points(P, point, normal) -> np.ndarray:
    """Mirror images (k, 3) of the points ``P`` (k, 3) in the plane through ``point`` with unit ``normal``."""
    P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
    return P - 2.0 * ((P - point) @ normal)[:, None] * normal


def reflect_vectors(D, normal) -> np.ndarray:
    """Mirror images (k, 3) of the vectors ``D`` (k, 3) (the plane's linear part)."""
    D = np.asarray(D, dtype=np.float64).reshape(-1, 3)
    return D - 2.0 * (D @ normal)[:, None] * normal


def surface_moments(V, F):
    """Area, centroid (3,) and covariance (3, 3) of the surface, integrated exactly per triangle.

    For a triangle of area A and corners a, b, c, the integral of ``x x^T`` over it is
    ``A / 12 (a a^T + b b^T + c c^T + s s^T)`` with ``s = a + b + c``.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    A = face_areas(V, F)
    total = float(A.sum())
    if not total > 0:
        raise InputError("the mesh has no area; a mirror plane needs a surface")
    T = V[F]
    centroid = (A[:, None] * T.mean(1)).sum(0) / total
    T = T - centroid
    S = T.sum(1)
    second = np.einsum("f,fki,fkj->ij", A, T, T) + np.einsum("f,fi,fj->ij", A, S, S)
    return total, centroid, second / (12.0 * total)


def _samples(V, F, max_samples: int):
    """Face centroids and areas, every ``step``-th face on a large mesh (deterministic)."""
    step = max(1, len(F) // max_samples)
    Fs = F[::step]
    return V[Fs].mean(1), face_areas(V, Fs)


def closest_points(V, F, P):
    """Distances (k,), closest faces (k,) int64 and closest points (k, 3) on ``(V, F)`` of ``P``."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    tree = igl.AABB()
    tree.init(V, F)
    d2, fi, C = tree.squared_distance(V, F, np.asarray(P, dtype=np.float64).reshape(-1, 3))
    return (np.sqrt(np.maximum(d2, 0.0)), np.asarray(fi, dtype=np.int64).ravel(),
            np.asarray(C, dtype=np.float64))


def _closest(V, F, P):
    d, _, C = closest_points(V, F, P)
    return d, C


def mirror_error(V, F, point, normal, max_samples: int = 20000) -> tuple[float, float]:
    """(mean, max) distance of mirrored face centroids from the surface, over the diagonal; the
    mean is area weighted."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    P, A = _samples(V, F, max_samples)
    d, _ = _closest(V, F, reflect_points(P, point, normal))
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    return float(np.average(d, weights=A) / diag), float(d.max() / diag)


def _refine(V, F, P, point, normal, rounds: int = 3):
    """ICP on the plane's offset: each sample ``p`` is paired with the surface point ``c`` closest
    to its mirror image; the pairs of a symmetric surface have their midpoints on the plane. The
    offset becomes the median of the midpoints, robust to the parts that are not symmetric. (The
    normal is left alone: the mean direction of ``p - c`` tilted the cow's plane and doubled its
    mirror error; the coordinate axes among the candidates serve modelled meshes better.)"""
    for _ in range(rounds):
        _, C = _closest(V, F, reflect_points(P, point, normal))
        mid = 0.5 * (P + C)
        point = point + float(np.median((mid - point) @ normal)) * normal
    return point, normal


def _axis_name(normal) -> str:
    k = int(np.argmax(np.abs(normal)))
    return "xyz"[k]


def mirror_plane(V, F, symmetry: str = "auto", tolerance: float = DEFAULT_TOLERANCE,
                 max_samples: int = 20000) -> MirrorPlane:
    """The mirror plane of ``--symmetry``.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    symmetry : ``x``, ``y``, ``z`` (a plane normal to that axis, its offset fitted) or ``auto``
        (the best of the planes through the surface centroid normal to the three principal axes
        and the three coordinate axes, each refined by :func:`_refine`).
    tolerance : float
        Largest mean mirror error (over the diagonal) ``auto`` accepts.

    Returns
    -------
    MirrorPlane

    Raises
    ------
    InputError
        An unknown ``symmetry``; with ``auto``, no plane within ``tolerance`` (the message says the
        best one and by how much it misses).
    """
    if symmetry not in SYMMETRY_CHOICES:
        raise InputError(f"--symmetry must be one of {', '.join(SYMMETRY_CHOICES)}, got {symmetry!r}")
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"--symmetry-tolerance must be a positive fraction of the diagonal, got {tolerance}")
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    _, centroid, cov = surface_moments(V, F)
    P, _ = _samples(V, F, max_samples)
    if symmetry in AXES:
        point, normal = _refine(V, F, P, centroid, AXES[symmetry])
        return MirrorPlane(point, normal, symmetry, *mirror_error(V, F, point, normal, max_samples))
    _, vecs = np.linalg.eigh(cov)
    # the normal's largest component positive: the kept half is the one on the + side of that axis
    vecs = vecs * np.sign(vecs[np.argmax(np.abs(vecs), axis=0), np.arange(3)])
    candidates = [(f"principal axis {k + 1} (~{_axis_name(vecs[:, k])})", vecs[:, k]) for k in range(3)]
    # the coordinate axes too: a modelled mesh is usually symmetric about one of them, and its
    # principal axes tilt when the two halves differ a little (a pose, a tail)
    candidates += list(AXES.items())
    best = None
    for label, axis in candidates:
        point, normal = _refine(V, F, P, centroid, axis)
        err = mirror_error(V, F, point, normal, max_samples)
        if best is None or err[0] < best.error:
            best = MirrorPlane(point, normal, label, *err)
    if best.error > tolerance:
        raise InputError(f"no mirror plane fits: the best ({best.label}) leaves the mirror image "
                         f"{100 * best.error:.2g} % of the diagonal off the surface, more than the tolerance "
                         f"{100 * tolerance:.2g} %; force one with --symmetry x|y|z or raise --symmetry-tolerance")
    return best


@dataclass
class HalfMesh:
    """The positive half of a mesh cut along a plane.

    Attributes
    ----------
    V : (n_h, 3) float64
        Vertices; those on the plane lie on it exactly (up to rounding).
    F : (m_h, 3) int64
        Triangles, oriented as the input.
    parent : (m_h,) int64
        Input face each triangle came from.
    on_plane : (n_h,) bool
        Vertices on the plane (snapped input vertices and the split points).
    plane_edges : (p, 2) int64
        Boundary edges of the half on the plane (a chain of mesh edges).
    other_boundary : (b, 2) int64
        The half's other boundary edges (the input's own boundary on this side).
    vertex_of : (n,) int64
        Half vertex of every input vertex (-1 where it is on the other side).
    split_keys, split_vertex : (c,) int64
        Input edges the plane split (``a * n + b`` with ``a < b``, sorted) and the half vertex
        of the split point on each.
    """

    V: np.ndarray
    F: np.ndarray
    parent: np.ndarray
    on_plane: np.ndarray
    plane_edges: np.ndarray
    other_boundary: np.ndarray
    vertex_of: np.ndarray | None = None
    split_keys: np.ndarray | None = None
    split_vertex: np.ndarray | None = None

    def map_edges(self, edges) -> np.ndarray:
        """Input edges (k, 2) (vertex pairs) as edges of the half: those on the + side as they
        are, those the plane split as their + piece; the others are left out."""
        E = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if len(E) == 0 or self.vertex_of is None:
            return np.zeros((0, 2), dtype=np.int64)
        n = len(self.vertex_of)
        a, b = self.vertex_of[E[:, 0]], self.vertex_of[E[:, 1]]
        key = np.minimum(E[:, 0], E[:, 1]) * n + np.maximum(E[:, 0], E[:, 1])
        split = np.zeros(len(E), dtype=bool)
        x = np.full(len(E), -1, dtype=np.int64)
        if len(self.split_keys):
            idx = np.minimum(np.searchsorted(self.split_keys, key), len(self.split_keys) - 1)
            split = self.split_keys[idx] == key
            x = self.split_vertex[idx]
        # a split edge keeps its piece from the + end to the split point
        a = np.where(split & (a < 0), x, a)
        b = np.where(split & (b < 0), x, b)
        keep = (a >= 0) & (b >= 0) & (a != b)
        return np.stack([a[keep], b[keep]], axis=1)


def _clip_polygons(F, sign, crossing_vertex):
    """Per face the corners of its part on the positive side, in order: the corners with
    ``sign >= 0`` and, between two corners of opposite sign, the split point. (m, 4) int64, -1
    padded, and the count per face."""
    m = len(F)
    slots = np.full((m, 6), -1, dtype=np.int64)
    for k in range(3):
        a, b = F[:, k], F[:, (k + 1) % 3]
        slots[:, 2 * k] = np.where(sign[a] >= 0, a, -1)
        slots[:, 2 * k + 1] = crossing_vertex(a, b)
    valid = slots >= 0
    order = np.argsort(~valid, axis=1, kind="stable")
    poly = np.take_along_axis(slots, order, axis=1)[:, :4]
    return poly, valid.sum(1)


def cut_along_plane(V, F, plane: MirrorPlane, snap: float = 0.1) -> HalfMesh:
    """Split the triangles crossing ``plane`` and keep the half on its positive side.

    Vertices closer to the plane than ``snap`` times the mean edge length are moved onto it first
    (so that no split leaves a sliver); a split point is put on the plane exactly. Faces lying in
    the plane are left out.

    Raises
    ------
    InputError
        The plane does not cut the mesh (no edge on the plane, or no face on its positive side).
    """
    V = np.asarray(V, dtype=np.float64).copy()
    F = np.asarray(F, dtype=np.int64)
    edges = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    mean_edge = float(np.linalg.norm(V[edges[:, 0]] - V[edges[:, 1]], axis=1).mean())
    s = plane.signed_distance(V)
    near = np.abs(s) <= snap * mean_edge
    V[near] -= s[near, None] * plane.normal
    s[near] = 0.0
    sign = np.sign(s).astype(np.int64)
    und = np.sort(edges, axis=1)
    cross = sign[und[:, 0]] * sign[und[:, 1]] < 0
    ce = np.unique(und[cross], axis=0)
    t = s[ce[:, 0]] / (s[ce[:, 0]] - s[ce[:, 1]])
    X = V[ce[:, 0]] + t[:, None] * (V[ce[:, 1]] - V[ce[:, 0]])
    X -= plane.signed_distance(X)[:, None] * plane.normal
    n = len(V)
    keys = ce[:, 0] * n + ce[:, 1]

    def crossing_vertex(a, b):
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        hit = sign[a] * sign[b] < 0
        idx = np.searchsorted(keys, lo * n + hi)
        return np.where(hit, n + np.minimum(idx, max(len(keys) - 1, 0)), -1)

    poly, count = _clip_polygons(F, sign, crossing_vertex)
    Vall = np.vstack([V, X])
    keep = (count >= 3) & np.any(sign[F] > 0, axis=1)
    tri3 = np.flatnonzero(keep & (count == 3))
    quad = np.flatnonzero(keep & (count == 4))
    # a clipped quad is split along its shorter diagonal
    Pq = Vall[poly[quad]]
    d02 = np.linalg.norm(Pq[:, 0] - Pq[:, 2], axis=1)
    d13 = np.linalg.norm(Pq[:, 1] - Pq[:, 3], axis=1)
    pq, short02 = poly[quad], (d02 <= d13)[:, None]
    t1 = np.where(short02, pq[:, [0, 1, 2]], pq[:, [0, 1, 3]])
    t2 = np.where(short02, pq[:, [0, 2, 3]], pq[:, [1, 2, 3]])
    Fh = np.vstack([poly[tri3, :3], t1, t2])
    parent = np.concatenate([tri3, quad, quad])
    used = np.zeros(len(Vall), dtype=bool)
    used[Fh.ravel()] = True
    on_plane_all = np.r_[s == 0.0, np.ones(len(X), dtype=bool)]
    remap = np.cumsum(used) - 1
    Fh = remap[Fh]
    Vh, on_plane = Vall[used], on_plane_all[used]
    plane_edges, other = _plane_boundary(Fh, on_plane)
    if len(Fh) == 0 or len(plane_edges) == 0:
        raise InputError(f"the mirror plane ({plane.label}) does not cut the mesh into two halves "
                         f"({len(Fh)} faces on its positive side, {len(plane_edges)} edges on it); "
                         "pick another axis or leave --symmetry out")
    order = np.argsort(parent, kind="stable")
    vertex_of = np.where(used[:n], remap[:n], -1)
    split_vertex = np.where(used[n:], remap[n:], -1)
    return HalfMesh(Vh, Fh[order], parent[order], on_plane, plane_edges, other, vertex_of, keys, split_vertex)


def _plane_boundary(F, on_plane):
    """Boundary edges (p, 2) with both ends on the plane, and the other boundary edges (b, 2)."""
    if len(F) == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2), dtype=np.int64)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    e = e[cnt[inv.ravel()] == 1]
    on = on_plane[e[:, 0]] & on_plane[e[:, 1]]
    return e[on], e[~on]
