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

With ``--coverage`` (issue 17) it prints instead, per mesh (spot, horse, suzanne, bob, blub), the
ideal guidance with the 6 canonical views, with planned views (``extra_views="auto"``), with
planned views and the line-density refinement, and degraded guidance (30 % dropout, 2 px jitter,
one inconsistent view, view RANSAC) with planned views: the error, the coverage (share of the
area whose best view weight is >= 0.25, and the share with no guidance) and the mean error on
the covered and on the rest of the area.

Usage::

    .venv/bin/python benchmarks/alignment.py [--resolution 1024] [--meshes spot horse suzanne]
    .venv/bin/python benchmarks/alignment.py --coverage [--meshes spot horse suzanne bob blub]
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
from crosslift.io.polymesh import read_polygon_mesh  # noqa: E402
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
    for name in ("bob", "blub"):  # artist layouts with independent triangulations
        if name in names:
            out.append((name, os.path.join(SHARED, "artist", f"{name}_remeshed.obj"),
                        os.path.join(SHARED, "artist", f"{name}_quads.obj"), "y"))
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


COVERAGE_VARIANTS = [
    ("ideal, 6 views, no refinement", dict(), dict(refine_lines=False)),
    ("ideal, planned views, no refinement", dict(), dict(extra_views="auto", refine_lines=False)),
    # the default for the wireframe prior: line refinement on (refine_lines "auto")
    ("ideal, planned views (default: line refinement)", dict(), dict(extra_views="auto")),
    ("degraded + RANSAC, planned views", dict(dropout=0.3, jitter=2.0, inconsistent_views=1),
     dict(extra_views="auto", ransac=True)),
]


def coverage_rows(name, mesh, ref, ref_path, opts0, seed, variants=COVERAGE_VARIANTS):
    """Rows of the --coverage table for one mesh."""
    import numpy as np

    from crosslift.core.geometry import face_areas

    a = face_areas(mesh.V, mesh.F)
    rows = []
    renders = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, popts, fopts in variants:
            prior = get_prior("wireframe", reference=ref_path, seed=seed, **popts)
            opts = FieldOptions(**opts0, **fopts)
            key = opts.extra_views
            t0 = time.perf_counter()
            stages = {}
            if key in renders:
                stages = {"render": renders[key][0], "view_plan": dict(renders[key][1])}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fr = compute_field(mesh, prior, opts, tmp, stages=stages)
            if key not in renders and opts.refine_lines is False:
                renders[key] = (stages["render"], stages.get("view_plan", {}))
            dt = time.perf_counter() - t0
            err = alignment_errors(fr.power, ref)
            s = summarize_alignment(mesh.V, mesh.F, err)
            cov = fr.diagnostics["coverage_report"]
            good = fr.view_weight >= cov["weak_threshold"]
            split = [f"{np.average(err[m], weights=a[m]):.2f}" if m.any() else "-" for m in (good, ~good)]
            views = len(stages["render"].cameras)
            rows.append([name, label, *s.row(), f"{100 * cov['covered']:.1f}%", f"{100 * cov['no_guidance']:.1f}%",
                         f"{100 * cov.get('enclosed', 0.0):.1f}%",
                         f"{100 * cov.get('covered_visible', cov['covered']):.1f}%",
                         *split, str(views), f"{dt:.1f}"])
            print(" | ".join(rows[-1]), file=sys.stderr, flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=1024)
    ap.add_argument("--meshes", nargs="*", default=None,
                    help="default: spot horse suzanne (with --coverage also bob blub)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--coverage", action="store_true",
                    help="the coverage table of issue 17 (planned views, line refinement, covered/uncovered error)")
    ap.add_argument("--baselines-only", action="store_true",
                    help="only the geometry-only rows (curvature, smooth): no rendering")
    args = ap.parse_args(argv)
    if args.meshes is None:
        args.meshes = ["spot", "horse", "suzanne"] + (["bob", "blub"] if args.coverage else [])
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
        if args.coverage:
            rows += coverage_rows(name, mesh, ref, ref_path, opts0, args.seed)
            continue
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
    if args.coverage:
        head = ["mesh", "variant", "mean deg", "median", "p90", ">15 deg", "covered (w>=0.25)", "no guidance",
                "enclosed", "covered of the visible",
                "mean covered", "mean rest", "views", "time s"]
    widths = [max(len(str(r[i])) for r in rows + [head]) for i in range(len(head))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths))  # noqa: E731
    print(line(head))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print(line(r))


if __name__ == "__main__":
    main()
