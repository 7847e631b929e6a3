"""The state of one studio: the output folder, the views, the strokes document, the running job
and the event log the page listens to.

Everything the server does goes through a :class:`Session`; it is thread safe (the HTTP server
handles each request in its own thread). Jobs run one at a time in a worker process
(:mod:`crosslift.studio.worker`); a reader thread turns the worker's queue into events.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import queue as queue_mod
import threading
import time

import numpy as np

from crosslift.core.geometry import face_normals
from crosslift.errors import InputError
from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.io.atomic import atomic_write
from crosslift.io.fieldfiles import load_field
from crosslift.io.images import read_image, save_png
from crosslift.io.polymesh import read_polygon_obj
from crosslift.studio.strokes import (
    empty_document,
    prior_image_path,
    rasterize_view,
    validate_document,
)
from crosslift.studio.worker import main as worker_main

__all__ = ["MAX_EVENTS", "JobBusy", "Session", "scene"]

MAX_EVENTS = 2000  # events kept for pages that (re)connect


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
    """

    def __init__(self, out_dir, render, solve_spec: dict, prior_spec: dict, priors: list, command: str,
                 mesh_name: str = "mesh"):
        self.out = os.path.abspath(out_dir)
        self.render = render
        self.view_names = [v.name for v in render.views]
        self.masks = {v.name: v.raster.face_id >= 0 for v in render.views}
        self.solve_spec = solve_spec
        self.prior_spec = prior_spec
        self.priors = priors
        self.command = command
        self.mesh_name = mesh_name
        self.lock = threading.RLock()
        self.cond = threading.Condition(self.lock)
        self.events: list = []
        self.next_id = 1
        self.job = None
        self.last_job: dict = {}
        self.closed = False
        self._mp = multiprocessing.get_context("spawn")  # no fork of a threaded server
        self.strokes = self._load_strokes()
        self.rasterize_all()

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

    def rasterize(self, view: str) -> None:
        img = rasterize_view(self.strokes["views"].get(view, []), self.masks[view], self._base_image(view))
        save_png(self.guidance_path(view), img)

    def rasterize_all(self) -> None:
        with self.lock:
            for v in self.view_names:
                self.rasterize(v)

    def set_strokes(self, doc) -> list:
        """Validate, store (``strokes.json``) and rasterize a new document; returns the views whose
        guidance changed."""
        with self.lock:
            new = validate_document(doc, self.view_names, [p["name"] for p in self.priors])
            changed = [v for v in self.view_names if new["views"][v] != self.strokes["views"].get(v)]
            # every image first: a document with a missing base image changes nothing
            images = {v: rasterize_view(new["views"][v], self.masks[v], self._base_image(v)) for v in changed}
            self.strokes = new
            with atomic_write(self.strokes_path) as fh:
                json.dump(new, fh)
            for v, img in images.items():
                save_png(self.guidance_path(v), img)
            return changed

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
            q = self._mp.Queue()
            proc = self._mp.Process(target=worker_main, args=(kind, spec, q), daemon=True,
                                    name=f"crosslift-studio-{kind}")
            proc.start()
            self.job = {"kind": kind, "proc": proc, "queue": q, "started": time.time(), "stage": "starting",
                        "cancelled": False, "apply_prior": apply_prior, "prior": spec.get("prior")}
            self.emit({"event": "job", "kind": kind, "state": "running", "pid": proc.pid})
            threading.Thread(target=self._read_job, args=(self.job,), daemon=True).start()
            return proc.pid

    def solve(self) -> int:
        self.rasterize_all()  # the guidance on disk is the document's, whatever happened before
        return self.start_job("solve", self.solve_spec)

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
            proc = job["proc"]
        proc.terminate()
        proc.join(5)
        if proc.is_alive():  # pragma: no cover - a worker stuck in native code
            proc.kill()
            proc.join(5)
        return True

    def _read_job(self, job) -> None:
        """Relay the worker's events until it ends, then record how it ended."""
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
                continue
            if ev.get("event") == "start":
                job["stage"] = ev.get("stage")
            self.emit(dict(ev, kind=job["kind"]))
        proc.join(5)
        with self.lock:
            if job["cancelled"]:
                state, final = "cancelled", {"message": "cancelled"}
            elif final is None:
                state, final = "failed", {"message": f"the worker stopped unexpectedly (exit code {proc.exitcode})"}
            else:
                state = "done" if final["event"] == "result" else "failed"
            if state == "done" and job["kind"] == "prior" and job["apply_prior"]:
                self._apply_prior(final["prior"], final["views"])
            self.last_job = {"kind": job["kind"], "state": state, "pid": proc.pid,
                             "seconds": time.time() - job["started"],
                             **{k: v for k, v in final.items() if k not in ("event", "kind")}}
            self.job = None
            with atomic_write(os.path.join(self.out, "studio", "last_job.json")) as fh:
                json.dump(self.last_job, fh, default=str)
            self.emit({"event": "job", **self.last_job})

    def _apply_prior(self, prior: str, views: list) -> None:
        """Start every view that got an image from the prior's guidance (one ``base`` op)."""
        doc = json.loads(json.dumps(self.strokes))
        for v in views:
            if v in doc["views"]:
                doc["views"][v].append({"mode": "base", "prior": prior})
        self.set_strokes(doc)
        self.emit({"event": "strokes", "views": views})

    def close(self) -> None:
        with self.cond:
            self.closed = True
            self.cond.notify_all()
        self.cancel()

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
                views.append({"name": v.name, "width": W, "height": H,
                              "images": {k: u for k, u in imgs.items() if u}})
            job = None
            if self.job is not None:
                job = {"kind": self.job["kind"], "state": "running", "pid": self.job["proc"].pid,
                       "stage": self.job["stage"], "seconds": time.time() - self.job["started"]}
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
                    "command": self.command, "last_event": self.next_id - 1}


def scene(out_dir, max_glyphs: int = 20000) -> dict:
    """What the 3D viewer draws, from the files of the last solve: the quads (vertices, faces,
    per-face SJ), the cross field as short crossing segments at face centroids and the
    singular vertices with their indices. Plain lists, for JSON."""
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
        out["field"] = {"segments": np.round(segs.reshape(-1, 3), 6).tolist(),
                        "singularities": [{"p": V[i].round(6).tolist(), "index": float(k)}
                                          for i, k in zip(sv, fd.singular_indices)]}
        out["mesh"] = {"V": np.round(V, 6).tolist(), "F": F.tolist()}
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
