"""CrossLift: feature-aligned cross fields and quad meshes guided by 2D images.

Implements "Look Both Ways Before You Cross: Lifting Cross Fields From 2D Visual Priors".
"""

__version__ = "0.1.0"

import sys

from crosslift.errors import CrossLiftError

__all__ = ["CrossLiftError", "Mesh", "load_mesh", "run", "batch", "compute_field", "FieldOptions", "QuadOptions",
           "Result"]


def __getattr__(name):
    # the mesh and the pipeline (and what they import) load on first use, keeping `import
    # crosslift` light: `python -m crosslift` takes over the stop signals right after it
    if name in ("Mesh", "load_mesh"):
        from crosslift import mesh

        return getattr(mesh, name)
    if name in ("run", "compute_field", "FieldOptions", "QuadOptions", "Result"):
        from crosslift import pipeline

        return getattr(pipeline, name)
    if name == "batch":
        # the package crosslift.batch, which is callable: crosslift.batch(inputs, out_dir, ...)
        import crosslift.batch  # noqa: F401 - the import makes the submodule

        return sys.modules["crosslift.batch"]
    raise AttributeError(f"module 'crosslift' has no attribute {name!r}")
