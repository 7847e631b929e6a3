"""Fixtures of the command-line tests."""

import pytest
from cli_helpers import write_obj
from quad.helpers import icosphere


@pytest.fixture
def sphere(tmp_path):
    """A 320-face icosphere as an OBJ file."""
    V, F = icosphere(2)
    return write_obj(tmp_path / "sphere.obj", V, F)
