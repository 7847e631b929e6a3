"""CrossLift: feature-aligned cross fields and quad meshes guided by 2D images.

Implements "Look Both Ways Before You Cross: Lifting Cross Fields From 2D Visual Priors".
"""

__version__ = "0.1.0"

import sys

from crosslift.errors import CrossLiftError
from crosslift.mesh import Mesh, load_mesh

__all__ = ["CrossLiftError", "Mesh", "load_mesh", "run", "batch", "compute_field", "FieldOptions", "QuadOptions",
           "Result"]


def __getattr__(name):
    # the pipeline (and what it imports) loads on first use, keeping `import crosslift` light
    if name in ("run", "compute_field", "FieldOptions", "QuadOptions", "Result"):
        from crosslift import pipeline

        return getattr(pipeline, name)
    if name == "batch":
        # the package crosslift.batch, which is callable: crosslift.batch(inputs, out_dir, ...)
        import crosslift.batch  # noqa: F401 - the import makes the submodule

        return sys.modules["crosslift.batch"]
    raise AttributeError(f"module 'crosslift' has no attribute {name!r}")
