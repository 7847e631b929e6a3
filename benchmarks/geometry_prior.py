"""The geometry prior against the paper's curvature baseline and the smoothest field (issue 19).

Per mesh: the singularities of each geometric field (``crosslift.pipeline.geometric`` with
the default options) and, on the faces where the curvature is anisotropic (the curvature
baseline's per-face weight ``anisotropy * agreement`` above 0.5), the area-weighted 4-RoSy angle
between the field and the principal directions there (:func:`crosslift.evaluate.alignment.
alignment_errors`), in degrees. The geometry prior may differ from the baseline where the
curvature is anisotropic per face but not at the quad scale; on curvature-aligned shapes
(CAD parts, tubes, a torus, a cylinder) it should stay within 0.5 degrees of it.

Usage::

    .venv/bin/python benchmarks/geometry_prior.py                       # CAD parts + torus + cylinder
    .venv/bin/python benchmarks/geometry_prior.py --meshes bunny spot cow
    .venv/bin/python benchmarks/geometry_prior.py --geometry-strength 1      # the weight before issue 19's fix
    .venv/bin/python benchmarks/geometry_prior.py --geometry-region-cost 0  # every aligned region followed
    .venv/bin/python benchmarks/geometry_prior.py --geometry-dipole-radius 3  # close pairs cancelled farther
    .venv/bin/python benchmarks/geometry_prior.py --smoothness extrinsic   # smooth and geometry priors
                                                  # with Instant Meshes' extrinsic smoothness
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
MESH_DIR = os.path.normpath(os.path.join(HERE, "..", "..", "shared", "meshes"))
DEFAULT = ["fandisk", "rocker-arm", "screwdriver", "lilium", "torus", "cylinder"]
PRIORS = ("curvature", "geometry", "smooth")


def synthetic(name):
    import trimesh

    if name == "torus":
        t = trimesh.creation.torus(2.0, 0.7, 128, 48)
    else:  # a closed cylinder with its caps: anisotropic side, flat caps
        t = trimesh.creation.cylinder(radius=1.0, height=3.0, sections=96)
        t = t.subdivide_to_size(0.2)
    return np.asarray(t.vertices, np.float64), np.asarray(t.faces, np.int64)


def load(name):
    from crosslift.mesh.load import load_mesh

    if name in ("torus", "cylinder"):
        from crosslift.mesh.load import from_arrays

        return from_arrays(*synthetic(name))
    if name == "spot":
        return load_mesh(os.path.join(MESH_DIR, "spot", "spot_triangulated.obj"))
    for f in sorted(os.listdir(MESH_DIR)):
        if os.path.splitext(f)[0] == name:
            return load_mesh(os.path.join(MESH_DIR, f))
    raise SystemExit(f"unknown mesh {name}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", nargs="+", default=DEFAULT)
    ap.add_argument("--geometry-strength", type=float, default=None, metavar="X",
                    help="the geometry prior's alignment strength (default: the library's)")
    ap.add_argument("--geometry-region-cost", type=float, default=None, metavar="QUADS",
                    help="the geometry prior's region cost (FieldOptions.geometry_region_cost; 0: follow "
                         "every aligned region; default: the library's)")
    ap.add_argument("--geometry-dipole-radius", type=float, default=None, metavar="QUADS",
                    help="the geometry prior's dipole cancellation radius (FieldOptions.geometry_dipole_radius; "
                         "default: the library's)")
    ap.add_argument("--geometry-scale", type=float, default=None, metavar="QUADS",
                    help="the geometry prior's curvature averaging length in default quads "
                         "(FieldOptions.geometry_scale; default: the library's)")
    ap.add_argument("--smoothness", default="intrinsic", choices=["intrinsic", "extrinsic"],
                    help="smoothness energy of the geometry and smooth fields (FieldOptions.smoothness)")
    args = ap.parse_args(argv)

    from crosslift.core.geometry import face_areas
    from crosslift.evaluate.alignment import alignment_errors
    from crosslift.field.constraints import curvature_constraints
    from crosslift.pipeline import FieldOptions, geometric_field

    print(f"{'mesh':12s} {'faces':>7s} {'aniso %':>7s}  " +
          "  ".join(f"{p + ' sing / err':>22s}" for p in PRIORS) + "  geometry aligned %")
    for name in args.meshes:
        m = load(name)
        c = curvature_constraints(m.V, m.F)
        w = np.zeros(len(m.F))
        ref = np.zeros(len(m.F), complex)
        w[c.faces], ref[c.faces] = c.weights, c.values
        sel = w > 0.5
        area = face_areas(m.V, m.F)
        cells = []
        aligned = None
        for prior in PRIORS:
            t0 = time.perf_counter()
            kw = dict(smoothness=args.smoothness)
            if args.geometry_strength is not None:
                kw["geometry_strength"] = args.geometry_strength
            if args.geometry_region_cost is not None:
                kw["geometry_region_cost"] = args.geometry_region_cost
            if args.geometry_scale is not None:
                kw["geometry_scale"] = args.geometry_scale
            if args.geometry_dipole_radius is not None:
                kw["geometry_dipole_radius"] = args.geometry_dipole_radius
            opts = FieldOptions(**kw)
            fr = geometric_field(m, prior, opts)
            err = alignment_errors(fr.power[sel], ref[sel])
            s = fr.diagnostics["singularities"]
            cells.append(f"{s['positive'] + s['negative']:5d} / {np.average(err, weights=area[sel]):5.2f}"
                         f" ({time.perf_counter() - t0:4.1f}s)")
            if prior == "geometry":
                aligned = fr.diagnostics["aligned_area"]
        print(f"{name:12s} {len(m.F):7d} {100 * np.average(sel, weights=area):7.1f}  " +
              "  ".join(f"{x:>22s}" for x in cells) + f"  {100 * aligned:6.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
