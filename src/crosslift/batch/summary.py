"""The end of a batch: a table on the terminal and ``OUT/summary.html`` (histograms of the mean
scaled Jacobian, the irregular-vertex share and the time per mesh as inline SVG, the failures
with their errors, every row). Everything from the rows is HTML-escaped."""

from __future__ import annotations

import html
import math
import os
from urllib.parse import quote

import numpy as np

from crosslift.batch.results import STATUSES
from crosslift.io.atomic import atomic_write

__all__ = ["counts", "summary_table", "histogram_svg", "write_summary_html"]

MAX_TABLE_ROWS = 40  # terminal: longer batches list the failures only; every row is in results.jsonl


def counts(rows) -> dict:
    c = dict.fromkeys(STATUSES, 0)
    for r in rows:
        c[r.get("status", "failed")] = c.get(r.get("status", "failed"), 0) + 1
    return c


def _fmt(v, spec: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def _values(rows, key, statuses=("ok", "skipped")) -> np.ndarray:
    vals = [r.get(key) for r in rows if r.get("status") in statuses]
    return np.asarray([v for v in vals if isinstance(v, (int, float))], dtype=np.float64)


def summary_lines(rows) -> list[str]:
    """Counts and means, a few lines."""
    c = counts(rows)
    lines = [f"{len(rows)} meshes: " + ", ".join(f"{c[s]} {s}" for s in STATUSES if c[s] or s in ("ok", "failed"))]
    sj, iv, sec = _values(rows, "sj_mean"), _values(rows, "iv_pct"), _values(rows, "seconds", STATUSES)
    if len(sj):
        lines.append(f"mean SJ {sj.mean():.4f} (min {sj.min():.4f}), mean IV {iv.mean():.2f} % "
                     f"over {len(sj)} quad meshes")
    if len(sec):
        lines.append(f"time per mesh: median {np.median(sec):.1f} s, max {sec.max():.1f} s, total {sec.sum():.1f} s")
    return lines


def summary_table(rows) -> str:
    """The terminal summary: one line per mesh (failures only past MAX_TABLE_ROWS), then totals."""
    shown = rows if len(rows) <= MAX_TABLE_ROWS else [r for r in rows if r.get("status") in ("failed", "timeout")]
    head = ("name", "status", "quads", "SJ mean", "IV %", "s", "RSS MB", "error")
    body = [(str(r.get("name")), str(r.get("status")) + (" (resumed)" if r.get("resumed") else ""),
             _fmt(r.get("quads"), "d"), _fmt(r.get("sj_mean"), ".4f"), _fmt(r.get("iv_pct"), ".2f"),
             _fmt(r.get("seconds"), ".1f"), _fmt(r.get("peak_rss_mb"), ".0f"),
             (r.get("error") or "")[:100]) for r in shown]
    widths = [max([len(head[i])] + [len(b[i]) for b in body]) for i in range(len(head) - 1)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths) + "  {}"
    out = [fmt.format(*head).rstrip()] + [fmt.format(*b).rstrip() for b in body]
    if len(shown) < len(rows):
        out.append(f"({len(rows) - len(shown)} more meshes, all ok or skipped: see results.jsonl and summary.html)")
    return "\n".join(out + [""] + summary_lines(rows))


def histogram_svg(values, title: str, unit: str = "", bins: int = 20, width: int = 360, height: int = 200) -> str:
    """A histogram as an inline SVG element (bars, counts axis, value range)."""
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    t = html.escape(title)
    if not len(values):
        return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" role="img">'
                f'<title>{t}</title><text x="10" y="20" font-size="13">{t}</text>'
                f'<text x="10" y="{height // 2}" font-size="12" fill="#888">no values</text></svg>')
    lo, hi = float(values.min()), float(values.max())
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5 * max(abs(lo), 1e-3) * 0.01 - 1e-6, hi + 0.5 * max(abs(hi), 1e-3) * 0.01 + 1e-6
    h, edges = np.histogram(values, bins=bins, range=(lo, hi))
    left, right, top, bottom = 36, 10, 26, 30
    pw, ph = width - left - right, height - top - bottom
    bw = pw / bins
    peak = max(int(h.max()), 1)
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" role="img" '
             f'class="hist"><title>{t}</title>',
             f'<text x="{left}" y="16" font-size="13">{t} (n = {len(values)})</text>',
             f'<line x1="{left}" y1="{top + ph}" x2="{left + pw}" y2="{top + ph}" stroke="#444"/>',
             f'<line x1="{left}" y1="{top}" x2="{left}" y2="{top + ph}" stroke="#444"/>',
             f'<text x="{left - 4}" y="{top + 4}" font-size="10" text-anchor="end">{peak}</text>',
             f'<text x="{left - 4}" y="{top + ph}" font-size="10" text-anchor="end">0</text>']
    for k, n in enumerate(h):
        if n:
            bh = ph * n / peak
            parts.append(f'<rect x="{left + k * bw + 0.5:.1f}" y="{top + ph - bh:.1f}" width="{bw - 1:.1f}" '
                         f'height="{bh:.1f}" fill="#4a7ab5"><title>{edges[k]:.4g} to {edges[k + 1]:.4g}: '
                         f'{int(n)}</title></rect>')
    u = html.escape(unit)
    parts.append(f'<text x="{left}" y="{height - 8}" font-size="10">{lo:.4g}{u}</text>')
    parts.append(f'<text x="{left + pw}" y="{height - 8}" font-size="10" text-anchor="end">{hi:.4g}{u}</text>')
    parts.append("</svg>")
    return "".join(parts)


def _table(rows, cols, base: str | None = None) -> str:
    """An HTML table of ``rows``; with ``base`` (OUT) a mesh's name links to its report.html."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c, _ in cols)
    body = []
    for r in rows:
        cells = []
        for _, key in cols:
            v = r.get(key)
            if isinstance(v, float):
                v = f"{v:.4f}" if key == "sj_mean" else f"{v:.2f}"
            text = html.escape("" if v is None else str(v))
            out = r.get("out")
            if key == "name" and base and out and os.path.exists(os.path.join(base, str(out), "report.html")):
                text = f'<a href="{html.escape(quote(str(out)))}/report.html">{text}</a>'
            cells.append(f"<td>{text}</td>")
        body.append(f'<tr class="{html.escape(str(r.get("status")))}">' + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def write_summary_html(path, rows, title: str = "CrossLift batch", notes=()) -> str:
    """Write ``summary.html`` (one self-contained page) and return its path."""
    fails = [r for r in rows if r.get("status") in ("failed", "timeout")]
    base = os.path.dirname(os.path.abspath(os.fspath(path)))
    hist = "".join([histogram_svg(_values(rows, "sj_mean"), "mean scaled Jacobian"),
                    histogram_svg(_values(rows, "iv_pct"), "irregular vertices", " %"),
                    histogram_svg(_values(rows, "seconds", STATUSES), "time per mesh", " s")])
    cols_all = [("name", "name"), ("status", "status"), ("quads", "quads"), ("SJ mean", "sj_mean"),
                ("IV %", "iv_pct"), ("seconds", "seconds"), ("peak RSS MB", "peak_rss_mb"),
                ("attempts", "attempts"), ("input", "input"), ("error", "error")]
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'>",
             f"<title>{html.escape(title)}</title><style>",
             "body{font-family:sans-serif;margin:2em;max-width:80em} table{border-collapse:collapse;font-size:13px}"
             " td,th{border:1px solid #ccc;padding:2px 6px;text-align:left}"
             " tr.failed td,tr.timeout td{background:#fde8e8}"
             " svg.hist{margin-right:1em;border:1px solid #eee}",
             "</style></head><body>", f"<h1>{html.escape(title)}</h1>"]
    parts += [f"<p>{html.escape(line)}</p>" for line in summary_lines(rows)]
    parts += [f"<p><em>{html.escape(str(n))}</em></p>" for n in notes]
    parts += ["<h2>Histograms</h2>", f"<div>{hist}</div>"]
    parts.append(f"<h2>Failures ({len(fails)})</h2>")
    if fails:
        parts.append(_table(fails, [("name", "name"), ("status", "status"), ("input", "input"), ("error", "error")],
                            base))
    else:
        parts.append("<p>none</p>")
    parts += [f"<h2>All meshes ({len(rows)})</h2>", _table(rows, cols_all, base), "</body></html>"]
    with atomic_write(path) as fh:
        fh.write("\n".join(parts))
    return str(path)
