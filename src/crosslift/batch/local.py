"""The local backend: one process per mesh, at most N at once.

Each mesh runs in a fresh process forked from a server process that has already imported
CrossLift (``forkserver``, where the platform has it), so a mesh costs no import time, and a
crash or an out-of-memory kill takes down that one mesh: the scheduler sees the process end
without a result, runs the mesh again up to ``retries`` times, then records it as ``failed``.
A mesh that runs past its ``time_limit`` is stopped and recorded as ``timeout``. The workers
share the batch's process group and end with it, however it ends.
"""

from __future__ import annotations

import collections
import multiprocessing as mp
import multiprocessing.connection
import signal
import time
from dataclasses import dataclass, field

from crosslift import signals
from crosslift.batch.results import new_row
from crosslift.batch.worker import remove_partial_files, run_one, test_kill_names

__all__ = ["Stop", "run_local", "describe_exit", "died_row", "timeout_row"]

# imported once by the fork server, so that every mesh process starts with them loaded: what a
# run imports on its way (most of the time of a small mesh in a fresh process)
_PRELOAD = ["crosslift.batch.worker", "crosslift.pipeline", "crosslift.outputs", "crosslift.config",
            "crosslift.priors", "crosslift.viz.pictures", "crosslift.viz.report", "crosslift.quad.seamless",
            "crosslift.quad.extract", "crosslift.evaluate.quality", "crosslift.field.multi_view",
            "crosslift.views.raycast", "crosslift.mesh.load", "scipy.spatial", "scipy.special", "matplotlib.cm",
            "matplotlib.colors", "PIL.PngImagePlugin", "cv2", "igl", "embreex.rtcore_scene", "cholespy",
            "cvxopt.cholmod", "trimesh"]


@dataclass
class Stop:
    """Set by the first Ctrl-C (``requested``: start no new mesh, let the running ones finish)
    and the second (``abort``: stop the running ones at once). The signal handler only sets
    flags and queues its message: the backend's loop prints it (:meth:`drain`), since printing
    from a handler can interrupt a print in progress."""

    requested: bool = False
    abort: bool = False
    messages: list = field(default_factory=list)

    def drain(self, say) -> None:
        while self.messages:
            say(self.messages.pop(0))


@dataclass
class _Slot:
    proc: object
    job: object
    attempt: int
    start: float


def describe_exit(code) -> str:
    if code is None:
        return "no exit status"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def died_row(job, attempts: int, how: str, seconds: float) -> dict:
    row = new_row(job)
    row.update(status="failed", attempts=attempts, seconds=round(seconds, 3),
               error=f"the worker process died ({how}) on each of {attempts} attempt(s); an out-of-memory "
                     "kill looks like this: give the mesh more memory or ask for fewer quads")
    return row


def timeout_row(job, attempts: int, seconds: float) -> dict:
    row = new_row(job)
    row.update(status="timeout", attempts=attempts, seconds=round(seconds, 3),
               error=f"stopped after {seconds:.1f} s: over the time limit of {job.time_limit:g} s per mesh "
                     "(--time-limit)")
    return row


def _child_main(job, conn, attempt: int, test_kill: str) -> None:
    # Ctrl-C in the terminal reaches the whole process group: the batch decides what stops
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # a batch killed in any way (kill -9 included) takes its workers with it at once: the worker's
    # parent is the fork server (which goes with it, Linux's parent-death signal), and the batch
    # itself is the only reader of the pipe the row goes through
    signals.die_with_parent()
    signals.watch_pipe(conn.fileno())
    row = run_one(job, attempt=attempt, test_kill=test_kill)
    conn.send(row)
    conn.close()


def _context():
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(_PRELOAD)
        return ctx
    return mp.get_context("spawn")


def _kill(slot) -> None:
    """Stop a mesh's process and remove what it was writing."""
    if slot.proc.is_alive():
        slot.proc.kill()
    slot.proc.join(10)
    remove_partial_files(slot.job.args.out)


def run_local(jobs, on_row, stop: Stop, n_jobs: int, retries: int = 1, log=None) -> None:
    """Run ``jobs`` in up to ``n_jobs`` processes; ``on_row(row)`` gets each finished row.

    Returns when every job has a row, or after ``stop`` (unfinished jobs get no row).
    """
    ctx = _context()
    kill = test_kill_names()
    queue = collections.deque((job, 1) for job in jobs)
    running: dict = {}  # result pipe -> _Slot
    say = log or (lambda text: None)
    try:
        while queue or running:
            stop.drain(say)
            if stop.abort:
                break
            while queue and len(running) < n_jobs and not stop.requested:
                job, attempt = queue.popleft()
                r, w = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_child_main, args=(job, w, attempt, kill), daemon=True,
                                   name=f"crosslift-batch-{job.name}")
                proc.start()
                w.close()  # the child holds the only write end: its death reads as end of file
                running[r] = _Slot(proc, job, attempt, time.monotonic())
            if not running:
                break
            now = time.monotonic()
            limits = [s.start + s.job.time_limit - now for s in running.values() if s.job.time_limit]
            wait = max(0.0, min([0.25] + limits))
            for conn in mp.connection.wait(list(running), timeout=wait):
                slot = running.pop(conn)
                try:
                    row = conn.recv()
                except (EOFError, OSError):
                    row = None
                conn.close()
                slot.proc.join(10)
                if row is None or slot.proc.is_alive():
                    _kill(slot)  # a process that died mid-write may have left temporary files
                if row is not None:
                    on_row(row)
                    continue
                how = describe_exit(slot.proc.exitcode)
                if slot.attempt <= retries:
                    say(f"{slot.job.name}: the worker process died ({how}); running it again "
                        f"(attempt {slot.attempt + 1} of {retries + 1})")
                    queue.appendleft((slot.job, slot.attempt + 1))
                else:
                    on_row(died_row(slot.job, slot.attempt, how, time.monotonic() - slot.start))
            now = time.monotonic()
            for conn, slot in list(running.items()):
                lim = slot.job.time_limit
                if lim and now - slot.start > lim:
                    running.pop(conn)
                    _kill(slot)
                    conn.close()
                    on_row(timeout_row(slot.job, slot.attempt, now - slot.start))
    finally:
        for conn, slot in running.items():
            _kill(slot)
            conn.close()
