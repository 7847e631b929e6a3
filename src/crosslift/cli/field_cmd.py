"""``crosslift field MESH -o OUT --prior NAME``: the cross field of a mesh."""

from __future__ import annotations

import os
import time

from ..errors import InputError


def add_field_options(p):
    """Options shared by ``field`` and ``run``."""
    g = p.add_argument_group("guidance")
    g.add_argument("--prior", default=None,
                   help="(required) smooth, curvature, wireframe, images, texture, flux, sd, gemini, openai")
    g.add_argument("--reference", help="reference quad/polygon mesh of the wireframe prior")
    g.add_argument("--images", help="folder of VIEW_guidance.png images for the images prior")
    g.add_argument("--texture", help="texture image of the mesh (textured renders, texture prior)")
    g.add_argument("--samples", type=int, default=None, help="generated samples per view (generative priors)")
    g.add_argument("--prompt", default=None, help="prompt of a generative prior (default: the paper's)")
    g.add_argument("--model", default=None, help="base model id or local path of a generative prior")
    g.add_argument("--controlnet", default=None, help="ControlNet id or local path of a diffusion prior")
    g.add_argument("--steps", type=int, default=None, help="diffusion steps")
    g.add_argument("--dropout", type=float, default=0.0, help="wireframe prior: share of reference edges dropped")
    g.add_argument("--jitter", type=float, default=0.0, help="wireframe prior: line jitter in pixels")
    g.add_argument("--inconsistent-views", type=int, default=0,
                   help="wireframe prior: number of views replaced by an inconsistent image")
    v = p.add_argument_group("views")
    v.add_argument("--views", default="6", help="canonical views: a count 0..6 (the first k of left, right, front, back, top, bottom) or names like front,back (default 6)")
    v.add_argument("--extra-views", type=int, default=0, help="extra views on a Fibonacci sphere")
    v.add_argument("--resolution", type=int, default=1024, help="render resolution in pixels (default 1024)")
    v.add_argument("--up", default="y", help="up axis of the mesh: x, y, z, -x, ... (default y)")
    s = p.add_argument_group("field")
    s.add_argument("--sharp-edges", type=float, default=None, metavar="DEG",
                   help="hard-constrain edges with dihedral angle above DEG (paper: 35)")
    s.add_argument("--interpolation", default="two-stage", choices=["two-stage", "single", "image"],
                   help="two-stage (the paper) or an ablation variant")
    s.add_argument("--ransac", action="store_true", help="view RANSAC (appendix)")
    s.add_argument("--ransac-iterations", type=int, default=20)
    s.add_argument("--ransac-threshold", type=float, default=15.0, help="inlier angle in degrees")
    s.add_argument("--lambda-s", type=float, default=1.0, help="smoothness weight")
    s.add_argument("--lambda-c", type=float, default=1.0, help="alignment weight")
    s.add_argument("--silhouette-px", type=int, default=2,
                   help="drop directions within this many pixels of contours (0: keep)")
    s.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", default=None, help="TOML/YAML/JSON file of option values (flags win)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--json", action="store_true", help="machine-readable progress and summary")
    return p


def add_parser(sub):
    p = sub.add_parser("field", help="compute a cross field and write OUT/field.npz with pictures")
    p.add_argument("mesh", help="input triangle mesh")
    p.add_argument("-o", "--out", required=True, help="output folder")
    add_field_options(p)
    return p


def field_options(args):
    from ..pipeline import FieldOptions

    return FieldOptions(
        views=args.views, extra_views=args.extra_views, resolution=args.resolution, up=args.up,
        silhouette_px=args.silhouette_px, lambda_s=args.lambda_s, lambda_c=args.lambda_c,
        interpolation=args.interpolation, ransac=args.ransac, ransac_iterations=args.ransac_iterations,
        ransac_threshold=args.ransac_threshold, sharp_edges=args.sharp_edges, seed=args.seed,
    ).validate()


def prior_options(args) -> dict:
    """Constructor options of the chosen prior from the flags."""
    name = args.prior
    if not name:
        from ..priors import available_priors

        raise InputError(f"--prior is required; choose one of: {', '.join(available_priors())}")
    from ..priors import available_priors

    if name not in available_priors():
        raise InputError(f"unknown prior '{name}'; choose one of: {', '.join(available_priors())}")
    if name == "wireframe":
        if not args.reference:
            raise InputError("the wireframe prior needs --reference QUADS (a quad mesh of the same surface)")
        return dict(reference=args.reference, dropout=args.dropout, jitter=args.jitter,
                    inconsistent_views=args.inconsistent_views, seed=args.seed)
    if name == "images":
        if not args.images:
            raise InputError("the images prior needs --images DIR (a folder of VIEW_guidance.png files)")
        return dict(directory=args.images)
    if name in ("flux", "sd", "gemini", "openai"):
        opts = {k: getattr(args, k) for k in ("samples", "prompt", "model", "controlnet", "steps")
                if getattr(args, k, None) is not None}
        if name in ("gemini", "openai"):
            opts.pop("controlnet", None)
            opts.pop("steps", None)
        opts["seed"] = args.seed
        return opts
    return {}


def compute(args, progress):
    """Load the mesh, build the prior and compute the field; returns (mesh, result, stages)."""
    from ..mesh import load_mesh
    from ..pipeline import compute_field
    from ..priors import get_prior
    from ..priors.base import GEOMETRIC

    opts = field_options(args)
    p_opts = prior_options(args)  # checks the prior's flags before any work
    with progress.stage("load mesh") as st:
        mesh = load_mesh(args.mesh, texture=args.texture)
        st["info"] = f"{mesh.n_vertices} vertices, {mesh.n_faces} faces" + (
            f"; repairs: {'; '.join(mesh.repairs)}" if mesh.repairs else "")
    prior = args.prior if args.prior in GEOMETRIC else get_prior(args.prior, **p_opts)
    stages: dict = {}
    cache = None
    if args.prior not in GEOMETRIC:
        cache = reuse_renders(mesh, opts, args.out, stages, progress)
    fr = compute_field(mesh, prior, opts, os.path.join(args.out, "guidance"), progress, stages)
    if cache is not None and not cache[2]:
        from ..render_cache import save_rasters

        save_rasters(cache[0], cache[1], [v.raster for v in stages["render"].views])
    return mesh, fr, stages, opts


def reuse_renders(mesh, opts, out, stages, progress):
    """Put the renders of a previous run into ``stages`` when mesh and cameras are unchanged.

    Returns (cache path, key, reused?)."""
    from ..pipeline import RenderStage, make_cameras
    from ..render import render_views
    from ..render_cache import CachedRaycaster, load_rasters, render_key

    cams = make_cameras(mesh, opts)
    key = render_key(mesh, cams)
    path = os.path.join(out, "views", "rasters.npz")
    rasters = load_rasters(path, key, mesh, cams)
    if rasters is None:
        return path, key, False
    stages["render"] = RenderStage(cams, render_views(mesh, cams, raycaster=CachedRaycaster(rasters)))
    progress.message(f"reusing the renders of a previous run ({path})")
    return path, key, True


def write_outputs(args, mesh, fr, stages, opts, progress) -> dict:
    from ..constraints import sharp_edges
    from ..geometry import edge_topology
    from ..outputs import write_field, write_json, write_view_outputs

    with progress.stage("write field"):
        sharp = None
        if opts.sharp_edges is not None:
            topo = edge_topology(mesh.F, len(mesh.V))
            from ..geometry import dihedral_angles

            ang = dihedral_angles(mesh.V, mesh.F, topo)
            sharp = []
            for e in sharp_edges(mesh.V, mesh.F, opts.sharp_edges, topo):
                f = int(topo.edge_faces[e, 0] if topo.edge_faces[e, 0] >= 0 else topo.edge_faces[e, 1])
                k = int(list(topo.face_edges[f]).index(e))
                sharp.append((1 if ang[e] > 0 else 0, f, k))
        paths = write_field(args.out, mesh, fr, opts.n, sharp)
    if stages.get("guidance") is not None:
        with progress.stage("per-view pictures"):
            paths["views"] = write_view_outputs(os.path.join(args.out, "views"), mesh, stages, fr, opts.n)
    fr.diagnostics["timings"] = dict(progress.timings)
    fr.diagnostics["repairs"] = list(mesh.repairs)
    paths["diagnostics"] = os.path.join(args.out, "diagnostics.json")
    write_json(paths["diagnostics"], fr.diagnostics)
    return paths


def run(args) -> int:
    from ..progress import Progress

    progress = Progress(quiet=args.quiet, json_lines=args.json)
    t0 = time.perf_counter()
    mesh, fr, stages, opts = compute(args, progress)
    paths = write_outputs(args, mesh, fr, stages, opts, progress)
    d = fr.diagnostics["singularities"]
    if args.json:
        import json

        print(json.dumps({"field": paths["field"], "singularities": d, "seconds": time.perf_counter() - t0}))
    else:
        print(f"field: {paths['field']} ({mesh.n_faces} faces, {d['positive']} + / {d['negative']} - "
              f"singularities, index sum {d['index_sum']:g})")
        if "picture" in paths:
            print(f"picture: {paths['picture']}")
    return 0
