"""The field stages of an image prior (Secs. 3.1-3.6): render, guidance, line spacing and
refinement, directions, back-projection, per-view and multi-view solves, coverage."""

from __future__ import annotations

import hashlib
import os
import warnings

import numpy as np
from scipy.spatial import cKDTree

from crosslift.core.geometry import face_areas
from crosslift.errors import CrossLiftWarning, ImageError, SolveError
from crosslift.evaluate.diagnosis import face_pixel_mean
from crosslift.field.backproject import back_project
from crosslift.field.directions import extract_directions, family_weights
from crosslift.field.line_spacing import line_spacing, resolved_spacing, spacing_map
from crosslift.field.multi_view import best_view_weight, multi_view_field, single_solve_field
from crosslift.field.per_view import image_space_view_field, per_view_field
from crosslift.field.power_field import PowerFieldSolver
from crosslift.field.ransac import ransac_views
from crosslift.mesh.types import Mesh
from crosslift.pipeline.features import finish_field, hard_constraints, transition_stage
from crosslift.pipeline.options import AUTO, FieldOptions
from crosslift.pipeline.results import FieldResult, RenderStage
from crosslift.progress import Progress
from crosslift.views.cache import CachedRaycaster, load_rasters, render_key
from crosslift.views.cameras import canonical_views, fibonacci_views, parse_up, scaled_camera, select_canonical
from crosslift.views.planning import closeup_camera, coverage_summary, enclosed_faces, face_view_weights, plan_views
from crosslift.views.raycast import Raycaster
from crosslift.views.render import render_views

__all__ = ["make_cameras", "render_stage", "guidance_stage", "line_spacing_stage", "line_scales", "refine_stage",
           "directions_stage", "backproject_stage", "per_view_stage", "multi_view_stage", "image_stages",
           "solve_stages", "use_ransac", "guided_view_weight", "coverage_line", "enclosed_stage", "reuse_renders",
           "image_field", "spacing_maps", "dense_faces", "closeup_stage", "FieldMemo"]


class FieldMemo:
    """What a solve of the same mesh and views with other guidance reuses (the studio's worker
    keeps one across its solves; ``stages["memo"]``): the field solver (its matrices and its
    last factorization, whose symbolic analysis the next one borrows), the faces no camera
    sees, and per guidance image, keyed by a digest of its pixels and of its view's camera,
    the line spacing, the kept directions, the back-projection and the per-view field. An
    image that did not change costs nothing; the others, and the multi-view solve, are redone,
    so the field is the one a fresh solve gives (bit for bit where nothing changed).

    Everything is dropped when the mesh, ``n`` or any field option changes.
    """

    def __init__(self) -> None:
        self.key: tuple | None = None
        self.solver: PowerFieldSolver | None = None
        self.mesh: str | None = None  # the digest of the mesh ``enclosed`` is of
        self.enclosed: np.ndarray | None = None
        self.images: dict = {}  # image key -> {stage name: result}
        self.renders: dict = {}  # render key (mesh and cameras) -> RenderStage read from the cache
        self.hits = 0
        self.misses = 0

    def start(self, mesh: Mesh, opts: FieldOptions) -> None:
        """Keep what is kept for this mesh and these options, else forget everything."""
        key = (mesh_digest(mesh), repr(sorted(opts.to_dict().items())))
        if key != self.key:
            self.key, self.solver, self.images = key, None, {}
        self.hits = self.misses = 0

    def solver_for(self, mesh: Mesh, n: int) -> PowerFieldSolver:
        if self.solver is None:
            self.solver = PowerFieldSolver(mesh.V, mesh.F, n)
        return self.solver

    def image_key(self, img: np.ndarray, raster) -> str:
        """A digest of a guidance image and of the camera and render it is read with."""
        h = hashlib.sha1(np.ascontiguousarray(img).tobytes())
        h.update(repr((img.shape, str(img.dtype))).encode())
        cam = raster.camera
        h.update(np.ascontiguousarray(cam.world_to_camera, dtype=np.float64).tobytes())
        h.update(repr((cam.width, cam.height, float(cam.fx), float(cam.fy))).encode())
        h.update(np.ascontiguousarray(raster.face_id).tobytes())
        return h.hexdigest()

    def entry(self, key: str) -> dict:
        return self.images.setdefault(key, {})

    def prune(self, keys) -> None:
        """Forget the images not among ``keys`` (the last solve's), so memory stays bounded."""
        keep = set(keys)
        self.images = {k: v for k, v in self.images.items() if k in keep}


def _memo_keys(memo: FieldMemo | None, guidance, render: RenderStage) -> list:
    if memo is None:
        return [None] * len(guidance.images)
    return [memo.image_key(img, render.views[v].raster) for img, v in zip(guidance.images, guidance.view)]


def _memoized(memo: FieldMemo | None, key, stage: str, make):
    """``make()``, or what it gave for image ``key`` before (``memo`` None: always ``make()``)."""
    if memo is None or key is None:
        return make()
    e = memo.entry(key)
    if stage not in e:
        memo.misses += 1
        e[stage] = make()
    else:
        memo.hits += 1
    return e[stage]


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


def line_spacing_stage(guidance, render: RenderStage, opts: FieldOptions, memo: FieldMemo | None = None) -> dict:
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
    for img, v, key in zip(guidance.images, guidance.view, _memo_keys(memo, guidance, render)):
        view = render.views[v]

        def measure(img=img, view=view):
            ls = line_spacing(img, view.raster.mask)
            return ls.densest(0.1), ls.dense_share(need)

        q, share = _memoized(memo, key, "line spacing", measure)
        rows.append({"view": view.name, "spacing_px": q, "dense_share": share,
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


def spacing_maps(guidance, render: RenderStage, known: dict | None = None) -> dict:
    """Per-pixel line spacing (:func:`crosslift.field.line_spacing.spacing_map`) of every guidance
    image as drawn, by image index; ``known`` maps (view name, width) to maps already measured."""
    known = known or {}
    out = {}
    for k, (img, v) in enumerate(zip(guidance.images, guidance.view)):
        r = render.views[v].raster
        key = (render.views[v].name, int(r.camera.width))
        out[k] = known[key] if key in known else spacing_map(line_spacing(img, r.mask), r.mask.shape)
    return out


def dense_faces(mesh: Mesh, render: RenderStage, guidance, maps: dict, need: float):
    """Faces whose lines are too dense in their best view (largest ``w_view``): (m,) bool, and
    their line spacing in world units there (spacing in pixels times depth over focal length)."""
    m = mesh.n_faces
    best = np.zeros(m)
    px = np.full(m, np.inf)
    world = np.full(m, np.inf)
    rc = Raycaster(mesh.V, mesh.F)
    for k, v in enumerate(guidance.view):
        view = render.views[v]
        r = view.raster
        w = face_view_weights(mesh.V, mesh.F, r.camera, rc)
        s = face_pixel_mean(r.face_id, np.where(np.isfinite(maps[k]), maps[k], 1e6), m)
        z = face_pixel_mean(r.face_id, r.depth, m)
        better = (w > best) & np.isfinite(s)
        best[better] = w[better]
        px[better] = s[better]
        world[better] = s[better] * z[better] / r.camera.fx
    return px < need, world


def closeup_stage(mesh: Mesh, prior, render: RenderStage, guidance, opts: FieldOptions, out_dir,
                  progress: Progress, maps: dict):
    """Close-up views of the regions whose lines are still too dense in their best view, each
    framed so that its lines come out ``resolved_spacing`` apart (at most ``opts.dense_closeups``
    views; the prior draws them). Ours (issue 31): the line refinement scales whole views and hits
    the pixel cap on dense layouts; a close-up spends pixels only where the lines need them.

    Returns (render, guidance, record)."""
    need = resolved_spacing(opts.structure_window)
    # 0.9: the tile spacings scatter by a few per cent; lines just at the limit need no view
    dense, world = dense_faces(mesh, render, guidance, maps, 0.9 * need)
    area = face_areas(mesh.V, mesh.F)
    record = {"dense_area": float(area[dense].sum() / max(area.sum(), 1e-300)), "closeups": []}
    if not dense.any() or int(opts.dense_closeups) <= 0:
        return render, guidance, record
    c = mesh.V[mesh.F].mean(axis=1)
    rc = Raycaster(mesh.V, mesh.F)
    left = dense.copy()
    cams = []
    while left.any() and len(cams) < int(opts.dense_closeups):
        idx = np.flatnonzero(left)
        # the frame that makes a face's lines `need` pixels apart covers this radius of surface
        radius = 0.5 * 0.9 * opts.resolution * np.maximum(world[idx], 1e-12) / need
        tree = cKDTree(c[idx])
        # greedy: the centre whose frame holds the most dense faces still left (of up to 2000 tried)
        trial = np.arange(0, len(idx), max(1, len(idx) // 2000))
        held = tree.query_ball_point(c[idx[trial]], radius[trial], return_length=True)
        seed = idx[trial[int(np.argmax(held))]]
        near = idx[tree.query_ball_point(c[seed], radius[np.searchsorted(idx, seed)])]
        left[near] = False
        if area[near].sum() < 0.002 * area.sum():
            continue  # too small to be worth a view
        cam = closeup_camera(mesh.V, mesh.F, near, f"dense{len(cams):02d}", opts.resolution, parse_up(opts.up), rc,
                             from_surface=True)
        if cam is not None:
            cams.append(cam)
            record["closeups"].append({"name": cam.name, "faces": int(len(near)),
                                       "area": float(area[near].sum() / area.sum())})
    if not cams:
        return render, guidance, record
    with progress.stage("close-ups of dense lines") as st:
        fresh = render_views(mesh, cams, raycaster=rc)
        render = RenderStage(list(render.cameras) + cams, list(render.views) + list(fresh))
        guidance = guidance_stage(prior, render, out_dir)
        st["info"] = f"{len(cams)} views"
    return render, guidance, record


def directions_stage(guidance, render: RenderStage, opts: FieldOptions, memo: FieldMemo | None = None,
                     maps: dict | None = None) -> list:
    """Kept per-pixel directions of every guidance image (Sec. 3.2); ``maps``: the images'
    :func:`spacing_maps` when already measured."""

    out = []
    need = resolved_spacing(opts.structure_window)

    def one(k, img, r):
        dense = None
        if opts.fine_window:
            # the line spacing of the image as drawn (after any refinement), per pixel
            sm = maps[k] if maps is not None and k in maps else spacing_map(line_spacing(img, r.mask), r.mask.shape)
            dense = sm < need
        return extract_directions(img, r.mask, r.depth, r.camera.fx, opts.magnitude_threshold,
                                  opts.coherence_threshold, opts.structure_window, opts.silhouette_px,
                                  fine_window=opts.fine_window, dense=dense)

    for k, (img, v, key) in enumerate(zip(guidance.images, guidance.view, _memo_keys(memo, guidance, render))):
        r = render.views[v].raster
        out.append(_memoized(memo, key, "directions", lambda k=k, img=img, r=r: one(k, img, r)))
    return out


def backproject_stage(mesh: Mesh, render: RenderStage, guidance, directions, basis=None,
                      memo: FieldMemo | None = None, opts: FieldOptions | None = None, prior=None) -> list:
    """Tangent-space directions and weights of every kept pixel (Sec. 3.3), each line family of a
    neighbourhood weighted alike when ``opts.balance_families`` is on and the prior draws a quad
    layout (``prior.draws_layout``; :func:`crosslift.field.directions.family_weights`)."""

    layout = bool(getattr(prior, "draws_layout", True))
    sigma = float(opts.balance_families) if opts is not None and layout else 0.0
    n = opts.n if opts is not None else 4

    def one(d, v):
        return back_project(mesh.V, mesh.F, render.views[v].raster, d, basis=basis,
                            pixel_weights=family_weights(d, sigma, n) if sigma > 0 else None)

    keys = _memo_keys(memo, guidance, render)
    return [_memoized(memo, key, "back-projection", lambda d=d, v=v: one(d, v))
            for d, v, key in zip(directions, guidance.view, keys)]


def per_view_stage(solver: PowerFieldSolver, render: RenderStage, guidance, backprojected,
                   opts: FieldOptions, directions=None, memo: FieldMemo | None = None) -> list:
    """Per-view fields F^b (Sec. 3.5), or the image-space ablation's per-view fields."""

    out = []
    keys = _memo_keys(memo, guidance, render)
    for k, (bp, v) in enumerate(zip(backprojected, guidance.view)):
        r = render.views[v].raster
        if opts.interpolation == "image":
            make = lambda r=r, k=k, v=v: image_space_view_field(solver, r, directions[k], view=v)  # noqa: E731
        else:
            make = lambda r=r, bp=bp, v=v: per_view_field(  # noqa: E731
                solver, r.visible_faces(solver.m), bp, r.camera.position, view=v,
                lambda_s=opts.lambda_s, lambda_c=opts.lambda_c)
        # the view index is part of the field (and of its key only through the camera)
        vf = _memoized(memo, keys[k], f"per-view solve {v}", make)
        out.append(vf)
    if memo is not None:
        memo.prune(keys)
    return out


def use_ransac(opts: FieldOptions, prior=None) -> bool:
    """Whether the multi-view solve runs view RANSAC: ``opts.ransac`` when given, else ("auto")
    the prior's ``view_ransac`` (on for the generative priors, whose views can disagree: measured
    in ``benchmarks/README.md``, "Alignment: causes", it costs nothing when they agree)."""
    if opts.ransac != AUTO:
        return bool(opts.ransac)
    return bool(getattr(prior, "view_ransac", False))


def multi_view_stage(solver: PowerFieldSolver, view_fields: list, opts: FieldOptions,
                     hard=(None, None), ransac: bool | None = None):
    """Multi-view solve (Sec. 3.6), with view RANSAC when asked (``ransac``; None: ``opts.ransac``
    with "auto" as off); returns (power, info)."""

    lc = opts.lambda_c if opts.lambda_c_multi is None else opts.lambda_c_multi
    kw = dict(lambda_s=opts.lambda_s, lambda_c=lc, hard_faces=hard[0], hard_values=hard[1])
    info: dict = {}
    if ransac is None:
        ransac = use_ransac(opts)
    if ransac:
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
    memo = stages.get("memo")
    with progress.stage("line spacing") as st:
        spacing = line_spacing_stage(guidance, render, opts, memo)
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
    maps = None
    if spacing["dense"] and refine and getattr(prior, "redraws", True) and int(opts.dense_closeups) > 0:
        maps = spacing_maps(guidance, render)
        n_before = len(guidance.images)
        render, guidance, spacing["closeups"] = closeup_stage(mesh, prior, render, guidance, opts, out_dir,
                                                              progress, maps)
        stages["render"] = render
        if len(guidance.images) != n_before:  # the prior drew every view again: measure the new ones
            known = {(render.views[v].name, int(render.views[v].raster.camera.width)): maps[k]
                     for k, v in enumerate(guidance.view[:n_before])}
            maps = spacing_maps(guidance, render, known)
    stages["guidance"] = guidance
    with progress.stage("directions") as st:
        dirs = directions_stage(guidance, render, opts, memo, maps)
        st["info"] = f"{sum(d.counts['kept'] for d in dirs)} pixels kept"
    stages["directions"] = dirs
    with progress.stage("back-projection"):
        bps = backproject_stage(mesh, render, guidance, dirs, basis, memo, opts, prior)
    stages["backprojected"] = bps
    stages["line_spacing"] = {k: v for k, v in spacing.items() if k != "summary"}
    return render, guidance, dirs, bps


def solve_stages(solver: PowerFieldSolver, render: RenderStage, guidance, dirs, bps, opts: FieldOptions,
                 hard, progress: Progress, diagnostics: dict, memo: FieldMemo | None = None,
                 ransac: bool | None = None):
    """The two-stage interpolation (Secs. 3.5 and 3.6), or the ablation ``opts.interpolation``
    names; guidance without any direction falls back to the smoothest field. Returns
    (per-view fields, power field)."""
    hf, hv = hard
    if sum(len(bp) for bp in bps) == 0:
        warnings.warn("the guidance images gave no usable directions (blank or featureless images?); "
                      "falling back to the smoothest field", CrossLiftWarning, stacklevel=2)
        progress.message("warning: no directions found in the guidance images; using the smoothest field")
        diagnostics["fallback"] = "smooth"
        return [], solver.solve(hard_faces=hf, hard_values=hv).field
    if opts.interpolation == "single":
        with progress.stage("single multi-view solve (ablation)"):
            return [], single_solve_field(solver, bps, opts.lambda_s, opts.lambda_c, hf, hv).field
    with progress.stage("per-view solves") as st:
        view_fields = per_view_stage(solver, render, guidance, bps, opts, dirs, memo)
        st["info"] = f"{len(view_fields)} views"
        if memo is not None:
            st["info"] += f", {memo.hits} results reused, {memo.misses} made"
    with progress.stage("multi-view solve") as st:
        power, info = multi_view_stage(solver, view_fields, opts, hard, ransac)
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
        look = render.views[v].raster.camera.position - c[f]
        look /= np.linalg.norm(look, axis=1, keepdims=True)
        best[f] = np.maximum(best[f], np.einsum("ij,ij->i", look, solver.normals[f]) ** 2)
    return best


def coverage_line(report: dict) -> str:
    """One line for people: where the guidance does not reach."""
    line = (f"coverage: {report['no_guidance']:.1%} of the area without guidance, {report['weak_guidance']:.1%} "
            f"weakly guided (best w_view < {report['weak_threshold']:g})")
    if report.get("enclosed"):
        line += (f"; {report['enclosed']:.1%} is enclosed (inside other parts, no camera sees it), "
                 f"{report['covered_visible']:.1%} of the rest is covered")
    return line


def enclosed_stage(mesh: Mesh, stages: dict) -> np.ndarray:
    """The faces no outside camera sees (:func:`crosslift.views.planning.enclosed_faces`), cast
    once per run and kept in ``stages["enclosed"]`` for the view planner and the coverage report."""
    memo = stages.get("memo")
    if stages.get("enclosed") is None or len(stages["enclosed"]) != mesh.n_faces:
        known = memo.enclosed if memo is not None and memo.mesh == mesh_digest(mesh) else None
        stages["enclosed"] = known if known is not None else enclosed_faces(mesh.V, mesh.F)
        if memo is not None:
            memo.mesh, memo.enclosed = mesh_digest(mesh), stages["enclosed"]
    return stages["enclosed"]


def mesh_digest(mesh: Mesh) -> str:
    """A digest of a mesh's vertices and faces."""
    h = hashlib.sha1(np.ascontiguousarray(mesh.V).tobytes())
    h.update(np.ascontiguousarray(mesh.F).tobytes())
    return h.hexdigest()


def reuse_renders(mesh: Mesh, opts: FieldOptions, out_dir, stages: dict, progress: Progress):
    """Put a previous run's renders into ``stages`` when the mesh and cameras are unchanged.

    Returns (cache path, key, reused?)."""


    cams = make_cameras(mesh, opts, stages.setdefault("view_plan", {}), enclosed_stage(mesh, stages))
    key = render_key(mesh, cams)
    path = os.path.join(out_dir, "views", "rasters.npz")
    memo = stages.get("memo")
    if memo is not None and key in memo.renders:
        stages["render"] = memo.renders[key]  # this worker's last solve's, unchanged
        return path, key, True
    rasters = load_rasters(path, key, mesh, cams)
    if rasters is None:
        stages["cameras"] = cams  # the render stage uses these instead of making them again
        return path, key, False
    stages["render"] = RenderStage(cams, render_views(mesh, cams, raycaster=CachedRaycaster(rasters)))
    if memo is not None:
        memo.renders = {key: stages["render"]}
    progress.message(f"reusing the renders of a previous run ({path})")
    return path, key, True


def image_field(mesh: Mesh, prior, opts: FieldOptions, out_dir=None, progress: Progress | None = None,
                stages: dict | None = None) -> FieldResult:
    """The field of an image prior (a :class:`crosslift.priors.base.Prior`), Secs. 3.1 to 3.6.

    ``stages``, when given, receives the intermediate results by stage name (render, guidance,
    directions, backprojected), for pictures and reports; a ``render`` (or ``cameras``) already
    there is used instead of rendering (or framing) again.
    """
    progress = progress or Progress(quiet=True)
    stages = {} if stages is None else stages
    memo = stages.get("memo")
    if memo is not None:
        memo.start(mesh, opts)
    solver = memo.solver_for(mesh, opts.n) if memo is not None else PowerFieldSolver(mesh.V, mesh.F, opts.n)
    render, guidance, dirs, bps = image_stages(mesh, prior, opts, out_dir, progress, stages,
                                               (solver.bx, solver.by, solver.normals))
    diagnostics: dict = {"prior": prior.name, "faces": int(solver.m), "interpolation": opts.interpolation,
                         "sharp_edges": 0, "line_spacing": stages.get("line_spacing", {})}
    # the guidance images decide the directions: a faceted mesh's creases are not pinned here
    # (measured on an artist wireframe: the field is further from the layout with them)
    hf, hv, sharp = hard_constraints(mesh, opts, solver, diagnostics, progress, faceted=False)
    view_fields, power = solve_stages(solver, render, guidance, dirs, bps, opts, (hf, hv), progress, diagnostics,
                                      memo, use_ransac(opts, prior))
    strips = transition_stage(mesh, solver, power, hf, hv, sharp, opts, diagnostics, progress)
    if strips is not None:
        # solved again with the strips by the rims held (crosslift.field.transitions)
        hf, hv = strips[0], strips[1]
        view_fields, power = solve_stages(solver, render, guidance, dirs, bps, opts, (hf, hv), progress,
                                          diagnostics, memo, use_ransac(opts, prior))
    diagnostics["views"] = _view_rows(solver, render, guidance, dirs, bps, view_fields)
    weight = guided_view_weight(solver, render, guidance, bps, view_fields)
    diagnostics["coverage_report"] = coverage_summary(mesh.V, mesh.F, weight, opts.coverage_threshold,
                                                      enclosed_stage(mesh, stages))
    if stages.get("view_plan"):
        diagnostics["view_plan"] = stages["view_plan"]
    progress.message(coverage_line(diagnostics["coverage_report"]))
    diagnostics["timings"] = dict(progress.timings)
    fr = finish_field(mesh, solver, power, opts, view_fields, diagnostics, hf, sharp)
    fr.view_weight = weight
    fr.transition_faces = None if strips is None else strips[2]
    return fr
