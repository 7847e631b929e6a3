"""``crosslift quad MESH --field FIELD.npz -o QUADS.obj``: seamless parameterization of a cross
field and quad extraction (CrossLift Sec. 4.1), with an SJ heat map and a checkerboard picture.

The same quad stage as ``crosslift run`` (:func:`crosslift.pipeline.quad_stages`, files by
:func:`crosslift.outputs.write_quad_outputs`), on the mesh stored in the field file.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from crosslift.cli.options import add_quad_options, quad_options
from crosslift.errors import InputError
from crosslift.io.fieldfiles import check_field_matches_mesh, load_field
from crosslift.io.outdir import BesideOutput
from crosslift.io.paths import refuse_output_over_input
from crosslift.io.polymesh import check_output_format
from crosslift.mesh import from_arrays, load_mesh
from crosslift.mesh.features import parse_feature_lines
from crosslift.outputs import quad_side_files, write_quad_outputs
from crosslift.pipeline import check_quad_size, quad_stages
from crosslift.progress import Progress


def add_parser(sub):
    p = sub.add_parser("quad", help="quad mesh from a cross field (seamless map + extraction)")
    p.add_argument("mesh", help="triangle mesh the field was computed on (OBJ, OFF, PLY, ...)")
    p.add_argument("--field", required=True, help="field.npz written by 'crosslift field'")
    p.add_argument("-o", "--output", required=True,
                   help="quad mesh to write, format by extension: .obj (with UVs, materials, colours of the "
                        "input), .ply, .off, or .glb/.gltf (triangles: glTF has no quads)")
    add_quad_options(p, stop_option=False)
    p.add_argument("--feature-lines", default=None, metavar="KINDS",
                   help="put these attribute borders on quad edges, comma-separated: materials, seams, boundaries "
                        "(give the field the same flag so that it follows them)")
    p.add_argument("--no-pictures", action="store_true", help="do not write the PNG pictures")
    p.add_argument("--quiet", action="store_true", help="no stage lines on stderr")
    return p


def field_mesh(args):
    """The validated mesh the field lives on (stored in the field file) and the field."""
    mesh = load_mesh(args.mesh)
    fd = load_field(args.field)
    check_field_matches_mesh(fd, mesh, args.field, args.mesh)
    if int(fd.n) != 4:
        raise InputError(f"quad meshing needs a cross field (4-RoSy); {args.field} holds a {fd.n}-RoSy field")
    # the field stores the exact (validated) mesh it lives on; use it so that faces match, with
    # the attributes (UVs, colours, materials) of the mesh file, whose faces are the same
    V, F = np.asarray(fd.V, np.float64), np.asarray(fd.F, np.int64)
    on = from_arrays(V, F, repair=False, uv=mesh.uv, texture=mesh.texture, vertex_colors=mesh.vertex_colors,
                     face_material=mesh.face_material, materials=mesh.materials, face_group=mesh.face_group,
                     groups=mesh.groups, material_file=mesh.material_file, texture_file=mesh.texture_file,
                     source=mesh.source,
                     # the input's vertex numbers: a painted --density is given per input vertex
                     vertex_map=mesh.vertex_map)
    return on, fd


def print_summary(args, mesh, param, q, met, elapsed):
    d = q.diagnostics
    print(f"mesh             {args.mesh} ({len(mesh.F)} triangles)")
    print(f"singularities    {len(param.singular_vertices)}")
    print(f"target edge      {param.h:.4g} (world units)")
    held = len(getattr(param, "feature_edges", ()))
    if held:
        print(f"sharp edges      {held} held as quad edges (recorded in the field file)")
    print(f"quads            {len(q.Q)} ({len(q.Vq)} vertices)")
    count = d.get("count") or {}
    if count.get("asked"):
        print(f"quads asked      {count['asked']} (got {100 * count['error']:+.1f} %, {len(count.get('tries', []))} "
              f"map(s))")
    print(f"pure quad        {'yes' if q.is_pure_quad else 'no'}")
    print(f"manifold         {'yes' if q.is_manifold else 'no'} ({d['nonmanifold_edges']} non-manifold edges, "
          f"{d['nonmanifold_vertices']} non-manifold vertices, {d['misoriented_edges']} misoriented)")
    print(f"holes            {'yes' if q.has_holes else 'no'} ({d['hole_vertices']} quad boundary vertices inside the "
          f"input surface; {d['filled_holes']} small holes closed, {d['dropped_squares']} squares dropped, "
          f"{param.diagnostics.get('flipped', 0)} flipped triangles in the map)")
    if "symmetry" in d:
        s = d["symmetry"]
        print(f"symmetry         {s['label']}: {s['plane_edges']} quad edges on the plane, mirror error of the quads "
              f"{s['quad_mirror_error']:.2g}, of the input {100 * s['error']:.2g} % of the diagonal")
    if len(q.Q):
        print(f"scaled Jacobian  mean {met.sj_mean:.4f}  min {met.sj_min:.4f}")
    print(f"time             {elapsed:.2f} s")


def run(args) -> int:
    opts = quad_options(args)
    check_output_format(args.output)
    if parse_feature_lines(getattr(args, "feature_lines", None)):
        opts.feature_lines = args.feature_lines
    refuse_output_over_input(args.output, [args.mesh, args.field])
    progress = Progress(quiet=args.quiet)
    t0 = time.perf_counter()
    # the pictures and material beside the quads never replace a file no crosslift run wrote
    with BesideOutput(args.output, quad_side_files(args.output), command="quad"):
        mesh, fd = field_mesh(args)
        check_quad_size(mesh, opts)
        param, q, met = quad_stages(mesh, fd, progress, opts)
        elapsed = time.perf_counter() - t0
        out_dir = os.path.dirname(os.path.abspath(args.output))
        paths = write_quad_outputs(out_dir, mesh, param, q, None, progress, quads_path=args.output,
                                   pictures=not args.no_pictures)
    print_summary(args, mesh, param, q, met, elapsed)
    if q.diagnostics.get("format_note"):
        print(f"note             {q.diagnostics['format_note']}")
    if paths["quads"] == args.output:
        pictures = [paths[k] for k in ("sj", "param") if k in paths]
        print(f"wrote            {args.output}" + "".join(f", {p}" for p in pictures))
        return 0
    why = "empty" if not q.is_pure_quad else ("not manifold" if not q.is_manifold else "not closed (holes)")
    print(f"FAILED           the quad mesh is {why}; "
          f"{'kept for inspection as ' + paths['quads'] if len(q.Q) and paths['quads'] else 'nothing written'}; "
          f"{args.output} was not written"
          + (" (the file there is from an earlier run)" if os.path.exists(args.output) else ""), file=sys.stderr)
    return 4
