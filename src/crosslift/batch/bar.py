"""The batch's progress on stderr: a bar with counts, elapsed time and ETA redrawn in place on a
terminal; one line per finished mesh otherwise (logs); nothing with ``quiet``; one JSON object
per finished mesh with ``json_lines``."""

from __future__ import annotations

import json
import sys
import time

__all__ = ["BatchBar", "hms"]


def hms(seconds: float) -> str:
    s = int(round(max(seconds, 0)))
    h, m = divmod(s, 3600)
    m, s = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class BatchBar:
    def __init__(self, total: int, quiet: bool = False, json_lines: bool = False, stream=None, width: int = 30):
        self.total, self.quiet, self.json_lines = total, quiet, json_lines
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self.done = 0
        self.counts: dict = {}
        self.t0 = time.monotonic()
        self._last = ""
        if self.tty and not quiet and not json_lines and total:
            self._draw()

    def eta(self) -> float | None:
        if not self.done or self.done >= self.total:
            return None
        return (time.monotonic() - self.t0) / self.done * (self.total - self.done)

    def line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        c = ", ".join(f"{v} {k}" for k, v in sorted(self.counts.items()))
        eta = self.eta()
        return (f"[{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total}"
                + (f" ({c})" if c else "") + f" {hms(time.monotonic() - self.t0)} elapsed"
                + (f", ETA {hms(eta)}" if eta is not None else ""))

    def _draw(self):
        text = self.line()
        pad = max(0, len(self._last) - len(text))
        self.stream.write("\r" + text + " " * pad)
        self.stream.flush()
        self._last = text

    def message(self, text: str):
        """A log line that does not break the bar."""
        if self.quiet:
            return
        if self.json_lines:
            print(json.dumps({"event": "message", "message": text}), file=self.stream, flush=True)
            return
        if self.tty and self._last:
            self.stream.write("\r" + " " * len(self._last) + "\r")
        print(f"[crosslift] {text}", file=self.stream, flush=True)
        if self.tty and self.total:
            self._draw()

    def update(self, row: dict):
        self.done += 1
        st = row.get("status", "failed")
        self.counts[st] = self.counts.get(st, 0) + 1
        if self.quiet:
            return
        if self.json_lines:
            print(json.dumps({"event": "mesh", "done": self.done, "total": self.total, "eta_s": self.eta(),
                              **row}, default=str), file=self.stream, flush=True)
        elif self.tty:
            self._draw()
        else:
            ok = st == "ok" and row.get("sj_mean") is not None
            what = f"{row.get('quads')} quads, SJ {row['sj_mean']:.4f}" if ok else (row.get("error") or "")
            eta = self.eta()
            print(f"[crosslift] {self.done}/{self.total} {row.get('name')}: {st}"
                  + (f" ({what})" if what else "") + f", {row.get('seconds') or 0:.1f} s"
                  + (f"; ETA {hms(eta)}" if eta is not None else ""), file=self.stream, flush=True)

    def close(self):
        if self.tty and self._last and not self.quiet and not self.json_lines:
            self.stream.write("\n")
            self.stream.flush()
            self._last = ""
