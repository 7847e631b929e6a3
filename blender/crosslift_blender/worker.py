"""The background half of the Blender add-on: ``python worker.py JOB_DIR``.

Runs in its own interpreter (Blender's Python, or any Python with CrossLift's dependencies), so
Blender stays responsive and a cancel is a plain process kill. Never imports bpy.

Input, written by :mod:`job`: ``JOB_DIR/job.json`` (the panel's options) and ``JOB_DIR/input.npz``
with

* ``V`` (n, 3) float64 vertices in the object's frame (world space with the object's rotation and
  location taken out: the world's shape, the object's axes, so Symmetry X is the object's X),
  ``F`` (m, 3) int64 triangles,
* ``material`` (m,) int64 material slot of each triangle,
* ``features`` (k, 2) int64 vertex pairs of edges marked sharp or as seams (optional),
* ``uv`` (m, 3, 2) float64 UVs of the active UV map (optional), ``texture`` (h, w, 3) uint8, row
  0 at the top (TEXTURE prior),
* ``vertex_colors`` (n, 3) float64 of the active colour attribute (optional),
* ``density_colors`` (n, 3) float64: the colour attribute painting the quad density (optional),
* ``stroke_points`` (p, 3) float64 and ``stroke_sizes`` (s,) int64: strokes in the same frame.

Output: one JSON object per line on stdout (``{"event": "progress", "percent", "stage"}``, then
``{"event": "done", ...}`` or ``{"event": "error", "message", "code"}``) and ``JOB_DIR/result.npz``
(``Vq`` (q, 3) quad vertices in the same frame, ``Q`` (f, 4) int64, ``material`` (f,) int64 and,
when the input has them, ``corner_uv`` (f, 4, 2) and ``vertex_colors`` (q, 3)), written
atomically. The exit code is the CLI's (2 bad input, 3 missing extra or key, 4 no result, 5 time).
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time

_EMIT_LOCK = threading.Lock()

# relative stage costs for the progress bar (measured on 5k-quad jobs: the seamless map dominates)
STAGE_WEIGHTS = {
    "load mesh": 2, "render": 6, "guidance": 12, "directions": 4, "back-projection": 4,
    "per-view solves": 8, "multi-view solve": 4, "field": 6, "mirror plane": 1, "parameterization": 40,
    "quad extraction": 16, "metrics": 2,
}
GEOMETRIC_STAGES = ("load mesh", "field", "mirror plane", "parameterization", "quad extraction", "metrics")
IMAGE_STAGES = ("load mesh", "render", "guidance", "directions", "back-projection", "per-view solves",
                "multi-view solve", "mirror plane", "parameterization", "quad extraction", "metrics")

CURVATURE_STROKE_STAGES = ("load mesh", "render", "guidance", "directions", "back-projection", "field",
                           "mirror plane", "parameterization", "quad extraction", "metrics")
# a stage that runs for this many seconds has filled half of its share of the bar: the bar moves
# through a long stage (the parameterization) without knowing its length
CREEP_SECONDS = 10.0

# the command line's words in the library's messages, and what the panel calls them
PANEL_WORDS = (
    ("the field is kept; raise --time-limit or use a coarser --scale",
     "raise Time Limit in the panel or ask for fewer Quads"),
    ("try a finer --scale or a larger --quads", "ask for more Quads"), ("a larger --quads", "more Quads"),
    ("--time-limit", "Time Limit"), ("a coarser --scale", "fewer Quads"), ("a finer --scale", "more Quads"),
    ("--scale", "Quads"), ("--quads", "Quads"), ("--symmetry-tolerance", "the symmetry tolerance"),
    ("--symmetry", "Symmetry"), ("--sharp-edges", "Sharp Features"), ("--density FILE", "a Density attribute"),
    ("--density", "Density"), ("--adaptive", "Adaptive"), ("--resolution", "Resolution"),
    ("--keep-small-components", "the command line's --keep-small-components"),
)


def panel_message(text: str) -> str:
    """One line of a library message in the panel's words (its flags named as the panel's fields)."""
    line = str(text).splitlines()[0] if str(text) else ""
    for flag, words in PANEL_WORDS:
        line = line.replace(flag, words)
    return line


def emit(**obj):
    with _EMIT_LOCK:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()


def _stage_key(name: str) -> str:
    if name.endswith(" field"):
        return "field"
    if name.startswith("guidance"):
        return "guidance"
    if name == "parameterization and extraction":
        return "parameterization"
    return name


class StageBar:
    """The bar's position: the shares of the stages before the running one, and a part of its own
    share that grows with its time (never past it). Stages run again (the quad count's reruns) or
    not in the list keep the bar where it is; it never moves back."""

    def __init__(self, stages):
        self.stages = list(stages)
        self.total = float(sum(STAGE_WEIGHTS[s] for s in stages))
        self.percent = 0.0
        self.key = None
        self.t0 = 0.0
        self.runs: dict = {}

    def _base(self, key):
        i = self.stages.index(key)
        return sum(STAGE_WEIGHTS[s] for s in self.stages[:i])

    def start(self, name):
        key = _stage_key(name)
        if key in self.stages:
            self.key, self.t0 = key, time.monotonic()
            self.runs[key] = self.runs.get(key, 0) + 1
            self.percent = max(self.percent, 100.0 * self._base(key) / self.total)
        tries = self.runs.get(key, 1) if key == "parameterization" else 1
        return name if tries < 2 else f"{name} (try {tries})"

    def done(self, name):
        key = _stage_key(name)
        if key in self.stages and key == self.key:
            self.key = None
            if key != "parameterization":  # more tries of the map may follow; the extraction moves it on
                self.percent = max(self.percent, 100.0 * (self._base(key) + STAGE_WEIGHTS[key]) / self.total)

    def tick(self):
        """The running stage's part of its share; None when no stage runs."""
        if self.key is None:
            return None
        t = time.monotonic() - self.t0
        part = STAGE_WEIGHTS[self.key] * t / (t + CREEP_SECONDS)
        self.percent = max(self.percent, 100.0 * (self._base(self.key) + part) / self.total)
        return self.percent


def make_progress(stages, interval: float = 0.5):
    """A :class:`crosslift.progress.Progress` that reports percentages as JSON lines, and a
    thread that moves the bar every ``interval`` seconds while a stage runs."""
    from crosslift.progress import Progress

    bar = StageBar(stages)
    label = {"stage": "starting"}

    class JsonProgress(Progress):
        def _emit(self, **obj):
            ev = obj.get("event")
            if ev == "start":
                label["stage"] = bar.start(obj["stage"])
                emit(event="progress", percent=round(bar.percent, 1), stage=label["stage"])
            elif ev == "done":
                bar.done(obj["stage"])
                emit(event="progress", percent=round(min(100.0, bar.percent), 1), stage=obj["stage"],
                     seconds=obj.get("seconds"))
            else:
                emit(event="message", message=panel_message(obj.get("message", "")))

    def ticker():
        while True:
            time.sleep(interval)
            p = bar.tick()
            if p is not None:
                emit(event="progress", percent=round(min(99.9, p), 1), stage=label["stage"])

    threading.Thread(target=ticker, daemon=True).start()
    progress = JsonProgress()
    progress.bar = bar
    return progress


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
    Returns the (m,) complex unit power field and the (k, 2) vertex pairs the quads hold (the
    sharp and marked edges, as ``compute_field`` gives them)."""
    import numpy as np

    from crosslift.field.constraints import curvature_constraints
    from crosslift.field.power_field import PowerFieldSolver
    from crosslift.pipeline import backproject_stage, directions_stage, guidance_stage, hard_constraints, render_stage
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
        # the same sharp chains (automatic, an angle or none) and marked edges as compute_field
        hf, hv, held = hard_constraints(mesh, opts, solver, {}, progress)
        res = solver.solve(faces, values, weights, lambda_s=opts.lambda_s, lambda_c=opts.lambda_c,
                           hard_faces=hf, hard_values=hv)
    return res.field, solver.topo.edges[held] if len(held) else None


def load_input(job_dir: str):
    import numpy as np

    with np.load(os.path.join(job_dir, "input.npz")) as z:
        data = {k: z[k] for k in z.files}
    with open(os.path.join(job_dir, "job.json")) as fh:
        job = json.load(fh)
    return job, data


def sharp_option(job: dict):
    """FieldOptions.sharp_edges of the panel's Sharp Features: AUTO (None: the command line's
    default, the long steady chains), OFF (0) or ANGLE (the angle in degrees)."""
    mode = str(job.get("sharp_mode", "AUTO")).upper()
    if mode == "OFF":
        return 0.0
    if mode == "ANGLE":
        return float(job.get("sharp_angle", 35.0))
    return None


def build_mesh(data: dict, progress):
    """The repaired :class:`Mesh` with its UVs, colours and materials, and the marked edges in
    its vertex numbering (None when there are none)."""
    import numpy as np

    from crosslift.errors import InputError
    from crosslift.mesh.load import from_arrays

    V, F = data["V"], data["F"]
    if len(F) == 0:
        raise InputError("the mesh has no faces; CrossLift remeshes surfaces")
    kw = {"face_material": np.asarray(data.get("material", np.zeros(len(F))), np.int64)}
    for key in ("uv", "texture", "vertex_colors"):
        if key in data:
            kw[key] = np.asarray(data[key])
    with progress.stage("load mesh"):
        mesh = from_arrays(V, F, **kw)
    features = None
    if "features" in data and len(data["features"]):
        # marked edges come in the input's vertex numbering; repair may have renumbered
        inv = np.full(len(V), -1, np.int64)
        inv[mesh.vertex_map] = np.arange(mesh.n_vertices)
        f = inv[np.asarray(data["features"], np.int64)]
        features = f[(f >= 0).all(1)]
    return mesh, features


def quad_options(job: dict, data: dict):
    """The panel's quad options as the command line's :class:`QuadOptions`."""
    from crosslift.pipeline import QuadOptions
    from crosslift.quad.density import colors_to_density

    symmetry = str(job.get("symmetry", "NONE")).lower()
    density = None
    if "density_colors" in data:
        # per input vertex: mapped through the repair's vertex map by the quad stage
        density = colors_to_density(data["density_colors"])
    return QuadOptions(quads=int(job["quads"]), time_limit=float(job.get("time_limit", 600)),
                       adaptive=float(job.get("adaptive", 0.0)), density=density,
                       symmetry=None if symmetry in ("none", "") else symmetry)


def field_stage(job: dict, data: dict, mesh, features, progress):
    """The field of the job's prior (and strokes): ``(FieldResult-like, stroke count)``."""
    import types

    import numpy as np

    from crosslift.errors import InputError
    from crosslift.pipeline import FieldOptions, compute_field

    base = _base_prior(job, data)
    strokes = []
    if "stroke_sizes" in data and len(data["stroke_sizes"]):
        strokes = np.split(data["stroke_points"], np.cumsum(data["stroke_sizes"])[:-1])
    # the region cost counted in the quads asked for, as `crosslift run --quads` does
    # (crosslift.pipeline.job.field_for_count)
    opts = FieldOptions(resolution=int(job.get("resolution", 512)), up="z", sharp_edges=sharp_option(job),
                        feature_edges=features, seed=int(job.get("seed", 0)),
                        geometry_region_quads=int(job["quads"]) if job.get("quads") else None)
    prior = base
    if strokes:
        from crosslift.priors.strokes import StrokesPrior, snap_strokes

        pieces = snap_strokes(mesh.V, mesh.F, strokes, float(job.get("stroke_distance", 0.05)) * mesh.diagonal)
        if not pieces:
            raise InputError("no stroke lies near the object's surface; draw the strokes on it (annotation "
                             "placement 'Surface') or turn off 'Strokes as Guidance'")
        prior = StrokesPrior(pieces, base=None if isinstance(base, str) else base)
    if strokes and base == "curvature":
        power, held = curvature_with_strokes(mesh, opts, prior, progress)
        return types.SimpleNamespace(power=power, feature_edges=held, singular_vertices=None), len(strokes)
    return compute_field(mesh, prior, opts, progress=progress), len(strokes)


def job_stages(job: dict, data: dict):
    """The stages the bar is divided into."""
    strokes = "stroke_sizes" in data and len(data["stroke_sizes"]) > 0
    if strokes and job["prior"] == "curvature":
        return CURVATURE_STROKE_STAGES
    if strokes or job["prior"] not in ("geometry", "smooth", "curvature"):
        return IMAGE_STAGES
    return GEOMETRIC_STAGES


def run_job(job_dir: str) -> dict:
    """Run one job as ``crosslift run`` does (the field of the prior, then ``quad_stages``);
    returns the summary of the ``done`` event."""
    import numpy as np

    from crosslift.errors import SolveError
    from crosslift.io.atomic import atomic_write
    from crosslift.pipeline import check_quad_size, quad_stages

    job, data = load_input(job_dir)
    progress = make_progress(job_stages(job, data))
    mesh, features = build_mesh(data, progress)
    qopts = quad_options(job, data)
    check_quad_size(mesh, qopts)
    fr, n_strokes = field_stage(job, data, mesh, features, progress)
    _, q, met = quad_stages(mesh, fr, progress, qopts)
    Q = np.asarray(q.Q)
    if Q.ndim != 2 or Q.shape[1] != 4 or len(Q) == 0:
        raise SolveError("the quad extraction gave no quads from this field (its map folds over); try another "
                         "quad count or prior")
    out = dict(Vq=np.asarray(q.Vq, np.float64), Q=Q.astype(np.int64), **result_attributes(q, len(Q)))
    with atomic_write(os.path.join(job_dir, "result.npz"), "wb") as fh:
        np.savez(fh, **out)
    return dict(quads=int(len(Q)), sj_mean=float(met.sj_mean), iv_pct=float(met.iv_pct),
                pure_quad=bool(met.is_pure_quad), manifold=bool(met.is_manifold),
                irregular=int(met.irregular), nonmanifold_edges=int(met.nonmanifold_edges),
                strokes=n_strokes, feature_edges=0 if features is None else int(len(features)),
                symmetry=q.diagnostics.get("symmetry"))


def result_attributes(q, n_quads: int) -> dict:
    """The quads' material slots, corner UVs and vertex colours (``crosslift.quad.attributes``)."""
    import numpy as np

    att = getattr(q, "attributes", None)
    out = {"material": np.zeros(n_quads, np.int64)}
    if att is None:
        return out
    if att.quad_material is not None:
        out["material"] = np.maximum(np.asarray(att.quad_material, np.int64), 0)
    if att.corner_uv is not None:
        out["corner_uv"] = np.asarray(att.corner_uv, np.float64)
    if att.vertex_colors is not None:
        out["vertex_colors"] = np.asarray(att.vertex_colors, np.float64)
    return out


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
        emit(event="error", message=panel_message(exc) or type(exc).__name__, code=exc.exit_code)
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
