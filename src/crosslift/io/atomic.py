"""Atomic file writes: a temporary file beside the target, renamed over it on success.

A reader never sees a half-written file, and a failed or interrupted write leaves the old file
(or none) in place. A file that no crosslift run wrote can be guarded (:func:`guard`): while
guarded, no atomic write replaces it. Whoever owns a folder can ask to hear of every write into
it before the write begins (:func:`on_write`): the output folder's manifest names a file before
it exists, so a run killed while writing it leaves nothing the next run takes for the user's.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
import tempfile
from collections.abc import Iterator
from typing import IO, Any

from crosslift.errors import InputError
from crosslift.io.paths import StrPath

__all__ = ["atomic_write", "guard", "unguard", "file_perms", "on_write", "off_write", "temp_target"]

# the user's own files in an output folder (crosslift.io.outdir): never replaced by a write
_GUARDED: set[str] = set()
# called with the target's path before each write (crosslift.io.outdir records it)
_ON_WRITE: list = []
# the temporary file of a write: "." + the target's name + mkstemp's random part + ".tmp"
_TEMP = re.compile(r"^\.(.+)\.[A-Za-z0-9_]{6,}\.tmp$")


def on_write(fn) -> None:
    """Call ``fn(path)`` before every later :func:`atomic_write` (until :func:`off_write`)."""
    _ON_WRITE.append(fn)


def off_write(fn) -> None:
    """Undo :func:`on_write`."""
    with contextlib.suppress(ValueError):
        _ON_WRITE.remove(fn)


def temp_target(name: str) -> str | None:
    """The name of the file whose temporary file :func:`atomic_write` names ``name``, else None."""
    m = _TEMP.match(name)
    return m.group(1) if m else None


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
def atomic_write(path: StrPath, mode: str = "w", perms: int = 0o666) -> Iterator[IO[Any]]:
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
    for fn in list(_ON_WRITE):
        fn(path)
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    try:
        # text is UTF-8, and a file name's undecodable byte is written as its escape
        f = os.fdopen(fd, mode) if "b" in mode else os.fdopen(fd, mode, encoding="utf-8", errors="backslashreplace")
        with f as fh:
            yield fh
        os.chmod(tmp, perms & 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
