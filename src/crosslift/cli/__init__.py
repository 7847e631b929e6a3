"""The ``crosslift`` command line.

Each sub-command lives in its own module of this package with two functions:
``add_parser(subparsers)`` and ``run(args) -> int``. Errors that users can cause are
:class:`crosslift.errors.CrossLiftError` and are printed as one line with their exit code; any
other exception is reported as an internal error (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import sys
import warnings

from crosslift import signals
from crosslift.cli.options import check_options, parser_specs
from crosslift.errors import CrossLiftError, InputError
from crosslift.redact import redact_text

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
    # the option table's names (crosslift.pipeline.options), and the output folder
    known = set(parser_specs(sp)) | {"out"}
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise InputError(f"unknown option(s) in config file {path}: {', '.join(unknown)}; "
                         f"see 'crosslift {cmd} --help'")
    # the same checks as the flags get (cli.options), so 'scale = true' is refused like '--scale x'
    sp.set_defaults(**check_options(sp, cfg, source=path))


def _version() -> str:
    from crosslift import __version__

    return __version__


# what to do about an OS error, by errno (the cause comes from the error itself)
_OS_FIXES = {
    errno.ENOTDIR: "a part of the path is a file, not a folder; choose another path",
    errno.EISDIR: "the path is a folder; give a file name",
    errno.EACCES: "no permission there; choose a folder you can write to or fix the permissions",
    errno.EPERM: "no permission there; choose a folder you can write to or fix the permissions",
    errno.EROFS: "the file system is read-only; choose another folder",
    errno.ENOSPC: "the disk is full; free some space or choose another folder",
    errno.EDQUOT: "the disk quota is used up; free some space or choose another folder",
    errno.ENAMETOOLONG: "the file name is too long; choose a shorter path",
    errno.ENOENT: "the file or folder does not exist; check the path",
    errno.EEXIST: "a file is in the way; remove it or choose another path",
}


# what to change when a command runs out of memory: the options that command has
_MEMORY_FIXES = {
    "info": "the mesh is too large for the memory here; decimate or split the mesh file, or use a machine with "
            "more memory",
    "render": "use a smaller --resolution or fewer views",
    "field": "use a smaller --resolution or fewer views (--views, --extra-views), or simplify the mesh",
    "quad": "ask for fewer quads (--quads or a smaller --scale), or decimate the mesh",
    "eval": "the meshes are too large for the memory here; decimate them or use a machine with more memory",
    "demo": "use a smaller --resolution",
    "batch": "give each mesh more memory (--task-memory with --ray, fewer --jobs) or ask for fewer quads",
}
_MEMORY_DEFAULT = "use a smaller --resolution, fewer views or a coarser --scale / --quads, or simplify the mesh"


def memory_line(command: str | None) -> str:
    """The one line of an allocation that failed in ``command``: what to change for it."""
    return "out of memory; " + _MEMORY_FIXES.get(command or "", _MEMORY_DEFAULT)


def os_error_message(exc: OSError) -> str:
    """One line for an OS error: what failed on which path, and the fix."""
    where = f": {exc.filename}" if exc.filename else ""
    cause = exc.strerror or type(exc).__name__
    fix = _OS_FIXES.get(exc.errno, "check the path, its permissions and the free disk space")
    return f"{cause}{where}; {fix}"


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"[crosslift] warning: {message}", file=sys.stderr, flush=True)


def _fail(exc_line: str, code: int) -> int:
    # an error may quote a value given in the wrong place: a key, a URL with its password
    print(f"crosslift: error: {redact_text(exc_line)}", file=sys.stderr)
    return code


def _printable_streams() -> None:
    """Print a file name's undecodable byte (a lone surrogate) as its escape: a strict UTF-8
    terminal would fail the summary line after every output was written."""
    for stream in (sys.stdout, sys.stderr):
        if getattr(stream, "errors", None) == "strict" and hasattr(stream, "reconfigure"):
            with contextlib.suppress(Exception):
                stream.reconfigure(errors="backslashreplace")


def main(argv=None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    Ctrl-C, SIGTERM and SIGHUP, at any moment, unwind the run (temporary files removed, the output
    folder's manifest written, its lock released) and end with one line: exit 130, 143, 129."""
    _printable_streams()
    with signals.stop_on_signals():
        try:
            return _main_stopped(list(sys.argv[1:] if argv is None else argv))
        except KeyboardInterrupt as exc:
            return signals.report(exc)


def _main_stopped(argv: list) -> int:
    """:func:`_main`, where a stop signal received is the outcome: one whose exception was
    swallowed on the way is no success, and an error it caused (an import it broke) is the stop."""
    try:
        code = _main(argv)
    except Exception:
        signals.check()
        raise
    signals.check()
    return code


def _main(argv: list) -> int:
    commands: dict = {}
    parser = build_parser(commands)
    debug = "--debug" in argv
    try:
        _apply_config(argv, commands)
    except CrossLiftError as exc:
        if debug:
            raise
        return _fail(str(exc), exc.exit_code)
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    debug = getattr(args, "debug", False)
    try:
        # every flag against the range table, before any stage runs (config values were checked
        # by _apply_config; checking them again is harmless)
        check_options(commands[args.command], vars(args))
    except CrossLiftError as exc:
        return _fail(str(exc), exc.exit_code)
    return _run_command(args, debug)


def _run_command(args, debug: bool) -> int:
    try:
        with warnings.catch_warnings():
            # numpy's floating-point RuntimeWarnings would print a source path and line, as would
            # the dependencies' deprecation notes; what the library tells the user (UserWarning
            # and errors.CrossLiftWarning: a blank view, a missing texture, a prior on the CPU)
            # is shown as one line
            warnings.simplefilter("ignore")
            warnings.simplefilter("default", UserWarning)
            warnings.showwarning = _show_warning
            return int(args._run(args) or 0)  # noqa: SLF001 - the command, set by build_parser
    except CrossLiftError as exc:
        if debug:
            raise
        return _fail(str(exc), exc.exit_code)
    except MemoryError:
        if debug:
            raise
        return _fail(memory_line(args.command), 2)
    except OSError as exc:
        signals.check()  # an error a stop signal caused on its way out is the stop
        if debug:
            raise
        return _fail(os_error_message(exc), 2)
    except Exception as exc:
        signals.check()
        if debug:
            raise
        print(f"crosslift: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)",
              file=sys.stderr)
        return 70


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
