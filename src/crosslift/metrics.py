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
* **manifoldness**: edge-manifold (no edge on more than 2 faces), vertex-manifold (the faces
  around every vertex form one fan) and consistently oriented (no directed edge used twice).
* **distance to the input surface**: mean and max over the quad vertices of the exact distance to
  the closest point of the input triangle mesh, over its bounding-box diagonal.

Faces are given either as an ``(m, k)`` integer array (all faces with ``k`` corners) or as a list
of index sequences of any lengths (>= 3). Everything is vectorized over corners through a flat
"corner" layout (:func:`polygon_corners`).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import InputError

__all__ = [
    "PolygonCorners", "polygon_corners", "newell_normals", "corner_scaled_jacobians",
    "face_scaled_jacobian", "vertex_valences", "irregular_vertices", "manifoldness",
    "surface_distance", "QuadMetrics", "quad_metrics", "read_polygon_mesh", "read_polygon_obj",
    "write_polygon_obj", "triangulate_polygons",
]


# ------------------------------------------------------------------------------- corner layout


@dataclass
class PolygonCorners:
    """Flat layout of the corners of a polygon mesh.

    Attributes
    ----------
    vertex : (k,) int64
        Vertex of every corner, faces one after the other, in face order.
    face : (k,) int64
        Face of every corner.
    next, prev : (k,) int64
        Index (into the corner arrays) of the next / previous corner of the same face.
    sizes : (m,) int64
        Number of corners of every face.
    start : (m,) int64
        Index of the first corner of every face.
    """

    vertex: np.ndarray
    face: np.ndarray
    next: np.ndarray
    prev: np.ndarray
    sizes: np.ndarray
    start: np.ndarray

    @property
    def n_faces(self) -> int:
        return len(self.sizes)


def polygon_corners(faces, n_vertices: int | None = None) -> PolygonCorners:
    """Flatten polygon faces into a :class:`PolygonCorners` layout.

    Parameters
    ----------
    faces : (m, k) int array or list of int sequences
    n_vertices : int, optional
        When given, indices must lie in ``[0, n_vertices)``.

    Raises
    ------
    ValueError
        A face with fewer than 3 corners, or an index out of range.
    """
    if isinstance(faces, np.ndarray) and faces.ndim == 2:
        F = np.asarray(faces, dtype=np.int64)
        m, k = F.shape
        sizes = np.full(m, k, dtype=np.int64)
        flat = F.ravel()
    else:
        polys = [np.asarray(f, dtype=np.int64).ravel() for f in faces]
        sizes = np.array([len(p) for p in polys], dtype=np.int64)
        flat = np.concatenate(polys) if polys else np.zeros(0, np.int64)
    if len(sizes) and sizes.min() < 3:
        raise ValueError(f"a face has {int(sizes.min())} corners; every face needs at least 3")
    if n_vertices is not None and len(flat) and (flat.min() < 0 or flat.max() >= n_vertices):
        raise ValueError(f"face indices must lie in [0, {n_vertices}), found {flat.min()}..{flat.max()}")
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if len(sizes) else sizes
    face = np.repeat(np.arange(len(sizes), dtype=np.int64), sizes)
    local = np.arange(len(flat), dtype=np.int64) - start[face]
    size_c = sizes[face]
    nxt = start[face] + (local + 1) % size_c
    prv = start[face] + (local - 1) % size_c
    return PolygonCorners(flat, face, nxt, prv, sizes, start)


def _corners(faces, n_vertices=None) -> PolygonCorners:
    return faces if isinstance(faces, PolygonCorners) else polygon_corners(faces, n_vertices)


# ---------------------------------------------------------------------------- scaled Jacobian


def newell_normals(V, faces) -> np.ndarray:
    """Unit Newell normals ``sum_i v_i x v_(i+1)`` of polygons, (m, 3) float64; 0 where the
    vector area vanishes. For a planar polygon this is its normal; for a non-planar quad the
    normal of its best-fit plane in the sense of the vector area (Newell 1972)."""
    V = np.asarray(V, dtype=np.float64)
    c = _corners(faces, len(V))
    P = V[c.vertex]
    # Subtract each face's first vertex: the same normal, less cancellation far from the origin.
    P = P - V[c.vertex[c.start[c.face]]]
    cr = np.cross(P, P[c.next])
    N = np.zeros((c.n_faces, 3))
    np.add.at(N, c.face, cr)
    L = np.linalg.norm(N, axis=1, keepdims=True)
    # Vanishing vector area, relative to the face's squared size (both are length^2).
    size2 = np.bincount(c.face, np.einsum("ij,ij->i", P, P), c.n_faces)
    ok = (L[:, 0] > 1e-12 * size2) & (L[:, 0] > 0)
    return np.divide(N, L, out=np.zeros_like(N), where=ok[:, None])


def corner_scaled_jacobians(V, faces) -> np.ndarray:
    """Scaled Jacobian of every corner, (k,) float64 in the :func:`polygon_corners` order.

    ``SJ = ((a x b) . n) / (|a| |b|)`` with ``a = v_next - v``, ``b = v_prev - v`` and ``n`` the
    Newell normal of the face (FORMATS.md; Knupp 2000). Corners with a zero-length side, and all
    corners of a face with zero vector area, score 0.
    """
    V = np.asarray(V, dtype=np.float64)
    c = _corners(faces, len(V))
    n = newell_normals(V, c)
    P = V[c.vertex]
    a = P[c.next] - P
    b = P[c.prev] - P
    den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    num = np.einsum("ij,ij->i", np.cross(a, b), n[c.face])
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


def face_scaled_jacobian(V, faces) -> np.ndarray:
    """Minimum corner scaled Jacobian of every face, (m,) float64 (the paper's per-face SJ)."""
    V = np.asarray(V, dtype=np.float64)
    c = _corners(faces, len(V))
    sj = corner_scaled_jacobians(V, c)
    out = np.full(c.n_faces, np.inf)
    np.minimum.at(out, c.face, sj)
    return out


# ------------------------------------------------------------------------------- connectivity


def _undirected_edges(c: PolygonCorners):
    """Unique undirected edges (l, 2), the edge of every corner's outgoing side (k,), and the
    number of faces on every edge (l,)."""
    a = c.vertex
    b = c.vertex[c.next]
    key = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    edges, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return edges, inv.ravel(), counts


def vertex_valences(faces, n_vertices: int):
    """Valence (number of distinct incident edges) and boundary flag of every vertex.

    Returns
    -------
    valence : (n,) int64
    boundary : (n,) bool
        True for vertices on an edge used by exactly one face.
    used : (n,) bool
        True for vertices used by some face.
    """
    c = _corners(faces, n_vertices)
    edges, _, counts = _undirected_edges(c)
    valence = np.bincount(edges.ravel(), minlength=n_vertices).astype(np.int64)
    boundary = np.zeros(n_vertices, dtype=bool)
    boundary[edges[counts == 1].ravel()] = True
    used = np.zeros(n_vertices, dtype=bool)
    used[c.vertex] = True
    return valence, boundary, used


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
    c = _corners(faces, n_vertices)
    edges, e_out, counts = _undirected_edges(c)
    nonmanifold_edges = int(np.sum(counts > 2))
    # Directed edges used twice: faces on both sides agree in direction.
    d = np.stack([c.vertex, c.vertex[c.next]], axis=1)
    _, dcount = np.unique(d, axis=0, return_counts=True)
    misoriented = int(np.sum(dcount > 1))
    # Fans: corner i touches edge e_out[i] (its outgoing side) and e_out[prev[i]] (its incoming
    # side); both contain the corner's vertex. A graph with one node per corner and one per
    # (vertex, edge) pair joins the corners of a vertex that share an edge; the number of
    # components among a vertex's corners is its number of fans.
    k = len(c.vertex)
    if k == 0:
        return dict(edge_manifold=True, vertex_manifold=True, oriented=True, nonmanifold_edges=0,
                    nonmanifold_vertices=0, misoriented_edges=0)
    pair_v = np.concatenate([c.vertex, c.vertex])
    pair_e = np.concatenate([e_out, e_out[c.prev]])
    pair_key = pair_v * (len(edges) + 1) + pair_e
    uniq, pair_id = np.unique(pair_key, return_inverse=True)
    corner_idx = np.concatenate([np.arange(k), np.arange(k)])
    n_nodes = k + len(uniq)
    G = sp.coo_matrix((np.ones(2 * k), (corner_idx, k + pair_id.ravel())), shape=(n_nodes, n_nodes))
    _, label = connected_components(G, directed=False)
    comp_of_corner = label[:k]
    # distinct (vertex, component) pairs per vertex
    vc = np.unique(np.stack([c.vertex, comp_of_corner], axis=1), axis=0)
    fans = np.bincount(vc[:, 0], minlength=n_vertices)
    nonmanifold_vertices = int(np.sum(fans > 1))
    return dict(edge_manifold=nonmanifold_edges == 0, vertex_manifold=nonmanifold_vertices == 0,
                oriented=misoriented == 0, nonmanifold_edges=nonmanifold_edges,
                nonmanifold_vertices=nonmanifold_vertices, misoriented_edges=misoriented)


# ----------------------------------------------------------------------------------- distance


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
    import igl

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


# ----------------------------------------------------------------------------------- summary


@dataclass
class QuadMetrics:
    """Quality summary of a quad (or polygon) mesh; see the module docstring for definitions.

    ``sj_*`` are over faces of the per-face minimum corner SJ; ``iv_pct`` and the shares are in
    percent; ``dist_mean`` / ``dist_max`` are over the input's bounding-box diagonal (None when
    no input mesh was given).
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
            f"edge-manifold        {yn(self.edge_manifold)} ({self.nonmanifold_edges} edges on > 2 faces)",
            f"vertex-manifold      {yn(self.vertex_manifold)} ({self.nonmanifold_vertices} vertices with > 1 fan)",
            f"oriented             {yn(self.oriented)} (consistently; {self.misoriented_edges} directed edges used twice)",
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
        c = _corners(faces, len(Vq))
    except ValueError as exc:
        raise InputError(f"bad quad mesh faces: {exc}") from exc
    m = c.n_faces
    if m == 0:
        raise InputError("the quad mesh has no faces; give a mesh with polygon faces")
    sj = face_scaled_jacobian(Vq, c)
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
        misoriented_edges=man["misoriented_edges"], dist_mean=dmean, dist_max=dmax,
    )


# ----------------------------------------------------------------------------------- file I/O


def _uniform(polys: list) -> np.ndarray | list:
    """An (m, k) array when all polygons have k corners, else the list of (k_i,) arrays."""
    if polys and all(len(p) == len(polys[0]) for p in polys):
        return np.array(polys, dtype=np.int64).reshape(len(polys), len(polys[0]))
    return [np.asarray(p, dtype=np.int64) for p in polys]


def read_polygon_obj(path):
    """Read an OBJ keeping its polygons (no triangulation).

    Returns
    -------
    V : (n, 3) float64
    faces : (m, k) int64 array when all faces have k corners, else a list of (k_i,) int64 arrays

    Raises
    ------
    InputError
        Missing file, malformed vertex or face lines, indices out of range.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"mesh file not found: {path}; check the path")
    V, polys = [], []
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            for lineno, line in enumerate(fh, 1):
                if len(line) < 2 or line[0] not in "vf" or line[1] not in " \t":
                    continue
                parts = line.split()
                if parts[0] == "v":
                    if len(parts) < 4:
                        raise ValueError(f"line {lineno}: vertex with fewer than 3 coordinates")
                    V.append((float(parts[1]), float(parts[2]), float(parts[3])))
                else:
                    idx = [int(p.split("/", 1)[0]) for p in parts[1:]]
                    if len(idx) < 3:
                        raise ValueError(f"line {lineno}: face with fewer than 3 vertices")
                    nv = len(V)
                    # 1-based; negative indices count back from the vertices read so far
                    polys.append([i - 1 if i > 0 else nv + i for i in idx])
    except (ValueError, UnicodeError) as exc:
        raise InputError(f"cannot read OBJ {path}: {exc}; fix or re-export the file") from exc
    Va = np.array(V, dtype=np.float64).reshape(-1, 3)
    flat = [i for p in polys for i in p]
    if flat and (min(flat) < 0 or max(flat) >= len(Va)):
        raise InputError(f"cannot read OBJ {path}: a face index is out of range (file has {len(Va)} "
                         "vertices); fix or re-export the file")
    return Va, _uniform(polys)


def _read_polygon_off(path):
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            tokens = [ln.split("#", 1)[0].split() for ln in fh]
        tokens = [t for t in tokens if t]
        head = tokens[0]
        if not head[0].upper().endswith("OFF"):
            raise ValueError("missing OFF header")
        counts = head[1:] if len(head) > 1 else tokens[1]
        rest = tokens[1:] if len(head) > 1 else tokens[2:]
        nv, nf = int(counts[0]), int(counts[1])
        V = np.array([[float(x) for x in t[:3]] for t in rest[:nv]], dtype=np.float64).reshape(-1, 3)
        polys = []
        for t in rest[nv:nv + nf]:
            k = int(t[0])
            polys.append([int(x) for x in t[1:1 + k]])
        if len(V) != nv or len(polys) != nf or any(len(p) < 3 for p in polys):
            raise ValueError("truncated file")
    except (ValueError, IndexError) as exc:
        raise InputError(f"cannot read OFF {path}: {exc}; fix or re-export the file") from exc
    flat = [i for p in polys for i in p]
    if flat and (min(flat) < 0 or max(flat) >= len(V)):
        raise InputError(f"cannot read OFF {path}: a face index is out of range; fix or re-export the file")
    return V, _uniform(polys)


def read_polygon_mesh(path):
    """Read a polygon mesh: OBJ and OFF keep their polygons; other formats (PLY, STL, glTF) are
    read through trimesh, which triangulates.

    Returns ``(V (n, 3) float64, faces)`` as :func:`read_polygon_obj`.

    Raises
    ------
    InputError
        Missing, empty or unreadable files.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"mesh file not found: {path}; check the path")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".obj":
        V, faces = read_polygon_obj(path)
    elif ext == ".off":
        V, faces = _read_polygon_off(path)
    elif ext in (".ply", ".stl", ".glb", ".gltf"):
        import trimesh

        try:
            tm = trimesh.load(path, process=False, force="mesh")
            V = np.asarray(tm.vertices, dtype=np.float64)
            faces = np.asarray(tm.faces, dtype=np.int64)
        except Exception as exc:  # trimesh raises many types for corrupt files
            raise InputError(f"cannot read mesh {path}: {exc}; check that the file is a valid mesh") from exc
    else:
        raise InputError(f"unsupported mesh format '{ext}' ({path}); use .obj, .off, .ply, .stl, .glb or .gltf")
    if len(faces) == 0:
        raise InputError(f"{path} has no faces; give a polygon mesh")
    if not np.all(np.isfinite(V)):
        raise InputError(f"{path} has NaN or infinite vertex coordinates; fix the file")
    return V, faces


def write_polygon_obj(path, V, faces) -> None:
    """Write a polygon OBJ (``v`` and ``f`` lines, 1-based) atomically."""
    from .fieldio import atomic_write

    V = np.asarray(V, dtype=np.float64)
    c = polygon_corners(faces, len(V))
    with atomic_write(path) as fh:
        fh.write(f"# {len(V)} vertices, {c.n_faces} faces\n")
        np.savetxt(fh, V, fmt="v %.9g %.9g %.9g")
        if isinstance(faces, np.ndarray) and faces.ndim == 2:
            k = faces.shape[1]
            np.savetxt(fh, np.asarray(faces, dtype=np.int64) + 1, fmt="f" + " %d" * k)
        else:
            one = (c.vertex + 1).astype(str)
            fh.writelines("f " + " ".join(one[s:s + n]) + "\n" for s, n in zip(c.start, c.sizes))


def triangulate_polygons(faces) -> tuple[np.ndarray, np.ndarray]:
    """Fan-triangulate polygons: triangles (t, 3) int64 and the polygon of every triangle (t,).

    A quad ``(a, b, c, d)`` becomes ``(a, b, c), (a, c, d)``.
    """
    c = _corners(faces)
    # corner j >= 1 and j <= size-2 of each face starts a fan triangle (v0, v_j, v_{j+1})
    local = np.arange(len(c.vertex)) - c.start[c.face]
    sel = (local >= 1) & (local <= c.sizes[c.face] - 2)
    j = np.flatnonzero(sel)
    T = np.stack([c.vertex[c.start[c.face[j]]], c.vertex[j], c.vertex[c.next[j]]], axis=1)
    return T.astype(np.int64), c.face[j]
