"""The command line's options, made from the option table of :mod:`crosslift.pipeline.options`.

Every option of the field, quad and guidance stages is a dataclass field with its help in the
field's metadata: :func:`add_options` turns a dataclass into a group of flags, :func:`from_args`
turns parsed flags back into the dataclass, and :func:`check_options` checks values (flags and
config-file values alike) against the same table and the range table
:data:`crosslift.limits.RANGES`, so ``--lambda-s nan`` and ``lambda-s = nan`` in a config file get
the same one-line refusal before any stage runs. A parser records the rows it was made from
(:func:`parser_specs`): config files and batch manifests take exactly those names.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from typing import Any

from crosslift.errors import InputError
from crosslift.limits import check_range
from crosslift.pipeline.options import (
    FieldOptions,
    GuidanceOptions,
    OptionSpec,
    QuadOptions,
    option,
    specs,
)

__all__ = ["add_options", "from_args", "check_options", "check_value", "parser_specs", "OutputFlags",
           "add_field_options", "add_quad_options", "add_symmetry_options", "field_options", "quad_options",
           "run_specs", "SYMMETRY"]

# the quad options that the field command takes too (the field is merged with its mirror image)
SYMMETRY = ("symmetry", "symmetry_tolerance")
# the attribute of a parser that lists the option rows it was made from
_SPECS = "crosslift_specs"


@dataclass
class OutputFlags:
    """Flags of the commands that write a run's folder (field, run, studio, batch)."""

    picture_resolution: int = option(768, "pixels per view of field.png and the quad pictures (default 768; "
                                          "lower is faster)", type=int, metavar="PX")
    no_pictures: bool = option(False, "skip the pictures (field.png, per-view and quad pictures): the meshes, field "
                                      "files, metrics and report are still written (batch and editor use)",
                               kind="switch")
    config: str | None = option(None, "TOML/YAML/JSON file of option values (flags win)")
    overwrite: bool = option(False, "write into an output folder holding files that no crosslift run wrote, "
                                    "keeping them (default: refuse such a folder; an earlier run's outputs are "
                                    "always replaced)", kind="switch")
    quiet: bool = option(False, "no progress lines", kind="switch")
    json: bool = option(False, "machine-readable progress and summary", kind="switch")


@dataclass
class RunFlags:
    """Flags of ``crosslift run`` (and batch) besides the stages' options."""

    no_quads: bool = option(False, "stop after the field", kind="switch")
    quad_format: str = option("obj", "file format of OUT/quads.EXT (default obj; glb/gltf hold triangles only: "
                                     "each quad is split, with a note)", choices=("obj", "ply", "off", "glb", "gltf"))
    no_overlap: bool = option(False, "run every stage in this process, one after the other (default: the working "
                                     "mesh of a large input is simplified in a second process while the field is "
                                     "computed)", kind="switch")


def parser_specs(parser: argparse.ArgumentParser) -> dict[str, OptionSpec]:
    """``dest -> OptionSpec`` of the table rows ``parser`` was made from (:func:`add_options`)."""
    return dict(getattr(parser, _SPECS, {}))


def add_options(parser: argparse.ArgumentParser, cls: type, title: str | None = None, only=None, skip=(),
                defaults: dict | None = None, group=None, helps: dict | None = None) -> None:
    """Add the flags of the options dataclass ``cls`` (a group named ``title``) to ``parser``.

    ``only`` / ``skip`` choose rows by field name; ``defaults`` and ``helps`` replace some
    defaults and help texts (``--prior`` of ``run`` is ``geometry``); ``group`` adds them to an
    existing group.
    """
    g = group if group is not None else (parser.add_argument_group(title) if title else parser)
    table = getattr(parser, _SPECS, None)
    if table is None:
        table = {}
        setattr(parser, _SPECS, table)
    for s in specs(cls):
        if (only is not None and s.name not in only) or s.name in skip:
            continue
        default = (defaults or {}).get(s.name, s.default)
        _add_flag(g, s, default, (helps or {}).get(s.name, s.help))
        table[s.dest] = s
        if s.kind == "tristate":
            table["no_" + s.dest] = s


def _add_flag(g, s: OptionSpec, default: Any, help: str) -> None:
    flags = (s.short, s.flag) if s.short else (s.flag,)
    if s.kind in ("switch", "negated"):
        g.add_argument(*flags, dest=s.dest, action="store_true", help=help)
    elif s.kind == "tristate":
        g.add_argument(s.flag, dest=s.dest, action="store_true", help=help)
        g.add_argument("--no-" + s.dest.replace("_", "-"), dest="no_" + s.dest, action="store_true",
                       help=f"never: the opposite of {s.flag}")
    elif s.kind == "append":
        g.add_argument(s.flag, dest=s.dest, action="append", default=[], metavar=s.metavar, help=help)
    else:
        # a flag's default as its text would give it (config.toml records it as given)
        shown = str(default) if s.type is None and default is not None else default
        g.add_argument(*flags, dest=s.dest, type=s.type, default=shown, metavar=s.metavar, choices=s.choices,
                       help=help)


def from_args(cls: type, args) -> Any:
    """The options dataclass ``cls`` from parsed flags (a namespace or a dict; options it lacks
    keep their defaults)."""
    given = vars(args) if not isinstance(args, dict) else args
    if cls is FieldOptions:
        return FieldOptions(**{s.name: s.value_of(given) for s in specs(cls) if _has(s, given)})
    return cls(**{s.name: s.value_of(given) for s in specs(cls) if _has(s, given)})


def _has(s: OptionSpec, given: dict) -> bool:
    return s.dest in given or (s.kind == "tristate" and "no_" + s.dest in given)


# ----------------------------------------------------------------------------- checking values


def check_value(spec: OptionSpec, value, label: str):
    """The checked (and, for config values, converted) value of one option.

    Raises
    ------
    InputError
        A value of the wrong type, outside the choices or outside its range.
    """
    if value is None:
        return None
    if spec.kind in ("switch", "negated", "tristate"):
        if not isinstance(value, bool):
            raise InputError(f"{label} is a switch: give true or false, got {value!r}")
        return value
    if spec.kind == "append":  # repeatable KEY=VALUE options
        items = value if isinstance(value, (list, tuple)) else [value]
        return [str(v) for v in items]
    return _check_one(spec, value, label)


def _check_number(typ, value, label: str):
    if isinstance(value, bool):
        raise InputError(f"{label} takes a number, got {value!r}")
    if isinstance(value, str):
        try:
            value = typ(value)
        except ValueError as exc:
            raise InputError(f"{label} takes {'an integer' if typ is int else 'a number'}, got {value!r}") from exc
    if not isinstance(value, (int, float)):
        raise InputError(f"{label} takes a number, got {value!r}")
    if typ is int:
        if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
            raise InputError(f"{label} takes an integer, got {value!r}")
        return int(value)
    return float(value)


def _check_one(spec: OptionSpec, value, label: str):
    typ = spec.type
    if typ in (int, float):
        value = _check_number(typ, value, label)
    elif isinstance(value, (list, dict)):
        raise InputError(f"{label} takes one value, got {value!r}")
    elif typ is None and not isinstance(value, str):
        # string options (--views 6, --up y): a config file may give them as numbers
        if isinstance(value, bool):
            raise InputError(f"{label} takes a value like {spec.default!r}, got {value!r}")
        value = str(value)
    if spec.choices is not None and value not in spec.choices:
        raise InputError(f"{label} must be one of {', '.join(map(str, spec.choices))}, got {value!r}")
    if typ in (int, float):
        check_range(spec.dest, value, label)
    return value


def check_options(table: dict[str, OptionSpec] | argparse.ArgumentParser, values: dict,
                  source: str | None = None) -> dict:
    """Check ``values`` (``dest -> value``) against the option rows ``table`` (or a parser's,
    :func:`parser_specs`).

    ``source`` names a config file (the message then names the key in it); flags are named as
    ``--flag``. Returns the checked values (config values converted to the option's type);
    values of other names are passed through.
    """
    if isinstance(table, argparse.ArgumentParser):
        table = parser_specs(table)
    out = {}
    for dest, value in values.items():
        spec = table.get(dest)
        if spec is None or dest.startswith("_"):
            out[dest] = value
            continue
        flag = "--" + dest.replace("_", "-")
        label = f"'{dest.replace('_', '-')}' in config file {source}" if source is not None else flag
        out[dest] = check_value(spec, value, label)
    return out


# ----------------------------------------------------------------------------- the run's flags


def add_field_options(p: argparse.ArgumentParser, default_prior: str | None = None,
                      helps: dict | None = None) -> argparse.ArgumentParser:
    """The flags of the field stages (``field``, ``run``, ``studio``, ``batch``): guidance, views,
    directions, the solve, features, geometry and proxies, and the output flags; ``helps``
    replaces some guidance help texts (the studio's optional ``--prior``)."""
    names = GuidanceOptions.__dataclass_fields__["prior"].metadata["help"]
    help_prior = f"{names} (default {default_prior})" if default_prior else f"(required) {names}"
    add_options(p, GuidanceOptions, "guidance", defaults={"prior": default_prior},
                helps={"prior": help_prior, **(helps or {})})
    from crosslift.pipeline.options import (
        DirectionOptions,
        FeatureOptions,
        GeometryOptions,
        ProxyOptions,
        SolveOptions,
        ViewOptions,
    )

    add_options(p, ViewOptions, "views")
    add_options(p, DirectionOptions, "directions")
    s = p.add_argument_group("field")
    for cls in (SolveOptions, FeatureOptions, GeometryOptions, ProxyOptions):
        add_options(p, cls, group=s)
    add_options(p, OutputFlags)
    return p


def add_symmetry_options(p: argparse.ArgumentParser, group=None) -> None:
    """``--symmetry`` and ``--symmetry-tolerance`` (run, quad and field)."""
    add_options(p, QuadOptions, "symmetry" if group is None else None, only=SYMMETRY, group=group)


def add_quad_options(p: argparse.ArgumentParser, stop_option: bool = True,
                     helps: dict | None = None) -> argparse.ArgumentParser:
    """The flags of ``crosslift quad``, shared by ``crosslift run`` (which also has ``--no-quads``);
    ``helps`` replaces some help texts (batch's ``--time-limit``)."""
    q = p.add_argument_group("quads")
    size = q.add_mutually_exclusive_group()
    add_options(p, QuadOptions, only=("scale", "quads"), group=size)
    add_options(p, QuadOptions, skip=("scale", "quads"), group=q, helps=helps)
    if stop_option:
        add_options(p, RunFlags, only=("no_quads", "quad_format"), group=q)
    return p


def run_specs() -> dict[str, OptionSpec]:
    """``dest -> OptionSpec`` of every ``crosslift run`` option (the rows its parser is made of)."""
    p = argparse.ArgumentParser(add_help=False)
    add_field_options(p)
    add_quad_options(p)
    add_options(p, RunFlags, only=("no_overlap",))
    return parser_specs(p)


def field_options(args) -> FieldOptions:
    """The checked :class:`FieldOptions` of parsed flags."""
    return from_args(FieldOptions, args).validate()


def quad_options(args) -> QuadOptions:
    """The checked :class:`QuadOptions` of parsed flags (``--no-overlap`` included)."""
    opts = from_args(QuadOptions, args)
    opts.overlap = not getattr(args, "no_overlap", False)
    return opts.validate()
