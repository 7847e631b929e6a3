"""The state of one studio: the output folder, the views, the strokes document, the running job
and the event log the page listens to.

Everything the server does goes through a :class:`Session`; it is thread safe (the HTTP server
handles each request in its own thread). Jobs run one at a time in a worker process
(:mod:`crosslift.studio.worker`), started ahead of the job and kept for the next one while
its jobs end well (a cancel terminates it; a fresh one takes its place); a reader thread turns
the worker's queue into events. The
strokes are rasterized by the session's own thread, never under its lock nor on a request's.

A solve writes into ``OUT/studio/staging``; only a finished one is swapped into ``OUT``
(:func:`promote`), so a cancelled or failed solve leaves the last good result whole (a failed
one's files are kept in ``OUT/studio/failed`` to look at).

The worker keeps what a re-solve reuses (:class:`crosslift.studio.worker.Reuse`) and announces
the field and then the quads before its pictures (``preview`` events). A solve asked to
``supersede`` (the page's "solve as I draw") stops a running solve of older strokes by SIGINT
(the worker reports it superseded and stays warm) and starts when it has ended; one stopped
while making its pictures keeps its quads as the result.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import queue as queue_mod
import shutil
import threading
import time

import numpy as np
from scipy.spatial import cKDTree

from crosslift.core.geometry import face_normals
from crosslift.errors import InputError
from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.io.atomic import atomic_write
from crosslift.io.fieldfiles import load_field
from crosslift.io.images import read_image, save_png
from crosslift.io.polymesh import read_polygon_obj, write_polygon_mesh
from crosslift.studio.strokes import (
    DENSITY_FACTORS,
    MAX_POINTS,
    MAX_WIDTH,
    density_image,
    empty_document,
    prior_image_path,
    rasterize_view,
    surface_stroke_ops,
    validate_density_document,
    validate_document,
    view_density_vertices,
)
from crosslift.studio.worker import (
    FAILED,
    RESULT_RECORD,
    STAGING,
    STALE_RESULTS,
    WarmWorker,
    result_files,
    solve_options,
)

__all__ = ["EXPORT_FORMATS", "MAX_EVENTS", "JobBusy", "Session", "camera_pose", "promote", "scene"]

MAX_EVENTS = 2000  # events kept for pages that (re)connect
EXPORT_FORMATS = ("ply", "off", "glb")  # the quad mesh formats of 'crosslift quad -o' besides OBJ
RASTER_WAIT = 2.0  # seconds a strokes request waits for its images before answering "pending"


class JobBusy(RuntimeError):
    """A job is already running (one at a time)."""


class Session:
    """One studio session.

    Parameters
    ----------
    out_dir : str
        Output folder; every file the page can see lies under it.
    render : crosslift.pipeline.RenderStage
        The views (from :func:`crosslift.studio.worker.prepare_views`).
    solve_spec : dict
        ``spec`` of :func:`crosslift.studio.worker.solve_job` (mesh, run options, quad options, config).
    prior_spec : dict
        The common part of prior jobs' specs (mesh, texture, field options, per-prior options).
    priors : list of dict
        ``{"name", "ready", "reason"}`` of every prior the page offers.
    command : str
        The shell command that reproduces the studio's field.
    mesh_name : str
    surface : tuple of (V, F), optional
        The input surface, shown (and drawn on) in 3D before there is a field.
    """

    def __init__(self, out_dir, render, solve_spec: dict, prior_spec: dict, priors: list, command: str,
                 mesh_name: str = "mesh", surface=None):
        self.out = os.path.abspath(out_dir)
        self.render = render
        self.view_names = [v.name for v in render.views]
        self.masks = {v.name: v.raster.face_id >= 0 for v in render.views}
        self.solve_spec = solve_spec
        self.prior_spec = prior_spec
        self.priors = priors
        self.command = command
        self.mesh_name = mesh_name
        self.surface = surface  # (V, F) of the input, for the 3D viewer before a first solve
        self.density = self._load_density()  # painted quad density per vertex of the surface (None: none)
        self.view_density_doc = self._load_view_density()  # the density painted on the views
        self.view_density = self._view_density_vertices(self.view_density_doc)  # (n,) or None
        self._tree = None
        self.lock = threading.RLock()
        self.cond = threading.Condition(self.lock)
        self.events: list = []
        self.next_id = 1
        self.job = None
        self.queued = None  # the options of a solve to start when the superseded one has ended
        self.last_job: dict = self._load_last_job()
        self.closed = False
        self._mp = multiprocessing.get_context("spawn")  # no fork of a threaded server
        self.strokes = self._load_strokes()
        self.version = 0  # of the strokes document; the images on disk are of ``rasterized``
        self.rasterized = 0
        self.pending: set = set()  # views whose guidance image is behind the document
        self.digest = document_digest(self.strokes)
        self.solved_digest = None  # that of the strokes the result in OUT was solved from (None: unknown)
        shutil.rmtree(os.path.join(self.out, STAGING), ignore_errors=True)  # a solve killed with the studio
        if self._result_matches_strokes():
            self.solved_digest = self.digest
        self.rasterize_all()
        threading.Thread(target=self._rasterizer, daemon=True, name="crosslift-studio-raster").start()
        self.warm = WarmWorker(self._mp)  # ready before the first Solve

    # ------------------------------------------------------------------ files

    @property
    def strokes_path(self) -> str:
        return os.path.join(self.out, "strokes.json")

    def guidance_path(self, view: str) -> str:
        return os.path.join(self.out, "views", f"{view}_guidance.png")

    def _load_strokes(self) -> dict:
        p = self.strokes_path
        if not os.path.exists(p):
            return empty_document(self.view_names)
        try:
            with open(p) as fh:
                return validate_document(json.load(fh), self.view_names)
        except (OSError, ValueError, InputError) as exc:
            raise InputError(f"{p} cannot be used ({exc}); move it away to start with empty strokes") from exc

    def _base_image(self, view):
        def get(prior):
            p = prior_image_path(self.out, prior, view)
            if not os.path.exists(p):
                raise InputError(f"strokes: no '{prior}' guidance for view '{view}' ({p} is missing)")
            return read_image(p, "prior guidance image")
        return get

    def _result_matches_strokes(self) -> bool:
        """Whether the result in OUT (of an earlier session) was solved from the stored strokes."""
        field = os.path.join(self.out, "field.npz")
        if self.last_job.get("kind") != "solve" or self.last_job.get("state") != "done" or not os.path.exists(field):
            return False
        return not os.path.exists(self.strokes_path) or os.stat(self.strokes_path).st_mtime <= os.stat(field).st_mtime

    def _load_last_job(self) -> dict:
        try:
            with open(os.path.join(self.out, "studio", "last_job.json")) as fh:
                data = json.load(fh)
            return data if isinstance(data, dict) else {}
        except (OSError, ValueError):
            return {}

    def rasterize(self, view: str) -> None:
        img = rasterize_view(self.strokes["views"].get(view, []), self.masks[view], self._base_image(view))
        save_png(self.guidance_path(view), img)

    def rasterize_all(self) -> None:
        with self.lock:
            for v in self.view_names:
                self.rasterize(v)

    def _check_bases(self, doc) -> None:
        """Refuse a document whose ``base`` ops name a prior image that is not there."""
        for v, ops in doc["views"].items():
            for op in ops:
                p = None if op["mode"] != "base" or op["prior"] is None else prior_image_path(self.out, op["prior"], v)
                if p is not None and not os.path.exists(p):
                    raise InputError(f"strokes: no '{op['prior']}' guidance for view '{v}' ({p} is missing)")

    def set_strokes(self, doc, wait: float = RASTER_WAIT) -> tuple[list, bool]:
        """Validate and store (``strokes.json``) a new document, and have its images rasterized;
        waits up to ``wait`` seconds for them. Returns the views whose guidance changes and
        whether their images are on disk yet."""
        with self.lock:
            new = validate_document(doc, self.view_names, [p["name"] for p in self.priors])
            self._check_bases(new)  # a document with a missing base image changes nothing
            changed = [v for v in self.view_names if new["views"][v] != self.strokes["views"].get(v)]
            self.strokes = new
            self.digest = document_digest(new)
            with atomic_write(self.strokes_path) as fh:
                json.dump(new, fh)
            if changed:
                self.version += 1
                self.pending.update(changed)
                self.cond.notify_all()
            version = self.version
        return changed, self.wait_rasterized(version, wait)

    def wait_rasterized(self, version: int | None = None, timeout: float = 60.0) -> bool:
        """Wait until the images on disk are those of document ``version`` (the current one
        when None); returns whether they are."""
        deadline = time.monotonic() + timeout
        with self.cond:
            version = self.version if version is None else version
            while self.rasterized < version and not self.closed:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cond.wait(left)
            return self.rasterized >= version

    def _rasterizer(self) -> None:
        """The thread that turns the document's changed views into guidance images."""
        while True:
            with self.cond:
                while not self.pending and not self.closed:
                    self.cond.wait()
                if self.closed:
                    return
                views, self.pending = sorted(self.pending), set()
                version, doc = self.version, self.strokes
            t0 = time.perf_counter()
            for v in views:
                try:
                    save_png(self.guidance_path(v), rasterize_view(doc["views"][v], self.masks[v],
                                                                   self._base_image(v)))
                except (InputError, OSError) as exc:  # a prior image removed meanwhile
                    self.emit({"event": "message", "message": f"strokes of view '{v}': {exc}"})
            with self.cond:
                if not self.pending:
                    self.rasterized = max(self.rasterized, version)
                self.cond.notify_all()
            self.emit({"event": "guidance", "views": views, "version": version,
                       "seconds": time.perf_counter() - t0})

    def file_url(self, rel: str) -> str | None:
        p = os.path.join(self.out, rel)
        if not os.path.exists(p):
            return None
        return f"/files/{rel}?v={os.stat(p).st_mtime_ns}"

    # ------------------------------------------------------------------ events

    def emit(self, event: dict) -> None:
        with self.cond:
            self.events.append((self.next_id, dict(event, time=time.time())))
            self.next_id += 1
            del self.events[:-MAX_EVENTS]
            self.cond.notify_all()

    def events_after(self, last_id: int, timeout: float):
        """Events with an id above ``last_id``, waiting up to ``timeout`` seconds for one."""
        with self.cond:
            if not self.closed and (not self.events or self.events[-1][0] <= last_id):
                self.cond.wait(timeout)
            return [(i, e) for i, e in self.events if i > last_id]

    # ------------------------------------------------------------------ jobs

    def start_job(self, kind: str, spec: dict, apply_prior: bool = False) -> int:
        """Start a worker process; raises :class:`JobBusy` while one runs. Returns its pid."""
        with self.lock:
            if self.closed:
                raise JobBusy("the studio is shutting down")
            if self.job is not None:
                raise JobBusy(f"a {self.job['kind']} job is running; wait for it or cancel it")
            worker = self.warm if self.warm is not None and self.warm.alive() else WarmWorker(self._mp)
            self.warm = None
            worker.submit(kind, spec)
            proc, q = worker.proc, worker.events
            self.job = {"kind": kind, "proc": proc, "queue": q, "started": time.time(), "stage": "starting",
                        "worker": worker,
                        "cancelled": False, "apply_prior": apply_prior, "prior": spec.get("prior"),
                        "version": self.version, "digest": self.digest}
            self.emit({"event": "job", "kind": kind, "state": "running", "pid": proc.pid})
            self.job["reader"] = threading.Thread(target=self._read_job, args=(self.job,), daemon=True)
            self.job["reader"].start()
            return proc.pid

    def solve(self, options: dict | None = None, supersede: bool = False) -> int | None:
        """Start a solve of the current strokes (their images first); ``options`` are the
        page's quad controls (:func:`crosslift.studio.worker.solve_options`). With
        ``supersede`` (the page's "solve as I draw"), a running solve of older strokes is
        stopped at once, keeping its worker and what it reuses, and this one starts when it
        has ended: returns None then (queued)."""
        solve_options(self.solve_spec, options or {})  # refused now, not when the queued one starts
        with self.lock:
            job = self.job
            if supersede and job is not None and job["kind"] == "solve":
                self.queued = dict(options or {})
                if not job.get("superseded"):
                    job["superseded"] = True
                    job["worker"].interrupt()
                return None
        return self._start_solve(options)

    def _start_solve(self, options: dict | None) -> int:
        spec = solve_options(self.solve_spec, options or {})
        density = self.painted_density()
        if density is not None:
            spec["quad_options"] = dataclasses.replace(spec["quad_options"], density=density)
        if not self.wait_rasterized(None, 60.0):
            raise JobBusy("the strokes are still being rasterized; try again in a moment")
        pid = self.start_job("solve", spec)
        with self.lock:
            if self.job is not None:
                self.job["options"] = dict(options or {})
        return pid

    def load_prior(self, name: str, apply: bool = True) -> int:
        known = {p["name"]: p for p in self.priors}
        if name not in known:
            raise InputError(f"unknown prior '{name}'; choose one of: {', '.join(known)}")
        if not known[name]["ready"]:
            raise InputError(f"prior '{name}' is not available: {known[name]['reason']}")
        spec = dict(self.prior_spec, prior=name, prior_options=self.prior_spec["prior_options"].get(name, {}))
        return self.start_job("prior", spec, apply_prior=apply)

    def cancel(self) -> bool:
        """Terminate the running job's worker; returns whether there was one."""
        with self.lock:
            job = self.job
            if job is None:
                return False
            job["cancelled"] = True
        job["worker"].stop()
        return True

    def _relay(self, job):
        """The worker's events until it ends, as session events; returns its last
        ``result`` or ``error`` message (None when it sent none)."""
        q, proc = job["queue"], job["proc"]
        final = None
        while True:
            try:
                ev = q.get(timeout=0.2)
            except queue_mod.Empty:
                if not proc.is_alive():
                    # the worker's last messages may still be in the pipe
                    try:
                        ev = q.get(timeout=0.5)
                    except (queue_mod.Empty, OSError, EOFError, ValueError):
                        break
                else:
                    continue
            except (OSError, EOFError, ValueError):
                break
            if ev.get("event") in ("result", "error"):
                final = ev
                break  # a warm worker lives on, waiting for the next job
            if ev.get("event") == "start":
                job["stage"] = ev.get("stage")
            if ev.get("event") in ("field", "views", "quads"):
                # the worker's files in staging so far: the field (before the quads), then the quads
                # (before their pictures)
                job["quads_ready"] = job.get("quads_ready") or ev["event"] == "quads"
                self.emit(self.preview(ev["event"]))
                continue
            self.emit(dict(ev, kind=job["kind"]))
        return final

    def _read_job(self, job) -> None:
        """Relay the worker's events until it ends, then record how it ended: a finished
        solve's files are swapped into OUT, a cancelled or failed one's never are."""
        final = self._relay(job)
        proc = job["proc"]
        with self.lock:
            if job["cancelled"]:
                state, final = "cancelled", {"message": "cancelled; the last result is kept"}
            elif job.get("superseded") and final is not None and final.get("event") == "error" \
                    and job.get("quads_ready"):
                # stopped while making its pictures: its quads, field and metrics are whole (the
                # page shows them already) and are the result, without pictures and report
                state, final = "done", {"message": "superseded after its quads: no pictures or report",
                                        "pictures": False}
            elif job.get("superseded") and (final is None or final.get("event") == "error"):
                state, final = "superseded", {"message": "superseded by newer strokes"}
            elif final is None:
                state, final = "failed", {"message": f"the worker stopped unexpectedly (exit code {proc.exitcode})"}
            else:
                state = "done" if final["event"] == "result" and not final.get("error") else "failed"
            if job["kind"] == "solve":
                final = dict(final, **self._finish_solve(state, job))
            if state == "done" and job["kind"] == "prior" and job["apply_prior"]:
                self._apply_prior(final["prior"], final["views"])
            self._keep_worker(job["worker"], job["cancelled"])
            self.last_job = {"kind": job["kind"], "state": state, "pid": proc.pid,
                             "seconds": time.time() - job["started"], "options": job.get("options"),
                             **{k: v for k, v in final.items() if k not in ("event", "kind")}}
            self.job = None
            with atomic_write(os.path.join(self.out, "studio", "last_job.json")) as fh:
                json.dump(self.last_job, fh, default=str)
            self.emit({"event": "job", **self.last_job})
            queued, self.queued = self.queued, None
        if queued is not None and not self.closed:
            try:
                self._start_solve(queued)
            except (JobBusy, InputError) as exc:
                self.emit({"event": "message", "message": f"the queued solve did not start: {exc}"})

    def preview(self, stage: str) -> dict:
        """The ``preview`` event: the running solve's field files so far (in staging), for the
        page to show before the quads."""
        rel = STAGING.replace(os.sep, "/")
        views = {}
        for v in self.view_names:
            for k in ("field", "directions"):
                url = self.file_url(f"{rel}/views/{v}_{k}.png")
                if url:
                    views.setdefault(v, {})[k] = url
        started = self.job["started"] if self.job is not None else time.time()
        return {"event": "preview", "stage": stage, "views": views, "seconds": time.time() - started,
                "field": os.path.exists(os.path.join(self.out, STAGING, "field.npz")),
                "quads": stage == "quads" and any(os.path.exists(os.path.join(self.out, STAGING, n))
                                                  for n in ("quads.obj", "quads_broken.obj"))}

    def _keep_worker(self, worker, cancelled: bool) -> None:
        """The worker of a job that ended: waiting for the next one, or replaced by a fresh one."""
        if not cancelled and not self.closed and worker.reusable() and self.warm is None:
            self.warm = worker
            return
        worker.stop()
        if not self.closed and self.warm is None:
            self.warm = WarmWorker(self._mp)

    def _finish_solve(self, state: str, job) -> dict:
        """Swap a finished solve's staging folder into OUT; keep a failed one's aside (in
        ``OUT/studio/failed``), drop a cancelled one's. Returns what to add to the record."""
        stage = os.path.join(self.out, STAGING)
        if state == "done":
            promote(stage, self.out)
            self.solved_digest = job["digest"]
            return {"strokes_version": job["version"]}
        failed = os.path.join(self.out, FAILED)
        shutil.rmtree(failed, ignore_errors=True)
        if state == "failed" and os.path.isdir(stage):
            os.replace(stage, failed)
            return {"kept": "the last result; this attempt's files are in " + failed}
        shutil.rmtree(stage, ignore_errors=True)
        return {}

    def _apply_prior(self, prior: str, views: list) -> None:
        """Put the prior's guidance under every view that got an image (one ``base`` op each,
        ``under`` the strokes drawn since the view's last base, which stay on top)."""
        doc = json.loads(json.dumps(self.strokes))
        for v in views:
            if v in doc["views"]:
                doc["views"][v].append({"mode": "base", "prior": prior, "under": True})
        self.set_strokes(doc, wait=0.0)
        self.emit({"event": "strokes", "views": views})

    def close(self) -> None:
        """Stop: cancel the running job and wait for its record (``last_job.json``)."""
        with self.cond:
            self.closed = True
            self.cond.notify_all()
            reader = self.job.get("reader") if self.job is not None else None
            warm, self.warm = self.warm, None
        self.cancel()
        if reader is not None:
            reader.join(10)
        if warm is not None:
            warm.stop()

    def export_quads(self, fmt: str) -> str:
        """The result's quad mesh in another format of ``crosslift quad -o`` (written once per
        result, into ``OUT/studio/export``); returns its path.

        Raises
        ------
        InputError
            An unknown format, or no quad mesh yet.
        """
        if fmt not in EXPORT_FORMATS:
            raise InputError(f"unknown format '{fmt}'; the quads download as obj, {', '.join(EXPORT_FORMATS)}")
        with self.lock:
            src = next((os.path.join(self.out, n) for n in ("quads.obj", "quads_broken.obj")
                        if os.path.exists(os.path.join(self.out, n))), None)
            if src is None:
                raise InputError("no quad mesh yet: Solve first")
            dst = os.path.join(self.out, "studio", "export", os.path.splitext(os.path.basename(src))[0] + "." + fmt)
            if not os.path.exists(dst) or os.stat(dst).st_mtime_ns < os.stat(src).st_mtime_ns:
                os.makedirs(os.path.dirname(dst), exist_ok=True)
                V, Q = read_polygon_obj(src)
                write_polygon_mesh(dst, V, Q)
            return dst

    def surface_stroke(self, points, width: float) -> dict:
        """Add a stroke drawn on the 3D surface to every view that sees it (one undo step on
        the page); returns ``{view: ops added}``.

        Raises
        ------
        InputError
            Points that are not finite ``[x, y, z]``, or a width out of range.
        """
        P = np.asarray(points, dtype=np.float64) if isinstance(points, list) and points else None
        if P is None or P.ndim != 2 or P.shape[1] != 3 or not np.isfinite(P).all() or len(P) > MAX_POINTS:
            raise InputError(f"a surface stroke needs 1 to {MAX_POINTS} finite [x, y, z] points")
        if not isinstance(width, (int, float)) or not 0.5 <= width <= MAX_WIDTH:
            raise InputError(f"the stroke width must be in 0.5..{MAX_WIDTH:g} pixels")
        added = surface_stroke_ops(P, float(width), {v.name: v.raster for v in self.render.views})
        if added:
            with self.lock:
                doc = json.loads(json.dumps(self.strokes))
                for v, ops in added.items():
                    doc["views"][v] += ops
                self.set_strokes(doc, wait=0.0)
            self.emit({"event": "strokes", "views": sorted(added), "ops": {v: len(o) for v, o in added.items()}})
        return {v: len(o) for v, o in added.items()}

    @property
    def density_path(self) -> str:
        return os.path.join(self.out, "studio", "density.npy")

    def _load_density(self):
        if self.surface is None or not os.path.exists(self.density_path):
            return None
        try:
            d = np.load(self.density_path)
        except (OSError, ValueError):
            return None
        ok = d.shape == (len(self.surface[0]),) and np.isfinite(d).all() and (d > 0).all()
        return d.astype(np.float64) if ok else None

    @property
    def view_density_path(self) -> str:
        return os.path.join(self.out, "studio", "density_views.json")

    def _load_view_density(self) -> dict:
        empty = {"version": 1, "views": {v: [] for v in self.view_names}}
        try:
            with open(self.view_density_path) as fh:
                doc = validate_density_document(json.load(fh), self.view_names)
        except (OSError, ValueError, InputError):
            return empty
        return {"version": 1, "views": {**empty["views"], **doc["views"]}}

    def _view_density_vertices(self, doc):
        if self.surface is None or not any(doc["views"].values()):
            return None
        rasters = {v.name: v.raster for v in self.render.views}
        images = {v: density_image(ops, rasters[v].face_id.shape) for v, ops in doc["views"].items() if ops}
        return view_density_vertices(images, rasters, self.surface[1], len(self.surface[0]))

    def set_view_density(self, doc) -> int:
        """Store the density painted on the views (``OUT/studio/density_views.json``, a
        document of :func:`crosslift.studio.strokes.validate_density_document`) and its
        back-projection to the surface's vertices, which the next solves follow (with the
        surface's own painting: :meth:`painted_density`). Returns the vertices painted.

        Raises
        ------
        InputError
            No surface, or a bad document.
        """
        if self.surface is None:
            raise InputError("density painting needs the surface (start the studio from a mesh)")
        new = validate_density_document(doc, self.view_names)
        new["views"] = {v: new["views"].get(v, []) for v in self.view_names}
        dens = self._view_density_vertices(new)
        with self.lock:
            self.view_density_doc, self.view_density = new, dens
            os.makedirs(os.path.dirname(self.view_density_path), exist_ok=True)
            with atomic_write(self.view_density_path) as fh:
                json.dump(new, fh)
        painted = 0 if dens is None else int((np.abs(np.log2(dens)) > 1e-9).sum())
        self.emit({"event": "density", "painted": painted, "views": True})
        return painted

    def painted_density(self):
        """(n,) quads per area painted on the surface's vertices, the 3D brush's times the
        views' (within 1/16..16), or None where nothing is painted."""
        parts = [d for d in (self.density, self.view_density) if d is not None]
        if not parts:
            return None
        d = np.clip(np.prod(parts, axis=0), DENSITY_FACTORS[0], DENSITY_FACTORS[1])
        return None if np.allclose(d, 1.0) else d

    def paint_density(self, points, radius: float, factor: float) -> int:
        """Set the quad density ``factor`` (relative quads per area: 4 is four times the quads,
        0.25 a quarter) on the surface's vertices within ``radius`` of ``points``; the next
        solves follow it (``OUT/studio/density.npy``, one value per vertex of the loaded mesh).
        ``points`` None clears the painting. Returns the vertices painted.

        Raises
        ------
        InputError
            No surface, points that are not finite ``[x, y, z]``, a factor out of 1/16..16.
        """
        if self.surface is None:
            raise InputError("density painting needs the surface (start the studio from a mesh)")
        with self.lock:
            if points is None:
                self.density = None
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.density_path)
                self.emit({"event": "density", "painted": 0})
                return 0
            P = np.asarray(points, dtype=np.float64) if isinstance(points, list) and points else None
            if P is None or P.ndim != 2 or P.shape[1] != 3 or not np.isfinite(P).all() or len(P) > MAX_POINTS:
                raise InputError(f"density painting needs 1 to {MAX_POINTS} finite [x, y, z] points")
            if not isinstance(factor, (int, float)) or not 1 / 16 <= factor <= 16:
                raise InputError("the density factor must be in 1/16..16")
            if not isinstance(radius, (int, float)) or not radius > 0 or not math.isfinite(radius):
                raise InputError("the brush radius must be a positive number")
            if self._tree is None:
                self._tree = cKDTree(np.asarray(self.surface[0], np.float64))
            hit = sorted({i for row in self._tree.query_ball_point(P, float(radius)) for i in row})
            if self.density is None:
                self.density = np.ones(len(self.surface[0]))
            self.density[hit] = float(factor)
            os.makedirs(os.path.dirname(self.density_path), exist_ok=True)
            with atomic_write(self.density_path, "wb") as fh:
                np.save(fh, self.density)
            painted = int((self.density != 1).sum())
        self.emit({"event": "density", "painted": painted})
        return len(hit)

    def scene(self) -> dict:
        """:func:`scene` of the result, with the input surface before a first solve and the
        painted density per surface vertex (None when there is none)."""
        out = scene(self.out, surface=self.surface)
        d = self.painted_density()
        out["density"] = None if d is None else np.round(d, 4).tolist()
        out["density_views"] = self.view_density_doc
        return out

    def set_prior_status(self, name: str, reason: str) -> None:
        """Whether prior ``name`` can run here (``reason`` empty) or why not; the pages hear it."""
        with self.lock:
            for p in self.priors:
                if p["name"] == name:
                    p["ready"], p["reason"] = not reason, reason
        self.emit({"event": "priors", "name": name, "ready": not reason, "reason": reason})

    def solve_defaults(self) -> dict:
        """The page's quad controls as the command line set them."""
        q = self.solve_spec["quad_options"]
        return {"quads": q.quads, "symmetry": q.symmetry, "adaptive": q.adaptive,
                "sharp_edges": self.solve_spec["run"].get("sharp_edges")}

    def stale(self) -> bool:
        """Whether the strokes changed since the solve whose result is in OUT."""
        return self.solved_digest != self.digest

    # ------------------------------------------------------------------ what the page shows

    def bases(self) -> dict:
        out = {}
        for p in self.priors:
            views = [v for v in self.view_names if os.path.exists(prior_image_path(self.out, p["name"], v))]
            if views:
                out[p["name"]] = {v: self.file_url(os.path.relpath(prior_image_path(self.out, p["name"], v),
                                                                   self.out)) for v in views}
        return out

    def state(self) -> dict:
        with self.lock:
            views = []
            for v in self.render.views:
                H, W = v.raster.face_id.shape
                imgs = {k: self.file_url(f"views/{v.name}_{k}.png")
                        for k in ("render", "textured", "guidance", "directions", "field")}
                views.append({"name": v.name, "width": W, "height": H, "camera": camera_pose(v.raster.camera),
                              "images": {k: u for k, u in imgs.items() if u}})
            job = None
            if self.job is not None:
                job = {"kind": self.job["kind"], "state": "running", "pid": self.job["proc"].pid,
                       "stage": self.job["stage"], "seconds": time.time() - self.job["started"],
                       "options": self.job.get("options")}
            files = {k: self.file_url(k) for k in ("quads.obj", "quads_broken.obj", "field.npz", "field.rosy",
                                                   "field.rawfield", "metrics.json", "report.html",
                                                   "config.toml", "strokes.json")}
            metrics = None
            mp = os.path.join(self.out, "metrics.json")
            if os.path.exists(mp):
                with open(mp) as fh:
                    metrics = json.load(fh)
            return {"mesh": self.mesh_name, "out": self.out, "views": views, "strokes": self.strokes,
                    "priors": self.priors, "bases": self.bases(), "job": job, "last_job": self.last_job or None,
                    "files": {k: u for k, u in files.items() if u}, "metrics": metrics,
                    "has_field": os.path.exists(os.path.join(self.out, "field.npz")),
                    "stale": self.stale(),
                    "density": 0 if self.painted_density() is None else int((self.painted_density() != 1).sum()),
                    "density_views": self.view_density_doc,
                    "strokes_version": self.version, "solve_options": self.solve_defaults(),
                    # whether the guidance images on disk are those of the strokes (rasterized off
                    # the request thread)
                    "guidance_current": self.rasterized >= self.version and not self.pending,
                    "command": self.command, "last_event": self.next_id - 1}


def document_digest(doc) -> str:
    """A digest of a strokes document's content (an undo back to the solved strokes is not stale)."""
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def camera_pose(cam) -> dict:
    """Where a view's camera is, for the 3D viewer's jump to it: position, viewing direction,
    image up, vertical field of view in degrees."""
    R = cam.world_to_camera[:3, :3]
    fov = float(np.degrees(2 * np.arctan2(cam.height / 2, cam.fy)))
    return {"position": np.round(cam.position, 6).tolist(), "forward": np.round(R[2], 6).tolist(),
            "up": np.round(-R[1], 6).tolist(), "fov": round(fov, 3)}


def scene(out_dir, max_glyphs: int = 20000, surface=None) -> dict:
    """What the 3D viewer draws, from the files of the last solve: the quads (vertices, faces,
    per-face SJ), the cross field as short crossing segments at face centroids and the
    singular vertices with their indices; without a field, the ``surface`` (V, F) given.
    Plain lists, for JSON."""
    out: dict = {}
    fp = os.path.join(out_dir, "field.npz")
    if os.path.exists(fp):
        fd = load_field(fp)
        V, F = np.asarray(fd.V, np.float64), np.asarray(fd.F, np.int64)
        c = V[F].mean(axis=1)
        n = face_normals(V, F)
        d1 = np.asarray(fd.face_dirs, np.float64)
        d2 = np.cross(n, d1)
        e = np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1).mean()
        pick = np.arange(len(F))
        if len(F) > max_glyphs:
            pick = np.random.default_rng(0).choice(len(F), max_glyphs, replace=False)
        h = 0.35 * e
        lift = c + 0.02 * e * n  # off the surface, so the hatching is not hidden by it
        segs = np.concatenate([lift[pick] - h * d1[pick], lift[pick] + h * d1[pick],
                               lift[pick] - h * d2[pick], lift[pick] + h * d2[pick]], axis=1)
        sv = np.asarray(fd.singular_vertices, np.int64)
        out["field"] = {"segments": np.round(segs.reshape(-1, 3), 6).tolist(), "edge": float(e),
                        "singularities": [{"p": V[i].round(6).tolist(), "index": float(k)}
                                          for i, k in zip(sv, fd.singular_indices)]}
        out["mesh"] = {"V": np.round(V, 6).tolist(), "F": F.tolist()}
    if "mesh" not in out and surface is not None:
        out["mesh"] = {"V": np.round(np.asarray(surface[0], np.float64), 6).tolist(),
                       "F": np.asarray(surface[1], np.int64).tolist()}
    for name in ("quads.obj", "quads_broken.obj"):
        qp = os.path.join(out_dir, name)
        if os.path.exists(qp):
            Vq, Q = read_polygon_obj(qp)
            Q = [list(map(int, f)) for f in Q]
            sj = face_scaled_jacobian(Vq, Q)
            out["quads"] = {"file": name, "V": np.round(np.asarray(Vq), 6).tolist(), "faces": Q,
                            "sj": np.round(sj, 4).tolist()}
            break
    return out


def promote(stage: str, out: str) -> list:
    """Move the files of a finished solve from ``stage`` into ``out`` and remove the previous
    result's files that the new one does not have; returns the new result's files (relative).

    The guidance images stay ``out``'s own (the strokes may have changed during the solve: its
    copies in ``stage`` are the ones it read). The previous result is what
    ``OUT/studio/result.json`` lists (the old fixed names before a first promote)."""
    new = result_files(stage)
    record = os.path.join(out, RESULT_RECORD)
    try:
        with open(record) as fh:
            old = set(json.load(fh))
    except (OSError, ValueError, TypeError):
        old = set(STALE_RESULTS)
    # the field last: a page reading the scene meanwhile sees the old field or the new one, whole
    order = sorted(new, key=lambda r: (r == "field.npz", r.count("/"), r))
    for rel in order:
        dst = os.path.join(out, rel)
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        os.replace(os.path.join(stage, rel), dst)
    for rel in sorted(old - set(new)):
        if ".." not in rel.split("/"):
            with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                os.unlink(os.path.join(out, rel))
    with atomic_write(record) as fh:
        json.dump(sorted(new), fh)
    shutil.rmtree(stage, ignore_errors=True)
    return new
