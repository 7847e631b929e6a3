"""Atomic file writes: a temporary file beside the target, renamed over it on success.

A reader never sees a half-written file, and a failed or interrupted write leaves the old file
(or none) in place. A file that no crosslift run wrote can be guarded (:func:`guard`): while
guarded, no atomic write replaces it.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile

from crosslift.errors import InputError

__all__ = ["atomic_write", "guard", "unguard", "file_perms"]

# the user's own files in an output folder (crosslift.io.outdir): never replaced by a write
_GUARDED: set[str] = set()


def _umask() -> int:
    # Linux reports the umask without changing it; elsewhere os.umask can only be read by
    # setting it, which is set back at once (a thread writing in between gets 0o022 at worst)
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _key(path) -> str:
    """``path`` with its folder resolved (links included) but not its last part: a link in the
    folder is a file of its own, replaced by a rename without touching its target."""
    path = os.path.abspath(os.fspath(path))
    return os.path.join(os.path.realpath(os.path.dirname(path)), os.path.basename(path))


def guard(paths) -> None:
    """Refuse every later :func:`atomic_write` to ``paths`` (until :func:`unguard`)."""
    _GUARDED.update(_key(p) for p in paths)


def unguard(paths) -> None:
    """Undo :func:`guard` for ``paths``."""
    _GUARDED.difference_update(_key(p) for p in paths)


def file_perms(path) -> int:
    """The read/write permission bits of ``path`` (0o666 at most; 0o666 when it cannot be
    read): a copy of the file given these is never more readable than the file."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode) & 0o666
    except (OSError, TypeError, ValueError):
        return 0o666


@contextlib.contextmanager
def atomic_write(path, mode: str = "w", perms: int = 0o666):
    """Open a temporary file beside ``path``; rename it over ``path`` only on success.

    The file gets the permissions a plain ``open()`` would give it (``0o666`` less the umask):
    ``mkstemp`` creates it ``0o600``, which would hide results from a group share or a web
    server. ``perms`` lowers them further: a copy of a user's file passes that file's
    (:func:`file_perms`), so the copy is never more readable than its source.

    A text file is UTF-8 whatever the locale; a character UTF-8 cannot hold (a file name's
    undecodable byte, which Python keeps as a lone surrogate) is written as its escape
    (``\\udcff``), so that a name the file system allows never fails a write.

    Raises
    ------
    InputError
        ``path`` is guarded (:func:`guard`): a file that no crosslift run wrote.
    """
    path = os.fspath(path)
    if _GUARDED and _key(path) in _GUARDED:
        raise InputError(f"{path} was not written by crosslift and is not replaced; move it away or "
                         "choose another output folder")
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    try:
        text = {} if "b" in mode else {"encoding": "utf-8", "errors": "backslashreplace"}
        with os.fdopen(fd, mode, **text) as fh:
            yield fh
        os.chmod(tmp, perms & 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
