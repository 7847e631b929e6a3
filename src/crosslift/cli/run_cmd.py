"""``crosslift run MESH [-o OUT] [--prior NAME]``: mesh -> cross field -> quad mesh, with every file
the stages write, ``metrics.json``, ``config.toml`` and ``report.html``.

With no other argument it needs nothing but the mesh: the ``geometry`` prior (no images, no
GPU, no key) and the folder ``MESH_STEM_crosslift/`` beside the input."""

from __future__ import annotations

import os
import sys

from crosslift.cli.field_cmd import (
    add_field_options,
    coverage_lines,
    job_kwargs,
    output_folder,
    used_config,
)

# what a first run with nothing but a mesh uses: geometry only, nothing to install or draw
DEFAULT_PRIOR = "geometry"


def default_out(mesh: str) -> str:
    """``MESH_STEM_crosslift`` in the folder of the mesh (``bunny.off`` -> ``bunny_crosslift``)."""
    folder, name = os.path.split(os.path.abspath(mesh))
    return os.path.join(folder, os.path.splitext(name)[0] + "_crosslift")


def add_symmetry_options(g):
    """``--symmetry`` and ``--symmetry-tolerance`` (run, quad and field)."""
    g.add_argument("--symmetry", choices=("x", "y", "z", "auto"), default=None,
                   help="mirror symmetry: the field merged with its mirror image and the quads of the half on the + "
                        "side of a mirror plane normal to the axis (its offset fitted; auto: the best plane along the "
                        "principal or coordinate axes, refused when none fits) mirrored, with quad edges on the plane")
    g.add_argument("--symmetry-tolerance", type=float, default=None,
                   help="largest mean distance of the mirrored surface from the surface, as a fraction of the "
                        "diagonal, that --symmetry auto accepts (default 0.005)")


def symmetry_options(args) -> dict:
    """The pipeline's ``symmetry`` and ``symmetry_tolerance`` from the flags (checked)."""
    from crosslift.errors import InputError

    kw = {}
    if getattr(args, "symmetry", None) is not None:
        kw["symmetry"] = args.symmetry
    if getattr(args, "symmetry_tolerance", None) is not None:
        if getattr(args, "symmetry", None) is None:
            raise InputError("--symmetry-tolerance needs --symmetry (x, y, z or auto)")
        kw["symmetry_tolerance"] = args.symmetry_tolerance
    return kw


def add_quad_options(p, stop_option: bool = True):
    """The options of ``crosslift quad``, shared by ``crosslift run`` (which also has ``--no-quads``)."""
    q = p.add_argument_group("quads")
    size = q.add_mutually_exclusive_group()
    size.add_argument("--scale", type=float, default=None,
                      help="quad scale s of the paper's gradient size s*sqrt(k/sqrt(A)) (default 16)")
    size.add_argument("--quads", type=int, default=None, help="target number of quads instead")
    q.add_argument("--time-limit", type=float, default=600.0,
                   help="seconds for parameterization + extraction before giving up with a clear message (default 600)")
    q.add_argument("--keep-small-components", action="store_true",
                   help="mesh components smaller than a quad with smaller quads (default: leave them out, "
                        "with a warning giving their count and size)")
    q.add_argument("--no-curl-reduction", action="store_true",
                   help="integrate the unit cross as it is (default: rescale it per face towards curl free)")
    q.add_argument("--working-mesh", choices=("auto", "on", "off"), default="auto",
                   help="parameterize and extract on a simplified copy whose size follows the quads (auto: when "
                        "the input has more than twice its triangles and more than 100k; default auto)")
    q.add_argument("--triangles-per-quad", type=float, default=None,
                   help="triangles of the working mesh per target quad (default 4)")
    q.add_argument("--adaptive", type=float, default=0.0, metavar="A",
                   help="0 to 1: smaller quads where the curvature is high (edge length down to 1/(1+3A) of "
                        "the flattest place's); the count still follows --quads (default 0: uniform)")
    q.add_argument("--density", default=None, metavar="FILE|vertex-colors",
                   help="painted quad density: a .npy or text file with one positive value per input vertex "
                        "(quads per area, relative), or 'vertex-colors': the mesh file's vertex colours, "
                        "4^(red-blue) (red 4x the quads, blue a quarter, white/grey/black 1x)")
    q.add_argument("--count-reruns", type=int, default=None, metavar="N",
                   help="with --quads: map again with a rescaled quad size, up to N times, while the count is "
                        "off by more than 4%% (default 3; 0: one try)")
    add_symmetry_options(q)
    if stop_option:
        q.add_argument("--no-quads", action="store_true", help="stop after the field")
        q.add_argument("--quad-format", default="obj", choices=("obj", "ply", "off", "glb", "gltf"),
                       help="file format of OUT/quads.EXT (default obj; glb/gltf hold triangles only: each quad "
                            "is split, with a note)")
    return p


def add_parser(sub):
    p = sub.add_parser("run", help="the whole job: field, quads, metrics, pictures and report.html")
    p.add_argument("mesh", help="input triangle mesh")
    p.add_argument("-o", "--out", default=None,
                   help="output folder (default: MESH_STEM_crosslift beside the input mesh)")
    add_field_options(p, default_prior=DEFAULT_PRIOR)
    add_quad_options(p)
    p.add_argument("--no-overlap", action="store_true",
                   help="run every stage in this process, one after the other (default: the working mesh of a "
                        "large input is simplified in a second process while the field is computed)")
    return p


def quad_options(args) -> dict:
    from crosslift.errors import InputError
    from crosslift.limits import check_range

    kw = {"time_limit": args.time_limit}
    if getattr(args, "working_mesh", "auto") != "auto":
        kw["working_mesh"] = args.working_mesh
    if getattr(args, "triangles_per_quad", None) is not None:
        if not args.triangles_per_quad > 0:
            raise InputError(f"--triangles-per-quad must be positive, got {args.triangles_per_quad}")
        kw["triangles_per_quad"] = args.triangles_per_quad
    if getattr(args, "no_curl_reduction", False):
        kw["curl_reduction"] = False
    if getattr(args, "keep_small_components", False):
        kw["keep_small_components"] = True
    if getattr(args, "adaptive", 0.0):
        kw["adaptive"] = check_range("adaptive", args.adaptive)
    if getattr(args, "density", None) is not None:
        kw["density"] = args.density
    if getattr(args, "count_reruns", None) is not None:
        kw["count_reruns"] = check_range("count_reruns", args.count_reruns)
    kw.update(symmetry_options(args))
    if args.time_limit is not None and not args.time_limit > 0:
        raise InputError(f"--time-limit must be positive seconds, got {args.time_limit}")
    if args.scale is not None:
        if not args.scale > 0:
            raise InputError(f"--scale must be positive, got {args.scale}")
        kw["scale"] = args.scale
    if args.quads is not None:
        if args.quads < 1:
            raise InputError(f"--quads must be a positive number of quads, got {args.quads}")
        kw["target_quads"] = args.quads
    return kw


def run_job(args, progress, prior=None):
    """Run everything into ``args.out``; returns the :class:`crosslift.pipeline.Result`.

    ``prior`` (a :class:`crosslift.priors.base.Prior`) replaces the one the flags name, e.g. a
    stand-in that asks a model loaded elsewhere (``crosslift batch --ray``); the flags are still
    checked."""
    from crosslift.config import write_toml
    from crosslift.pipeline import run as run_pipeline

    if not args.out:
        from crosslift.errors import MeshError

        if not os.path.exists(args.mesh):
            # before making a folder beside a mesh that is not there
            raise MeshError(f"mesh file not found: {args.mesh}; check the path")
        args.out = default_out(args.mesh)
    kwargs = job_kwargs(args)
    if prior is not None:
        kwargs["prior"] = prior
    qopts = quad_options(args)
    if getattr(args, "no_overlap", False):
        qopts["overlap"] = False
    config = used_config(args)
    with output_folder(args, "run"):
        write_toml(os.path.join(args.out, "config.toml"), config)
        return run_pipeline(args.mesh, out_dir=args.out, progress=progress, quad=not args.no_quads,
                            quad_options=qopts, config=config, quad_format=getattr(args, "quad_format", "obj"),
                            **kwargs)


def summary_lines(res) -> list[tuple[bool, str]]:
    lines = list(res.status)
    if res.metrics:
        m = res.metrics
        count = (res.parameterization.diagnostics.get("count") or {}) if res.parameterization is not None else {}
        asked = (f", {count['asked']} asked: {100 * count['error']:+.1f} %" if count.get("asked") else "")
        lines.append((True, f"quads: {res.paths.get('quads')} ({m['faces']} faces{asked}, SJ mean {m['sj_mean']:.4f}, "
                            f"irregular {m['iv_pct']:.2f} %)"))
    sym = (res.metrics or {}).get("symmetry") or res.field.diagnostics.get("symmetry")
    if sym:
        lines.append((True, f"mirror plane: {sym['label']}, normal ({', '.join(f'{x:.4f}' for x in sym['normal'])}), "
                            f"the input's mirror error {100 * sym['error']:.2g} % of the diagonal"
                            + (f"; {sym['plane_edges']} quad edges on it" if "plane_edges" in sym else "")))
    lines += [(True, line) for line in coverage_lines(res)]
    if "report" in res.paths:
        lines.append((True, f"report: {res.paths['report']}"))
    return lines


def run(args) -> int:
    from crosslift.progress import Progress

    progress = Progress(quiet=args.quiet, json_lines=args.json)
    res = run_job(args, progress)
    if args.json:
        import json

        print(json.dumps({"paths": res.paths, "metrics": res.metrics, "timings": res.timings,
                          "status": res.status}, default=str))
    else:
        for ok, text in summary_lines(res):
            print(("" if ok else "warning: ") + text, file=sys.stdout if ok else sys.stderr)
    return 0 if all(ok for ok, _ in res.status) else 4
