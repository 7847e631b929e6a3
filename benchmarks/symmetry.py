"""Mirror symmetry (issue 15): the quads of ``--symmetry auto`` against the plain quads.

For each mesh (nearly mirror-symmetric shared meshes by default) and quad count, the geometry
field once, then the quad stage twice, without and with ``symmetry="auto"``
(:func:`crosslift.pipeline.quad_stages`). Printed per run: quads, manifold and hole flags, the
scaled Jacobian (mean / min), the mirror error of the quads (largest distance of a mirrored
vertex from the nearest vertex, % of the diagonal; the plain quads are measured against the
plane ``auto`` finds), the largest distance of the quad vertices from the input (the mirrored
half follows the input only as far as the input is symmetric), and, with symmetry, the quad
edges on the plane and the clean-up counts of :mod:`crosslift.quad.symmetry`.

Usage::

    nice .venv/bin/python benchmarks/symmetry.py                                 # default size
    nice .venv/bin/python benchmarks/symmetry.py --quads 1000 1500 --meshes cow.obj suzanne.obj
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.spatial import cKDTree

from crosslift.mesh import load_mesh
from crosslift.mesh.symmetry import closest_points, mirror_plane, reflect_points
from crosslift.pipeline import compute_field, quad_stages

SHARED = os.path.normpath(os.path.join(os.path.dirname(__file__), "..", "..", "shared", "meshes"))
MESHES = ["suzanne.obj", "cow.obj", "spot/spot_triangulated.obj", "homer.obj"]


def one_run(mesh, fr, plane, symmetry, quads):
    t0 = time.perf_counter()
    _, q, met = quad_stages(mesh, fr, symmetry=symmetry, quads=quads)
    seconds = time.perf_counter() - t0
    diag = float(np.linalg.norm(mesh.V.max(0) - mesh.V.min(0)))
    d, _ = cKDTree(q.Vq).query(reflect_points(q.Vq, plane.point, plane.normal))
    off, _, _ = closest_points(mesh.V, mesh.F, q.Vq)
    row = (f"{'auto' if symmetry else 'off':5s} {seconds:6.2f}s {len(q.Q):6d} quads  manifold {q.is_manifold!s:5s} "
           f"holes {q.has_holes!s:5s} SJ {met.sj_mean:.3f}/{met.sj_min:6.3f}  mirror {100 * d.max() / diag:8.2g} %  "
           f"off input {100 * off.max() / diag:8.2g} %")
    s = q.diagnostics.get("symmetry")
    if s:
        row += (f"  plane edges {s['plane_edges']}, dropped {s['dropped_flat_quads']}, notches "
                f"{s['closed_notches']}, kites {s['merged_kites']}, filled {s['filled_holes']}")
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="+", default=MESHES, help="meshes under ../shared/meshes")
    ap.add_argument("--quads", nargs="+", type=int, default=[None],
                    help="target quad counts (default: the default scale)")
    ap.add_argument("--prior", default="geometry")
    args = ap.parse_args()
    for name in args.meshes:
        mesh = load_mesh(os.path.join(SHARED, name))
        plane = mirror_plane(mesh.V, mesh.F, "auto", tolerance=1.0)
        print(f"{name}: {len(mesh.F)} triangles, mirror plane {plane.describe()}")
        fr = compute_field(mesh, args.prior)
        for quads in args.quads:
            for symmetry in (None, "auto"):
                print(f"  {quads or 'default':>7}  " + one_run(mesh, fr, plane, symmetry, quads))


if __name__ == "__main__":
    main()
