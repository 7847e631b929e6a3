"""Hashes of the fields and quads of a fixed set of runs, to show that a restructuring changed
no result: run it before and after and compare the tables (``--json FILE`` keeps one).

    .venv/bin/python benchmarks/hashes.py --json before.json
    .venv/bin/python benchmarks/hashes.py --compare before.json

Each case is one ``crosslift.run`` of a shared mesh (no files written); the hash is SHA-256 of
the power field's bytes and of the quad vertices and faces.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.join(HERE, "..", "..", "shared", "meshes")

# name: (mesh, keyword arguments of crosslift.run)
CASES = {
    "fandisk-geometry": ("fandisk.obj", {}),
    "bumpy-cube-geometry": ("bumpy-cube.obj", {}),
    "suzanne-geometry": ("suzanne.obj", {}),
    "woody-geometry": ("woody.obj", {}),
    "screwdriver-curvature": ("screwdriver.off", {"prior": "curvature"}),
    "cow-smooth-count": ("cow.obj", {"prior": "smooth", "quad_options": {"quads": 1500}}),
    "fandisk-copies": ("fandisk.obj", {"field_proxy_faces": 2000, "curvature_proxy_faces": 3000,
                                       "region_reference_faces": 2500}),
    "cow-working-mesh": ("cow.obj", {"quad_options": {"quads": 800, "working_mesh": "on"}}),
    "suzanne-symmetry": ("suzanne.obj", {"quad_options": {"symmetry": "auto"}}),
    "spot-wireframe": ("spot/spot_triangulated.obj",
                       {"prior": "wireframe", "resolution": 384,
                        "prior_options": {"reference": os.path.join(SHARED, "spot", "spot_quadrangulated.obj")}}),
    "spot-texture": ("spot/spot_triangulated.obj", {"prior": "texture", "resolution": 384, "ransac": True,
                                                  "texture": os.path.join(SHARED, "spot", "spot_texture.png")}),
    "fandisk-sharp-35": ("fandisk.obj", {"sharp_edges": 35.0, "quad_options": {"scale": 12.0}}),
}


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def run_case(mesh: str, kwargs: dict) -> dict:
    import crosslift

    t0 = time.perf_counter()
    res = crosslift.run(os.path.join(SHARED, mesh), **kwargs)
    out = {"field": digest(res.field.power), "seconds": round(time.perf_counter() - t0, 1)}
    if res.quads is not None:
        out["quads"] = digest(res.quads.Vq, res.quads.Q)
        out["n_quads"] = int(len(res.quads.Q))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    ap.add_argument("--json", help="write the table to this file")
    ap.add_argument("--compare", help="compare with a table written by --json")
    args = ap.parse_args(argv)
    rows = {}
    for name in args.cases:
        mesh, kwargs = CASES[name]
        rows[name] = run_case(mesh, kwargs)
        print(f"{name:24s} field {rows[name]['field']}  quads {rows[name].get('quads', '-')} "
              f"({rows[name].get('n_quads', 0)})  {rows[name]['seconds']:.1f} s", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    if args.compare:
        with open(args.compare) as fh:
            old = json.load(fh)
        same = [n for n in rows if n in old and all(rows[n].get(k) == old[n].get(k) for k in ("field", "quads"))]
        print(f"{len(same)} of {len(rows)} cases give the same field and quads")
        return 0 if len(same) == len(rows) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
