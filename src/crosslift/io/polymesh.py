"""io.polymesh: polygon meshes in and out (the quad meshes of ``crosslift quad`` / ``run`` and the
meshes ``crosslift eval`` reads).

:func:`write_polygon_mesh` is the one place that picks the writer by the file's extension:
OBJ (``vt`` per corner, ``usemtl``, ``g``, vertex colours), PLY (binary, vertex colours, corner
``texcoord``), OFF, and glTF/GLB as triangles (glTF has no quads: every quad is split along
its 0-2 diagonal, and a note says so)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from PIL import Image

from crosslift.core.topology import PolygonFaces, polygon_corners
from crosslift.errors import InputError, MeshError
from crosslift.io.atomic import atomic_write
from crosslift.io.obj import polygons_of_fans, read_obj, write_obj
from crosslift.io.off import read_off, write_off
from crosslift.io.paths import StrPath, require_regular_file
from crosslift.io.ply import PlyError, polygons_to_triangles, read_ply, write_ply
from crosslift.io.trimesh_files import AssetFiles, check_head

if TYPE_CHECKING:
    import trimesh

# quad-mesh formats by extension; the triangle ones get a note
POLYGON_FORMATS = (".obj", ".ply", ".off")
TRIANGLE_FORMATS = (".glb", ".gltf")
OUTPUT_FORMATS = POLYGON_FORMATS + TRIANGLE_FORMATS


def _uniform(polys: list) -> np.ndarray | list:
    """An (m, k) array when all polygons have k corners, else the list of (k_i,) arrays."""
    if polys and all(len(p) == len(polys[0]) for p in polys):
        return np.array(polys, dtype=np.int64).reshape(len(polys), len(polys[0]))
    return [np.asarray(p, dtype=np.int64) for p in polys]


def read_polygon_obj(path: StrPath) -> tuple[np.ndarray, np.ndarray | list]:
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
    try:
        d = read_obj(path)
    except MeshError as exc:
        raise InputError(f"cannot read OBJ {path}: {exc}") from exc
    if d.n_skipped:
        raise InputError(f"cannot read OBJ {path}: {d.n_skipped} face(s) with fewer than 3 vertices; fix or "
                         "re-export the file")
    if len(d.F) and int(d.F.min()) < 0:
        raise InputError(f"cannot read OBJ {path}: a face index is out of range (file has {len(d.V)} "
                         "vertices); fix or re-export the file")
    Va, polys = d.V, [p.tolist() for p in polygons_of_fans(d.F, d.poly_of_tri)]
    return Va, _uniform(polys)


def read_polygon_off(path: StrPath) -> tuple[np.ndarray, np.ndarray | list]:
    """Read an OFF keeping its polygons (:func:`crosslift.io.off.read_off`, the reader of
    input meshes too); returns ``(V, faces)`` as :func:`read_polygon_obj`."""
    try:
        d = read_off(path)
    except MeshError as exc:
        raise InputError(str(exc)) from exc
    if np.any(d.sizes < 3):
        raise InputError(f"cannot read OFF {path}: {int((d.sizes < 3).sum())} face(s) with fewer than 3 "
                         "vertices; fix or re-export the file")
    if len(d.sizes) and np.all(d.sizes == d.sizes[0]):
        return d.V, d.corners.reshape(len(d.sizes), int(d.sizes[0]))
    return d.V, np.split(d.corners, np.cumsum(d.sizes)[:-1])


def read_polygon_ply(path: StrPath) -> tuple[np.ndarray, np.ndarray | list]:
    """Read a PLY keeping its polygons (:func:`crosslift.io.ply.read_ply`, the reader of input
    meshes too; triangle strips come back as triangles); returns ``(V, faces)`` as
    :func:`read_polygon_obj`."""
    try:
        d = read_ply(path)
    except (PlyError, OSError) as exc:
        raise InputError(f"cannot read PLY {path}: {exc}; fix or re-export the file") from exc
    if d.n_skipped:
        raise InputError(f"cannot read PLY {path}: {d.n_skipped} face(s) with fewer than 3 vertices; fix or "
                         "re-export the file")
    if not d.n_polygons:
        return d.V, np.asarray(d.F, dtype=np.int64)
    return d.V, _uniform(polygons_of_fans(d.F, d.face_of_tri))


def read_polygon_mesh(path: StrPath) -> tuple[np.ndarray, np.ndarray | list]:
    """Read a polygon mesh: OBJ, OFF and PLY keep their polygons (the package's own readers);
    STL and glTF are read through trimesh (triangles).

    Returns ``(V (n, 3) float64, faces)`` as :func:`read_polygon_obj`.

    Raises
    ------
    InputError
        Missing, empty or unreadable files.
    """
    import trimesh  # on demand: STL and glTF only (its import would slow every start)

    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"mesh file not found: {path}; check the path")
    require_regular_file(path, "mesh file")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".obj":
        V, faces = read_polygon_obj(path)
    elif ext == ".off":
        V, faces = read_polygon_off(path)
    elif ext == ".ply":
        V, faces = read_polygon_ply(path)
    elif ext in (".stl", ".glb", ".gltf"):
        try:
            check_head(path)
            tm: Any = trimesh.load(path, process=False, force="mesh", resolver=AssetFiles(path))  # type: ignore[arg-type]
            V = np.asarray(tm.vertices, dtype=np.float64)
            faces = np.asarray(tm.faces, dtype=np.int64)
        except MeshError as exc:
            raise InputError(str(exc)) from exc
        except Exception as exc:  # trimesh raises many types for corrupt files
            raise InputError(f"cannot read mesh {path}: {exc}; check that the file is a valid mesh") from exc
    else:
        raise InputError(f"unsupported mesh format '{ext}' ({path}); use .obj, .off, .ply, .stl, .glb or .gltf")
    if len(faces) == 0:
        raise InputError(f"{path} has no faces; give a polygon mesh")
    if not np.all(np.isfinite(V)):
        raise InputError(f"{path} has NaN or infinite vertex coordinates; fix the file")
    return V, faces


def write_polygon_obj(path: StrPath, V: np.ndarray, faces: PolygonFaces) -> None:
    """Write a polygon OBJ (``v`` and ``f`` lines, 1-based) atomically."""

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


def check_output_format(path: StrPath, what: str = "the quad mesh") -> str:
    """The lower-case extension of ``path`` when it is one :func:`write_polygon_mesh` writes.

    Raises
    ------
    InputError
        Any other extension, in one line (called before any work starts).
    """
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in OUTPUT_FORMATS:
        raise InputError(f"cannot write {what} as '{ext or os.path.basename(os.fspath(path))}' ({path}); give a "
                         f"file name ending in {', '.join(OUTPUT_FORMATS)}")
    return ext


def gltf_mesh(V: np.ndarray, faces: PolygonFaces, corner_uv: np.ndarray | None = None,
              vertex_colors: np.ndarray | None = None, texture: np.ndarray | None = None) -> trimesh.Trimesh:
    """The triangles of polygon ``faces`` (fans) as a trimesh for glTF export: with a ``texture``
    and ``corner_uv`` (k per face) the vertices are split where their corners' UVs differ (glTF
    holds one UV per vertex) and the texture is the base colour; else the vertex colours."""
    import trimesh  # on demand: STL and glTF only (its import would slow every start)

    V = np.asarray(V, dtype=np.float64)
    c = polygon_corners(faces, len(V))
    fan, _, _, _ = polygons_to_triangles(np.arange(len(c.vertex)), c.sizes)  # corner indices
    if corner_uv is not None and texture is not None:
        cuv = np.asarray(corner_uv, dtype=np.float64).reshape(-1, 2)
        key = np.c_[c.vertex, np.round(cuv * 1e9)]
        _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        visual = trimesh.visual.TextureVisuals(uv=cuv[first], image=Image.fromarray(np.asarray(texture)[..., :3]))
        return trimesh.Trimesh(V[c.vertex[first]], inv.ravel()[fan], visual=visual, process=False)
    tm = trimesh.Trimesh(V, c.vertex[fan], process=False)
    if vertex_colors is not None:
        c8 = np.clip(np.round(np.asarray(vertex_colors)[:, :3] * 255), 0, 255).astype(np.uint8)
        tm.visual = trimesh.visual.ColorVisuals(tm, vertex_colors=np.hstack([c8, np.full((len(c8), 1), 255, np.uint8)]))
    return tm


def write_polygon_mesh(path: StrPath, V: np.ndarray, faces: PolygonFaces, corner_uv: np.ndarray | None = None,
                       vertex_colors: np.ndarray | None = None, face_material: np.ndarray | None = None,
                       materials: Sequence[str] = (), mtllib: str | None = None, face_group: np.ndarray | None = None,
                       groups: Sequence[str] = (), texture_file: str | None = None,
                       texture: np.ndarray | None = None, perms: int = 0o666) -> str | None:
    """Write a polygon mesh in the format of ``path``'s extension (see the module), atomically.

    Parameters
    ----------
    V : (n, 3) float64
    faces : (m, k) int64 (or a list of (k_i,) arrays for OBJ and OFF without attributes)
    corner_uv : (m, k, 2) float64, optional
        OBJ ``vt`` per corner; PLY ``texcoord`` per face; glTF ``TEXCOORD_0`` with ``texture``
        (vertices split where their corners differ); dropped by OFF.
    vertex_colors : (n, 3) float64 in [0, 1], optional
        OBJ ``v x y z r g b``; PLY ``red green blue``; glTF ``COLOR_0``.
    face_material, materials, mtllib, face_group, groups :
        OBJ ``usemtl``, ``mtllib`` and ``g`` records (:func:`crosslift.io.obj.write_obj`).
    texture_file : str, optional
        PLY ``comment TextureFile``.
    texture : (h, w, 3) uint8, optional
        glTF: the base-colour texture (embedded).
    perms : int
        glTF: the file's permissions at most (the texture file's, so that the copy embedded in
        it is never more readable: :func:`crosslift.io.atomic.file_perms`).

    Returns
    -------
    str or None
        A one-line note on what the format could not hold (glTF: triangles), else None.

    Raises
    ------
    InputError
        An extension that is not one of ``OUTPUT_FORMATS``.
    """
    ext = check_output_format(path)
    if ext == ".obj":
        write_obj(path, V, faces, corner_uv=corner_uv, vertex_colors=vertex_colors, face_material=face_material,
                  materials=materials, mtllib=mtllib, face_group=face_group, groups=groups)
        return None
    if ext == ".ply":
        write_ply(path, V, faces, vertex_colors=vertex_colors, corner_uv=corner_uv,
                  texture_file=texture_file if corner_uv is not None else None)
        return None
    if ext == ".off":
        write_off(path, V, faces)
        return None
    T = gltf_mesh(V, faces, corner_uv, vertex_colors, texture)
    # one self-contained file: a .gltf with its buffer embedded, or a .glb
    data = T.export(file_type="glb") if ext == ".glb" else T.export(file_type="gltf", embed_buffers=True)
    if isinstance(data, dict):
        data = data["model.gltf"]
    with atomic_write(path, "wb", perms=perms) as fh:
        fh.write(data)
    n = polygon_corners(faces).n_faces
    return (f"{os.path.basename(os.fspath(path))}: glTF has no quads, so the {n} faces are written as "
            f"{len(T.faces)} triangles (each quad split along a diagonal); use .obj, .ply or .off to keep the quads")
