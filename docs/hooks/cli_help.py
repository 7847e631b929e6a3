"""MkDocs hook: the command pages show the real ``crosslift CMD --help``.

A page line ``<!-- crosslift-help: CMD -->`` is replaced by the help text of that command, run
from this checkout (``python -m crosslift CMD --help``, 100 columns), so the flags on the pages are
the parser's own and cannot drift from it. A command that fails to print its help fails the build.
"""

from __future__ import annotations

import functools
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MARKER = re.compile(r"^<!-- crosslift-help: ?([a-z]*) -->$", re.M)


@functools.cache
def help_text(command: str) -> str:
    env = dict(os.environ, COLUMNS="100", PYTHONPATH=os.pathsep.join(
        [str(ROOT / "src")] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    args = [sys.executable, "-m", "crosslift"] + ([command] if command else []) + ["--help"]
    done = subprocess.run(args, capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    if done.returncode != 0:
        from mkdocs.exceptions import PluginError

        raise PluginError(f"crosslift {command} --help failed:\n{done.stderr}")
    return done.stdout.rstrip()


def on_page_markdown(markdown, page, config, files, **kwargs):
    return MARKER.sub(lambda m: "```text\n" + help_text(m.group(1)) + "\n```", markdown)
