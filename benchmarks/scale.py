"""Scale: large inputs at a fixed quad count, against QuadriFlow and Instant Meshes (issue 12).

Inputs are made here, nothing is downloaded: a shared mesh (cheburashka, 13k triangles) Loop
subdivided 2, 3 and 4 times (213k, 853k, 3.4M triangles: a smooth surface with the detail of
the original), written as binary PLY. For each:

* ``crosslift run MESH -o OUT --prior curvature --quads Q`` in a subprocess, with the stage times
  of its ``diagnostics.json``, its wall and CPU time and its peak RSS;
* QuadriFlow (``pyQuadriFlow``) and Instant Meshes (``pynanoinstantmeshes``) at the same quad
  count, each in a subprocess (their wall, CPU and peak RSS), called as in
  ``benchmarks/quad_quality.py``;
* the quality of every result (``crosslift.evaluate.quad_metrics`` against the input).

It prints one table with the ratios to QuadriFlow and the exponent ``b`` of ``time ~ faces^b``
fitted over the sizes (quad count fixed). The machine is shared, so CPU seconds are given next
to wall seconds.

``--quality`` instead compares the working-mesh path with the full-resolution path on the 16
benchmark meshes at the default scale, with the same surface and field: the full path on the
shared mesh and its curvature field; the working-mesh path (``--working-mesh on``) on the same
mesh midpoint-subdivided until it has 12 triangles per target quad, every child face carrying
its parent's cross.

``--memory`` measures the peak RSS of the seamless solve per face (the constant of
``crosslift.quad.memory``); ``--field-memory`` that of the field solve (the curvature field on the
``--levels`` meshes, over the loaded mesh's RSS: the constant of ``crosslift.limits.solve_bytes``).

Usage::

    nice .venv/bin/python benchmarks/scale.py                       # 213k and 853k
    nice .venv/bin/python benchmarks/scale.py --levels 2 3 4        # and 3.4M (minutes)
    nice .venv/bin/python benchmarks/scale.py --quality
    nice .venv/bin/python benchmarks/scale.py --memory
    nice .venv/bin/python benchmarks/scale.py --field-memory --levels 2 3 4
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import subprocess
import sys
import threading
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SHARED = os.path.join(ROOT, "..", "shared", "meshes")
if not os.path.isdir(SHARED):
    SHARED = "/work/shared/meshes"


def make_mesh(work, base, level):
    """``base`` Loop-subdivided ``level`` times, as binary PLY in ``work`` (cached)."""
    import trimesh

    from crosslift.mesh.load import load_mesh

    name = os.path.splitext(os.path.basename(base))[0]
    path = os.path.join(work, f"{name}_loop{level}.ply")
    if not os.path.exists(path):
        m = load_mesh(os.path.join(SHARED, base))
        V, F = m.V, m.F
        for _ in range(level):
            V, F = trimesh.remesh.subdivide_loop(V, F)
        trimesh.Trimesh(V, F, process=False).export(path + ".tmp.ply")
        os.replace(path + ".tmp.ply", path)
    return path


def make_faces_mesh(work, base, faces):
    """``base`` Loop-subdivided until it has at least ``faces`` triangles, then decimated to
    ``faces`` (``crosslift.mesh.simplify.decimate``; a scan-like irregular triangulation), as
    binary PLY in ``work`` (cached): the issue's "1M triangles" exactly."""
    import trimesh

    from crosslift.mesh.load import load_mesh
    from crosslift.mesh.simplify import decimate

    name = os.path.splitext(os.path.basename(base))[0]
    path = os.path.join(work, f"{name}_{faces}.ply")
    if not os.path.exists(path):
        # Loop subdivision makes 4 triangles of each: the level is known from the base's count
        # (no loading of every level's mesh to count it)
        n0 = len(load_mesh(os.path.join(SHARED, base)).F)
        level = max(0, int(np.ceil(np.log(faces / n0) / np.log(4.0))))
        m = load_mesh(make_mesh(work, base, level))
        V, F = decimate(m.V, m.F, faces, compact=True)
        trimesh.Trimesh(V, F, process=False).export(path + ".tmp.ply")
        os.replace(path + ".tmp.ply", path)
    return path


def tree_peak_rss(proc, stop, out):
    """Largest sum of the RSS of ``proc`` and its descendants, sampled every 50 ms until ``stop``
    is set: ``crosslift run`` works in two processes at times (crosslift.background), and
    getrusage gives each process's peak alone. Shared pages count in each process, so the sum
    is an upper bound."""
    try:
        import psutil
    except ImportError:
        return
    try:
        root = psutil.Process(proc.pid)
        while not stop.is_set():
            total = 0
            for q in [root] + root.children(recursive=True):
                try:
                    total += q.memory_info().rss
                except psutil.Error:
                    pass
            out[0] = max(out[0], total)
            stop.wait(0.05)
    except psutil.Error:
        pass


def child_rusage(cmd, log):
    """Run ``cmd``; returns (return code, wall s, CPU s, peak RSS bytes): CPU of the process and
    its children; peak RSS of the process tree (:func:`tree_peak_rss`; without psutil the
    process's own, ``VmHWM`` through :func:`crosslift.batch.worker.peak_rss_mb`: not
    ``ru_maxrss``, which after a fork and exec still counts the forking process's memory, so
    every child of a benchmark holding a 3.4M-triangle mesh reported at least its 2.9 GB)."""
    wrapper = ("import resource, runpy, sys, json, time\n"
               "sys.argv = sys.argv[1:]\n"
               "code = 0\n"
               "try:\n"
               "    from crosslift.cli import main\n"
               "    code = main(sys.argv[1:]) or 0\n"
               "except SystemExit as e:\n"
               "    code = e.code or 0\n"
               "r = resource.getrusage(resource.RUSAGE_SELF)\n"
               "c = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
               "from crosslift.batch.worker import peak_rss_mb\n"
               "print('RUSAGE', json.dumps([r.ru_utime + r.ru_stime + c.ru_utime + c.ru_stime,"
               " int((peak_rss_mb() or 0) * 2**20)]), file=sys.stderr)\n"
               "sys.exit(code)\n")
    t0 = time.perf_counter()
    peak, stop = [0], threading.Event()
    with open(log, "w") as fh:
        p = subprocess.Popen([sys.executable, "-c", wrapper, "crosslift"] + cmd, stdout=fh, stderr=subprocess.STDOUT)
        sampler = threading.Thread(target=tree_peak_rss, args=(p, stop, peak), daemon=True)
        sampler.start()
        p.wait()
        stop.set()
        sampler.join()
    wall = time.perf_counter() - t0
    cpu, rss = None, None
    for line in open(log):
        if line.startswith("RUSAGE"):
            cpu, rss = json.loads(line.split(None, 1)[1])
    return p.returncode, wall, cpu, max(rss or 0, peak[0]) or None


def _peer(conn, method, path, quads):
    from crosslift.batch.worker import peak_rss_mb
    from crosslift.mesh.load import load_mesh

    sys.path.insert(0, HERE)
    from quad_quality import run_instant_meshes, run_quadriflow

    m = load_mesh(path)
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    try:
        fn = run_quadriflow if method == "quadriflow" else run_instant_meshes
        out = fn(m.V, m.F, quads, None, None)
        status = "ok"
    except Exception as exc:  # noqa: BLE001 - a failed peer is a row too
        out, status = {"note": f"{type(exc).__name__}: {exc}"[:120]}, "failed"
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    out["cpu"] = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
    out["rss"] = int((peak_rss_mb() or 0) * 2**20)
    out["status"] = status
    conn.send(out)
    conn.close()


def run_peer(method, path, quads, timeout):
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_peer, args=(child, method, path, quads), daemon=True)
    p.start()
    child.close()
    out = parent.recv() if parent.poll(timeout) else {"status": "timeout"}
    p.join(5)
    if p.is_alive():
        p.kill()
    return out


def quality(Vq, faces, V, F):
    from crosslift.evaluate.quality import quad_metrics

    m = quad_metrics(Vq, faces, V, F)
    return dict(faces=m.faces, sj=m.sj_mean, iv=m.iv_pct, ok=bool(m.is_pure_quad and m.is_manifold),
                dist=m.dist_max)


def fit_exponent(n, t):
    n, t = np.asarray(n, float), np.asarray(t, float)
    ok = np.isfinite(t) & (t > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)[0])


def scale_table(args):
    from crosslift.mesh.load import load_mesh

    os.makedirs(args.work, exist_ok=True)
    rows = []
    inputs = [(level, make_mesh(args.work, args.base, level)) for level in args.levels]
    inputs += [(f"f{n}", make_faces_mesh(args.work, args.base, n)) for n in args.faces]
    for level, path in inputs:
        mesh = load_mesh(path)
        out = os.path.join(args.work, f"run_loop{level}")
        # --overwrite: the folder of an earlier benchmark run is ours to replace
        cmd = ["run", path, "-o", out, "--prior", "curvature", "--quads", str(args.quads), "--overwrite"] + args.extra
        rc, wall, cpu, rss = child_rusage(cmd, out + ".log")
        row = dict(level=level, faces=len(mesh.F), method="crosslift", rc=rc, wall=wall, cpu=cpu, rss=rss)
        try:
            if rc != 0:  # never report an earlier run's files as this one's
                raise ValueError(f"crosslift exited {rc}, see {out}.log")
            diag = json.load(open(os.path.join(out, "diagnostics.json")))
            row["stages"] = diag.get("timings", {})
            row["working_mesh"] = diag.get("working_mesh", {})
            met = json.load(open(os.path.join(out, "metrics.json")))
            row.update(faces_q=met["faces"], sj=met["sj_mean"], iv=met["iv_pct"],
                       ok=bool(met["pure_quad"] and met["manifold"] and not met.get("holes")))
        except (OSError, KeyError, ValueError) as exc:
            row["note"] = f"no result ({exc})"
        rows.append(row)
        print(json.dumps(row), flush=True)
        for method in args.peers:
            t0 = time.perf_counter()
            o = run_peer(method, path, row.get("faces_q", args.quads), args.timeout)
            prow = dict(level=level, faces=len(mesh.F), method=method, wall=o.get("time"), cpu=o.get("cpu"),
                        rss=o.get("rss"), status=o["status"], total_wall=time.perf_counter() - t0)
            if o["status"] == "ok":
                prow.update({k if k != "faces" else "faces_q": v for k, v in
                             quality(o["Vq"], o["faces"], mesh.V, mesh.F).items()})
            rows.append(prow)
            print(json.dumps({k: v for k, v in prow.items()}), flush=True)
    print_scale(rows)
    if args.out:
        json.dump(rows, open(args.out, "w"), indent=1)


def print_scale(rows):
    def f(x, fmt):
        return "-" if x is None else format(x, fmt)

    print("\n| input tris | method | wall s | CPU s | peak RSS GiB | quads | mean SJ | IV % | pure quad + manifold "
          "| wall vs QuadriFlow |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    qf = {r["level"]: r for r in rows if r["method"] == "quadriflow" and r.get("status") == "ok"}
    for r in rows:
        ratio = (r["wall"] / qf[r["level"]]["wall"]) if r["level"] in qf and r.get("wall") else None
        print(f"| {r['faces']} | {r['method']} | {f(r.get('wall'), '.1f')} | {f(r.get('cpu'), '.1f')} | "
              f"{f((r.get('rss') or 0) / 2**30 if r.get('rss') else None, '.2f')} | {r.get('faces_q', '-')} | "
              f"{f(r.get('sj'), '.4f')} | {f(r.get('iv'), '.2f')} | {'yes' if r.get('ok') else 'no'} | "
              f"{f(ratio, '.2f')} |")
    cl = [r for r in rows if r["method"] == "crosslift"]
    if cl:
        print("\nCrossLift stage times (wall s):")
        names = []
        for r in cl:
            names += [k for k in r.get("stages", {}) if k not in names]
        print("| input tris | " + " | ".join(names) + " |")
        print("|---|" + "---|" * len(names))
        for r in cl:
            print(f"| {r['faces']} | " + " | ".join(f(r.get('stages', {}).get(k), '.1f') for k in names) + " |")
    for m in ("crosslift", "quadriflow", "instant-meshes"):
        sel = [r for r in rows if r["method"] == m and r.get("wall")]
        if len(sel) >= 2:
            print(f"fitted exponent of wall time vs input size ({m}): "
                  f"{fit_exponent([r['faces'] for r in sel], [r['wall'] for r in sel]):.2f}"
                  + (f"; of CPU time: {fit_exponent([r['faces'] for r in sel], [r['cpu'] for r in sel]):.2f}"
                     if all(r.get('cpu') for r in sel) else ""))


# ------------------------------------------------------------------------- --quality


def _quality_child(conn, name, path, mode):
    import trimesh

    from crosslift.evaluate.quality import quad_metrics
    from crosslift.mesh.load import from_arrays, load_mesh
    from crosslift.pipeline import FieldOptions, geometric_field, mesh_quads
    from crosslift.quad.size import target_edge_length
    from crosslift.quad.working_mesh import quad_count, transfer_field

    mesh = load_mesh(path)
    t0 = time.process_time()
    try:
        fr = geometric_field(mesh, "curvature", FieldOptions())
        V, F, power = mesh.V, mesh.F, fr.power
        kw = {"working_mesh": "off"}
        if mode.startswith("working"):
            # the same surface and field at a finer resolution: midpoint subdivision until 12
            # triangles per quad (more than the working meshes measured), each child face with its
            # parent's cross, so that only the working mesh differs from the full-resolution path
            n_q = quad_count(V, F, target_edge_length(V, F))
            while len(F) < 12 * n_q:
                V, F = trimesh.remesh.subdivide(V, F)
            fine = from_arrays(V, F)
            V, F = fine.V, fine.F
            power = transfer_field(mesh.V, mesh.F, fr.power, V, F)
            kw = {"working_mesh": "on", "triangles_per_quad": float(mode.split(":")[1])}
        param, q = mesh_quads(V, F, power, **kw)
        met = quad_metrics(q.Vq, q.Q, mesh.V, mesh.F)
        wm = param.diagnostics.get("working_mesh", {})
        out = dict(name=name, mode=mode, faces_in=len(F), faces=int(len(q.Q)), sj=met.sj_mean, iv=met.iv_pct,
                   ok=bool(met.is_pure_quad and met.is_manifold and not q.has_holes), working=wm.get("faces"),
                   method=wm.get("method"), dist=met.dist_max, cpu=time.process_time() - t0)
    except Exception as exc:  # noqa: BLE001
        out = dict(name=name, mode=mode, error=f"{type(exc).__name__}: {exc}"[:160])
    conn.send(out)
    conn.close()


def quality_table(args):
    sys.path.insert(0, HERE)
    from quad_quality import find_meshes

    meshes = find_meshes(SHARED)
    if args.meshes:
        meshes = {k: v for k, v in meshes.items() if k in args.meshes}
    rows = []
    for name, path in meshes.items():
        for mode in ["full"] + [f"working:{t:g}" for t in args.tpq]:
            ctx = mp.get_context("spawn")
            parent, child = ctx.Pipe(duplex=False)
            p = ctx.Process(target=_quality_child, args=(child, name, path, mode), daemon=True)
            p.start()
            child.close()
            r = parent.recv() if parent.poll(args.timeout) else dict(name=name, mode=mode, error="timeout")
            p.join(5)
            rows.append(r)
            print(json.dumps(r), flush=True)
    print_quality(rows, list(meshes), args.tpq)
    if args.out:
        json.dump(rows, open(args.out, "w"), indent=1)


def print_quality(rows, names, tpqs):
    by = {(r["name"], r["mode"]): r for r in rows}
    modes = [f"working:{t:g}" for t in tpqs]
    print("\n| mesh | full: tris | quads | SJ | IV % | " + " | ".join(
        f"{t:g} tris/quad: working tris | quads | SJ | IV % | ok" for t in tpqs) + " |")
    print("|---|---|---|---|---|" + "---|---|---|---|---|" * len(tpqs))
    sums = {m: [] for m in ["full"] + modes}
    nan = float("nan")
    for name in names:
        a = by.get((name, "full"), {})
        cells = [f"{a.get('faces_in', '-')}", f"{a.get('faces', '-')}", f"{a.get('sj', nan):.4f}",
                 f"{a.get('iv', nan):.2f}"]
        for m in modes:
            b = by.get((name, m), {})
            cells += [f"{b.get('working', '-')}", f"{b.get('faces', '-')}", f"{b.get('sj', nan):.4f}",
                      f"{b.get('iv', nan):.2f}", "yes" if b.get("ok") else "no"]
        if "sj" in a and all("sj" in by.get((name, m), {}) for m in modes):
            for m in ["full"] + modes:
                sums[m].append((by[(name, m)]["sj"], by[(name, m)]["iv"]))
        print(f"| {name} | " + " | ".join(cells) + " |")
    if sums["full"]:
        fa = np.mean(sums["full"], axis=0)
        print(f"\nmean over {len(sums['full'])} meshes: full-resolution SJ {fa[0]:.4f} IV {fa[1]:.2f} %")
        for m in modes:
            wa = np.mean(sums[m], axis=0)
            print(f"  {m} triangles per quad: SJ {wa[0]:.4f} IV {wa[1]:.2f} % (change SJ {wa[0] - fa[0]:+.4f}, "
                  f"IV {wa[1] - fa[1]:+.2f} points)")


# ------------------------------------------------------------------------- --memory

MEMORY_PROBE = """
import sys, resource, time, trimesh
from crosslift.mesh.load import load_mesh, from_arrays
from crosslift.pipeline import FieldOptions, geometric_field
from crosslift.quad.seamless import parameterize
m = load_mesh(sys.argv[1])
V, F = m.V, m.F
for _ in range(int(sys.argv[2])):
    V, F = trimesh.remesh.subdivide_loop(V, F)
mesh = from_arrays(V, F)
fr = geometric_field(mesh, "curvature", FieldOptions())
r0 = int(open("/proc/self/statm").read().split()[1]) * 4096
parameterize(mesh.V, mesh.F, fr.power)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(len(F), r0, peak)
"""


FIELD_MEMORY_PROBE = """
import sys
import crosslift.field.power_field as pf
pf.require_memory = lambda *a, **k: None  # measured here, not refused
from crosslift.limits import solve_bytes
from crosslift.mesh.load import load_mesh
from crosslift.pipeline import FieldOptions, geometric_field
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024
m = load_mesh(sys.argv[1])
r0 = status("VmRSS:")
geometric_field(m, "curvature", FieldOptions().validate())
print(m.n_faces, r0, status("VmHWM:"), int(solve_bytes(m.n_faces)))
"""


def field_memory_table(args):
    print("| faces | RSS with the mesh MB | peak MB | bytes per face | guard's estimate MB |")
    print("|---|---|---|---|---|")
    for level in args.levels:
        path = make_mesh(args.work, args.base, level)
        out = subprocess.run([sys.executable, "-c", FIELD_MEMORY_PROBE, path], capture_output=True, text=True)
        try:
            m, r0, peak, est = (int(x) for x in out.stdout.split()[-4:])
        except ValueError:
            print(out.stderr[-300:])
            continue
        print(f"| {m} | {r0 / 2**20:.0f} | {peak / 2**20:.0f} | {(peak - r0) / m:.0f} | {est / 2**20:.0f} |",
              flush=True)


def memory_table(args):
    print("| faces | RSS before the solve MB | peak MB | bytes per face |")
    print("|---|---|---|---|")
    for level in (0, 1, 2):
        out = subprocess.run([sys.executable, "-c", MEMORY_PROBE, os.path.join(SHARED, args.base), str(level)],
                             capture_output=True, text=True)
        try:
            m, r0, peak = (int(x) for x in out.stdout.split()[-3:])
        except ValueError:
            print(out.stderr[-300:])
            continue
        print(f"| {m} | {r0 / 2**20:.0f} | {peak / 2**20:.0f} | {(peak - r0) / m:.0f} |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="cheburashka.obj", help="shared mesh to subdivide")
    ap.add_argument("--levels", type=int, nargs="*", default=[2, 3],
                    help="Loop subdivision levels (2: 213k, 3: 853k, 4: 3.4M; none with --faces alone)")
    ap.add_argument("--faces", type=int, nargs="*", default=[], metavar="N",
                    help="also meshes of exactly N triangles (subdivided, then decimated to N; e.g. 1000000)")
    ap.add_argument("--quads", type=int, default=20000, help="quad count of every method")
    ap.add_argument("--peers", nargs="*", default=["quadriflow", "instant-meshes"])
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--work", default="/tmp/crosslift_scale", help="folder for the meshes and runs")
    ap.add_argument("--out", default=None, help="write the rows as JSON")
    ap.add_argument("--quality", action="store_true", help="working-mesh vs full-resolution path on the 16 meshes")
    ap.add_argument("--meshes", nargs="+", default=None, help="--quality: only these benchmark meshes")
    ap.add_argument("--tpq", type=float, nargs="+", default=[4.0, 8.0], help="--quality: triangles per quad")
    ap.add_argument("--memory", action="store_true", help="peak memory of the seamless solve per face")
    ap.add_argument("--field-memory", action="store_true",
                    help="peak memory of the field solve per face on the --levels meshes")
    ap.add_argument("extra", nargs="*", help="extra options for crosslift run (after --)")
    args = ap.parse_args(argv)
    if args.quality:
        quality_table(args)
    elif args.memory:
        memory_table(args)
    elif args.field_memory:
        field_memory_table(args)
    else:
        scale_table(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
