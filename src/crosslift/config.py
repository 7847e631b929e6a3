"""Configuration files (``--config``): TOML (standard library), YAML (needs PyYAML) or JSON, with
the long option names as keys (``lambda-s`` or ``lambda_s``), top level or under a ``[crosslift]``
table. The configuration actually used is written back as TOML (:func:`write_toml`) so a run can
be repeated with ``--config OUT/config.toml``."""

from __future__ import annotations

import json
import os
import tomllib

from crosslift.errors import DependencyError, InputError
from crosslift.io.atomic import atomic_write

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
    except (ValueError, OSError) as exc:  # tomllib.TOMLDecodeError, JSONDecodeError are ValueErrors
        raise InputError(f"cannot parse config file {path}: {exc}") from exc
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


def write_toml(path, options: dict) -> None:
    """Write flat ``options`` as TOML (None values are left out: they mean 'default')."""
    lines = ["# crosslift configuration used for this run; repeat it with --config"]
    for k in sorted(options):
        v = options[k]
        if v is None:
            continue
        lines.append(f"{k.replace('_', '-')} = {_toml_value(v)}")
    with atomic_write(path) as fh:
        fh.write("\n".join(lines) + "\n")
