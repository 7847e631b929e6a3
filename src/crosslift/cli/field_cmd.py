"""``crosslift field MESH -o OUT --prior NAME``: the cross field of a mesh."""

from __future__ import annotations

import time

from crosslift.errors import InputError


def add_field_options(p, default_prior: str | None = None):
    """Options shared by ``field`` and ``run`` (``run`` has a default prior, ``field`` none)."""
    g = p.add_argument_group("guidance")
    names = "geometry, smooth, curvature, wireframe, images, texture, flux, sd, gemini, openai"
    g.add_argument("--prior", default=default_prior,
                   help=f"{names} (default {default_prior})" if default_prior else f"(required) {names}")
    g.add_argument("--reference", help="reference quad/polygon mesh of the wireframe prior")
    g.add_argument("--images", help="folder of VIEW_guidance.png images for the images prior")
    g.add_argument("--texture", help="texture image of the mesh (textured renders, texture prior)")
    g.add_argument("--samples", type=int, default=None, help="generated samples per view (generative priors)")
    g.add_argument("--prompt", default=None, help="prompt of a generative prior (default: the paper's)")
    g.add_argument("--model", default=None, help="base model id or local path of a generative prior")
    g.add_argument("--controlnet", default=None, help="ControlNet id or local path of a diffusion prior")
    g.add_argument("--steps", type=int, default=None, help="diffusion steps")
    g.add_argument("--grid", action="store_true", help="gemini prior: all 6 views in one 3x2 grid image")
    g.add_argument("--prior-option", action="append", default=[], metavar="KEY=VALUE",
                   help="any other option of the prior (e.g. guidance_scale=3.5, cpu_offload=model); repeatable")
    g.add_argument("--dropout", type=float, default=0.0, help="wireframe prior: share of reference edges dropped")
    g.add_argument("--jitter", type=float, default=0.0, help="wireframe prior: line jitter in pixels")
    g.add_argument("--inconsistent-views", default="0",
                   help="wireframe prior: number (or comma-separated names) of views replaced by an inconsistent image")
    g.add_argument("--inconsistent-mode", default="rotate", choices=["rotate", "grid"],
                   help="wireframe prior: an inconsistent view is the wireframe rotated, or an unrelated grid")
    g.add_argument("--line-width", type=float, default=None, help="wireframe prior: line width in pixels")
    g.add_argument("--contrast", type=float, default=1.0, help="wireframe prior: line contrast in (0, 1]")
    g.add_argument("--blur", type=float, default=0.0, help="wireframe prior: Gaussian blur in pixels")
    g.add_argument("--jpeg-quality", type=int, default=None, help="wireframe prior: JPEG artefacts at this quality")
    v = p.add_argument_group("views")
    v.add_argument("--views", default="6", help="canonical views: a count 0..6 (the first k of left, right, front, back, top, bottom) or names like front,back (default 6)")
    v.add_argument("--extra-views", default="0", metavar="K|auto",
                   help="extra views: K on a Fibonacci sphere, or 'auto': planned where the views so far see "
                        "the surface poorly, until at most --weak-area of it is weakly seen or --view-budget "
                        "views were added")
    v.add_argument("--coverage-threshold", type=float, default=0.25, metavar="W",
                   help="a face whose best view weight (l . N)^2 is below W is weakly guided (default 0.25)")
    v.add_argument("--weak-area", type=float, default=0.01, metavar="SHARE",
                   help="--extra-views auto stops when at most this share of the area is weakly seen (default 0.01)")
    v.add_argument("--view-budget", type=int, default=12, help="--extra-views auto adds at most this many views (default 12)")
    v.add_argument("--resolution", type=int, default=1024, help="render resolution in pixels (default 1024)")
    v.add_argument("--refine-lines", action="store_true",
                   help="re-render views whose guidance lines are closer than the filters resolve (10 px) "
                        "at a higher resolution and ask the prior again (default: only for priors drawn "
                        "from the mesh, wireframe and texture, whose redraw is a render)")
    v.add_argument("--no-refine-lines", action="store_true",
                   help="never re-render views for dense lines")
    v.add_argument("--max-line-scale", type=float, default=4.0,
                   help="--refine-lines: at most this factor on a view's resolution (default 4)")
    v.add_argument("--max-pixels", type=int, default=16_000_000,
                   help="--refine-lines: pixels of all views together at most (default 16000000, about 1.4 GB of renders)")
    v.add_argument("--up", default="y", help="up axis of the mesh: x, y, z, -x, ... (default y)")
    s = p.add_argument_group("field")
    s.add_argument("--sharp-edges", type=float, default=None, metavar="DEG",
                   help="hard-constrain every edge with dihedral angle above DEG (the paper: 35) and make it a "
                        "quad edge; 0: none (default: the edges above 35 degrees in long, steady chains, "
                        "the rims and creases of CAD-like shapes; noise on scans is left alone)")
    s.add_argument("--feature-lines", default=None, metavar="KINDS",
                   help="also make these attribute borders hard constraints and quad edges, comma-separated: "
                        "materials (material borders), seams (UV seams), boundaries")
    s.add_argument("--interpolation", default="two-stage", choices=["two-stage", "single", "image"],
                   help="two-stage (the paper) or an ablation variant")
    s.add_argument("--ransac", action="store_true", help="view RANSAC (appendix)")
    s.add_argument("--ransac-iterations", type=int, default=20)
    s.add_argument("--ransac-threshold", type=float, default=20.0, help="inlier angle in degrees")
    s.add_argument("--lambda-s", type=float, default=1.0, help="smoothness weight")
    s.add_argument("--lambda-c", type=float, default=1.0, help="alignment weight")
    s.add_argument("--lambda-c-multi", type=float, default=None,
                   help="alignment weight of the multi-view solve (default: --lambda-c)")
    s.add_argument("--curvature-smoothing", type=float, default=2.0, metavar="QUADS",
                   help="curvature prior: smooth the field over this many default quad edge lengths "
                        "(0: follow the curvature at the size of a face; default 2)")
    s.add_argument("--geometry-low", type=float, default=0.25, metavar="A",
                   help="geometry prior: curvature anisotropy at the quad scale below which the field "
                        "follows the smoothest field (default 0.25)")
    s.add_argument("--geometry-high", type=float, default=0.5, metavar="A",
                   help="geometry prior: anisotropy above which it follows the principal directions "
                        "fully (default 0.5; lower both to follow the curvature on more of the surface)")
    s.add_argument("--geometry-scale", type=float, default=1.0, metavar="QUADS",
                   help="geometry prior: average the curvature over this many default quad edge lengths "
                        "(default 1)")
    s.add_argument("--geometry-strength", type=float, default=4.0, metavar="X",
                   help="geometry prior: alignment weight factor where the curvature is surely anisotropic "
                        "(default 4; 1: the curvature prior's weight, fewer "
                        "singularities on CAD parts and tubes but a field further from their principal "
                        "directions)")
    s.add_argument("--geometry-region-cost", type=float, default=80.0, metavar="QUADS",
                   help="geometry prior: follow a connected region of anisotropic faces only where it has at "
                        "least this much area (in default quads) per irregular vertex it adds over the "
                        "smoothest field (default 80: tubes and fillets are followed, short bumps are not; "
                        "0: follow every region)")
    s.add_argument("--smoothness", choices=["intrinsic", "extrinsic"], default="intrinsic",
                   help="smooth and geometry priors: compare neighbouring crosses unfolded (intrinsic, "
                        "default) or in space as Instant Meshes does (extrinsic: turns to the folds; "
                        "benchmarks/README.md, 'Extrinsic smoothness')")
    s.add_argument("--curvature-proxy-faces", type=int, default=250_000, metavar="N",
                   help="fit the principal curvatures of larger meshes on a copy decimated to N faces "
                        "(default 250000; 0: always on the mesh itself)")
    s.add_argument("--geometry-dipole-radius", type=float, default=3.0, metavar="QUADS",
                   help="geometry prior: cancel pairs of opposite singularities closer than this many "
                        "default quads where the field follows no feature (default 3; 0: keep them)")
    s.add_argument("--field-proxy-faces", type=int, default=250_000, metavar="N",
                   help="geometry prior: solve the field of larger meshes on a copy decimated to N faces and "
                        "carry it back (default 250000; 0: always on the mesh itself)")
    s.add_argument("--region-reference-faces", type=int, default=250_000, metavar="N",
                   help="geometry prior: solve the region cost's smoothest reference field of larger meshes "
                        "on a copy decimated to N faces (default 250000; 0: always on the mesh itself)")
    s.add_argument("--silhouette-px", type=int, default=2,
                   help="drop directions within this many pixels of contours (0: keep)")
    s.add_argument("--seed", type=int, default=0)
    p.add_argument("--picture-resolution", type=int, default=768, metavar="PX",
                   help="pixels per view of field.png and the quad pictures (default 768; lower is faster)")
    p.add_argument("--config", default=None, help="TOML/YAML/JSON file of option values (flags win)")
    p.add_argument("--overwrite", action="store_true",
                   help="write into an output folder holding files that no crosslift run wrote, keeping them "
                        "(default: refuse such a folder; an earlier run's outputs are always replaced)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--json", action="store_true", help="machine-readable progress and summary")
    return p


def add_parser(sub):
    p = sub.add_parser("field", help="compute a cross field and write OUT/field.npz with pictures")
    p.add_argument("mesh", help="input triangle mesh")
    p.add_argument("-o", "--out", required=True, help="output folder")
    add_field_options(p)
    from crosslift.cli.run_cmd import add_symmetry_options

    add_symmetry_options(p.add_argument_group("symmetry"))
    return p


def field_options(args):
    from crosslift.pipeline import FieldOptions

    return FieldOptions(
        views=args.views, extra_views=args.extra_views, resolution=args.resolution, up=args.up,
        coverage_threshold=args.coverage_threshold, weak_area=args.weak_area, view_budget=args.view_budget,
        refine_lines=True if args.refine_lines else (False if getattr(args, "no_refine_lines", False) else "auto"), max_line_scale=args.max_line_scale, max_pixels=args.max_pixels,
        silhouette_px=args.silhouette_px, lambda_s=args.lambda_s, lambda_c=args.lambda_c,
        lambda_c_multi=args.lambda_c_multi, curvature_smoothing=args.curvature_smoothing,
        # a namespace built elsewhere (studio, batch) may lack the geometry prior's flags
        geometry_low=getattr(args, "geometry_low", FieldOptions.geometry_low),
        geometry_high=getattr(args, "geometry_high", FieldOptions.geometry_high),
        geometry_scale=getattr(args, "geometry_scale", FieldOptions.geometry_scale),
        geometry_strength=getattr(args, "geometry_strength", FieldOptions.geometry_strength),
        geometry_region_cost=getattr(args, "geometry_region_cost", FieldOptions.geometry_region_cost),
        curvature_proxy_faces=getattr(args, "curvature_proxy_faces", FieldOptions.curvature_proxy_faces),
        geometry_dipole_radius=getattr(args, "geometry_dipole_radius", FieldOptions.geometry_dipole_radius),
        field_proxy_faces=getattr(args, "field_proxy_faces", FieldOptions.field_proxy_faces),
        region_reference_faces=getattr(args, "region_reference_faces", FieldOptions.region_reference_faces),
        smoothness=getattr(args, "smoothness", FieldOptions.smoothness),
        interpolation=args.interpolation, ransac=args.ransac, ransac_iterations=args.ransac_iterations,
        ransac_threshold=args.ransac_threshold, sharp_edges=args.sharp_edges, seed=args.seed,
        feature_lines=getattr(args, "feature_lines", None),
    ).validate()


def prior_options(args) -> dict:
    """Constructor options of the chosen prior from the flags."""
    opts = _prior_specific(args)
    for item in getattr(args, "prior_option", None) or []:
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip():
            raise InputError(f"--prior-option takes KEY=VALUE, got '{item}'")
        opts[key.strip().replace("-", "_")] = _parse_value(value.strip())
    return opts


def _parse_value(text: str):
    """'3' -> 3, '0.5' -> 0.5, 'true'/'false' -> bool, 'none' -> None, else the text."""
    low = text.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("none", "null"):
        return None
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def _prior_specific(args) -> dict:
    name = args.prior
    if not name:
        from crosslift.priors import available_priors

        raise InputError(f"--prior is required; choose one of: {', '.join(available_priors())}")
    from crosslift.priors import available_priors

    if name not in available_priors():
        raise InputError(f"unknown prior '{name}'; choose one of: {', '.join(available_priors())}")
    if name == "wireframe":
        if not args.reference:
            raise InputError("the wireframe prior needs --reference QUADS (a quad mesh of the same surface)")
        inc = args.inconsistent_views
        inc = int(inc) if str(inc).strip().isdigit() else [t.strip() for t in str(inc).split(",") if t.strip()]
        return dict(reference=args.reference, dropout=args.dropout, jitter=args.jitter,
                    inconsistent_views=inc, inconsistent_mode=args.inconsistent_mode,
                    line_width=args.line_width, contrast=args.contrast, blur=args.blur,
                    jpeg_quality=args.jpeg_quality, seed=args.seed)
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
        if name == "gemini" and getattr(args, "grid", False):
            opts["grid"] = True
        opts["seed"] = args.seed
        return opts
    return {}


def job_kwargs(args) -> dict:
    """Keyword arguments of :func:`crosslift.pipeline.run` from the flags (checked up front)."""
    opts = field_options(args)
    from dataclasses import asdict

    pres = getattr(args, "picture_resolution", 768)
    if not 16 <= pres <= 8192:
        raise InputError(f"--picture-resolution {pres} is out of range; use 16..8192 pixels")
    return dict(prior=args.prior, prior_options=prior_options(args), texture=args.texture,
                picture_resolution=pres, **asdict(opts))


def used_config(args) -> dict:
    """The options of this run, as a config file would give them."""
    skip = {"mesh", "out", "config", "debug", "_run", "command", "quiet", "json", "overwrite"}
    return {k: v for k, v in vars(args).items() if k not in skip and not k.startswith("_")}


def coverage_lines(res) -> list[str]:
    """The coverage report of the CLI summary (field and run)."""
    from crosslift.pipeline import coverage_line

    d = res.field.diagnostics
    out = []
    if d.get("coverage_report"):
        line = coverage_line(d["coverage_report"])
        if "coverage" in res.paths:
            line += f"; picture: {res.paths['coverage']}"
        out.append(line)
    refined = (d.get("line_spacing") or {}).get("refined")
    if refined:
        out.append("line refinement: " + (", ".join(f"{k} x{v:.2f}" for k, v in refined["scales"].items()) or "none")
                   + (" (pixel cap hit: --max-pixels)" if refined["cap_hit"] else ""))
    plan = d.get("view_plan")
    if plan:
        out.append(f"view planning: {plan['added']} views added (stopped: {plan['stopped']})")
    return out


def input_paths(args) -> list:
    """The files a run reads (never removed from its output folder)."""
    return [getattr(args, k, None) for k in ("mesh", "reference", "images", "texture", "config")]


def output_folder(args, command: str):
    """The :class:`crosslift.io.outdir.OutputFolder` of ``args.out``: lock, manifest, no stale files."""
    from crosslift.io.outdir import OutputFolder

    return OutputFolder(args.out, overwrite=getattr(args, "overwrite", False), keep=input_paths(args),
                        command=command)


def run(args) -> int:
    from crosslift.pipeline import run as run_pipeline
    from crosslift.progress import Progress

    progress = Progress(quiet=args.quiet, json_lines=args.json)
    t0 = time.perf_counter()
    from crosslift.cli.run_cmd import symmetry_options

    kwargs = job_kwargs(args)
    sym = symmetry_options(args)
    with output_folder(args, "field"):
        res = run_pipeline(args.mesh, out_dir=args.out, progress=progress, quad=False, report=False,
                           config=used_config(args), quad_options=sym, **kwargs)
    d = res.field.diagnostics["singularities"]
    paths = res.paths
    nz = res.field.diagnostics.get("near_zero_faces", 0)
    if nz:
        import sys

        print(f"warning: {nz} faces had a vanishing solved cross (conflicting constraints); they were "
              "filled from their neighbours (see diagnostics.json)", file=sys.stderr)
    if args.json:
        import json

        print(json.dumps({"field": paths["field"], "singularities": d, "seconds": time.perf_counter() - t0,
                          "coverage": res.field.diagnostics.get("coverage_report")}))
    else:
        print(f"field: {paths['field']} ({res.mesh.n_faces} faces, {d['positive']} + / {d['negative']} - "
              f"singularities, index sum {d['index_sum']:g})")
        if "picture" in paths:
            print(f"picture: {paths['picture']}")
        if "symmetry" in res.field.diagnostics:
            sym = res.field.diagnostics["symmetry"]
            print(f"mirror plane: {sym['label']} (the input's mirror error {100 * sym['error']:.2g} % of the diagonal); "
                  "the field is merged with its mirror image")
        for line in coverage_lines(res):
            print(line)
    return 0
