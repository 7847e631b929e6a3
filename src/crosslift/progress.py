"""The package's one timer and progress recorder.

:class:`Progress` prints stage lines on stderr (``[crosslift] render 6 views ... 1.2 s``; silent
with ``quiet``, one JSON object per line with ``json_lines``) and keeps the timings for
diagnostics.json and the report. :class:`Deadline` times the steps inside one long stage (the
quad stage) against a time limit, reporting to a :class:`Progress` or any callable."""

from __future__ import annotations

import contextlib
import json
import sys
import time

from crosslift import signals
from crosslift.errors import TimeLimitError


class Progress:
    def __init__(self, quiet: bool = False, json_lines: bool = False, stream=None):
        self.quiet = quiet
        self.json_lines = json_lines
        self.stream = stream or sys.stderr
        self.timings: dict[str, float] = {}

    def _emit(self, **obj):
        if self.quiet:
            return
        if self.json_lines:
            print(json.dumps(obj), file=self.stream, flush=True)
        elif obj.get("event") == "done":
            print(f"[crosslift] {obj['stage']}: done in {obj['seconds']:.2f} s"
                  + (f" ({obj['info']})" if obj.get("info") else ""), file=self.stream, flush=True)
        elif obj.get("event") == "start":
            print(f"[crosslift] {obj['stage']} ...", file=self.stream, flush=True)
        else:
            print(f"[crosslift] {obj.get('message', '')}", file=self.stream, flush=True)

    def message(self, text: str):
        self._emit(event="message", message=text)

    def record(self, name: str, seconds: float, info: str = ""):
        """A stage that ran elsewhere (a second process): its time and its done line."""
        self.timings[name] = self.timings.get(name, 0.0) + float(seconds)
        self._emit(event="done", stage=name, seconds=round(float(seconds), 3), info=info)

    @contextlib.contextmanager
    def stage(self, name: str):
        """Time a stage; the body may set ``info['info']`` to a short summary. A stop signal whose
        exception was swallowed on the way (:func:`crosslift.signals.check`) stops the run here."""
        signals.check()
        info: dict = {}
        self._emit(event="start", stage=name)
        t0 = time.perf_counter()
        yield info
        dt = time.perf_counter() - t0
        self.timings[name] = self.timings.get(name, 0.0) + dt
        self._emit(event="done", stage=name, seconds=round(dt, 3), info=info.get("info", ""))



class Deadline:
    """A time limit and per-step timings for one long computation (the quad stage's steps).

    ``lap(step)`` records the seconds since the previous lap under ``step``, reports them (to a
    callable taking one line, or to a :class:`Progress` as a message) and checks the limit;
    ``check(step)`` only checks. Past ``limit`` seconds a :class:`crosslift.errors.TimeLimitError`
    names the task, the step and ``hint`` (what the user can do).
    """

    def __init__(self, limit: float | None, report=None, task: str = "the computation", hint: str = ""):
        self.t0 = time.perf_counter()
        self.last = self.t0
        self.limit = limit
        self.task = task
        self.hint = hint
        self.timings: dict[str, float] = {}
        self.report = report.message if isinstance(report, Progress) else report

    def check(self, step: str):
        if self.limit is not None and time.perf_counter() - self.t0 > self.limit:
            raise TimeLimitError(
                f"{self.task} passed its time limit of {self.limit:g} s during '{step}'"
                + (f"; {self.hint}" if self.hint else "")
            )

    def lap(self, step: str):
        now = time.perf_counter()
        self.timings[step] = now - self.last
        self.last = now
        if self.report is not None:
            self.report(f"{step}: {self.timings[step]:.2f} s")
        self.check(step)
