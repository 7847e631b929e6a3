"""One version: ``crosslift.__version__``, read by setuptools and the Blender build."""

import importlib.util
import os
import tomllib

import crosslift

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_version_has_one_source():
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as fh:
        pyproject = tomllib.load(fh)
    assert "version" not in pyproject["project"] and "version" in pyproject["project"]["dynamic"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "crosslift.__version__"}
    spec = importlib.util.spec_from_file_location("blender_build", os.path.join(ROOT, "blender", "build.py"))
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    assert build.version() == crosslift.__version__
