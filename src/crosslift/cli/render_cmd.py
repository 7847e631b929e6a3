"""``crosslift render MESH -o VIEWS``: cameras and conditioning images of the views.

Writes, all atomically, into ``VIEWS``:

* ``cameras.json`` (:func:`crosslift.views.cameras.save_cameras`);
* for every view ``VIEW_depth.png``, ``VIEW_normal.png``, ``VIEW_render.png`` and, when the mesh
  has UVs and a texture, ``VIEW_textured.png`` (conventions in :mod:`crosslift.views.render`);
* with all 6 canonical views, the appendix's 3 x 2 grids ``grid_depth.png``, ``grid_normal.png``,
  ``grid_render.png`` (and ``grid_textured.png``).

Take these to any image model or paint program and put the results back into the same folder
as ``VIEW_guidance.png`` (or one ``grid_guidance.png``); ``--prior images --guidance VIEWS`` reads
them.
"""

from __future__ import annotations

import os
import sys
import time

from crosslift.cli.options import add_options
from crosslift.pipeline.options import GuidanceOptions, ViewOptions


def add_parser(sub):
    p = sub.add_parser("render", help="render cameras, depth / normal / shaded / textured views and grids",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("mesh", help="mesh file (OBJ, OFF, PLY, STL, GLB/glTF)")
    p.add_argument("-o", "--output", required=True, metavar="VIEWS", help="output folder")
    add_options(p, ViewOptions, only=("views", "extra_views", "resolution", "up"), helps={
        "views": "canonical views: a count k in 0..6 takes the first k of left, right, front, back, top, bottom "
                 "(6 = all, the paper's setting; 0 = only --extra-views), or a comma-separated list of those "
                 "names (default 6)",
        "extra_views": "extra views: K on a Fibonacci sphere, or 'auto': planned where the canonical views see the "
                       "surface poorly (as 'crosslift field --extra-views auto' with the default "
                       "--coverage-threshold, --weak-area and --view-budget)",
        "resolution": "image width = height in pixels (default 1024)",
        "up": "the mesh's up axis: x, y, z, -x, -y or -z (default y)"})
    add_options(p, GuidanceOptions, only=("texture",),
                helps={"texture": "texture image for the mesh's UVs (overrides the file's own)"})
    return p


def run(args) -> int:
    from crosslift.errors import InputError
    from crosslift.mesh.load import load_mesh
    from crosslift.pipeline import FieldOptions, make_cameras, parse_extra_views
    from crosslift.views.cameras import parse_up, save_cameras, select_canonical
    from crosslift.views.raycast import Raycaster
    from crosslift.views.render import render_views, write_view_images

    t0 = time.perf_counter()

    def progress(msg):
        print(f"[render {time.perf_counter() - t0:6.1f}s] {msg}", file=sys.stderr, flush=True)

    names = select_canonical(args.views)
    parse_up(args.up)  # refused here, before anything is written
    extra = parse_extra_views(args.extra_views)
    if not names and extra in (0, "auto"):
        raise InputError("no views requested; use --views 1..6 and/or --extra-views K")
    if not 8 <= args.resolution <= 8192:
        raise InputError(f"--resolution must be between 8 and 8192 pixels, got {args.resolution}")
    mesh = load_mesh(args.mesh, texture=args.texture)
    if args.texture and mesh.uv is None:
        raise InputError(f"{args.mesh} has no texture coordinates (vt), so --texture cannot be applied; "
                         "give a mesh with UVs")
    progress(f"loaded {args.mesh}: {mesh.n_vertices} vertices, {mesh.n_faces} faces"
             + (", textured" if mesh.uv is not None and mesh.texture is not None else ""))
    # the default framing, so that 'crosslift field' with the same --up and --resolution has the
    # same cameras (the images prior checks this against cameras.json)
    cams = make_cameras(mesh, FieldOptions(views=args.views, extra_views=extra, resolution=args.resolution,
                                           up=args.up))
    os.makedirs(args.output, exist_ok=True)
    save_cameras(os.path.join(args.output, "cameras.json"), cams)
    progress(f"wrote cameras.json ({len(cams)} views)")
    rc = Raycaster(mesh.V, mesh.F)
    views = render_views(mesh, cams, raycaster=rc)
    progress(f"ray-cast {len(cams)} views at {args.resolution}x{args.resolution}")
    paths = write_view_images(views, args.output, progress=progress)
    progress(f"done: {len(paths) + 1} files in {args.output}")
    return 0
