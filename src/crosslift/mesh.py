"""Mesh input, validation and repair: the one validator every entry point uses.

:func:`load_mesh` reads a file (OBJ, OFF, PLY, STL, GLB/glTF) into a :class:`Mesh`, keeping
per-corner UVs and the texture image where the file has them (OBJ through its ``mtllib`` /
``map_Kd``, glTF/GLB through the base-colour texture, PLY through ``comment TextureFile``),
then :func:`repair_mesh` checks it and fixes what can be fixed safely:

* NaN/inf coordinates, out-of-range indices and empty meshes are refused;
* polygons are fan-triangulated (OBJ; negative indices count back as the format says);
* duplicate vertices are merged (tolerance relative to the bounding-box diagonal, so any scale
  works);
* faces with a repeated vertex or zero area are dropped; of faces with the same vertices in the
  same order the first is kept; a pair with opposite order (a fin folded onto itself) is dropped
  when it makes an edge non-manifold;
* non-manifold edges (three or more faces on one edge) are refused;
* inconsistent orientation is fixed per connected component (a closed component gets outward
  normals, an open one keeps the orientation of most of its faces); a non-orientable component
  (a Moebius strip) is refused;
* non-manifold vertices (two fans of faces touching in one vertex) are split, which changes no
  geometry;
* unreferenced vertices are dropped.

When nothing needs repair, vertices and faces keep the input order, so per-face results map
onto the user's file. Otherwise :attr:`Mesh.face_map` maps every output face to its input face
(for polygon input: to the input polygon), :attr:`Mesh.vertex_map` every output vertex to its
input vertex, and :attr:`Mesh.repairs` says what changed. Several components, boundaries and any
genus are valid.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import MeshError

__all__ = ["Mesh", "MeshReport", "load_mesh", "repair_mesh", "mesh_report", "from_arrays"]

SUPPORTED = (".obj", ".off", ".ply", ".stl", ".glb", ".gltf")


@dataclass
class Mesh:
    """A validated, consistently oriented, edge-manifold triangle mesh.

    Attributes
    ----------
    V : (n, 3) float64
        Vertex positions.
    F : (m, 3) int64
        Triangles, counter-clockwise seen from outside.
    uv : (m, 3, 2) float64 or None
        Per-corner texture coordinates (corners keep their own UV, so seams survive merging).
    texture : (h, w, 3) uint8 or None
        Texture image, row 0 at the top (UV v=1 is the top row).
    face_map : (m,) int64
        Input face (or polygon) index of every face.
    vertex_map : (n,) int64
        Input vertex index of every vertex.
    repairs : list of str
        What repair changed, empty when the input was used as is.
    source : str or None
        File the mesh came from.
    """

    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    face_map: np.ndarray | None = None
    vertex_map: np.ndarray | None = None
    repairs: list[str] = field(default_factory=list)
    source: str | None = None

    def __post_init__(self):
        self.V = np.ascontiguousarray(self.V, dtype=np.float64)
        self.F = np.ascontiguousarray(self.F, dtype=np.int64)
        if self.face_map is None:
            self.face_map = np.arange(len(self.F), dtype=np.int64)
        if self.vertex_map is None:
            self.vertex_map = np.arange(len(self.V), dtype=np.int64)

    @property
    def n_vertices(self) -> int:
        return len(self.V)

    @property
    def n_faces(self) -> int:
        return len(self.F)

    @property
    def diagonal(self) -> float:
        """Length of the bounding-box diagonal."""
        return float(np.linalg.norm(self.V.max(0) - self.V.min(0)))

    def copy(self) -> "Mesh":
        return Mesh(
            self.V.copy(), self.F.copy(),
            None if self.uv is None else self.uv.copy(), self.texture,
            self.face_map.copy(), self.vertex_map.copy(), list(self.repairs), self.source,
        )


# ----------------------------------------------------------------------------------- reading


def _read_obj(path: str):
    """Read an OBJ: positions, polygons (fan-triangulated), per-corner UVs, map_Kd texture.

    Our own reader because trimesh splits vertices at UV seams, which would cut the surface
    open and change the vertex order. Negative indices count back from the last vertex (or
    texture coordinate) defined before the face, as the OBJ specification says. UVs are kept
    only when every corner has one.

    Returns
    -------
    V (n, 3), F (m, 3) (0-based), uv (m, 3, 2) or None, texture or None,
    poly_of_tri (m,) input face of every triangle, n_poly (input faces), n_skipped (face lines
    with fewer than 3 vertices), n_polygons (input faces with more than 3 vertices).
    """
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            text = fh.read()
    except OSError as exc:
        raise MeshError(f"cannot read mesh {path} ({exc}); check the path and permissions") from exc
    fast = _read_obj_fast(text)
    if fast is not None:
        Va, Fa, uv, mtllib = fast
        texture = _read_mtl_texture(os.path.join(os.path.dirname(path), mtllib)) if mtllib else None
        return Va, Fa, uv, texture, np.arange(len(Fa), dtype=np.int64), len(Fa), 0, 0
    V, VT, tris, tri_uv, poly_of_tri = [], [], [], [], []
    mtllib = None
    n_poly = n_skipped = n_polygons = 0
    with io.StringIO(text) as fh:
        for lineno, line in enumerate(fh, 1):
            parts = line.split()
            if not parts:
                continue
            tag = parts[0]
            try:
                if tag == "v":
                    V.append([float(t) for t in parts[1:4]])
                    if len(V[-1]) != 3:
                        raise ValueError("a vertex needs 3 coordinates")
                elif tag == "vt":
                    VT.append([float(t) for t in parts[1:3]] + [0.0] * (2 - len(parts[1:3])))
                elif tag == "f":
                    idx, tix = [], []
                    nv, nt = len(V), len(VT)
                    for p in parts[1:]:
                        sp_ = p.split("/")
                        i = int(sp_[0])
                        idx.append(i - 1 if i > 0 else nv + i if i < 0 else -1)
                        if len(sp_) > 1 and sp_[1]:
                            t = int(sp_[1])
                            tix.append(t - 1 if t > 0 else nt + t if t < 0 else -1)
                        else:
                            tix.append(None)
                    if len(idx) < 3:
                        n_skipped += 1
                        n_poly += 1
                        continue
                    n_polygons += len(idx) > 3
                    for k in range(1, len(idx) - 1):
                        tris.append((idx[0], idx[k], idx[k + 1]))
                        tri_uv.append((tix[0], tix[k], tix[k + 1]))
                        poly_of_tri.append(n_poly)
                    n_poly += 1
                elif tag == "mtllib" and len(parts) > 1:
                    mtllib = line.split(None, 1)[1].strip()
            except ValueError as exc:
                raise MeshError(
                    f"{path}, line {lineno}: malformed '{tag}' line ({exc}); fix or re-export the file"
                ) from exc
    Va = np.array(V, dtype=np.float64).reshape(-1, 3)
    Fa = np.array(tris, dtype=np.int64).reshape(-1, 3)
    uv = None
    if len(VT) and len(tri_uv) and all(t is not None for c in tri_uv for t in c):
        Ta = np.array(tri_uv, dtype=np.int64).reshape(-1, 3)
        if Ta.min() >= 0 and Ta.max() < len(VT):
            uv = np.array(VT, dtype=np.float64)[Ta]
    texture = None
    if mtllib:
        texture = _read_mtl_texture(os.path.join(os.path.dirname(path), mtllib))
    return Va, Fa, uv, texture, np.array(poly_of_tri, dtype=np.int64), n_poly, n_skipped, n_polygons


def _read_obj_fast(text: str):
    """Vectorized reader for the common OBJ: triangles only, every corner written the same way
    (``a``, ``a/t``, ``a//n`` or ``a/t/n``), positive indices. Returns None for anything else,
    which the general reader then handles (polygons, negative indices, mixed corners, errors).
    """
    lines = text.splitlines()
    vl = [l[2:] for l in lines if l.startswith("v ")]
    fl = [l[2:] for l in lines if l.startswith("f ")]
    if not vl or not fl:
        return None
    vt = [l[3:] for l in lines if l.startswith("vt ")]
    other = [l for l in lines if not l.startswith(("v ", "f ", "vt "))]
    if any(l.lstrip().startswith(("f", "v ", "vt", "v\t")) for l in other):
        return None  # indented or tab-separated records: the general reader
    mtllib = None
    for l in other:
        if l.startswith("mtllib "):
            mtllib = l.split(None, 1)[1].strip()
    corner = fl[0].split()
    if len(corner) != 3:
        return None
    pattern = corner[0].count("/"), "//" in corner[0]
    slashes = 3 * pattern[0]
    if any(l.count("/") != slashes for l in fl) or (pattern[1] and any(l.count("//") != 3 for l in fl)):
        return None
    try:
        V = np.array(" ".join(vl).split(), dtype=np.float64)
        if len(V) != 3 * len(vl):
            return None  # extra per-vertex values (colours): the general reader
        V = V.reshape(-1, 3)
        nums = np.array(" ".join(fl).replace("//", " ").replace("/", " ").split(), dtype=np.int64)
    except ValueError:
        return None
    per_corner = {(0, False): 1, (1, False): 2, (2, True): 2, (2, False): 3}.get(pattern)
    if per_corner is None or len(nums) != 3 * per_corner * len(fl):
        return None
    nums = nums.reshape(len(fl), 3, per_corner)
    if nums.min() <= 0:
        return None  # negative (relative) or zero indices: the general reader
    F = nums[:, :, 0] - 1
    uv = None
    has_vt = pattern in ((1, False), (2, False))
    if has_vt and vt:
        T = nums[:, :, 1] - 1
        try:
            VT = np.array([(p.split() + ["0"])[:2] for p in vt], dtype=np.float64)
        except ValueError:
            return None
        if T.max() < len(VT):
            uv = VT[T]
    return V, F, uv, mtllib


def _read_mtl_texture(mtl_path: str):
    if not os.path.exists(mtl_path):
        return None
    with open(mtl_path, "r", encoding="utf-8", errors="replace") as fh:
        for line in fh:
            parts = line.split(None, 1)
            if len(parts) == 2 and parts[0] == "map_Kd":
                name = parts[1].strip().split()[-1]
                img_path = os.path.join(os.path.dirname(mtl_path), name)
                if os.path.exists(img_path):
                    return read_texture(img_path)
    return None


def read_texture(path: str) -> np.ndarray:
    """Read a texture image as (h, w, 3) uint8 RGB."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except (OSError, ValueError) as exc:
        raise MeshError(f"cannot read texture image {path} ({exc}); give a PNG or JPEG file") from exc


def _read_trimesh(path: str):
    """Read OFF, PLY, STL, GLB or glTF through trimesh, without its processing (which would
    merge and reorder vertices); a scene of several meshes is concatenated."""
    import trimesh

    try:
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types for corrupt files
        raise MeshError(f"cannot read mesh {path} ({type(exc).__name__}: {exc}); check that the file "
                        "is a valid, complete mesh file") from exc
    if isinstance(loaded, (list, tuple)):
        loaded = trimesh.util.concatenate([g for g in loaded if hasattr(g, "faces")]) if loaded else None
    V = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    F = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    uv = texture = None
    visual = getattr(loaded, "visual", None)
    vuv = getattr(visual, "uv", None)
    if vuv is not None and len(vuv) == len(V) and len(F) and (F.max() < len(V)):
        uv = np.asarray(vuv, dtype=np.float64)[F]
    mat = getattr(visual, "material", None)
    # glTF keeps the texture as the PBR baseColorTexture. For PLY, trimesh's SimpleMaterial
    # invents a grey 2x2 placeholder when the file names no image, so the image named by the
    # header's "comment TextureFile" is read instead.
    if isinstance(mat, trimesh.visual.material.PBRMaterial) and mat.baseColorTexture is not None:
        texture = np.asarray(mat.baseColorTexture.convert("RGB"))
    elif path.lower().endswith(".ply"):
        name = _ply_texture_file(path)
        if name is not None and os.path.exists(os.path.join(os.path.dirname(path), name)):
            texture = read_texture(os.path.join(os.path.dirname(path), name))
    return V, F, uv, texture


def _ply_texture_file(path: str):
    """The image a PLY header names with ``comment TextureFile NAME`` (or None)."""
    with open(path, "rb") as fh:
        for raw in fh:
            line = raw.decode("latin-1").strip()
            if line == "end_header":
                break
            parts = line.split(None, 2)
            if len(parts) == 3 and parts[0] == "comment" and parts[1].lower() == "texturefile":
                return parts[2].strip()
    return None


def load_mesh(path, texture: str | None = None, repair: bool = True,
              merge_tolerance: float = 1e-9) -> Mesh:
    """Read and validate a mesh file.

    Parameters
    ----------
    path : str or path-like
        OBJ, OFF, PLY, STL, GLB or glTF file.
    texture : str, optional
        Texture image to use instead of the one the file names.
    repair : bool
        Run :func:`repair_mesh` (always on in the CLI).
    merge_tolerance : float
        Duplicate-vertex distance, relative to the bounding-box diagonal.

    Raises
    ------
    MeshError
        Missing, unreadable, empty, NaN or unrepairable meshes.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise MeshError(f"mesh file not found: {path}; check the path")
    ext = os.path.splitext(path)[1].lower()
    if ext not in SUPPORTED:
        raise MeshError(f"unsupported mesh format '{ext}' ({path}); use one of {', '.join(SUPPORTED)}")
    if os.path.isdir(path):
        raise MeshError(f"{path} is a folder, not a mesh file; give the path of a mesh file")
    if os.path.getsize(path) == 0:
        raise MeshError(f"mesh file {path} is empty (0 bytes); give a mesh with triangles")
    if not os.access(path, os.R_OK):
        raise MeshError(f"mesh file {path} cannot be read (permission denied); check its permissions")
    n_skipped = n_polygons = 0
    if ext == ".obj":
        V, F, uv, tex, face_map, n_input, n_skipped, n_polygons = _read_obj(path)
    else:
        V, F, uv, tex = _read_trimesh(path)
        face_map = None
    if texture is not None:
        tex = read_texture(texture)
    mesh = Mesh(V, F, uv, tex, face_map=face_map, source=path)
    if n_polygons:
        mesh.repairs.append(f"triangulated {n_polygons} polygons (fans), {len(F)} triangles in all")
    if n_skipped:
        mesh.repairs.append(f"skipped {n_skipped} faces with fewer than 3 vertices")
    if repair:
        mesh = repair_mesh(mesh, merge_tolerance=merge_tolerance)
    return mesh


def from_arrays(V, F, repair: bool = True, **kw) -> Mesh:
    """Build a validated :class:`Mesh` from arrays ``V (n, 3)`` and ``F (m, 3)``."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"vertices must have shape (n, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise MeshError(f"faces must have shape (m, 3), got {F.shape}")
    mesh = Mesh(V, F, **kw)
    return repair_mesh(mesh) if repair else mesh


# ------------------------------------------------------------------------------------ repair


def _directed_edges(F):
    return np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2)


def _select_faces(mesh: Mesh, keep: np.ndarray):
    mesh.F = mesh.F[keep]
    mesh.face_map = mesh.face_map[keep]
    if mesh.uv is not None:
        mesh.uv = mesh.uv[keep]


def _merge_duplicates(mesh: Mesh, tol: float) -> int:
    """Merge vertices closer than ``tol``; the first of each group survives, order kept."""
    from scipy.spatial import cKDTree

    if tol <= 0 or len(mesh.V) < 2:
        return 0
    pairs = cKDTree(mesh.V).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return 0
    n = len(mesh.V)
    g = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    # representative = smallest index of the group, so surviving vertices keep their order
    rep = np.full(label.max() + 1, n, dtype=np.int64)
    np.minimum.at(rep, label, np.arange(n))
    target = rep[label]
    mesh.F = target[mesh.F]
    return int(np.count_nonzero(target != np.arange(n)))


def _drop_unreferenced(mesh: Mesh) -> int:
    used = np.zeros(len(mesh.V), dtype=bool)
    used[mesh.F.ravel()] = True
    n_drop = int(np.count_nonzero(~used))
    if n_drop:
        new_index = np.cumsum(used) - 1
        mesh.V = mesh.V[used]
        mesh.vertex_map = mesh.vertex_map[used]
        mesh.F = new_index[mesh.F]
    return n_drop


def _split_nonmanifold_vertices(mesh: Mesh) -> int:
    """Give every fan of faces around a vertex its own copy of the vertex.

    Corners (face, local index) that share a vertex and an edge belong to the same fan; a vertex
    with more than one fan is a non-manifold ("bow-tie") vertex. Splitting it keeps the geometry.
    """
    F = mesh.F
    m = len(F)
    corner_v = F.ravel()
    c = np.arange(3 * m)
    f, k = c // 3, c % 3
    # Corner (f, k) and corner (f, k+1) are joined by the edge F[f,k]-F[f,k+1]. Two corners of
    # the same vertex in adjacent faces are in the same fan if their faces share an edge
    # through that vertex: link corners through half-edges keyed by (vertex, other vertex).
    nxt = F[f, (k + 1) % 3]
    prv = F[f, (k + 2) % 3]
    keys_out = corner_v * len(mesh.V) + nxt  # edge (v, next) seen from corner at v
    keys_in = corner_v * len(mesh.V) + prv  # edge (v, prev) seen from corner at v
    allkeys = np.concatenate([keys_out, keys_in])
    allc = np.concatenate([c, c])
    order = np.argsort(allkeys, kind="stable")
    sk, sc = allkeys[order], allc[order]
    same = sk[1:] == sk[:-1]
    a, b = sc[:-1][same], sc[1:][same]
    g = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(3 * m, 3 * m))
    _, fan = connected_components(g, directed=False)
    # fans per vertex: the distinct (vertex, fan) pairs, sorted by vertex
    # one int64 key per (vertex, fan) pair: far faster than np.unique(axis=0) on the rows
    n_fan = int(fan.max()) + 1
    ukey, which = np.unique(corner_v * n_fan + fan, return_inverse=True)
    vf = np.stack([ukey // n_fan, ukey % n_fan], 1)
    which = which.ravel()
    fans_per_vertex = np.bincount(vf[:, 0], minlength=len(mesh.V))
    bad = np.flatnonzero(fans_per_vertex > 1)
    if len(bad) == 0:
        return 0
    # the first fan of a vertex keeps it, every other fan gets a new vertex at the same place
    is_first = np.ones(len(vf), dtype=bool)
    is_first[1:] = vf[1:, 0] != vf[:-1, 0]
    new_ids = vf[:, 0].copy()
    extra = np.flatnonzero(~is_first)
    new_ids[extra] = len(mesh.V) + np.arange(len(extra))
    mesh.V = np.concatenate([mesh.V, mesh.V[vf[extra, 0]]])
    mesh.vertex_map = np.concatenate([mesh.vertex_map, mesh.vertex_map[vf[extra, 0]]])
    mesh.F = new_ids[which].reshape(-1, 3)
    return len(bad)


def _row_keys(T: np.ndarray, n: int) -> np.ndarray:
    """One sortable key per row of an (m, 3) index array with entries < n: equal rows, equal
    keys (an int64 where n**3 fits, else a byte string per row)."""
    T = np.asarray(T, dtype=np.int64)
    if n ** 3 < 2**62:
        return (T[:, 0] * n + T[:, 1]) * n + T[:, 2]
    return np.ascontiguousarray(T).view(np.dtype((np.void, 24))).ravel()


def _drop_duplicate_faces(mesh: Mesh) -> tuple[int, int]:
    """Drop repeated faces; returns (duplicates dropped, fin faces dropped).

    Faces with the same vertices in the same cyclic order are plain duplicates: the first one
    is kept. Two faces with the same vertices in opposite order enclose nothing (a fin folded
    onto itself, e.g. two quads of an artist mesh overlapping in one triangle); when that pair
    makes an edge non-manifold both faces go, which leaves the surface around them intact,
    otherwise (a lone double-sided triangle) the first is kept.
    """
    F = mesh.F
    m = len(F)
    # rotate every face so that its smallest vertex comes first: same orientation <=> same row
    r = np.argmin(F, axis=1)
    rot = F[np.arange(m)[:, None], (r[:, None] + np.arange(3)) % 3]
    _, first = np.unique(_row_keys(rot, len(mesh.V)), return_index=True)
    keep = np.zeros(m, dtype=bool)
    keep[first] = True
    n_dup = m - len(first)
    # opposite pairs among the survivors share their sorted vertex triple
    idx = np.flatnonzero(keep)
    _, inv, cnt = np.unique(_row_keys(np.sort(F[idx], axis=1), len(mesh.V)), return_inverse=True,
                            return_counts=True)
    inv = inv.ravel()
    paired = cnt[inv] > 1
    n_fin = 0
    if np.any(paired):
        _, _, _, counts, keys = face_adjacency(F[idx], len(mesh.V))
        de = _directed_edges(F[idx])
        ekey = np.minimum(de[:, 0], de[:, 1]) * len(mesh.V) + np.maximum(de[:, 0], de[:, 1])
        over = (counts[np.searchsorted(keys, ekey)] > 2).reshape(-1, 3).any(1)
        group_over = np.zeros(len(cnt), dtype=bool)
        group_over[inv[paired & over]] = True
        drop_both = paired & group_over[inv]
        # pairs kept: drop the second member only
        _, first_of_group = np.unique(inv, return_index=True)
        is_first = np.zeros(len(idx), dtype=bool)
        is_first[first_of_group] = True
        drop = drop_both | (paired & ~group_over[inv] & ~is_first)
        keep[idx[drop]] = False
        n_fin = int(np.count_nonzero(drop_both))
        n_dup += int(np.count_nonzero(drop & ~drop_both))
    if n_dup or n_fin:
        _select_faces(mesh, keep)
    return n_dup, n_fin


def face_adjacency(F: np.ndarray, n_vertices: int):
    """Pairs of faces sharing an (undirected) edge.

    Returns
    -------
    fa, fb : (k,) int64
        Adjacent face pairs.
    same_dir : (k,) bool
        True where both faces traverse the shared edge in the same direction (inconsistent
        orientation).
    edge_count : (e,) int64
        Number of faces on each undirected edge (to find non-manifold edges).
    """
    m = len(F)
    de = _directed_edges(F)
    lo, hi = de.min(1), de.max(1)
    key = lo * n_vertices + hi
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    order = np.argsort(inv, kind="stable")
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    manifold = counts == 2
    first = order[start[manifold]]
    second = order[start[manifold] + 1]
    fa, fb = first // 3, second // 3
    same_dir = de[first, 0] == de[second, 0]
    return fa, fb, same_dir, counts, uniq


def _orient(mesh: Mesh) -> tuple[int, int]:
    """Make face orientation consistent per component.

    Flipping is a signed-graph problem: ``flip[f] xor flip[g]`` must equal ``same_dir`` for
    every pair of adjacent faces. Its solution is read off the connected components of the
    double cover whose nodes are the states ``(face, flipped)``: ``(f, s)`` is joined to
    ``(g, s xor same_dir)``. A component is non-orientable exactly when ``(f, 0)`` and
    ``(f, 1)`` end up connected (a Moebius strip). Of the two consistent orientations of a
    component, a closed one gets outward normals (positive volume); an open one keeps the
    orientation of the majority of its input faces.

    Returns
    -------
    n_flipped : int
        Faces flipped to make the orientation consistent.
    n_inside_out : int
        Consistently oriented closed components that were inside out and got reversed.
    """
    m = len(mesh.F)
    fa, fb, same_dir, counts, _ = face_adjacency(mesh.F, len(mesh.V))
    g = sp.coo_matrix((np.ones(len(fa)), (fa, fb)), shape=(m, m))
    n_comp, comp = connected_components(g, directed=False)
    s = same_dir.astype(np.int64)
    rows = np.concatenate([fa, fa + m])
    cols = np.concatenate([fb + m * s, fb + m * (1 - s)])
    cover = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(2 * m, 2 * m))
    _, label = connected_components(cover, directed=False)
    if np.any(label[:m] == label[m:]):
        raise MeshError(
            "mesh is not orientable (e.g. a Moebius strip): its faces cannot be given one "
            "consistent orientation; cut the mesh or remesh it"
        )
    root = np.full(n_comp, m, dtype=np.int64)
    np.minimum.at(root, comp, np.arange(m))
    # flip[f]: the state "f flipped" is connected to "root of f's component unflipped"
    flip = label[m + np.arange(m)] == label[root[comp]]
    # A component is closed when none of its edges is a boundary edge.
    F, V = mesh.F, mesh.V
    de = _directed_edges(F)
    key = np.minimum(de[:, 0], de[:, 1]) * len(V) + np.maximum(de[:, 0], de[:, 1])
    _, inv = np.unique(key, return_inverse=True)
    on_boundary = counts[inv.ravel()] == 1
    open_comp = np.zeros(n_comp, dtype=bool)
    open_comp[comp[np.repeat(np.arange(m), 3)[on_boundary]]] = True
    # Signed volume of the consistently oriented components, about the centroid for rounding.
    Fo = np.where(flip[:, None], F[:, ::-1], F)
    Vc = V - V.mean(0)
    vol = np.einsum("ij,ij->i", Vc[Fo[:, 0]], np.cross(Vc[Fo[:, 1]], Vc[Fo[:, 2]]))
    comp_vol = np.bincount(comp, weights=vol, minlength=n_comp)
    n_flip = np.bincount(comp, weights=flip.astype(np.float64), minlength=n_comp)
    n_faces = np.bincount(comp, minlength=n_comp)
    invert = np.where(open_comp, n_flip > n_faces - n_flip, comp_vol < 0)
    final = flip ^ invert[comp]
    if np.any(final):
        mesh.F[final] = mesh.F[final][:, ::-1]
        if mesh.uv is not None:
            mesh.uv[final] = mesh.uv[final][:, ::-1]
    was_consistent = n_flip == 0
    inside_out = was_consistent & invert & ~open_comp
    n_inconsistent_faces = int(np.count_nonzero(final & ~inside_out[comp]))
    return n_inconsistent_faces, int(np.count_nonzero(inside_out))


def repair_mesh(mesh: Mesh, merge_tolerance: float = 1e-9, area_tolerance: float = 1e-14) -> Mesh:
    """Validate and repair a mesh in the order listed in the module docstring.

    Parameters
    ----------
    mesh : Mesh
        Input (not modified).
    merge_tolerance : float
        Vertices closer than this times the bounding-box diagonal are merged.
    area_tolerance : float
        Faces with area below this times the squared diagonal are dropped.

    Returns
    -------
    Mesh
        The repaired mesh; ``repairs`` lists each change.

    Raises
    ------
    MeshError
        Empty mesh, NaN/inf, bad indices, non-manifold edges, non-orientable surface.
    """
    mesh = mesh.copy()
    src = f"{mesh.source}: " if mesh.source else ""
    if len(mesh.V) == 0 or len(mesh.F) == 0:
        raise MeshError(
            f"{src}mesh is empty: no triangles could be read ({len(mesh.V)} vertices, {len(mesh.F)} "
            "faces); the file has no faces or is corrupt; give a mesh with triangles"
        )
    if not np.all(np.isfinite(mesh.V)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(mesh.V), axis=1)))
        raise MeshError(f"{src}{bad} vertices have NaN or infinite coordinates; fix the file before meshing")
    bad_f = np.flatnonzero(np.any((mesh.F < 0) | (mesh.F >= len(mesh.V)), axis=1))
    if len(bad_f):
        f0 = int(bad_f[0])
        raise MeshError(
            f"{src}{len(bad_f)} faces refer to vertices that do not exist (index out of range; e.g. "
            f"face {f0} has 0-based vertex indices {mesh.F[f0].tolist()} but there are {len(mesh.V)} "
            "vertices); the file is corrupt or truncated"
        )
    diag = mesh.diagonal
    if diag <= 0:
        raise MeshError(f"{src}all vertices coincide; the mesh has no extent")

    n_merged = _merge_duplicates(mesh, merge_tolerance * diag)
    if n_merged:
        mesh.repairs.append(f"merged {n_merged} duplicate vertices")

    F = mesh.F
    repeated = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    V = mesh.V
    area2 = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    degenerate = repeated | (area2 <= 2 * area_tolerance * diag**2)
    if np.any(degenerate):
        _select_faces(mesh, ~degenerate)
        mesh.repairs.append(f"dropped {int(degenerate.sum())} degenerate (zero-area) faces")

    n_dup, n_fin = _drop_duplicate_faces(mesh)
    if n_dup:
        mesh.repairs.append(f"dropped {n_dup} duplicate faces")
    if n_fin:
        mesh.repairs.append(
            f"dropped {n_fin} coincident faces of opposite orientation (folded-over fins)"
        )
    if len(mesh.F) == 0:
        raise MeshError(f"{src}no valid faces remain after dropping degenerate ones; the mesh is empty")

    _, _, _, counts, keys = face_adjacency(mesh.F, len(mesh.V))
    nm = counts > 2
    if np.any(nm):
        k = keys[nm][0]
        a, b = divmod(int(k), len(mesh.V))
        raise MeshError(
            f"{src}{int(nm.sum())} non-manifold edges (3 or more faces on one edge, e.g. between "
            f"input vertices {int(mesh.vertex_map[a])} and {int(mesh.vertex_map[b])} (0-based) at "
            f"{np.round(mesh.V[a], 4).tolist()}); clean the mesh "
            "(e.g. separate touching parts) and try again"
        )

    n, inside_out = _orient(mesh)
    if inside_out:
        mesh.repairs.append(f"reversed {inside_out} closed inside-out components (normals now point outward)")
    if n:
        mesh.repairs.append(f"flipped {n} faces to make the orientation consistent")
    n = _split_nonmanifold_vertices(mesh)
    if n:
        mesh.repairs.append(f"split {n} non-manifold vertices")
    # merged duplicates are unreferenced now; report only the others
    n = _drop_unreferenced(mesh) - n_merged
    if n:
        mesh.repairs.append(f"dropped {n} unreferenced vertices")
    return mesh


# ------------------------------------------------------------------------------------ report


@dataclass
class MeshReport:
    n_vertices: int
    n_faces: int
    n_edges: int
    n_components: int
    n_boundary_loops: int
    genus: int
    euler_characteristic: int
    closed: bool
    bbox_min: list
    bbox_max: list
    diagonal: float
    has_uv: bool
    has_texture: bool
    repairs: list

    def lines(self) -> list[str]:
        return [
            f"vertices        {self.n_vertices}",
            f"faces           {self.n_faces}",
            f"edges           {self.n_edges}",
            f"components      {self.n_components}",
            f"boundary loops  {self.n_boundary_loops}",
            f"genus           {self.genus}",
            f"euler char.     {self.euler_characteristic}",
            f"closed          {'yes' if self.closed else 'no'}",
            f"bbox min        {' '.join(f'{x:.6g}' for x in self.bbox_min)}",
            f"bbox max        {' '.join(f'{x:.6g}' for x in self.bbox_max)}",
            f"diagonal        {self.diagonal:.6g}",
            f"uv / texture    {'yes' if self.has_uv else 'no'} / {'yes' if self.has_texture else 'no'}",
            "repairs         " + ("; ".join(self.repairs) if self.repairs else "none"),
        ]


def mesh_report(mesh: Mesh) -> MeshReport:
    """Counts, components, boundary loops and genus (summed over components)."""
    from .geometry import edge_topology

    topo = edge_topology(mesh.F, len(mesh.V))
    m = len(mesh.F)
    fa, fb = topo.edge_faces[topo.interior, 0], topo.edge_faces[topo.interior, 1]
    g = sp.coo_matrix((np.ones(len(fa)), (fa, fb)), shape=(m, m))
    n_comp, comp = connected_components(g, directed=False)
    bedges = topo.edges[topo.boundary]
    n_loops_per_comp = np.zeros(n_comp, dtype=np.int64)
    if len(bedges):
        nv = len(mesh.V)
        bg = sp.coo_matrix((np.ones(len(bedges)), (bedges[:, 0], bedges[:, 1])), shape=(nv, nv))
        _, vlab = connected_components(bg, directed=False)
        loop_ids = np.unique(vlab[bedges[:, 0]])
        # component of each loop: component of a face on one of its edges
        bface = topo.edge_faces[topo.boundary].max(1)
        loop_of_edge = vlab[bedges[:, 0]]
        _, first = np.unique(loop_of_edge, return_index=True)
        np.add.at(n_loops_per_comp, comp[bface[first]], 1)
        n_loops = len(loop_ids)
    else:
        n_loops = 0
    # Euler characteristic per component: chi = V - E + F
    vcomp = np.zeros(len(mesh.V), dtype=np.int64)
    vcomp[mesh.F.ravel()] = np.repeat(comp, 3)
    Vc = np.bincount(vcomp, minlength=n_comp)
    Fc = np.bincount(comp, minlength=n_comp)
    ecomp = comp[topo.edge_faces.max(1)]
    Ec = np.bincount(ecomp, minlength=n_comp)
    chi_c = Vc - Ec + Fc
    genus_c = (2 - n_loops_per_comp - chi_c) // 2
    return MeshReport(
        n_vertices=len(mesh.V), n_faces=m, n_edges=len(topo.edges), n_components=int(n_comp),
        n_boundary_loops=int(n_loops), genus=int(genus_c.sum()),
        euler_characteristic=int(chi_c.sum()), closed=not np.any(topo.boundary),
        bbox_min=mesh.V.min(0).tolist(), bbox_max=mesh.V.max(0).tolist(), diagonal=mesh.diagonal,
        has_uv=mesh.uv is not None, has_texture=mesh.texture is not None, repairs=list(mesh.repairs),
    )
