"""The studio's jobs, each run in its own worker process so the page stays responsive and a
job can be cancelled by terminating the process.

A job is ``main(kind, spec, queue)``: ``kind`` is ``"solve"`` (field and quads from the drawn
guidance, every file of ``crosslift run``) or ``"prior"`` (a prior's guidance images as a
starting point for the drawing); ``spec`` a dict of plain values; ``queue`` a
:class:`multiprocessing.Queue` that receives the stage events of :class:`crosslift.progress.Progress`
as dicts and, last, one ``{"event": "result", ...}`` or ``{"event": "error", "message": ...}``.
"""

from __future__ import annotations

import os
import sys
import traceback

from crosslift.config import write_toml
from crosslift.core.geometry import face_normals
from crosslift.errors import CrossLiftError
from crosslift.io.images import save_png
from crosslift.mesh.load import load_mesh
from crosslift.outputs import write_renders
from crosslift.pipeline import (
    FieldOptions,
    geometric_field,
    render_stage,
    reuse_renders,
)
from crosslift.pipeline import run as run_pipeline
from crosslift.priors import get_prior
from crosslift.priors.base import GEOMETRIC, prior_option_names
from crosslift.progress import Progress
from crosslift.studio.hatching import hatching_image
from crosslift.studio.strokes import prior_image_path
from crosslift.views.cache import save_rasters
from crosslift.views.cameras import save_cameras

__all__ = ["STALE_RESULTS", "QueueProgress", "main", "prepare_views", "prior_job", "solve_job"]

# files of a previous solve that must not be shown next to a new one
STALE_RESULTS = ("field.npz", "quads.obj", "quads_broken.obj", "metrics.json")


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


def solve_job(spec: dict, progress) -> dict:
    """Field and quads from ``OUT/views`` (the images prior); returns the result summary."""
    out = spec["out"]
    for name in STALE_RESULTS:
        p = os.path.join(out, name)
        if os.path.exists(p):
            os.unlink(p)
    prior = spec["run"].get("prior")
    # an option the prior does not take is never saved
    known = prior_option_names(prior) if isinstance(prior, str) else None
    write_toml(os.path.join(out, "config.toml"), spec["config"], known_items=known)
    try:
        res = run_pipeline(spec["mesh"], out_dir=out, progress=progress, quad=spec["quad"],
                           quad_options=spec["quad_options"], config=spec["config"], **spec["run"])
        error = None
    except CrossLiftError as exc:
        res = getattr(exc, "result", None)
        if res is None:
            raise
        error = str(exc)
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
    except CrossLiftError as exc:
        queue.put({"event": "error", "kind": kind, "message": str(exc)})
    except Exception as exc:  # noqa: BLE001 - reported on the page; the traceback goes to stderr
        traceback.print_exc(file=sys.stderr)
        queue.put({"event": "error", "kind": kind, "message": f"internal error: {type(exc).__name__}: {exc}"})
