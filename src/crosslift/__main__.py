"""``python -m crosslift`` and the ``crosslift`` command.

The stop signals are taken over first (:mod:`crosslift.signals`), before the command line's
imports, which take a while: Ctrl-C, SIGTERM or SIGHUP at any moment of a start ends with one
line and its exit code (130, 143, 129), never a traceback."""

import sys

from crosslift import signals


def _command_line():
    try:
        from crosslift.cli import main as cli_main
    except Exception:
        signals.check()  # a stop that broke an import on its way (a library's own handler) is the stop
        raise
    return cli_main()


def main() -> int:
    """Run the command line of ``sys.argv`` and return its exit code."""
    signals.install()
    try:
        return _command_line()
    except KeyboardInterrupt as exc:
        return signals.report(exc)


if __name__ == "__main__":
    sys.exit(main())
