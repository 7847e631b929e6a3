"""blender/build.py refuses GPL wheels: the extension bundles permissive, GPL-compatible ones only."""

import importlib.util
import os
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def load_build():
    spec = importlib.util.spec_from_file_location("crosslift_blender_build", os.path.join(ROOT, "blender", "build.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def wheel(tmp_path, name, *lines):
    path = tmp_path / f"{name}-1.0-py3-none-any.whl"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr(f"{name}-1.0.dist-info/METADATA", "Metadata-Version: 2.1\nName: x\n" + "\n".join(lines)
                   + "\n\nThe GNU GPL is mentioned in the description only.\n")
    return str(path)


def test_gpl_wheels_are_refused(tmp_path):
    build = load_build()
    ok = [wheel(tmp_path, "a", "License-Expression: MIT"), wheel(tmp_path, "b", "License: LGPL-2.1-or-later"),
          wheel(tmp_path, "c", "Classifier: License :: OSI Approved :: BSD License")]
    build.check_licences(ok)
    with pytest.raises(build.BuildError, match="GPL"):
        build.check_licences(ok + [wheel(tmp_path, "cvx", "License: GNU GPL version 3")])


def test_requirements_hold_no_gpl_package():
    names = [r.split("=")[0].split("<")[0].split(">")[0].strip().lower() for r in load_build().requirements()]
    assert "cvxopt" not in names and "cholespy" in names
