"""``crosslift batch INPUT... -o OUT``: many meshes, each through the same job as ``crosslift run``,
in local processes (``--jobs N``) or on a Ray cluster (``--ray ADDRESS|local``), with
``OUT/results.jsonl``, ``OUT/summary.html`` and ``--resume``."""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass

from crosslift.cli.options import add_field_options, add_options, add_quad_options
from crosslift.pipeline.options import option

INPUT_HELP = ("mesh files, folders (searched recursively for .obj .off .ply .stl .glb .gltf) or CSV/JSONL "
              "manifests (a 'path' column, optional 'name' and any run option per mesh)")


@dataclass
class BatchFlags:
    """The batch's own flags (config keys too)."""

    jobs: int | None = option(None, "meshes at once (default: the CPU cores; with --ray: the cluster's CPUs)",
                              type=int, short="-j")
    ray: str | None = option(None, "run on a Ray cluster (its address, e.g. 10.0.0.5:6379 or auto) or 'local' "
                                   "(needs pip install 'crosslift[ray]')", metavar="ADDRESS")
    resume: bool = option(False, "keep the meshes that results.jsonl has as ok with the same file content and "
                                 "options", kind="switch")
    retries: int = option(1, "runs again of a mesh whose worker process died (crash, out-of-memory kill, lost node; "
                             "default 1)", type=int)
    task_memory: float = option(2.0, "--ray: memory each mesh task asks for (default 2)", type=float, metavar="GB")
    prior_actors: str = option("auto", "--ray: run the prior in GPU actors (num_gpus=1) that load it once; auto: the "
                                       "generative priors (flux, sd) when the cluster has GPUs",
                               choices=("auto", "on", "off"))


def add_parser(sub):
    p = sub.add_parser("batch", help="many meshes at once: local processes or a Ray cluster, results.jsonl, "
                                     "summary.html, --resume")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help=INPUT_HELP)
    p.add_argument("-o", "--out", required=True, help="output folder: results.jsonl, summary.html, one folder per mesh")
    add_options(p, BatchFlags, "batch")
    add_field_options(p)
    add_quad_options(p, helps={"time_limit": "seconds per mesh before it is stopped and recorded as timeout; the "
                                             "run's parameterization + extraction get the same limit (default 600)"})
    return p


def base_run_args(args) -> argparse.Namespace:
    """The ``crosslift run`` options of the batch (every mesh starts from them)."""
    from crosslift.batch.inputs import run_option_specs

    ns = argparse.Namespace(**{d: getattr(args, d) for d in run_option_specs() if hasattr(args, d)})
    ns.mesh, ns.out = None, None
    ns.quiet, ns.json = True, False
    return ns


def check_jobs(jobs) -> None:
    """Check every mesh's options as ``crosslift run`` would, before anything runs."""
    from crosslift.cli.common import job_kwargs
    from crosslift.cli.options import quad_options
    from crosslift.errors import InputError

    for job in jobs:
        try:
            job_kwargs(job.args)
            quad_options(job.args)
        except InputError as exc:
            where = job.source if re.search(r":\d+$", job.source) else job.name  # manifest:line
            raise InputError(f"{where}: {exc}") from None


def check_batch_options(args) -> None:
    from crosslift.errors import InputError

    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    if args.retries < 0:
        raise InputError(f"--retries must be 0 or more, got {args.retries}")
    if not args.task_memory > 0:
        raise InputError(f"--task-memory must be positive gigabytes, got {args.task_memory}")


def execute(args, stream=None):
    """Collect, check and run the batch of parsed ``args``; returns the BatchOutcome."""
    from crosslift.batch.inputs import collect_jobs
    from crosslift.batch.runner import run_batch

    check_batch_options(args)
    if args.ray:
        from crosslift.errors import require

        require("ray", "ray", "crosslift batch --ray")  # before anything is written
    jobs = collect_jobs(args.inputs, args.out, base_run_args(args))
    check_jobs(jobs)
    return run_batch(jobs, args.out, n_jobs=args.jobs, ray=args.ray, resume=args.resume, retries=args.retries,
                     task_memory_gb=args.task_memory, prior_actors=args.prior_actors, quiet=args.quiet,
                     json_lines=args.json, stream=stream)


def run(args) -> int:
    from crosslift.batch.runner import outcome_lines
    from crosslift.batch.summary import counts, summary_table

    out = execute(args)
    c = counts(out.rows)
    if args.json:
        print(json.dumps({"counts": c, "interrupted": out.interrupted, "not_run": out.not_run,
                          "results": out.results, "summary": out.summary, "rows": out.rows}, default=str))
    else:
        print(summary_table(out.rows))
        for line in outcome_lines(out)[-(3 if out.not_run else 2):]:
            print(line)
    if out.interrupted:
        print("crosslift: interrupted; every finished mesh is in results.jsonl (--resume goes on)", file=sys.stderr)
        return 130
    return 4 if c["failed"] or c["timeout"] else 0
