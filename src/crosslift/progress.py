"""Stage lines on stderr: ``[crosslift] render 6 views ... 1.2 s``; silent with ``quiet``, one JSON
object per line with ``json_lines``. Timings are kept for diagnostics.json and the report."""

from __future__ import annotations

import contextlib
import json
import sys
import time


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

    @contextlib.contextmanager
    def stage(self, name: str):
        """Time a stage; the body may set ``info['info']`` to a short summary."""
        info: dict = {}
        self._emit(event="start", stage=name)
        t0 = time.perf_counter()
        yield info
        dt = time.perf_counter() - t0
        self.timings[name] = self.timings.get(name, 0.0) + dt
        self._emit(event="done", stage=name, seconds=round(dt, 3), info=info.get("info", ""))

