"""The default ``crosslift run`` on the wild corpus, with QuadriFlow and Instant Meshes beside it
(issue 27: every asset, every time).

For every mesh of ``benchmarks/wild_manifest.json`` (cached by ``benchmarks/wild_corpus.py``) this
runs, in the same run,

* **CrossLift**: ``python -m crosslift run MESH -o DIR --quads N`` as a subprocess with
  ``--timeout`` seconds, the default options otherwise. Its outcome is *ok* (exit 0), *refused*
  (a non-zero exit with a one-line message, the message shown) or *failed* (a traceback, a
  timeout, a crash, or exit 0 with quads that are not pure-quad and manifold or have holes the
  input lacks). Its time is the remesh, the sum of the run's ``load mesh``, field and
  ``parameterization and extraction`` stages (``diagnostics.json``; QuadriFlow's time is its
  remesh too, without file reading), and ``wall`` the whole process (pictures, report, imports);
* **QuadriFlow** and **Instant Meshes** on the same triangles (CrossLift's loader with its repairs;
  the raw file through trimesh where CrossLift refuses it) at the same count, each in its own
  process (``benchmarks/quad_quality.py``'s runners: Instant Meshes is asked a quarter and
  subdivided once).

Per mesh the table shows the input's traits (faces, parts, boundary loops, non-manifold edges of
the raw file, UVs), the outcome, the time and its ratio to QuadriFlow's, the quads asked and got,
the mean scaled Jacobian (SJ), irregular vertices (IV %, and the count), the area CV, and for
inputs with UVs the texture check of ``FORMATS.md`` (``tex off``: quads whose centre UV,
interpolated from their corners, is more than 0.1 from the input's UV there, modulo 1; a quad
averaging UVs from the two sides of a seam is off by about 0.5). The summary counts the outcomes
and gives the ratio distribution.

Usage::

    .venv/bin/python benchmarks/wild_corpus.py                      # fill the cache first
    nice -n 10 .venv/bin/python benchmarks/wild.py --quads 2000 --out wild.jsonl
    .venv/bin/python benchmarks/wild.py --only bunny fandisk --methods crosslift
    .venv/bin/python benchmarks/wild.py --max-faces 50000          # the quick mode
    .venv/bin/python benchmarks/wild.py --table wild.jsonl         # the table of a run
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import wild_corpus  # noqa: E402

REMESH_STAGES = ("load mesh", "geometry field", "parameterization and extraction", "map", "quads")
TEX_OFF = 0.1


def _raw_triangles(path):
    import trimesh

    m = trimesh.load(path, force="mesh", process=False)
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def traits(path):
    """The input's traits and the triangles the peers get."""
    from crosslift.core.topology import edge_topology
    from crosslift.errors import CrossLiftError
    from crosslift.mesh.load import load_mesh

    t: dict = {}
    try:
        Vr, Fr = _raw_triangles(path)
        if len(Fr):
            e = np.sort(np.concatenate([Fr[:, [0, 1]], Fr[:, [1, 2]], Fr[:, [2, 0]]]), axis=1)
            _, cnt = np.unique(e, axis=0, return_counts=True)
            t["nm_edges"] = int(np.sum(cnt > 2))
    except Exception:  # noqa: BLE001 - a file trimesh cannot read
        Vr, Fr = None, None
    try:
        m = load_mesh(path)
        V, F = np.asarray(m.V), np.asarray(m.F)
        import scipy.sparse as sp
        from scipy.sparse.csgraph import connected_components

        topo = edge_topology(F, len(V))
        n = len(V)
        g = sp.coo_matrix((np.ones(3 * len(F)), (F.ravel(), np.roll(F, -1, 1).ravel())), shape=(n, n))
        t["parts"] = int(connected_components(g, directed=False)[0] - (n - len(np.unique(F))))
        b = topo.edges[topo.boundary]
        if len(b):
            gb = sp.coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n))
            lab = connected_components(gb, directed=False)[1]
            t["loops"] = int(len(np.unique(lab[np.unique(b)])))
        else:
            t["loops"] = 0
        t.update(faces=int(len(F)), uv=m.uv is not None, diag=float(np.linalg.norm(np.ptp(V, axis=0))))
        return t, V, F, m
    except CrossLiftError as exc:
        t["load"] = str(exc).splitlines()[0][:100]
    except Exception as exc:  # noqa: BLE001 - reported in the row
        t["load"] = f"{type(exc).__name__}: {exc}".splitlines()[0][:100]
    if Fr is not None:
        t["faces"] = int(len(Fr))
    return t, Vr, Fr, None


def run_crosslift(path, quads, timeout, keep=None):
    out = tempfile.mkdtemp(prefix="wild-")
    env = dict(os.environ)
    src = os.path.join(HERE, "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "crosslift", "run", path, "-o", os.path.join(out, "run"), "--quads", str(quads)]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
        rc, err = p.returncode, p.stderr
    except subprocess.TimeoutExpired as exc:
        e = exc.stderr or ""
        rc, err = None, e.decode("utf-8", "replace") if isinstance(e, bytes) else e
    wall = time.perf_counter() - t0
    row: dict = dict(wall=wall, rc=rc)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if rc is None:
        row.update(outcome="failed", reason=f"timeout after {timeout:.0f} s")
    elif "Traceback" in err:
        row.update(outcome="failed", reason=lines[-1][:160] if lines else "traceback")
    elif rc != 0:
        bad = [ln for ln in lines if not ln.startswith("[crosslift]")]
        row.update(outcome="refused" if rc in (1, 2, 3) else "failed", reason=(bad or lines or ["?"])[-1][:400])
    d = os.path.join(out, "run")
    try:
        with open(os.path.join(d, "diagnostics.json")) as fh:
            diag = json.load(fh)
        tm = diag.get("timings", {})
        row["time"] = float(sum(v for k, v in tm.items() if k in REMESH_STAGES or k.endswith(" field")))
        row["repairs"] = len(diag.get("repairs", []))
    except (OSError, ValueError):
        pass
    try:
        with open(os.path.join(d, "metrics.json")) as fh:
            met = json.load(fh)
        row.update(got=met["quads"] + met["non_quads"], sj=met["sj_mean"], iv=met["iv_pct"], irr=met["irregular"],
                   area_cv=met["area_cv"], pure=met["pure_quad"], manifold=met["manifold"], holes=met["holes"])
        if rc == 0 and not (met["pure_quad"] and met["manifold"] and not met["holes"]):
            row.update(outcome="failed", reason="exit 0 but the quads are not pure-quad manifold without holes")
    except (OSError, ValueError, KeyError):
        pass
    if rc == 0 and "outcome" not in row:
        row["outcome"] = "ok"
    row["quads_obj"] = os.path.join(d, "quads.obj") if os.path.exists(os.path.join(d, "quads.obj")) else None
    row["_dir"] = out
    return row


def read_quads_with_uv(path):
    """(V, Q, corner_uv or None) of a quad OBJ with ``f v/vt`` records."""
    V, VT, Q, T = [], [], [], []
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                V.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("vt "):
                VT.append([float(x) for x in line.split()[1:3]])
            elif line.startswith("f "):
                c = [s.split("/") for s in line.split()[1:]]
                if len(c) != 4:
                    continue
                Q.append([int(s[0]) - 1 for s in c])
                T.append([int(s[1]) - 1 if len(s) > 1 and s[1] else -1 for s in c])
    V, Q, T = np.array(V), np.array(Q, np.int64).reshape(-1, 4), np.array(T, np.int64).reshape(-1, 4)
    if not len(VT) or np.any(T < 0):
        return V, Q, None
    return V, Q, np.array(VT)[T]


def texture_check(mesh, quads_obj):
    """(quads off by more than TEX_OFF, max error) of the quads' centre UVs against the input's."""
    from crosslift.mesh.features import uv_charts
    from crosslift.quad.attributes import barycentric_coordinates
    from crosslift.quad.relax import ClosestPoints

    Vq, Q, cuv = read_quads_with_uv(quads_obj)
    if cuv is None or not len(Q):
        return None
    V, F, uv = np.asarray(mesh.V), np.asarray(mesh.F), np.asarray(mesh.uv)
    _, face, pts = ClosestPoints(V, F).closest_faces(Vq[Q].mean(axis=1))
    T = F[face]
    lam = barycentric_coordinates(pts, V[T[:, 0]], V[T[:, 1]], V[T[:, 2]])
    want = np.einsum("pk,pkd->pd", lam, uv[face])
    del uv_charts  # the closest point's own triangle is its chart
    d = cuv.mean(axis=1) - want
    d -= np.round(d)
    err = np.linalg.norm(d, axis=1)
    return int(np.sum(err > TEX_OFF)), float(err.max())


def run_peers(V, F, quads, timeout, methods):
    from quad_quality import measure, run_method

    rows = {}
    for meth in methods:
        out = run_method(meth, V, F, quads, timeout, None)
        r = measure(out, V, F)
        rows[meth] = dict(outcome="ok" if r.get("status") == "ok" else r.get("status"), time=r.get("time"),
                          got=r.get("faces"), sj=r.get("sj_mean"), iv=r.get("iv_pct"), irr=r.get("irregular"),
                          area_cv=r.get("area_cv"), reason=r.get("note", "")[:100])
    return rows


def run_one(entry, cache, quads, timeout, methods):
    path = wild_corpus.mesh_file(cache, entry)
    row: dict = dict(name=entry["name"], expect=entry["expect"])
    t, V, F, mesh = traits(path)
    row["traits"] = t
    if "crosslift" in methods:
        c = run_crosslift(path, quads, timeout)
        if mesh is not None and mesh.uv is not None and c.get("quads_obj") and c.get("outcome") == "ok":
            try:
                row["tex"] = texture_check(mesh, c["quads_obj"])
            except Exception as exc:  # noqa: BLE001
                row["tex"] = f"check failed: {exc}"[:80]
        shutil.rmtree(c.pop("_dir"), ignore_errors=True)
        c.pop("quads_obj", None)
        row["crosslift"] = c
    peers = [m for m in methods if m != "crosslift"]
    if peers and V is not None and F is not None and len(F):
        row.update(run_peers(V, F, quads, timeout, peers))
    return row


# ------------------------------------------------------------------------------------ table

def _f(x, fmt):
    return "-" if x is None else format(x, fmt)


def _short(reason: str) -> str:
    """The reason without the program's prefix and the folders of the cached file."""
    reason = re.sub(r"^crosslift: (error: )?", "", reason)
    return re.sub(r"(/[^/\s]+)+/([^/\s]+)", r"\2", reason)[:170]


def table(rows, quads):
    hdr = (f"{'mesh':44s} {'faces':>7s} {'parts':>5s} {'loops':>5s} {'nm':>4s} {'uv':>2s} | {'outcome':8s} "
           f"{'time':>7s} {'x QF':>6s} {'got':>6s} {'SJ':>6s} {'IV%':>5s} {'irr':>4s} {'aCV':>5s} {'tex':>9s} | "
           f"{'QF s':>6s} {'QF got':>6s} {'QF SJ':>6s} {'QF IV%':>6s} | {'IM s':>6s} {'IM SJ':>6s}")
    out = [f"quads asked: {quads}", hdr, "-" * len(hdr)]
    for r in rows:
        t, c = r["traits"], r.get("crosslift", {})
        qf, im = r.get("quadriflow", {}), r.get("instant-meshes", {})
        ratio = c["time"] / qf["time"] if c.get("time") and qf.get("time") and c.get("outcome") == "ok" else None
        tex = r.get("tex")
        tex_s = "-" if tex is None else (f"{tex[0]} {tex[1]:.2f}" if isinstance(tex, (list, tuple)) else "err")
        out.append(f"{r['name'][:44]:44s} {t.get('faces', 0):7d} {_f(t.get('parts'), 'd'):>5s} "
                   f"{_f(t.get('loops'), 'd'):>5s} "
                   f"{_f(t.get('nm_edges'), 'd'):>4s} {'y' if t.get('uv') else '':>2s} | {c.get('outcome', '-'):8s} "
                   f"{_f(c.get('time'), '7.1f'):>7s} {_f(ratio, '6.2f'):>6s} {_f(c.get('got'), 'd'):>6s} "
                   f"{_f(c.get('sj'), '.3f'):>6s} {_f(c.get('iv'), '.1f'):>5s} {_f(c.get('irr'), 'd'):>4s} "
                   f"{_f(c.get('area_cv'), '.2f'):>5s} {tex_s:>9s} | {_f(qf.get('time'), '6.1f'):>6s} "
                   f"{_f(qf.get('got'), 'd'):>6s} {_f(qf.get('sj'), '.3f'):>6s} {_f(qf.get('iv'), '.1f'):>6s} | "
                   f"{_f(im.get('time'), '6.1f'):>6s} {_f(im.get('sj'), '.3f'):>6s}")
        if c.get("outcome") in ("refused", "failed"):
            out.append(f"    {c['outcome']} (exit {c.get('rc')}): {_short(c.get('reason', ''))}")
    out += ["", *summary(rows)]
    return "\n".join(out)


def summary(rows):
    from collections import Counter

    oc = Counter((r["expect"], r.get("crosslift", {}).get("outcome", "-")) for r in rows)
    lines = [f"meshes: {len(rows)}; outcomes (expected kind, outcome): "
             + ", ".join(f"{k[0]}/{k[1]} {v}" for k, v in sorted(oc.items()))]
    ratios = []
    for r in rows:
        c, qf = r.get("crosslift", {}), r.get("quadriflow", {})
        if c.get("outcome") == "ok" and c.get("time") and qf.get("time"):
            ratios.append(c["time"] / qf["time"])
    if ratios:
        a = np.array(ratios)
        lines.append(f"time / QuadriFlow's over {len(a)} meshes both remeshed: median {np.median(a):.2f}, "
                     f"p90 {np.percentile(a, 90):.2f}, max {a.max():.2f}; within 1x {np.mean(a <= 1) * 100:.0f} %, "
                     f"within 3x {np.mean(a <= 3) * 100:.0f} %")
    qf_fail = sum(1 for r in rows if r.get("quadriflow", {}).get("outcome") not in (None, "ok"))
    lines.append(f"QuadriFlow without a result: {qf_fail}")
    tex = [r["tex"] for r in rows if isinstance(r.get("tex"), (list, tuple))]
    if tex:
        lines.append(f"textured meshes checked: {len(tex)}, with a quad off: {sum(1 for t in tex if t[0])}")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default=wild_corpus.DEFAULT_CACHE)
    ap.add_argument("--manifest", default=wild_corpus.MANIFEST)
    ap.add_argument("--quads", type=int, default=2000)
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--max-faces", type=int, default=None, help="skip inputs with more faces (the quick mode)")
    ap.add_argument("--only", nargs="*", help="meshes whose name contains one of these")
    ap.add_argument("--methods", nargs="+", default=["crosslift", "quadriflow", "instant-meshes"])
    ap.add_argument("--out", help="append one JSON line per mesh here (and skip the meshes it has)")
    ap.add_argument("--table", help="print the table of this JSON-lines file and stop")
    a = ap.parse_args(argv)
    if a.table:
        with open(a.table) as fh:
            rows = [json.loads(ln) for ln in fh if ln.strip()]
        expect = {e["name"]: e["expect"] for e in wild_corpus.load_manifest(a.manifest)}
        for r in rows:  # the manifest's word on what is a surface
            r["expect"] = expect.get(r["name"], r["expect"])
        print(table(rows, a.quads))
        return 0
    entries = wild_corpus.load_manifest(a.manifest)
    if a.only:
        entries = [e for e in entries if any(s in e["name"] for s in a.only)]
    # smallest first: a run cut short has covered the most meshes
    size = {e["name"]: e.get("bytes", 0) for e in entries}
    entries.sort(key=lambda e: size.get(e.get("derived_from", e["name"]), 0))
    done = set()
    if a.out and os.path.exists(a.out):
        with open(a.out) as fh:
            done = {json.loads(ln)["name"] for ln in fh if ln.strip()}
    rows = []
    for e in entries:
        if e["name"] in done:
            continue
        path = wild_corpus.mesh_file(a.cache, e)
        if not os.path.exists(path):
            print(f"{e['name']}: not in the cache (run benchmarks/wild_corpus.py)", file=sys.stderr)
            continue
        if a.max_faces and e.get("bytes", 0) > 60 * a.max_faces:  # cheap pre-filter on the file size
            t, _, _, _ = traits(path)
            if t.get("faces", 0) > a.max_faces:
                continue
        r = run_one(e, a.cache, a.quads, a.timeout, a.methods)
        rows.append(r)
        c = r.get("crosslift", {})
        print(f"{e['name']}: {c.get('outcome')} {c.get('time') or 0:.1f}s {c.get('reason', '')}", file=sys.stderr,
              flush=True)
        if a.out:
            with open(a.out, "a") as fh:
                fh.write(json.dumps(r, default=float) + "\n")
    print(table(rows, a.quads))
    return 0


if __name__ == "__main__":
    sys.exit(main())
