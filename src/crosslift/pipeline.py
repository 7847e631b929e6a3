"""The CrossLift pipeline, one function per stage of the paper's overview figure.

    render -> guidance -> directions -> back-projection -> per-view solve -> multi-view solve
           -> parameterization -> quad extraction -> metrics

Each stage takes the previous stage's result and returns a small dataclass, so any stage can be
called on its own. :func:`compute_field` runs the field stages, :func:`run` the whole job.
Nothing here writes files: :mod:`crosslift.outputs` does.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import asdict, dataclass, field, fields, replace
from types import SimpleNamespace

import numpy as np
from scipy.spatial import cKDTree

from crosslift.core.geometry import field_directions, tangent_basis
from crosslift.core.topology import edge_indices, edge_topology
from crosslift.errors import (
    CrossLiftError,
    CrossLiftWarning,
    ImageError,
    InputError,
    SolveError,
)
from crosslift.evaluate.quality import quad_metrics
from crosslift.field.backproject import back_project
from crosslift.field.constraints import (
    CURVATURE_PROXY_FACES,
    GEOMETRY_STRENGTH,
    Constraints,
    curvature_constraints,
    edge_constraints,
    geometry_constraints,
    principal_curvatures,
)
from crosslift.field.directions import extract_directions
from crosslift.field.extrinsic import ExtrinsicSmoother
from crosslift.field.line_spacing import line_spacing, resolved_spacing
from crosslift.field.regions import REFERENCE_PROXY_FACES, REGION_COST, drop_costly_regions, proxy_reference_index
from crosslift.field.multi_view import (
    best_view_weight,
    multi_view_field,
    single_solve_field,
)
from crosslift.field.per_view import image_space_view_field, per_view_field
from crosslift.field.sharp_chains import choose_sharp_edges, release_forced_singularities
from crosslift.field.power_field import PowerFieldSolver
from crosslift.field.ransac import ransac_views
from crosslift.field.singularities import index_geometry, vertex_indices
from crosslift.field.symmetry import half_field, symmetric_field
from crosslift.io.jsonio import write_json
from crosslift.io.polymesh import check_output_format
from crosslift.limits import check_quad_count, check_range
from crosslift.mesh.features import feature_line_edges, parse_feature_lines
from crosslift.mesh.load import from_arrays, load_mesh
from crosslift.mesh.simplify import decimate
from crosslift.mesh.symmetry import DEFAULT_TOLERANCE, MirrorPlane, cut_along_plane, mirror_plane
from crosslift.mesh.types import Mesh
from crosslift.outputs import (
    quads_ok,
    write_field_outputs,
    write_quad_outputs,
    write_renders,
)
from crosslift.priors import get_prior
from crosslift.priors.base import GEOMETRIC
from crosslift.background import Ahead, BackgroundError
from crosslift.progress import Deadline, Progress
from crosslift.quad.count import COUNT_RERUNS, calibrate_count, count_line, quads_for_count
from crosslift.quad.density import face_density_from_vertices, painted_vertex_density, quad_density
from crosslift.quad.attributes import quad_attributes
from crosslift.quad.extract import extract_quads
from crosslift.quad.memory import check_memory, refuse_line
from crosslift.quad.prepare import cancel_close_dipoles
from crosslift.quad.quadmesh import append_quads, uncovered_components
from crosslift.quad.relax import ClosestPoints
from crosslift.quad.repair import boundary_vertices
from crosslift.quad.seamless import parameterize
from crosslift.quad.symmetry import mirror_quads
from crosslift.quad.size import estimated_quads, target_edge_length
from crosslift.quad.working_mesh import (
    TRIANGLES_PER_QUAD,
    carry_field_to_finer,
    project_to_surface,
    quad_count,
    simplify_mesh,
    transfer_field,
    tried_line,
    working_face_count,
)
from crosslift.views.cache import (
    CachedRaycaster,
    load_rasters,
    render_key,
    save_rasters,
)
from crosslift.views.cameras import (
    canonical_views,
    fibonacci_views,
    parse_up,
    scaled_camera,
    select_canonical,
)
from crosslift.views.planning import coverage_summary, enclosed_faces, plan_views
from crosslift.views.raycast import Raycaster
from crosslift.views.render import render_views
from crosslift.viz.report import write_report

__all__ = ["FieldOptions", "RenderStage", "DirectionStage", "FieldResult", "Result",
           "render_stage", "guidance_stage", "directions_stage", "backproject_stage",
           "per_view_stage", "multi_view_stage", "geometric_field", "compute_field", "run",
           "INTERPOLATIONS", "parse_up"]

INTERPOLATIONS = ("two-stage", "single", "image")
# the smoothness energy of the smooth and geometry priors (field.extrinsic; benchmarks/README.md,
# "Extrinsic smoothness")
SMOOTHNESS = ("intrinsic", "extrinsic")
AUTO = "auto"


def parse_extra_views(spec) -> int | str:
    """``--extra-views``: a count >= 0 or ``"auto"`` (view planning).

    Raises
    ------
    InputError
        Anything else.
    """
    if isinstance(spec, str):
        t = spec.strip().lower()
        if t == AUTO:
            return AUTO
        if not t.lstrip("+").isdigit():
            raise InputError(f"--extra-views takes a count >= 0 or 'auto', got '{spec}'")
        spec = int(t)
    if isinstance(spec, bool) or not isinstance(spec, (int, np.integer)) or spec < 0:
        raise InputError(f"--extra-views takes a count >= 0 or 'auto', got {spec!r}")
    # the view cap of crosslift.limits (the memory of a render is checked when it starts)
    return check_range("extra_views", int(spec))


# the geometry prior of meshes above this many faces is solved on a copy decimated to it (the
# size of the curvature fit's copy, CURVATURE_PROXY_FACES): at 853k faces the field takes
# 32 s on the mesh itself (benchmarks/README.md, "The geometry field on a decimated copy")
FIELD_PROXY_FACES = 250_000


@dataclass
class FieldOptions:
    """Every parameter of the field stages, with the paper's defaults."""

    views: int | str = 6  # first k canonical views, or names "front,back" (cameras.select_canonical)
    # K extra Fibonacci views, or "auto": planned where the views so far see the surface poorly
    # (views.planning) until the weakly seen area is at most ``weak_area`` or ``view_budget``
    # views were added
    extra_views: int | str = 0
    # a face whose best w_view = (l . N)^2 is below this is weakly guided (0.25: seen at more
    # than 60 degrees from its normal); used by the planner and the coverage report
    coverage_threshold: float = 0.25
    weak_area: float = 0.01
    view_budget: int = 12
    # re-render views whose guidance lines are closer than the direction filters resolve
    # (field.line_spacing: window - 1 px) at up to ``max_line_scale`` times the resolution,
    # all views together holding at most ``max_pixels`` pixels (the renders take about 90 bytes
    # a pixel)
    # (True, False, or "auto": for priors whose redraw is a render, Prior.cheap_redraw)
    refine_lines: bool | str = AUTO
    max_line_scale: float = 4.0
    max_pixels: int = 16_000_000
    resolution: int = 1024
    up: str = "y"
    magnitude_threshold: float = 0.12
    coherence_threshold: float = 0.5
    structure_window: int = 11
    silhouette_px: int = 2
    lambda_s: float = 1.0
    lambda_c: float = 1.0
    # alignment weight of the multi-view solve when it should differ from the per-view one
    # (clean and noisy guidance want different values: benchmarks/README.md, "Field options")
    lambda_c_multi: float | None = None
    interpolation: str = "two-stage"
    ransac: bool = False
    ransac_iterations: int = 20
    ransac_subset: int | None = None
    ransac_threshold: float = 20.0
    ransac_min_inliers: int | None = None
    # None (the default): the chains of sharp edges that are real features
    # (crosslift.field.sharp_chains); 0: none; DEG: every edge sharper than DEG (the paper's rule)
    sharp_edges: float | None = None
    # (k, 2) vertex index pairs of edges to align with besides the sharp ones (edges an artist
    # marked as features); pairs that are not edges of the mesh are ignored
    feature_edges: object = None
    # feature lines of the mesh's attributes made hard constraints like sharp edges:
    # "materials", "seams", "boundaries", comma-separated (crosslift.mesh.features)
    feature_lines: str | None = None
    # curvature prior: follow the curvature at this many default quad edge lengths (0: at the
    # size of a face): principal directions of a fine mesh turn with every bump, and each turn
    # costs singularities (the choice of 2 is measured in benchmarks/README.md, "Field options")
    curvature_smoothing: float = 2.0
    # geometry prior: anisotropy (at the quad scale) below `geometry_low` gets no alignment,
    # above `geometry_high` full alignment (smoothstep between); close +-1/4 pairs within
    # `geometry_dipole_radius` quad lengths are cancelled where the alignment weight is low
    geometry_low: float = 0.25
    geometry_high: float = 0.5
    # 3: the pairs within three quads, each disc kept only where its own count falls
    # (quad.prepare.cancel_close_dipoles): screwdriver 38 -> 32 singularities at 4.47 deg (within
    # 0.5 of the curvature prior's 4.09), bunny 54 -> 52, spot 68 -> 66, homer 99 -> 97, none
    # more on 15 meshes; 4 only screwdriver's 32 -> 30 (benchmarks/README.md, "Dipole radius")
    geometry_dipole_radius: float = 3.0
    geometry_scale: float = 1.0  # the curvature is averaged over this many default quad edge lengths
    # the alignment weight factor where the anisotropy is sure (field.constraints.geometry_constraints):
    # it holds the aligned parts on the principal directions against the free neighbours
    geometry_strength: float = GEOMETRY_STRENGTH
    # a connected region of aligned faces that adds singularities over the smoothest field is
    # followed only with at least this much aligned area (default quads, h^2) per added valence
    # defect (field.regions.drop_costly_regions; 0: every region is followed): a tube or a fillet
    # is worth its singularities, a short bump is not
    geometry_region_cost: float = REGION_COST
    # smooth and geometry priors: "intrinsic" (the power-field solve's unfolded comparison) or
    # "extrinsic" (crosses compared in space as Instant Meshes and QuadriFlow do, refined from the
    # intrinsic field by up to `extrinsic_steps` linearised steps and `extrinsic_sweeps`
    # Gauss-Seidel sweeps, field.extrinsic), comparing them through normals smoothed over
    # `extrinsic_normal_scale` default quad edge lengths (0: the face normals, whose single-edge
    # folds pull the crosses towards the triangulation's edges)
    smoothness: str = "intrinsic"
    extrinsic_steps: int = 10
    extrinsic_sweeps: int = 100
    extrinsic_normal_scale: float = 1.0
    # curvature and geometry priors: meshes above this many faces get their principal curvatures
    # fitted on a copy decimated to it (field.constraints.CURVATURE_PROXY_FACES; 0: never)
    curvature_proxy_faces: int = CURVATURE_PROXY_FACES
    # geometry prior: meshes above this many faces get the region cost's reference (the smoothest
    # field) solved on a copy decimated to it (field.regions.REFERENCE_PROXY_FACES; 0: never)
    region_reference_faces: int = REFERENCE_PROXY_FACES
    # geometry prior: meshes above this many faces get their field solved on a copy decimated to
    # it and carried back (pipeline.field_copy; 0: never), where that copy still has a dozen
    # triangles per default quad
    field_proxy_faces: int = FIELD_PROXY_FACES
    seed: int = 0
    n: int = 4

    def validate(self):
        if self.interpolation not in INTERPOLATIONS:
            raise InputError(f"unknown interpolation '{self.interpolation}'; use one of {', '.join(INTERPOLATIONS)}")
        self.extra_views = parse_extra_views(self.extra_views)
        if self.refine_lines not in (True, False, AUTO):
            raise InputError(f"refine_lines is true, false or 'auto', got {self.refine_lines!r}")
        # the ranges of crosslift.limits, the same table the command line checks its flags against
        for name in ("resolution", "silhouette_px", "lambda_s", "lambda_c", "lambda_c_multi",
                     "sharp_edges", "curvature_smoothing", "curvature_proxy_faces", "region_reference_faces",
                     "field_proxy_faces", "ransac_iterations", "ransac_threshold", "seed"):
            check_range(name, getattr(self, name))
        if not 0 < self.coverage_threshold <= 1:
            raise InputError(f"--coverage-threshold must be in (0, 1], got {self.coverage_threshold}")
        if not 0 <= self.weak_area < 1:
            raise InputError(f"--weak-area must be a share of the area in [0, 1), got {self.weak_area}")
        if not self.max_line_scale >= 1:
            raise InputError(f"--max-line-scale must be >= 1, got {self.max_line_scale}")
        if int(self.max_pixels) < 1:
            raise InputError(f"--max-pixels must be positive, got {self.max_pixels}")
        if int(self.view_budget) < 0:
            raise InputError(f"--view-budget must be >= 0, got {self.view_budget}")
        if not (0 <= self.geometry_low < self.geometry_high):
            raise InputError(f"the geometry prior needs 0 <= low < high anisotropy thresholds, got "
                             f"{self.geometry_low} and {self.geometry_high}")
        if not (self.geometry_scale > 0):
            raise InputError(f"the geometry prior's averaging scale must be > 0 quads, got {self.geometry_scale}")
        if not (np.isfinite(self.geometry_strength) and self.geometry_strength > 0):
            raise InputError(f"the geometry prior's alignment strength must be > 0, got {self.geometry_strength}")
        if not (np.isfinite(self.geometry_region_cost) and self.geometry_region_cost >= 0):
            raise InputError(f"the geometry prior's region cost must be a number >= 0 (0: follow every "
                             f"aligned region), got {self.geometry_region_cost}")
        if self.smoothness not in SMOOTHNESS:
            raise InputError(f"unknown smoothness '{self.smoothness}'; use one of {', '.join(SMOOTHNESS)}")
        if not (self.extrinsic_normal_scale >= 0):
            raise InputError(f"the extrinsic normal smoothing must be >= 0 quads, got {self.extrinsic_normal_scale}")
        if int(self.extrinsic_steps) < 0 or int(self.extrinsic_sweeps) < 0:
            raise InputError("the extrinsic steps and sweeps must be >= 0, got "
                             f"{self.extrinsic_steps} and {self.extrinsic_sweeps}")
        if not (self.geometry_dipole_radius >= 0):
            raise InputError(f"the geometry prior's dipole radius must be >= 0, got {self.geometry_dipole_radius}")
        if not select_canonical(self.views) and self.extra_views in (0, AUTO):
            raise InputError("no views selected; use --views 1..6 (or names) and/or --extra-views K")
        parse_feature_lines(self.feature_lines)
        if self.feature_edges is not None and np.asarray(self.feature_edges).reshape(-1).size % 2:
            raise InputError("feature edges must be (k, 2) vertex index pairs")
        parse_up(self.up)
        return self

    @classmethod
    def from_dict(cls, d: dict) -> "FieldOptions":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


# ----------------------------------------------------------------------------- stages


@dataclass
class RenderStage:
    """Cameras and what each view shows (crosslift.priors.ViewInputs per view)."""

    cameras: list
    views: list


def make_cameras(mesh: Mesh, opts: FieldOptions, info: dict | None = None, enclosed=None) -> list:
    """The canonical views asked for, then the extra ones: ``extra_views`` Fibonacci views, or
    with ``"auto"`` the views :func:`crosslift.views.planning.plan_views` adds (``info``, when
    given, receives what the planner did; ``enclosed``, the mesh's
    :func:`crosslift.views.planning.enclosed_faces` when already known)."""

    up = parse_up(opts.up)
    names = select_canonical(opts.views)
    cams = [c for c in canonical_views(mesh.V, opts.resolution, up=up) if c.name in names]
    if opts.extra_views != AUTO:
        return cams + fibonacci_views(mesh.V, opts.extra_views, opts.resolution, up=up)
    plan = plan_views(mesh.V, mesh.F, cams, weak=opts.coverage_threshold, max_weak_area=opts.weak_area,
                      budget=int(opts.view_budget), resolution=opts.resolution, up=up, enclosed=enclosed)
    if info is not None:
        before = coverage_summary(mesh.V, mesh.F, plan.weights_before, opts.coverage_threshold, plan.enclosed)
        after = coverage_summary(mesh.V, mesh.F, plan.weights_after, opts.coverage_threshold, plan.enclosed)
        # the weakly seen share of the area an outside camera can see (what the planner works on)
        info.update(added=len(plan.cameras), stopped=plan.reason, budget=int(opts.view_budget),
                    weak_area_before=1.0 - before["covered_visible"],
                    weak_area_after=1.0 - after["covered_visible"], enclosed_area=after["enclosed"],
                    views=plan.history)
    return cams + plan.cameras


def render_stage(mesh: Mesh, opts: FieldOptions, cameras=None, info: dict | None = None,
                 enclosed=None) -> RenderStage:
    """Render depth, normals, shaded and textured images of every view (the cameras of
    :func:`make_cameras` unless given)."""

    cams = cameras if cameras is not None else make_cameras(mesh, opts, info, enclosed)
    return RenderStage(cams, render_views(mesh, cams))


def guidance_stage(prior, render: RenderStage, out_dir=None):
    """Ask the prior for guidance images (crosslift.priors.Guidance)."""
    g = prior.guidance(render.views, out_dir)
    if not g.images:
        raise SolveError(f"prior '{prior.name}' returned no guidance images")
    for img, v in zip(g.images, g.view):
        view = render.views[v]
        H, W = view.raster.face_id.shape
        if img.shape[:2] != (H, W):

            raise ImageError(f"guidance image for view '{view.name}' is {img.shape[1]}x{img.shape[0]}, "
                             f"expected {W}x{H}; resize it or render at that resolution")
    return g


def line_spacing_stage(guidance, render: RenderStage, opts: FieldOptions) -> dict:
    """Line spacing of every guidance image (:func:`crosslift.field.line_spacing.line_spacing`).

    Returns
    -------
    dict
        ``resolved_px`` (the spacing the filters need), ``views``: per image its view, the 10 %
        quantile of its tile spacings (``spacing_px``, None without lines) and the share of
        tiles with denser lines; ``dense``: names of the views with too dense lines.
    """
    need = resolved_spacing(opts.structure_window)
    rows, dense = [], []
    for img, v in zip(guidance.images, guidance.view):
        view = render.views[v]
        ls = line_spacing(img, view.raster.mask)
        q = ls.densest(0.1)
        rows.append({"view": view.name, "spacing_px": q, "dense_share": ls.dense_share(need),
                     "resolution": int(view.raster.camera.width)})
        if q is not None and q < need and view.name not in dense:
            dense.append(view.name)
    found = [r["spacing_px"] for r in rows if r["spacing_px"] is not None]
    summary = (f"densest lines {min(found):.1f} px" if found else "no line repeats found") + (
        f", {len(dense)} view(s) under {need:g} px" if dense else "")
    return {"resolved_px": need, "views": rows, "dense": dense, "summary": summary}


def line_scales(sizes, spacings, need: float, max_scale: float, max_pixels: int):
    """Resolution factor per view so that its densest lines reach ``need`` pixels, within the
    pixel cap.

    Parameters
    ----------
    sizes : list of (W, H)
    spacings : list of float or None
        Densest line spacing of each view (None: no lines, or resolved).
    need, max_scale, max_pixels
        Target spacing, largest factor, pixel cap of all views together.

    Returns
    -------
    scales : list of float (>= 1)
    capped : bool
        Whether the cap lowered any factor: then every raised view gets the same fraction of
        its wish (the largest that fits), never below 1.
    """
    want = [min(max_scale, need / s) if s is not None and 0 < s < need else 1.0 for s in spacings]
    px = lambda f: sum(w * h * max(1.0, 1.0 + (x - 1.0) * f) ** 2 for (w, h), x in zip(sizes, want))  # noqa: E731
    if px(1.0) <= max_pixels:
        return want, False
    lo, hi = 0.0, 1.0
    for _ in range(40):  # bisection on the share of the wished increase
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if px(mid) <= max_pixels else (lo, mid)
    return [1.0 + (x - 1.0) * lo for x in want], True


def refine_stage(mesh: Mesh, prior, render: RenderStage, guidance, spacing: dict, opts: FieldOptions,
                 out_dir, progress: Progress):
    """Re-render the views whose lines are too dense at a higher resolution and ask the prior
    again (all views, so that its per-view seeds and choices stay the same).

    Returns (render, guidance, record of what was done)."""
    by_view: dict = {}
    for row in spacing["views"]:
        if row["spacing_px"] is not None:
            by_view[row["view"]] = min(by_view.get(row["view"], np.inf), row["spacing_px"])
    cams = render.cameras
    scales, capped = line_scales([(c.width, c.height) for c in cams], [by_view.get(c.name) for c in cams],
                                 spacing["resolved_px"], opts.max_line_scale, int(opts.max_pixels))
    total = int(sum(c.width * c.height * s * s for c, s in zip(cams, scales)))
    record = {"scales": {c.name: round(s, 3) for c, s in zip(cams, scales) if s > 1.0},
              "pixels": total, "max_pixels": int(opts.max_pixels), "cap_hit": capped}
    if capped:
        progress.message(f"line refinement: the pixel cap ({int(opts.max_pixels):,} pixels, --max-pixels) "
                         "is hit; the dense views get less resolution than their lines need")
    if not record["scales"]:
        return render, guidance, record
    rc = Raycaster(mesh.V, mesh.F)
    with progress.stage("refine dense views") as st:
        new_cams = [scaled_camera(c, s) if s > 1.0 else c for c, s in zip(cams, scales)]
        redo = [k for k, s in enumerate(scales) if s > 1.0]
        fresh = dict(zip(redo, render_views(mesh, [new_cams[k] for k in redo], raycaster=rc)))
        views = [fresh.get(k, v) for k, v in enumerate(render.views)]
        render = RenderStage(new_cams, views)
        guidance = guidance_stage(prior, render, out_dir)
        st["info"] = ", ".join(f"{k} x{v:.2f}" for k, v in record["scales"].items())
    return render, guidance, record


@dataclass
class DirectionStage:
    directions: list  # ImageDirections per guidance image
    backprojected: list  # BackProjected per guidance image


def directions_stage(guidance, render: RenderStage, opts: FieldOptions) -> list:
    """Kept per-pixel directions of every guidance image (Sec. 3.2)."""

    out = []
    for img, v in zip(guidance.images, guidance.view):
        r = render.views[v].raster
        out.append(extract_directions(
            img, r.mask, r.depth, r.camera.fx, opts.magnitude_threshold, opts.coherence_threshold,
            opts.structure_window, opts.silhouette_px))
    return out


def backproject_stage(mesh: Mesh, render: RenderStage, guidance, directions, basis=None) -> list:
    """Tangent-space directions and weights of every kept pixel (Sec. 3.3)."""

    return [back_project(mesh.V, mesh.F, render.views[v].raster, d, basis=basis)
            for d, v in zip(directions, guidance.view)]


def per_view_stage(solver: PowerFieldSolver, render: RenderStage, guidance, backprojected,
                   opts: FieldOptions, directions=None) -> list:
    """Per-view fields F^b (Sec. 3.5), or the image-space ablation's per-view fields."""

    out = []
    for k, (bp, v) in enumerate(zip(backprojected, guidance.view)):
        r = render.views[v].raster
        if opts.interpolation == "image":
            out.append(image_space_view_field(solver, r, directions[k], view=v))
        else:
            out.append(per_view_field(solver, r.visible_faces(solver.m), bp, r.camera.position, view=v,
                                      lambda_s=opts.lambda_s, lambda_c=opts.lambda_c))
    return out


@dataclass
class FieldResult:
    """The final cross field and what led to it.

    Attributes
    ----------
    power : (m,) complex128 unit power field
    face_dirs : (m, 3) float64 one direction of each face's cross
    indices : (n_vertices,) float64 singularity index per vertex (turns)
    view_fields : list of crosslift.interpolation.ViewField (empty for geometric priors)
    diagnostics : dict
    view_weight : (m,) float64 or None
        Best ``w_view`` per face over the views that guide it (0: no guidance); None for the
        geometric priors.
    feature_edges : (k, 2) int64 or None
        Vertex pairs of the edges the field was hard-constrained to (sharp and artist-marked);
        the quad stage makes them quad edges. The creases of a faceted mesh, which constrain the
        field too but only guide the quads (``diagnostics["sharp_features"]["faceted_guides"]``,
        :func:`crosslift.field.sharp_chains.choose_sharp_edges`), are not among them.
    """

    power: np.ndarray
    face_dirs: np.ndarray
    indices: np.ndarray
    view_fields: list = field(default_factory=list)
    diagnostics: dict = field(default_factory=dict)
    hard_faces: np.ndarray | None = None
    view_weight: np.ndarray | None = None
    feature_edges: np.ndarray | None = None

    @property
    def singular_vertices(self) -> np.ndarray:
        return np.flatnonzero(self.indices != 0)




def _hard_constraints(mesh: Mesh, opts: FieldOptions, solver: PowerFieldSolver, diagnostics: dict,
                      progress: Progress, h: float | None = None, faceted: bool = True):
    """Hard constraints along the sharp edges (:func:`choose_sharp_edges`), the artist's
    feature edges and the feature lines of the attributes (``feature_lines``,
    :func:`crosslift.mesh.features.feature_line_edges`): ``(faces, values, edges)``, the edges
    those the quad stage holds on quad edges (all but the guides of a faceted mesh; with
    ``faceted=False``, for the image priors, a faceted mesh gets no guides), and the choice in
    ``diagnostics["sharp_features"]`` (said on ``progress`` when the default found chains)."""
    # the chain lengths are measured against the default quad size: decided from the mesh alone
    if opts.sharp_edges is not None:
        h = None
    elif h is None:
        h = target_edge_length(mesh.V, mesh.F)
    choice = choose_sharp_edges(mesh.V, mesh.F, opts.sharp_edges, h, solver.topo, faceted=faceted)
    others = [np.zeros(0, np.int64)]
    if opts.feature_edges is not None:
        others.append(edge_indices(solver.topo, opts.feature_edges))
    if opts.feature_lines:
        # material borders, UV seams: hard constraints like sharp edges, and quad edges
        others.append(feature_line_edges(mesh, opts.feature_lines, solver.topo))
    others = np.concatenate(others)
    if len(choice.guides) and hasattr(solver, "solve"):
        release_forced_singularities(choice, mesh.V, mesh.F, solver, others, opts.n)
    elif len(choice.guides):
        # the field carried from a decimated copy (no solver here) followed the copy's own checked
        # guides; unchecked ones are not pinned on the input
        choice.released, choice.guides = int(len(choice.guides)), choice.guides[:0]
    diagnostics["sharp_features"] = choice.summary()
    if choice.mode == "auto" and (len(choice.all_edges) or choice.released):
        progress.message(choice.line())
    # the creases of a faceted mesh guide the field only (unless the artist marked them too): the
    # quad stage holds the other edges on quad edges
    guide_only = np.setdiff1d(choice.guides, others)
    edges = np.concatenate([choice.all_edges, others])
    if len(edges) == 0:
        return None, None, edges
    hf, hv, used = edge_constraints(mesh.V, mesh.F, edges, opts.n, topo=solver.topo)
    diagnostics["sharp_edges"] = int(len(used))
    return hf, hv, np.setdiff1d(used, guide_only)


def _finish(mesh, solver, power, opts, view_fields, diagnostics, hard_faces, hard_edges) -> FieldResult:
    idx = vertex_indices(mesh.V, mesh.F, power, opts.n, geometry=solver.index_geometry)
    diagnostics["singularities"] = {"positive": int((idx > 0).sum()), "negative": int((idx < 0).sum()),
                                    "index_sum": float(idx.sum())}
    return FieldResult(power, field_directions(mesh.V, mesh.F, power, opts.n), idx, view_fields,
                       diagnostics, hard_faces, feature_edges=solver.topo.edges[hard_edges])


def multi_view_stage(solver: PowerFieldSolver, view_fields: list, opts: FieldOptions,
                     hard=(None, None)):
    """Multi-view solve (Sec. 3.6), with view RANSAC when asked; returns (power, info)."""

    lc = opts.lambda_c if opts.lambda_c_multi is None else opts.lambda_c_multi
    kw = dict(lambda_s=opts.lambda_s, lambda_c=lc, hard_faces=hard[0], hard_values=hard[1])
    info: dict = {}
    if opts.ransac:
        rr = ransac_views(solver, view_fields, opts.ransac_iterations, opts.ransac_subset,
                          opts.ransac_threshold, opts.ransac_min_inliers, opts.seed, **kw)
        mv = rr.field
        info["ransac"] = {"inliers": [int(i) for i in rr.inliers], "fallback": rr.fallback,
                          "view_error_deg": {str(k): float(v) for k, v in rr.errors_deg.items()}}
    else:
        mv = multi_view_field(solver, view_fields, **kw)
    info["coverage"] = mv.coverage
    info["near_zero_faces"] = int(len(mv.result.near_zero))
    return mv.field, info


def _curvatures(mesh: Mesh, opts: FieldOptions, progress: Progress, diagnostics: dict):
    """The principal curvatures of the curvature and geometry priors (on a decimated copy for
    large meshes, recorded in ``diagnostics["curvature_fit_faces"]``)."""
    proxy = opts.curvature_proxy_faces and mesh.n_faces > opts.curvature_proxy_faces
    if mesh.n_faces > 200_000:  # many seconds at this size
        progress.message(f"principal curvatures of {mesh.n_vertices} vertices"
                         + (f" (fitted on a copy of {opts.curvature_proxy_faces} faces)" if proxy else "") + " ...")
    cv = principal_curvatures(mesh.V, mesh.F, max_faces=opts.curvature_proxy_faces)
    diagnostics["curvature_fit_faces"] = int(cv.proxy_faces)
    return cv


def _extrinsic(mesh, solver, res, c, hf, opts, diagnostics, progress, h=None):
    """With ``opts.smoothness == "extrinsic"``: the intrinsic solve ``res`` refined to lower the
    extrinsic energy (field.extrinsic) under the same soft constraints ``c`` (None: none) and with
    the hard faces ``hf`` kept; otherwise ``res`` itself."""
    if opts.smoothness != "extrinsic":
        return res
    t0 = time.perf_counter()
    if mesh.n_faces > 200_000:
        progress.message(f"extrinsic smoothness over {mesh.n_faces} faces ...")
    h = target_edge_length(mesh.V, mesh.F) if h is None else h
    nl = opts.extrinsic_normal_scale * h if opts.extrinsic_normal_scale > 0 else None
    sm = ExtrinsicSmoother(mesh.V, mesh.F, opts.n, topo=solver.topo, seed=opts.seed, normal_length=nl)
    kw = dict(lambda_s=opts.lambda_s, lambda_c=opts.lambda_c, hard_faces=hf)
    args = (c.faces, c.values, c.weights) if c is not None else (None, None, None)
    before = vertex_indices(mesh.V, mesh.F, res.field, opts.n, geometry=solver.index_geometry)
    out = sm.smooth(res.field, *args, sweeps=opts.extrinsic_sweeps, linear_steps=opts.extrinsic_steps, **kw)
    diagnostics["extrinsic"] = {"energy_intrinsic_field": out.energy[0], "energy": out.energy[-1],
                                "linear_steps": out.linear_steps, "sweeps": out.sweeps,
                                "converged": out.converged, "singularities_intrinsic": int(np.sum(before != 0)),
                                "seconds": time.perf_counter() - t0}
    progress.message(f"extrinsic smoothness: energy {out.energy[0]:.4g} -> {out.energy[-1]:.4g} "
                     f"({out.linear_steps} linear steps, {out.sweeps} sweeps)")
    return type(res)(out.power, res.raw, res.near_zero, res.smoothest_components, res.n, res.active)


def decimated_copy(V, F, n_faces: int, decimated=None) -> Mesh | None:
    """A copy of ``(V, F)`` decimated to about ``n_faces`` faces (``decimated``, arrays already
    made so, when given), repaired as an input would be: a quadric decimation can leave
    folded-over fins, on which vertex indices mean nothing. None where the repair refuses it."""
    try:
        return from_arrays(*(decimated or decimate(V, F, int(n_faces), compact=True)))
    except InputError:
        return None


def _costly_regions(solver, g, res, h, hf, hv, opts, diagnostics, progress, proxy=None):
    """The geometry prior's constraints ``g`` without the aligned regions not worth their
    singularities (``opts.geometry_region_cost``; field.regions.drop_costly_regions), the
    alignment weight left and the field solved with what is kept; the choice in
    ``diagnostics["regions"]``. On a mesh above ``opts.region_reference_faces`` the reference is
    solved on a decimated copy (``proxy``, the curvature fit's when it has that size, or made
    here)."""
    c = g.constraints
    if opts.geometry_region_cost <= 0 or len(c) == 0:
        return c, g.weight, res
    kw = dict(lambda_s=opts.lambda_s, lambda_c=opts.lambda_c, hard_faces=hf, hard_values=hv)
    reference_index = None
    if opts.region_reference_faces and solver.m > opts.region_reference_faces:
        def reference_index():
            copy = decimated_copy(solver.V, solver.F, int(opts.region_reference_faces), proxy)
            if copy is None:
                return None  # the reference on the mesh itself
            diagnostics["region_reference_faces"] = int(copy.n_faces)
            progress.message(f"region cost: the smoothest field on a copy of {copy.n_faces} faces ...")
            return proxy_reference_index(solver.V, solver.F, (copy.V, copy.F), opts.n,
                                         frames=(solver.bx, solver.by), **kw)
    ch = drop_costly_regions(solver, c, g.weight, res, h, opts.geometry_region_cost, opts.n,
                             reference_index=reference_index, **kw)
    weight = np.where(ch.dropped_faces, 0.0, g.weight)
    area = ch.costs.area / h**2
    diagnostics["regions"] = {"count": ch.costs.n_regions, "dropped": int(len(ch.dropped)),
                              "dropped_area_quads": float(area[ch.dropped].sum()),
                              "dropped_added_defects": int(ch.costs.added[ch.dropped].sum())}
    if len(ch.dropped):
        progress.message(f"geometry prior: {len(ch.dropped)} aligned region(s) not followed "
                         f"({area[ch.dropped].sum():.0f} quads of area for "
                         f"{int(ch.costs.added[ch.dropped].sum())} more irregular vertices than the smoothest "
                         f"field; --geometry-region-cost 0 follows them)")
    kept = Constraints(c.faces[ch.keep], c.values[ch.keep], c.weights[ch.keep])
    return kept, weight, ch.result


def geometric_field(mesh: Mesh, prior: str, opts: FieldOptions, solver: PowerFieldSolver | None = None,
                    progress: Progress | None = None, h: float | None = None) -> FieldResult:
    """Geometry-only fields: ``smooth`` (the smoothest field), ``curvature`` (principal
    curvature constraints weighted by anisotropy, the paper's baseline) or ``geometry`` (the
    principal directions where the curvature is anisotropic at the quad scale, the smoothest
    field elsewhere, close singularity pairs it does not need cancelled).

    ``h``: the default quad edge length the field's scales are measured in (the mesh's own when
    not given). The geometry prior of a mesh above ``opts.field_proxy_faces`` faces is solved on a
    decimated copy (:func:`field_copy`) and carried back (:func:`_geometric_field_on_copy`).
    """

    progress = progress or Progress(quiet=True)
    if prior == "geometry" and solver is None and h is None:
        copy = field_copy(mesh, opts, progress)
        if copy is not None:
            return _geometric_field_on_copy(mesh, copy, prior, opts, progress)
    h = target_edge_length(mesh.V, mesh.F) if h is None else float(h)
    with progress.stage(f"{prior} field") as st:
        # the operator and the sharp features are part of the stage (seconds on a large mesh)
        solver = solver or PowerFieldSolver(mesh.V, mesh.F, opts.n)
        diagnostics: dict = {"prior": prior, "faces": int(solver.m), "sharp_edges": 0}
        hf, hv, sharp = _hard_constraints(mesh, opts, solver, diagnostics, progress, h)
        if prior == "smooth":
            res = solver.solve(hard_faces=hf, hard_values=hv, lambda_s=opts.lambda_s)
            res = _extrinsic(mesh, solver, res, None, hf, opts, diagnostics, progress, h)
        elif prior == "curvature":
            length = opts.curvature_smoothing * h if opts.curvature_smoothing > 0 else None
            cv = _curvatures(mesh, opts, progress, diagnostics)
            c = curvature_constraints(mesh.V, mesh.F, opts.n, length=length, curvatures=cv)
            diagnostics["constraints"] = int(len(c))
            if mesh.n_faces > 200_000:
                progress.message(f"field solve over {mesh.n_faces} faces ({len(c)} constraints) ...")
            res = solver.solve(c.faces, c.values, c.weights, lambda_s=opts.lambda_s, lambda_c=opts.lambda_c,
                               hard_faces=hf, hard_values=hv)
        elif prior == "geometry":
            align = opts.curvature_smoothing * h if opts.curvature_smoothing > 0 else None
            cv = _curvatures(mesh, opts, progress, diagnostics)
            g = geometry_constraints(mesh.V, mesh.F, opts.geometry_scale * h, opts.n, low=opts.geometry_low,
                                     high=opts.geometry_high, align_length=align, solver=solver,
                                     strength=opts.geometry_strength, curvatures=cv)
            c = g.constraints
            res = solver.solve(c.faces, c.values, c.weights, lambda_s=opts.lambda_s, lambda_c=opts.lambda_c,
                               hard_faces=hf, hard_values=hv)
            # the curvature fit's decimated copy serves the region cost when it has the size asked
            same = opts.curvature_proxy_faces == opts.region_reference_faces
            c, weight, res = _costly_regions(solver, g, res, h, hf, hv, opts, diagnostics, progress,
                                             proxy=cv.proxy if same else None)
            diagnostics["constraints"] = int(len(c))
            diagnostics["aligned_area"] = float(np.average(weight, weights=solver.areas))
            res = _extrinsic(mesh, solver, res, c, hf, opts, diagnostics, progress, h)
            if opts.geometry_dipole_radius > 0:
                before = vertex_indices(mesh.V, mesh.F, res.field, opts.n, geometry=solver.index_geometry)
                protect = weight.copy()
                if hf is not None and len(hf):
                    protect[hf] = 1.0  # never re-solve across sharp edges
                # the faces on sharp edges keep their hard values (the re-solve has none)
                power, n_pairs = cancel_close_dipoles(mesh.V, mesh.F, res.field, h, opts.geometry_dipole_radius,
                                                      rounds=3, protect=protect, fixed=hf, solver=solver)
                diagnostics["dipoles"] = {"singularities_before": int(np.sum(before != 0)),
                                          "cancelled_pairs": int(n_pairs)}
                res = type(res)(power, res.raw, res.near_zero, res.smoothest_components, res.n, res.active)
        else:
            raise InputError(f"'{prior}' is not a geometric prior")
        st["info"] = f"{solver.m} faces"
        diagnostics["near_zero_faces"] = int(len(res.near_zero))
        fr = _finish(mesh, solver, res.field, opts, [], diagnostics, hf, sharp)
    diagnostics["timings"] = dict(progress.timings)
    return fr


# the geometry prior's field on a decimated copy needs at least this many copy triangles per
# default-size quad (the averaging over a quad and the region cost at the quad scale resolve on
# a dozen). The field stage knows the default quad size only (its scales are measured in it),
# not a --quads or --scale asked of the quad stage: a much finer quad size than the default on a
# large mesh wants --field-proxy-faces 0 or a larger copy
FIELD_COPY_TRIANGLES_PER_QUAD = 12
# a copy that kept more than this share of the faces saves too little to be worth its error
FIELD_COPY_MAX_SHARE = 0.75


def field_copy(mesh: Mesh, opts: FieldOptions, progress: Progress) -> Mesh | None:
    """The decimated copy the geometry prior of a large mesh is solved on:
    ``opts.field_proxy_faces`` faces (:func:`decimated_copy`), or None where the mesh is not
    above that size (or 0), feature edges or feature lines of the input are asked for, the copy
    would have fewer than :data:`FIELD_COPY_TRIANGLES_PER_QUAD` triangles per default quad, or it
    cannot be made smaller than :data:`FIELD_COPY_MAX_SHARE` of the faces."""
    n = int(opts.field_proxy_faces or 0)
    if n <= 0 or mesh.n_faces <= n:
        return None
    if opts.feature_edges is not None or opts.feature_lines:
        # edges named by the input's vertices and lines of its attributes: not on a copy
        return None
    h = target_edge_length(mesh.V, mesh.F)
    if n < FIELD_COPY_TRIANGLES_PER_QUAD * quad_count(mesh.V, mesh.F, h):
        return None
    progress.message(f"geometry prior: the field of {mesh.n_faces} faces solved on a copy of {n} ...")
    with progress.stage("field copy"):
        copy = decimated_copy(mesh.V, mesh.F, n)
    # a decimation that stopped far above the size asked (flat parts it will not collapse)
    return copy if copy is not None and copy.n_faces <= FIELD_COPY_MAX_SHARE * mesh.n_faces else None


def _geometric_field_on_copy(mesh: Mesh, copy: Mesh, prior: str, opts: FieldOptions, progress: Progress):
    """The geometric field of ``mesh`` solved on its decimated ``copy`` (at the mesh's quad
    size, the copy's curvature fitted on itself) and carried back face by face
    (:func:`crosslift.quad.working_mesh.carry_field_to_finer`: each input face takes the cross of
    the copy face closest to its centre, turned into its plane); the input's own sharp features
    then keep their hard values, and the singularities and diagnostics are the input's."""
    h = target_edge_length(mesh.V, mesh.F)
    inner = replace(opts, field_proxy_faces=0)
    fr = geometric_field(copy, prior, inner, progress=progress, h=h)
    with progress.stage("field to input") as st:
        # what the input's sharp features and singularities need of it (no solve here)
        topo = edge_topology(mesh.F, mesh.n_vertices)
        frames = tangent_basis(mesh.V, mesh.F)
        geo = SimpleNamespace(topo=topo, index_geometry=index_geometry(mesh.V, mesh.F, topo, frames))
        power = carry_field_to_finer(copy.V, copy.F, fr.power, mesh.V, mesh.F, opts.n, frames=frames)
        diagnostics = dict(fr.diagnostics)
        diagnostics.update(faces=int(mesh.n_faces), field_copy_faces=int(copy.n_faces), sharp_edges=0)
        hf, hv, sharp = _hard_constraints(mesh, opts, geo, diagnostics, Progress(quiet=True), h)
        if hf is not None and len(hf):
            power[hf] = hv
        st["info"] = f"{copy.n_faces} -> {mesh.n_faces} faces"
        out = _finish(mesh, geo, power, opts, [], diagnostics, hf, sharp)
    diagnostics["timings"] = dict(progress.timings)
    return out


def compute_field(mesh: Mesh, prior, opts: FieldOptions | None = None, out_dir=None,
                  progress: Progress | None = None, stages: dict | None = None) -> FieldResult:
    """All field stages for an image prior (a :class:`crosslift.priors.Prior` or its name).

    ``stages``, when given, receives the intermediate results by stage name (render, guidance,
    directions, backprojected), for pictures and reports; a ``render`` (or ``cameras``) already
    there is used instead of rendering (or framing) again.
    """

    # a fresh recorder per call: diagnostics["timings"] must hold this run's stages only
    progress = progress or Progress(quiet=True)
    opts = (opts or FieldOptions()).validate()
    if isinstance(prior, str) and prior in GEOMETRIC:
        return geometric_field(mesh, prior, opts, progress=progress)
    prior = get_prior(prior) if isinstance(prior, str) else prior
    stages = {} if stages is None else stages
    solver = PowerFieldSolver(mesh.V, mesh.F, opts.n)
    render, guidance, dirs, bps = image_stages(mesh, prior, opts, out_dir, progress, stages,
                                               (solver.bx, solver.by, solver.normals))
    diagnostics: dict = {"prior": prior.name, "faces": int(solver.m), "interpolation": opts.interpolation,
                         "sharp_edges": 0, "line_spacing": stages.get("line_spacing", {})}
    # the guidance images decide the directions: a faceted mesh's creases are not pinned here
    # (suzanne's artist wireframe: 7.13 deg from its layout without them, 8.52 with;
    # benchmarks/alignment.py --meshes suzanne)
    hf, hv, sharp = _hard_constraints(mesh, opts, solver, diagnostics, progress, faceted=False)
    view_fields, power = solve_stages(solver, render, guidance, dirs, bps, opts, (hf, hv), progress, diagnostics)
    diagnostics["views"] = _view_rows(solver, render, guidance, dirs, bps, view_fields)
    weight = guided_view_weight(solver, render, guidance, bps, view_fields)
    diagnostics["coverage_report"] = coverage_summary(mesh.V, mesh.F, weight, opts.coverage_threshold,
                                                      enclosed_stage(mesh, stages))
    if stages.get("view_plan"):
        diagnostics["view_plan"] = stages["view_plan"]
    progress.message(coverage_line(diagnostics["coverage_report"]))
    diagnostics["timings"] = dict(progress.timings)
    fr = _finish(mesh, solver, power, opts, view_fields, diagnostics, hf, sharp)
    fr.view_weight = weight
    return fr


def image_stages(mesh: Mesh, prior, opts: FieldOptions, out_dir, progress: Progress, stages: dict, basis):
    """Render (with the planned views), guidance, line spacing (and the re-rendering of views
    with too dense lines), directions and back-projection (Secs. 3.1 to 3.3), each recorded in
    ``stages``; returns (render, guidance, directions, backprojected)."""
    plan_info = stages.setdefault("view_plan", {})
    with progress.stage("render") as st:
        render = stages.get("render") or render_stage(mesh, opts, stages.get("cameras"), plan_info,
                                                      enclosed_stage(mesh, stages))
        st["info"] = f"{len(render.cameras)} views at {opts.resolution} px"
    stages["render"] = render
    if plan_info:
        progress.message(f"view planning: {plan_info['added']} views added ({plan_info['stopped']}); weakly "
                         f"seen area {plan_info['weak_area_before']:.1%} -> {plan_info['weak_area_after']:.1%}")
    with progress.stage(f"guidance ({prior.name})") as st:
        guidance = guidance_stage(prior, render, out_dir)
        reused = guidance.record.get("reused_from") if isinstance(guidance.record, dict) else None
        st["info"] = f"{len(guidance.images)} images" + (f", reused from {reused}" if reused else "")
    with progress.stage("line spacing") as st:
        spacing = line_spacing_stage(guidance, render, opts)
        st["info"] = spacing["summary"]
    refine = opts.refine_lines if opts.refine_lines != AUTO else getattr(prior, "cheap_redraw", False)
    if spacing["dense"] and refine and getattr(prior, "redraws", True):
        render, guidance, refined = refine_stage(mesh, prior, render, guidance, spacing, opts, out_dir, progress)
        spacing["refined"] = refined
        stages["render"] = render
    elif spacing["dense"]:
        progress.message(f"lines closer than {spacing['resolved_px']:g} px in view(s) "
                         f"{', '.join(spacing['dense'])}: the filters miss them; use --refine-lines "
                         "(or a higher --resolution, or guidance with fewer lines)")
    stages["guidance"] = guidance
    with progress.stage("directions") as st:
        dirs = directions_stage(guidance, render, opts)
        st["info"] = f"{sum(d.counts['kept'] for d in dirs)} pixels kept"
    stages["directions"] = dirs
    with progress.stage("back-projection"):
        bps = backproject_stage(mesh, render, guidance, dirs, basis)
    stages["backprojected"] = bps
    stages["line_spacing"] = {k: v for k, v in spacing.items() if k != "summary"}
    return render, guidance, dirs, bps


def solve_stages(solver: PowerFieldSolver, render: RenderStage, guidance, dirs, bps, opts: FieldOptions,
                 hard, progress: Progress, diagnostics: dict):
    """The two-stage interpolation (Secs. 3.5 and 3.6), or the ablation ``opts.interpolation``
    names; guidance without any direction falls back to the smoothest field. Returns
    (per-view fields, power field)."""
    hf, hv = hard
    if sum(len(bp) for bp in bps) == 0:
        warnings.warn("the guidance images gave no usable directions (blank or featureless images?); "
                      "falling back to the smoothest field", CrossLiftWarning)
        progress.message("warning: no directions found in the guidance images; using the smoothest field")
        diagnostics["fallback"] = "smooth"
        return [], solver.solve(hard_faces=hf, hard_values=hv).field
    if opts.interpolation == "single":
        with progress.stage("single multi-view solve (ablation)"):
            return [], single_solve_field(solver, bps, opts.lambda_s, opts.lambda_c, hf, hv).field
    with progress.stage("per-view solves") as st:
        view_fields = per_view_stage(solver, render, guidance, bps, opts, dirs)
        st["info"] = f"{len(view_fields)} views"
    with progress.stage("multi-view solve") as st:
        power, info = multi_view_stage(solver, view_fields, opts, hard)
        st["info"] = f"coverage {info['coverage']:.1%}"
    diagnostics.update(info)
    return view_fields, power


def _view_rows(solver, render, guidance, dirs, bps, view_fields) -> list:
    """One diagnostics row per guidance image: pixels kept, constraints, faces seen and defined."""
    rows = []
    for k, (d, bp, v) in enumerate(zip(dirs, bps, guidance.view)):
        # the per-view stage already found each view's visible faces
        visible = view_fields[k].visible if view_fields else render.views[v].raster.visible_faces(solver.m)
        row = {"image": k, "view": render.views[v].name, "pixels": d.counts, "constraints": int(len(bp)),
               "visible_faces": int(visible.sum()),
               "constrained_faces": int(len(np.unique(bp.faces)))}
        if view_fields:
            row["defined_faces"] = int(view_fields[k].defined.sum())
            row["coverage"] = float(view_fields[k].defined.sum() / max(visible.sum(), 1))
        rows.append(row)
    return rows


def guided_view_weight(solver: PowerFieldSolver, render: RenderStage, guidance, bps, view_fields) -> np.ndarray:
    """(m,) best ``w_view`` per face over the views whose guidance reaches it: the per-view
    fields' defined faces (two-stage), else the faces holding a back-projected constraint."""
    if view_fields:
        return best_view_weight(solver, view_fields)
    best = np.zeros(solver.m)
    c = solver.V[solver.F].mean(axis=1)
    for bp, v in zip(bps, guidance.view):
        f = np.unique(bp.faces)
        if len(f) == 0:
            continue
        l = render.views[v].raster.camera.position - c[f]
        l /= np.linalg.norm(l, axis=1, keepdims=True)
        best[f] = np.maximum(best[f], np.einsum("ij,ij->i", l, solver.normals[f]) ** 2)
    return best


def coverage_line(report: dict) -> str:
    """One line for people: where the guidance does not reach."""
    line = (f"coverage: {report['no_guidance']:.1%} of the area without guidance, {report['weak_guidance']:.1%} "
            f"weakly guided (best w_view < {report['weak_threshold']:g})")
    if report.get("enclosed"):
        line += (f"; {report['enclosed']:.1%} is enclosed (inside other parts, no camera sees it), "
                 f"{report['covered_visible']:.1%} of the rest is covered")
    return line


@dataclass
class Result:
    """Everything :func:`run` produced.

    Attributes
    ----------
    mesh : Mesh
    field : FieldResult
    stages : dict
        Intermediate results by stage name: render, guidance, directions, backprojected.
    parameterization, quads : the quad stages' results (None when not run or failed)
    metrics : dict or None
        :class:`crosslift.metrics.QuadMetrics` as a dict.
    status : list of (bool, str)
        What went well or not, in words.
    paths : dict
        Files written (when ``out_dir`` was given).
    """

    mesh: Mesh
    field: FieldResult
    stages: dict
    parameterization: object | None = None
    quads: object | None = None
    metrics: dict | None = None
    status: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    paths: dict = field(default_factory=dict)
    out_dir: str | None = None


def enclosed_stage(mesh: Mesh, stages: dict) -> np.ndarray:
    """The faces no outside camera sees (:func:`crosslift.views.planning.enclosed_faces`), cast
    once per run and kept in ``stages["enclosed"]`` for the view planner and the coverage report."""
    if stages.get("enclosed") is None or len(stages["enclosed"]) != mesh.n_faces:
        stages["enclosed"] = enclosed_faces(mesh.V, mesh.F)
    return stages["enclosed"]


def reuse_renders(mesh: Mesh, opts: FieldOptions, out_dir, stages: dict, progress: Progress):
    """Put a previous run's renders into ``stages`` when the mesh and cameras are unchanged.

    Returns (cache path, key, reused?)."""


    cams = make_cameras(mesh, opts, stages.setdefault("view_plan", {}), enclosed_stage(mesh, stages))
    key = render_key(mesh, cams)
    path = os.path.join(out_dir, "views", "rasters.npz")
    rasters = load_rasters(path, key, mesh, cams)
    if rasters is None:
        stages["cameras"] = cams  # the render stage uses these instead of making them again
        return path, key, False
    stages["render"] = RenderStage(cams, render_views(mesh, cams, raycaster=CachedRaycaster(rasters)))
    progress.message(f"reusing the renders of a previous run ({path})")
    return path, key, True


def check_quad_size(mesh: Mesh, scale: float | None = None, target_quads: int | None = None,
                    density=None, adaptive: float = 0.0, **_):
    """Refuse, before any stage runs, a quad size that gives no quad or more than the machine holds
    (:func:`crosslift.limits.check_quad_count` on :func:`crosslift.quad.size.estimated_quads`), and
    a painted density or adaptive size that cannot be used."""
    how = f"--quads {target_quads}" if target_quads is not None else f"--scale {16.0 if scale is None else scale:g}"
    check_quad_count(estimated_quads(mesh.V, mesh.F, scale, target_quads), how)
    check_range("adaptive", adaptive)
    painted_vertex_density(mesh, density)


# the quad-size options, dropped where a map is made at an edge length decided here (a working
# mesh, a mirrored half, the small components, the count calibration)
SIZE_OPTIONS = ("scale", "target_quads", "h")


def small_components_stage(mesh: Mesh, fr, q, h: float, keep: bool, deadline, progress: Progress,
                           quad_options: dict):
    """Components smaller than a quad get no quads from the extraction: say so (count and size),
    or with ``keep`` mesh each on its own with quads of an eighth of its diagonal."""
    small = uncovered_components(mesh.F, len(mesh.V), q)
    if not small:
        return q
    sizes = []
    for faces in small:
        P = mesh.V[np.unique(mesh.F[faces])]
        sizes.append(float(np.linalg.norm(P.max(0) - P.min(0))))
    nf = [len(f) for f in small]
    what = (f"{len(small)} small component(s) ({min(nf)}-{max(nf)} faces, up to {max(sizes):.3g} across; "
            f"the quad edge is {h:.3g})")
    q.diagnostics["small_components"] = {"count": len(small), "faces": nf, "sizes": sizes, "kept": keep}
    if not keep:
        progress.message(f"warning: {what} got no quads and are left out; --keep-small-components "
                         "meshes them with smaller quads")
        return q
    opts = {k: v for k, v in quad_options.items() if k not in SIZE_OPTIONS}
    parts = []
    for faces, size in zip(small, sizes):
        used, Fc = np.unique(mesh.F[faces], return_inverse=True)
        try:
            pc = parameterize(mesh.V[used], Fc.reshape(-1, 3), np.asarray(fr.power)[faces], h=size / 8,
                              deadline=deadline, **opts)
            qc = extract_quads(pc, deadline=deadline)
        except (InputError, SolveError):
            continue
        if len(qc.Q):
            qc.vertex_face = faces[np.asarray(qc.vertex_face, dtype=np.int64)]
            parts.append(qc)
    progress.message(f"{what}: {len(parts)} meshed with smaller quads (--keep-small-components)")
    return append_quads(q, parts)


WORKING_MESH = ("auto", "on", "off")
# options of mesh_quads that the parameterization of small components does not take
QUAD_ONLY_OPTIONS = ("working_mesh", "triangles_per_quad", "adaptive", "count_reruns", "feature_edges",
                     "vertex_density", "ahead", "field_singularities")
# the working mesh is made when the input has more than this many times its triangles and more
# than AUTO_WORKING_MIN faces: below that, simplifying saves little (the full path takes seconds)
# and the input is used as it is, bit-identical (the 16 benchmark meshes have 1k to 40k faces)
AUTO_WORKING_RATIO = 2.0
AUTO_WORKING_MIN = 100_000


def mesh_quads(V, F, power, progress: Progress | None = None, working_mesh: str = "auto",
               triangles_per_quad: float | None = None, deadline: Deadline | None = None,
               vertex_density=None, adaptive: float = 0.0, count_reruns: int = COUNT_RERUNS, ahead: Ahead | None = None,
               field_singularities: int | None = None, **quad_options):
    """Parameterization and extraction of a cross field, on a working mesh where that pays.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    power : (m,) complex128
    working_mesh : ``auto`` (when the input has more than ``AUTO_WORKING_RATIO`` times the
        triangles the working mesh would have, and more than ``AUTO_WORKING_MIN``), ``on``
        (whenever it has fewer than the input) or ``off`` (see :mod:`crosslift.quad.working_mesh`).
    triangles_per_quad : float, triangles of the working mesh per target quad
    vertex_density : (n,) float64, optional, painted quads per area at the vertices
        (:func:`crosslift.quad.density.painted_vertex_density`)
    adaptive : float in [0, 1], smaller quads where the curvature is high
        (:func:`crosslift.quad.density.curvature_density`)
    count_reruns : int, with ``target_quads``: the most reruns of :func:`crosslift.quad.count.quads_for_count`
    ahead : crosslift.background.Ahead, optional
        The working mesh being simplified in a second process (:func:`working_mesh_ahead`); used
        when its ``key`` is this mesh's and this target's, else stopped.
    field_singularities : int, optional
        The singular vertices of ``power`` on ``(V, F)`` (counted here when not given): a working
        mesh that adds more than :data:`WORKING_EXTRA_SINGULARITIES` is made again with twice
        the triangles (:func:`working_mesh_and_field`).
    **quad_options : :func:`crosslift.quad.seamless.parameterize` options

    Returns
    -------
    (Parameterization, QuadMesh); the parameterization lives on the working mesh when one was
    used (``param.diagnostics["working_mesh"]`` says which), the quads on the input surface.
    """
    progress = progress or Progress(quiet=True)
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    h, target, tpq = _working_target(V, F, working_mesh, triangles_per_quad, quad_options)
    density = quad_density(V, F, h, adaptive, None if vertex_density is None else
                           face_density_from_vertices(V, F, vertex_density, h))
    if density is not None and vertex_density is not None:
        # a painted density asks for large changes: the frame turns with it (quad.seamless.parameterize)
        quad_options = dict(quad_options, adapt_field=True)
    count = (quad_options.get("target_quads"), count_reruns)
    wm = None
    use = _use_working_mesh(len(F), target, working_mesh, progress)
    if ahead is not None and (not use or ahead.key != working_key(V, F, target)):
        ahead.cancel()
        ahead = None
    if use:
        with progress.stage("working mesh") as st:
            closest = ClosestPoints(V, F)
            try:
                wm, power, tpq, st["info"] = working_mesh_and_field(V, F, power, target, tpq, ahead, closest,
                                                                    progress, field_singularities)
            except CrossLiftError as exc:
                progress.message(f"no working mesh ({exc}); parameterizing the input")
                wm = None
    if wm is None:
        return _param_and_extract(V, F, power, progress, deadline, dict(quad_options, density=density), count)
    opts = {k: v for k, v in quad_options.items() if k not in SIZE_OPTIONS + ("feature_edges",)}
    if quad_options.get("feature_edges") is not None and len(quad_options["feature_edges"]):
        # vertex pairs of the input: the simplified mesh has other vertices
        progress.message("the sharp edges are not held as quad edges on the working mesh (--working-mesh off does)")
    if density is not None:
        # the density of the input face under each working face's centroid
        _, wf, _ = closest.closest_faces(wm.V[wm.F].mean(axis=1))
        density = density[wf]
    param, q = _param_and_extract(wm.V, wm.F, power, progress, deadline, dict(opts, h=h, density=density), count)
    param.diagnostics["working_mesh"] = {"faces": int(len(wm.F)), "vertices": int(len(wm.V)),
                                         "method": wm.method, "triangles_per_quad": tpq,
                                         "input_faces": int(len(F)), "rejected": list(wm.tried),
                                         "singularities": list(getattr(wm, "singularities", ()))}
    # onto the input surface: the quads describe the input, not its simplification
    q.Vq, q.vertex_face = project_to_surface(q.Vq, closest)
    q.diagnostics["working_mesh_faces"] = int(len(wm.F))
    return param, q


#: a working mesh may add this share of the field's singularities (and at least 8) before it is
#: made again with twice the triangles per quad
WORKING_EXTRA_SINGULARITIES = 0.1


def working_mesh_and_field(V, F, power, target: int, tpq: float, ahead: Ahead | None, closest, progress: Progress,
                           field_singularities: int | None = None):
    """``(working mesh, its field, triangles per quad, stage note)``.

    The field carried to the working mesh must keep its singularities. On a smooth scan it
    does (cheburashka Loop-subdivided to 213k triangles: 136 on the input, 136 on the 80k
    working mesh); on a surface faceted at the quad scale (a coarse model subdivided flat) the
    simplification spreads each crease's curvature over many small angle defects of both signs,
    and the field gets singularities there (fertility: 44 -> 214 at 4 triangles per quad,
    121 at 8), which cost the quads (benchmarks/README.md, Scale: the working-mesh path against
    full resolution). A working mesh that adds more than ``WORKING_EXTRA_SINGULARITIES`` of them
    (at least 8) is made once more with twice the triangles, when the input has them.
    """
    wm, alongside = ahead_or_here(ahead, V, F, target, closest, progress)
    wpower = transfer_field(V, F, power, wm.V, wm.F, closest_input=closest)
    n_in = int(np.sum(vertex_indices(V, F, power) != 0)) if field_singularities is None else int(field_singularities)
    n_w = int(np.sum(vertex_indices(wm.V, wm.F, wpower) != 0))
    allowed = n_in + max(8, WORKING_EXTRA_SINGULARITIES * n_in)
    note = ""
    if n_w > allowed and 2 * target < len(F):
        progress.message(f"working mesh: the field has {n_w} singularities on it, {n_in} on the input: the surface "
                         f"is faceted at this size; again with {2 * tpq:g} triangles per quad")
        wm = simplify_mesh(V, F, 2 * target, closest=closest, progress=progress.message)
        wpower = transfer_field(V, F, power, wm.V, wm.F, closest_input=closest)
        tpq, alongside, note = 2 * tpq, "", f", {n_w} singularities at {tpq:g}"
        n_w = int(np.sum(vertex_indices(wm.V, wm.F, wpower) != 0))
    wm.singularities = (n_in, n_w)
    return wm, wpower, tpq, f"{len(wm.F)} triangles ({wm.method}, {tpq:g} per quad{alongside}{note}; " \
                            f"singularities {n_in} on the input, {n_w} on it)"


def working_key(V, F, target: int) -> tuple:
    """What a working mesh made ahead was made for (the mirrored half of ``--symmetry`` or a
    small component has other counts)."""
    return (len(V), len(F), int(target))


def working_mesh_ahead(mesh: Mesh, quad_options: dict) -> Ahead | None:
    """Start simplifying ``mesh`` to its working mesh in a second process
    (:mod:`crosslift.background`) when the quad stage will use one, so that it is made while
    the field is computed; None when it will not (a small input, ``--working-mesh off``, a
    mirror plane, whose half is parameterized, or ``overlap=False``)."""
    if not quad_options.get("overlap", True) or quad_options.get("symmetry") is not None:
        return None
    mode = quad_options.get("working_mesh", "auto")
    if mode not in WORKING_MESH:
        return None  # refused with its message by mesh_quads
    _, target, _ = _working_target(mesh.V, mesh.F, mode, quad_options.get("triangles_per_quad"), quad_options)
    if not wants_working_mesh(len(mesh.F), target, mode):
        return None
    return Ahead(simplify_mesh, mesh.V, mesh.F, target, key=working_key(mesh.V, mesh.F, target))


def ahead_or_here(ahead: Ahead | None, V, F, target: int, closest, progress: Progress):
    """``(working mesh, note)``: the one made ahead when there is one and it came back, else
    made here (the simplifiers' notes are said either way)."""
    if ahead is not None:
        try:
            wm = ahead.result()
            if wm.tried:
                progress.message(tried_line(wm.tried, wm.method))
            return wm, ", made alongside the field" if ahead.forked else ""
        except BackgroundError as exc:
            progress.message(f"{exc}; simplifying here")
    return simplify_mesh(V, F, target, closest=closest, progress=progress.message), ""


def _working_target(V, F, working_mesh, triangles_per_quad, quad_options):
    """(quad edge length, triangles of the working mesh, triangles per quad), checked."""
    if working_mesh not in WORKING_MESH:
        raise InputError(f"unknown working mesh mode '{working_mesh}'; use one of {', '.join(WORKING_MESH)}")
    tpq = TRIANGLES_PER_QUAD if triangles_per_quad is None else float(triangles_per_quad)
    if not tpq > 0:
        raise InputError(f"--triangles-per-quad must be positive, got {triangles_per_quad}")
    h = quad_options.get("h")
    if h is None:
        h = target_edge_length(V, F, quad_options.get("scale"), quad_options.get("target_quads"))
    return h, working_face_count(quad_count(V, F, h), tpq), tpq


def wants_working_mesh(n_faces: int, target: int, working_mesh: str) -> bool:
    """Whether ``--working-mesh`` asks for a working mesh of ``target`` triangles: ``on`` when it
    has fewer than the input, ``auto`` when the input has more than ``AUTO_WORKING_RATIO`` times
    its triangles and more than ``AUTO_WORKING_MIN``."""
    return (working_mesh == "on" and n_faces > target) or (
        working_mesh == "auto" and n_faces > max(AUTO_WORKING_RATIO * target, AUTO_WORKING_MIN))


def _use_working_mesh(n_faces: int, target: int, working_mesh: str, progress: Progress) -> bool:
    """Whether to parameterize a working mesh of ``target`` triangles: asked for, worth it, or the
    only way the seamless solve fits in memory (else refused in one line)."""
    use = wants_working_mesh(n_faces, target, working_mesh)
    fits, need, have = check_memory(n_faces)
    if not fits and not use:
        if working_mesh == "off" or n_faces <= target:
            raise SolveError(refuse_line(n_faces, need, have, working_mesh))
        use = True
        progress.message(f"the seamless solve of {n_faces} triangles needs about {need / 2**30:.1f} GB, "
                         f"{have / 2**30:.1f} GB are available: using a working mesh")
    if use:
        fits, need, have = check_memory(target)
        if not fits:
            raise SolveError(refuse_line(target, need, have, "on"))
    return use


def _param_and_extract(V, F, power, progress: Progress, deadline, quad_options: dict, count=(None, 0)):
    """The map and its quads; with ``count = (asked, reruns)`` and a count asked for, calibrated to
    it (:func:`crosslift.quad.count.quads_for_count`)."""
    asked, reruns = count
    if asked is not None:
        opts = {k: v for k, v in quad_options.items() if k not in SIZE_OPTIONS}
        with progress.stage("parameterization and extraction") as st:
            param, q, rec = quads_for_count(V, F, power, int(asked), h=quad_options.get("h"), deadline=deadline,
                                            reruns=reruns, **opts)
            st["info"] = count_line(rec)
        return param, q
    with progress.stage("parameterization"):
        param = parameterize(V, F, power, deadline=deadline, **quad_options)
    with progress.stage("quad extraction") as st:
        q = extract_quads(param, deadline=deadline)
        st["info"] = f"{len(q.Q)} faces"
    return param, q


def record_count(param, q, asked):
    """``param.diagnostics["count"]``: the quads asked for and got in the end (small components
    included), the relative error and the tries of the calibration; the density used."""
    rec = dict(param.diagnostics.get("count") or {})
    rec.update(asked=None if asked is None else int(asked), got=int(len(q.Q)))
    rec["error"] = None if asked is None else (len(q.Q) - int(asked)) / int(asked)
    param.diagnostics["count"] = rec
    q.diagnostics["count"] = rec


def trouble_points(mesh: Mesh, q) -> np.ndarray:
    """(p, 3) quad vertices where ``q`` is not usable: on a quad boundary inside the input
    surface (holes) or on an edge of more than two quads."""
    k = len(q.Vq)
    bnd = boundary_vertices(q.Q, k)
    topo = edge_topology(mesh.F, len(mesh.V))
    if np.any(bnd) and np.any(topo.boundary):
        d2, _ = ClosestPoints(mesh.V, topo.edges[topo.boundary]).squared_distance(q.Vq[bnd])
        bnd[np.flatnonzero(bnd)[d2 <= (1e-9 * mesh.diagonal) ** 2]] = False
    e = np.sort(np.stack([q.Q, np.roll(q.Q, -1, axis=1)], -1).reshape(-1, 2), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    bad = np.zeros(k, dtype=bool)
    bad[uniq[count > 2].ravel()] = True
    return q.Vq[bnd | bad]


def feature_line_quads(mesh: Mesh, fr, progress: Progress, deadline: Deadline, quad_options: dict):
    """:func:`mesh_quads` holding the ``feature_edges`` of ``quad_options`` on quad edges.

    Feature lines closer than a quad collapse the map between them (holes, a non-manifold
    result). Then the feature edges within two quads of the trouble are let go and the map made
    again; if that is still not usable, none is held (the field still follows them). A warning
    says so: the flag never costs the result. Returns ``(param, quads)``.
    """
    param, q = mesh_quads(mesh.V, mesh.F, fr.power, progress, deadline=deadline, **quad_options)
    fe = quad_options.get("feature_edges")
    if fe is None or not len(fe) or quads_ok(q):
        return param, q
    fe = np.asarray(fe, dtype=np.int64).reshape(-1, 2)
    pts = trouble_points(mesh, q)
    keep = np.zeros(len(fe), dtype=bool)
    if len(pts):
        mid = 0.5 * (mesh.V[fe[:, 0]] + mesh.V[fe[:, 1]])
        keep = cKDTree(pts).query(mid)[0] > 2.0 * param.h
    for held in ([fe[keep]] if keep.any() else []) + [fe[:0]]:
        opts = dict(quad_options, feature_edges=held)
        p2, q2 = mesh_quads(mesh.V, mesh.F, fr.power, progress, deadline=deadline, **opts)
        if quads_ok(q2):
            progress.message(f"warning: holding all {len(fe)} feature-line edges on quad edges gave "
                             f"{'holes' if q.has_holes else 'a non-manifold mesh'} (feature lines closer than a "
                             f"quad?); {len(held)} are held, the others only guide the field; a finer --scale "
                             "or more --quads may keep them")
            p2.diagnostics["feature_edges_dropped"] = int(len(fe) - len(held))
            return p2, q2
    return param, q  # none is usable: the one asked for, written as broken


def quad_stages(mesh: Mesh, fr: FieldResult, progress: Progress | None = None, **quad_options):
    """Parameterization, extraction and metrics (Sec. 4.1); returns (param, quads, metrics).

    ``fr`` is anything with the ``power`` field of ``mesh``'s faces (a :class:`FieldResult`, or
    the :class:`crosslift.io.fieldfiles.FieldData` of a field file). One
    :class:`crosslift.progress.Deadline` of ``time_limit`` seconds covers the
    parameterization and the extraction (with its repair and relaxation loops).

    Raises
    ------
    TimeLimitError
        Past ``time_limit``.
    SolveError
        The extraction gave no quads (no usable result, exit 4).
    """
    progress = progress or Progress(quiet=True)
    quad_options = dict(quad_options)
    deadline = Deadline(quad_options.pop("time_limit", 600.0), progress, task="quad meshing",
                        hint="the field is kept; raise --time-limit or use a coarser --scale")
    keep_small = bool(quad_options.pop("keep_small_components", False))
    # the edges the field was constrained to (a field file records them) become quad edges
    features = getattr(fr, "feature_edges", None)
    if features is not None and len(features) and "feature_edges" not in quad_options:
        quad_options["feature_edges"] = features
    quad_options["vertex_density"] = painted_vertex_density(mesh, quad_options.pop("density", None))
    lines = quad_options.pop("feature_lines", None)
    if lines:
        # feature lines asked of the quads alone (a field made without them): quad edges too
        topo = edge_topology(mesh.F, len(mesh.V))
        pairs = topo.edges[feature_line_edges(mesh, lines, topo)]
        if quad_options.get("feature_edges") is not None:
            pairs = np.vstack([np.asarray(quad_options["feature_edges"], np.int64).reshape(-1, 2), pairs])
        quad_options["feature_edges"] = pairs
    plane = resolve_plane(mesh, quad_options.pop("symmetry", None), quad_options.pop("symmetry_tolerance", None),
                          progress)
    if plane is not None:
        param, q = counted_symmetric_quads(mesh, fr.power, plane, progress, deadline, keep_small, quad_options)
    else:
        sv = getattr(fr, "singular_vertices", None)
        if sv is not None and len(fr.power) == len(mesh.F):
            # the working mesh is checked against them (working_mesh_and_field)
            quad_options["field_singularities"] = len(sv)
        param, q = feature_line_quads(mesh, fr, progress, deadline, quad_options)
        quad_options = {k: v for k, v in quad_options.items() if k not in QUAD_ONLY_OPTIONS}
        q = small_components_stage(mesh, fr, q, param.h, keep_small, deadline, progress, quad_options)
    record_count(param, q, quad_options.get("target_quads"))
    if not len(q.Q):
        raise SolveError("the quad extraction gave no quads (the mesh is too small or too coarse for the "
                         "quad size); no usable result: try a finer --scale or a larger --quads")
    with progress.stage("metrics"):
        met = quad_metrics(q.Vq, q.Q, mesh.V, mesh.F)
    q.attributes = quad_attributes(mesh, q.Vq, q.Q)
    return param, q, met


def resolve_plane(mesh: Mesh, symmetry, tolerance: float | None, progress: Progress) -> MirrorPlane | None:
    """The mirror plane of ``--symmetry`` (None without it; a :class:`MirrorPlane` is taken as
    it is), said in one line. ``auto`` refuses when none fits; a plane asked for by axis is
    used however well it fits, with a warning past the tolerance (the quads then mirror the
    half on the positive side)."""
    if symmetry is None or isinstance(symmetry, MirrorPlane):
        return symmetry
    tolerance = DEFAULT_TOLERANCE if tolerance is None else float(tolerance)
    with progress.stage("mirror plane") as st:
        plane = mirror_plane(mesh.V, mesh.F, symmetry, tolerance)
        st["info"] = plane.label
    progress.message(f"mirror plane {plane.describe()}")
    if plane.error > tolerance:
        progress.message(f"warning: the mesh is not symmetric about {symmetry} (mirror error above the tolerance "
                         f"{100 * tolerance:.2g} %): the quads mirror its half on the + side")
    return plane


def symmetric_quads(mesh: Mesh, power, plane: MirrorPlane, progress: Progress, deadline, keep_small: bool,
                    quad_options: dict):
    """Mirror-symmetric quads (issue 15): the mesh cut along ``plane``, the quads of its +
    half (the symmetric field, :func:`crosslift.field.symmetry.half_field`; the plane is a
    boundary, so an iso-line of the map) mirrored and welded on the plane
    (:func:`crosslift.quad.symmetry.mirror_quads`). The quad size is the whole mesh's. Returns
    (param of the half, QuadMesh of the whole)."""
    h = quad_options.get("h")
    if h is None:
        h = target_edge_length(mesh.V, mesh.F, quad_options.get("scale"), quad_options.get("target_quads"))
    with progress.stage("mirror cut") as st:
        half = cut_along_plane(mesh.V, mesh.F, plane)
        hp = half_field(mesh.V, mesh.F, power, half, plane.point, plane.normal)
        st["info"] = f"{len(half.F)} triangles on the + side, {len(half.plane_edges)} edges on the plane"
    opts = {k: v for k, v in quad_options.items() if k not in SIZE_OPTIONS + ("feature_edges",)}
    if quad_options.get("feature_edges") is not None:
        # the input's feature edges on the + side, in the half's vertices (the mirror copies them)
        opts["feature_edges"] = half.map_edges(quad_options["feature_edges"])
    if opts.get("vertex_density") is not None:
        # a painted density at the half's vertices: that of the nearest input vertex (the cut adds
        # vertices on the plane)
        opts["vertex_density"] = np.asarray(opts["vertex_density"])[cKDTree(mesh.V).query(half.V)[1]]
    # the count is the whole mesh's through h (no calibration on the half: it would count half)
    param, q = mesh_quads(half.V, half.F, hp, progress, deadline=deadline, h=h, **opts)
    opts = {k: v for k, v in opts.items() if k not in QUAD_ONLY_OPTIONS}
    q = small_components_stage(Mesh(half.V, half.F), FieldResult(hp, None, None), q, param.h, keep_small,
                               deadline, progress, opts)
    with progress.stage("mirror quads") as st:
        # boundary vertices of the half within half a quad of the plane chain belong on it (a
        # working mesh leaves them near it); two quads, the reach of the extraction's snapping
        # onto the boundary, merged distinct vertices on the cow at 500 quads
        q = mirror_quads(q, plane, mesh.V, mesh.F, half.parent, tol=0.5 * param.h,
                         plane_segments=half.V[half.plane_edges], other_segments=half.V[half.other_boundary])
        sym = q.diagnostics["symmetry"]
        st["info"] = f"{sym['plane_edges']} quad edges on the plane, mirror error {sym['quad_mirror_error']:.2g}"
    return param, q


def counted_symmetric_quads(mesh: Mesh, power, plane: MirrorPlane, progress: Progress, deadline, keep_small: bool,
                            quad_options: dict):
    """:func:`symmetric_quads`, with a count asked for (``target_quads``) calibrated to it over
    the whole mirrored mesh (:func:`crosslift.quad.count.calibrate_count`, ``count_reruns``
    reruns at most)."""
    asked = quad_options.get("target_quads")
    reruns = quad_options.get("count_reruns")
    reruns = COUNT_RERUNS if reruns is None else int(reruns)
    if asked is None or reruns <= 0:
        return symmetric_quads(mesh, power, plane, progress, deadline, keep_small, quad_options)
    h0 = quad_options.get("h") or target_edge_length(mesh.V, mesh.F, target_quads=int(asked))

    def make(edge):
        return symmetric_quads(mesh, power, plane, progress, deadline, keep_small, dict(quad_options, h=edge))

    param, q, rec = calibrate_count(make, int(asked), float(h0), deadline, reruns=reruns)
    progress.message(f"mirrored quads: {count_line(rec)}")
    return param, q


def symmetrize_field(mesh: Mesh, fr: FieldResult, plane: MirrorPlane, n: int = 4) -> FieldResult:
    """``fr`` with its field merged with its mirror image (the guidance of both sides), in place."""
    fr.power = symmetric_field(mesh.V, mesh.F, fr.power, plane.point, plane.normal, n)
    fr.face_dirs = field_directions(mesh.V, mesh.F, fr.power, n)
    fr.indices = vertex_indices(mesh.V, mesh.F, fr.power, n)
    fr.diagnostics["symmetry"] = plane.to_dict()
    return fr


def run(mesh_or_path, prior="geometry", out_dir=None, progress: Progress | None = None,
        quad: bool = True, quad_options: dict | None = None, prior_options: dict | None = None,
        report: bool = True, texture: str | None = None, config: dict | None = None,
        picture_resolution: int = 768, quad_format: str = "obj", **options) -> Result:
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
    quad_options : dict
        ``scale``, ``target_quads``, ``time_limit`` of :func:`crosslift.parameterization.parameterize`;
        ``adaptive`` (0 to 1, smaller quads where the curvature is high), ``density`` (a painted
        density: a file, ``"vertex-colors"`` or a per-vertex array,
        :func:`crosslift.quad.density.painted_vertex_density`) and ``count_reruns`` (the
        calibration of ``target_quads``, :func:`crosslift.quad.count.quads_for_count`).
    prior_options : dict
        Passed to the prior's constructor (e.g. ``reference=``, ``directory=``).
    report : bool
        Write report.html (with ``out_dir``).
    config : dict
        The parameters to record in the report.
    picture_resolution : int
        Pixels per view of field.png and the quad pictures. Their renders dominate the time of
        a small mesh: a 150-quad icosphere's run takes about 6.3 s at 768 px (the default) and
        0.6 s at 160 px.
    quad_format : str
        Format of the quad mesh in ``out_dir``: ``obj`` (``quads.obj``, the default), ``ply``,
        ``off``, or ``glb`` / ``gltf`` (triangles, with a note in the status: glTF has no quads).
    **options
        :class:`FieldOptions` fields.

    Raises
    ------
    CrossLiftError
        After writing what the stages before the failing one produced (and the report).
    """


    progress = progress or Progress(quiet=True)
    t0 = time.perf_counter()
    quads_name = "quads." + str(quad_format).lower().lstrip(".")
    check_output_format(quads_name, "the quad mesh (quad_format)")
    opts = FieldOptions.from_dict(options).validate()
    if isinstance(prior, str) and prior not in GEOMETRIC:
        prior = get_prior(prior, **(prior_options or {}))
    mesh = load_stage(mesh_or_path, texture, progress)
    quad_options = dict(quad_options or {})
    if quad:
        check_quad_size(mesh, **quad_options)
    # before the field: an input without a mirror plane is refused before the costly stages
    plane = resolve_plane(mesh, quad_options.get("symmetry"), quad_options.get("symmetry_tolerance"), progress)
    quad_options["symmetry"] = plane
    overlap = bool(quad_options.pop("overlap", True))
    if quad:
        # the working mesh of a large input is simplified in a second process during the field
        quad_options["ahead"] = working_mesh_ahead(mesh, dict(quad_options, overlap=overlap))
    try:
        return _run_stages(mesh, prior, opts, out_dir, progress, quad, quad_options, report, config,
                           picture_resolution, quads_name, t0, overlap)
    finally:
        if quad_options.get("ahead") is not None:
            quad_options["ahead"].cancel()


def _run_stages(mesh: Mesh, prior, opts: FieldOptions, out_dir, progress: Progress, quad: bool, quad_options: dict,
                report: bool, config, picture_resolution: int, quads_name: str, t0: float,
                overlap: bool = True) -> Result:
    """The stages of :func:`run` after the mesh is loaded and the quad options checked."""
    plane = quad_options.get("symmetry")
    stages: dict = {}
    cache = None
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
        if not isinstance(prior, str):
            cache = reuse_renders(mesh, opts, out_dir, stages, progress)
    gdir = os.path.join(out_dir, "guidance") if out_dir is not None else None
    fr = compute_field(mesh, prior, opts, gdir, progress, stages)
    if plane is not None:
        fr = symmetrize_field(mesh, fr, plane, opts.n)
    result = Result(mesh, fr, stages, out_dir=out_dir)
    writer = None
    if out_dir is not None:
        writer = _write_field_stage(result, opts, cache, progress, picture_resolution, background=quad and overlap)
    error = None
    try:
        if quad:
            _quad_stage(result, quad_options or {}, progress, picture_resolution, quads_name)
    except CrossLiftError as exc:
        error = exc
    finally:
        finish_field_writer(result, writer, progress)
    if error is not None:
        where = result.paths.get("field", "the returned Result")
        result.status.append((False, f"quad stage failed: {error}; the field is in {where}"))
    result.timings = dict(progress.timings, total=time.perf_counter() - t0)
    if out_dir is not None and "diagnostics" in result.paths:
        # every stage's time, the quad stages included (diagnostics.json was written after the field)

        fr.diagnostics["timings"] = dict(result.timings)
        if result.parameterization is not None and "working_mesh" in result.parameterization.diagnostics:
            fr.diagnostics["working_mesh"] = result.parameterization.diagnostics["working_mesh"]
        if result.parameterization is not None:
            fr.diagnostics["quad_count"] = result.parameterization.diagnostics.get("count")
            fr.diagnostics["quad_density"] = density_record(quad_options or {}, result.parameterization)
        write_json(result.paths["diagnostics"], fr.diagnostics)
    if out_dir is not None and report:
        parameters = config if config is not None else {"prior": getattr(prior, "name", prior), **asdict(opts)}
        result.paths["report"] = _write_report(result, parameters)
    if error is not None:
        error.result = result
        raise error
    return result


def density_record(quad_options: dict, param) -> dict:
    """What the quad density followed, for diagnostics.json: the adaptive size, the painting
    (a file name, ``vertex-colors``, an array or none) and the density range on the faces."""
    spec = quad_options.get("density")
    painted = None if spec is None else (spec if isinstance(spec, str) else
                                         os.fspath(spec) if isinstance(spec, os.PathLike) else "array")
    rng = param.diagnostics.get("density_range")
    return {"adaptive": float(quad_options.get("adaptive", 0.0) or 0.0), "painted": painted,
            "range": None if rng is None else [float(rng[0]), float(rng[1])]}


def load_stage(mesh_or_path, texture, progress: Progress) -> Mesh:
    """Read and validate the input mesh (a :class:`Mesh` is taken as it is)."""
    with progress.stage("load mesh") as st:
        mesh = mesh_or_path if isinstance(mesh_or_path, Mesh) else load_mesh(mesh_or_path, texture=texture)
        st["info"] = f"{mesh.n_vertices} vertices, {mesh.n_faces} faces" + (
            f"; repairs: {'; '.join(mesh.repairs)}" if mesh.repairs else "")
    return mesh


def _write_field_stage(result: Result, opts: FieldOptions, cache, progress: Progress, picture_resolution: int,
                       background: bool = False) -> Ahead | None:
    """Renders, the field files and their pictures; with ``background`` (and where that is safe)
    the field files are written by a second process while the quad stage runs, and the
    :class:`crosslift.background.Ahead` writing them is returned (:func:`finish_field_writer`)."""
    stages, out_dir = result.stages, result.out_dir
    result.field.diagnostics["repairs"] = list(result.mesh.repairs)
    if stages.get("render") is not None:
        # the renders are written on every run (an earlier run's pictures were removed with its
        # other outputs, io.outdir); only the ray cast itself is reused
        with progress.stage("write renders"):
            write_renders(out_dir, stages["render"])
            if cache is not None and not cache[2]:
                # the key of the cameras rendered (the line refinement may have changed some)
                save_rasters(cache[0], render_key(result.mesh, stages["render"].cameras),
                             [v.raster for v in stages["render"].views])
    # A forked child must not use a ray-casting thread pool its parent started (Embree's tasks do
    # not survive a fork): only a run that has cast no ray yet (the geometric priors) writes its
    # field files alongside; those runs have no per-view pictures either.
    if background and Raycaster.scenes_built == 0 and stages.get("guidance") is None:
        writer = Ahead(write_field_files, out_dir, result.mesh, result.field, stages, opts, picture_resolution)
        if writer.forked:
            progress.message("write field: in a second process, alongside the quad stage")
            return writer
    result.paths.update(write_field_outputs(out_dir, result.mesh, result.field, stages, opts, progress,
                                            picture_resolution))
    return None


def write_field_files(out_dir, mesh: Mesh, fr, stages: dict, opts: FieldOptions, picture_resolution: int):
    """``(paths, timings)`` of :func:`crosslift.outputs.write_field_outputs`, silently (the work
    of the field writer in a second process)."""
    quiet = Progress(quiet=True)
    paths = write_field_outputs(out_dir, mesh, fr, stages, opts, quiet, picture_resolution)
    return paths, quiet.timings


def finish_field_writer(result: Result, writer: Ahead | None, progress: Progress):
    """Wait for the field files written alongside the quad stage (:func:`_write_field_stage`)
    and take their paths; a failure there is raised here. Without a writer, nothing to do."""
    if writer is None:
        return
    paths, timings = writer.result()
    result.paths.update(paths)
    for name, seconds in timings.items():
        progress.record(name, seconds, "alongside the quad stage")


def _quad_stage(result: Result, quad_options: dict, progress: Progress, picture_resolution: int,
                quads_name: str = "quads.obj"):
    """The quad stages into ``result`` (and their files, the quad mesh as ``quads_name``, when it
    has an output folder)."""
    result.parameterization, result.quads, met = quad_stages(result.mesh, result.field, progress, **quad_options)
    result.metrics = met.to_dict()
    ok = quads_ok(result.quads) and met.is_pure_quad and met.is_manifold
    result.metrics["holes"] = bool(getattr(result.quads, "has_holes", False))
    stem, ext = os.path.splitext(quads_name)
    if "symmetry" in result.quads.diagnostics:
        result.metrics["symmetry"] = result.quads.diagnostics["symmetry"]
    result.status.append((ok, "pure quad, manifold" if ok else
                          "the quad mesh is not pure quad, not manifold or has holes (see "
                          f"metrics); written as {stem}_broken{ext}"))
    if result.out_dir is not None:
        result.paths.update(write_quad_outputs(result.out_dir, result.mesh, result.parameterization, result.quads,
                                               result.metrics, progress, picture_resolution=picture_resolution,
                                               quads_path=os.path.join(result.out_dir, quads_name)))
        if result.quads.diagnostics.get("format_note"):
            result.status.append((True, result.quads.diagnostics["format_note"]))


def _write_report(result: Result, parameters: dict) -> str:
    """report.html: every picture, the diagnostics, parameters, metrics, timings and status."""
    p = result.paths
    sections = {"views": p.get("views", []), "field": p.get("picture"), "quads": p.get("quads_picture"),
                "sj": p.get("sj"), "param": p.get("param"), "coverage": p.get("coverage"),
                "textured": p.get("textured"),
                "diagnostics": {k: v for k, v in result.field.diagnostics.items() if k not in ("views", "timings")},
                # metrics and files only of what is there (never an earlier run's or a missing mesh)
                "parameters": parameters, "metrics": result.metrics if p.get("quads") else None,
                "timings": result.timings, "status": result.status,
                "files": {k: v for k, v in p.items() if isinstance(v, str) and os.path.exists(v)}}
    name = os.path.basename(getattr(result.mesh, "source", None) or "mesh")
    return write_report(os.path.join(result.out_dir, "report.html"), f"CrossLift: {name}", sections)
