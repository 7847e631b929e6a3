"""Stop signals and child processes: every stop ends the same way, and no child outlives its parent.

* :func:`stop_on_signals` turns SIGINT, SIGTERM and SIGHUP into exceptions
  (``KeyboardInterrupt``, :class:`crosslift.errors.Terminated`, :class:`crosslift.errors.Hangup`),
  so the ``with`` blocks on the way out remove temporary files, write the output folder's
  manifest and release its lock; the command line then prints one line and exits with
  :data:`EXIT_CODES` (130, 143, 129). The first signal raises; a second one while the first is
  unwinding is only recorded (it would cut the clean-up short).
* A signal whose exception was swallowed (raised inside an interpreter callback, which only
  prints ``Exception ignored``) is raised again at the next stage (:func:`check`).
* :func:`deferred` holds the stop signals back while a process forks, so neither the fork
  machinery nor the child sees them half-way; a forked child calls :func:`child_signals` and
  :func:`die_with_parent` first.
* :func:`watch_pipe` ends a process whose parent (the reader of a pipe it writes) is gone, for a
  child that is not its parent's own (the batch's workers are forked by a fork server);
  :func:`watch_process` one whose driver on the same machine is gone (a Ray worker, whose
  parent is Ray's own).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import select
import signal
import sys
import threading
import time

from crosslift.errors import Hangup, Terminated

__all__ = ["EXIT_CODES", "STOP_SIGNALS", "stop_on_signals", "install", "check", "delivered", "deferred",
           "child_signals", "die_with_parent", "watch_pipe", "watch_process", "stop_line", "report", "ChildStopped"]

STOP_SIGNALS = tuple(s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None)
# the shell's convention: 128 + the signal's number
EXIT_CODES = {KeyboardInterrupt: 130, Terminated: 143, Hangup: 129}
_EXCEPTIONS: dict[int, type[KeyboardInterrupt]] = {signal.SIGINT: KeyboardInterrupt, signal.SIGTERM: Terminated}
if hasattr(signal, "SIGHUP"):
    _EXCEPTIONS[signal.SIGHUP] = Hangup
PR_SET_PDEATHSIG = 1


class _State:
    pending: int | None = None  # the signal received and not yet reported by the command line
    raised_at: float = 0.0
    holding: int = 0  # inside deferred(): a signal is kept for its end
    held: int | None = None


_STATE = _State()


class ChildStopped(BaseException):
    """SIGTERM or SIGHUP in a forked child (:func:`child_signals`): unwinds its work quietly."""


def _handler(signum, frame):
    if _STATE.holding:
        _STATE.held = signum  # a signal the kernel let through before the block began
        return
    if _STATE.pending is not None and time.monotonic() - _STATE.raised_at < 5.0:
        return  # the first one is unwinding; the clean-up must run to its end
    _STATE.pending, _STATE.raised_at = signum, time.monotonic()
    raise _EXCEPTIONS.get(signum, KeyboardInterrupt)()


def install() -> dict:
    """Raise on the stop signals from now on (main thread only); returns the handlers replaced."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, _handler) for s in STOP_SIGNALS}


@contextlib.contextmanager
def stop_on_signals():
    """:func:`install` for the length of the block; the old handlers come back after it."""
    old = install()
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def check() -> None:
    """Raise the exception of a stop signal received whose first raise was swallowed."""
    signum = _STATE.pending
    if signum is not None:
        _STATE.pending = None
        raise _EXCEPTIONS.get(signum, KeyboardInterrupt)()


def delivered() -> None:
    """The command line has reported the stop: nothing is pending any more, and the process ends
    with the stop's exit code."""
    _STATE.pending = None
    if sys.implementation.name == "cpython":
        # CPython remembers a KeyboardInterrupt that crossed code run through PyRun_String (some
        # extension modules import that way) and would end the process by SIGINT instead of its
        # exit code; a PyRun_String that succeeds forgets it
        with contextlib.suppress(Exception):
            ctypes.pythonapi.PyRun_SimpleString(b"pass")


_WHAT = {KeyboardInterrupt: "interrupted", Terminated: "terminated (SIGTERM)", Hangup: "hung up (SIGHUP)"}


def report(exc: BaseException) -> int:
    """Say the stop's one line on stderr (a terminal that hung up takes nothing: never an error)
    and return its exit code; nothing is pending any more (:func:`delivered`)."""
    line, code = stop_line(exc)
    delivered()
    with contextlib.suppress(OSError, ValueError):
        print(line, file=sys.stderr, flush=True)
    return code


def stop_line(exc: BaseException) -> tuple[str, int]:
    """The one line and the exit code (:data:`EXIT_CODES`) of a stop: a ``KeyboardInterrupt``
    or a subclass."""
    kind = next((k for k in (Hangup, Terminated) if isinstance(exc, k)), KeyboardInterrupt)
    return f"crosslift: {_WHAT[kind]}; no partial output files were left", EXIT_CODES[kind]


def _mask(how) -> None:
    if how is not None and hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(how, STOP_SIGNALS)


@contextlib.contextmanager
def deferred():
    """Hold the stop signals back for the block, e.g. a fork, and raise the one received at its
    end: the kernel keeps them pending (the child starts with them held too, and
    :func:`child_signals` lets them in once its handlers are set), and one that reached Python
    before the block began waits for its end as well."""
    _mask(getattr(signal, "SIG_BLOCK", None))
    _STATE.holding += 1
    try:
        yield
    finally:
        _STATE.holding -= 1
        _mask(getattr(signal, "SIG_UNBLOCK", None))
        if not _STATE.holding and _STATE.held is not None:
            signum, _STATE.held = _STATE.held, None
            _handler(signum, None)


def _child_handler(signum, frame):
    if getattr(_child_handler, "stopping", False):
        os._exit(128 + signum)
    _child_handler.stopping = True
    raise ChildStopped()


def child_signals() -> None:
    """In a forked child: Ctrl-C is its parent's to decide (ignored here); SIGTERM and SIGHUP
    raise :class:`ChildStopped`, so its atomic writes remove their temporary files; then the
    signals held back by :func:`deferred` are let in."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for s in STOP_SIGNALS:
        if s != signal.SIGINT:
            signal.signal(s, _child_handler)
    _mask(getattr(signal, "SIG_UNBLOCK", None))


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.2)
    os._exit(1)


def die_with_parent(parent: int | None = None) -> None:
    """End this (forked) process when its parent ends, however it ends (kill -9 included):
    Linux's parent-death signal (SIGKILL), else a thread that watches the parent's id.
    ``parent``: the parent's pid seen before the fork (a parent already gone ends this one now)."""
    set_by_kernel = False
    if sys.platform.startswith("linux"):
        try:
            set_by_kernel = ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            set_by_kernel = False
    if parent is not None and os.getppid() != parent:
        os._exit(1)  # the parent died before the signal was asked for
    if not set_by_kernel and parent is not None:
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="crosslift-parent-watch").start()


def _watch(fd: int) -> None:
    p = select.poll()
    p.register(fd, select.POLLERR | select.POLLHUP)
    while True:
        try:
            if p.poll():
                break
        except InterruptedError:  # pragma: no cover - poll is retried by Python itself
            continue
    os.kill(os.getpid(), signal.SIGKILL)


def watch_pipe(fd: int) -> None:
    """End this process (SIGKILL) as soon as the reading end of the pipe ``fd`` writes to is closed:
    its reader, the process that waits for this one's result, is gone."""
    if hasattr(select, "poll"):
        threading.Thread(target=_watch, args=(fd,), daemon=True, name="crosslift-pipe-watch").start()


_WATCHED: set[int] = set()


def _alive(pid: int) -> bool:
    """Whether the process ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[-1].split()[:1] != ["Z"]
    except FileNotFoundError:
        return False
    except OSError:
        pass
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _watch_process(pid: int) -> None:
    while _alive(pid):
        time.sleep(0.25)
    os.kill(os.getpid(), signal.SIGKILL)


def watch_process(pid: int) -> None:
    """End this process (SIGKILL) within a quarter of a second of the end of the process ``pid``
    on this machine, however it ends (one watch per ``pid``: a worker that runs many tasks of
    the same driver starts one)."""
    if pid in _WATCHED:
        return
    _WATCHED.add(pid)
    threading.Thread(target=_watch_process, args=(pid,), daemon=True, name="crosslift-driver-watch").start()
