"""The field stage of any prior: :func:`compute_field`."""

from __future__ import annotations

from crosslift.mesh.types import Mesh
from crosslift.pipeline.geometric import geometric_field
from crosslift.pipeline.guided import image_field
from crosslift.pipeline.options import FieldOptions
from crosslift.pipeline.results import FieldResult
from crosslift.priors import get_prior
from crosslift.priors.base import GEOMETRIC
from crosslift.progress import Progress

__all__ = ["compute_field"]


def compute_field(mesh: Mesh, prior, opts: FieldOptions | None = None, out_dir=None,
                  progress: Progress | None = None, stages: dict | None = None) -> FieldResult:
    """The cross field of ``mesh`` from a prior: a geometric one by name (``geometry``,
    ``curvature``, ``smooth``: :func:`crosslift.pipeline.geometric.geometric_field`) or an
    image prior (a :class:`crosslift.priors.base.Prior` or its name:
    :func:`crosslift.pipeline.guided.image_field`).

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
    return image_field(mesh, prior, opts, out_dir, progress, stages)
