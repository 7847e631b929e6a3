"""One mesh of a batch, in whatever process runs it (a local worker process or a Ray task):
the same :func:`crosslift.cli.run_cmd.run_job` as ``crosslift run``, turned into a result row.
Stage lines and any internal traceback go to ``OUT/<name>/batch.log``."""

from __future__ import annotations

import contextlib
import os
import resource
import signal
import socket
import sys
import time
import traceback
from datetime import UTC, datetime

from crosslift.batch.inputs import content_hash
from crosslift.batch.results import new_row, one_line
from crosslift.cli import memory_line, os_error_message
from crosslift.cli.run_cmd import run_job
from crosslift.errors import CrossLiftError, TimeLimitError
from crosslift.progress import Progress

__all__ = ["run_one", "reset_peak_rss", "peak_rss_mb", "remove_partial_files", "TEST_KILL_ENV", "test_kill_names"]

# Test hook: a comma-separated list of mesh names whose worker kills itself (SIGKILL, as the
# kernel's out-of-memory killer would) on its first attempt, so the tests can check that a lost
# worker is retried. The first attempt leaves a marker file in the mesh's folder. The backends
# read it in the batch's own process and hand it to the workers (a Ray cluster's workers do not
# see the driver's environment).
TEST_KILL_ENV = "CROSSLIFT_BATCH_TEST_KILL"
_KILL_MARKER = ".test-killed-once"


def remove_partial_files(folder) -> int:
    """Delete the temporary files that :func:`crosslift.io.atomic.atomic_write` leaves when its
    process is killed mid-write (``.NAME.*.tmp``), so a stopped mesh leaves no half-written file.
    Returns how many were removed."""
    n = 0
    for root, _, files in os.walk(folder):
        for f in files:
            if f.startswith(".") and f.endswith(".tmp"):
                try:
                    os.unlink(os.path.join(root, f))
                    n += 1
                except OSError:
                    pass
    return n


def reset_peak_rss() -> None:
    """Start a new peak-RSS measurement in this process (Linux: ``clear_refs`` 5), so a worker
    process that runs several meshes (Ray reuses them) reports each mesh's own peak."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def peak_rss_mb() -> float | None:
    """Peak resident memory of this process since :func:`reset_peak_rss`, in MiB."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return round(int(line.split()[1]) / 1024.0, 1)
    except OSError:
        pass
    try:

        r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return round(r / (1024.0 * 1024.0) if sys.platform == "darwin" else r / 1024.0, 1)
    except (ImportError, OSError):  # pragma: no cover - not on Linux or macOS
        return None


def test_kill_names() -> str:
    return os.environ.get(TEST_KILL_ENV, "")


def _test_fault(job, names: str) -> None:
    names = [t.strip() for t in names.split(",") if t.strip()]
    if job.name not in names:
        return
    marker = os.path.join(job.args.out, _KILL_MARKER)
    if os.path.exists(marker):
        os.unlink(marker)
        return
    os.makedirs(job.args.out, exist_ok=True)
    with open(marker, "w") as fh:
        fh.write(str(os.getpid()))
    os.kill(os.getpid(), signal.SIGKILL)


def _failure(exc: BaseException, log, log_path: str) -> dict:
    """The status and error of a mesh that raised ``exc``: the one line ``crosslift run`` prints
    for it (an internal error's traceback goes to ``log``)."""
    if isinstance(exc, TimeLimitError):
        return dict(status="timeout", error=one_line(exc))
    if isinstance(exc, CrossLiftError):
        return dict(status="failed", error=one_line(exc))
    if isinstance(exc, MemoryError):
        return dict(status="failed", error=memory_line("batch"))
    if isinstance(exc, OSError):
        # a full disk, a folder without write permission: the same line as crosslift run
        return dict(status="failed", error=one_line(os_error_message(exc)))
    with contextlib.suppress(OSError):
        traceback.print_exc(file=log)
    return dict(status="failed", error=one_line(f"internal error: {type(exc).__name__}: {exc} "
                                                f"(traceback in {log_path})"))


def _run(job, prior, log, row: dict, test_kill: str) -> None:
    """Run the mesh of ``job`` into ``row`` (its status, error and metrics)."""
    _test_fault(job, test_kill)
    row["content_hash"] = job.content_hash or content_hash(job.input)
    res = run_job(job.args, Progress(stream=log), prior=prior)
    m = res.metrics or {}
    row.update(quads=m.get("quads"), sj_mean=m.get("sj_mean"), iv_pct=m.get("iv_pct"))
    bad = [text for ok, text in res.status if not ok]
    row["status"] = "failed" if bad else "ok"
    row["error"] = one_line("; ".join(bad)) if bad else None
    served = getattr(prior, "served_by", None)
    if served:
        row["prior_pid"] = served


class _Log:
    """``OUT/<name>/batch.log``, whose writes never fail the mesh: on a full disk the log is
    what is lost, not the result row."""

    def __init__(self, path: str):
        try:
            # a file name's undecodable byte is written as its escape
            self.fh = open(path, "w", encoding="utf-8", errors="backslashreplace")
        except OSError:
            self.fh = None

    def write(self, text: str) -> None:
        if self.fh is not None:
            with contextlib.suppress(OSError):
                self.fh.write(text)

    def flush(self) -> None:
        if self.fh is not None:
            with contextlib.suppress(OSError):
                self.fh.flush()

    def close(self) -> None:
        if self.fh is not None:
            with contextlib.suppress(OSError):
                self.fh.close()


def run_one(job, prior=None, attempt: int = 1, test_kill: str = "") -> dict:
    """Run ``job`` (a :class:`crosslift.batch.inputs.Job`) and return its result row.

    Never raises for a failure of the mesh: a :class:`CrossLiftError` becomes status ``failed``
    (``timeout`` for a time limit) with its one-line message, an OS error (a full disk) the line
    ``crosslift run`` prints for it; any other exception ``failed`` with ``internal error: ...``
    (the traceback in ``OUT/<name>/batch.log``).
    """
    reset_peak_rss()
    t0 = time.perf_counter()
    row = new_row(job)
    row.update(attempts=attempt, host=socket.gethostname(), pid=os.getpid())
    log_path = os.path.join(job.args.out, "batch.log")
    log = None
    try:
        os.makedirs(job.args.out, exist_ok=True)
        log = _Log(log_path)
        log.write(f"crosslift batch: {job.input} (attempt {attempt}, pid {os.getpid()})\n")
        log.flush()
        _run(job, prior, log, row, test_kill)
    except Exception as exc:  # noqa: BLE001 - one mesh's failure must not stop the batch
        row.update(_failure(exc, log or _Log(os.devnull), log_path))
    row["seconds"] = round(time.perf_counter() - t0, 3)
    row["peak_rss_mb"] = peak_rss_mb()
    row["finished"] = datetime.now(UTC).isoformat(timespec="seconds")
    if log is not None:
        log.write(f"status: {row['status']}" + (f": {row['error']}" if row["error"] else "") + "\n")
        log.close()
    return row
