"""Configuration files (``--config``): TOML (standard library), YAML (needs PyYAML) or JSON, with
the long option names as keys (``lambda-s`` or ``lambda_s``), top level or under a ``[crosslift]``
table. The configuration actually used is written back as TOML (:func:`write_toml`) so a run can
be repeated with ``--config OUT/config.toml``."""

from __future__ import annotations

import json
import os
import tomllib

from crosslift.errors import CrossLiftError, DependencyError, InputError
from crosslift.io.atomic import atomic_write
from crosslift.redact import NOT_SAVED, is_secret

__all__ = ["load_config", "write_toml"]


def load_config(path) -> dict:
    """Read a config file into ``{option_name_with_underscores: value}``."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"config file not found: {path}; check the path")
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".toml":
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        elif ext in (".yaml", ".yml"):
            try:
                import yaml
            except ImportError as exc:
                raise DependencyError("YAML config files need PyYAML: pip install 'crosslift[config]' "
                                      "(or use a .toml file)") from exc
            with open(path) as fh:
                data = yaml.safe_load(fh) or {}
        elif ext == ".json":
            with open(path) as fh:
                data = json.load(fh)
        else:
            raise InputError(f"unknown config format '{ext}' ({path}); use .toml, .yaml or .json")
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


def secret_lines(options: dict) -> tuple[dict, list[str]]:
    """``options`` without its secrets, and one comment line per secret saying where it came from.

    A secret is an option named like a credential (:func:`crosslift.redact.is_secret`), at the
    top level or as a ``KEY=VALUE`` item of ``prior_option``. The comments keep the file usable
    with ``--config``: the key is then taken from the environment (or given again)."""
    kept, notes = {}, []
    for k, v in options.items():
        if is_secret(k):
            if v is not None:
                notes.append(f'# {k.replace("-", "_")} = "{NOT_SAVED}"')
            continue
        if isinstance(v, (list, tuple)):
            items = []
            for item in v:
                name, sep, _ = str(item).partition("=")
                if sep and is_secret(name):
                    notes.append(f'# {name.strip().replace("-", "_")} = "{NOT_SAVED}"')
                else:
                    items.append(item)
            v = items
        kept[k] = v
    return kept, notes


def write_toml(path, options: dict) -> None:
    """Write flat ``options`` as TOML (None values are left out: they mean 'default'). Secrets
    are never written: a comment says where each came from instead (:func:`secret_lines`)."""
    options, notes = secret_lines(options)
    lines = ["# crosslift configuration used for this run; repeat it with --config"]
    if notes:
        lines.append("# secrets are not saved; give them again or through the environment:")
        lines.extend(notes)
    for k in sorted(options):
        v = options[k]
        if v is None:
            continue
        lines.append(f"{k.replace('_', '-')} = {_toml_value(v)}")
    with atomic_write(path) as fh:
        fh.write("\n".join(lines) + "\n")
