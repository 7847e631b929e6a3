"""Checks on the paths a command writes, and the one way a file that a user or an asset names
is read: a regular file only (never a named pipe, a device or a socket), in bounded chunks."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterable
from typing import TypeAlias

from crosslift.errors import InputError

__all__ = ["StrPath", "refuse_output_over_input", "special_kind", "require_regular_file", "open_regular",
           "read_regular"]

#: a file name: a string or an ``os.PathLike`` (``pathlib.Path``)
StrPath: TypeAlias = str | os.PathLike


def refuse_output_over_input(output: StrPath, inputs: Iterable[StrPath | None]) -> None:
    """Refuse to write ``output`` when it is one of ``inputs`` (the same file, through any path
    or link): a command must not overwrite what it reads."""
    output = os.fspath(output)
    for src in inputs:
        if not src:
            continue
        src = os.fspath(src)
        same = (os.path.exists(output) and os.path.exists(src) and os.path.samefile(output, src)) or (
            os.path.realpath(output) == os.path.realpath(src))
        if same:
            raise InputError(f"the output {output} is the input {src}; choose another output name")


def special_kind(mode: int) -> str | None:
    """What a file of ``st_mode`` ``mode`` is when it is not a regular file ("a named pipe
    (FIFO)", "a device", "a socket", "a folder"), else None."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a named pipe (FIFO)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a regular file"


def _refusal(path, what: str, kind: str) -> str:
    return f"{what} {os.fspath(path)} is {kind}, not a regular file; give the path of a file"


def require_regular_file(path, what: str, error=InputError) -> None:
    """Refuse (``error``) a ``path`` that exists but is not a regular file: reading a named pipe
    waits forever for a writer, a device (``/dev/zero``) never ends. A missing path passes (its
    reader says so)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return
    kind = special_kind(mode)
    if kind is not None:
        raise error(_refusal(path, what, kind))


def open_regular(path, what: str, error=InputError):
    """Open ``path`` for reading in binary, refusing (``error``) anything but a regular file.

    The file is opened without blocking and checked on the open descriptor, so a named pipe
    swapped in after a check cannot block the open or the read.

    Raises
    ------
    OSError
        The file cannot be opened (missing, no permission).
    """
    fd = os.open(os.fspath(path), os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        kind = special_kind(os.fstat(fd).st_mode)
        if kind is not None:
            raise error(_refusal(path, what, kind))
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def read_regular(path, what: str, error=InputError, limit: int | None = None, chunk: int = 1 << 24,
                 text: bool = False) -> bytearray:
    """The bytes of the regular file ``path``, read in chunks (:func:`open_regular`).

    Parameters
    ----------
    limit : int, optional
        Refuse a file of more bytes, before reading it.
    text : bool
        Refuse a file with a run of NUL bytes (:data:`MAX_NUL` in one chunk), which no text
        file holds, at the first chunk that has it: a sparse file of zeros is not read to its
        end.

    Raises
    ------
    error
        Not a regular file, over ``limit``, or (``text``) NUL bytes.
    OSError
        The file cannot be opened or read.
    """
    with open_regular(path, what, error) as fh:
        size = os.fstat(fh.fileno()).st_size
        if limit is not None and size > limit:
            raise error(f"{what} {os.fspath(path)} has {size:,} bytes, more than the {limit:,} such a file may "
                        "have; check that it is the right file")
        # grown chunk by chunk (a large block grows in place): what is refused stops at its chunk
        data = bytearray()
        while True:
            part = fh.read(chunk)
            if not part:
                return data
            if text:
                _refuse_nul(part, data, path, what, error)
            data += part
            if limit is not None and len(data) > limit:  # a file that grows while it is read
                raise error(f"{what} {os.fspath(path)} has more than the {limit:,} bytes such a file may have")


# NUL bytes in one chunk past which a text file is a zero-filled (sparse) or binary region; a
# stray NUL byte is left to the parser, which names the line it spoils
MAX_NUL = 4096


def _refuse_nul(part, before, path, what: str, error) -> None:
    """Refuse the chunk ``part`` (read after the bytes ``before``) when it holds
    :data:`MAX_NUL` NUL bytes or more."""
    if part.count(b"\0") >= MAX_NUL:
        nul = part.find(b"\0")
        line = before.count(b"\n") + part.count(b"\n", 0, nul) + 1
        raise error(f"{what} {os.fspath(path)}, line {line}: NUL bytes, which no text file holds "
                    "(a binary, damaged or zero-filled file); re-export it as text")
