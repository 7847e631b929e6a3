"""The package's house rules, checked on the source (the layer contract itself is import-linter's,
run by ``make test``): no private name crosses a module, imports sit at module top except at the
optional-dependency boundaries and in the front ends, and no function is too long to read at once."""

import ast
import os

import pytest

SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src", "crosslift")
# imported where used on purpose: optional extras, and the lazy package API of crosslift/__init__
OPTIONAL = {"torch", "diffusers", "transformers", "accelerate", "google", "openai", "cvxopt", "cholespy",
            "pypardiso", "qdldl",  # linsolve back ends (qdldl is required; without it SuperLU serves)
            "matplotlib", "yaml", "ray", "playwright", "psutil", "huggingface_hub", "safetensors",
            "sentencepiece", "bpy"}
# core dependencies imported where used: trimesh reads STL and glTF only, and its import is
# 0.6 s of every start (crosslift run on 213k triangles takes 20 s)
ON_DEMAND = {"trimesh"}
# front ends whose commands load their stage's modules on demand (a CLI start stays fast)
LAZY = ("cli", "__init__.py", "__main__.py", os.path.join("batch", "__init__.py"))
MAX_LINES = 80  # code lines of a function body, docstring excluded


def sources():
    for root, _, files in os.walk(SRC):
        for f in sorted(files):
            if f.endswith(".py"):
                path = os.path.join(root, f)
                yield os.path.relpath(path, SRC), ast.parse(open(path, encoding="utf-8").read())


def is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def test_no_private_name_is_imported_across_modules():
    bad = [f"{rel}:{n.lineno} {n.module}.{a.name}" for rel, tree in sources() for n in ast.walk(tree)
           if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("crosslift")
           for a in n.names if is_private(a.name)]
    assert not bad, bad


def test_no_private_attribute_of_another_module_is_used():
    bad = []
    for rel, tree in sources():
        modules = {a.asname or a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
                   for a in n.names if a.name.startswith("crosslift")}
        bad += [f"{rel}:{n.lineno} {n.value.id}.{n.attr}" for n in ast.walk(tree)
                if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id in modules
                and is_private(n.attr)]
    assert not bad, bad


def _in_import_error_guard(tree, node) -> bool:
    for t in ast.walk(tree):
        if isinstance(t, ast.Try) and any(node is b or node in ast.walk(b) for b in t.body):
            names = [h.type for h in t.handlers if h.type is not None]
            if any(isinstance(x, ast.Name) and x.id in ("ImportError", "ModuleNotFoundError") for x in names):
                return True
    return False


def test_imports_are_at_module_top_outside_optional_boundaries():
    bad = []
    for rel, tree in sources():
        if rel.startswith(LAZY[0] + os.sep) or rel in LAZY[1:]:
            continue
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for n in ast.walk(fn):
                if isinstance(n, (ast.Import, ast.ImportFrom)):
                    mod = n.names[0].name if isinstance(n, ast.Import) else (n.module or "")
                    if mod.split(".")[0] not in OPTIONAL | ON_DEMAND and not _in_import_error_guard(tree, n):
                        bad.append(f"{rel}:{n.lineno} {mod}")
    assert not bad, bad


def test_functions_are_short_enough_to_read_at_once():
    long = []
    for rel, tree in sources():
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)) and len(fn.body) > 1:
                first = fn.body[0]
                doc = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                start = first.end_lineno + 1 if doc else fn.body[0].lineno
                if fn.end_lineno - start + 1 > MAX_LINES and not fn.name.startswith("add_"):  # add_*: argparse
                    long.append(f"{rel}:{fn.lineno} {fn.name} ({fn.end_lineno - start + 1} lines)")
    assert not long, long


@pytest.mark.parametrize("package", ["core", "io", "mesh", "views", "field", "quad", "evaluate", "viz"])
def test_every_stage_package_has_tests_of_its_own(package):
    tests = os.path.join(os.path.dirname(os.path.abspath(__file__)), package)
    assert any(f.startswith("test_") for f in os.listdir(tests)), f"tests/{package}/ has no tests"
