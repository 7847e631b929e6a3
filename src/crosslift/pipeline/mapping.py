"""The map and its quads (Sec. 4.1): on the input, or on a working mesh where that pays, with a
count asked for calibrated, and the components smaller than a quad."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace

import numpy as np

from crosslift.background import Ahead, BackgroundError
from crosslift.core.geometry import face_areas
from crosslift.errors import CrossLiftError, InputError, SolveError
from crosslift.field.singularities import vertex_indices
from crosslift.mesh.types import Mesh
from crosslift.pipeline.options import WORKING_MESH, QuadOptions
from crosslift.progress import Deadline, Progress
from crosslift.quad.count import count_line, fallback_shares, is_broken, quads_for_count
from crosslift.quad.density import face_density_from_vertices, quad_density
from crosslift.quad.extract import extract_quads
from crosslift.quad.memo import MapMemo
from crosslift.quad.memory import check_memory, refuse_line
from crosslift.quad.quadmesh import append_quads, face_components, uncovered_components
from crosslift.quad.relax import ClosestPoints
from crosslift.quad.seamless import SIZE_UNIFORMITY, parameterize
from crosslift.quad.size import target_edge_length
from crosslift.quad.working_mesh import (
    TRIANGLES_PER_QUAD,
    project_to_surface,
    quad_count,
    simplify_mesh,
    transfer_field,
    tried_line,
    working_face_count,
)

__all__ = ["MapInputs", "MapPart", "map_part", "FAR_BELOW_QUAD", "mesh_quads",
           "small_components_stage", "working_mesh_ahead", "working_key", "working_cache_key",
           "wants_working_mesh", "AUTO_WORKING_RATIO", "AUTO_WORKING_MIN", "WORKING_EXTRA_SINGULARITIES"]

# the working mesh is made when the input has more than this many times its triangles and more
# than AUTO_WORKING_MIN faces: below that, simplifying saves little (the full path takes seconds)
# and the input is used as it is, bit-identical
AUTO_WORKING_RATIO = 2.0
AUTO_WORKING_MIN = 100_000
#: a working mesh may add this share of the field's singularities (and at least 8) before it is
#: made again with twice the triangles per quad
WORKING_EXTRA_SINGULARITIES = 0.1
#: a component whose quads (its area times the density, over h^2) come to less than this share of
#: one quad holds no cell of the map's grid, so it gets no quad, while its cut, seams and rounding
#: cost as much as a large component's (a thousand of them ran the whole time limit): it is left
#: out of the map, and then reported or meshed alone with the other components smaller than a quad
FAR_BELOW_QUAD = 0.5


@dataclass
class MapInputs:
    """What the map needs besides the :class:`QuadOptions`: data of this mesh and run.

    Attributes
    ----------
    feature_edges : (k, 2) int64 or None
        Vertex pairs held on quad edges.
    vertex_density : (n,) float64 or None
        Painted quads per area at the vertices (:func:`crosslift.quad.density.painted_vertex_density`).
    field_singularities : int or None
        The singular vertices of the field on this mesh: a working mesh that adds more than
        :data:`WORKING_EXTRA_SINGULARITIES` is made again with twice the triangles.
    ahead : crosslift.background.Ahead or None
        The working mesh being simplified in a second process (:func:`working_mesh_ahead`).
    h : float or None
        The quad edge length, where it is decided elsewhere (a mirrored half, a calibration);
        then the options' size is not used.
    first_h : float or None
        The first edge length the count calibration tries (``--quads``), where a solve of the
        same mesh and count before settled on it (the studio's re-solve): a field that changed
        a little lands within the tolerance at once, where ``sqrt(A / N)`` needs a rerun.
    working_cache : dict or None
        Keeps the working mesh made (by :func:`working_cache_key`) for the next run of the same
        mesh and size (the studio's re-solve: the simplification depends on the surface only).
    held_faces : (f,) int64 or None
        Faces of the input whose field the map's dipole removal keeps (the strips of
        :mod:`crosslift.field.transitions`); not used on a working mesh.
    map_memo : crosslift.quad.memo.MapMemo or None
        Keeps what a map's system matrix alone gives for the next map of the same mesh, and
        lends it to a map with the same singularities, cut and edge length (the studio's
        re-solve; bit-identical quads, :mod:`crosslift.quad.memo`).
    """

    feature_edges: np.ndarray | None = None
    vertex_density: np.ndarray | None = None
    field_singularities: int | None = None
    ahead: Ahead | None = None
    h: float | None = None
    first_h: float | None = None
    working_cache: dict | None = None
    held_faces: np.ndarray | None = None
    map_memo: MapMemo | None = None


@dataclass
class MapPart:
    """The faces the map is made on: the input's, or the input's less its components far below
    one quad (:func:`map_part`).

    Attributes
    ----------
    mesh : Mesh
        The part (the input itself when nothing is left out).
    power : (m,) complex128
        The field on its faces.
    faces, vertices : (m,) and (n,) int64 or None
        The input face (vertex) of each of its faces (vertices); None when it is the input.
    h : float or None
        The input's quad edge, which the part keeps (its own diagonal would give another size).
    left_out : int
        Components left out.
    """

    mesh: Mesh
    power: np.ndarray
    faces: np.ndarray | None = None
    vertices: np.ndarray | None = None
    h: float | None = None
    left_out: int = 0

    def inputs(self, inputs: MapInputs) -> MapInputs:
        """``inputs`` on the part's vertices (feature edges, painted density); the field's
        singularities are counted on the part again."""
        if self.vertices is None:
            return inputs
        new = np.full(int(self.vertices.max()) + 1, -1, dtype=np.int64)
        new[self.vertices] = np.arange(len(self.vertices))
        fe = inputs.feature_edges
        if fe is not None:
            fe = np.asarray(fe, dtype=np.int64).reshape(-1, 2)
            inside = np.all(fe <= self.vertices.max(), axis=1)
            fe = new[fe[inside]]
            fe = fe[np.all(fe >= 0, axis=1)]
        vd = None if inputs.vertex_density is None else np.asarray(inputs.vertex_density)[self.vertices]
        held = inputs.held_faces
        if held is not None and self.faces is not None:
            newf = np.full(int(self.faces.max()) + 1 if len(self.faces) else 0, -1, dtype=np.int64)
            newf[self.faces] = np.arange(len(self.faces))
            held = np.asarray(held, dtype=np.int64)
            held = newf[held[held < len(newf)]]
            held = held[held >= 0]
        return replace(inputs, feature_edges=fe, vertex_density=vd, field_singularities=None,
                       h=self.h if inputs.h is None else inputs.h, held_faces=held)

    def on_input(self, q):
        """The quads ``q`` of the part with ``vertex_face`` on the input's faces."""
        if self.faces is not None:
            vf = np.asarray(q.vertex_face, dtype=np.int64)
            q.vertex_face = np.where(vf >= 0, self.faces[np.maximum(vf, 0)], -1)
        return q


def map_part(mesh: Mesh, power, opts: QuadOptions, vertex_density=None,
             progress: Progress | None = None) -> MapPart:
    """The part of ``mesh`` the map is made on: all of it but the components far below one quad
    (:data:`FAR_BELOW_QUAD`), said in one line. The largest component always stays, so a mesh
    of components that are all far below a quad is mapped on one of them, not a thousand."""
    V, F = mesh.V, mesh.F
    label = face_components(F, len(V))
    if not len(label) or label.max() == 0:
        return MapPart(mesh, power)
    h = target_edge_length(V, F, opts.scale, opts.quads)
    density = quad_density(V, F, h, opts.adaptive, None if vertex_density is None else
                           face_density_from_vertices(V, F, vertex_density, h))
    area = face_areas(V, F) if density is None else face_areas(V, F) * density
    quads = np.bincount(label, weights=area) / h**2
    far = quads < FAR_BELOW_QUAD
    far[int(np.argmax(quads))] = False
    if not far.any():
        return MapPart(mesh, power)
    faces = np.flatnonzero(~far[label])
    used, Fp = np.unique(F[faces], return_inverse=True)
    if progress is not None:
        progress.message(f"{int(far.sum())} component(s) far below one quad (the quad edge is {h:.3g}) are left out "
                         "of the map")
    return MapPart(Mesh(V[used], Fp.reshape(-1, 3)), np.asarray(power)[faces], faces, used, h, int(far.sum()))


def map_options(opts: QuadOptions, h: float | None, feature_edges=None, density=None, sized: bool = True,
                held_faces=None) -> dict:
    """Keyword arguments of :func:`crosslift.quad.seamless.parameterize` (without ``deadline``).

    ``h`` replaces the options' size when given; ``sized=False`` leaves the size out (the count
    calibration sets it)."""
    kw: dict = {"curl_reduction": opts.curl_reduction, "feature_edges": feature_edges, "density": density}
    if held_faces is not None and len(held_faces):
        kw["held_faces"] = held_faces
    if opts.size_uniformity is not None:
        kw["size_uniformity"] = opts.size_uniformity
    if not sized:
        return kw
    if h is not None:
        kw["h"] = h
    else:
        kw.update(scale=opts.scale, target_quads=opts.quads)
    return kw


def mesh_quads(V, F, power, progress: Progress | None = None, options: QuadOptions | None = None,
               deadline: Deadline | None = None, inputs: MapInputs | None = None, **old):
    """Parameterization and extraction of a cross field, on a working mesh where that pays.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    power : (m,) complex128
    options : QuadOptions
        ``working_mesh``: ``auto`` (when the input has more than ``AUTO_WORKING_RATIO`` times the
        triangles the working mesh would have, and more than ``AUTO_WORKING_MIN``), ``on``
        (whenever it has fewer than the input) or ``off`` (see :mod:`crosslift.quad.working_mesh`);
        ``triangles_per_quad``, ``adaptive`` (:func:`crosslift.quad.density.curvature_density`),
        ``quads`` and ``count_reruns`` (:func:`crosslift.quad.count.quads_for_count`).
    inputs : MapInputs
        Feature edges, a painted density, the field's singularities, a working mesh made ahead
        and an edge length decided elsewhere.
    **old
        Quad options by name (the keywords of earlier versions).

    Returns
    -------
    (Parameterization, QuadMesh); the parameterization lives on the working mesh when one was
    used (``param.diagnostics["working_mesh"]`` says which), the quads on the input surface.
    """
    progress = progress or Progress(quiet=True)
    # the runtime inputs among the keywords of earlier versions
    given = {k: old.pop(k) for k in list(old) if k in MapInputs.__dataclass_fields__}
    inputs = replace(inputs or MapInputs(), **given)
    opts = options or QuadOptions()
    if old:
        opts = QuadOptions.from_dict(dict(opts.to_dict(), **old))
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    h, target, tpq = working_target(V, F, opts, inputs.h)
    density = quad_density(V, F, h, opts.adaptive, None if inputs.vertex_density is None else
                           face_density_from_vertices(V, F, inputs.vertex_density, h))
    # a painted density asks for large changes: the frame turns with it (quad.seamless.parameterize)
    adapt = density is not None and inputs.vertex_density is not None
    ahead = inputs.ahead
    wm = None
    use = use_working_mesh(len(F), target, opts.working_mesh, progress)
    if ahead is not None and (not use or ahead.key != working_key(V, F, target)):
        ahead.cancel()
        ahead = None
    if use:
        with progress.stage("working mesh") as st:
            closest = ClosestPoints(V, F)
            try:
                wm, power, tpq, st["info"] = working_mesh_and_field(V, F, power, target, tpq, ahead, closest,
                                                                    progress, inputs.field_singularities,
                                                                    inputs.working_cache)
            except CrossLiftError as exc:
                progress.message(f"no working mesh ({exc}); parameterizing the input")
                wm = None
    if wm is None:
        kw = map_options(opts, inputs.h, inputs.feature_edges, density, held_faces=inputs.held_faces)
        if inputs.map_memo is not None:
            kw["memo"] = inputs.map_memo
        return param_and_extract(V, F, power, progress, deadline, kw, opts, adapt, inputs.first_h)
    if inputs.feature_edges is not None and len(inputs.feature_edges):
        # vertex pairs of the input: the simplified mesh has other vertices
        progress.message("the sharp edges are not held as quad edges on the working mesh (--working-mesh off does)")
    if density is not None:
        # the density of the input face under each working face's centroid
        _, wf, _ = closest.closest_faces(wm.V[wm.F].mean(axis=1))
        density = density[wf]
    kw = map_options(opts, h, None, density)
    if inputs.map_memo is not None:
        kw["memo"] = inputs.map_memo
    param, q = param_and_extract(wm.V, wm.F, power, progress, deadline, kw, opts, adapt, inputs.first_h)
    param.diagnostics["working_mesh"] = {"faces": int(len(wm.F)), "vertices": int(len(wm.V)),
                                         "method": wm.method, "triangles_per_quad": tpq,
                                         "input_faces": int(len(F)), "rejected": list(wm.tried),
                                         "singularities": list(getattr(wm, "singularities", ()))}
    # onto the input surface: the quads describe the input, not its simplification
    q.Vq, q.vertex_face = project_to_surface(q.Vq, closest)
    q.diagnostics["working_mesh_faces"] = int(len(wm.F))
    return param, q


def working_mesh_and_field(V, F, power, target: int, tpq: float, ahead: Ahead | None, closest, progress: Progress,
                           field_singularities: int | None = None, cache: dict | None = None):
    """``(working mesh, its field, triangles per quad, stage note)``.

    The field carried to the working mesh must keep its singularities. On a smooth scan it
    does; on a surface faceted at the quad scale (a coarse model subdivided flat) the
    simplification spreads each crease's curvature over many small angle defects of both signs,
    and the field gets singularities there, which cost the quads. A working mesh that adds more
    than ``WORKING_EXTRA_SINGULARITIES`` of them (at least 8) is made once more with twice the
    triangles, when the input has them.
    """
    key = working_cache_key(V, F, target) if cache is not None else None
    if key is not None and key in cache:
        wm, alongside = cache[key], ", kept from the last run"
        if ahead is not None:
            ahead.cancel()
    else:
        wm, alongside = ahead_or_here(ahead, V, F, target, closest, progress)
        if key is not None:
            cache.clear()  # one mesh at a time
            cache[key] = wm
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


def working_cache_key(V, F, target: int) -> tuple:
    """The key of a working mesh in :attr:`MapInputs.working_cache`: a digest of the surface and
    the triangles asked for."""
    h = hashlib.sha1(np.ascontiguousarray(V, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(F, dtype=np.int64).tobytes())
    return (h.hexdigest(), int(target))


def working_key(V, F, target: int) -> tuple:
    """What a working mesh made ahead was made for (the mirrored half of ``--symmetry`` or a
    small component has other counts)."""
    return (len(V), len(F), int(target))


def working_mesh_ahead(mesh: Mesh, options: QuadOptions | dict, mirrored: bool = False,
                       cache: dict | None = None) -> Ahead | None:
    """Start simplifying ``mesh`` to its working mesh in a second process
    (:mod:`crosslift.background`) when the quad stage will use one, so that it is made while
    the field is computed; None when it will not (a small input, ``--working-mesh off``, a
    mirror plane (``mirrored``), whose half is parameterized, or ``overlap=False``)."""
    opts = QuadOptions.from_dict(options) if isinstance(options, dict) else options
    if not opts.overlap or mirrored or opts.symmetry is not None:
        return None
    if opts.working_mesh not in WORKING_MESH:
        return None  # refused with its message by mesh_quads
    _, target, _ = working_target(mesh.V, mesh.F, opts)
    if not wants_working_mesh(len(mesh.F), target, opts.working_mesh):
        return None
    if cache is not None and working_cache_key(mesh.V, mesh.F, target) in cache:
        return None  # kept from the last run (MapInputs.working_cache)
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


def working_target(V, F, opts: QuadOptions, h: float | None = None):
    """(quad edge length, triangles of the working mesh, triangles per quad), checked."""
    if opts.working_mesh not in WORKING_MESH:
        raise InputError(f"unknown working mesh mode '{opts.working_mesh}'; use one of {', '.join(WORKING_MESH)}")
    tpq = TRIANGLES_PER_QUAD if opts.triangles_per_quad is None else float(opts.triangles_per_quad)
    if not tpq > 0:
        raise InputError(f"--triangles-per-quad must be positive, got {opts.triangles_per_quad}")
    if h is None:
        h = target_edge_length(V, F, opts.scale, opts.quads)
    return h, working_face_count(quad_count(V, F, h), tpq), tpq


def wants_working_mesh(n_faces: int, target: int, working_mesh: str) -> bool:
    """Whether ``--working-mesh`` asks for a working mesh of ``target`` triangles: ``on`` when it
    has fewer than the input, ``auto`` when the input has more than ``AUTO_WORKING_RATIO`` times
    its triangles and more than ``AUTO_WORKING_MIN``."""
    return (working_mesh == "on" and n_faces > target) or (
        working_mesh == "auto" and n_faces > max(AUTO_WORKING_RATIO * target, AUTO_WORKING_MIN))


def use_working_mesh(n_faces: int, target: int, working_mesh: str, progress: Progress) -> bool:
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


def param_and_extract(V, F, power, progress: Progress, deadline, kw: dict, opts: QuadOptions, adapt: bool = False,
                      first_h: float | None = None):
    """The map (``kw``: :func:`map_options`) and its quads; with a count asked for
    (``opts.quads``), calibrated to it (:func:`crosslift.quad.count.quads_for_count`), from
    ``first_h`` when given (:class:`MapInputs`)."""
    if adapt:
        kw = dict(kw, adapt_field=True)
    if opts.quads is not None:
        sized = {k: v for k, v in kw.items() if k not in ("scale", "target_quads", "h")}
        with progress.stage("parameterization and extraction") as st:
            param, q, rec = quads_for_count(V, F, power, int(opts.quads), h=kw.get("h", first_h), deadline=deadline,
                                            reruns=opts.reruns, **sized)
            st["info"] = count_line(rec)
        return param, q
    # broken quads of even sizes are made again with less even ones (quad.count.map_and_quads),
    # each try as its two stages (the progress lines users, the Blender panel and the stop
    # signals watch for)
    rest = {k: v for k, v in kw.items() if k != "size_uniformity"}
    for share in fallback_shares(kw.get("size_uniformity", SIZE_UNIFORMITY), kw.get("curl_reduction", True)):
        with progress.stage("parameterization"):
            param = parameterize(V, F, power, deadline=deadline, size_uniformity=share, **rest)
        with progress.stage("quad extraction") as st:
            q = extract_quads(param, deadline=deadline)
            st["info"] = f"{len(q.Q)} faces"
        if not is_broken(q):
            break
    return param, q


def small_components_stage(mesh: Mesh, power, q, h: float, keep: bool, deadline, progress: Progress,
                           opts: QuadOptions):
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
    parts = []
    for faces, size in zip(small, sizes):
        used, Fc = np.unique(mesh.F[faces], return_inverse=True)
        try:
            pc = parameterize(mesh.V[used], Fc.reshape(-1, 3), np.asarray(power)[faces], h=size / 8,
                              deadline=deadline, curl_reduction=opts.curl_reduction)
            qc = extract_quads(pc, deadline=deadline)
        except (InputError, SolveError):
            continue
        if len(qc.Q):
            qc.vertex_face = faces[np.asarray(qc.vertex_face, dtype=np.int64)]
            parts.append(qc)
    progress.message(f"{what}: {len(parts)} meshed with smaller quads (--keep-small-components)")
    return append_quads(q, parts)


def unsized(opts: QuadOptions) -> QuadOptions:
    """``opts`` without a quad size (where the edge length is decided elsewhere)."""
    return replace(opts, scale=None, quads=None)
