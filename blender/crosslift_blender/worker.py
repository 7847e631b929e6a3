"""The background half of the Blender add-on: ``python worker.py JOB_DIR``.

Runs in its own interpreter (Blender's Python, or any Python with CrossLift's dependencies), so
Blender stays responsive and a cancel is a plain process kill. Never imports bpy.

Input, written by :mod:`job`: ``JOB_DIR/job.json`` (options) and ``JOB_DIR/input.npz`` with

* ``V`` (n, 3) float64 world-space vertices, ``F`` (m, 3) int64 triangles,
* ``material`` (m,) int64 material slot of each triangle,
* ``features`` (k, 2) int64 vertex pairs of edges marked sharp or as seams (optional),
* ``uv`` (m, 3, 2) float64 and ``texture`` (h, w, 3) uint8, row 0 at the top (optional),
* ``stroke_points`` (p, 3) float64 and ``stroke_sizes`` (s,) int64: world-space strokes (optional).

Output: one JSON object per line on stdout (``{"event": "progress", "percent", "stage"}``, then
``{"event": "done", ...}`` or ``{"event": "error", "message", "code"}``) and ``JOB_DIR/result.npz``
(``Vq`` (q, 3) world-space quad vertices, ``Q`` (f, 4) int64, ``material`` (f,) int64), written
atomically. The exit code is the CLI's (2 bad input, 3 missing extra or key, 4 no result, 5 time).
"""

from __future__ import annotations

import json
import os
import sys

# relative stage costs for the progress bar (measured on 5k-quad jobs: the seamless map dominates)
STAGE_WEIGHTS = {
    "load mesh": 2, "render": 6, "guidance": 12, "directions": 4, "back-projection": 4,
    "per-view solves": 8, "multi-view solve": 4, "field": 6, "parameterization": 40,
    "quad extraction": 16, "metrics": 2,
}
GEOMETRIC_STAGES = ("load mesh", "field", "parameterization", "quad extraction", "metrics")
IMAGE_STAGES = ("load mesh", "render", "guidance", "directions", "back-projection", "per-view solves",
                "multi-view solve", "parameterization", "quad extraction", "metrics")

CURVATURE_STROKE_STAGES = ("load mesh", "render", "guidance", "directions", "back-projection", "field",
                           "parameterization", "quad extraction", "metrics")


def emit(**obj):
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def _stage_key(name: str) -> str:
    if name.endswith(" field"):
        return "field"
    if name.startswith("guidance"):
        return "guidance"
    return name


def make_progress(stages):
    """A :class:`crosslift.progress.Progress` that reports percentages as JSON lines."""
    from crosslift.progress import Progress

    total = float(sum(STAGE_WEIGHTS[s] for s in stages))

    class JsonProgress(Progress):
        done = 0.0

        def _emit(self, **obj):
            ev = obj.get("event")
            if ev == "start":
                emit(event="progress", percent=round(100 * self.done / total, 1), stage=obj["stage"])
            elif ev == "done":
                JsonProgress.done += STAGE_WEIGHTS.get(_stage_key(obj["stage"]), 0)
                emit(event="progress", percent=round(min(100.0, 100 * self.done / total), 1),
                     stage=obj["stage"], seconds=obj.get("seconds"))
            else:
                emit(event="message", message=obj.get("message", ""))

    return JsonProgress()


def _base_prior(job: dict, data: dict):
    """The prior object (or geometric prior name) of the job."""
    from crosslift.errors import InputError
    from crosslift.priors import get_prior

    name = job["prior"]
    if name in ("geometry", "smooth", "curvature"):
        return name
    if name == "images":
        if not job.get("images_dir"):
            raise InputError("the IMAGES prior needs a folder of VIEW_guidance.png files; set 'Images folder'")
        return get_prior("images", directory=job["images_dir"], allow_missing=True)
    if name == "texture":
        if "texture" not in data or "uv" not in data:
            raise InputError("the TEXTURE prior needs a UV map and an Image Texture node in the object's "
                             "material; add them or choose another prior")
        return get_prior("texture")
    return get_prior(name)


def curvature_with_strokes(mesh, opts, prior, progress):
    """CURVATURE with strokes: one power-field solve with the curvature constraints and the
    strokes' back-projected pixels as soft constraints (as the single-solve variant of
    ``crosslift.field.multi_view`` does for image pixels), so the field follows the strokes near
    them and the curvature elsewhere; the pure stroke guidance would be smooth away from them.
    Returns the (m,) complex unit power field."""
    import numpy as np

    from crosslift.core.topology import edge_indices
    from crosslift.field.constraints import curvature_constraints, edge_constraints, sharp_edges
    from crosslift.field.power_field import PowerFieldSolver
    from crosslift.pipeline import backproject_stage, directions_stage, guidance_stage, render_stage
    from crosslift.quad.size import target_edge_length

    solver = PowerFieldSolver(mesh.V, mesh.F, opts.n)
    with progress.stage("render"):
        render = render_stage(mesh, opts)
    with progress.stage("guidance (strokes)"):
        guidance = guidance_stage(prior, render)
    with progress.stage("directions"):
        dirs = directions_stage(guidance, render, opts)
    with progress.stage("back-projection"):
        bps = backproject_stage(mesh, render, guidance, dirs, (solver.bx, solver.by, solver.normals))
    with progress.stage("curvature and strokes field"):
        length = opts.curvature_smoothing * target_edge_length(mesh.V, mesh.F) if opts.curvature_smoothing > 0 else None
        c = curvature_constraints(mesh.V, mesh.F, opts.n, length=length)
        faces = np.concatenate([c.faces] + [bp.faces for bp in bps])
        values = np.concatenate([c.values] + [bp.tangent ** opts.n for bp in bps])
        weights = np.concatenate([c.weights] + [bp.weights for bp in bps])
        edges = [np.zeros(0, np.int64)]
        if opts.sharp_edges:  # 0: off, as the panel's Sharp Angle 0 means
            edges.append(sharp_edges(mesh.V, mesh.F, opts.sharp_edges, solver.topo))
        if opts.feature_edges is not None:
            edges.append(edge_indices(solver.topo, opts.feature_edges))
        hf, hv, _ = edge_constraints(mesh.V, mesh.F, np.concatenate(edges), opts.n, solver.topo)
        res = solver.solve(faces, values, weights, lambda_s=opts.lambda_s, lambda_c=opts.lambda_c,
                           hard_faces=hf if len(hf) else None, hard_values=hv if len(hf) else None)
    return res.field


def load_input(job_dir: str):
    import numpy as np

    with np.load(os.path.join(job_dir, "input.npz")) as z:
        data = {k: z[k] for k in z.files}
    with open(os.path.join(job_dir, "job.json")) as fh:
        job = json.load(fh)
    return job, data


def run_job(job_dir: str) -> dict:
    """Run one job; returns the summary of the ``done`` event."""
    import numpy as np

    from crosslift.errors import InputError, SolveError
    from crosslift.evaluate.quality import quad_metrics
    from crosslift.io.atomic import atomic_write
    from crosslift.mesh.load import from_arrays
    from crosslift.pipeline import FieldOptions, compute_field
    from crosslift.quad.extract import extract_quads
    from crosslift.quad.seamless import parameterize

    job, data = load_input(job_dir)
    strokes = []
    if "stroke_sizes" in data and len(data["stroke_sizes"]):
        strokes = np.split(data["stroke_points"], np.cumsum(data["stroke_sizes"])[:-1])
    base = _base_prior(job, data)
    use_strokes = bool(strokes)
    stages = GEOMETRIC_STAGES
    if use_strokes and base == "curvature":
        stages = CURVATURE_STROKE_STAGES
    elif use_strokes or not isinstance(base, str):
        stages = IMAGE_STAGES
    progress = make_progress(stages)
    V, F = data["V"], data["F"]
    if len(F) == 0:
        raise InputError("the mesh has no faces; CrossLift remeshes surfaces")
    with progress.stage("load mesh"):
        kw = {}
        if "texture" in data and "uv" in data:
            kw = dict(uv=data["uv"], texture=data["texture"])
        mesh = from_arrays(V, F, **kw)
    features = None
    if "features" in data and len(data["features"]):
        # marked edges come in the input's vertex numbering; repair may have renumbered
        inv = np.full(len(V), -1, np.int64)
        inv[mesh.vertex_map] = np.arange(mesh.n_vertices)
        f = inv[np.asarray(data["features"], np.int64)]
        features = f[(f >= 0).all(1)]
    opts = FieldOptions(resolution=int(job.get("resolution", 512)), up="z",
                        # the panel's Sharp Angle 0 is "off", as --sharp-edges 0
                        sharp_edges=float(job.get("sharp_angle") or 0.0), feature_edges=features,
                        seed=int(job.get("seed", 0)))
    prior = base
    if use_strokes:
        from crosslift.priors.strokes import StrokesPrior, snap_strokes

        pieces = snap_strokes(mesh.V, mesh.F, strokes, float(job.get("stroke_distance", 0.05)) * mesh.diagonal)
        if not pieces:
            raise InputError("no stroke lies near the object's surface; draw the strokes on it (annotation "
                             "placement 'Surface') or turn off 'Use strokes'")
        prior = StrokesPrior(pieces, base=None if isinstance(base, str) else base)
    held = None  # the edges the field follows, held as quad edges by the map
    if use_strokes and base == "curvature":
        power = curvature_with_strokes(mesh, opts, prior, progress)
    else:
        fr = compute_field(mesh, prior, opts, progress=progress)
        power, held = fr.power, fr.feature_edges
    from crosslift.field.singularities import vertex_indices

    idx = vertex_indices(mesh.V, mesh.F, power, opts.n)
    qopts = dict(target_quads=int(job["quads"]), time_limit=float(job.get("time_limit", 600)))
    # quad_stages' steps, with a check before the metrics: an empty extraction (e.g. a field with
    # index +1 singularities, as a texture of meridians on a UV sphere gives) must read as such
    with progress.stage("parameterization"):
        param = parameterize(mesh.V, mesh.F, power, feature_edges=held, **qopts)
    with progress.stage("quad extraction"):
        q = extract_quads(param)
    Q = np.asarray(q.Q)
    if Q.ndim != 2 or Q.shape[1] != 4 or len(Q) == 0:
        raise SolveError("the quad extraction gave no quads from this field (its map folds over); try another "
                         "quad count or prior")
    with progress.stage("metrics"):
        met = quad_metrics(q.Vq, Q, mesh.V, mesh.F)
    # each quad takes the material of the input triangle under its centre
    import igl

    centres = np.asarray(q.Vq)[Q].mean(1)
    _, tri, _ = igl.point_mesh_squared_distance(centres, mesh.V, mesh.F)
    mat = np.asarray(data.get("material", np.zeros(len(F), np.int64)), np.int64)
    material = mat[mesh.face_map[np.asarray(tri, np.int64)]]
    with atomic_write(os.path.join(job_dir, "result.npz"), "wb") as fh:
        np.savez(fh, Vq=np.asarray(q.Vq, np.float64), Q=Q.astype(np.int64), material=material)
    summary = dict(quads=int(len(Q)), sj_mean=float(met.sj_mean), iv_pct=float(met.iv_pct),
                   pure_quad=bool(met.is_pure_quad), singularities=int((idx != 0).sum()),
                   strokes=len(strokes), feature_edges=0 if features is None else int(len(features)))
    return summary


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        emit(event="error", message="usage: worker.py JOB_DIR", code=2)
        return 2
    try:
        from crosslift.errors import CrossLiftError
    except ImportError as exc:
        emit(event="error", code=3, message=f"CrossLift's Python packages are missing ({exc}); reinstall the "
                                              "extension so that Blender installs its wheels")
        return 3
    try:
        summary = run_job(argv[0])
    except CrossLiftError as exc:
        emit(event="error", message=str(exc).splitlines()[0] if str(exc) else type(exc).__name__,
             code=exc.exit_code)
        return exc.exit_code
    except MemoryError:
        emit(event="error", code=4, message="out of memory; ask for fewer quads or a lower resolution")
        return 4
    except Exception as exc:  # noqa: BLE001 - the one place that turns bugs into one line
        import traceback

        traceback.print_exc()  # to the job's stderr file, for bug reports
        emit(event="error", code=70, message=f"internal error: {type(exc).__name__}: {exc}".splitlines()[0])
        return 70
    emit(event="done", **summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
