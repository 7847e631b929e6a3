"""The quad stage (Sec. 4.1): the size checked, the feature edges held, the map and its quads
(on a mirrored half with ``--symmetry``), the count recorded and the metrics."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from crosslift.core.topology import edge_topology
from crosslift.errors import SolveError
from crosslift.evaluate.quality import quad_metrics
from crosslift.limits import check_quad_count, check_range
from crosslift.mesh.features import feature_line_edges
from crosslift.mesh.symmetry import MirrorPlane
from crosslift.mesh.types import Mesh
from crosslift.outputs import quads_ok
from crosslift.pipeline.mapping import MapInputs, broken_parts_stage, map_part, mesh_quads, small_components_stage
from crosslift.pipeline.options import QuadOptions
from crosslift.pipeline.symmetry import counted_symmetric_quads, resolve_plane
from crosslift.progress import Deadline, Progress
from crosslift.quad.attributes import quad_attributes
from crosslift.quad.density import painted_vertex_density
from crosslift.quad.relax import ClosestPoints
from crosslift.quad.repair import boundary_vertices
from crosslift.quad.size import estimated_quads

__all__ = ["quad_stages", "check_quad_size", "feature_line_quads", "record_count", "trouble_points", "quad_options"]


def quad_options(options: QuadOptions | dict | None = None, **old) -> QuadOptions:
    """``options`` as a :class:`QuadOptions` (a dict, or keywords by name, are converted; the
    old names work with a deprecation warning)."""
    if isinstance(options, QuadOptions) and not old:
        return options
    base = options.to_dict() if isinstance(options, QuadOptions) else dict(options or {})
    return QuadOptions.from_dict(dict(base, **old))


def check_quad_size(mesh: Mesh, options: QuadOptions | dict | None = None, **old) -> None:
    """Refuse, before any stage runs, a quad size that gives no quad or more than the machine holds
    (:func:`crosslift.limits.check_quad_count` on :func:`crosslift.quad.size.estimated_quads`), and
    a painted density or adaptive size that cannot be used."""
    opts = quad_options(options, **old)
    scale = 16.0 if opts.scale is None else opts.scale
    how = f"--quads {opts.quads}" if opts.quads is not None else f"--scale {scale:g}"
    check_quad_count(estimated_quads(mesh.V, mesh.F, opts.scale, opts.quads), how)
    check_range("adaptive", opts.adaptive)
    painted_vertex_density(mesh, opts.density)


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


def feature_line_quads(mesh: Mesh, fr, progress: Progress, deadline: Deadline, opts: QuadOptions,
                       inputs: MapInputs):
    """:func:`crosslift.pipeline.mapping.mesh_quads` holding ``inputs.feature_edges`` on quad edges.

    Feature lines closer than a quad collapse the map between them (holes, a non-manifold
    result). Then the feature edges within two quads of the trouble are let go and the map made
    again; if that is still not usable, none is held (the field still follows them). A warning
    says so: the flag never costs the result. Returns ``(param, quads)``.
    """
    param, q = mesh_quads(mesh.V, mesh.F, fr.power, progress, opts, deadline, inputs)
    fe = inputs.feature_edges
    if fe is None or not len(fe) or quads_ok(q):
        return param, q
    fe = np.asarray(fe, dtype=np.int64).reshape(-1, 2)
    pts = trouble_points(mesh, q)
    keep = np.zeros(len(fe), dtype=bool)
    if len(pts):
        mid = 0.5 * (mesh.V[fe[:, 0]] + mesh.V[fe[:, 1]])
        keep = cKDTree(pts).query(mid)[0] > 2.0 * param.h
    for held in ([fe[keep]] if keep.any() else []) + [fe[:0]]:
        retry = MapInputs(held, inputs.vertex_density, inputs.field_singularities, inputs.ahead, inputs.h,
                          inputs.first_h, inputs.working_cache, inputs.held_faces, inputs.map_memo)
        p2, q2 = mesh_quads(mesh.V, mesh.F, fr.power, progress, opts, deadline, retry)
        if quads_ok(q2):
            progress.message(f"warning: holding all {len(fe)} feature-line edges on quad edges gave "
                             f"{'holes' if q.has_holes else 'a non-manifold mesh'} (feature lines closer than a "
                             f"quad?); {len(held)} are held, the others only guide the field; a finer --scale "
                             "or more --quads may keep them")
            p2.diagnostics["feature_edges_dropped"] = int(len(fe) - len(held))
            return p2, q2
    return param, q  # none is usable: the one asked for, written as broken


def held_edges(mesh: Mesh, fr, opts: QuadOptions, feature_edges=None):
    """(k, 2) vertex pairs the quads hold on quad edges: ``feature_edges`` when given, else the
    edges the field was constrained to (a field file records them), and the feature lines asked
    of the quads alone; None when there are none."""
    pairs = feature_edges
    if pairs is None:
        features = getattr(fr, "feature_edges", None)
        pairs = features if features is not None and len(features) else None
    if opts.feature_lines:
        # feature lines asked of the quads alone (a field made without them): quad edges too
        topo = edge_topology(mesh.F, len(mesh.V))
        lines = topo.edges[feature_line_edges(mesh, opts.feature_lines, topo)]
        pairs = lines if pairs is None else np.vstack([np.asarray(pairs, np.int64).reshape(-1, 2), lines])
    return pairs


def quad_stages(mesh: Mesh, fr, progress: Progress | None = None, options: QuadOptions | dict | None = None, *,
                plane: MirrorPlane | None = None, ahead=None, feature_edges=None, first_h: float | None = None,
                working_cache: dict | None = None, map_memo=None, **old):
    """Parameterization, extraction and metrics (Sec. 4.1); returns (param, quads, metrics).

    Parameters
    ----------
    mesh : Mesh
    fr : FieldResult or FieldData
        Anything with the ``power`` field of ``mesh``'s faces (a :class:`FieldResult`, or the
        :class:`crosslift.io.fieldfiles.FieldData` of a field file).
    options : QuadOptions
        One :class:`crosslift.progress.Deadline` of ``time_limit`` seconds covers the
        parameterization and the extraction (with its repair and relaxation loops).
    plane : MirrorPlane, optional
        The mirror plane when already found (else from ``options.symmetry``).
    ahead : crosslift.background.Ahead, optional
        The working mesh being made in a second process.
    feature_edges : (k, 2) int64, optional
        Vertex pairs to hold on quad edges instead of the field's.
    first_h : float, optional
        The count calibration's first edge length (:class:`crosslift.pipeline.mapping.MapInputs`;
        not used with a mirror plane).
    working_cache : dict, optional
        Keeps the working mesh for the next call on the same mesh
        (:class:`crosslift.pipeline.mapping.MapInputs`).
    map_memo : crosslift.quad.memo.MapMemo, optional
        Keeps the map's matrix pieces for the next call on the same mesh, and uses those of an
        earlier map with the same singularities and cut (:class:`crosslift.pipeline.mapping.MapInputs`).
    **old
        Quad options by name (the keywords of earlier versions).

    Raises
    ------
    TimeLimitError
        Past ``time_limit``.
    SolveError
        The extraction gave no quads (no usable result, exit 4).
    """
    progress = progress or Progress(quiet=True)
    opts = quad_options(options, **old)
    deadline = Deadline(opts.time_limit, progress, task="quad meshing",
                        hint="the field is kept; raise --time-limit or use a coarser --scale")
    pairs = held_edges(mesh, fr, opts, feature_edges)
    density = painted_vertex_density(mesh, opts.density)
    plane = plane if plane is not None else resolve_plane(mesh, opts.symmetry, opts.symmetry_tolerance, progress)
    if plane is not None:
        inputs = MapInputs(feature_edges=pairs, vertex_density=density)
        param, q = counted_symmetric_quads(mesh, fr.power, plane, progress, deadline, opts, inputs)
    else:
        sv = getattr(fr, "singular_vertices", None)
        # the working mesh is checked against them (mapping.working_mesh_and_field)
        singular = len(sv) if sv is not None and len(fr.power) == len(mesh.F) else None
        strips = getattr(fr, "transition_faces", None)
        if strips is not None and len(fr.power) != len(mesh.F):
            strips = None
        inputs = MapInputs(feature_edges=pairs, vertex_density=density, field_singularities=singular, ahead=ahead,
                           first_h=first_h, working_cache=working_cache, held_faces=strips,
                           map_memo=map_memo)
        # the components far below one quad are left out of the map at once, and handled below
        part = map_part(mesh, fr.power, opts, density, progress)
        param, q = feature_line_quads(part.mesh, part, progress, deadline, opts, part.inputs(inputs))
        q = small_components_stage(mesh, fr.power, part.on_input(q), param.h, opts.keep_small_components, deadline,
                                   progress, opts)
        q = broken_parts_stage(mesh, fr.power, q, param.h, deadline, progress, opts)
    record_count(param, q, opts.quads)
    if not len(q.Q):
        raise SolveError("the quad extraction gave no quads (the mesh is too small or too coarse for the "
                         "quad size); no usable result: try a finer --scale or a larger --quads")
    with progress.stage("metrics"):
        met = quad_metrics(q.Vq, q.Q, mesh.V, mesh.F)
    q.attributes = quad_attributes(mesh, q.Vq, q.Q)
    return param, q, met
