"""The whole job, :func:`run`: load, field, quads, files and report, as numbered steps."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass

from crosslift.background import Ahead, children_stopped
from crosslift.errors import CrossLiftError
from crosslift.io.jsonio import write_json
from crosslift.io.polymesh import check_output_format
from crosslift.mesh.load import load_mesh
from crosslift.mesh.symmetry import MirrorPlane
from crosslift.mesh.types import Mesh
from crosslift.outputs import (
    quads_ok,
    write_field_outputs,
    write_field_pictures,
    write_quad_outputs,
    write_quad_pictures,
    write_renders,
)
from crosslift.pipeline.field import compute_field
from crosslift.pipeline.guided import reuse_renders
from crosslift.pipeline.mapping import working_mesh_ahead
from crosslift.pipeline.options import FieldOptions, QuadOptions
from crosslift.pipeline.quads import check_quad_size, quad_stages
from crosslift.pipeline.quads import quad_options as quad_options_of
from crosslift.pipeline.results import Result
from crosslift.pipeline.symmetry import resolve_plane, symmetrize_field
from crosslift.priors import get_prior
from crosslift.priors.base import GEOMETRIC
from crosslift.progress import Progress
from crosslift.views.cache import render_key, save_rasters
from crosslift.views.raycast import Raycaster
from crosslift.viz.report import write_report

__all__ = ["run", "run_stages", "split_options", "RunJob", "load_stage", "write_field_files"]


def run(mesh_or_path, prior="geometry", out_dir=None, progress: Progress | None = None,
        quad: bool = True, quad_options: QuadOptions | dict | None = None, prior_options: dict | None = None,
        report: bool = True, texture: str | None = None, config: dict | None = None,
        picture_resolution: int = 768, quad_format: str = "obj", field_options: FieldOptions | None = None,
        stages: dict | None = None, notify=None, late_pictures: bool = False, pictures: bool = True,
        **options) -> Result:
    """The whole job: mesh -> cross field -> quad mesh -> metrics, and every file when ``out_dir``.

    Parameters
    ----------
    mesh_or_path : Mesh or path
    prior : str or Prior
        ``geometry`` (the default: needs nothing but the mesh), ``smooth``, ``curvature``,
        ``wireframe``, ``images``, ``texture``, ``flux``, ...
    out_dir : str, optional
        Write cameras and renders, guidance images, kept directions, per-view fields, field.npz
        and the exchange formats, quads.obj, metrics.json, diagnostics.json and report.html.
        Renders of a previous run into the same folder are reused when still valid.
    quad : bool
        Also parameterize and extract quads.
    quad_options : QuadOptions or dict
        The quad stage's options (:class:`crosslift.pipeline.options.QuadOptions`: ``scale`` or
        ``quads``, ``time_limit``, ``adaptive``, ``density``, ``count_reruns``, ``symmetry``, ...).
    prior_options : dict
        Passed to the prior's constructor (e.g. ``reference=``, ``directory=``).
    report : bool
        Write report.html (with ``out_dir``).
    config : dict
        The parameters to record in the report.
    picture_resolution : int
        Pixels per view of field.png and the quad pictures (their renders are most of a small
        mesh's time).
    pictures : bool
        Write the pictures (field.png, the per-view and coverage pictures, quads*.png); without
        them the meshes, field files, metrics and report are still written, and the report says
        the pictures were skipped.
    quad_format : str
        Format of the quad mesh in ``out_dir``: ``obj`` (``quads.obj``, the default), ``ply``,
        ``off``, or ``glb`` / ``gltf`` (triangles, with a note in the status: glTF has no quads).
    field_options : FieldOptions
        The field stages' options.
    stages : dict, optional
        What the stages start from: a ``memo`` (:class:`crosslift.pipeline.guided.FieldMemo`)
        that a re-solve with other guidance reuses, ``enclosed`` faces, ``first_h`` (the count
        calibration's first edge length) and ``working_cache`` (a dict that keeps the working
        mesh for the next run) and ``map_memo`` (a :class:`crosslift.quad.memo.MapMemo`: the
        seamless map's matrix pieces for the next map with the same singularities and cut),
        all of :class:`crosslift.pipeline.mapping.MapInputs`; it receives the stages' results.
    notify : callable, optional
        ``notify(what, result)`` with ``"field"`` once the field is solved (before its files)
        and ``"quads"`` once the quad mesh and metrics are written (before the pictures).
    late_pictures : bool
        Make every picture (field, per-view, coverage, quads) after the quad mesh is written,
        so that the quads are there sooner (the studio).
    **options
        Any field or quad option by name (``resolution=512``, ``quads=2000``); they replace
        those of ``field_options`` and ``quad_options``.

    Returns
    -------
    Result

    Raises
    ------
    CrossLiftError
        After writing what the stages before the failing one produced (and the report).
    TypeError
        An option name that is neither a field nor a quad option.

    Examples
    --------
    >>> import crosslift
    >>> res = crosslift.run("mesh.obj", quads=2000)          # doctest: +SKIP
    >>> res.metrics["sj_mean"], res.quads.Q.shape             # doctest: +SKIP
    """
    progress = progress or Progress(quiet=True)
    t0 = time.perf_counter()
    # 1. the options, all checked before anything runs
    fopts, qopts = split_options(field_options, quad_options, options)
    quads_name = "quads." + str(quad_format).lower().lstrip(".")
    check_output_format(quads_name, "the quad mesh (quad_format)")
    # 2. the prior (a geometric one is computed from the mesh alone)
    if isinstance(prior, str) and prior not in GEOMETRIC:
        prior = get_prior(prior, **(prior_options or {}))
    # 3. the mesh, validated and repaired
    mesh = load_stage(mesh_or_path, texture, progress)
    # 4. the quad size and the mirror plane, refused before the costly stages when unusable
    if quad:
        check_quad_size(mesh, qopts)
    plane = resolve_plane(mesh, qopts.symmetry, qopts.symmetry_tolerance, progress)
    # 5. the working mesh of a large input, simplified in a second process during the field
    ahead = (working_mesh_ahead(mesh, qopts, mirrored=plane is not None,
                                cache=(stages or {}).get("working_cache")) if quad else None)
    job = RunJob(prior, fopts, qopts, plane, ahead, out_dir, picture_resolution, quads_name, notify,
                 late_pictures and pictures, pictures)
    try:
        with children_stopped():  # the field writer too, wherever an interrupt finds it
            return run_stages(mesh, job, progress, quad, report, config, t0, stages)
    finally:
        if ahead is not None:
            ahead.cancel()


def split_options(field_options: FieldOptions | None, quad_options, options: dict):
    """``(FieldOptions, QuadOptions)`` from the objects and the options by name (checked).

    Raises
    ------
    TypeError
        A name that is neither a field nor a quad option.
    """
    flat_field = {k: v for k, v in options.items() if k in FieldOptions.names()}
    rest = {k: v for k, v in options.items() if k not in flat_field}
    fopts = (field_options or FieldOptions()).with_options(**flat_field).validate()
    qopts = quad_options_of(quad_options, **rest).validate()
    return field_for_count(fopts, qopts), qopts


def field_for_count(fopts: FieldOptions, qopts: QuadOptions) -> FieldOptions:
    """The field options with the geometry prior's region cost counted in the quads asked for
    (``geometry_region_quads`` = ``quads``) where a count is asked and that is not set: the
    field stage otherwise knows the default quad size only, and at a coarser count it follows
    curvature regions that only a few of the quads cover, each with its singularities (igea at
    5000 quads: 60 irregular vertices, 22 with the count; benchmarks/README.md, "Smooth scans")."""
    if qopts.quads is None or fopts.geometry_region_quads is not None:
        return fopts
    return fopts.with_options(geometry_region_quads=int(qopts.quads))


@dataclass
class RunJob:
    """What :func:`run_stages` works with after the mesh is loaded and the options checked."""

    prior: object
    field: FieldOptions
    quad: QuadOptions
    plane: MirrorPlane | None
    ahead: Ahead | None
    out_dir: str | None
    picture_resolution: int
    quads_name: str
    notify: Callable[[str, Result], None] | None = None
    late_pictures: bool = False
    pictures: bool = True

    def tell(self, what: str, result: Result) -> None:
        if self.notify is not None:
            self.notify(what, result)


def run_stages(mesh: Mesh, job: RunJob, progress: Progress, quad: bool, report: bool, config, t0: float,
               stages: dict | None = None) -> Result:
    """The stages of :func:`run` after the mesh is loaded and the options checked (``stages``:
    what they start from, see :func:`run`)."""
    stages = {} if stages is None else stages
    cache = None
    out_dir = job.out_dir
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
        if not isinstance(job.prior, str):
            cache = reuse_renders(mesh, job.field, out_dir, stages, progress)
    # 6. the field: render, guidance, directions, back-projection, per-view and multi-view
    #    solves (or a geometric prior's solve), merged with its mirror image under --symmetry
    gdir = os.path.join(out_dir, "guidance") if out_dir is not None else None
    fr = compute_field(mesh, job.prior, job.field, gdir, progress, stages)
    if job.plane is not None:
        fr = symmetrize_field(mesh, fr, job.plane, job.field.n)
    result = Result(mesh, fr, stages, out_dir=out_dir)
    job.tell("field", result)
    # 7. the field files, alongside the quad stage where that is safe
    writer = None
    late = job.late_pictures and out_dir is not None
    if out_dir is not None:
        writer = write_field_stage(result, job.field, cache, progress, job.picture_resolution,
                                   background=quad and job.quad.overlap and not late,
                                   pictures=job.pictures and not late)
    # 8. the quads: parameterization, extraction, metrics and their files
    error = None
    try:
        if quad:
            quad_stage(result, job, progress)
    except CrossLiftError as exc:
        error = exc
    except BaseException:
        if writer is not None:
            writer.cancel()  # an interrupt (or a bug): the field files are not waited for
        raise
    finish_field_writer(result, writer, progress)
    if late:
        if error is None and quad:
            job.tell("quads", result)
        late_picture_stage(result, job, progress)
    if out_dir is not None and not job.pictures:
        result.status.append((True, "pictures skipped (--no-pictures): the meshes, field files and metrics are "
                                    "written, no field.png or quad pictures"))
    if error is not None:
        where = result.paths.get("field", "the returned Result")
        result.status.append((False, f"quad stage failed: {error}; the field is in {where}"))
    result.timings = dict(progress.timings, total=time.perf_counter() - t0)
    # 9. diagnostics with every stage's time, and the report
    if out_dir is not None and "diagnostics" in result.paths:
        record_quad_diagnostics(result, job.quad)
        write_json(result.paths["diagnostics"], fr.diagnostics)
    if out_dir is not None and report:
        parameters = config if config is not None else {"prior": getattr(job.prior, "name", job.prior),
                                                        **job.field.to_dict()}
        result.paths["report"] = write_run_report(result, parameters)
    if error is not None:
        error.result = result
        raise error
    return result


def late_picture_stage(result: Result, job: RunJob, progress: Progress) -> None:
    """The pictures of a run with ``late_pictures``: the renders, the field's (the per-view ones
    unless already written: ``result.paths["views"]``), then the quads'."""
    if result.stages.get("render") is not None:
        with progress.stage("write renders"):
            write_renders(result.out_dir, result.stages["render"])
    result.paths.update(write_field_pictures(result.out_dir, result.mesh, result.field, result.stages, job.field,
                                             progress, job.picture_resolution, views="views" not in result.paths))
    if result.quads is not None and result.paths.get("quads"):
        result.paths.update(write_quad_pictures(result.paths["quads"], result.parameterization, result.quads,
                                                progress, job.picture_resolution))


def record_quad_diagnostics(result: Result, opts: QuadOptions) -> None:
    """The quad stage's part of diagnostics.json (written after the field): the timings, the
    working mesh, the count, the density, the size correction (``even_sizes``, None when none
    was made: :func:`crosslift.quad.equalize.equalize_scale`) and ``map_kept``."""
    fr = result.field
    fr.diagnostics["timings"] = dict(result.timings)
    param = result.parameterization
    if param is not None and "working_mesh" in param.diagnostics:
        fr.diagnostics["working_mesh"] = param.diagnostics["working_mesh"]
    if param is not None:
        fr.diagnostics["quad_count"] = param.diagnostics.get("count")
        fr.diagnostics["quad_density"] = density_record(opts, param)
        fr.diagnostics["even_sizes"] = param.diagnostics.get("even_sizes")
        # whether the map used the matrix pieces of an earlier one (crosslift.quad.memo)
        fr.diagnostics["map_kept"] = bool(param.diagnostics.get("map_kept", False))


def density_record(opts: QuadOptions, param) -> dict:
    """What the quad density followed, for diagnostics.json: the adaptive size, the painting
    (a file name, ``vertex-colors``, an array or none) and the density range on the faces."""
    spec = opts.density
    painted = None if spec is None else (spec if isinstance(spec, str) else
                                         os.fspath(spec) if isinstance(spec, os.PathLike) else "array")
    rng = param.diagnostics.get("density_range")
    return {"adaptive": float(opts.adaptive or 0.0), "painted": painted,
            "range": None if rng is None else [float(rng[0]), float(rng[1])]}


def load_stage(mesh_or_path, texture, progress: Progress) -> Mesh:
    """Read and validate the input mesh (a :class:`Mesh` is taken as it is)."""
    with progress.stage("load mesh") as st:
        mesh = mesh_or_path if isinstance(mesh_or_path, Mesh) else load_mesh(mesh_or_path, texture=texture)
        st["info"] = f"{mesh.n_vertices} vertices, {mesh.n_faces} faces" + (
            f"; repairs: {'; '.join(mesh.repairs)}" if mesh.repairs else "")
    return mesh


def write_field_stage(result: Result, opts: FieldOptions, cache, progress: Progress, picture_resolution: int,
                       background: bool = False, pictures: bool = True) -> Ahead | None:
    """Renders, the field files and their pictures; with ``background`` (and where that is safe)
    the field files are written by a second process while the quad stage runs, and the
    :class:`crosslift.background.Ahead` writing them is returned (:func:`finish_field_writer`)."""
    stages, out_dir = result.stages, result.out_dir
    result.field.diagnostics["repairs"] = list(result.mesh.repairs)
    if stages.get("render") is not None:
        # the renders are written on every run (an earlier run's pictures were removed with its
        # other outputs, io.outdir); only the ray cast itself is reused. Without ``pictures``
        # the images come later (late_picture_stage), the raster cache now
        with progress.stage("write renders"):
            if pictures:
                write_renders(out_dir, stages["render"])
            if cache is not None and not cache[2]:
                # the key of the cameras rendered (the line refinement may have changed some)
                save_rasters(cache[0], render_key(result.mesh, stages["render"].cameras),
                             [v.raster for v in stages["render"].views])
    # A forked child must not use a ray-casting thread pool its parent started (Embree's tasks do
    # not survive a fork): only a run that has cast no ray yet (the geometric priors) writes its
    # field files alongside; those runs have no per-view pictures either.
    if background and Raycaster.scenes_built == 0 and stages.get("guidance") is None:
        writer = Ahead(write_field_files, out_dir, result.mesh, result.field, stages, opts, picture_resolution,
                       pictures)
        if writer.forked:
            progress.message("write field: in a second process, alongside the quad stage")
            return writer
    result.paths.update(write_field_outputs(out_dir, result.mesh, result.field, stages, opts, progress,
                                            picture_resolution, pictures=pictures))
    return None


def write_field_files(out_dir, mesh: Mesh, fr, stages: dict, opts: FieldOptions, picture_resolution: int,
                      pictures: bool = True):
    """``(paths, timings)`` of :func:`crosslift.outputs.write_field_outputs`, silently (the work
    of the field writer in a second process)."""
    quiet = Progress(quiet=True)
    paths = write_field_outputs(out_dir, mesh, fr, stages, opts, quiet, picture_resolution, pictures)
    return paths, quiet.timings


def finish_field_writer(result: Result, writer: Ahead | None, progress: Progress):
    """Wait for the field files written alongside the quad stage (:func:`write_field_stage`)
    and take their paths; a failure there is raised here. Without a writer, nothing to do."""
    if writer is None:
        return
    try:
        paths, timings = writer.result()
    except KeyboardInterrupt:
        writer.cancel()  # stopped while waiting: the child goes first, so nothing is written after
        raise
    result.paths.update(paths)
    for name, seconds in timings.items():
        progress.record(name, seconds, "alongside the quad stage")


def quad_stage(result: Result, job: RunJob, progress: Progress):
    """The quad stages into ``result`` (and their files, the quad mesh as ``job.quads_name``, when
    it has an output folder)."""
    result.parameterization, result.quads, met = quad_stages(result.mesh, result.field, progress, job.quad,
                                                             plane=job.plane, ahead=job.ahead,
                                                             first_h=result.stages.get("first_h"),
                                                             working_cache=result.stages.get("working_cache"),
                                                             map_memo=result.stages.get("map_memo"))
    result.metrics = met.to_dict()
    ok = quads_ok(result.quads) and met.is_pure_quad and met.is_manifold
    result.metrics["holes"] = bool(getattr(result.quads, "has_holes", False))
    stem, ext = os.path.splitext(job.quads_name)
    if "symmetry" in result.quads.diagnostics:
        result.metrics["symmetry"] = result.quads.diagnostics["symmetry"]
    result.status.append((ok, "pure quad, manifold" if ok else
                          "the quad mesh is not pure quad, not manifold or has holes (see "
                          f"metrics); written as {stem}_broken{ext}"))
    if result.out_dir is not None:
        result.paths.update(write_quad_outputs(result.out_dir, result.mesh, result.parameterization, result.quads,
                                               result.metrics, progress,
                                               pictures=job.pictures and not job.late_pictures,
                                               picture_resolution=job.picture_resolution,
                                               quads_path=os.path.join(result.out_dir, job.quads_name)))
        if result.quads.diagnostics.get("format_note"):
            result.status.append((True, result.quads.diagnostics["format_note"]))


def write_run_report(result: Result, parameters: dict) -> str:
    """report.html: every picture, the diagnostics, parameters, metrics, timings and status."""
    p = result.paths
    sections = {"views": p.get("views", []), "field": p.get("picture"), "quads": p.get("quads_picture"),
                "sj": p.get("sj"), "area": p.get("area"), "param": p.get("param"), "coverage": p.get("coverage"),
                "textured": p.get("textured"),
                "diagnostics": {k: v for k, v in result.field.diagnostics.items() if k not in ("views", "timings")},
                # metrics and files only of what is there (never an earlier run's or a missing mesh)
                "parameters": parameters, "metrics": result.metrics if p.get("quads") else None,
                "timings": result.timings, "status": result.status,
                "files": {k: v for k, v in p.items() if isinstance(v, str) and os.path.exists(v)}}
    name = os.path.basename(getattr(result.mesh, "source", None) or "mesh")
    return write_report(os.path.join(result.out_dir, "report.html"), f"CrossLift: {name}", sections)
