"""The map and its quads (Sec. 4.1): on the input, or on a working mesh where that pays, with a
count asked for calibrated, and the components smaller than a quad."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace

import numpy as np

from crosslift.background import Ahead, BackgroundError
from crosslift.core.geometry import face_areas
from crosslift.core.topology import edge_topology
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
from crosslift.quad.quadmesh import QuadMesh, append_quads, check_quad_mesh, face_components, uncovered_components
from crosslift.quad.relax import ClosestPoints
from crosslift.quad.repair import boundary_vertices
from crosslift.quad.seamless import SIZE_UNIFORMITY, parameterize
from crosslift.quad.size import target_edge_length
from crosslift.quad.split import split_into_quads
from crosslift.quad.working_mesh import (
    TRIANGLES_PER_QUAD,
    project_to_surface,
    quad_count,
    simplify_mesh,
    transfer_field,
    tried_line,
    working_face_count,
)

__all__ = ["MapInputs", "MapPart", "map_part", "FAR_BELOW_QUAD", "mesh_quads", "broken_parts_stage",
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
#: a component the map gives no quads is split into quads from its triangles (3 per triangle,
#: then 4 per quad) only where that makes at most this many times its count (area / h^2)
SPLIT_OVER_COUNT = 1.5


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
    # components of a quad's area or more that the map still gave none: each mapped alone at the
    # quad size (a part the joint map collapsed), else, where its triangles are few enough,
    # split into quads (a lone triangle, whose three boundary sides no square grid follows)
    area = face_areas(mesh.V, mesh.F)
    big = [f for f in small if area[f].sum() >= h**2]
    small = [f for f in small if area[f].sum() < h**2]
    parts: list = []
    left: list = []
    n_split = 0
    for faces in big:
        used, Fc = np.unique(mesh.F[faces], return_inverse=True)
        Fc = Fc.reshape(-1, 3)
        qc, hc = _map_alone(mesh.V[used], Fc, np.asarray(power)[faces], h, deadline, opts)
        if qc is None:
            if 3 * len(faces) > SPLIT_OVER_COUNT * max(area[faces].sum() / h**2, 1.0):
                left.append(faces)
                continue
            qc = split_into_quads(mesh.V[used], Fc, h)
            n_split += 1
        qc.vertex_face = faces[np.asarray(qc.vertex_face, dtype=np.int64)]
        parts.append(qc)
    if big:
        quads_area = sum(area[f].sum() for f in big) / h**2
        progress.message(f"warning: {len(big)} component(s) of {quads_area:.0f} quads of area got no quads from the "
                         f"map: {len(parts) - n_split} mapped alone, {n_split} split into quads from their triangles "
                         f"(a lone triangle or strip, whose sides no square grid follows)"
                         + (f", {len(left)} left out" if left else ""))
        q = append_quads(q, parts) if len(q.Q) else (append_quads(parts[0], parts[1:]) if parts else q)
        q.diagnostics["split_components"] = n_split
        q.diagnostics["alone_components"] = len(parts) - n_split
    small += left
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


#: a part mapped on its own (a part the joint map tore or left out) is tried at the quad edge
#: over each of these, the first pure, manifold, hole-free result kept (finer quads there rather
#: than none); the finer tries only for parts of at most ALONE_REFINE_QUADS quads of area
ALONE_REFINE = (1, 2)
ALONE_REFINE_QUADS = 200


def _map_alone(V, F, power, h: float, deadline, opts: QuadOptions, refine: bool = True):
    """``(quads, edge length)`` of one part mapped on its own at the edge length ``h`` (or
    finer, :data:`ALONE_REFINE`) with the run's map options (sharp edges, the retry with less even
    sizes), or ``(None, finest edge length)`` where every try fails."""
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    count = 0.5 * float(np.linalg.norm(np.cross(e1, e2), axis=1).sum()) / h**2
    tries = ALONE_REFINE if refine and count <= ALONE_REFINE_QUADS else ALONE_REFINE[:1]
    for k in tries:
        try:
            _, qc = param_and_extract(V, F, power, Progress(quiet=True), deadline,
                                      map_options(unsized(opts), h / k, None, None), opts)
        except (InputError, SolveError):
            continue
        if len(qc.Q) and qc.is_manifold and not qc.has_holes:
            return qc, h / k
    return None, h / tries[-1]


def _quads_subset(q, keep: np.ndarray):
    """The quads ``keep`` (bool per quad) of ``q`` as a QuadMesh of their own vertices."""
    Q = q.Q[keep]
    used, inv = np.unique(Q, return_inverse=True)
    Qn = inv.reshape(-1, 4).astype(np.int64)
    chk = check_quad_mesh(Qn, len(used))
    vx = q.V_extracted[used] if q.V_extracted is not None else None
    vf = np.asarray(q.vertex_face)[used] if q.vertex_face is not None else None
    return QuadMesh(Vq=q.Vq[used], Q=Qn, is_pure_quad=len(Qn) > 0, is_manifold=bool(chk["manifold"]),
                    diagnostics=dict(q.diagnostics), vertex_face=vf, V_extracted=vx, has_holes=q.has_holes)


def hole_vertices_of(mesh: Mesh, Vq: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """(k,) bool: boundary vertices of the quads that lie on no input boundary (within 1e-6 of
    the diagonal): where the quads have a hole the input has not."""
    b = boundary_vertices(Q, len(Vq))
    if not b.any():
        return b
    topo = edge_topology(mesh.F, len(mesh.V))
    be = topo.edges[topo.boundary]
    if not len(be):
        return b
    diag = float(np.linalg.norm(mesh.V.max(0) - mesh.V.min(0)))
    d2, _ = ClosestPoints(mesh.V, be).squared_distance(Vq[b])
    out = np.zeros(len(Vq), dtype=bool)
    out[np.flatnonzero(b)[d2 > (1e-6 * diag) ** 2]] = True
    return out


def broken_parts_stage(mesh: Mesh, power, q, h: float, deadline, progress: Progress, opts: QuadOptions):
    """Parts (input components) whose quads have holes or are not manifold, made again each on
    its own at the quad size ``h`` (a part solved independently of the others, where the joint
    map tore it), or split into quads from its triangles where that fails and they are few
    (:data:`SPLIT_OVER_COUNT`: a low-poly model, whose map tore at a fan's centre or a concave
    corner); a part that neither mends keeps its quads. Said in one line."""
    if not len(q.Q) or (q.is_manifold and not q.has_holes) or q.vertex_face is None:
        return q
    label = face_components(mesh.F, len(mesh.V))
    one_part = label.max() == 0  # mapped alone already: only the split is left to try
    vf = np.asarray(q.vertex_face, dtype=np.int64)
    qpart = label[np.maximum(vf[q.Q], 0).max(axis=1)]
    holes = hole_vertices_of(mesh, q.Vq, q.Q)
    bad = set(np.unique(qpart[holes[q.Q].any(axis=1)]).tolist())
    if not q.is_manifold:
        for c in np.unique(qpart):
            if c not in bad and not check_quad_mesh(q.Q[qpart == c], len(q.Vq))["manifold"]:
                bad.add(int(c))
    if not bad:
        return q
    area = face_areas(mesh.V, mesh.F)
    mended, drop = [], np.zeros(len(q.Q), dtype=bool)
    n_split = 0
    for c in sorted(bad):
        faces = np.flatnonzero(label == c)
        used, Fc = np.unique(mesh.F[faces], return_inverse=True)
        Fc = Fc.reshape(-1, 3)
        qc = None if one_part else _map_alone(mesh.V[used], Fc, np.asarray(power)[faces], h, deadline, opts,
                                              refine=False)[0]
        if qc is None:
            if 3 * len(faces) > SPLIT_OVER_COUNT * max(area[faces].sum() / h**2, 1.0):
                continue
            qc = split_into_quads(mesh.V[used], Fc, h)
            n_split += 1
        qc.vertex_face = faces[np.asarray(qc.vertex_face, dtype=np.int64)]
        mended.append(qc)
        drop |= qpart == c
    if one_part:
        progress.message("warning: the map's quads have holes or are not manifold: "
                         + (f"split into quads from the {len(mesh.F)} triangles instead (a low-poly input)" if mended
                            else "kept as they are (too many triangles to split them into quads instead)"))
    else:
        progress.message(f"warning: {len(bad)} of {label.max() + 1} parts had holes or non-manifold quads from the "
                         f"joint map: {len(mended) - n_split} made again on their own, {n_split} split into quads "
                         f"from their triangles, {len(bad) - len(mended)} kept as they were")
    if not mended:
        return q
    kept = _quads_subset(q, ~drop)
    if len(kept.Q):
        kept.has_holes = bool(hole_vertices_of(mesh, kept.Vq, kept.Q).any())
        out = append_quads(kept, mended)
    else:
        out = append_quads(mended[0], mended[1:])
    out.diagnostics = dict(q.diagnostics, mended_parts=len(mended), mended_split=n_split)
    return out
