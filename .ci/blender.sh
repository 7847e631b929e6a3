#!/usr/bin/env bash
# Blender extension: a separate virtual environment with the bpy wheel (Blender 4.5 LTS as a
# Python module, about 1 GB; Python 3.11 like Blender's own), then `make blender` builds
# dist/crosslift-*.zip. tests/blender/ (run by `make test`) uses both and must not skip in CI.
set -euo pipefail
cd "$(dirname "$0")/.."
PY311="${PY311:-python3.11}"
if ! .venv-bpy/bin/python -c "import bpy" 2>/dev/null; then
    "$PY311" -m venv .venv-bpy
    .venv-bpy/bin/python -m pip install -q --disable-pip-version-check 'bpy==4.5.*'
fi
make blender
