"""Power-field solve time and memory against face count, for every sparse back end.

The system is the real one of ``crosslift field --prior curvature``: a 4-RoSy power field
(CrossLift Sec. 3.4) with one curvature constraint per anisotropic face, on shared meshes
refined by Loop subdivision to about 10k, 50k, 100k and 200k faces.

Every (mesh, back end) pair runs in a fresh child process, so that the peak memory of one run
is not hidden by an earlier one. Columns:

* ``assembly``: building the smoothness matrix E_s (``PowerFieldSolver.smoothness_matrix``);
* ``factor``: symbolic + numeric factorization (``HermitianSolver.factor_seconds``);
* ``solve``: one more ``PowerFieldSolver.solve`` with new targets and the same weights, so the
  matrix and its factorization are reused (RANSAC, sweeps);
* ``first``: the whole first ``PowerFieldSolver.solve`` (assembly + factor + solve +
  normalisation) -- the number the 1 s target for 100k faces is about;
* ``peak MB``: the child's peak resident set size during the solves (``VmHWM`` of
  ``/proc/self/status``, reset through ``/proc/self/clear_refs`` just before them; where that
  is not allowed, ``resource.getrusage(RUSAGE_SELF).ru_maxrss``) minus its resident set size
  (``VmRSS``) just before them: the extra process memory the solves needed at their peak,
  C allocations included (tracemalloc would miss CHOLMOD's). With ``--smooth`` it includes
  the smoothest-field solve.

Usage::

    python benchmarks/field_solve.py [--sizes 10k 50k 100k 200k] [--backends all]
                                     [--superlu-max 60000] [--smooth]

Each cell is the fastest of ``--repeat`` runs (timings on a shared machine vary by several
times with the load, which the header line reports); a run longer than ``--timeout`` seconds is
dropped and reported.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.join(HERE, "..", "..", "shared", "meshes")

# (label, shared mesh, Loop subdivision steps): faces grow by 4x per step
MESHES = {
    "10k": ("spot/spot_remeshed.obj", 0),
    "50k": ("homer.obj", 1),
    "100k": ("bunny.off", 2),
    "200k": ("homer.obj", 2),
}


def _status_kb(key: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return 0


def _reset_peak() -> bool:
    """Reset the kernel's peak-RSS counter VmHWM (Linux >= 4.0); False where not allowed."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def prepare(label: str, cache_dir: str) -> str:
    """Subdivide the mesh and compute its curvature constraints once; cache them as .npz."""
    out = os.path.join(cache_dir, f"{label}.npz")
    if os.path.exists(out):
        return out
    import trimesh

    from crosslift.field.constraints import curvature_constraints
    from crosslift.mesh.load import from_arrays, load_mesh

    name, steps = MESHES[label]
    m = load_mesh(os.path.join(SHARED, name))
    V, F = m.V, m.F
    if steps:
        V, F = trimesh.remesh.subdivide_loop(V, F, iterations=steps)
    m = from_arrays(V, F)
    t = time.perf_counter()
    c = curvature_constraints(m.V, m.F)
    t_curv = time.perf_counter() - t
    np.savez(out, V=m.V, F=m.F, faces=c.faces, values=c.values, weights=c.weights, t_curv=t_curv,
             source=name, steps=steps)
    return out


def child(path: str, backend: str, smooth: bool) -> dict:
    """Run in a fresh process: time and measure one back end on one prepared mesh."""
    from crosslift.field.power_field import PowerFieldSolver

    z = np.load(path)
    V, F = z["V"], z["F"]
    faces, values, weights = z["faces"], z["values"], z["weights"]
    # warm up on a tiny mesh so that lazy imports do not count as solve memory
    PowerFieldSolver(V[:3], np.array([[0, 1, 2]]), backend=backend).solve([0], [1.0], [1.0])
    s = PowerFieldSolver(V, F, backend=backend)
    t = time.perf_counter()
    s.smoothness_matrix()
    assembly = time.perf_counter() - t
    exact_peak = _reset_peak()
    base_kb = _status_kb("VmRSS")
    t = time.perf_counter()
    s.solve(faces, values, weights)
    first = time.perf_counter() - t
    factor = s._cache.factor_seconds  # noqa: SLF001 - the solver's cached factorization, measured
    t = time.perf_counter()
    s.solve(faces, values * 1j, weights)  # new targets, same weights: factorization reused
    solve = time.perf_counter() - t
    out = dict(faces=len(F), backend=s._cache.backend,  # noqa: SLF001
               first=first, factor=factor, solve=solve,
               assembly=assembly, constraints=len(faces), t_curv=float(z["t_curv"]))
    if smooth:
        t = time.perf_counter()
        PowerFieldSolver(V, F, backend=backend).solve()
        out["smooth"] = time.perf_counter() - t
    peak_kb = _status_kb("VmHWM") if exact_peak else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out["peak_mb"] = (peak_kb - base_kb) / 1024
    return out


def main(argv=None) -> int:
    from crosslift.core.linsolve import available_backends

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", nargs="+", default=list(MESHES), choices=list(MESHES))
    p.add_argument("--backends", nargs="+", default=["all"])
    p.add_argument("--superlu-max", type=int, default=250000)
    p.add_argument("--repeat", type=int, default=3, help="runs per cell; the fastest is shown")
    p.add_argument("--timeout", type=float, default=300, help="seconds per run before it is dropped")
    p.add_argument("--smooth", action="store_true", help="also time the smoothest field (smooth prior)")
    p.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "crosslift_bench_field"))
    p.add_argument("--json", help="also write the rows to this file")
    p.add_argument("--child", nargs=2, metavar=("NPZ", "BACKEND"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child[0], args.child[1], args.smooth)))
        return 0
    backends = available_backends() if args.backends == ["all"] else args.backends
    os.makedirs(args.cache, exist_ok=True)
    print(f"cpus={os.cpu_count()}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, "
          f"load average at start {os.getloadavg()[0]:.1f}, best of {args.repeat}")
    head = (f"{'faces':>8} {'backend':>15} {'assembly s':>10} {'factor s':>9} {'solve s':>8} {'first s':>8} "
            f"{'peak MB':>8}")
    if args.smooth:
        head += f" {'smooth s':>9}"
    print(head)
    rows = []
    for label in args.sizes:
        path = prepare(label, args.cache)
        nf = len(np.load(path)["F"])
        for b in backends:
            if b.startswith("superlu") and nf > args.superlu_max:
                continue
            cmd = [sys.executable, __file__, "--child", path, b] + (["--smooth"] if args.smooth else [])
            runs = []
            for _ in range(args.repeat):
                try:
                    res = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
                except subprocess.TimeoutExpired:
                    print(f"{nf:>8} {b:>15} dropped: over {args.timeout:.0f} s")
                    break
                if res.returncode:
                    print(f"{nf:>8} {b:>15} failed: {res.stderr.strip().splitlines()[-1:]}")
                    break
                runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
            if not runs:
                continue
            r = dict(runs[0])
            for k in ("assembly", "factor", "solve", "first", "peak_mb", "smooth"):
                if k in r:
                    r[k] = min(x[k] for x in runs)
            rows.append(r)
            line = (f"{r['faces']:>8} {r['backend']:>15} {r['assembly']:>10.3f} {r['factor']:>9.3f} "
                    f"{r['solve']:>8.3f} {r['first']:>8.3f} {r['peak_mb']:>8.0f}")
            if args.smooth:
                line += f" {r['smooth']:>9.2f}"
            print(line, flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
