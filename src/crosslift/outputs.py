"""Writing results: field files, per-view pictures, diagnostics. Every file goes through
:func:`crosslift.io.atomic.atomic_write`, so an interrupted run leaves no half-written file."""

from __future__ import annotations

import os
import warnings

import numpy as np

from crosslift.core.geometry import dihedral_angles, face_normals
from crosslift.core.topology import edge_indices, edge_topology
from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.field.constraints import sharp_edges
from crosslift.io.atomic import atomic_write, file_perms
from crosslift.io.fieldfiles import (
    FieldData,
    save_field,
    write_rawfield,
    write_rosy,
    write_sharp,
)
from crosslift.io.images import save_png
from crosslift.io.jsonio import write_json
from crosslift.io.material import copy_material_library, skipped_line
from crosslift.io.polymesh import write_polygon_mesh
from crosslift.views.cameras import parse_up, save_cameras
from crosslift.views.render import write_view_images
from crosslift.viz.pictures import (
    AREA_SCALE,
    checkerboard_picture,
    coverage_picture,
    direction_overlay,
    field_picture,
    quad_pictures,
    relative_log_areas,
    textured_quad_picture,
    view_field_picture,
)

__all__ = ["write_field", "write_view_outputs", "write_json", "write_renders",
           "write_field_outputs", "quads_ok", "write_quads", "quad_side_files", "quad_attribute_kwargs",
           "write_quad_outputs", "sharp_records", "write_field_pictures", "write_quad_pictures"]


def write_field(out_dir, mesh, fr, n: int = 4, sharp=None, picture: bool = True,
                picture_resolution: int = 768) -> dict:
    """field.npz, field.rosy (QuadWild), field.rawfield (Directional), field.sharp, field.png
    (``picture_resolution`` pixels per view)."""
    os.makedirs(out_dir, exist_ok=True)
    sv = fr.singular_vertices
    data = FieldData(mesh.V, mesh.F, fr.face_dirs, fr.power, sv, fr.indices[sv], n, mesh.face_map,
                     getattr(fr, "feature_edges", None))
    paths = {"field": os.path.join(out_dir, "field.npz")}
    save_field(paths["field"], data)
    paths["rosy"] = os.path.join(out_dir, "field.rosy")
    write_rosy(paths["rosy"], fr.face_dirs, n)
    paths["rawfield"] = os.path.join(out_dir, "field.rawfield")
    write_rawfield(paths["rawfield"], fr.face_dirs, face_normals(mesh.V, mesh.F), n)
    if sharp is not None and len(sharp):
        paths["sharp"] = os.path.join(out_dir, "field.sharp")
        write_sharp(paths["sharp"], sharp)
    if picture:

        paths["picture"] = os.path.join(out_dir, "field.png")
        save_png(paths["picture"], field_picture(mesh.V, mesh.F, fr.power, n=n, singular_vertices=sv,
                                                   singular_indices=fr.indices[sv],
                                                   resolution=picture_resolution))
    return paths


def write_view_outputs(out_dir, mesh, stages: dict, fr, n: int = 4, cache: dict | None = None,
                       keys: list | None = None) -> list[dict]:
    """Per guidance image: the guidance image, the kept directions and the per-view field.

    ``cache`` (a dict kept across runs) with ``keys`` (one per guidance image, a digest of what
    its pictures are drawn from: :meth:`crosslift.pipeline.guided.FieldMemo.image_key`) keeps
    the pictures of the images whose key is there instead of drawing them again."""

    os.makedirs(out_dir, exist_ok=True)
    render, guidance, dirs = stages["render"], stages["guidance"], stages["directions"]
    counts: dict = {}
    rows = []
    fresh: dict = {}
    for k, (img, v) in enumerate(zip(guidance.images, guidance.view)):
        view = render.views[v]
        s = counts.get(v, 0)
        counts[v] = s + 1
        tag = view.name if s == 0 else f"{view.name}_s{s}"
        row = {"view": view.name, "guidance": os.path.join(out_dir, f"{tag}_guidance.png"),
               "directions": os.path.join(out_dir, f"{tag}_directions.png")}
        save_png(row["guidance"], img)
        key = None if cache is None or keys is None else (keys[k], v, bool(fr.view_fields))
        pictures = cache.get(key) if key is not None and cache is not None else None
        if pictures is None:
            d = dirs[k]
            pictures = (direction_overlay(img, d.mask, d.directions), None)
            if fr.view_fields:
                vf = fr.view_fields[k]
                pictures = (pictures[0], view_field_picture(mesh.V, mesh.F, vf.field, vf.defined, view.raster, n=n))
        save_png(row["directions"], pictures[0])
        if pictures[1] is not None:
            row["field"] = os.path.join(out_dir, f"{tag}_field.png")
            save_png(row["field"], pictures[1])
        if key is not None and cache is not None:
            fresh[key] = pictures
        rows.append(row)
    if cache is not None:
        cache.clear()
        cache.update(fresh)  # only this run's: the cache stays as small as one run's pictures
    return rows


def write_renders(out_dir, render) -> None:
    """cameras.json and the conditioning images of every view (``views/VIEW_<kind>.png``)."""

    save_cameras(os.path.join(out_dir, "cameras.json"), render.cameras)
    write_view_images(render.views, os.path.join(out_dir, "views"))


def sharp_records(mesh, angle_deg: float | None = None, pairs=None) -> list:
    """``(type, face, local edge)`` of every sharp edge (above ``angle_deg``, or the vertex
    ``pairs`` (k, 2) the field was constrained to), for QuadWild's ``.sharp``."""

    topo = edge_topology(mesh.F, len(mesh.V))
    ang = dihedral_angles(mesh.V, mesh.F, topo)
    e = sharp_edges(mesh.V, mesh.F, angle_deg, topo) if pairs is None else edge_indices(topo, pairs)
    f = np.where(topo.edge_faces[e, 0] >= 0, topo.edge_faces[e, 0], topo.edge_faces[e, 1])
    k = np.argmax(topo.face_edges[f] == e[:, None], axis=1)
    return [(int(ang[ei] > 0), int(fi), int(ki)) for ei, fi, ki in zip(e, f, k)]


def write_field_outputs(out_dir, mesh, fr, stages: dict, opts, progress, picture_resolution: int = 768,
                        pictures: bool = True) -> dict:
    """Everything the field stages write: field files, per-view pictures, diagnostics.json
    (``pictures=False``: no picture; :func:`write_field_pictures` makes them later)."""
    with progress.stage("write field"):
        # the edges the field was constrained to: the sharp edges chosen (by default the feature
        # chains) and the artist's
        pairs = getattr(fr, "feature_edges", None)
        sharp = sharp_records(mesh, pairs=pairs) if pairs is not None and len(pairs) else None
        paths = write_field(out_dir, mesh, fr, opts.n, sharp, picture=False)
    if pictures:
        paths.update(write_field_pictures(out_dir, mesh, fr, stages, opts, progress, picture_resolution))
    fr.diagnostics["timings"] = dict(progress.timings)
    fr.diagnostics["repairs"] = list(mesh.repairs)
    paths["diagnostics"] = os.path.join(out_dir, "diagnostics.json")
    write_json(paths["diagnostics"], fr.diagnostics)
    return paths


def write_field_pictures(out_dir, mesh, fr, stages: dict, opts, progress, picture_resolution: int = 768,
                         views: bool = True) -> dict:
    """The field's pictures: field.png, the per-view pictures (unless ``views`` is False) and
    coverage.png."""
    paths: dict = {}
    with progress.stage("field picture"):
        sv = fr.singular_vertices
        paths["picture"] = os.path.join(out_dir, "field.png")
        save_png(paths["picture"], field_picture(mesh.V, mesh.F, fr.power, n=opts.n, singular_vertices=sv,
                                                   singular_indices=fr.indices[sv],
                                                   resolution=picture_resolution))
    if views and stages.get("guidance") is not None:
        with progress.stage("per-view pictures"):
            paths["views"] = write_view_outputs(os.path.join(out_dir, "views"), mesh, stages, fr, opts.n)
    if fr.view_weight is not None:
        with progress.stage("coverage picture"):
            paths["coverage"] = os.path.join(out_dir, "coverage.png")
            save_png(paths["coverage"], coverage_picture(mesh.V, mesh.F, fr.view_weight, opts.coverage_threshold,
                                                         resolution=min(640, picture_resolution),
                                                         up=parse_up(opts.up)))
    return paths


def quads_ok(q) -> bool:
    """Pure quad, manifold and without holes: a result to hand on."""
    return bool(q.is_pure_quad and q.is_manifold and not getattr(q, "has_holes", False) and len(q.Q))


def quad_attribute_kwargs(target, attributes) -> dict:
    """The :func:`crosslift.io.polymesh.write_polygon_mesh` attributes of the quads written to
    ``target``, and for an OBJ its material library beside it (``STEM.mtl``): the input's,
    written with the images inside its folder (:func:`crosslift.io.material.copy_material_library`;
    the files skipped are said in one warning), or for a textured input without one a material
    ``texture`` whose ``map_Kd`` is ``STEM_texture.png`` (never more readable than the texture
    file)."""
    a = attributes
    if a is None:
        return {}
    kw = dict(corner_uv=a.corner_uv, vertex_colors=a.vertex_colors, face_material=a.quad_material,
              materials=a.materials, face_group=a.quad_group, groups=a.groups)
    base = os.path.splitext(target)[0]
    stem = os.path.basename(base)
    if target.lower().endswith((".glb", ".gltf")):
        kw.update(texture=a.texture, perms=file_perms(a.texture_file))  # embedded in the file
    if target.lower().endswith(".ply") and a.texture is not None and a.corner_uv is not None:
        # PLY names its texture in a comment (MeshLab's TextureFile)
        save_png(base + "_texture.png", a.texture, perms=file_perms(a.texture_file))
        kw["texture_file"] = stem + "_texture.png"
    if not target.lower().endswith(".obj"):
        return kw
    if a.material_file is not None and os.path.isfile(a.material_file):
        _, skipped = copy_material_library(a.material_file, base + ".mtl")
        if skipped:
            warnings.warn(skipped_line(f"material {a.material_file}", skipped), UserWarning, stacklevel=2)
        kw["mtllib"] = stem + ".mtl"
    elif a.texture is not None and a.corner_uv is not None:
        save_png(base + "_texture.png", a.texture, perms=file_perms(a.texture_file))
        with atomic_write(base + ".mtl") as fh:
            fh.write(f"# CrossLift: the input's texture\nnewmtl texture\nKd 1 1 1\nmap_Kd {stem}_texture.png\n")
        kw.update(mtllib=stem + ".mtl", materials=["texture"], face_material=np.zeros(len(a.corner_uv), np.int64))
    return kw


def write_quads(path, q) -> tuple[str, bool]:
    """Write the quad mesh in the format of ``path``'s extension (OBJ, PLY, OFF, glTF/GLB:
    :func:`crosslift.io.polymesh.write_polygon_mesh`) with the input's attributes
    (``q.attributes``); a mesh that is not pure quad and manifold goes to ``*_broken.EXT``
    instead, so a broken result is never taken for a good one. A note on what the format cannot
    hold (glTF: triangles) goes to ``q.diagnostics["format_note"]``. Returns (path written or
    None when there are no faces, ok)."""

    ok = quads_ok(q)
    if not len(q.Q):
        return None, False  # nothing to write
    stem, ext = os.path.splitext(path)
    target = path if ok else stem + "_broken" + ext
    note = write_polygon_mesh(target, q.Vq, q.Q, **quad_attribute_kwargs(target, getattr(q, "attributes", None)))
    if note:
        q.diagnostics["format_note"] = note
    return target, ok


def quad_side_files(path) -> list[str]:
    """The names of the files that :func:`write_quad_outputs` may write beside the quad mesh
    ``path`` (in its folder): pictures, material library, texture, the broken mesh's."""
    stem, ext = os.path.splitext(os.path.basename(os.fspath(path)))
    tails = [".png", "_sj.png", "_area.png", "_param.png", "_textured.png", ".mtl", "_texture.png"]
    return ([stem + t for t in tails] + [stem + "_broken" + ext, stem + "_broken.mtl", stem + "_broken_texture.png"])


def write_quad_outputs(out_dir, mesh, param, q, metrics: dict | None, progress, quads_path=None,
                       pictures: bool = True, picture_resolution: int = 768) -> dict:
    """The quad stage's files: ``quads.obj`` (or ``quads_broken.obj``; another format by the
    extension of ``quads_path``, with its material library or texture beside it: :func:`write_quads`),
    ``quads_textured.png`` (a textured input's texture on the quads), ``metrics.json`` (when
    ``metrics`` is given) and the pictures ``quads.png``, ``quads_sj.png``, ``quads_area.png`` (quads
    coloured by ``log2`` of their area over the median), ``quads_param.png`` (``picture_resolution``
    pixels per view).

    ``quads_path`` names the quad mesh instead of ``out_dir/quads.obj``; the pictures take its
    stem (``q.obj`` -> ``q.png``, ``q_sj.png``, ``q_param.png``). The path is None in the result
    when there were no quads to write.
    """
    path = quads_path or os.path.join(out_dir, "quads.obj")
    paths = {}
    paths["quads"], ok = write_quads(path, q)
    # metrics.json describes the quad mesh written beside it, never one that is not there
    if metrics is not None and paths["quads"] is not None:
        paths["metrics"] = os.path.join(out_dir, "metrics.json")
        write_json(paths["metrics"], metrics)
    if pictures:
        paths.update(write_quad_pictures(path, param, q, progress, picture_resolution))
    return paths


def write_quad_pictures(path, param, q, progress, picture_resolution: int = 768) -> dict:
    """The pictures of :func:`write_quad_outputs` beside the quad mesh ``path``."""
    base = os.path.splitext(path)[0]
    paths: dict = {}
    if not len(q.Q):
        return paths
    with progress.stage("quad pictures"):
        paths["quads_picture"], paths["sj"], paths["area"] = base + ".png", base + "_sj.png", base + "_area.png"
        plain, sj, area = quad_pictures(q.Vq, q.Q, [None, face_scaled_jacobian(q.Vq, q.Q),
                                                    relative_log_areas(q.Vq, q.Q)],
                                        resolution=picture_resolution, scales=[None, None, AREA_SCALE])
        save_png(paths["quads_picture"], plain)
        save_png(paths["sj"], sj)
        save_png(paths["area"], area)
        a = getattr(q, "attributes", None)
        if a is not None and a.corner_uv is not None and a.texture is not None:
            # the input's texture on the quads, through the UVs they carried over
            paths["textured"] = base + "_textured.png"
            save_png(paths["textured"], textured_quad_picture(q.Vq, q.Q, a.corner_uv, a.texture,
                                                              resolution=picture_resolution),
                     perms=file_perms(a.texture_file))
        if getattr(param, "uv", None) is not None:
            paths["param"] = base + "_param.png"
            save_png(paths["param"], checkerboard_picture(param.V, param.F, param.uv, resolution=picture_resolution))
    return paths
