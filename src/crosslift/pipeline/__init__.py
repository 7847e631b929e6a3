"""The CrossLift pipeline, one function per stage of the paper's overview figure.

    render -> guidance -> directions -> back-projection -> per-view solve -> multi-view solve
           -> parameterization -> quad extraction -> metrics

Each stage takes the previous stage's result and returns a small dataclass
(:mod:`crosslift.pipeline.results`), so any stage can be called on its own:

- :mod:`~crosslift.pipeline.options`: every option as small typed objects (:class:`FieldOptions`
  in six groups, :class:`QuadOptions`, :class:`GuidanceOptions`), the one table the command line
  and config files are made from;
- :mod:`~crosslift.pipeline.guided`: the stages of an image prior (Secs. 3.1-3.6),
  :func:`image_field`;
- :mod:`~crosslift.pipeline.geometric`: the geometric priors (``geometry``, ``curvature``,
  ``smooth``), :func:`geometric_field`;
- :mod:`~crosslift.pipeline.field`: :func:`compute_field`, either of them;
- :mod:`~crosslift.pipeline.quads`, :mod:`~crosslift.pipeline.mapping` and
  :mod:`~crosslift.pipeline.symmetry`: the quad stage (Sec. 4.1);
- :mod:`~crosslift.pipeline.job`: :func:`run`, the whole job with its files and report.

Nothing here writes files but :func:`run` through :mod:`crosslift.outputs`. (No module is named
like a function this package exports, so that ``crosslift.pipeline.job`` and the others stay
reachable as modules.)
"""

from crosslift.pipeline.features import finish_field, hard_constraints
from crosslift.pipeline.field import compute_field
from crosslift.pipeline.geometric import (
    FIELD_COPY_MAX_SHARE,
    FIELD_COPY_TRIANGLES_PER_QUAD,
    decimated_copy,
    field_copy,
    geometric_field,
)
from crosslift.pipeline.guided import (
    backproject_stage,
    coverage_line,
    directions_stage,
    enclosed_stage,
    guidance_stage,
    guided_view_weight,
    image_field,
    image_stages,
    line_scales,
    line_spacing_stage,
    make_cameras,
    multi_view_stage,
    per_view_stage,
    refine_stage,
    render_stage,
    reuse_renders,
    solve_stages,
)
from crosslift.pipeline.job import load_stage, run, write_field_files
from crosslift.pipeline.mapping import (
    AUTO_WORKING_MIN,
    AUTO_WORKING_RATIO,
    MapInputs,
    mesh_quads,
    small_components_stage,
    wants_working_mesh,
    working_key,
    working_mesh_ahead,
)
from crosslift.pipeline.options import (
    AUTO,
    FIELD_PROXY_FACES,
    INTERPOLATIONS,
    SMOOTHNESS,
    WORKING_MESH,
    DirectionOptions,
    FeatureOptions,
    FieldOptions,
    GeometryOptions,
    GuidanceOptions,
    ProxyOptions,
    QuadOptions,
    SolveOptions,
    ViewOptions,
    parse_extra_views,
)
from crosslift.pipeline.quads import check_quad_size, feature_line_quads, quad_stages, record_count, trouble_points
from crosslift.pipeline.results import DirectionStage, FieldResult, RenderStage, Result
from crosslift.pipeline.symmetry import counted_symmetric_quads, resolve_plane, symmetric_quads, symmetrize_field
from crosslift.views.cameras import parse_up

__all__ = [
    # options
    "FieldOptions", "ViewOptions", "DirectionOptions", "SolveOptions", "FeatureOptions", "GeometryOptions",
    "ProxyOptions", "QuadOptions", "GuidanceOptions", "INTERPOLATIONS", "SMOOTHNESS", "WORKING_MESH", "AUTO",
    "FIELD_PROXY_FACES", "parse_extra_views", "parse_up",
    # results
    "RenderStage", "DirectionStage", "FieldResult", "Result",
    # the field stages
    "make_cameras", "render_stage", "guidance_stage", "line_spacing_stage", "line_scales", "refine_stage",
    "directions_stage", "backproject_stage", "per_view_stage", "multi_view_stage", "image_stages", "solve_stages",
    "guided_view_weight", "coverage_line", "enclosed_stage", "reuse_renders", "image_field", "geometric_field",
    "field_copy", "decimated_copy", "FIELD_COPY_TRIANGLES_PER_QUAD", "FIELD_COPY_MAX_SHARE", "hard_constraints",
    "finish_field", "compute_field",
    # the quad stage
    "quad_stages", "check_quad_size", "feature_line_quads", "record_count", "trouble_points", "mesh_quads",
    "MapInputs", "small_components_stage", "working_mesh_ahead", "working_key", "wants_working_mesh",
    "AUTO_WORKING_RATIO", "AUTO_WORKING_MIN", "resolve_plane", "symmetric_quads", "counted_symmetric_quads",
    "symmetrize_field",
    # the whole job
    "run", "load_stage", "write_field_files",
]
