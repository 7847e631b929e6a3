"""Mirror symmetry of the quad stage: the plane, the quads of one half mirrored and welded, and
the field merged with its mirror image."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from crosslift.core.geometry import field_directions
from crosslift.field.singularities import vertex_indices
from crosslift.field.symmetry import half_field, symmetric_field
from crosslift.mesh.symmetry import DEFAULT_TOLERANCE, MirrorPlane, cut_along_plane, mirror_plane
from crosslift.mesh.types import Mesh
from crosslift.pipeline.mapping import MapInputs, mesh_quads, small_components_stage, unsized
from crosslift.pipeline.options import QuadOptions
from crosslift.pipeline.results import FieldResult
from crosslift.progress import Progress
from crosslift.quad.count import calibrate_count, count_line
from crosslift.quad.size import target_edge_length
from crosslift.quad.symmetry import mirror_quads

__all__ = ["resolve_plane", "symmetric_quads", "counted_symmetric_quads", "symmetrize_field"]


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


def symmetric_quads(mesh: Mesh, power, plane: MirrorPlane, progress: Progress, deadline, opts: QuadOptions,
                    inputs: MapInputs):
    """Mirror-symmetric quads: the mesh cut along ``plane``, the quads of its + half (the
    symmetric field, :func:`crosslift.field.symmetry.half_field`; the plane is a boundary, so
    an iso-line of the map) mirrored and welded on the plane
    (:func:`crosslift.quad.symmetry.mirror_quads`). The quad size is the whole mesh's. Returns
    (param of the half, QuadMesh of the whole)."""
    h = inputs.h
    if h is None:
        h = target_edge_length(mesh.V, mesh.F, opts.scale, opts.quads)
    with progress.stage("mirror cut") as st:
        half = cut_along_plane(mesh.V, mesh.F, plane)
        hp = half_field(mesh.V, mesh.F, power, half, plane.point, plane.normal)
        st["info"] = f"{len(half.F)} triangles on the + side, {len(half.plane_edges)} edges on the plane"
    # the input's feature edges on the + side, in the half's vertices (the mirror copies them)
    fe = None if inputs.feature_edges is None else half.map_edges(inputs.feature_edges)
    vd = inputs.vertex_density
    if vd is not None:
        # a painted density at the half's vertices: that of the nearest input vertex (the cut adds
        # vertices on the plane)
        vd = np.asarray(vd)[cKDTree(mesh.V).query(half.V)[1]]
    # the count is the whole mesh's through h (no calibration on the half: it would count half)
    half_opts = unsized(opts)
    param, q = mesh_quads(half.V, half.F, hp, progress, half_opts, deadline,
                          MapInputs(feature_edges=fe, vertex_density=vd, h=h))
    q = small_components_stage(Mesh(half.V, half.F), hp, q, param.h, opts.keep_small_components, deadline,
                               progress, half_opts)
    with progress.stage("mirror quads") as st:
        # boundary vertices of the half within half a quad of the plane chain belong on it (a
        # working mesh leaves them near it); two quads, the reach of the extraction's snapping
        # onto the boundary, merged distinct vertices
        q = mirror_quads(q, plane, mesh.V, mesh.F, half.parent, tol=0.5 * param.h,
                         plane_segments=half.V[half.plane_edges], other_segments=half.V[half.other_boundary])
        sym = q.diagnostics["symmetry"]
        st["info"] = f"{sym['plane_edges']} quad edges on the plane, mirror error {sym['quad_mirror_error']:.2g}"
    return param, q


def counted_symmetric_quads(mesh: Mesh, power, plane: MirrorPlane, progress: Progress, deadline,
                            opts: QuadOptions, inputs: MapInputs):
    """:func:`symmetric_quads`, with a count asked for (``opts.quads``) calibrated to it over
    the whole mirrored mesh (:func:`crosslift.quad.count.calibrate_count`, ``count_reruns``
    reruns at most)."""
    asked = opts.quads
    if asked is None or opts.reruns <= 0:
        return symmetric_quads(mesh, power, plane, progress, deadline, opts, inputs)
    h0 = inputs.h or target_edge_length(mesh.V, mesh.F, target_quads=int(asked))

    def make(edge):
        return symmetric_quads(mesh, power, plane, progress, deadline, opts, replace(inputs, h=edge))

    param, q, rec = calibrate_count(make, int(asked), float(h0), deadline, reruns=opts.reruns)
    progress.message(f"mirrored quads: {count_line(rec)}")
    return param, q


def symmetrize_field(mesh: Mesh, fr: FieldResult, plane: MirrorPlane, n: int = 4) -> FieldResult:
    """``fr`` with its field merged with its mirror image (the guidance of both sides), in place."""
    fr.power = symmetric_field(mesh.V, mesh.F, fr.power, plane.point, plane.normal, n)
    fr.face_dirs = field_directions(mesh.V, mesh.F, fr.power, n)
    fr.indices = vertex_indices(mesh.V, mesh.F, fr.power, n)
    fr.diagnostics["symmetry"] = plane.to_dict()
    return fr
