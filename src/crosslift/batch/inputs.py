"""The meshes of a batch: mesh files, folders searched recursively, CSV/JSONL manifests.

A manifest has one mesh per row: a ``path`` column (``mesh`` is accepted too), an optional
``name`` (the output folder under OUT) and any option of ``crosslift run`` by its long name
(``quads``, ``scale``, ``prior``, ``reference``, ``time-limit`` or ``time_limit``, ...), which
replaces the batch's value for that mesh. Relative paths in a manifest are relative to the
manifest's folder. An empty CSV cell (or a JSON ``null``) keeps the batch's value.

Every mesh becomes a :class:`Job` holding the full ``crosslift run`` options (an
``argparse.Namespace`` as the run command would parse it), so each mesh goes through the same
code as ``crosslift run``.
"""

from __future__ import annotations

import argparse
import copy
import csv
import hashlib
import json
import os
import re
from dataclasses import dataclass

from crosslift.cli.common import used_config
from crosslift.cli.options import run_specs
from crosslift.errors import InputError
from crosslift.io.outdir import is_output_folder
from crosslift.io.paths import open_regular, require_regular_file
from crosslift.mesh.load import SUPPORTED

__all__ = ["Job", "MANIFEST_SUFFIXES", "collect_jobs", "read_manifest", "content_hash", "options_hash",
           "run_option_specs", "unique_names"]

MANIFEST_SUFFIXES = (".csv", ".jsonl", ".ndjson")
PATH_COLUMNS = ("path", "mesh")
# options that name files: relative to the manifest's folder when given in a manifest
PATH_OPTIONS = ("reference", "images", "texture")
# run options a manifest row cannot set (they belong to the batch, not to one mesh)
BATCH_ONLY = ("config", "quiet", "json", "help")
# files of OUT itself, which no mesh folder may shadow
RESERVED_NAMES = ("results.jsonl", "summary.html")
# options that do not change a finished result: a resume with another value keeps it
UNHASHED = ("time_limit",)


@dataclass
class Job:
    """One mesh of a batch.

    Attributes
    ----------
    name : str
        Its output folder under OUT (unique in the batch).
    input : str
        Absolute path of the mesh file.
    args : argparse.Namespace
        The ``crosslift run`` options, ``mesh`` and ``out`` included.
    source : str
        Where it was listed: the path given, or ``manifest.csv:4``.
    options_hash : str
        Hash of the options that shape the result (see :func:`options_hash`).
    content_hash : str or None
        SHA-256 of the file, when already computed.
    """

    name: str
    input: str
    args: argparse.Namespace
    source: str
    options_hash: str
    content_hash: str | None = None

    @property
    def time_limit(self) -> float | None:
        return getattr(self.args, "time_limit", None)


def run_option_specs() -> dict:
    """``dest -> OptionSpec`` of every ``crosslift run`` option a manifest row may set (the
    option table the run command's flags are made from, so the two cannot drift apart)."""
    return {d: s for d, s in run_specs().items() if d not in BATCH_ONLY}


def content_hash(path: str) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    try:
        # a named pipe would block the batch before its first mesh
        with open_regular(path, "mesh file") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    except OSError as exc:
        raise InputError(f"cannot read {path} ({exc.strerror or exc}); check the path and permissions") from exc
    return h.hexdigest()


def options_hash(args: argparse.Namespace) -> str:
    """Hash of the run options that shape a result (the mesh path, the output folder, logging and
    the time limit left out)."""
    cfg = {k: v for k, v in used_config(args).items() if k not in UNHASHED}
    text = json.dumps(cfg, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- manifests


def _bool(value, where: str, key: str) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("1", "true", "yes", "on"):
        return True
    if text in ("0", "false", "no", "off"):
        return False
    raise InputError(f"{where}: {key} must be true or false, got '{value}'")


def _convert(spec, value, where: str, key: str):
    """A manifest value as the flag's parser would give it (``spec``: the option's row of the
    table, :class:`crosslift.pipeline.options.OptionSpec`)."""
    if spec.kind in ("switch", "negated", "tristate"):  # a flag: the manifest says whether it is given
        return _bool(value, where, key)
    if spec.kind == "append":  # a repeatable option (--prior-option)
        items = value if isinstance(value, list) else [t for t in str(value).split(";") if t.strip()]
        return [str(t).strip() for t in items]
    conv = spec.type or str
    try:
        if conv is int and isinstance(value, float):
            if value != int(value):
                raise ValueError(value)
            value = int(value)
        out = conv(value) if not (isinstance(value, str) and conv is str) else value
    except (TypeError, ValueError):
        kind = {int: "a whole number", float: "a number"}.get(conv, "a value")
        raise InputError(f"{where}: {key} must be {kind}, got '{value}'") from None
    if spec.choices is not None and out not in spec.choices:
        raise InputError(f"{where}: {key} must be one of {', '.join(map(str, spec.choices))}, got '{value}'")
    return out


def _manifest_rows(path: str):
    """Yield ``(line number, {column: value})`` of a CSV or JSONL manifest."""
    ext = os.path.splitext(path)[1].lower()
    require_regular_file(path, "manifest")
    try:
        if ext == ".csv":
            with open(path, newline="", encoding="utf-8-sig") as fh:
                reader = csv.DictReader(fh)
                cols = [c.strip().lower() for c in (reader.fieldnames or [])]
                if not any(c in PATH_COLUMNS for c in cols):
                    raise InputError(f"manifest {path} has no 'path' column (its header: {', '.join(cols) or 'none'}); "
                                     "add a first line naming the columns, one of them 'path'")
                for rec in reader:
                    extra = rec.pop(None, None)
                    if extra:
                        raise InputError(f"{path}, line {reader.line_num}: more cells than header columns")
                    yield reader.line_num, {str(k).strip().lower(): (v.strip() if isinstance(v, str) else v)
                                            for k, v in rec.items()}
        else:
            with open(path, encoding="utf-8") as fh:
                for lineno, line in enumerate(fh, 1):
                    if not line.strip() or line.lstrip().startswith("#"):
                        continue
                    try:
                        rec = json.loads(line)
                    except json.JSONDecodeError as exc:
                        raise InputError(f"{path}, line {lineno}: not a JSON object ({exc.msg}); one object "
                                         "per line, e.g. {\"path\": \"chair.obj\", \"quads\": 500}") from None
                    if not isinstance(rec, dict):
                        raise InputError(f"{path}, line {lineno}: not a JSON object; one object per line, "
                                         "e.g. {\"path\": \"chair.obj\", \"quads\": 500}")
                    yield lineno, {str(k).strip().lower(): v for k, v in rec.items()}
    except OSError as exc:
        raise InputError(f"cannot read manifest {path} ({exc.strerror or exc}); check the path") from exc
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot parse manifest {path} ({exc}); save it as UTF-8 CSV or JSONL") from exc


def read_manifest(path: str, actions: dict | None = None) -> list[dict]:
    """The rows of a manifest as ``{"path", "name", "options", "source"}``.

    ``path`` is absolute; ``options`` maps run option dests to values converted as the flags
    would be. Raises :class:`InputError` naming the file and line of a row without a path, an
    unknown option or a bad value.
    """
    actions = run_option_specs() if actions is None else actions
    base = os.path.dirname(os.path.abspath(path))
    rows = []
    for lineno, rec in _manifest_rows(path):
        where = f"{path}, line {lineno}"
        mesh = next((rec[c] for c in PATH_COLUMNS if rec.get(c) not in (None, "")), None)
        if mesh is None:
            raise InputError(f"{where}: no mesh path (the 'path' column is empty or missing); "
                             "give the mesh file of every row")
        name = rec.get("name") or None
        opts = {}
        for key, value in rec.items():
            if key in PATH_COLUMNS or key == "name" or value is None or value == "":
                continue
            dest = key.replace("-", "_")
            if dest not in actions or dest in ("mesh", "out"):
                raise InputError(f"{where}: unknown option '{key}'; a column is a 'crosslift run' option by its "
                                 "long name (e.g. prior, quads, scale, resolution, time-limit)")
            val = _convert(actions[dest], value, where, key)
            if dest in PATH_OPTIONS and isinstance(val, str):
                val = os.path.normpath(os.path.join(base, os.path.expanduser(val)))
            opts[dest] = val
        rows.append({"path": os.path.normpath(os.path.join(base, os.path.expanduser(str(mesh)))),
                     "name": str(name) if name is not None else None, "options": opts,
                     "source": f"{path}:{lineno}"})
    return rows


# ----------------------------------------------------------------------------- inputs -> jobs


def _mesh_files(folder: str, skip: str | None) -> list[str]:
    """Mesh files under ``folder`` (sorted), leaving out hidden folders, the batch's output folder
    and every crosslift output folder (one with a crosslift manifest: a run's, or a mesh folder of
    an earlier batch into this folder), whose quad meshes are results, not inputs."""
    out = []
    skip = os.path.realpath(skip) if skip else None
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and os.path.realpath(os.path.join(root, d)) != skip
                         and not is_output_folder(os.path.join(root, d)))
        out.extend(os.path.join(root, f) for f in sorted(files) if f.lower().endswith(SUPPORTED))
    return out


def _safe_name(text: str) -> str:
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._")
    return name or "mesh"


def unique_names(wanted: list[str]) -> list[str]:
    """Make folder names unique (case-insensitively, for case-insensitive file systems): the
    first keeps its name, the next get ``-2``, ``-3``, ..."""
    used = {n.lower() for n in RESERVED_NAMES}
    out = []
    for w in wanted:
        name, k = w, 1
        while name.lower() in used:
            k += 1
            name = f"{w}-{k}"
        used.add(name.lower())
        out.append(name)
    return out


def collect_jobs(inputs, out_dir: str, base_args: argparse.Namespace, actions: dict | None = None) -> list[Job]:
    """One :class:`Job` per mesh of ``inputs`` (files, folders, manifests), in the order given
    (folders sorted). The same file listed twice with the same options runs once."""
    actions = run_option_specs() if actions is None else actions
    entries = []  # (path, name or None, options, source)
    for item in inputs:
        item = os.fspath(item)
        if os.path.isdir(item):
            found = _mesh_files(item, out_dir)
            if not found:
                raise InputError(f"folder {item} holds no mesh files ({', '.join(SUPPORTED)})")
            entries.extend((os.path.abspath(p), None, {}, p) for p in found)
        elif not os.path.exists(item):
            raise InputError(f"input not found: {item}; give mesh files, folders or a CSV/JSONL manifest")
        elif item.lower().endswith(MANIFEST_SUFFIXES):
            rows = read_manifest(item, actions)
            if not rows:
                raise InputError(f"manifest {item} lists no meshes")
            entries.extend((r["path"], r["name"], r["options"], r["source"]) for r in rows)
        elif item.lower().endswith(SUPPORTED):
            entries.append((os.path.abspath(item), None, {}, item))
        else:
            raise InputError(f"{item} is neither a mesh ({', '.join(SUPPORTED)}) nor a manifest "
                             f"({', '.join(MANIFEST_SUFFIXES)})")
    built, seen = [], set()
    for path, name, opts, source in entries:
        args = copy.deepcopy(base_args)
        if "quads" in opts:  # --scale and --quads exclude each other: the row's choice wins
            args.scale = None
        if "scale" in opts:
            args.quads = None
        for k, v in opts.items():
            setattr(args, k, v)
        args.mesh = path
        oh = options_hash(args)
        key = (path, oh, name)
        if key in seen:
            continue
        seen.add(key)
        built.append((path, name or _safe_name(os.path.splitext(os.path.basename(path))[0]), args, source, oh))
    names = unique_names([_safe_name(b[1]) for b in built])
    jobs = []
    for (path, _, args, source, oh), name in zip(built, names):
        args.out = os.path.join(out_dir, name)
        jobs.append(Job(name=name, input=path, args=args, source=str(source), options_hash=oh))
    return jobs
