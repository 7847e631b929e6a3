"""MkDocs hook: every dotted name ``crosslift.a.b`` in the sources and the pages must resolve.

It scans the docstrings and comments of ``src/crosslift/**/*.py``, the pages under ``docs/``
and the top-level ``README.md``, ``CHANGELOG.md`` and ``benchmarks/README.md`` for names of the
form ``crosslift.a.b[.c...]`` and fails the build (``mkdocs build --strict`` or not) with a
list of every one that names neither a module nor an attribute of one: the longest importable
prefix is imported with :mod:`importlib`, the rest looked up with ``getattr``. A reference to a
module that was renamed or removed thus breaks ``make docs`` instead of lingering in the text.

Run on its own: ``python docs/hooks/references.py`` prints the broken references and exits 1.
"""

from __future__ import annotations

import ast
import importlib
import io
import re
import sys
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
PAGES = ("README.md", "CHANGELOG.md", "benchmarks/README.md")
# not after a word character, a dot, a slash or a dash: ``.crosslift.lock`` and
# ``blender/crosslift_blender`` are file names, not references
NAME = re.compile(r"(?<![\w./-])crosslift(?:\.[A-Za-z_]\w*)+")


def _python_texts(path: Path):
    """Yield ``(line, text)`` for each comment and docstring of one source file."""
    source = path.read_text(encoding="utf-8")
    tokens = tokenize.generate_tokens(io.StringIO(source).readline)
    for tok in tokens:
        if tok.type == tokenize.COMMENT:
            yield tok.start[0], tok.string
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                yield body[0].lineno, body[0].value.value


def _page_texts(path: Path):
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        yield number, line


def references(root: Path = ROOT):
    """Every ``(file, line, name)`` found, ``file`` relative to ``root``."""
    found = []
    for path in sorted((root / "src" / "crosslift").rglob("*.py")):
        for line, text in _python_texts(path):
            for offset, chunk in enumerate(text.splitlines()):
                for match in NAME.finditer(chunk):
                    found.append((path.relative_to(root).as_posix(), line + offset, match.group()))
    pages = [root / p for p in PAGES if (root / p).exists()]
    pages += sorted((root / "docs").rglob("*.md"))
    for path in pages:
        for line, text in _page_texts(path):
            for match in NAME.finditer(text):
                found.append((path.relative_to(root).as_posix(), line, match.group()))
    return found


def resolves(name: str) -> bool:
    """Whether ``name`` is a module or an attribute (chain) of an importable module."""
    parts = name.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def broken(root: Path = ROOT):
    """The references that do not resolve, as ``(file, line, name)``."""
    if str(root / "src") not in sys.path:
        sys.path.insert(0, str(root / "src"))
    cache: dict[str, bool] = {}
    out = []
    for file, line, name in references(root):
        if name not in cache:
            cache[name] = resolves(name)
        if not cache[name]:
            out.append((file, line, name))
    return out


def report(bad) -> str:
    lines = [f"{len(bad)} reference(s) to crosslift names that do not resolve:"]
    lines += [f"  {file}:{line}: {name}" for file, line, name in bad]
    return "\n".join(lines)


def on_pre_build(config, **kwargs):
    bad = broken()
    if bad:
        from mkdocs.exceptions import PluginError

        raise PluginError(report(bad))


if __name__ == "__main__":
    bad = broken()
    print(report(bad) if bad else "every crosslift reference resolves")
    sys.exit(1 if bad else 0)
