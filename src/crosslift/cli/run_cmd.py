"""``crosslift run MESH [-o OUT] [--prior NAME]``: mesh -> cross field -> quad mesh, with every file
the stages write, ``metrics.json``, ``config.toml`` and ``report.html``.

With no other argument it needs nothing but the mesh: the ``geometry`` prior (no images, no
GPU, no key) and the folder ``MESH_STEM_crosslift/`` beside the input."""

from __future__ import annotations

import os
import sys

from crosslift.cli.common import coverage_lines, job_kwargs, output_folder, used_config
from crosslift.cli.options import RunFlags, add_field_options, add_options, add_quad_options, quad_options

# what a first run with nothing but a mesh uses: geometry only, nothing to install or draw
DEFAULT_PRIOR = "geometry"


def default_out(mesh: str) -> str:
    """``MESH_STEM_crosslift`` in the folder of the mesh (``bunny.off`` -> ``bunny_crosslift``)."""
    folder, name = os.path.split(os.path.abspath(mesh))
    return os.path.join(folder, os.path.splitext(name)[0] + "_crosslift")


def add_parser(sub):
    p = sub.add_parser("run", help="the whole job: field, quads, metrics, pictures and report.html")
    p.add_argument("mesh", help="input triangle mesh")
    p.add_argument("-o", "--out", default=None,
                   help="output folder (default: MESH_STEM_crosslift beside the input mesh)")
    add_field_options(p, default_prior=DEFAULT_PRIOR)
    add_quad_options(p)
    add_options(p, RunFlags, only=("no_overlap",))
    return p


def run_job(args, progress, prior=None):
    """Run everything into ``args.out``; returns the :class:`crosslift.pipeline.Result`.

    ``prior`` (a :class:`crosslift.priors.base.Prior`) replaces the one the flags name, e.g. a
    stand-in that asks a model loaded elsewhere (``crosslift batch --ray``); the flags are still
    checked."""
    from crosslift.config import recorded_options, write_toml
    from crosslift.pipeline import run as run_pipeline
    from crosslift.priors.base import prior_option_names

    if not args.out:
        from crosslift.errors import MeshError

        if not os.path.exists(args.mesh):
            # before making a folder beside a mesh that is not there
            raise MeshError(f"mesh file not found: {args.mesh}; check the path")
        args.out = default_out(args.mesh)
    kwargs = job_kwargs(args)
    kwargs["prior"] = prior if prior is not None else checked_prior(args.prior, kwargs["prior_options"])
    qopts = quad_options(args)
    known = prior_option_names(args.prior)
    config = recorded_options(used_config(args), known)
    with output_folder(args, "run"):
        write_toml(os.path.join(args.out, "config.toml"), config, known_items=known)
        return run_pipeline(args.mesh, out_dir=args.out, progress=progress, quad=not args.no_quads,
                            quad_options=qopts, config=config, quad_format=getattr(args, "quad_format", "obj"),
                            **kwargs)


def checked_prior(name: str, options: dict):
    """The prior ``name`` built with its ``options`` (the name itself for a geometric prior):
    the prior checks its options before anything of the run is written (config.toml)."""
    from crosslift.priors.base import GEOMETRIC, get_prior

    return name if name in GEOMETRIC else get_prior(name, **options)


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
