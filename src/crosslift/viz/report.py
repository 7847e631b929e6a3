"""``OUT/report.html``: one self-contained page (images embedded as data URIs) showing a run the
way the paper's Fig. "Multi-view Alignment Extraction and Cross Field Interpolation" does:
guidance images, kept directions, per-view fields, the final field, the quad mesh, the SJ heat
map, the metrics, timings per stage and the parameters used."""

from __future__ import annotations

import base64
import html
import json
import os

from crosslift.io.atomic import atomic_write, file_perms
from crosslift.redact import redact_options

_CSS = """
body{font-family:system-ui,sans-serif;margin:24px;color:#222;max-width:1400px}
h1{font-size:22px}h2{font-size:17px;margin-top:28px;border-bottom:1px solid #ddd}
.row{display:flex;flex-wrap:wrap;gap:10px}.cell{text-align:center;font-size:12px}
.cell img{max-width:300px;border:1px solid #ccc;display:block}
.wide img{max-width:100%}
table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}
.warn{color:#a40}.ok{color:#070}
"""


def _img(path, cls="cell", caption=None):
    if not path or not os.path.exists(path):
        return ""
    with open(path, "rb") as fh:
        b64 = base64.b64encode(fh.read()).decode("ascii")
    cap = f"<div>{html.escape(caption)}</div>" if caption else ""
    alt = html.escape(os.path.basename(path))
    return f'<div class="{cls}"><img alt="{alt}" src="data:image/png;base64,{b64}">{cap}</div>'


def _table(rows: dict) -> str:
    body = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(_fmt(v))}</td></tr>" for k, v in rows.items())
    return f"<table>{body}</table>"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (dict, list)):
        return json.dumps(v)
    return str(v)


def coverage_sentence(cov: dict) -> str:
    return (f"Guidance reaches {cov['covered']:.1%} of the area with w_view >= {cov['weak_threshold']:g}; "
            f"{cov['no_guidance']:.1%} gets no guidance and {cov['weak_guidance']:.1%} only weak guidance "
            "(draw there, or add views: --extra-views auto).")


def write_report(path, title: str, sections: dict) -> str:
    """Write the report.

    Parameters
    ----------
    path : str
    title : str
    sections : dict
        ``views``: list of dicts with ``view``, ``guidance``, ``directions``, ``field`` paths;
        ``field``: field picture path; ``quads``: quad picture path; ``sj``: SJ heat map path;
        ``area``: relative quad area picture path;
        ``param``: checkerboard path; ``textured``: textured quads path; ``coverage``: coverage picture path;
        ``metrics``: dict; ``timings``: dict; ``parameters``: dict;
        ``status``: list of (ok: bool, text) lines; ``files``: dict of output paths.
    """
    out = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
           f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>"]
    for ok, text in sections.get("status", []):
        out.append(f"<p class='{'ok' if ok else 'warn'}'>{html.escape(text)}</p>")
    views = sections.get("views") or []
    for key, heading in (("guidance", "Guidance images"), ("directions", "Kept directions (4-RoSy colours)"),
                         ("field", "Per-view cross fields")):
        cells = "".join(_img(v.get(key), caption=v["view"]) for v in views)
        if cells:
            out.append(f"<h2>{heading}</h2><div class='row'>{cells}</div>")
    for key, heading in (("field", "Final cross field"), ("quads", "Quad mesh"),
                         ("sj", "Scaled Jacobian (coolwarm, clamped to [0.8, 1])"),
                         ("area", "Relative quad area (log2 of area / median, blue 1/4x to red 4x)"),
                         ("param", "Parameterization (checkerboard)"),
                         ("textured", "The input's texture on the quads (their UVs)"),
                         ("coverage", "Coverage: best view weight w_view per face (magenta: no guidance)")):
        cell = _img(sections.get(key), cls="cell wide")
        if cell:
            out.append(f"<h2>{heading}</h2>{cell}")
    cov = (sections.get("diagnostics") or {}).get("coverage_report")
    if cov:
        out.append(f"<p>{html.escape(coverage_sentence(cov))}</p>")
    for key, heading in (("metrics", "Quad metrics"), ("diagnostics", "Field diagnostics"),
                         ("timings", "Timings (s)"), ("parameters", "Parameters"), ("files", "Files")):
        if sections.get(key):
            # a key given on the command line must not land in the report
            out.append(f"<h2>{heading}</h2>{_table(redact_options(sections[key]))}")
    out.append("</body></html>")
    with atomic_write(path, perms=_embedded_perms(sections)) as fh:
        fh.write("\n".join(out))
    return path


def _embedded_perms(sections: dict) -> int:
    """The permissions that the page may have: never more readable than a picture it embeds
    (the textured quads of a private texture are private)."""
    views = sections.get("views") or []
    paths = [v.get(k) for v in views for k in ("guidance", "directions", "field")]
    paths += [sections.get(k) for k in ("field", "quads", "sj", "param", "textured", "coverage")]
    perms = 0o666
    for p in paths:
        if isinstance(p, (str, os.PathLike)):
            perms &= file_perms(p)
    return perms
