"""The studio's re-solve: the first solve of a drawing against a solve after one more stroke.

Starts ``crosslift studio MESH --no-browser`` (spot by default) as a user would, draws the same
strokes on every view through ``PUT /api/strokes`` (straight lines across the mesh, as a user
marks the flow), solves, then adds one stroke to one view and solves again, ``--resolves`` times
(the median of those is shown beside the first; each timed from the stroke's request, as the
page's "solve as I draw" sends it). Printed per solve: the seconds to the field preview (the
``preview`` events: the hatching in 3D, then the per-view fields on the views), to the quads on
the page (before their pictures), to the finished result (pictures and report too), and the
stage times the worker reported; which re-solves' maps reused the last map's matrix pieces
(``crosslift.quad.memo``) and how many field singularities moved between solves; and the seconds
the strokes took to be stored and rasterized.

Usage::

    nice .venv/bin/python benchmarks/studio_resolve.py                          # spot, 512 px views
    nice .venv/bin/python benchmarks/studio_resolve.py --mesh MESH --resolution 1024 --quads 2000
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

SHARED = [os.path.normpath(os.path.join(os.path.dirname(__file__), "..", "..", "shared", "meshes")),
          "/work/shared/meshes"]
MESH = "spot/spot_triangulated.obj"
URL = re.compile(r"^studio: http://127\.0\.0\.1:(\d+)/\?token=(\S+)$")


class Studio:
    """A studio subprocess and plain requests to it."""

    def __init__(self, mesh, out, args):
        self.proc = subprocess.Popen([sys.executable, "-m", "crosslift", "studio", mesh, "-o", out, "--no-browser",
                                      *args], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        m = URL.match(self.proc.stdout.readline().strip())
        if m is None:
            raise SystemExit("the studio did not start")
        self.port, self.token = int(m.group(1)), m.group(2)
        self.out = out
        self.events: list = []
        threading.Thread(target=self._listen, daemon=True).start()

    def request(self, method, path, body=None):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=600)
        data = None if body is None else json.dumps(body).encode()
        conn.request(method, path, body=data, headers={"X-Studio-Token": self.token})
        r = conn.getresponse()
        out = json.loads(r.read() or b"{}")
        conn.close()
        if r.status != 200:
            raise SystemExit(f"{method} {path}: {r.status} {out}")
        return out

    def _listen(self):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=None)
        conn.request("GET", "/api/events?since=0", headers={"X-Studio-Token": self.token})
        r = conn.getresponse()
        while True:
            line = r.fp.readline()
            if not line:
                return
            if line.startswith(b"data: "):
                self.events.append((time.perf_counter(), json.loads(line[6:])))

    def wait_event(self, pred, since: float, timeout=1800.0):
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < timeout:
            for t, e in list(self.events):
                if t >= since and pred(e):
                    return t, e
            time.sleep(0.05)
        raise SystemExit("timed out waiting for the studio")

    def stop(self):
        self.proc.terminate()
        self.proc.wait(30)


def strokes_for(view, rows: int, offset: float = 0.0) -> list:
    """Horizontal pen strokes across the part of the view that sees the mesh."""
    H, W = view["height"], view["width"]
    out = []
    for k in range(rows):
        v = (k + 1 + offset) * H / (rows + 1)
        out.append({"mode": "pen", "width": max(2.0, W / 256), "points": [[0.1 * W, v], [0.5 * W, v + 0.02 * H],
                                                                          [0.9 * W, v]]})
    return out


def map_kept(out: str):
    """Whether the last solve's map used the matrix pieces of the one before
    (``diagnostics.json``'s ``map_kept``: the same singularities and cut), None if unknown."""
    try:
        with open(os.path.join(out, "diagnostics.json")) as f:
            return json.load(f).get("map_kept")
    except (OSError, ValueError):
        return None


def singular_set(out: str):
    """The field's singular vertices of the last solve (``field.npz``), or None."""
    try:
        with np.load(os.path.join(out, "field.npz")) as d:
            return set(np.asarray(d["singular_vertices"]).tolist())
    except (OSError, KeyError, ValueError):
        return None


def solve(st: Studio, label: str, t0: float | None = None, supersede: bool = False) -> dict:
    """One solve, timed from ``t0`` (the stroke's request; default: now): to the field preview
    (the ``preview`` event of the field), to the quads on the page (that of the quads) and to
    the end of the job (pictures and report included)."""
    t0 = time.perf_counter() if t0 is None else t0
    st.request("POST", "/api/solve", {"supersede": True} if supersede else {})
    t_end, end = st.wait_event(lambda e: e.get("event") == "job" and e.get("state") not in ("running", "superseded")
                               and e.get("kind") == "solve", t0)
    first = {}
    for t, e in st.events:
        if t0 <= t <= t_end and e.get("event") == "preview":
            first.setdefault(e.get("stage"), t - t0)
    if end["state"] != "done":
        raise SystemExit(f"{label}: the solve {end['state']}: {end.get('message') or end.get('error')}")
    met = end.get("metrics") or {}
    return {"label": label, "preview": first.get("field"), "views": first.get("views"), "quads": first.get("quads"),
            "total": t_end - t0, "timings": end.get("timings") or {}, "faces": met.get("faces"),
            "sj": met.get("sj_mean"), "kept": map_kept(st.out),
            "singular": singular_set(st.out)}


def table(rows, strokes_s):
    names = []
    for r in rows:
        names += [n for n in r["timings"] if n not in names and n != "total"]
    def line(name, key):
        print(f"{name:28s}" + "".join(f"{r[key]:16.2f}" if r.get(key) is not None else f"{'-':>16s}" for r in rows))

    print(f"\n{'':28s}" + "".join(f"{r['label']:>16s}" for r in rows))
    line("field preview, 3D (s)", "preview")
    line("field preview, views (s)", "views")
    line("quads on the page (s)", "quads")
    line("result, pictures too (s)", "total")
    for n in names:
        print(f"  {n:26s}" + "".join(f"{r['timings'].get(n, 0.0):16.2f}" for r in rows))
    print(f"  {'pipeline total':26s}" + "".join(f"{r['timings'].get('total', 0.0):16.2f}" for r in rows))
    other = [r["total"] - r["timings"].get("total", 0.0) for r in rows]
    print(f"  {'worker start, swap':26s}" + "".join(f"{o:16.2f}" for o in other))
    for name, key in (("re-solve / first, quads", "quads"), ("re-solve / first, result", "total")):
        if rows[0].get(key) and rows[1].get(key):
            print(f"{name:28s}{'':16s}{rows[1][key] / rows[0][key]:16.2f}")
    print(f"re-solves, stroke to quads (s): {', '.join(f'{t:.2f}' for t in rows[1]['all'])} (the median shown)")
    print(f"re-solves, stroke to field preview (s): {', '.join(f'{t:.2f}' for t in rows[1]['all_preview'])}")
    print("re-solves whose map kept the last one's matrix pieces (same singularities and cut): "
          + ", ".join("yes" if r["kept"] else "no" if r["kept"] is not None else "?" for r in rows[1]["all_runs"]))
    sets = [rows[0]["singular"]] + [r["singular"] for r in rows[1]["all_runs"]]
    if all(x is not None for x in sets):
        print("field singularities per solve: " + ", ".join(str(len(x)) for x in sets) + "; moved since the solve "
              "before (left, new): " + ", ".join(f"{len(a - b)}/{len(b - a)}" for a, b in zip(sets, sets[1:])))
    print(f"quads (mean SJ): first {rows[0]['faces']} ({rows[0]['sj'] or 0:.4f}); re-solves "
          + ", ".join(f"{f} ({s or 0:.4f})" for f, s in rows[1]["all_quality"]))
    print(f"\nstrokes stored and rasterized: {', '.join(f'{s:.2f} s' for s in strokes_s)}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    found = [os.path.join(d, MESH) for d in SHARED if os.path.exists(os.path.join(d, MESH))]
    ap.add_argument("--mesh", default=found[0] if found else None)
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--quads", type=int, default=1500)
    ap.add_argument("--rows", type=int, default=8, help="strokes per view")
    ap.add_argument("--resolves", type=int, default=5, help="solves after one more stroke each (the median shown)")
    ap.add_argument("--settle", type=float, default=0.0,
                    help="seconds to wait before the first solve (the worker's start: a user draws meanwhile)")
    args = ap.parse_args(argv)
    if not args.mesh:
        raise SystemExit("no mesh: give --mesh")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        st = Studio(args.mesh, os.path.join(tmp, "out"), ["--resolution", str(args.resolution), "--quads",
                                                          str(args.quads)])
        print(f"{os.path.basename(args.mesh)}: studio started in {time.perf_counter() - t0:.1f} s "
              f"({args.resolution} px views, {args.quads} quads)")
        try:
            s = st.request("GET", "/api/state")
            doc = {"version": 1, "views": {v["name"]: strokes_for(v, args.rows) for v in s["views"]}}
            t = time.perf_counter()
            st.request("PUT", "/api/strokes", doc)
            strokes_s = [time.perf_counter() - t]
            time.sleep(args.settle)
            rows = [solve(st, "first solve")]
            again = []
            for k in range(args.resolves):
                view = s["views"][k % len(s["views"])]
                doc["views"][view["name"]] += strokes_for(view, 1, offset=0.5 + 0.1 * k)
                t = time.perf_counter()
                st.request("PUT", "/api/strokes", doc)
                strokes_s.append(time.perf_counter() - t)
                # as the page's "solve as I draw" does: the stroke, then a solve of it
                again.append(solve(st, "after a stroke", t0=t, supersede=True))
            rows.append(sorted(again, key=lambda r: r["quads"] or r["total"])[len(again) // 2])
            rows[-1]["all"] = [r["quads"] or r["total"] for r in again]
            rows[-1]["all_preview"] = [r["preview"] or 0.0 for r in again]
            rows[-1]["all_quality"] = [(r["faces"], r["sj"]) for r in again]
            rows[-1]["all_runs"] = again
        finally:
            st.stop()
    table(rows, strokes_s)
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    sys.exit(main())
