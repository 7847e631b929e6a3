"""A run owns its output folder: a lock, a manifest of what it wrote, and no stale files.

:class:`OutputFolder` is entered before a command writes anything into ``OUT``:

* it refuses, before anything is written, a folder that is or holds one of the run's inputs
  (the mesh, the reference, the images folder, the texture, the config file): the user's own
  folder is never mixed with results;
* it takes an exclusive lock on ``OUT/.crosslift.lock`` (``fcntl.flock``, the holder's pid
  written in it), so a second run into the same folder at the same time stops with one line
  instead of mixing its files with the first run's. The kernel releases the lock of a process
  that dies, however it dies, and a forked child never keeps it (it is dropped in the child), so
  a killed run's lock is taken over by the next run; the lock file is removed on the way out;
* it removes every file the previous run listed in ``OUT/manifest.json``, so a failed or
  interrupted re-run never leaves an older ``quads.obj``, ``metrics.json`` or ``report.html``
  beside the new ``config.toml``; only the caches that check themselves against the mesh and the
  cameras (:data:`CACHES`: the renders' rasters and generated guidance) stay for reuse;
* it refuses a folder that holds files no crosslift run wrote (the manifest does not list
  them), unless ``overwrite``: then the run writes beside them and they are kept, never
  removed nor replaced (:func:`crosslift.io.atomic.guard`); one with the name of an output
  (:data:`OUTPUT_NAMES`), or a ``manifest.json`` that is not crosslift's, is refused even then;
* while the run goes on, the manifest (status ``running``) names every file before it is
  written (``pending``: :func:`crosslift.io.atomic.on_write`, from this process or a forked
  child), so the folder of a run killed at any moment (kill -9 included) is recognised as
  crosslift's by the next run, retry or resume: the files it lists or names as pending, and the
  temporary files of those, are removed like any earlier output;
* on the way out (success, error or interrupt) it removes the temporary files a stopped child
  left and writes the manifest: every file the run left in the folder, and whether the run
  completed.

A refused run leaves nothing behind (no lock file, no manifest).

:class:`FolderLock` holds the same lock for a whole ``crosslift batch`` on its ``OUT``.

:class:`BesideOutput` does the same for a command that writes one named file and its side
files into a folder it does not own (``crosslift quad -o DIR/q.obj``).
"""

from __future__ import annotations

import contextlib
import fcntl
import fnmatch
import json
import os
import time
from collections.abc import Iterable

from crosslift.errors import InputError
from crosslift.io.atomic import atomic_write, guard, off_write, on_write, temp_target, unguard
from crosslift.io.paths import StrPath

__all__ = ["OutputFolder", "BesideOutput", "FolderLock", "MANIFEST", "LOCK", "CACHES", "OUTPUT_NAMES",
           "listed_files", "refuse_folder_holding_inputs", "is_output_folder"]

MANIFEST = "manifest.json"
LOCK = ".crosslift.lock"
# reused by the next run only when still valid (views.cache checks the mesh and camera key,
# priors.cache the generation record), so a re-run does not render or generate again
CACHES = ("views/rasters.npz", "guidance/")
# written next to a run by whoever started it (crosslift batch's per-mesh log): neither removed
# nor a reason to refuse the folder
ALONGSIDE = ("batch.log", ".ray-attempts")  # the Ray tasks' attempt count (batch.ray_backend)
# the files a run writes under names known before it starts (fnmatch patterns, relative to
# OUT); a user's file of such a name would be replaced, so --overwrite refuses it up front.
# Copied texture images never replace another file (crosslift.io.material).
OUTPUT_NAMES = ("config.toml", "diagnostics.json", "metrics.json", "report.html", "cameras.json",
                "coverage.png", "field.*", "quads.*", "quads_*", "views", "views/*", "guidance")


def _is_cache(rel: str) -> bool:
    return any(rel == c or (c.endswith("/") and rel.startswith(c)) for c in CACHES)


def _is_output_name(rel: str) -> bool:
    return any(fnmatch.fnmatchcase(rel, p) for p in OUTPUT_NAMES)


def _files(root: str) -> set[str]:
    """Relative paths (with '/') of the files under ``root``, without the lock and the manifest;
    a link to a folder counts as a file (never followed: its folder is not the run's)."""
    out = set()
    for d, dirs, names in os.walk(root):
        for n in names + [x for x in dirs if os.path.islink(os.path.join(d, x))]:
            rel = os.path.relpath(os.path.join(d, n), root).replace(os.sep, "/")
            if rel not in (MANIFEST, LOCK):
                out.add(rel)
    return out


def _shown(names) -> str:
    names = sorted(names)
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def _read_manifest(folder: str) -> dict | None:
    """The manifest of ``folder`` when it is crosslift's (a status and a list of files), else None."""
    try:
        with open(os.path.join(folder, MANIFEST), encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("files"), list) or "status" not in data:
        return None
    return data


def listed_files(folder) -> set[str] | None:
    """The files the manifest of ``folder`` lists or names as pending (a killed run's), or None
    when it has no crosslift manifest."""
    data = _read_manifest(os.fspath(folder))
    return None if data is None else _listed(data)


def _listed(data: dict) -> set[str]:
    return {str(f) for f in data["files"]} | {str(f) for f in data.get("pending") or []}


def _foreign_manifest(folder: str) -> bool:
    """A ``manifest.json`` that crosslift did not write (another tool's): never replaced."""
    return os.path.lexists(os.path.join(folder, MANIFEST)) and _read_manifest(folder) is None


def refuse_folder_holding_inputs(folder, inputs) -> None:
    """Refuse ``folder`` as an output folder when it is one of ``inputs``, or holds one (at any
    depth, through any link): its files are the user's, which a run must not mix with results.

    Raises
    ------
    InputError
        Naming the input and the fix.
    """
    root = os.path.realpath(os.fspath(folder))
    for src in inputs:
        if not src:
            continue
        real = os.path.realpath(os.fspath(src))
        if real == root or real.startswith(root.rstrip(os.sep) + os.sep):
            raise InputError(f"output folder {os.fspath(folder)} holds the input {os.fspath(src)}; give -o a new "
                             "folder outside the input's folder (e.g. beside it)")


# the descriptors of the locks this process holds (dropped in a forked child)
_HELD: set[int] = set()


def _drop_held_locks() -> None:
    # a child forked while a lock is held must not keep it: killed with its parent or not, the
    # folder is free when the parent is gone. The descriptor is pointed at /dev/null rather than
    # closed, so the child's copy of the file object never closes another file of that number.
    if not _HELD:
        return
    nul = os.open(os.devnull, os.O_RDWR)
    for fd in list(_HELD):
        with contextlib.suppress(OSError):
            os.dup2(nul, fd)
    os.close(nul)
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_drop_held_locks)


def _holder(path: str) -> str:
    with contextlib.suppress(OSError, ValueError):
        with open(path, encoding="ascii") as fh:
            return f" (pid {int(fh.read(32).strip())})"
    return ""


def _lock(path: str, who: str = "another crosslift run"):
    """Open and lock ``path`` (without waiting) and write this process's pid in it; returns the
    open file.

    The lock file is removed on release; a run that opened it just before it went locks a file
    no one else can see, so it opens the file again."""
    while True:
        fh = open(path, "a+", encoding="ascii")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise InputError(f"output folder {os.path.dirname(path)} is in use by {who}{_holder(path)}; "
                             "wait for it to finish or choose another -o") from None
        try:
            if os.path.samestat(os.fstat(fh.fileno()), os.stat(path)):
                _HELD.add(fh.fileno())
                with contextlib.suppress(OSError):
                    fh.truncate(0)
                    fh.write(str(os.getpid()))
                    fh.flush()
                return fh
        except FileNotFoundError:
            pass
        fh.close()


def _unlock(fh, path: str) -> None:
    """Remove the lock file (still locked: whoever opened it meanwhile opens it again) and release it."""
    with contextlib.suppress(OSError):
        if os.path.samestat(os.fstat(fh.fileno()), os.stat(path)):
            os.unlink(path)
    _HELD.discard(fh.fileno())
    with contextlib.suppress(OSError):
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
    fh.close()


@contextlib.contextmanager
def _folder_held(path: str):
    """A short exclusive lock on the folder itself: the run and its forked child (which share the
    run's lock) take turns at the manifest."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        yield
        return
    try:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def is_output_folder(folder) -> bool:
    """Whether ``folder`` holds a crosslift manifest: a run's (or a killed run's) output folder."""
    return _read_manifest(os.fspath(folder)) is not None


class FolderLock:
    """Hold ``path/.crosslift.lock`` for the length of a block: ``crosslift batch`` on its OUT,
    so a second batch (or a run) into the same folder is refused in one line instead of mixing
    its ``results.jsonl`` with the first's. Released, and its file removed, on any way out; a
    killed batch's lock is free again (the kernel releases it).

    Raises
    ------
    InputError
        The folder is a file, or another batch or run holds it.
    """

    def __init__(self, path, who: str = "another crosslift batch or run"):
        self.path = os.fspath(path)
        self.who = who
        self._fh = None

    def __enter__(self):
        if os.path.exists(self.path) and not os.path.isdir(self.path):
            raise InputError(f"output folder {self.path} is a file; choose another -o")
        os.makedirs(self.path, exist_ok=True)
        self._fh = _lock(os.path.join(self.path, LOCK), self.who)
        return self

    def __exit__(self, *exc):
        if self._fh is not None:
            _unlock(self._fh, os.path.join(self.path, LOCK))
            self._fh = None
        return False


class OutputFolder:
    """Context manager that owns ``path`` for one run (see the module docstring).

    Parameters
    ----------
    path : str
        The output folder (created when missing).
    overwrite : bool
        Accept a folder holding files that no crosslift run wrote; they are kept as they are.
    keep : iterable of str
        The run's inputs (mesh, reference, images folder, texture, config): the folder must
        neither be nor hold any of them.
    command : str
        Recorded in the manifest.
    """

    def __init__(self, path: StrPath, overwrite: bool = False, keep: Iterable[StrPath] = (), command: str = "") -> None:
        self.path = os.fspath(path)
        self.overwrite = overwrite
        self.inputs = [os.fspath(k) for k in keep if k]
        self.command = command
        self._fh = None
        self.foreign: set[str] = set()
        self.pending: set[str] = set()
        self.status = "running"
        self.taken_over = False  # the folder of a run that was killed (its manifest said running)

    def __enter__(self):
        if os.path.exists(self.path) and not os.path.isdir(self.path):
            raise InputError(f"output folder {self.path} is a file; choose another -o")
        refuse_folder_holding_inputs(self.path, self.inputs)
        os.makedirs(self.path, exist_ok=True)
        self._fh = _lock(os.path.join(self.path, LOCK))
        try:
            self._clean()
        except BaseException:
            self._release()
            raise
        on_write(self._claim)
        return self

    def previous_files(self) -> set[str] | None:
        """The files the manifest lists or names as pending, or None when there is no crosslift
        manifest."""
        data = _read_manifest(self.path)
        if data is None:
            return None
        self.taken_over = data.get("status") == "running"
        return _listed(data)

    def _ours_temp(self, rel: str, listed: set) -> bool:
        """Whether ``rel`` is the temporary file of a write into a file the run owns (a write
        that was killed: its process never removed it)."""
        target = temp_target(os.path.basename(rel))
        if target is None:
            return False
        target = os.path.join(os.path.dirname(rel), target).replace(os.sep, "/")
        return target in listed or target == MANIFEST or _is_cache(target) or target in self.pending

    def _claim(self, path) -> None:
        """Name ``path`` in the manifest as pending before it is written (an atomic write's hook)."""
        rel = self._rel(path)
        if rel is None or rel in (MANIFEST, LOCK) or rel in self.pending or rel in ALONGSIDE:
            return
        self.pending.add(rel)
        with _folder_held(self.path):
            # a forked child (the field writer) claims its files too: merge, never drop its names
            self.pending |= {str(f) for f in (_read_manifest(self.path) or {}).get("pending") or []}
            self._write_manifest("running")

    def _rel(self, path) -> str | None:
        path = os.path.abspath(os.fspath(path))
        full = os.path.join(os.path.realpath(os.path.dirname(path)), os.path.basename(path))
        rel = os.path.relpath(full, os.path.realpath(self.path))
        return None if rel == "." or rel.startswith("..") else rel.replace(os.sep, "/")

    def _refuse_foreign(self, foreign: list[str]):
        if _foreign_manifest(self.path):
            raise InputError(f"output folder {self.path} holds a {MANIFEST} that crosslift did not write; "
                             "move it away or choose another -o")
        if not foreign:
            return
        if not self.overwrite:
            raise InputError(f"output folder {self.path} holds files that crosslift did not write "
                             f"({_shown(foreign)}); choose an empty or new folder, or add --overwrite to "
                             "write beside them (they are kept)")
        clash = [f for f in foreign if _is_output_name(f)]
        if clash:
            raise InputError(f"output folder {self.path} holds {_shown(clash)}, which crosslift did not write "
                             "and this run would replace; move it away or choose another -o")

    def _clean(self):
        present = _files(self.path)
        listed = self.previous_files() or set()
        listed |= {f for f in present if self._ours_temp(f, listed)}
        foreign = sorted(f for f in present - listed if not _is_cache(f) and f not in ALONGSIDE)
        self._refuse_foreign(foreign)
        self.foreign = set(foreign)
        guard(os.path.join(self.path, f) for f in self.foreign)
        removed_from = set()
        for rel in sorted(present & listed):
            if (_is_cache(rel) or rel in ALONGSIDE) and not temp_target(os.path.basename(rel)):
                continue
            with contextlib.suppress(FileNotFoundError):
                os.unlink(os.path.join(self.path, rel))
                removed_from.add(os.path.dirname(rel))
        self._remove_emptied(removed_from)
        self._write_manifest("running")

    def _remove_emptied(self, folders):
        """Remove the folders (relative) that the removal left empty, deepest first, and their
        parents up to the output folder itself; a user's empty folder stays."""
        todo = set()
        for rel in folders:
            while rel:
                todo.add(rel)
                rel = os.path.dirname(rel)
        for rel in sorted(todo, key=lambda r: -r.count("/")):
            with contextlib.suppress(OSError):
                os.rmdir(os.path.join(self.path, rel))

    def _write_manifest(self, status: str):
        files = sorted(f for f in _files(self.path) if f not in self.foreign and f not in ALONGSIDE
                       and not temp_target(os.path.basename(f)))
        data: dict[str, object] = {"status": status, "command": self.command, "files": files,
                "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        if status == "running":
            # what is being written: the next run takes these for crosslift's if this one is killed
            data.update(pid=os.getpid(), pending=sorted(self.pending))
        with atomic_write(os.path.join(self.path, MANIFEST)) as fh:
            json.dump(data, fh, indent=1)

    def _remove_temps(self):
        """Remove the temporary files a stopped writer left (a child killed mid-write)."""
        for rel in _files(self.path):
            if rel not in self.foreign and self._ours_temp(rel, set()):
                with contextlib.suppress(OSError):
                    os.unlink(os.path.join(self.path, rel))

    def _release(self):
        off_write(self._claim)
        unguard(os.path.join(self.path, f) for f in self.foreign)
        if self._fh is not None:
            _unlock(self._fh, os.path.join(self.path, LOCK))
            self._fh = None

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            status = "complete"
        elif issubclass(exc_type, KeyboardInterrupt):
            status = "interrupted"
        else:
            status = "failed"
        try:
            self.pending |= {str(f) for f in (_read_manifest(self.path) or {}).get("pending") or []}
            self._remove_temps()
            self._write_manifest(status)
        except OSError:
            pass  # a full disk must not hide the run's own error
        finally:
            self._release()
        return False


def _top_files(folder: str) -> dict:
    """``name -> (inode, mtime)`` of the files (and links) directly in ``folder``."""
    out = {}
    with contextlib.suppress(FileNotFoundError):
        for e in os.scandir(folder):
            if e.name not in (MANIFEST, LOCK) and not e.is_dir(follow_symlinks=False):
                st = e.stat(follow_symlinks=False)
                out[e.name] = (st.st_ino, st.st_mtime_ns)
    return out


class BesideOutput:
    """Context manager for a command that writes the file ``output`` that the user named and
    side files beside it (``crosslift quad -o DIR/q.obj``: ``q.png``, ``q.mtl``, ...) into a
    folder that no run owns.

    A side file may replace only a file that a crosslift command wrote (``DIR/manifest.json``
    lists it); any other file of a side file's name is refused before anything is written, and
    every file there that crosslift did not write is guarded for the command's writes. Each file
    the command writes joins the folder's manifest before it is written (one is made when there
    is none; another tool's ``manifest.json`` is left alone), so a command killed half-way
    leaves files the next one may replace; the temporary files such a command left of
    crosslift's files are removed on the way in.

    Parameters
    ----------
    output : str
        The file the user named (replaced when it is there: the user asked for it).
    side_names : iterable of str
        File names (in the output's folder) of the side files the command may write.
    command : str
        Recorded in a new manifest.
    """

    def __init__(self, output, side_names, command: str = ""):
        self.output = os.fspath(output)
        self.folder = os.path.dirname(os.path.abspath(self.output))
        self.side_names = set(side_names)
        self.command = command
        self.foreign: set[str] = set()
        self._before: dict = {}
        self._listed: set[str] = set()

    def __enter__(self):
        listed = listed_files(self.folder) or set()
        named = os.path.basename(self.output)
        self._listed = listed | {named}
        self._remove_killed_temps()
        self._before = _top_files(self.folder)
        self.foreign = {n for n in self._before if n not in listed and n != named}
        clash = sorted(self.foreign & self.side_names)
        if clash:
            raise InputError(f"{os.path.join(self.folder, clash[0])} is there and crosslift did not write it; "
                             f"the pictures and material beside {self.output} would replace it: move it away or "
                             "choose another -o name")
        guard(os.path.join(self.folder, n) for n in self.foreign)
        on_write(self._claim)
        return self

    def _remove_killed_temps(self):
        for name in _top_files(self.folder):
            target = temp_target(name)
            if target is not None and (target in self._listed or target == MANIFEST):
                with contextlib.suppress(OSError):
                    os.unlink(os.path.join(self.folder, name))

    def _claim(self, path) -> None:
        """Record a file of the command in the manifest before it is written (an atomic write's hook)."""
        path = os.path.abspath(os.fspath(path))
        name = os.path.basename(path)
        if (name in self._listed or name == MANIFEST or name not in self.side_names
                or os.path.realpath(os.path.dirname(path)) != os.path.realpath(self.folder)):
            return
        self._listed.add(name)
        with contextlib.suppress(OSError):
            self._record([name])

    def _written(self) -> list[str]:
        now = _top_files(self.folder)
        return sorted(n for n, st in now.items() if n not in self.foreign and self._before.get(n) != st)

    def __exit__(self, exc_type, exc, tb):
        off_write(self._claim)
        unguard(os.path.join(self.folder, n) for n in self.foreign)
        with contextlib.suppress(OSError):
            self._record(self._written())
        return False

    def _record(self, names):
        if not names or _foreign_manifest(self.folder):
            return
        data = _read_manifest(self.folder) or {"status": "complete", "command": self.command, "files": []}
        data["files"] = sorted(set(map(str, data["files"])) | set(names))
        with atomic_write(os.path.join(self.folder, MANIFEST)) as fh:
            json.dump(data, fh, indent=1)
