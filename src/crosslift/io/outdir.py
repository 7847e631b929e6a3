"""A run owns its output folder: a lock, a manifest of what it wrote, and no stale files.

:class:`OutputFolder` is entered before a command writes anything into ``OUT``:

* it takes an exclusive lock on ``OUT/.crosslift.lock`` (``fcntl.flock``), so a second run into
  the same folder at the same time stops with one line instead of mixing its files with the
  first run's;
* it removes every file the previous run listed in ``OUT/manifest.json``, so a failed or
  interrupted re-run never leaves an older ``quads.obj``, ``metrics.json`` or ``report.html``
  beside the new ``config.toml``; only the caches that check themselves against the mesh and the
  cameras (:data:`CACHES`: the renders' rasters and generated guidance) stay for reuse;
* it refuses a folder that holds files no crosslift run wrote, unless ``overwrite`` (then they
  are removed too; the run's own input files are never removed);
* on the way out (success, error or interrupt) it writes the manifest: every file now in the
  folder, and whether the run completed.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import time
from collections.abc import Iterable

from crosslift.errors import InputError
from crosslift.io.atomic import atomic_write
from crosslift.io.paths import StrPath

__all__ = ["OutputFolder", "MANIFEST", "LOCK", "CACHES"]

MANIFEST = "manifest.json"
LOCK = ".crosslift.lock"
# reused by the next run only when still valid (views.cache checks the mesh and camera key,
# priors.cache the generation record), so a re-run does not render or generate again
CACHES = ("views/rasters.npz", "guidance/")
# written next to a run by whoever started it (crosslift batch's per-mesh log): neither removed
# nor a reason to refuse the folder
ALONGSIDE = ("batch.log", ".ray-attempts")  # the Ray tasks' attempt count (batch.ray_backend)


def _is_cache(rel: str) -> bool:
    return any(rel == c or (c.endswith("/") and rel.startswith(c)) for c in CACHES)


def _files(root: str) -> set[str]:
    """Relative paths (with '/') of the files under ``root``, without the lock and the manifest."""
    out = set()
    for d, _, names in os.walk(root):
        for n in names:
            rel = os.path.relpath(os.path.join(d, n), root).replace(os.sep, "/")
            if rel not in (MANIFEST, LOCK):
                out.add(rel)
    return out


class OutputFolder:
    """Context manager that owns ``path`` for one run (see the module docstring).

    Parameters
    ----------
    path : str
        The output folder (created when missing).
    overwrite : bool
        Remove files in the folder that no crosslift run wrote, instead of refusing the folder.
    keep : iterable of str
        Paths that must never be removed (the run's inputs, when they lie inside the folder).
    command : str
        Recorded in the manifest.
    """

    def __init__(self, path: StrPath, overwrite: bool = False, keep: Iterable[StrPath] = (), command: str = "") -> None:
        self.path = os.fspath(path)
        self.overwrite = overwrite
        root = os.path.abspath(self.path)
        self.keep = set()
        for k in keep:
            if k:
                rel = os.path.relpath(os.path.abspath(os.fspath(k)), root).replace(os.sep, "/")
                if not rel.startswith(".."):
                    self.keep.add(rel)
        self.command = command
        self._fh = None
        self.status = "running"

    def _kept(self, rel: str) -> bool:
        if rel in ALONGSIDE:
            return True
        return any(rel == k or rel.startswith(k.rstrip("/") + "/") for k in self.keep)

    def __enter__(self):
        if os.path.exists(self.path) and not os.path.isdir(self.path):
            raise InputError(f"output folder {self.path} is a file; choose another -o")
        os.makedirs(self.path, exist_ok=True)
        self._fh = open(os.path.join(self.path, LOCK), "a+")
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._fh.close()
            self._fh = None
            raise InputError(f"output folder {self.path} is in use by another crosslift run; "
                             "wait for it to finish or choose another -o") from None
        try:
            self._clean()
        except BaseException:
            self._release()
            raise
        return self

    def previous_files(self) -> set[str] | None:
        """The files the manifest lists, or None when there is no readable manifest."""
        try:
            with open(os.path.join(self.path, MANIFEST), encoding="utf-8") as fh:
                data = json.load(fh)
            return {str(f) for f in data.get("files", [])}
        except (OSError, ValueError, AttributeError, TypeError):
            return None

    def _clean(self):
        present = _files(self.path)
        listed = self.previous_files() or set()
        foreign = sorted(f for f in present - listed if not _is_cache(f) and not self._kept(f))
        if foreign and not self.overwrite:
            shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise InputError(f"output folder {self.path} holds files that crosslift did not write ({shown}); "
                             "choose an empty or new folder, or add --overwrite to replace them")
        remove = (present & listed) | set(foreign)
        for rel in sorted(remove):
            if _is_cache(rel) or self._kept(rel):
                continue
            with contextlib.suppress(FileNotFoundError):
                os.unlink(os.path.join(self.path, rel))
        # folders left empty by the removal (deepest first); the folder itself stays
        for d, _, _ in sorted(os.walk(self.path), key=lambda t: -len(t[0])):
            if os.path.abspath(d) != os.path.abspath(self.path):
                with contextlib.suppress(OSError):
                    os.rmdir(d)
        self._write_manifest("running")

    def _write_manifest(self, status: str):
        files = sorted(f for f in _files(self.path) if not self._kept(f))
        with atomic_write(os.path.join(self.path, MANIFEST)) as fh:
            json.dump({"status": status, "command": self.command, "files": files,
                       "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}, fh, indent=1)

    def _release(self):
        if self._fh is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            status = "complete"
        elif issubclass(exc_type, KeyboardInterrupt):
            status = "interrupted"
        else:
            status = "failed"
        try:
            self._write_manifest(status)
        except OSError:
            pass  # a full disk must not hide the run's own error
        finally:
            self._release()
        return False
