"""The small dataclasses the stages return: the renders, the directions, the field and the run."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from crosslift.mesh.types import Mesh

__all__ = ["RenderStage", "DirectionStage", "FieldResult", "Result"]


@dataclass
class RenderStage:
    """Cameras and what each view shows (crosslift.priors.ViewInputs per view)."""

    cameras: list
    views: list


@dataclass
class DirectionStage:
    directions: list  # ImageDirections per guidance image
    backprojected: list  # BackProjected per guidance image


@dataclass
class FieldResult:
    """The final cross field and what led to it.

    Attributes
    ----------
    power : (m,) complex128 unit power field
    face_dirs : (m, 3) float64 one direction of each face's cross
    indices : (n_vertices,) float64 singularity index per vertex (turns)
    view_fields : list of crosslift.field.per_view.ViewField (empty for geometric priors)
    diagnostics : dict
    view_weight : (m,) float64 or None
        Best ``w_view`` per face over the views that guide it (0: no guidance); None for the
        geometric priors.
    feature_edges : (k, 2) int64 or None
        Vertex pairs of the edges the field was hard-constrained to (sharp and artist-marked);
        the quad stage makes them quad edges. The creases of a faceted mesh, which constrain the
        field too but only guide the quads (``diagnostics["sharp_features"]["faceted_guides"]``,
        :func:`crosslift.field.sharp_chains.choose_sharp_edges`), are not among them.
    transition_faces : (f,) int64 or None
        The faces of the strips of singularity pairs by held rims
        (:mod:`crosslift.field.transitions`), which the map's dipole removal keeps.
    """

    power: np.ndarray
    face_dirs: np.ndarray
    indices: np.ndarray
    view_fields: list = field(default_factory=list)
    diagnostics: dict = field(default_factory=dict)
    hard_faces: np.ndarray | None = None
    view_weight: np.ndarray | None = None
    feature_edges: np.ndarray | None = None
    transition_faces: np.ndarray | None = None

    @property
    def singular_vertices(self) -> np.ndarray:
        return np.flatnonzero(self.indices != 0)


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
        :class:`crosslift.evaluate.quality.QuadMetrics` as a dict.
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
