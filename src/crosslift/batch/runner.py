"""Drive a batch: skip what a resume may keep, run the rest on a backend, write each row as it
comes, the summary at the end.

Ctrl-C once: no new mesh starts, the running ones finish and are recorded; Ctrl-C again: the
running ones are stopped at once. Either way every finished row is already in
``results.jsonl`` and ``--resume`` goes on from there.

The batch holds ``OUT/.crosslift.lock`` from its first write to its end
(:class:`crosslift.io.outdir.FolderLock`): a second batch into the same OUT is refused in one
line rather than replacing the first's rows. A mesh a resume keeps is recorded ``ok`` with
``resumed: true`` (its metrics as they were).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from dataclasses import dataclass, field

from crosslift.batch.bar import BatchBar
from crosslift.batch.inputs import content_hash
from crosslift.batch.local import Stop, run_local
from crosslift.batch.ray_backend import run_ray
from crosslift.batch.results import ResultsFile
from crosslift.batch.summary import summary_lines, write_summary_html
from crosslift.errors import CrossLiftError
from crosslift.io.outdir import FolderLock

__all__ = ["BatchOutcome", "run_batch", "resumable"]

RESULTS = "results.jsonl"
SUMMARY = "summary.html"


@dataclass
class BatchOutcome:
    rows: list  # one per job that has a result, in input order
    interrupted: bool = False
    not_run: list = field(default_factory=list)  # names of the jobs an interrupt left without a row
    summary: str | None = None  # path of summary.html
    results: str | None = None  # path of results.jsonl


def resumable(row: dict | None, job, out_dir: str) -> bool:
    """Whether a previous ``row`` may stand for ``job``: ``ok`` (``skipped``: kept by a resume of
    an earlier version), the same options, the same file content, and its quad mesh still there."""
    if not row or row.get("status") not in ("ok", "skipped") or row.get("options_hash") != job.options_hash:
        return False
    quads = "quads." + getattr(job.args, "quad_format", "obj")
    if not os.path.exists(os.path.join(out_dir, job.name, quads)) and not job.args.no_quads:
        return False
    try:
        h = content_hash(job.input)
    except CrossLiftError:
        return False
    job.content_hash = h  # the worker need not hash it again
    return h == row.get("content_hash")


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class _Interrupts:
    """SIGINT handling for the length of a batch (main thread only)."""

    def __init__(self, stop: Stop):
        self.stop, self.old = stop, None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if not self.stop.requested:
            self.stop.requested = True
            self.stop.messages.append("interrupted: no new meshes start; the running ones finish and are "
                                      "recorded (Ctrl-C again stops them at once)")
        else:
            self.stop.abort = True
            self.stop.messages.append("interrupted again: stopping the running meshes now")

    def __exit__(self, *exc):
        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        return False


def run_batch(jobs, out_dir, n_jobs: int | None = None, ray: str | None = None, resume: bool = False,
              retries: int = 1, task_memory_gb: float = 2.0, prior_actors: str = "auto", quiet: bool = False,
              json_lines: bool = False, stream=None, title: str | None = None) -> BatchOutcome:
    """Run ``jobs`` (:class:`crosslift.batch.inputs.Job`) into ``out_dir``.

    Parameters
    ----------
    n_jobs : int, optional
        Meshes at once (default: the CPU cores here; with Ray: the cluster's CPUs).
    ray : str, optional
        A Ray cluster address, or ``"local"``; None runs local processes.
    resume : bool
        Keep the rows of ``results.jsonl`` that are ``ok`` with the same content and options
        hash (they come back ``ok`` with ``resumed: true``); without it the file starts anew.
    retries : int
        Runs again of a mesh whose worker died (crash, out-of-memory kill, lost node).
    """
    stream = stream or sys.stderr
    with FolderLock(out_dir):
        return _run_held(jobs, out_dir, n_jobs, ray, resume, retries, task_memory_gb, prior_actors, quiet,
                         json_lines, stream, title)


def _kept_rows(results: ResultsFile, jobs, out_dir: str, resume: bool):
    """``(rows kept, jobs to run, name -> row)``: with ``resume``, the rows of meshes not in this
    batch and those a resume keeps (``ok``, ``resumed``); without, none."""
    if not resume:
        return [], list(jobs), {}
    names = {(j.name, j.input) for j in jobs}
    latest, todo, rows_by_name = {}, [], {}
    for r in results.read():
        latest[(r.get("name"), r.get("input"))] = r
    kept = [r for k, r in latest.items() if k not in names]  # rows of meshes not in this batch stay
    for job in jobs:
        prev = latest.get((job.name, job.input))
        if resumable(prev, job, out_dir):
            # finished before: ok as it was (a filter on ok keeps it), marked as not run again
            rows_by_name[job.name] = dict(prev, status="ok", resumed=True)
        else:
            todo.append(job)
    return kept, todo, rows_by_name


def _run_held(jobs, out_dir, n_jobs, ray, resume, retries, task_memory_gb, prior_actors, quiet, json_lines,
              stream, title) -> BatchOutcome:
    results = ResultsFile(os.path.join(out_dir, RESULTS))
    kept, todo, rows_by_name = _kept_rows(results, jobs, out_dir, resume)
    results.reset(kept + list(rows_by_name.values()))
    bar = BatchBar(len(todo), quiet=quiet, json_lines=json_lines, stream=stream)
    if rows_by_name:
        bar.message(f"resume: {len(rows_by_name)} meshes already done, {len(todo)} to run")
    stop = Stop()

    def on_row(row):
        results.append(row)  # first: a finished result is on disk before anything else happens
        rows_by_name[row["name"]] = row
        bar.update(row)

    try:
        with _Interrupts(stop):
            if ray:
                run_ray(todo, on_row, stop, address=ray, n_jobs=n_jobs, retries=retries,
                        task_memory_gb=task_memory_gb, prior_actors=prior_actors, log=bar.message)
            else:
                run_local(todo, on_row, stop, n_jobs=n_jobs or _cores(), retries=retries, log=bar.message)
            stop.drain(bar.message)
    finally:
        bar.close()
        results.close()
    rows = [rows_by_name[j.name] for j in jobs if j.name in rows_by_name]
    out = BatchOutcome(rows=rows, interrupted=stop.requested,
                       not_run=[j.name for j in jobs if j.name not in rows_by_name], results=results.path)
    notes = [f"interrupted: {len(out.not_run)} meshes not run ({', '.join(out.not_run[:20])}"
             f"{', ...' if len(out.not_run) > 20 else ''}); --resume runs them"] if out.not_run else []
    out.summary = write_summary_html(os.path.join(out_dir, SUMMARY), rows,
                                     title=title or f"CrossLift batch: {os.path.basename(os.path.abspath(out_dir))}",
                                     notes=notes)
    return out


def outcome_lines(out: BatchOutcome) -> list[str]:
    lines = summary_lines(out.rows)
    if out.not_run:
        lines.append(f"interrupted: {len(out.not_run)} meshes not run; run again with --resume to finish")
    lines.append(f"results: {out.results}")
    lines.append(f"summary: {out.summary}")
    return lines
