"""Quality measures of quad (and general polygon) meshes, and polygon OBJ input/output.

The measures are those of ``../shared/FORMATS.md`` and of the CrossLift paper's quad-quality
evaluation (Sec. 5, "Quad Quality Metrics" and the SJ figure):

* **scaled Jacobian** of a corner (Verdict, after Knupp 2000): with ``a = v_next - v`` and
  ``b = v_prev - v``, ``SJ = ((a x b) . n) / (|a| |b|)``, ``n`` the unit face normal; a face
  scores the minimum over its corners (a square 1, a rhombus of angle ``t`` ``sin t``,
  ``<= 0`` a folded or degenerate corner). A quad of a real mesh is rarely planar, so ``n`` is
  the **Newell normal** ``sum_i v_i x v_(i+1)`` (normalised), the vector area of the polygon: it
  does not depend on which corner one starts at, is exact for planar polygons, and for a quad it
  is half the sum of the four corner cross products ``a x b``. A face whose vector area vanishes
  (a bow-tie, a collapsed quad) and a corner with a zero-length side score 0.
* **irregular vertices** in %: interior vertices of valence (number of incident edges) != 4 and
  boundary vertices of valence != 3, over all vertices used by a face. By this convention the
  four corners of an open regular grid (valence 2) are irregular, as are the 8 corners of a cube
  (valence 3).
* **size uniformity**: the area of a face is half the length of its vector area (the Newell
  vector, exact for planar polygons); ``area_cv`` is the coefficient of variation of the face
  areas (standard deviation over mean: 0 for equal areas) and ``area_p99_p1`` the ratio of their
  99th to their 1st percentile (1 for equal areas), which a few slivers do not dominate.
* **manifoldness**: edge-manifold (no edge on more than 2 faces), vertex-manifold (the faces
  around every vertex form one fan) and consistently oriented (no directed edge used twice).
* **distance to the input surface**: mean and max over the quad vertices of the exact distance to
  the closest point of the input triangle mesh, over its bounding-box diagonal.

Faces are given either as an ``(m, k)`` integer array (all faces with ``k`` corners) or as a list
of index sequences of any lengths (>= 3). Everything is vectorized over corners through a flat
"corner" layout (:func:`polygon_corners`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import igl
import numpy as np

from crosslift.core.geometry import cross3, dot3, newell_normals
from crosslift.core.topology import (
    as_corners,
    corner_fans,
    undirected_edges,
    vertex_valences,
)
from crosslift.errors import InputError


def corner_scaled_jacobians(V, faces) -> np.ndarray:
    """Scaled Jacobian of every corner, (k,) float64 in the :func:`polygon_corners` order.

    ``SJ = ((a x b) . n) / (|a| |b|)`` with ``a = v_next - v``, ``b = v_prev - v`` and ``n`` the
    Newell normal of the face (FORMATS.md; Knupp 2000). Corners with a zero-length side, and all
    corners of a face with zero vector area, score 0.
    """
    V = np.asarray(V, dtype=np.float64)
    uniform = uniform_faces(faces)
    if uniform is not None:
        return uniform_scaled_jacobians(V, uniform).ravel()
    c = as_corners(faces, len(V))
    n = newell_normals(V, c)
    P = V[c.vertex]
    a = P[c.next] - P
    b = P[c.prev] - P
    den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    num = np.einsum("ij,ij->i", np.cross(a, b), n[c.face])
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


def uniform_faces(faces):
    """``faces`` as an (m, k) int64 array when every face has the same number k >= 3 of
    corners (an array, not a list of polygons), else None."""
    if isinstance(faces, np.ndarray) and faces.ndim == 2 and faces.shape[1] >= 3 and faces.dtype.kind in "iu":
        return faces
    return None


def uniform_scaled_jacobians(V, faces) -> np.ndarray:
    """(m, k) corner scaled Jacobians of faces that all have k corners: the
    :func:`corner_scaled_jacobians` of a uniform array in array form (the relaxation and
    untangling call it every round: no per-corner scatter)."""
    P = V[faces]
    # Newell normal from the corners relative to the first (crosslift.core.geometry.newell_normals)
    D = P - P[:, :1]
    N = cross3(D, np.roll(D, -1, axis=1)).sum(axis=1)
    L = np.sqrt(dot3(N, N))
    ok = (L > 1e-12 * dot3(D, D).sum(axis=1)) & (L > 0)
    n = np.divide(N, L[:, None], out=np.zeros_like(N), where=ok[:, None])
    a = np.roll(P, -1, axis=1) - P
    b = np.roll(P, 1, axis=1) - P
    den = np.sqrt(dot3(a, a) * dot3(b, b))
    num = dot3(cross3(a, b), n[:, None, :])
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


def face_scaled_jacobian(V, faces) -> np.ndarray:
    """Minimum corner scaled Jacobian of every face, (m,) float64 (the paper's per-face SJ)."""
    V = np.asarray(V, dtype=np.float64)
    uniform = uniform_faces(faces)
    if uniform is not None:
        if len(uniform) == 0:
            return np.zeros(0)
        return uniform_scaled_jacobians(V, uniform).min(axis=1)
    c = as_corners(faces, len(V))
    sj = corner_scaled_jacobians(V, c)
    out = np.full(c.n_faces, np.inf)
    np.minimum.at(out, c.face, sj)
    return out


def polygon_areas(V, faces) -> np.ndarray:
    """Area of every face, (m,) float64: half the length of its vector area (the Newell vector
    ``sum_i v_i x v_(i+1)``; exact for planar polygons, the best-fit area of a bent quad)."""
    V = np.asarray(V, dtype=np.float64)
    c = as_corners(faces, len(V))
    P = V[c.vertex] - V[c.vertex[c.start[c.face]]]
    N = np.zeros((c.n_faces, 3))
    np.add.at(N, c.face, np.cross(P, P[c.next]))
    return 0.5 * np.linalg.norm(N, axis=1)


def area_uniformity(areas: np.ndarray) -> tuple[float, float]:
    """``(cv, p99_p1)`` of face areas: the coefficient of variation (population standard
    deviation over the mean; 0 for equal areas) and the 99th over the 1st percentile (1 for
    equal areas; inf when the 1st percentile is 0)."""
    a = np.asarray(areas, dtype=np.float64)
    mean = float(a.mean()) if len(a) else 0.0
    if mean <= 0:
        return 0.0, 1.0
    p1, p99 = np.percentile(a, [1, 99])
    return float(a.std() / mean), float(p99 / p1) if p1 > 0 else float("inf")


def irregular_vertices(faces, n_vertices: int) -> np.ndarray:
    """(n,) bool: used vertices that are irregular (interior valence != 4, boundary valence != 3).

    Corners of an open regular grid have valence 2 and are irregular by this convention.
    """
    valence, boundary, used = vertex_valences(faces, n_vertices)
    return used & np.where(boundary, valence != 3, valence != 4)


def manifoldness(faces, n_vertices: int) -> dict:
    """Edge-manifold, vertex-manifold and consistently-oriented flags of a polygon mesh.

    * edge-manifold: every edge lies on at most 2 faces;
    * vertex-manifold: at every vertex the incident corners form one fan, i.e. one connected
      set when corners sharing an edge through the vertex are joined;
    * consistently oriented: no directed edge is used twice (two neighbouring faces traverse
      their common edge in opposite directions).

    Returns
    -------
    dict with bool ``edge_manifold``, ``vertex_manifold``, ``oriented`` and int counts
    ``nonmanifold_edges``, ``nonmanifold_vertices``, ``misoriented_edges``.
    """
    c = as_corners(faces, n_vertices)
    edges, e_out, counts = undirected_edges(c)
    nonmanifold_edges = int(np.sum(counts > 2))
    # Directed edges used twice: faces on both sides agree in direction.
    d = np.stack([c.vertex, c.vertex[c.next]], axis=1)
    _, dcount = np.unique(d, axis=0, return_counts=True)
    misoriented = int(np.sum(dcount > 1))
    if len(c.vertex) == 0:
        return dict(edge_manifold=True, vertex_manifold=True, oriented=True, nonmanifold_edges=0,
                    nonmanifold_vertices=0, misoriented_edges=0)
    # distinct fans per vertex
    fan = corner_fans(c, n_vertices)
    n_fan = int(fan.max()) + 1
    pairs = np.unique(c.vertex * n_fan + fan)
    fans = np.bincount(pairs // n_fan, minlength=n_vertices)
    nonmanifold_vertices = int(np.sum(fans > 1))
    return dict(edge_manifold=nonmanifold_edges == 0, vertex_manifold=nonmanifold_vertices == 0,
                oriented=misoriented == 0, nonmanifold_edges=nonmanifold_edges,
                nonmanifold_vertices=nonmanifold_vertices, misoriented_edges=misoriented)


def surface_distance(P, V, F) -> tuple[np.ndarray, float]:
    """Exact distance of points to a triangle mesh, and the mesh's bounding-box diagonal.

    Parameters
    ----------
    P : (k, 3) float64
        Query points (the quad vertices).
    V : (n, 3) float64, F : (m, 3) int64
        The input triangle mesh.

    Returns
    -------
    dist : (k,) float64
        Distance to the closest point of the surface (libigl ``point_mesh_squared_distance``,
        an exact AABB-tree query).
    diag : float
        Bounding-box diagonal of ``V[F]``.
    """

    P = np.ascontiguousarray(P, dtype=np.float64)
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if not np.all(np.isfinite(V)):
        raise InputError("the input mesh has NaN or infinite vertex coordinates; fix the file")
    if len(F) == 0:
        raise InputError("the input mesh has no triangles to measure distances to; give a surface mesh")
    used = V[np.unique(F)]
    diag = float(np.linalg.norm(used.max(0) - used.min(0)))
    if len(P) == 0:
        return np.zeros(0), diag
    sq, _, _ = igl.point_mesh_squared_distance(P, V, F)
    return np.sqrt(np.maximum(sq, 0.0)), diag


@dataclass
class QuadMetrics:
    """Quality summary of a quad (or polygon) mesh; see the module docstring for definitions.

    ``sj_*`` are over faces of the per-face minimum corner SJ; ``iv_pct`` and the shares are in
    percent; ``dist_mean`` / ``dist_max`` are over the input's bounding-box diagonal (None when
    no input mesh was given); ``area_cv`` and ``area_p99_p1`` measure how even the face areas
    are (:func:`area_uniformity`); ``irregular`` is the count of irregular vertices.
    """

    vertices: int
    faces: int
    quads: int
    non_quads: int
    non_quad_pct: float
    sj_mean: float
    sj_min: float
    sj_p5: float
    sj_nonpositive_pct: float
    iv_pct: float
    irregular: int
    irregular_interior: int
    irregular_boundary: int
    boundary_vertices: int
    edge_manifold: bool
    vertex_manifold: bool
    oriented: bool
    nonmanifold_edges: int
    nonmanifold_vertices: int
    misoriented_edges: int
    area_cv: float = 0.0
    area_p99_p1: float = 1.0
    dist_mean: float | None = None
    dist_max: float | None = None

    @property
    def is_pure_quad(self) -> bool:
        return self.non_quads == 0 and self.faces > 0

    @property
    def is_manifold(self) -> bool:
        return self.edge_manifold and self.vertex_manifold and self.oriented

    def to_dict(self) -> dict:
        d = asdict(self)
        d["pure_quad"] = self.is_pure_quad
        d["manifold"] = self.is_manifold
        return d

    def lines(self) -> list[str]:
        """Readable table; the last line is ``sj_mean=<value> iv_pct=<value>``."""
        yn = lambda b: "yes" if b else "no"  # noqa: E731
        out = [
            f"vertices             {self.vertices}",
            f"faces                {self.faces} ({self.quads} quads, {self.non_quads} other)",
            f"non-quad share       {self.non_quad_pct:.2f} %",
            f"scaled Jacobian      mean {self.sj_mean:.4f}  min {self.sj_min:.4f}  5th pct {self.sj_p5:.4f}",
            f"faces with SJ <= 0   {self.sj_nonpositive_pct:.2f} %",
            f"irregular vertices   {self.irregular} = {self.iv_pct:.2f} % "
            f"({self.irregular_interior} interior valence != 4, {self.irregular_boundary} boundary valence != 3)",
            f"quad area            CV {self.area_cv:.3f}  p99:p1 {self.area_p99_p1:.2f}",
            f"edge-manifold        {yn(self.edge_manifold)} ({self.nonmanifold_edges} edges on > 2 faces)",
            f"vertex-manifold      {yn(self.vertex_manifold)} ({self.nonmanifold_vertices} vertices with > 1 fan)",
            f"oriented             {yn(self.oriented)} (consistently; {self.misoriented_edges} directed edges "
            "used twice)",
        ]
        if self.dist_mean is not None:
            out.append(f"distance / diagonal  mean {self.dist_mean:.3e}  max {self.dist_max:.3e}")
        out.append(f"sj_mean={self.sj_mean:.6f} iv_pct={self.iv_pct:.6f}")
        return out


def quad_metrics(Vq, faces, V_in=None, F_in=None, reference=None) -> QuadMetrics:
    """All quality measures of a quad / polygon mesh ``(Vq, faces)``.

    Parameters
    ----------
    Vq : (n, 3) float64
    faces : (m, k) int array or list of int sequences
    V_in, F_in : (n', 3) float64 and (m', 3) int64, optional
        The input triangle mesh, for the distance measures.
    reference : tuple (V_in, F_in), optional
        The same given as one pair.

    Raises
    ------
    InputError
        No faces, non-finite coordinates or bad indices.
    """
    if reference is not None:
        V_in, F_in = reference
    Vq = np.asarray(Vq, dtype=np.float64)
    if Vq.ndim != 2 or Vq.shape[1] != 3:
        raise InputError(f"quad mesh vertices must have shape (n, 3), got {Vq.shape}")
    if not np.all(np.isfinite(Vq)):
        raise InputError("quad mesh has NaN or infinite vertex coordinates; fix the file")
    try:
        c = as_corners(faces, len(Vq))
    except ValueError as exc:
        raise InputError(f"bad quad mesh faces: {exc}") from exc
    m = c.n_faces
    if m == 0:
        raise InputError("the quad mesh has no faces; give a mesh with polygon faces")
    sj = face_scaled_jacobian(Vq, c)
    area_cv, area_p99_p1 = area_uniformity(polygon_areas(Vq, c))
    valence, boundary, used = vertex_valences(c, len(Vq))
    irr = used & np.where(boundary, valence != 3, valence != 4)
    n_used = int(used.sum())
    man = manifoldness(c, len(Vq))
    quads = int(np.sum(c.sizes == 4))
    dmean = dmax = None
    if V_in is not None and F_in is not None:
        d, diag = surface_distance(Vq[used], V_in, F_in)
        diag = diag if diag > 0 else 1.0
        dmean, dmax = float(d.mean() / diag), float(d.max() / diag)
    return QuadMetrics(
        vertices=len(Vq), faces=m, quads=quads, non_quads=m - quads,
        non_quad_pct=100.0 * (m - quads) / m,
        sj_mean=float(sj.mean()), sj_min=float(sj.min()), sj_p5=float(np.percentile(sj, 5)),
        sj_nonpositive_pct=100.0 * float(np.mean(sj <= 0)),
        iv_pct=100.0 * int(irr.sum()) / max(n_used, 1), irregular=int(irr.sum()),
        irregular_interior=int(np.sum(irr & ~boundary)), irregular_boundary=int(np.sum(irr & boundary)),
        boundary_vertices=int(np.sum(boundary & used)),
        edge_manifold=man["edge_manifold"], vertex_manifold=man["vertex_manifold"], oriented=man["oriented"],
        nonmanifold_edges=man["nonmanifold_edges"], nonmanifold_vertices=man["nonmanifold_vertices"],
        misoriented_edges=man["misoriented_edges"], area_cv=area_cv, area_p99_p1=area_p99_p1,
        dist_mean=dmean, dist_max=dmax,
    )
