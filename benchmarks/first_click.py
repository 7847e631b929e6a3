"""The first click: a whole ``crosslift run`` against QuadriFlow on small meshes, in the same run.

For each mesh, one after the other (never two at once, so they see the same machine):

* ``crosslift run MESH -o TMP --quads N`` as a fresh process (the wall time includes Python's
  start and the imports, as a user's first click does), its stage times from the run's
  ``diagnostics.json``; the same with ``--no-pictures``;
* QuadriFlow (``pyQuadriFlow``, as ``benchmarks/quad_quality.py`` calls it) at the same ``N``, as
  a fresh process too: its wall time (start, imports, reading the mesh, the remesh) and the
  remesh alone.

Usage::

    python benchmarks/first_click.py [--meshes spot/spot_triangulated.obj cow.obj] [--quads 2000]
                                     [--repeat 1]

The ratio column is CrossLift's wall time over QuadriFlow's (1.0: as fast). Each cell is the
fastest of ``--repeat`` runs; the header reports the load (a shared machine's timings vary).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.join(HERE, "..", "..", "shared", "meshes")

QF_SCRIPT = """
import sys, time, json
t0 = time.perf_counter()
import numpy as np
import trimesh
from pyQuadriFlow.pyQuadriFlow import pyquadriflow
m = trimesh.load(sys.argv[1], process=False, force="mesh")
t1 = time.perf_counter()
r = pyquadriflow(int(sys.argv[2]), 0, np.asarray(m.vertices).tolist(), np.asarray(m.faces).tolist(),
                 False, False, False, False, False)
t2 = time.perf_counter()
print(json.dumps({"remesh": t2 - t1, "faces": len(r["faces"])}))
"""

# stage names of diagnostics.json, in the order of a run (others are summed into "other")
STAGES = ("load mesh", "geometry field", "parameterization and extraction", "metrics", "quad pictures")


def crosslift_run(mesh: str, quads: int, extra: list[str]) -> dict:
    with tempfile.TemporaryDirectory(prefix="crosslift_first_click_") as tmp:
        out = os.path.join(tmp, "out")
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "crosslift", "run", mesh, "-o", out, "--quads", str(quads),
                        "--quiet", *extra], check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        with open(os.path.join(out, "diagnostics.json")) as fh:
            timings = json.load(fh)["timings"]
        with open(os.path.join(out, "metrics.json")) as fh:
            faces = json.load(fh).get("faces")
    return {"wall": wall, "timings": timings, "faces": faces}


def quadriflow_run(mesh: str, quads: int) -> dict:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", QF_SCRIPT, mesh, str(quads)], check=True, capture_output=True,
                       text=True)
    wall = time.perf_counter() - t0
    r = json.loads(p.stdout.strip().splitlines()[-1])
    return {"wall": wall, "remesh": r["remesh"], "faces": r["faces"]}


def best(runs: list[dict]) -> dict:
    return min(runs, key=lambda r: r["wall"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshes", nargs="+", default=["spot/spot_triangulated.obj", "cow.obj"])
    ap.add_argument("--quads", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    from crosslift.core.linsolve import resolve_backend

    print(f"# solver back end: {resolve_backend('auto')}; load {os.getloadavg()[0]:.2f}; {os.cpu_count()} cores")
    head = (f"{'mesh':26s} {'run':13s} {'faces':>6s} {'wall s':>7s} " + " ".join(f"{s[:10]:>10s}" for s in STAGES)
            + f" {'other':>6s} {'ratio':>6s}")
    print(head)
    for name in args.meshes:
        mesh = os.path.join(SHARED, name)
        rows = {}
        for label, extra in (("crosslift", []), ("--no-pictures", ["--no-pictures"])):
            rows[label] = best([crosslift_run(mesh, args.quads, extra) for _ in range(args.repeat)])
        qf = best([quadriflow_run(mesh, args.quads) for _ in range(args.repeat)])
        for label, r in rows.items():
            t = r["timings"]
            other = r["wall"] - sum(t.get(s, 0.0) for s in STAGES)
            print(f"{name[:26]:26s} {label:13s} {r['faces'] or 0:6d} {r['wall']:7.2f} "
                  + " ".join(f"{t.get(s, 0.0):10.2f}" for s in STAGES)
                  + f" {other:6.2f} {r['wall'] / qf['wall']:6.2f}")
        print(f"{name[:26]:26s} {'quadriflow':13s} {qf['faces']:6d} {qf['wall']:7.2f} "
              + f"{'remesh ' + format(qf['remesh'], '.2f'):>10s}" + " " * (11 * (len(STAGES) - 1) + 7)
              + f" {1.0:6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
