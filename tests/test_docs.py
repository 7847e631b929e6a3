"""The documentation's own checks: the reference hook of ``make docs`` (docs/hooks/references.py)
finds dotted ``crosslift.*`` names and tells the ones that resolve from the ones that do not, and
the README stays an entry point with the whole command list."""

import importlib.util
import os

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def _hook():
    path = os.path.join(ROOT, "docs", "hooks", "references.py")
    spec = importlib.util.spec_from_file_location("docs_references_hook", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name, ok", [
    ("crosslift.field.power_field", True),                       # a module
    ("crosslift.field.power_field.PowerFieldSolver", True),      # an attribute of one
    ("crosslift.field.power_field.PowerFieldSolver.solve", True),
    ("crosslift.quad.seamless.parameterize", True),
    ("crosslift.parameterization.parameterize", False),           # a module that was renamed
    ("crosslift.field.power_field.NoSuchSolver", False),
])
def test_reference_resolution(name, ok):
    assert _hook().resolves(name) is ok


def test_reference_names_are_not_file_names():
    found = [m.group() for m in _hook().NAME.finditer(
        "see crosslift.views.cameras, not .crosslift.lock, blender/crosslift_blender or crosslift-0.1.0.zip")]
    assert found == ["crosslift.views.cameras"]


def test_broken_references_are_found_with_their_place(tmp_path):
    pkg = tmp_path / "src" / "crosslift"
    pkg.mkdir(parents=True)
    (pkg / "mod.py").write_text('"""Uses :func:`crosslift.core.geometry.tangent_basis`."""\n'
                                "# after crosslift.geometry.tangent_basis\n")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "page.md").write_text("# Page\n\n`crosslift.render.split_grid`\n")
    hook = _hook()
    refs = hook.references(tmp_path)
    assert ("src/crosslift/mod.py", 1, "crosslift.core.geometry.tangent_basis") in refs
    bad = [(f, line, n) for f, line, n in refs if not hook.resolves(n)]
    assert bad == [("src/crosslift/mod.py", 2, "crosslift.geometry.tangent_basis"),
                   ("docs/page.md", 3, "crosslift.render.split_grid")]


def test_readme_is_an_entry_point_with_every_command():
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    assert len(text.splitlines()) <= 250
    for command in ("info", "render", "field", "quad", "eval", "run", "batch", "demo", "studio"):
        assert f"\ncrosslift {command} " in text, command
    assert "make demo" in text and "make test" in text
