"""The studio's jobs, each run in its own worker process so the page stays responsive and a
job can be cancelled by terminating the process.

A job is ``main(kind, spec, queue)``: ``kind`` is ``"solve"`` (field and quads from the drawn
guidance, every file of ``crosslift run``) or ``"prior"`` (a prior's guidance images as a
starting point for the drawing); ``spec`` a dict of plain values; ``queue`` a
:class:`multiprocessing.Queue` that receives the stage events of :class:`crosslift.progress.Progress`
as dicts and, last, one ``{"event": "result", ...}`` or ``{"event": "error", "message": ...}``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import shutil
import signal
import sys
import traceback

import numpy as np

from crosslift.config import write_toml
from crosslift.core.geometry import face_normals
from crosslift.errors import CrossLiftError, InputError
from crosslift.io.images import save_png
from crosslift.mesh.load import load_mesh
from crosslift.outputs import write_field, write_renders, write_view_outputs
from crosslift.pipeline import (
    FieldOptions,
    geometric_field,
    render_stage,
    reuse_renders,
)
from crosslift.pipeline import run as run_pipeline
from crosslift.pipeline.guided import FieldMemo
from crosslift.priors import get_prior
from crosslift.priors.base import GEOMETRIC, prior_option_names
from crosslift.progress import Progress
from crosslift.quad.count import COUNT_TOLERANCE
from crosslift.quad.memo import MapMemo
from crosslift.studio.hatching import hatching_image
from crosslift.studio.strokes import prior_image_path
from crosslift.views.cache import save_rasters
from crosslift.views.cameras import save_cameras

__all__ = ["FAILED", "MAX_JOBS", "RESULT_RECORD", "STAGING", "STALE_RESULTS", "QueueProgress", "WarmWorker", "main",
           "prepare_views", "prior_job", "result_files", "serve", "solve_job", "solve_options"]

STAGING = os.path.join("studio", "staging")  # a solve's folder until it is swapped into OUT
FAILED = os.path.join("studio", "failed")  # the files of the last failed solve
RESULT_RECORD = os.path.join("studio", "result.json")  # the files the last promoted solve wrote
# a previous solve's files when no record lists them (a folder of an older studio)
STALE_RESULTS = ("field.npz", "field.rosy", "field.rawfield", "field.sharp", "field.png", "quads.obj",
                 "quads_broken.obj", "quads.png", "quads_sj.png", "metrics.json", "report.html", "diagnostics.json",
                 "coverage.png")
MAX_JOBS = 25  # jobs one warm worker runs before a fresh one replaces it (no state grows without end)
# the page's quad controls (POST /api/solve {"options": ...}) and the option each one sets
PAGE_OPTIONS = ("quads", "symmetry", "adaptive", "sharp_edges")


class QueueProgress(Progress):
    """Progress whose events go to a queue instead of stderr."""

    def __init__(self, queue):
        super().__init__(quiet=False)
        self.queue = queue

    def _emit(self, **obj):
        self.queue.put(obj)


def prepare_views(mesh, opts, out_dir, progress):
    """The views of the session: the renders of ``out_dir`` when still valid, else rendered and
    written like ``crosslift run`` does (``OUT/cameras.json``, ``OUT/views/VIEW_*.png``, the
    raster cache) plus ``OUT/views/cameras.json``, so that ``OUT/views`` is a folder laid out
    like ``crosslift render``'s output. Returns the :class:`crosslift.pipeline.RenderStage`."""
    stages: dict = {}
    path, key, reused = reuse_renders(mesh, opts, out_dir, stages, progress)
    if reused:
        render = stages["render"]
    else:
        with progress.stage("render") as st:
            render = render_stage(mesh, opts, stages["cameras"])
            write_renders(out_dir, render)
            save_rasters(path, key, [v.raster for v in render.views])
            st["info"] = f"{len(render.cameras)} views at {opts.resolution} px"
    cams = os.path.join(out_dir, "views", "cameras.json")
    if not reused or not os.path.exists(cams):
        save_cameras(cams, render.cameras)
    return render


def solve_options(spec: dict, options: dict) -> dict:
    """``spec`` of :func:`solve_job` with the page's quad controls applied (checked):
    ``quads`` (a count; null: the command line's size), ``symmetry`` (``x``, ``y``, ``z``,
    ``auto`` or null), ``adaptive`` (0 to 1) and ``sharp_edges`` (degrees; 0: none; null: the
    default chains).

    Raises
    ------
    InputError
        An unknown control or a value out of range.
    """
    unknown = sorted(set(options) - set(PAGE_OPTIONS))
    if unknown:
        raise InputError(f"unknown solve option {unknown[0]!r}; the page sets {', '.join(PAGE_OPTIONS)}")
    q = spec["quad_options"]
    change = {}
    if "quads" in options:
        n = options["quads"]
        if n is not None and (isinstance(n, bool) or not isinstance(n, int)):
            raise InputError(f"quads must be a whole number, got {n!r}")
        change.update(quads=n, scale=None if n is not None else q.scale)
    if "symmetry" in options:
        change["symmetry"] = options["symmetry"] or None
        if change["symmetry"] is None:
            change["symmetry_tolerance"] = None
    if "adaptive" in options:
        change["adaptive"] = number(options["adaptive"], "adaptive")
    if change.get("symmetry") not in (None, "x", "y", "z", "auto"):
        raise InputError(f"symmetry must be x, y, z, auto or none, got {change['symmetry']!r}")
    run = dict(spec["run"])
    if "sharp_edges" in options:
        run["sharp_edges"] = None if options["sharp_edges"] is None else number(options["sharp_edges"], "sharp_edges")
        FieldOptions.from_dict({k: v for k, v in run.items() if k in FieldOptions.names()}).validate()
    quad_options = dataclasses.replace(q, **change).validate()
    return dict(spec, quad_options=quad_options, run=run)


def number(x, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise InputError(f"{what} must be a number, got {x!r}")
    return float(x)


def result_files(folder: str) -> list:
    """The files a solve wrote under ``folder`` (relative, with '/'), without the guidance
    images (the session's own: the strokes are rasterized into ``OUT/views``) and without the
    temporary files of writes cut short."""
    out = []
    for d, _, names in os.walk(folder):
        for n in names:
            rel = os.path.relpath(os.path.join(d, n), folder).replace(os.sep, "/")
            if n.startswith(".") and n.endswith(".tmp"):
                continue  # a file being written when the solve was stopped (crosslift.io.atomic)
            if not (rel.startswith("views/") and rel.endswith("_guidance.png")):
                out.append(rel)
    return sorted(out)


def staging_folder(out: str) -> str:
    """An empty ``OUT/studio/staging`` holding the renders' cache of ``OUT`` (a hard link, else
    a copy), so that the solve into it reuses the renders."""
    stage = os.path.join(out, STAGING)
    shutil.rmtree(stage, ignore_errors=True)
    os.makedirs(os.path.join(stage, "views"))
    src = os.path.join(out, "views", "rasters.npz")
    if os.path.exists(src):
        dst = os.path.join(stage, "views", "rasters.npz")
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)
    return stage


#: the share of the quads asked for within which the next solve keeps this solve's edge length:
#: the count calibration's own rerun threshold (a count within it is accepted by a fresh solve
#: too), so that the next map, at the same edge length, can reuse this one's matrix pieces
#: (crosslift.quad.memo); a drift beyond it is corrected. Half of it (2 %) kept the edge length
#: in only 1 of 5 re-solves on spot at 1500 quads (benchmarks/README.md, the studio's re-solve)
KEEP_EDGE = COUNT_TOLERANCE


class Reuse:
    """What this worker's solves hand on to the next one (the worker lives across jobs): the
    field stages' :class:`crosslift.pipeline.guided.FieldMemo` (solver, factorizations, the
    per-view results of every guidance image), the per-view pictures of the last solve, the
    working mesh of a large input, and the edge length the count calibration settled on, per
    mesh and quad options."""

    def __init__(self) -> None:
        self.memo = FieldMemo()
        self.edge: dict = {}
        self.map = MapMemo()  # the seamless map's matrix pieces (crosslift.quad.memo)
        self.working: dict = {}  # the working mesh of a large input (pipeline.mapping.MapInputs.working_cache)
        self.view_pictures: dict = {}  # the last solve's per-view pictures by image key (outputs.write_view_outputs)

    @staticmethod
    def quad_key(spec: dict) -> str:
        q = spec["quad_options"]
        d = q.density
        dens = None if d is None else (hashlib.sha1(np.ascontiguousarray(d).tobytes()).hexdigest()
                                       if isinstance(d, np.ndarray) else str(d))
        return repr((spec["mesh"], q.quads, q.scale, q.adaptive, q.symmetry, dens,
                     spec["run"].get("sharp_edges")))


REUSE = Reuse()


def field_preview(out_dir: str, result, opts, queue, progress) -> None:
    """The solved field's files the page shows before the quads: ``field.npz`` (then a
    ``field`` event: the hatching in 3D) and the per-view pictures (then ``views``)."""
    with progress.stage("field preview"):
        write_field(out_dir, result.mesh, result.field, opts.n, picture=False)
    queue.put({"event": "field"})
    if result.stages.get("guidance") is not None:
        # the per-view pictures now (the hatching on the views); the other pictures after the quads
        with progress.stage("per-view pictures"):
            # the views whose guidance did not change: their pictures of the last solve
            g, render = result.stages["guidance"], result.stages["render"]
            keys = [(REUSE.memo.key, REUSE.memo.image_key(img, render.views[v].raster))
                    for img, v in zip(g.images, g.view)]
            result.paths["views"] = write_view_outputs(os.path.join(out_dir, "views"), result.mesh, result.stages,
                                                       result.field, opts.n, REUSE.view_pictures, keys)
        queue.put({"event": "views"})


def solve_job(spec: dict, progress) -> dict:
    """Field and quads from ``OUT/views`` (the images prior) into ``OUT/studio/staging``,
    which the session swaps into ``OUT`` when the job ends well; returns the result summary.

    What did not change since this worker's last solve is reused (:class:`Reuse`); the field
    is announced (a ``field`` event, its files in staging) as soon as it is solved, the quads
    (``quads``) as soon as they are written, and the pictures are made after them."""
    stage = staging_folder(spec["out"])
    prior = spec["run"].get("prior")
    # an option the prior does not take is never saved
    known = prior_option_names(prior) if isinstance(prior, str) else None
    write_toml(os.path.join(stage, "config.toml"), spec["config"], known_items=known)
    key = Reuse.quad_key(spec)
    stages = {"memo": REUSE.memo, "first_h": REUSE.edge.get(key), "working_cache": REUSE.working,
              "map_memo": REUSE.map}
    queue = getattr(progress, "queue", None)

    def notify(what, result):
        if queue is None:
            return
        if what == "field":
            field_preview(stage, result, FieldOptions.from_dict(
                {k: v for k, v in spec["run"].items() if k in FieldOptions.names()}), queue, progress)
        else:
            queue.put({"event": "quads"})

    try:
        res = run_pipeline(spec["mesh"], out_dir=stage, progress=progress, quad=spec["quad"],
                           quad_options=spec["quad_options"], config=spec["config"], stages=stages,
                           notify=notify, late_pictures=True, **spec["run"])
        error = None
    except CrossLiftError as exc:
        res = getattr(exc, "result", None)
        if res is None:
            raise
        error = str(exc)
    count = (res.parameterization.diagnostics.get("count") or {}) if res.parameterization is not None else {}
    if count.get("asked") and count.get("got") and getattr(res.parameterization, "h", None):
        # the next solve's first try: this edge length corrected by this count's error (the step a
        # rerun would take), so that a small drift of the field does not add up over the solves;
        # kept as it is while the count is within KEEP_EDGE of the one asked for, so that a map
        # with the same singularities and cut reuses this one's matrix pieces (crosslift.quad.memo)
        h, ratio = float(res.parameterization.h), float(count["got"] / count["asked"])
        REUSE.edge = {key: h if abs(ratio - 1.0) <= KEEP_EDGE else h * float(np.sqrt(ratio))}
    d = res.field.diagnostics
    return {"ok": error is None and all(ok for ok, _ in res.status), "error": error,
            "status": [[bool(ok), str(t)] for ok, t in res.status], "metrics": res.metrics,
            "singularities": d.get("singularities"), "timings": res.timings,
            "views": [{k: v for k, v in row.items() if k in ("view", "constraints", "coverage", "pixels")}
                      for row in d.get("views", [])]}


def prior_job(spec: dict, progress) -> dict:
    """The guidance images of one prior for every view, written to
    ``OUT/studio/priors/NAME/VIEW.png``; geometric priors are drawn as hatching."""
    out, name = spec["out"], spec["prior"]
    opts = FieldOptions.from_dict(spec["field"]).validate()
    with progress.stage("load mesh"):
        mesh = load_mesh(spec["mesh"], texture=spec.get("texture"))
    render = prepare_views(mesh, opts, out, progress)
    written = []
    if name in GEOMETRIC:
        fr = geometric_field(mesh, name, opts, progress=progress)
        normals = face_normals(mesh.V, mesh.F)
        with progress.stage("hatching") as st:
            for v in render.views:
                save_png(prior_image_path(out, name, v.name), hatching_image(v.raster, fr.face_dirs, normals))
                written.append(v.name)
            st["info"] = f"{len(written)} views"
    else:
        prior = get_prior(name, **spec.get("prior_options", {}))
        with progress.stage(f"guidance ({name})") as st:
            g = prior.guidance(render.views, os.path.join(out, "guidance"))
            for img, k in zip(g.images, g.view):
                v = render.views[k]
                if v.name in written:
                    continue  # several samples of one view: the first one is the starting point
                if img.shape[:2] != v.raster.face_id.shape:
                    continue
                save_png(prior_image_path(out, name, v.name), img)
                written.append(v.name)
            st["info"] = f"{len(written)} images"
    return {"prior": name, "views": written}


def main(kind: str, spec: dict, queue) -> None:
    """Worker process entry point (see the module docstring)."""
    progress = QueueProgress(queue)
    try:
        result = (solve_job if kind == "solve" else prior_job)(spec, progress)
        queue.put({"event": "result", "kind": kind, **result})
    except KeyboardInterrupt:
        # superseded (WarmWorker.interrupt: newer strokes); the worker and what it keeps live on.
        # The solver's factorization may be one of a half-made solve: made again next time
        REUSE.memo.solver = None
        queue.put({"event": "error", "kind": kind, "message": "superseded by newer strokes", "superseded": True})
    except CrossLiftError as exc:
        queue.put({"event": "error", "kind": kind, "message": str(exc)})
    except Exception as exc:  # noqa: BLE001 - reported on the page; the traceback goes to stderr
        traceback.print_exc(file=sys.stderr)
        queue.put({"event": "error", "kind": kind, "message": f"internal error: {type(exc).__name__}: {exc}"})


def serve(jobs, events) -> None:
    """A warm worker's loop: ``(kind, spec)`` jobs from ``jobs`` run one after the other by
    :func:`main`, their events into ``events``; None ends it. The imports (seconds) are made
    once, when the process starts, not at every solve."""
    while True:
        try:
            item = jobs.get()
            if item is None:
                return
            main(item[0], item[1], events)
        except KeyboardInterrupt:
            continue  # an interrupt meant for a job that had just ended


class WarmWorker:
    """A worker process started ahead of its job (:func:`serve`), so that a solve starts at
    once: the studio keeps one waiting, and one that ended its job well runs the next.

    Parameters
    ----------
    mp : multiprocessing context
        ``spawn`` (never fork a threaded server).
    """

    def __init__(self, mp):
        self.jobs = mp.Queue()
        self.events = mp.Queue()
        self.proc = mp.Process(target=serve, args=(self.jobs, self.events), daemon=True,
                               name="crosslift-studio-worker")
        self.proc.start()
        self.served = 0

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.is_alive()

    def submit(self, kind: str, spec: dict) -> None:
        self.served += 1
        self.jobs.put((kind, spec))

    def interrupt(self) -> bool:
        """Stop the running job at once (SIGINT: a KeyboardInterrupt in the worker, which
        reports the job superseded and waits for the next one, keeping what it reuses).
        Returns whether the signal was sent (where it cannot be, the job runs to its end)."""
        if not self.proc.is_alive() or self.proc.pid is None:
            return False
        try:
            os.kill(self.proc.pid, signal.SIGINT)
        except (OSError, ValueError):  # gone meanwhile, or no SIGINT to another process here
            return False
        return True

    def reusable(self) -> bool:
        return self.alive() and self.served < MAX_JOBS

    def stop(self, timeout: float = 5.0) -> None:
        """Terminate the process (a job in it included) and reap it."""
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout)
            if self.proc.is_alive():  # pragma: no cover - a worker stuck in native code
                self.proc.kill()
        self.proc.join(timeout)
