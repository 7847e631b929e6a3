"""One remeshing job in a background process, polled without blocking (no bpy here).

:class:`RemeshJob` writes the inputs to a temporary folder, starts :mod:`worker` in a separate
interpreter, reads its JSON progress lines in a thread, and hands back the result arrays. The
modal operator calls :meth:`RemeshJob.poll` from a timer, so Blender's UI never waits on it;
:meth:`RemeshJob.cancel` ends the process (and any children, it runs in its own session).
"""

from __future__ import annotations

import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
WORKER = os.path.join(HERE, "worker.py")

# environment variables the API priors read their keys from
KEY_ENVS = {"gemini": "GEMINI_API_KEY", "openai": "OPENAI_API_KEY"}


class JobError(Exception):
    """A job that failed; the message is one line for the user."""


def worker_environment(extra_paths=(), keys=None) -> dict:
    """The worker's environment: this interpreter's import path (Blender puts the extension's
    wheels there), then ``extra_paths`` (an environment with torch/diffusers), then API keys.

    Keys travel only in the environment of the child process, never through files."""
    env = dict(os.environ)
    paths = [HERE] + [p for p in sys.path if p and os.path.isdir(p)] + [p for p in extra_paths if p]
    seen, ordered = set(), []
    for p in paths:
        if p not in seen:
            seen.add(p)
            ordered.append(p)
    env["PYTHONPATH"] = os.pathsep.join(ordered)
    env["PYTHONNOUSERSITE"] = "1"  # a user-site numpy 2 must not shadow Blender's numpy
    env.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 2) - 1)))
    for name, value in (keys or {}).items():
        if value:
            env[KEY_ENVS[name]] = value
    return env


def python_executable() -> str:
    """Blender's own Python (``sys.executable`` is it inside Blender 2.91+ and with the bpy module)."""
    return sys.executable


class RemeshJob:
    """A background remeshing job.

    Parameters
    ----------
    arrays : dict
        ``V``, ``F``, ``material`` and the optional inputs of :mod:`worker`.
    options : dict
        The panel's settings by their names (``prior``, ``quads``, ``sharp_mode``, ``sharp_angle``,
        ``symmetry``, ``adaptive``, ``time_limit``, ``resolution``, ``images_dir``, ...).
    extra_paths : list of str
        Extra import paths for the worker (a site-packages with torch/diffusers).
    keys : dict
        ``{"gemini": KEY, "openai": KEY}``, passed through the environment only.
    """

    def __init__(self, arrays: dict, options: dict, extra_paths=(), keys=None, python: str | None = None):
        self.dir = tempfile.mkdtemp(prefix="crosslift-blender-")
        self.options = dict(options)
        self.percent = 0.0
        self.stage = "starting"
        self.summary: dict | None = None
        self.error: str | None = None
        self.cancelled = False
        self._lines: queue.Queue = queue.Queue()
        np.savez(os.path.join(self.dir, "input.npz"), **{k: np.asarray(v) for k, v in arrays.items()})
        with open(os.path.join(self.dir, "job.json"), "w") as fh:
            json.dump(self.options, fh)
        self._stderr = open(os.path.join(self.dir, "stderr.txt"), "wb")
        self.proc = subprocess.Popen(
            [python or python_executable(), WORKER, self.dir], stdout=subprocess.PIPE, stderr=self._stderr,
            stdin=subprocess.DEVNULL, env=worker_environment(extra_paths, keys), start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        try:
            for raw in self.proc.stdout:
                self._lines.put(raw.decode("utf-8", "replace"))
        except (OSError, ValueError):
            pass  # the pipe was closed by cancel()
        self._lines.put(None)

    def _handle(self, line: str):
        try:
            ev = json.loads(line)
        except ValueError:
            return  # stray output of a library
        kind = ev.get("event")
        if kind == "progress":
            self.percent = float(ev.get("percent", self.percent))
            self.stage = ev.get("stage", self.stage)
        elif kind == "error":
            self.error = ev.get("message") or "the CrossLift worker failed"
        elif kind == "done":
            self.percent = 100.0
            self.summary = {k: v for k, v in ev.items() if k != "event"}

    def poll(self) -> bool:
        """Read what the worker said; True once it has ended (then see :meth:`result`)."""
        ended = False
        while True:
            try:
                line = self._lines.get_nowait()
            except queue.Empty:
                break
            if line is None:
                ended = True
                break
            self._handle(line)
        if ended or self.cancelled:
            self.proc.wait()
            return True
        return False

    def wait(self, timeout: float | None = None, callback=None) -> bool:
        """Poll until the worker ends (``callback(job)`` after each poll); False on timeout."""
        import time

        t0 = time.monotonic()
        while not self.poll():
            if callback is not None:
                callback(self)
            if timeout is not None and time.monotonic() - t0 > timeout:
                return False
            time.sleep(0.05)
        return True

    def cancel(self):
        """End the worker now (terminate, then kill after 2 s) and remove its files."""
        self.cancelled = True
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, 15)
            except (OSError, AttributeError):
                self.proc.terminate()
            try:
                self.proc.wait(2.0)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.proc.pid, 9)
                except (OSError, AttributeError):
                    self.proc.kill()
                self.proc.wait()
        self.cleanup()

    def result(self) -> dict:
        """The result arrays ``Vq``, ``Q``, ``material`` (and ``corner_uv``, ``vertex_colors`` when
        the input had them); raises :class:`JobError` with one line."""
        if self.cancelled:
            raise JobError("cancelled")
        if self.error:
            raise JobError(self.error)
        path = os.path.join(self.dir, "result.npz")
        if self.proc.returncode != 0 or not os.path.isfile(path):
            raise JobError(f"the CrossLift worker stopped (exit code {self.proc.returncode})"
                           + (f": {self._last_stderr()}" if self._last_stderr() else ""))
        with np.load(path) as z:
            return {k: z[k] for k in z.files}

    def _last_stderr(self) -> str:
        try:
            with open(os.path.join(self.dir, "stderr.txt"), "rb") as fh:
                lines = [x.strip() for x in fh.read().decode("utf-8", "replace").splitlines() if x.strip()]
        except OSError:
            return ""
        return lines[-1][:300] if lines else ""

    def cleanup(self):
        try:
            self._stderr.close()
        except OSError:
            pass
        if self.proc.stdout is not None:
            try:
                self.proc.stdout.close()
            except OSError:
                pass
        shutil.rmtree(self.dir, ignore_errors=True)
