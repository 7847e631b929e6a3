"""One piece of work run in a second process while this one goes on.

``crosslift run`` on a large input simplifies the working mesh (:mod:`crosslift.quad.working_mesh`)
while it computes the field: both take seconds, neither needs the other, and each keeps one core
busy (the simplifiers hold Python's GIL, so a thread would not run beside the field: two threads
took longer than the two steps one after the other; benchmarks/README.md, "Two processes in
`crosslift run`"). The child is forked, so
the mesh is shared with it, not copied; only the result comes back through a pipe.

Where ``fork`` is not available (Windows, macOS's default) or fails, in a daemonic process (a
worker of ``crosslift batch``, whose siblings use the other cores) and in a process with more
than one thread (the studio's server), the work is done in this process when its result is
asked for: the outcome is the same, only later.

The child never outlives this process (:func:`crosslift.signals.die_with_parent`), holds no
lock of it (:mod:`crosslift.io.outdir` drops its locks in forked children), ignores Ctrl-C (the
parent decides), unwinds quietly on SIGTERM or SIGHUP (its atomic writes remove their temporary
files) and always ends with ``os._exit``: it never prints a traceback. The stop signals are held
back while it is forked (:func:`crosslift.signals.deferred`).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import threading
import weakref

from crosslift import signals

__all__ = ["Ahead", "BackgroundError", "children_stopped"]

# the children running now (an Ahead whose result is not taken yet)
_LIVE: weakref.WeakSet = weakref.WeakSet()


class BackgroundError(RuntimeError):
    """The background process ended without a result (killed, out of memory)."""


def _work(conn, fn, args) -> int:
    try:
        out = (True, fn(*args))
    except signals.ChildStopped:
        return 1  # stopped by the parent (cancel) or a signal: no one waits for a result
    except BaseException as exc:  # noqa: BLE001 - handed to the parent, which decides
        out = (False, exc)
    with signals.deferred():  # nothing cuts the hand-over short
        try:
            conn.send(out)
        except Exception as exc:  # noqa: BLE001 - an exception that does not pickle: its text
            conn.send((False, BackgroundError(f"{type(out[1]).__name__}: {out[1]}" if not out[0] else str(exc))))
        conn.close()
    return 0


def _child(conn, fn, args, parent):
    code = 1
    try:
        signals.child_signals()
        signals.die_with_parent(parent)
        code = _work(conn, fn, args)
    except BaseException:  # noqa: BLE001 - a child says nothing; the parent sees no result
        code = 1
    finally:
        os._exit(code)


@contextlib.contextmanager
def children_stopped():
    """On any exception out of the block (an interrupt above all), stop the children started in
    it whose result was not taken: none of them goes on writing once the block has unwound."""
    before = set(_LIVE)
    try:
        yield
    except BaseException:
        for child in list(_LIVE):
            if child not in before:
                child.cancel()
        raise


class Ahead:
    """``fn(*args)`` started now in a forked process; :meth:`result` waits for it.

    Parameters
    ----------
    fn : callable (a module-level function)
    *args : its arguments (inherited by the child, not pickled)
    key : any, optional
        What the result is for; the caller compares it before using the result.

    Examples
    --------
    >>> a = Ahead(pow, 2, 10)
    >>> a.result()
    1024
    """

    def __init__(self, fn, *args, key=None):
        self.fn, self.args, self.key = fn, args, key
        self.forked = False
        self._proc = self._conn = None
        self._done = None
        self._cancelled = False
        if mp.current_process().daemon or threading.active_count() > 1:
            # a worker of a process pool (crosslift batch) may not have children, and its
            # siblings keep the other cores busy anyway; a fork copies only the calling thread, so
            # a lock another thread holds (the allocator's, BLAS's) would stay locked in the child
            # (the studio's server threads)
            return
        try:
            ctx = mp.get_context("fork")
            self._conn, send = ctx.Pipe(duplex=False)
            self._proc = ctx.Process(target=_child, args=(send, fn, args, os.getpid()), daemon=True)
        except (ValueError, OSError):
            self._proc = self._conn = None
            return
        self._start(send)

    def _start(self, send):
        try:
            with signals.deferred():
                self._proc.start()
                self.forked = True
                _LIVE.add(self)
            send.close()  # a stop signal held back during the fork may be raised up to here
        except BaseException as exc:
            with contextlib.suppress(OSError):
                send.close()
            if self.forked:
                self.cancel()  # stopped while forking: the child goes with this process
                raise
            self._proc = self._conn = None
            if not isinstance(exc, OSError):
                raise

    def result(self):
        """The value of ``fn(*args)``; its exception is raised here. Without a child (no
        ``fork``) the work runs now, in this process. Raises :class:`BackgroundError` when the
        child ended without a result."""
        if self._done is not None:
            return self._done
        if self._cancelled or (self.forked and self._proc is None):
            raise BackgroundError("the background work was stopped before its result was taken")
        if not self.forked:
            self._done = self.fn(*self.args)
            return self._done
        try:
            ok, value = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise BackgroundError(f"the background process ended without a result (exit code "
                                  f"{self._finish()})") from exc
        self._finish()
        if not ok:
            raise value
        self._done = value
        return value

    def cancel(self):
        """Stop the child if it still runs (its result is not needed); :meth:`result` then
        raises :class:`BackgroundError`."""
        self._cancelled = self._done is None
        if self.forked and self._proc is not None and self._proc.is_alive():
            self._proc.terminate()
        self._finish()

    def _finish(self):
        _LIVE.discard(self)
        if self._proc is None:
            return None
        self._proc.join()
        code = self._proc.exitcode
        self._conn.close()
        self._proc = None
        return code
