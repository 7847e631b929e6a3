"""The sharp edges, the artist's feature edges and the attribute feature lines as hard constraints
of the field, and the field result with its singularities."""

from __future__ import annotations

import numpy as np

from crosslift.core.geometry import field_directions
from crosslift.core.topology import edge_indices
from crosslift.field.constraints import edge_constraints
from crosslift.field.power_field import PowerFieldSolver
from crosslift.field.sharp_chains import choose_sharp_edges, release_forced_singularities
from crosslift.field.singularities import vertex_indices
from crosslift.field.transitions import transition_constraints
from crosslift.mesh.features import feature_line_edges
from crosslift.mesh.types import Mesh
from crosslift.pipeline.options import FieldOptions
from crosslift.pipeline.results import FieldResult
from crosslift.progress import Progress
from crosslift.quad.size import target_edge_length

__all__ = ["hard_constraints", "finish_field", "transition_stage"]


def hard_constraints(mesh: Mesh, opts: FieldOptions, solver: PowerFieldSolver, diagnostics: dict,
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


def transition_stage(mesh: Mesh, solver: PowerFieldSolver, power, hard_faces, hard_values, held_edges,
                     opts: FieldOptions, diagnostics: dict, progress: Progress):
    """The strips of singularity pairs by the closed held loops that ``power`` meets at an angle
    (:func:`crosslift.field.transitions.transition_constraints`), at the default quad size:
    ``(hard_faces, hard_values, strip_faces)`` with the loops' own constraints first, or None
    where no loop needs one (or ``rim_transitions`` is off). Said in one line and recorded in
    ``diagnostics["rim_transitions"]``."""
    if not opts.rim_transitions or opts.n != 4 or hard_faces is None or not len(held_edges):
        return None
    # the smoothest field of the loops' constraints alone: "along the loop" near it
    along = solver.solve(hard_faces=hard_faces, hard_values=hard_values).field
    h = target_edge_length(mesh.V, mesh.F)
    faces, values, info = transition_constraints(mesh.V, mesh.F, solver.topo, power, along, held_edges, h,
                                                 min_turn_deg=opts.rim_transition_angle)
    diagnostics["rim_transitions"] = info
    if not len(faces):
        return None
    new = ~np.isin(faces, hard_faces)
    n = sum(s["dislocations"] for s in info["sides"])
    turns = ", ".join(f"{s['turn_deg']:.0f}" for s in info["sides"] if s["dislocations"])
    progress.message(f"rim transitions: the field meets held rims at {turns} degrees; {n} singularity pairs "
                     "by them let the quads turn (--no-rim-transitions shears them instead)")
    return (np.concatenate([hard_faces, faces[new]]), np.concatenate([hard_values, values[new]]),
            np.unique(faces))


def finish_field(mesh, solver, power, opts, view_fields, diagnostics, hard_faces, hard_edges) -> FieldResult:
    idx = vertex_indices(mesh.V, mesh.F, power, opts.n, geometry=solver.index_geometry)
    diagnostics["singularities"] = {"positive": int((idx > 0).sum()), "negative": int((idx < 0).sum()),
                                    "index_sum": float(idx.sum())}
    return FieldResult(power, field_directions(mesh.V, mesh.F, power, opts.n), idx, view_fields,
                       diagnostics, hard_faces, feature_edges=solver.topo.edges[hard_edges])
