"""Vectorized tokenizing of text mesh formats (OBJ, OFF): whitespace, tokens per line, and the
leading values of every line, on a uint8 buffer of the file's bytes."""

from __future__ import annotations

import os
import warnings
from typing import IO

import numpy as np
from numpy.typing import DTypeLike

from crosslift.errors import MeshError
from crosslift.io.paths import StrPath, read_regular
from crosslift.limits import mesh_file_bytes, require_memory

__all__ = ["write_rows", "read_text_mesh_bytes", "WHITESPACE", "tokens_per_line", "leading_values", "parse_numbers",
           "blank_comments"]

# bytes that separate tokens: tab, newline, vertical tab, form feed, carriage return, space
WHITESPACE = np.zeros(256, dtype=bool)
WHITESPACE[[9, 10, 11, 12, 13, 32]] = True


def tokens_per_line(buf: np.ndarray, ls: np.ndarray) -> np.ndarray:
    """Number of whitespace-separated tokens on every line (line starts ``ls``) of ``buf``."""
    ws = WHITESPACE[buf]
    start = ~ws
    start[1:] &= ws[:-1]
    return np.add.reduceat(start, ls, dtype=np.int64) if len(ls) else np.zeros(0, np.int64)


def leading_values(flat: np.ndarray, counts: np.ndarray, k: int) -> np.ndarray:
    """The first ``k`` values of every line (lines with ``counts`` values each, all >= k)."""
    if np.all(counts == k):
        return flat.reshape(-1, k)
    st = np.cumsum(counts) - counts
    return flat[st[:, None] + np.arange(k)]


def parse_numbers(buf: np.ndarray | bytes, n_tokens: int, dtype: DTypeLike = np.float64) -> np.ndarray | None:
    """All whitespace-separated numbers of ``buf`` in one C pass; None when fewer than
    ``n_tokens`` parse (a malformed number stops ``np.fromstring``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        try:
            vals = np.fromstring(np.asarray(buf, np.uint8).tobytes(), dtype=dtype, sep=" ")
        except ValueError:  # numpy 2 raises where numpy 1 warned and stopped
            return None
    return vals if len(vals) == n_tokens else None


def blank_comments(buf: np.ndarray | bytes, comment: int = ord("#")) -> np.ndarray:
    """``buf`` (uint8, a copy) with every byte from a comment character to the end of its line
    turned into a space; the newlines stay."""
    buf = np.array(buf, dtype=np.uint8, copy=True)
    is_c = buf == comment
    if not is_c.any():
        return buf
    nl = buf == 10
    line = np.cumsum(nl) - nl  # line number of every byte
    c = np.cumsum(is_c)
    first = np.r_[0, np.flatnonzero(nl[:-1]) + 1]  # starts of the lines that hold a byte
    before = (c - is_c)[first]  # comment characters before each line starts
    buf[(c - before[line] > 0) & ~nl] = 32
    return buf


def read_text_mesh_bytes(path: StrPath) -> bytearray:
    """The bytes of a text mesh file without a UTF-8 byte-order mark.

    Windows editors write the mark; it would glue itself to the first record, drop the first
    vertex and shift every face onto the wrong vertices. Only a regular file is read, in chunks
    (:func:`crosslift.io.paths.read_regular`): a named pipe or a device is refused, a file of
    zeros stops at its first chunk; a file whose parsing the memory cannot hold is refused
    before it is parsed (:func:`crosslift.limits.mesh_file_bytes`).

    Raises
    ------
    MeshError
        The file cannot be read, is not a regular file or holds a run of NUL bytes.
    InputError
        Its parsing would need more memory than is available.
    """
    fix = "decimate or split the mesh file, or use a machine with more memory"
    try:
        require_memory(os.path.getsize(path), f"reading the mesh file {path}", fix)
        data = read_regular(path, "mesh file", MeshError, text=True)
    except OSError as exc:
        raise MeshError(f"cannot read mesh {path} ({exc}); check the path and permissions") from exc
    require_memory(mesh_file_bytes(len(data), data.count(b"\n")),
                   f"parsing the mesh file {path} ({len(data) / 2**20:,.0f} MiB)", fix)
    if data.startswith(b"\xef\xbb\xbf"):
        del data[:3]
    return data


def write_rows(fh: IO[str], rows: np.ndarray, fmt: str = "%.9g", sep: str = " ", prefix: str = "",
               chunk: int = 65536) -> None:
    """Write a 2D array as text, one line per row (as ``np.savetxt(fh, rows, fmt)``).

    Each chunk of rows is formatted by one ``%`` over a repeated line template, in C, instead of
    ``np.savetxt``'s Python loop over rows: about twice as fast on a million rows."""
    rows = np.asarray(rows)
    rows = rows.reshape(len(rows), -1)
    line = prefix + sep.join([fmt] * rows.shape[1]) + "\n"
    for s in range(0, len(rows), chunk):
        part = rows[s:s + chunk]
        fh.write((line * len(part)) % tuple(part.ravel().tolist()))
