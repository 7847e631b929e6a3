"""The ``crosslift`` command line.

Each sub-command lives in its own module of this package with two functions:
``add_parser(subparsers)`` and ``run(args) -> int``. Errors that users can cause are
:class:`crosslift.errors.CrossLiftError` and are printed as one line with their exit code; any
other exception is reported as an internal error (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from crosslift.errors import CrossLiftError

COMMANDS = ["info", "render", "field", "quad", "eval", "run", "batch", "demo", "studio"]


def build_parser(commands: dict | None = None) -> argparse.ArgumentParser:
    """The parser; ``commands`` (optional) receives ``name -> sub-parser``."""
    p = argparse.ArgumentParser(prog="crosslift", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("--version", action="version", version="crosslift " + _version())
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"{__name__}.{name}_cmd")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{name}_cmd":
                continue  # command not built yet
            raise
        sp = mod.add_parser(sub)
        sp.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
        sp.set_defaults(_run=mod.run)
        if commands is not None:
            commands[name] = sp
    return p


def _apply_config(argv: list, commands: dict) -> None:
    """``--config FILE`` sets the defaults of the command's options; flags still win."""
    from crosslift.config import load_config
    from crosslift.errors import InputError

    path = None
    for i, a in enumerate(argv):
        if a == "--config" and i + 1 < len(argv):
            path = argv[i + 1]
        elif a.startswith("--config="):
            path = a.split("=", 1)[1]
    if path is None:
        return
    cmd = next((a for a in argv if a in commands), None)
    if cmd is None:
        return
    sp = commands[cmd]
    cfg = load_config(path)
    known = {a.dest for a in sp._actions}
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise InputError(f"unknown option(s) in config file {path}: {', '.join(unknown)}; "
                         f"see 'crosslift {cmd} --help'")
    sp.set_defaults(**cfg)


def _version() -> str:
    from crosslift import __version__

    return __version__


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    commands: dict = {}
    parser = build_parser(commands)
    debug = "--debug" in argv
    try:
        _apply_config(argv, commands)
    except CrossLiftError as exc:
        if debug:
            raise
        print(f"crosslift: error: {exc}", file=sys.stderr)
        return exc.exit_code
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    debug = getattr(args, "debug", False)
    try:
        return int(args._run(args) or 0)
    except CrossLiftError as exc:
        if debug:
            raise
        print(f"crosslift: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("crosslift: interrupted; no partial output files were left", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the one place that turns bugs into one line
        if debug:
            raise
        print(f"crosslift: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)",
              file=sys.stderr)
        return 70


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
