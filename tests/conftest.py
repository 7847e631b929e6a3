"""Test tree mirroring src/crosslift/; shared helpers (synthetic.py) live beside this file.

The larger meshes (bunny, fertility, woody, 3holes, ...) come from the shared mesh set, the folder
``shared/meshes`` beside the repository (``../shared/meshes`` from its root), or the folder named by
the environment variable ``CROSSLIFT_SHARED_MESHES``. The tests that need it take the
``shared_meshes`` fixture and are skipped, with the reason, where the folder is absent.
"""

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

SHARED_MESHES = Path(os.environ.get("CROSSLIFT_SHARED_MESHES")
                     or Path(__file__).resolve().parents[1].parent / "shared" / "meshes")


@pytest.fixture(scope="session")
def shared_meshes() -> Path:
    """The shared mesh folder; skips the test where it is absent."""
    if not SHARED_MESHES.is_dir():
        pytest.skip(f"../shared/meshes is absent (looked for {SHARED_MESHES}): this test needs the shared "
                    "test meshes (bunny, fertility, woody, 3holes, ...); put the shared set beside the "
                    "repository or name its folder in CROSSLIFT_SHARED_MESHES")
    return SHARED_MESHES


@pytest.fixture(params=["superlu", "qdldl", "cholmod"])
def solver_backend(request, monkeypatch):
    """Every solve (the field and the maps) on one back end: ``"auto"`` takes the first installed
    one of :data:`crosslift.core.linsolve.PREFERENCE`, so the test pins it there. Which back end
    is installed (the ``fast`` extra adds CHOLMOD) no longer decides what the test checks."""
    from crosslift.core import linsolve

    if request.param not in linsolve.available_backends():
        pytest.skip(f"the {request.param} back end is not installed")
    monkeypatch.setattr(linsolve, "PREFERENCE", (request.param,))
    monkeypatch.delenv("CROSSLIFT_SOLVER", raising=False)
    return request.param
