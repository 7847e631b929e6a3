"""User-facing errors.

Every failure a user can cause (bad mesh, bad images, missing weights, time limits) is raised as a
:class:`CrossLiftError` subclass whose message is one line naming the problem and the fix. The CLI
prints that line and exits with the error's ``exit_code``; it never shows a traceback unless
``--debug`` is given.
"""

from __future__ import annotations

import importlib


class CrossLiftError(Exception):
    """Base class of all errors that the command line reports as one line."""

    exit_code = 1


class InputError(CrossLiftError, ValueError):
    """Bad user input: a missing/corrupt file, a bad mesh, bad guidance images, a bad option."""

    exit_code = 2


class MeshError(InputError):
    """A mesh that cannot be read or repaired safely."""


class ImageError(InputError):
    """Guidance images that are missing, unreadable, empty or of the wrong size."""


class DependencyError(CrossLiftError, ImportError):
    """An optional dependency (an extra), model weights or an API key is missing."""

    exit_code = 3


class SolveError(CrossLiftError, RuntimeError):
    """A numerical stage produced no usable result."""

    exit_code = 4


class TimeLimitError(CrossLiftError, TimeoutError):
    """A stage ran past its time limit."""

    exit_code = 5


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into an exception so that cleanup runs as for Ctrl-C (exit 143)."""


class Hangup(KeyboardInterrupt):
    """SIGHUP (the terminal closed), turned into an exception so that cleanup runs as for Ctrl-C
    (exit 129)."""


def require(module: str, extra: str, what: str | None = None):
    """Import an optional dependency or raise a :class:`DependencyError` naming the extra.

    Parameters
    ----------
    module : str
        Module to import, e.g. ``"diffusers"``.
    extra : str
        The ``pip install crosslift[extra]`` that provides it.
    what : str, optional
        What needs it, for the message.
    """

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        need = f" for {what}" if what else ""
        raise DependencyError(
            f"the Python package '{module}' is needed{need} but is not installed; "
            f"install it with: pip install 'crosslift[{extra}]'"
        ) from exc


class CrossLiftWarning(UserWarning, RuntimeWarning):
    """Something the user should know that does not stop the run (a prior on the CPU, a resized
    answer); the CLI prints it as one ``[crosslift] warning`` line."""
