"""One validation of option values, for flags and config files alike.

argparse converts flags with each option's ``type``, but a config file gives values that
argparse never converts (``no-quads = "no"``, ``scale = true``). :func:`check_options` takes the
values either way and checks each against its argparse action (switch, type, choices) and against
the range table :data:`crosslift.limits.RANGES`, so ``--lambda-s nan`` and ``lambda-s = nan`` in
a config file get the same one-line refusal before any stage runs.
"""

from __future__ import annotations

import argparse
import math

from crosslift.errors import InputError
from crosslift.limits import check_range

__all__ = ["check_options", "check_value"]


def _is_switch(action) -> bool:
    return isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction))  # noqa: SLF001


def check_value(action, value, label: str):
    """The checked (and, for config values, converted) value of one option.

    Raises
    ------
    InputError
        A value of the wrong type, outside the choices or outside its range.
    """
    dest = action.dest
    if value is None:
        return None
    if _is_switch(action):
        if not isinstance(value, bool):
            raise InputError(f"{label} is a switch: give true or false, got {value!r}")
        return value
    if isinstance(action, argparse._AppendAction):  # noqa: SLF001 - repeatable KEY=VALUE options
        items = value if isinstance(value, (list, tuple)) else [value]
        return [str(v) for v in items]
    if action.nargs not in (None, "?") and isinstance(value, (list, tuple)):
        # several values (nargs="+", "*" or a count): each is checked like one
        return [_check_one(action, v, label) for v in value]
    return _check_one(action, value, label)


def _check_one(action, value, label: str):
    dest = action.dest
    typ = action.type
    if typ in (int, float):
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
            value = int(value)
        else:
            value = float(value)
    elif isinstance(value, (list, dict)):
        raise InputError(f"{label} takes one value, got {value!r}")
    elif typ is None and not isinstance(value, str):
        # string options (--views 6, --up y): a config file may give them as numbers
        if isinstance(value, bool):
            raise InputError(f"{label} takes a value like {action.default!r}, got {value!r}")
        value = str(value)
    if action.choices is not None and value not in action.choices:
        raise InputError(f"{label} must be one of {', '.join(map(str, action.choices))}, got {value!r}")
    if typ in (int, float):
        # the range table holds numeric options only (a positional named like one, as eval's
        # QUADS file, is not a number)
        check_range(dest, value, label)
    return value


def check_options(parser: argparse.ArgumentParser, values: dict, source: str | None = None) -> dict:
    """Check ``values`` (``dest -> value``) against the options of ``parser``.

    ``source`` names a config file (the message then names the key in it); flags are named as
    ``--flag``. Returns the checked values (config values converted to the option's type).
    """
    actions = {a.dest: a for a in parser._actions}  # noqa: SLF001 - argparse has no public list
    out = {}
    for dest, value in values.items():
        action = actions.get(dest)
        if action is None or dest.startswith("_"):
            out[dest] = value
            continue
        flag = next((s for s in action.option_strings if s.startswith("--")), None)
        if source is not None:
            label = f"'{dest.replace('_', '-')}' in config file {source}"
        elif flag:
            label = flag
        else:
            label = action.metavar or dest
        out[dest] = check_value(action, value, label)
    return out
