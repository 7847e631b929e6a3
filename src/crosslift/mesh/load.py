"""Mesh input, validation and repair: the one validator every entry point uses.

:func:`load_mesh` reads a file (OBJ, OFF, PLY, STL, GLB/glTF) into a :class:`Mesh`, keeping
per-corner UVs and the texture image where the file has them (OBJ through its ``mtllib`` /
``map_Kd``, glTF/GLB through the base-colour texture, PLY through ``comment TextureFile``),
vertex colours (OBJ ``v x y z r g b``, PLY ``red green blue``, OFF/glTF through trimesh) and the
OBJ's materials (``usemtl``) and groups (``g``, else ``o``), which the quads keep
(:mod:`crosslift.quad.attributes`),
then :func:`repair_mesh` checks it and fixes what can be fixed safely:

* NaN/inf coordinates, out-of-range indices and empty meshes are refused;
* polygons are fan-triangulated (OBJ; negative indices count back as the format says);
* duplicate vertices are merged (tolerance relative to the bounding-box diagonal, so any scale
  works);
* faces with a repeated vertex or zero area are dropped; of faces with the same vertices in the
  same order the first is kept; a pair with opposite order (a fin folded onto itself) is dropped
  when it makes an edge non-manifold;
* non-manifold edges (three or more faces on one edge, where parts touch) are split: the faces
  around such an edge are paired, each pair the two sides of one part's surface there, and each
  pair gets its own copy of the edge (:mod:`crosslift.mesh.nonmanifold`); a mesh with such edges
  on more than half its faces is no surface and is refused;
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

import os
import warnings

import numpy as np

from crosslift.errors import ImageError, MeshError
from crosslift.io.images import read_image
from crosslift.io.material import asset_file, material_library, material_texture
from crosslift.io.obj import read_obj
from crosslift.io.off import read_off
from crosslift.io.paths import require_regular_file
from crosslift.io.ply import PlyError, polygons_to_triangles, read_ply
from crosslift.io.trimesh_files import AssetFiles, check_head
from crosslift.limits import mesh_file_bytes, require_memory
from crosslift.mesh.repair import repair_mesh
from crosslift.mesh.types import Mesh

SUPPORTED = (".obj", ".off", ".ply", ".stl", ".glb", ".gltf")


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
    d = read_obj(path)
    mtl = _material_file(path, d.mtllib) if d.mtllib else None
    texture, texture_file = _read_mtl_texture(mtl) if mtl else (None, None)
    attributes = _obj_attributes(d, mtl)
    attributes["texture_file"] = texture_file
    return d.V, d.F, d.uv, texture, d.poly_of_tri, d.n_poly, d.n_skipped, d.n_polygons, attributes


def _material_file(path: str, mtllib: str) -> str | None:
    """The OBJ's material library when it is a file inside the OBJ's folder
    (:func:`crosslift.io.material.material_library`), else None with a warning: a file
    elsewhere is never read."""
    mtl, why = material_library(path, mtllib)
    if why == "missing":
        warnings.warn(f"material file {os.path.join(os.path.dirname(path), mtllib)} not found; the mesh is read "
                      "without its texture", UserWarning, stacklevel=2)
    elif mtl is None:
        warnings.warn(f"material file {mtllib} of {path} is not read ({why}: only a regular file inside the "
                      "mesh's folder is); the mesh is read without its materials' texture", UserWarning, stacklevel=2)
    elif not _readable(mtl):
        # as for a missing one: the geometry does not need it (the texture prior says so itself)
        warnings.warn(f"material file {mtl} cannot be read (no permission or not a readable file); the mesh is "
                      "read without its texture", UserWarning, stacklevel=2)
        return None
    return mtl


def _readable(path: str) -> bool:
    try:
        with open(path, "rb") as fh:
            fh.read(1)
    except OSError:
        return False
    return True


def _obj_attributes(d, mtl: str | None) -> dict:
    """The :class:`Mesh` attributes of an OBJ besides geometry and UVs: vertex colours, the
    material and group of every triangle (through its face line), the material library."""
    out: dict = {"vertex_colors": d.vertex_colors}
    if d.poly_material is not None:
        out.update(face_material=d.poly_material[d.poly_of_tri], materials=d.materials)
    if d.poly_group is not None:
        out.update(face_group=d.poly_group[d.poly_of_tri], groups=d.groups)
    out["material_file"] = mtl
    return out


def _read_mtl_texture(mtl_path: str):
    """The ``map_Kd`` image of a material file and its path, or (None, None) with a warning
    when the image is missing, unreadable or not inside the material file's folder
    (:func:`crosslift.io.material.material_texture`): geometry-only runs do not need it (the
    texture prior says so itself when the mesh has no texture)."""
    img_path, name, why = material_texture(mtl_path)
    if img_path is None:
        if name:
            where = os.path.join(os.path.dirname(mtl_path), name)
            what = "not found" if why == "missing" else f"not read ({why})"
            warnings.warn(f"texture {where} (map_Kd of {mtl_path}) {what}; the mesh is read without its texture",
                          UserWarning,
                          stacklevel=2)
        return None, None
    try:
        return read_texture(img_path), img_path
    except MeshError as exc:
        warnings.warn(f"{exc}; the mesh is read without its texture", UserWarning, stacklevel=2)
        return None, None


def read_texture(path: str) -> np.ndarray:
    """Read a texture image as (h, w, 3) uint8 RGB."""
    try:
        return read_image(path, "texture image", over_white=False)
    except ImageError as exc:
        raise MeshError(str(exc)) from exc


def _read_off(path: str):
    """Read an OFF with :func:`crosslift.io.off.read_off` (the reader of polygon OFF files too);
    polygons are fanned and mapped back to their face."""
    d = read_off(path)
    F, poly, n_polygons, n_skipped = polygons_to_triangles(d.corners, d.sizes)
    return d.V, F, poly, n_skipped, n_polygons


def _read_trimesh(path: str):
    """Read STL, GLB or glTF through trimesh, without its processing (which would
    merge and reorder vertices); a scene of several meshes is concatenated. The files a glTF
    names are read through :class:`AssetFiles`."""
    import trimesh  # on demand: STL and glTF only (its import would slow every start)

    require_memory(mesh_file_bytes(os.path.getsize(path)), f"reading the mesh file {path}",
                   "decimate or split the mesh file, or use a machine with more memory")
    check_head(path)
    try:
        loaded = trimesh.load(path, process=False, force="mesh", resolver=AssetFiles(path))
    except MeshError:
        raise
    except Exception as exc:  # trimesh raises many types for corrupt files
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
    # glTF keeps the texture as the PBR baseColorTexture
    if isinstance(mat, trimesh.visual.material.PBRMaterial) and mat.baseColorTexture is not None:
        texture = np.asarray(mat.baseColorTexture.convert("RGB"))
    colors = None
    if getattr(visual, "kind", None) == "vertex" and len(getattr(visual, "vertex_colors", ())) == len(V):
        colors = np.asarray(visual.vertex_colors, dtype=np.float64)[:, :3] / 255.0
    return V, F, uv, texture, colors


def _read_ply(path: str):
    """Read a PLY with the vectorized reader of :mod:`crosslift.io.ply` (ASCII, binary of either
    byte order, polygons, triangle strips); polygons are fanned and mapped back to their face."""
    try:
        d = read_ply(path)
    except PlyError as exc:
        raise MeshError(f"cannot read mesh {path}: {exc}; re-export the file") from exc
    except OSError as exc:
        raise MeshError(f"cannot read mesh {path} ({exc}); check the path and permissions") from exc
    texture = tex_path = None
    if d.texture_file is not None:
        tex_path, why = asset_file(d.texture_file, os.path.dirname(os.path.abspath(path)))
        if tex_path is not None:
            texture = read_texture(tex_path)
        elif why != "missing":
            warnings.warn(f"texture {d.texture_file} of {path} is not read ({why}: only a regular file inside the "
                          "mesh's folder is); the mesh is read without its texture", UserWarning, stacklevel=2)
    return d.V, d.F, d.uv, texture, tex_path, d.face_of_tri, d.n_skipped, d.n_polygons, d.vertex_colors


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
    require_regular_file(path, "mesh file", MeshError)
    if os.path.getsize(path) == 0:
        raise MeshError(f"mesh file {path} is empty (0 bytes); give a mesh with triangles")
    if not os.access(path, os.R_OK):
        raise MeshError(f"mesh file {path} cannot be read (permission denied); check its permissions")
    n_skipped = n_polygons = 0
    attributes: dict = {}
    if ext == ".obj":
        V, F, uv, tex, face_map, n_input, n_skipped, n_polygons, attributes = _read_obj(path)
    elif ext == ".ply":
        V, F, uv, tex, tex_file, face_map, n_skipped, n_polygons, colors = _read_ply(path)
        attributes.update(vertex_colors=colors, texture_file=tex_file)
    elif ext == ".off":
        V, F, face_map, n_skipped, n_polygons = _read_off(path)
        uv = tex = None
    else:
        V, F, uv, tex, colors = _read_trimesh(path)
        attributes.update(vertex_colors=colors, texture_file=path if tex is not None else None)
        face_map = None
    if texture is not None:
        tex = read_texture(texture)
        attributes["texture_file"] = os.fspath(texture)
    mesh = Mesh(V, F, uv, tex, face_map=face_map, source=path, **attributes)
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
