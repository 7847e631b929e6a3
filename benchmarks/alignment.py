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
    .venv/bin/python benchmarks/alignment.py --diagnose [--meshes ...] [--pictures DIR]

With ``--diagnose`` (issue 31) it runs the default path of the ideal guidance (planned views, line
refinement) on every case, the dense ones too (``bob-dense``, ``horse-dense``: the artist layout
with every quad split in four, so the drawn lines are twice as dense), and splits each face's
error by cause (``crosslift.evaluate.diagnosis``: weakly seen, near a silhouette, lines denser
than the filters resolve, near a layout singularity, thin part; each face its first cause in
that order): the share of the area and of the mean error each carries, the solve's own floor (the
multi-view solve given the reference itself on every face), the layout's quad skew there
(``layout_floor``: half the corners' deviation from square), and pictures of the error and the
causes on the mesh in ``--pictures``.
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

DENSE = {"bob-dense": "bob", "blub-dense": "blub", "horse-dense": "horse"}


def split_quads(Vq, polys):
    """Every quad of a layout split in four through its edge midpoints and centre (the same edge
    flow, lines twice as dense); other polygons are kept. Returns (V, quads list)."""
    import numpy as np

    Vq = np.asarray(Vq, dtype=np.float64)
    V = [Vq]
    mid: dict = {}
    out = []
    n = len(Vq)
    extra = []

    def midpoint(a, b):
        nonlocal n
        key = (min(a, b), max(a, b))
        if key not in mid:
            mid[key] = n
            extra.append(0.5 * (Vq[a] + Vq[b]))
            n += 1
        return mid[key]

    for p in polys:
        p = list(p)
        if len(p) != 4:
            out.append(p)
            continue
        m = [midpoint(p[k], p[(k + 1) % 4]) for k in range(4)]
        c = n
        extra.append(Vq[p].mean(axis=0))
        n += 1
        for k in range(4):
            out.append([p[k], m[k], c, m[k - 1]])
    V.append(np.asarray(extra).reshape(-1, 3))
    return np.concatenate(V), out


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
    for dense, base in DENSE.items():  # the same layouts, every quad split in four
        if dense in names:
            (_, mesh_path, ref_path, up), = cases([base])
            out.append((dense, mesh_path, ("split", ref_path), up))
    return out


def load_case(mesh_path, ref_path, tmp=None):
    """(mesh, reference vertices, reference polygons, reference file): a split layout
    (``("split", path)``) is written to ``tmp`` for the wireframe prior to read."""
    split = isinstance(ref_path, tuple)
    Vq, polys = read_polygon_mesh(ref_path[1] if split else ref_path)
    if mesh_path is None:  # the triangulated reference itself
        tris, _ = triangulate_polygons(polys)
        mesh = from_arrays(Vq, tris)
    else:
        mesh = load_mesh(mesh_path)
    if split:
        from crosslift.io.polymesh import write_polygon_obj

        Vq, polys = split_quads(Vq, polys)
        ref_path = os.path.join(tmp or tempfile.mkdtemp(), "split_reference.obj")
        write_polygon_obj(ref_path, Vq, polys)
    return mesh, Vq, polys, ref_path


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


CAUSE_COLORS = {"weak": (120, 120, 120), "silhouette": (230, 160, 40), "dense": (200, 50, 50),
                "singular": (60, 110, 220), "thin": (150, 70, 190), "other": (235, 235, 235)}


def diagnose_case(name, mesh, Vq, polys, ref_path, opts0, seed, fopts=None, popts=None, pictures=None,
                  label="ideal, planned views (default)"):
    """Rows of the --diagnose tables for one mesh: the summary row and the cause rows."""
    import numpy as np

    from crosslift.evaluate import diagnosis as dg
    from crosslift.evaluate.alignment import layout_floor, nearest_polygon
    from crosslift.field.directions import contour_mask
    from crosslift.field.line_spacing import resolved_spacing
    from crosslift.views.raycast import Raycaster

    fopts = dict(extra_views="auto", **(fopts or {}))
    opts = FieldOptions(**opts0, **fopts)
    stages: dict = {}
    poly = nearest_polygon(mesh.V, mesh.F, Vq, polys)
    ref = reference_power_field(mesh.V, mesh.F, Vq, polys, poly=poly)
    floor = layout_floor(mesh.V, mesh.F, Vq, polys, poly=poly)
    # the solve's own floor: the multi-view solve given the reference itself on every face
    # (weight 1, the highest a multi-view constraint gets), so perfect per-view fields
    from crosslift.field.power_field import PowerFieldSolver

    lc = opts0.get("lambda_c_multi") or 1.0
    fit = PowerFieldSolver(mesh.V, mesh.F, 4).solve(np.arange(mesh.n_faces), ref, np.ones(mesh.n_faces),
                                                   lambda_s=1.0, lambda_c=lc).field
    fit_err = alignment_errors(fit, ref)
    with tempfile.TemporaryDirectory() as tmp:
        prior = get_prior("wireframe", reference=ref_path, seed=seed, **(popts or {}))
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fr = compute_field(mesh, prior, opts, tmp, stages=stages)
        dt = time.perf_counter() - t0
    err = alignment_errors(fr.power, ref)
    summ = summarize_alignment(mesh.V, mesh.F, err)
    # on long, thin quads (aspect > 2.5): the error against their long sides instead of the
    # reference cross (the bisector of the two sides, which a sheared quad's long side misses)
    e_long, thin_area = long_side_error(mesh, Vq, polys, poly, fr.power, err)
    render = stages["render"]
    vfs = fr.view_fields
    m = mesh.n_faces
    best_w, best_k = dg.best_view(mesh.V, mesh.F, [vf.camera_position for vf in vfs],
                                  np.array([vf.defined for vf in vfs]).reshape(len(vfs), m))
    window = opts.structure_window
    dist = np.full(m, np.inf)
    spacing = np.full(m, np.nan)
    thick_px = np.full(m, np.inf)
    thickness = dg.shape_diameter(mesh.V, mesh.F, Raycaster(mesh.V, mesh.F))
    quad_of = np.array([k if len(p) == 4 else -1 for k, p in enumerate(polys)])
    quads = np.array([list(p) if len(p) == 4 else [0, 0, 0, 0] for p in polys], dtype=np.int64)
    centroids = mesh.V[mesh.F].mean(axis=1)
    for k, vf in enumerate(vfs):
        sel = np.flatnonzero(best_k == k)
        if len(sel) == 0:
            continue
        r = render.views[vf.view].raster
        cam = r.camera
        d = dg.contour_distance(contour_mask(r.mask, r.depth, cam.fx, silhouette_px=1))
        dist[sel] = dg.face_pixel_mean(r.face_id, d, m)[sel]
        spacing[sel] = dg.projected_line_spacing(cam, Vq, quads, quad_of[poly[sel]])
        _, z = cam.project(centroids[sel])
        thick_px[sel] = thickness[sel] * cam.fx / np.maximum(z, 1e-12)
    irr = dg.irregular_vertices(polys, len(Vq))
    # local layout edge length at each irregular vertex: the mean of its edges
    a = np.concatenate([np.asarray(p) for p in polys])
    b = np.concatenate([np.roll(np.asarray(p), -1) for p in polys])
    ln = np.linalg.norm(Vq[a] - Vq[b], axis=1)
    vlen = np.bincount(a, ln, len(Vq)) / np.maximum(np.bincount(a, minlength=len(Vq)), 1)
    masks = {
        "weak": best_w < opts.coverage_threshold,
        "silhouette": dist < 0.5 * window,
        "dense": spacing < resolved_spacing(window),
        "singular": dg.near_points(mesh.V, mesh.F, Vq[irr], vlen[irr]),
        "thin": thick_px < window,
    }
    label_f, rows = dg.cause_table(mesh.V, mesh.F, err, masks)
    from crosslift.core.geometry import face_areas

    area = face_areas(mesh.V, mesh.F)
    cov = fr.diagnostics["coverage_report"]
    refined = stages.get("line_spacing", {}).get("refined") or {}
    scales = refined.get("scales") or {}
    ref_txt = (f"x{max(scales.values()):.2f}" + (" (cap)" if refined.get("cap_hit") else "")) if scales else "-"
    summary = [name, label, *summ.row(), f"{np.average(fit_err, weights=area):.2f}", e_long,
               f"{np.average(floor, weights=area):.2f}", ref_txt,
               f"{100 * cov.get('covered_visible', cov['covered']):.1f}%", str(len(render.cameras)),
               f"{len(polys)}", f"{dt:.1f}"]
    cause_rows = []
    for k, row in enumerate(rows):
        sel = label_f == k
        fl = f"{np.average(floor[sel], weights=area[sel]):.2f}" if sel.any() else "-"
        ff = f"{np.average(fit_err[sel], weights=area[sel]):.2f}" if sel.any() else "-"
        cause_rows.append([name, *row.row(), ff, fl])
    if pictures:
        write_pictures(pictures, name, mesh, err, label_f, opts0.get("up", "y"))
    return summary, cause_rows, dict(errors=err, labels=label_f, floor=floor)


def long_side_error(mesh, Vq, polys, poly, power, err, aspect_min=2.5):
    """'a / b (c%)': on the faces whose layout quad is longer than ``aspect_min`` times its width,
    the mean error against the reference cross (a) and against the quad's long sides (b), and
    their share of the area (c)."""
    import numpy as np

    from crosslift.core.geometry import face_areas, tangent_basis, to_complex
    from crosslift.evaluate.alignment import _polygon_axes

    e1, e2 = _polygon_axes(np.asarray(Vq, dtype=np.float64), [list(p) for p in polys])
    l1, l2 = np.linalg.norm(e1, axis=1)[poly], np.linalg.norm(e2, axis=1)[poly]
    sel = np.maximum(l1, l2) > aspect_min * np.maximum(np.minimum(l1, l2), 1e-300)
    a = face_areas(mesh.V, mesh.F)
    if not sel.any():
        return "-", 0.0
    bx, by, _ = tangent_basis(mesh.V, mesh.F)
    long_ = np.where((l1 >= l2)[:, None], e1[poly], e2[poly])
    z = to_complex(long_, bx, by)
    z /= np.maximum(np.abs(z), 1e-300)
    e_long = alignment_errors(power, z**4)
    share = float(a[sel].sum() / a.sum())
    return (f"{np.average(err[sel], weights=a[sel]):.2f} / {np.average(e_long[sel], weights=a[sel]):.2f} "
            f"({100 * share:.1f}%)"), share


def write_pictures(folder, name, mesh, err, labels, up, size=384):
    """``NAME_error.png`` (the error on the mesh, 0 to 15 degrees) and ``NAME_causes.png`` (each
    face's cause) from three oblique views."""
    import cv2
    import numpy as np

    from crosslift.evaluate.diagnosis import CAUSE_LABELS, CAUSES
    from crosslift.views.cameras import parse_up
    from crosslift.views.raycast import Raycaster
    from crosslift.viz.pictures import colorbar, picture_cameras, shade, value_colors, view_grid

    os.makedirs(folder, exist_ok=True)
    rc = Raycaster(mesh.V, mesh.F)
    cams = picture_cameras(mesh.V, 3, size, parse_up(up))
    rasters = [rc.render(c) for c in cams]
    ec = value_colors(err, "coolwarm", 0.0, 15.0)
    grid = view_grid([shade(r, face_colors=ec) for r in rasters], [c.name for c in cams])
    grid = np.concatenate([grid, colorbar(grid.shape[0], "coolwarm", 0.0, 15.0, "error deg")], axis=1)
    cv2.imwrite(os.path.join(folder, f"{name}_error.png"), grid[..., ::-1])
    cc = np.array([CAUSE_COLORS[c] for c in CAUSES], dtype=np.uint8)[labels]
    grid = view_grid([shade(r, face_colors=cc) for r in rasters], [c.name for c in cams])
    legend = np.full((24 * len(CAUSES) + 8, grid.shape[1], 3), 255, np.uint8)
    for k, c in enumerate(CAUSES):
        y = 8 + 24 * k
        legend[y:y + 16, 8:24] = CAUSE_COLORS[c]
        cv2.putText(legend, CAUSE_LABELS[c], (32, y + 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(os.path.join(folder, f"{name}_causes.png"), np.concatenate([grid, legend], axis=0)[..., ::-1])


DIAGNOSE_VARIANTS = [
    ("ideal, planned views (default)", dict(), dict()),
]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=1024)
    ap.add_argument("--meshes", nargs="*", default=None,
                    help="default: spot horse suzanne (with --coverage also bob blub)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--coverage", action="store_true",
                    help="the coverage table of issue 17 (planned views, line refinement, covered/uncovered error)")
    ap.add_argument("--diagnose", action="store_true",
                    help="the error split by cause (issue 31), with the dense layouts; pictures with --pictures")
    ap.add_argument("--pictures", default=None, help="--diagnose: folder for the error and cause pictures")
    ap.add_argument("--degraded", action="store_true",
                    help="--diagnose: also the degraded guidance rows (dropout + jitter, one inconsistent view, "
                         "with and without RANSAC)")
    ap.add_argument("--only", default=None, help="--diagnose: only the rows whose variant contains this text")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="--diagnose: field options for every row (e.g. fine_window=0 for the path before issue 31)")
    ap.add_argument("--baselines-only", action="store_true",
                    help="only the geometry-only rows (curvature, smooth): no rendering")
    args = ap.parse_args(argv)
    if args.meshes is None:
        args.meshes = ["spot", "horse", "suzanne"] + (["bob", "blub"] if args.coverage or args.diagnose else []) + (
            ["bob-dense", "horse-dense"] if args.diagnose else [])
    from crosslift.errors import CrossLiftError

    if args.diagnose:
        return diagnose(args)
    rows = []

    for name, mesh_path, ref_path, up in cases(args.meshes):
        try:
            mesh, Vq, polys, ref_path = load_case(mesh_path, ref_path)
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
    print_table(head_for(args), rows)


def head_for(args):
    head = ["mesh", "variant", "mean deg", "median", "p90", ">15 deg", "time s"]
    if args.coverage:
        head = ["mesh", "variant", "mean deg", "median", "p90", ">15 deg", "covered (w>=0.25)", "no guidance",
                "enclosed", "covered of the visible",
                "mean covered", "mean rest", "views", "time s"]
    return head


def print_table(head, rows):
    widths = [max(len(str(r[i])) for r in rows + [head]) for i in range(len(head))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths))  # noqa: E731
    print(line(head))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print(line(r))


DEGRADED = [
    ("ideal + RANSAC", dict(), dict(ransac=True)),
    ("degraded (30% dropout, 2 px jitter)", dict(dropout=0.3, jitter=2.0), dict()),
    ("degraded + RANSAC", dict(dropout=0.3, jitter=2.0), dict(ransac=True)),
    # the inconsistent view is named: a count picks one at random among the views, which the
    # planned views and close-ups change
    ("front view inconsistent", dict(inconsistent_views="front"), dict()),
    ("front view inconsistent + RANSAC", dict(inconsistent_views="front"), dict(ransac=True)),
    ("degraded + front inconsistent", dict(dropout=0.3, jitter=2.0, inconsistent_views="front"), dict()),
    ("degraded + front inconsistent + RANSAC", dict(dropout=0.3, jitter=2.0, inconsistent_views="front"),
     dict(ransac=True)),
]


def diagnose(args):
    """--diagnose: the summary table, then the cause table of every case."""
    import ast

    from crosslift.errors import CrossLiftError

    summary, causes = [], []
    overrides = {}
    for kv in args.set:
        key, _, value = kv.partition("=")
        try:
            overrides[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            overrides[key] = value
    with tempfile.TemporaryDirectory() as tmp:
        for name, mesh_path, ref_path, up in cases(args.meshes):
            try:
                mesh, Vq, polys, ref_file = load_case(mesh_path, ref_path, tmp)
            except CrossLiftError as exc:
                summary.append([name, f"skipped: {exc}"[:100]] + ["-"] * 9)
                continue
            opts0 = dict(resolution=args.resolution, up=up, seed=args.seed)
            variants = DIAGNOSE_VARIANTS + (DEGRADED if args.degraded else [])
            if args.only:
                variants = [v for v in variants if args.only in v[0]]
            for k, (label, popts, fopts) in enumerate(variants):
                fopts = {**fopts, **overrides}
                s, c, _ = diagnose_case(name, mesh, Vq, polys, ref_file, opts0, args.seed, fopts, popts,
                                        args.pictures if k == 0 else None, label)
                summary.append(s)
                print(" | ".join(s), file=sys.stderr, flush=True)
                if k == 0:
                    causes += c
                    for r in c:
                        print("   " + " | ".join(r), file=sys.stderr, flush=True)
    print_table(["mesh", "variant", "mean deg", "median", "p90", ">15 deg", "solve floor",
                 "thin quads: vs bisector / long sides (area)", "quad skew", "refined",
                 "covered of visible", "views", "layout faces", "time s"], summary)
    print()
    print_table(["mesh", "cause (first that holds)", "area", "share of error", "mean deg", "deg of the mean",
                 "area where it holds", "solve floor", "quad skew"], causes)


if __name__ == "__main__":
    main()
