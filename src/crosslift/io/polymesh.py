"""io.polymesh."""

from __future__ import annotations

import os

import numpy as np
import trimesh

from crosslift.core.topology import polygon_corners
from crosslift.errors import InputError, MeshError
from crosslift.io.atomic import atomic_write
from crosslift.io.obj import polygons_of_fans, read_obj
from crosslift.io.off import read_off
from crosslift.io.ply import PlyError, read_ply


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


def read_polygon_off(path):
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


def read_polygon_ply(path):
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


def read_polygon_mesh(path):
    """Read a polygon mesh: OBJ, OFF and PLY keep their polygons (the package's own readers);
    STL and glTF are read through trimesh (triangles).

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
        V, faces = read_polygon_off(path)
    elif ext == ".ply":
        V, faces = read_polygon_ply(path)
    elif ext in (".stl", ".glb", ".gltf"):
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
