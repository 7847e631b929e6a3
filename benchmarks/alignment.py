"""Alignment benchmark of the CrossLift core (issue 4).

For every mesh with a reference quad layout, the 4-RoSy angle error between the computed cross
field and the reference layout (crosslift.alignment), area weighted: mean, median, 90th
percentile and share of the surface above 15 degrees, for

* the wireframe prior drawn from the reference layout (ideal), degraded (30 % line dropout with
  2 px jitter), and with one view replaced by an inconsistent image;
* the two ablation variants (one solve over all pixels; image-space interpolation);
* view RANSAC on and off;
* the contour filter off (``silhouette_px=0``);
* the geometry-only baselines: curvature and smooth.

Usage::

    .venv/bin/python benchmarks/alignment.py [--resolution 1024] [--meshes spot horse suzanne]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.join(HERE, "..", "..", "shared", "meshes")

from crosslift.core.topology import triangulate_polygons  # noqa: E402
from crosslift.evaluate.alignment import (  # noqa: E402
    alignment_errors,
    reference_power_field,
    summarize_alignment,
)
from crosslift.io.polymesh import read_polygon_mesh
from crosslift.mesh.load import from_arrays, load_mesh  # noqa: E402
from crosslift.pipeline import FieldOptions, compute_field, render_stage  # noqa: E402
from crosslift.priors import get_prior  # noqa: E402


def cases(names):
    out = []
    if "spot" in names:
        out.append(("spot", os.path.join(SHARED, "spot", "spot_remeshed.obj"),
                    os.path.join(SHARED, "spot", "spot_quadrangulated.obj"), "y"))
    for name, file in (("horse", "horse_quad.obj"), ("suzanne", "suzanne.obj")):
        if name in names:
            out.append((name, None, os.path.join(SHARED, file), "y"))
    return out


def load_case(mesh_path, ref_path):
    Vq, polys = read_polygon_mesh(ref_path)
    if mesh_path is None:  # the triangulated reference itself
        tris, _ = triangulate_polygons(polys)
        mesh = from_arrays(Vq, tris)
    else:
        mesh = load_mesh(mesh_path)
    return mesh, Vq, polys


VARIANTS = [
    # name, prior options, field options
    ("wireframe ideal", dict(), dict()),
    ("wireframe degraded (30% dropout, jitter)", dict(dropout=0.3, jitter=2.0), dict()),
    ("wireframe one view inconsistent", dict(inconsistent_views=1), dict()),
    ("  + RANSAC", dict(inconsistent_views=1), dict(ransac=True)),
    ("degraded + RANSAC", dict(dropout=0.3, jitter=2.0), dict(ransac=True)),
    ("ablation: single solve", dict(), dict(interpolation="single")),
    ("ablation: image-space interpolation", dict(), dict(interpolation="image")),
    ("contour filter off", dict(), dict(silhouette_px=0)),
]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=1024)
    ap.add_argument("--meshes", nargs="*", default=["spot", "horse", "suzanne"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--baselines-only", action="store_true",
                    help="only the geometry-only rows (curvature, smooth): no rendering")
    args = ap.parse_args(argv)
    rows = []
    from crosslift.errors import CrossLiftError

    for name, mesh_path, ref_path, up in cases(args.meshes):
        try:
            mesh, Vq, polys = load_case(mesh_path, ref_path)
        except CrossLiftError as exc:
            rows.append([name, f"skipped: {exc}"[:100], "-", "-", "-", "-", "-"])
            print(" | ".join(rows[-1]), file=sys.stderr, flush=True)
            continue
        ref = reference_power_field(mesh.V, mesh.F, Vq, polys)
        opts0 = dict(resolution=args.resolution, up=up, seed=args.seed)
        variants = [] if args.baselines_only else VARIANTS
        render = render_stage(mesh, FieldOptions(**opts0)) if variants else None
        with tempfile.TemporaryDirectory() as tmp:
            ref_file = ref_path
            for label, popts, fopts in variants:
                prior = get_prior("wireframe", reference=ref_file, seed=args.seed, **popts)
                t0 = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fr = compute_field(mesh, prior, FieldOptions(**opts0, **fopts), tmp, stages={"render": render})
                dt = time.perf_counter() - t0
                s = summarize_alignment(mesh.V, mesh.F, alignment_errors(fr.power, ref))
                rows.append([name, label, *s.row(), f"{dt:.1f}"])
                print(" | ".join(rows[-1]), file=sys.stderr, flush=True)
            for prior in ("curvature", "smooth"):
                t0 = time.perf_counter()
                fr = compute_field(mesh, prior, FieldOptions(**opts0))
                dt = time.perf_counter() - t0
                s = summarize_alignment(mesh.V, mesh.F, alignment_errors(fr.power, ref))
                rows.append([name, prior, *s.row(), f"{dt:.1f}"])
                print(" | ".join(rows[-1]), file=sys.stderr, flush=True)
    head = ["mesh", "variant", "mean deg", "median", "p90", ">15 deg", "time s"]
    widths = [max(len(str(r[i])) for r in rows + [head]) for i in range(len(head))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths))  # noqa: E731
    print(line(head))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print(line(r))


if __name__ == "__main__":
    main()
