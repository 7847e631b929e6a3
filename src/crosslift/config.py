"""Configuration files (``--config``): TOML (standard library), YAML (needs PyYAML) or JSON, with
the long option names as keys (``lambda-s`` or ``lambda_s``), top level or under a ``[crosslift]``
table. The configuration actually used is written back as TOML (:func:`write_toml`) so a run can
be repeated with ``--config OUT/config.toml``."""

from __future__ import annotations

import json
import os
import re
import tomllib

from crosslift.errors import CrossLiftError, DependencyError, InputError
from crosslift.io.atomic import atomic_write
from crosslift.io.paths import read_regular
from crosslift.redact import NOT_SAVED, holds_secret, is_secret

__all__ = ["load_config", "write_toml", "secret_lines", "recorded_options", "UNKNOWN"]

UNKNOWN = "<not an option of the prior, not saved>"
# a configuration is a few kilobytes
MAX_CONFIG_BYTES = 1 << 20


def load_config(path) -> dict:
    """Read a config file into ``{option_name_with_underscores: value}``."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"config file not found: {path}; check the path")
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext not in (".toml", ".yaml", ".yml", ".json"):
            raise InputError(f"unknown config format '{ext}' ({path}); use .toml, .yaml or .json")
        # a regular file of a few kilobytes: never a named pipe, a device or a huge file
        text = read_regular(path, "config file", InputError, limit=MAX_CONFIG_BYTES).decode("utf-8-sig")
        if ext == ".toml":
            data = tomllib.loads(text)
        elif ext in (".yaml", ".yml"):
            try:
                import yaml
            except ImportError as exc:
                raise DependencyError("YAML config files need PyYAML: pip install 'crosslift[config]' "
                                      "(or use a .toml file)") from exc
            data = yaml.safe_load(text) or {}
        else:
            data = json.loads(text)
    except CrossLiftError:
        raise
    except Exception as exc:
        first = " ".join(str(exc).split())  # YAML errors span several lines: one line
        raise InputError(f"cannot parse config file {path}: {first}; fix the syntax there") from exc
    if not isinstance(data, dict):
        raise InputError(f"config file {path} must hold a table of option = value pairs")
    if isinstance(data.get("crosslift"), dict):
        data = data["crosslift"]
    return {str(k).replace("-", "_"): v for k, v in data.items()}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return json.dumps(str(v))  # a JSON string is a valid TOML basic string


def _not_saved(name, value, known_items) -> str | None:
    """Why the option (or ``prior_option`` item) ``name = value`` is not written, or None."""
    if is_secret(name):
        return NOT_SAVED
    if holds_secret(value):
        return "<holds a credential, not saved>"
    if known_items is not None and name not in known_items:
        return UNKNOWN
    return None


def _kept_items(v, notes: list, known_items) -> list:
    """The ``KEY=VALUE`` items of a list option that may be written; a note for each other one."""
    items = []
    for item in v:
        name, sep, value = str(item).partition("=")
        name = name.strip().replace("-", "_")
        why = _not_saved(name, value, known_items) if sep else (
            "<holds a credential, not saved>" if holds_secret(item) else None)
        if why is None:
            items.append(item)
        else:
            # the name as a comment: never a line break or a quote that would end it
            notes.append(f'# {re.sub(r"[^A-Za-z0-9_.-]", "?", name)[:64]} = "{why}"')
    return items


def recorded_options(options: dict, known_items) -> dict:
    """``options`` as a run records them (the report's parameters): a ``prior_option`` item
    whose name is not in ``known_items`` (the prior's option names) loses its value."""
    items = options.get("prior_option")
    if known_items is None or not isinstance(items, (list, tuple)):
        return options
    kept = []
    for item in items:
        name, sep, _ = str(item).partition("=")
        unknown = sep and name.strip().replace("-", "_") not in known_items
        kept.append(f"{name.strip()}={UNKNOWN}" if unknown else item)
    return dict(options, prior_option=kept)


def secret_lines(options: dict, known_items=None) -> tuple[dict, list[str]]:
    """``options`` without its secrets, and one comment line per secret saying where it came from.

    A secret is an option named like a credential (:func:`crosslift.redact.is_secret`) or whose
    value holds one (:func:`crosslift.redact.holds_secret`: a URL with ``user:password@``), at the
    top level or as a ``KEY=VALUE`` item of a list option (``prior_option``). With
    ``known_items`` (the prior's option names), an item of another name is not written either.
    The comments keep the file usable with ``--config``: the key is then taken from the
    environment (or given again)."""
    kept, notes = {}, []
    for k, v in options.items():
        if v is not None and (is_secret(k) or holds_secret(v)):
            notes.append(f'# {k.replace("-", "_")} = "{_not_saved(k, v, None)}"')
            continue
        if isinstance(v, (list, tuple)):
            v = _kept_items(v, notes, known_items if k == "prior_option" else None)
        kept[k] = v
    return kept, notes


def write_toml(path, options: dict, known_items=None) -> None:
    """Write flat ``options`` as TOML (None values are left out: they mean 'default'). Secrets,
    and with ``known_items`` (the prior's option names) any ``prior_option`` item of another
    name, are never written: a comment says so instead (:func:`secret_lines`)."""
    options, notes = secret_lines(options, known_items)
    lines = ["# crosslift configuration used for this run; repeat it with --config"]
    if notes:
        lines.append("# secrets (and unknown prior options) are not saved; give them again or through the environment:")
        lines.extend(notes)
    for k in sorted(options):
        v = options[k]
        if v is None:
            continue
        lines.append(f"{k.replace('_', '-')} = {_toml_value(v)}")
    with atomic_write(path) as fh:
        fh.write("\n".join(lines) + "\n")
