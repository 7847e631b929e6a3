"""Batches of meshes: ``crosslift batch`` and :func:`crosslift.batch` (Python).

inputs (files, folders, manifests) -> :mod:`crosslift.batch.inputs` jobs -> a backend
(:mod:`~crosslift.batch.local` processes or :mod:`~crosslift.batch.ray_backend` tasks), each
mesh through :mod:`crosslift.batch.worker` (the ``crosslift run`` job) -> rows in
``OUT/results.jsonl`` (:mod:`~crosslift.batch.results`) -> :mod:`~crosslift.batch.summary`.
"""

from __future__ import annotations

import os
import sys
import types

from crosslift.config import load_config
from crosslift.errors import InputError

__all__ = ["batch"]


def batch(inputs, out_dir, jobs: int | None = None, ray: str | None = None, resume: bool = False,
          retries: int = 1, quiet: bool = True, config=None, **run_options) -> list[dict]:
    """Run many meshes like ``crosslift batch`` and return their result rows (input order).

    Parameters
    ----------
    inputs : path or list of paths
        Mesh files, folders (searched recursively) and CSV/JSONL manifests.
    out_dir : path
        ``results.jsonl``, ``summary.html`` and one folder per mesh.
    jobs : int, optional
        Meshes at once (default: the CPU cores; with ``ray``: the cluster's CPUs).
    ray : str, optional
        A Ray cluster address or ``"local"`` (needs ``crosslift[ray]``).
    resume : bool
        Keep the meshes already ``ok`` with the same content and options.
    retries : int
        Runs again of a mesh whose worker process died.
    quiet : bool
        No progress on stderr.
    config : path, optional
        A config file of run options (as ``--config``); ``run_options`` win over it.
    **run_options
        Options of ``crosslift run`` by their long names with underscores: ``prior="curvature"``,
        ``quads=500``, ``resolution=512``, ``time_limit=120``, ``task_memory=4``, ...

    Returns
    -------
    list of dict
        One row per mesh: ``name``, ``input``, ``status`` (ok, failed, timeout; ``resumed``
        is true for a mesh a resume kept as it was),
        ``error``, ``quads``, ``sj_mean``, ``iv_pct``, ``seconds``, ``peak_rss_mb``, ...

    Examples
    --------
    >>> rows = crosslift.batch(["meshes/"], "out", jobs=4, prior="curvature", quads=2000)  # doctest: +SKIP
    """
    # the CLI's parser gives every option its default, as on the command line (imported here:
    # the CLI's batch command imports this package)
    from crosslift.cli import build_parser
    from crosslift.cli.batch_cmd import execute
    from crosslift.cli.options import parser_specs

    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    commands: dict = {}
    build_parser(commands)
    sp = commands["batch"]
    args = sp.parse_args([os.fspath(i) for i in inputs] + ["-o", os.fspath(out_dir)])
    known = set(parser_specs(sp))
    settings = {}
    if config is not None:
        settings.update(load_config(config))
    settings.update({k.replace("-", "_"): v for k, v in run_options.items()})
    unknown = sorted(set(settings) - known)
    if unknown:
        raise InputError(f"unknown option(s) {', '.join(unknown)}; the options are those of 'crosslift batch'")
    if "quads" in settings and "scale" not in settings:
        args.scale = None
    for k, v in settings.items():
        setattr(args, k, v)
    args.jobs, args.ray, args.resume, args.retries, args.quiet = jobs, ray, resume, retries, quiet
    return execute(args).rows


class _CallableModule(types.ModuleType):
    """``crosslift.batch`` is this package once any of its modules is imported (Python sets the
    attribute of the parent package), so the package itself calls :func:`batch`: then
    ``crosslift.batch(...)`` works either way."""

    def __call__(self, *args, **kwargs):
        return batch(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
