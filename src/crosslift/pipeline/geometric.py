"""The geometric priors' field stage: ``smooth`` (the smoothest field), ``curvature`` (the paper's
baseline) and ``geometry`` (the default: principal directions where the curvature is
anisotropic at the quad scale), on a decimated copy for large meshes."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

from crosslift.core.geometry import tangent_basis
from crosslift.core.topology import edge_topology
from crosslift.errors import InputError
from crosslift.field.constraints import Constraints, curvature_constraints, geometry_constraints, principal_curvatures
from crosslift.field.dipoles import cancel_close_dipoles
from crosslift.field.extrinsic import ExtrinsicSmoother
from crosslift.field.power_field import PowerFieldSolver
from crosslift.field.regions import drop_costly_regions, proxy_reference_index
from crosslift.field.singularities import index_geometry, vertex_indices
from crosslift.mesh.load import from_arrays
from crosslift.mesh.simplify import decimate
from crosslift.mesh.types import Mesh
from crosslift.pipeline.features import finish_field, hard_constraints
from crosslift.pipeline.options import FieldOptions
from crosslift.pipeline.results import FieldResult
from crosslift.progress import Progress
from crosslift.quad.size import target_edge_length
from crosslift.quad.working_mesh import carry_field_to_finer, quad_count

__all__ = ["geometric_field", "field_copy", "decimated_copy", "FIELD_COPY_TRIANGLES_PER_QUAD", "FIELD_COPY_MAX_SHARE"]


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
    # the cost in quads of the count asked for, where one is (geometry_region_quads), else of h
    hc = h if opts.geometry_region_quads is None else target_edge_length(solver.V, solver.F,
                                                                         target_quads=opts.geometry_region_quads)
    ch = drop_costly_regions(solver, c, g.weight, res, hc, opts.geometry_region_cost, opts.n,
                             reference_index=reference_index, **kw)
    weight = np.where(ch.dropped_faces, 0.0, g.weight)
    area = ch.costs.area / hc**2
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
        hf, hv, sharp = hard_constraints(mesh, opts, solver, diagnostics, progress, h)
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
        fr = finish_field(mesh, solver, res.field, opts, [], diagnostics, hf, sharp)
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
    inner = opts.with_options(field_proxy_faces=0)
    fr = geometric_field(copy, prior, inner, progress=progress, h=h)
    with progress.stage("field to input") as st:
        # what the input's sharp features and singularities need of it (no solve here)
        topo = edge_topology(mesh.F, mesh.n_vertices)
        frames = tangent_basis(mesh.V, mesh.F)
        geo = SimpleNamespace(topo=topo, index_geometry=index_geometry(mesh.V, mesh.F, topo, frames))
        power = carry_field_to_finer(copy.V, copy.F, fr.power, mesh.V, mesh.F, opts.n, frames=frames)
        diagnostics = dict(fr.diagnostics)
        diagnostics.update(faces=int(mesh.n_faces), field_copy_faces=int(copy.n_faces), sharp_edges=0)
        hf, hv, sharp = hard_constraints(mesh, opts, geo, diagnostics, Progress(quiet=True), h)
        if hf is not None and len(hf):
            power[hf] = hv
        st["info"] = f"{copy.n_faces} -> {mesh.n_faces} faces"
        out = finish_field(mesh, geo, power, opts, [], diagnostics, hf, sharp)
    diagnostics["timings"] = dict(progress.timings)
    return out
