"""``OUT/results.jsonl``: one JSON object per finished mesh.

Rows are appended as meshes finish, each with a single ``write`` of one whole line to a file
opened for appending, then flushed to disk (``fsync``): a crash or Ctrl-C can at worst leave a
torn last line after the last finished row, which :meth:`ResultsFile.read` ignores, so no
finished result is ever lost. Rewrites (the start of a batch, a resume) go through
:func:`crosslift.io.atomic.atomic_write`.
"""

from __future__ import annotations

import json
import math
import os

from crosslift.io.atomic import atomic_write
from crosslift.redact import redact_text

__all__ = ["ROW_FIELDS", "STATUSES", "ResultsFile", "new_row", "one_line"]

# "skipped": how an earlier version recorded a mesh kept by --resume (now "ok" with "resumed")
STATUSES = ("ok", "failed", "timeout", "skipped")
ROW_FIELDS = ("name", "input", "content_hash", "options_hash", "status", "error", "quads", "sj_mean",
              "iv_pct", "seconds", "peak_rss_mb", "attempts", "source", "out", "host", "pid", "finished", "resumed")


def one_line(text, limit: int = 400) -> str:
    """An error message as one line of at most ``limit`` characters, without a credential it
    may quote (:func:`crosslift.redact.redact_text`)."""
    s = " ".join(redact_text(str(text)).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def new_row(job) -> dict:
    """The row of ``job`` before it runs (status ``failed`` until the worker says otherwise)."""
    row = dict.fromkeys(ROW_FIELDS)
    row.update(name=job.name, input=job.input, content_hash=job.content_hash, options_hash=job.options_hash,
               status="failed", source=job.source, out=job.name, attempts=1, resumed=False)
    return row


def _clean(v):
    # NaN/inf are not JSON: written as null
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


class ResultsFile:
    """Reader and appender of ``results.jsonl``."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self._fd = None
        self.torn = 0  # lines that could not be read (a torn last line after a crash)

    def read(self) -> list[dict]:
        """Every readable row, in file order (none when the file does not exist). A line that
        is not one JSON object in UTF-8 (torn by a crash, or a byte changed) is left out and
        counted in :attr:`torn`: its mesh runs again."""
        rows = []
        self.torn = 0
        try:
            fh = open(self.path, "rb")
        except FileNotFoundError:
            return rows
        with fh:
            for raw in fh:
                if not raw.strip():
                    continue
                try:
                    row = json.loads(raw.decode("utf-8"))
                except (UnicodeDecodeError, json.JSONDecodeError):
                    self.torn += 1
                    continue
                if isinstance(row, dict) and "name" in row and "status" in row:
                    rows.append(row)
        return rows

    def reset(self, rows=()) -> None:
        """Replace the file by ``rows`` (atomically)."""
        self.close()
        with atomic_write(self.path) as fh:
            for row in rows:
                fh.write(json.dumps({k: _clean(v) for k, v in row.items()}) + "\n")

    def append(self, row: dict) -> None:
        """Add one row: one write of one line, then fsync."""
        if self._fd is None:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        data = (json.dumps({k: _clean(v) for k, v in row.items()}) + "\n").encode()
        n = os.write(self._fd, data)
        if n != len(data):  # pragma: no cover - a full disk
            raise OSError(f"short write to {self.path}")
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
