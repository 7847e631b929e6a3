"""mesh.repair."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from crosslift.errors import MeshError
from crosslift.mesh.nonmanifold import pair_faces_at_edges, split_fans
from crosslift.mesh.types import Mesh

# a mesh whose non-manifold edges, split, leave more than this share of its faces in pieces of
# SOUP_PIECE faces or fewer is no surface (faces stacked on shared edges): refused; otherwise
# the touching parts are separated
NONMANIFOLD_SHARE = 0.5
# ... the pieces of at most this many faces the split leaves them in
SOUP_PIECE = 2


def _directed_edges(F):
    return np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2)


def _select_faces(mesh: Mesh, keep: np.ndarray):
    mesh.F = mesh.F[keep]
    mesh.face_map = mesh.face_map[keep]
    if mesh.uv is not None:
        mesh.uv = mesh.uv[keep]


def _merge_duplicates(mesh: Mesh, tol: float) -> int:
    """Merge vertices closer than ``tol``; the first of each group survives, order kept."""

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


def _split(mesh: Mesh, side_label: np.ndarray | None = None) -> int:
    """Give every fan of faces around a vertex its own copy of the vertex
    (:func:`crosslift.mesh.nonmanifold.split_fans`); returns the vertices split."""
    F, source, n = split_fans(mesh.F, len(mesh.V), side_label)
    if len(source) > len(mesh.V):
        extra = source[len(mesh.V):]
        mesh.V = np.concatenate([mesh.V, mesh.V[extra]])
        mesh.vertex_map = np.concatenate([mesh.vertex_map, mesh.vertex_map[extra]])
        mesh.F = F
    return n


def _split_nonmanifold_edges(mesh: Mesh, adjacency, src: str) -> tuple[int, tuple]:
    """Split the edges with three or more faces, where parts touch: their faces paired around
    each edge (:func:`crosslift.mesh.nonmanifold.pair_faces_at_edges`), each pair with its own
    copy of the edge. Refused where so much of the mesh is non-manifold that it is no surface
    (a soup of triangles, :func:`_refuse_soup`). Returns the edges split and one of them
    (its input vertices and position) for the message."""
    fa, fb, _, counts, keys, inverse = adjacency
    nm = counts > 2
    if not np.any(nm):
        return 0, ()
    a, b = divmod(int(keys[nm][0]), len(mesh.V))
    example = (int(mesh.vertex_map[a]), int(mesh.vertex_map[b]), np.round(mesh.V[a], 4).tolist())
    g = sp.coo_matrix((np.ones(len(fa)), (fa, fb)), shape=(len(mesh.F),) * 2)
    _, part = connected_components(g, directed=False)
    _split(mesh, pair_faces_at_edges(mesh.V, mesh.F, inverse, counts, part))
    return int(nm.sum()), example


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


def face_adjacency(F: np.ndarray, n_vertices: int, return_inverse: bool = False):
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
    keys : (e,) int64 edge keys ``lo * n_vertices + hi``, sorted
    inverse : (3 m,) int64, only with ``return_inverse``: the edge of every face side
    """
    de = _directed_edges(F)
    lo, hi = de.min(1), de.max(1)
    key = lo * n_vertices + hi
    # one stable sort gives what np.unique(return_inverse, return_counts) and a stable argsort
    # of the inverse gave (two sorts of 3m keys: most of the repair time of large meshes)
    order = np.argsort(key, kind="stable")
    sk = key[order]
    flag = np.empty(len(sk), dtype=bool)
    flag[:1] = True
    flag[1:] = sk[1:] != sk[:-1]
    start = np.flatnonzero(flag)
    uniq = sk[start]
    counts = np.diff(np.append(start, len(sk)))
    manifold = counts == 2
    first = order[start[manifold]]
    second = order[start[manifold] + 1]
    fa, fb = first // 3, second // 3
    same_dir = de[first, 0] == de[second, 0]
    if return_inverse:
        inv = np.empty(len(key), dtype=np.int64)
        inv[order] = np.cumsum(flag) - 1
        return fa, fb, same_dir, counts, uniq, inv
    return fa, fb, same_dir, counts, uniq


def _orient(mesh: Mesh, adjacency=None) -> tuple[int, int]:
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
    # ``adjacency``: face_adjacency(mesh.F, n, return_inverse=True), when the caller has it
    if adjacency is None:
        adjacency = face_adjacency(mesh.F, len(mesh.V), return_inverse=True)
    fa, fb, same_dir, counts, _, inv = adjacency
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
    on_boundary = counts[inv] == 1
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


# coordinates the renders and solvers handle (float32 ray casting, squared lengths in float64)
MAX_COORDINATE = 1e15
MIN_EXTENT = 1e-20
# a vertex this many times farther from the centre than the rest of the mesh is a typo, not
# geometry: it would set the merge tolerance (relative to the diagonal) and merge everything else
FAR_OUT = 1e6


def check_extent(V, src: str = "") -> None:
    """Refuse coordinates the stages cannot use, naming the vertex: one vertex far out of the
    rest, coordinates beyond ``MAX_COORDINATE`` or a mesh smaller than ``MIN_EXTENT``.

    ``V`` (n, 3) holds the vertices the faces use (so unused far-out vertices are just dropped)."""
    V = np.asarray(V, dtype=np.float64)
    if len(V) < 2:
        return
    centre = np.median(V, axis=0)
    dist = np.linalg.norm(V - centre, axis=1)
    typical = float(np.percentile(dist, 90))
    far = int(np.argmax(dist))
    if dist[far] > FAR_OUT * max(typical, MIN_EXTENT) and typical > 0:
        raise MeshError(f"{src}vertex {far + 1} of the used vertices is at {V[far].tolist()}, "
                        f"{dist[far] / typical:.2g} times farther out than the rest of the mesh; fix or remove it")
    big = float(np.abs(V).max())
    if big > MAX_COORDINATE:
        raise MeshError(f"{src}coordinates up to {big:.3g} are too large to render and solve accurately; "
                        f"scale the mesh so that its coordinates stay below {MAX_COORDINATE:g}")
    ext = float(np.linalg.norm(V.max(0) - V.min(0)))
    if 0 < ext < MIN_EXTENT:
        raise MeshError(f"{src}the mesh is only {ext:.3g} across, too small to render and solve accurately; "
                        f"scale it up (any unit between {MIN_EXTENT:g} and {MAX_COORDINATE:g} works)")


def _by_input(mesh: Mesh) -> dict:
    """The per-vertex and per-face attributes (colours, materials, groups) indexed by input vertex /
    face, so that :func:`_from_input` can give them to the repaired mesh through its maps."""
    out = {}
    if mesh.vertex_colors is not None:
        a = np.zeros((int(mesh.vertex_map.max()) + 1, mesh.vertex_colors.shape[1]))
        a[mesh.vertex_map] = mesh.vertex_colors
        out["vertex_colors"] = a
    for name in ("face_material", "face_group"):
        if getattr(mesh, name) is not None:
            a = np.full(int(mesh.face_map.max()) + 1, -1, dtype=np.int64)
            a[mesh.face_map] = getattr(mesh, name)
            out[name] = a
    return out


def _from_input(mesh: Mesh, by_input: dict) -> None:
    for name, a in by_input.items():
        setattr(mesh, name, a[mesh.vertex_map] if name == "vertex_colors" else a[mesh.face_map])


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
    if len(mesh.V) and len(mesh.F):
        _check_attributes(mesh, src)
        by_input = _by_input(mesh)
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
    check_extent(mesh.V[np.unique(mesh.F)], src)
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

    adjacency = face_adjacency(mesh.F, len(mesh.V), return_inverse=True)
    n_edges, example = _split_nonmanifold_edges(mesh, adjacency, src)
    if n_edges:
        mesh.repairs.append(f"split {n_edges} non-manifold edges (parts touching there were separated)")
        adjacency = face_adjacency(mesh.F, len(mesh.V), return_inverse=True)

    n, inside_out = _orient(mesh, adjacency)
    if inside_out:
        mesh.repairs.append(f"reversed {inside_out} closed inside-out components (normals now point outward)")
    if n:
        mesh.repairs.append(f"flipped {n} faces to make the orientation consistent")
    n = _split(mesh)
    if n:
        mesh.repairs.append(f"split {n} non-manifold vertices")
    _refuse_soup(mesh, src, n_edges, example)
    # merged duplicates are unreferenced now; report only the others
    n = _drop_unreferenced(mesh) - n_merged
    if n:
        mesh.repairs.append(f"dropped {n} unreferenced vertices")
    _from_input(mesh, by_input)
    return mesh


def _refuse_soup(mesh: Mesh, src: str, n_nonmanifold_edges: int, example: tuple) -> None:
    """No surface: most faces (more than :data:`NONMANIFOLD_SHARE`) in pieces of
    :data:`SOUP_PIECE` faces or fewer once touching parts are split, either around split
    non-manifold edges (faces stacked on shared edges) or in four or more such pieces (a soup of
    unrelated triangles). A mesh of one or two lone triangles is a surface, and so are touching
    parts that come apart into surfaces (a cube and a tetrahedron in one corner)."""
    F, n = mesh.F, len(mesh.V)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    lab = connected_components(sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)),
                               directed=False)[1][F[:, 0]]
    per_piece = np.bincount(lab)
    tiny = per_piece[lab] <= SOUP_PIECE
    n_tiny_pieces = int(np.count_nonzero((per_piece > 0) & (per_piece <= SOUP_PIECE)))
    if np.count_nonzero(tiny) <= NONMANIFOLD_SHARE * len(F) or not (n_nonmanifold_edges or n_tiny_pieces >= 4):
        return
    what = f"{np.count_nonzero(tiny)} of {len(F)} faces lie in pieces of {SOUP_PIECE} faces or fewer"
    if n_nonmanifold_edges:
        a, b, at = example
        raise MeshError(
            f"{src}{n_nonmanifold_edges} non-manifold edges (3 or more faces on one edge, e.g. between input "
            f"vertices {a} and {b} (0-based) at {at}), and split there {what}: this is not a surface; give a "
            "mesh whose faces form surfaces"
        )
    f0 = int(np.flatnonzero(tiny)[0])
    raise MeshError(
        f"{src}{what} (e.g. face {int(mesh.face_map[f0]) if mesh.face_map is not None else f0} at "
        f"{np.round(mesh.V[F[f0, 0]], 4).tolist()}): a soup of unrelated triangles, not a surface; weld its "
        "vertices (triangles stored apart farther than 1e-9 of the diagonal) or give a mesh whose faces form "
        "surfaces"
    )


def _check_attributes(mesh: Mesh, src: str) -> None:
    """Attributes of the right length (a mismatch would index the wrong vertices or faces)."""
    if mesh.vertex_colors is not None and len(mesh.vertex_colors) != len(mesh.V):
        raise MeshError(f"{src}{len(mesh.vertex_colors)} vertex colours for {len(mesh.V)} vertices; "
                        "give one per vertex")
    for name in ("face_material", "face_group"):
        a = getattr(mesh, name)
        if a is not None and len(a) != len(mesh.F):
            raise MeshError(f"{src}{len(a)} values of {name} for {len(mesh.F)} faces; give one per face")
