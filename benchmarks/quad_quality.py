"""Quad quality of CrossLift against QuadriFlow and Instant Meshes (issue 5 acceptance).

For every shared mesh (``../shared/meshes``, teapot left out: it is the bad-input case) this runs

* **CrossLift**: the ``geometry`` prior's cross field (``--prior``; :func:`crosslift.pipeline.geometric`
  with the default :class:`crosslift.pipeline.FieldOptions`: principal curvature directions where
  the curvature is anisotropic at the quad scale, the smoothest field elsewhere; ``curvature`` is
  the paper's baseline), :func:`crosslift.parameterization.parameterize`
  and :func:`crosslift.quad_extraction.extract_quads` (rows say "not available" while those
  modules are missing);
* **QuadriFlow** (Huang et al. 2018, package ``pyQuadriFlow``) and **Instant Meshes** (Jakob et
  al. 2015, package ``pynanoinstantmeshes``) at a matched face count: CrossLift's quad count, or
  ``--target`` (default: the count the paper's scale 16 gives, ``A / h^2``) where CrossLift has
  no result. Instant Meshes makes its pure-quad output by subdividing a quad-dominant mesh once,
  so it is asked for a quarter of the target;
* **artist**: the artist quad layout where the mesh comes as quads (horse_quad, suzanne, spot's
  spot_quadrangulated), for reference. Quad input files are split into triangles (each quad
  into two) to get the triangle input of the methods.

Every method runs in its own process (``spawn``) with ``--timeout`` seconds, so a crash, a hang
or an exception of one peer is reported in its row and the benchmark goes on. Times are measured
inside that process (the ``pyQuadriFlow`` time includes its Python-side conversion of the arrays
to ctypes; the CrossLift time includes the field solve).

The measures are those of :mod:`crosslift.evaluate.quality`: per-face minimum corner scaled
Jacobian, irregular vertices (interior valence != 4, boundary valence != 3; in % and as a count,
``irr``), how even the quad areas are (``area CV``, the coefficient of variation of the face areas,
and ``p99:p1``, their 99th over their 1st percentile), manifoldness and the max distance of the
quad vertices to the input surface over its bounding-box diagonal.

Usage::

    .venv/bin/python benchmarks/quad_quality.py                      # all meshes
    .venv/bin/python benchmarks/quad_quality.py --meshes bunny cow fandisk --timeout 120
    .venv/bin/python benchmarks/quad_quality.py --methods quadriflow instant-meshes --out q.csv
    .venv/bin/python benchmarks/quad_quality.py --methods crosslift --no-curl-reduction   # ablations
    .venv/bin/python benchmarks/quad_quality.py --methods crosslift --no-relax
    .venv/bin/python benchmarks/quad_quality.py --methods crosslift --no-square
    .venv/bin/python benchmarks/quad_quality.py --methods crosslift --no-reference --prior smooth \
        --target 1000 --crosslift-target                                       # coarse stress case
    .venv/bin/python benchmarks/quad_quality.py --methods crosslift --meshes cow spot bunny --quads 1000 1500 \
        --no-reference                                  # the count asked for: 'count err%' column
    .venv/bin/python benchmarks/quad_quality.py --meshes cheburashka --subdivide-to 50000 \
        --methods crosslift quadriflow --no-reference                          # the 50k speed case
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing as mp
import os
import sys
import time
import traceback

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_MESH_DIR = os.path.normpath(os.path.join(HERE, "..", "..", "shared", "meshes"))
METHODS = ("crosslift", "crosslift-wireframe", "quadriflow", "instant-meshes")
SKIP = {"teapot"}
# artist quad layouts: mesh name -> file (relative to the mesh folder)
REFERENCE = {"horse_quad": "horse_quad.obj", "suzanne": "suzanne.obj", "spot": "spot/spot_quadrangulated.obj",
             "bob": "artist/bob_quads.obj", "blub": "artist/blub_quads.obj"}

# pass criteria of the summary rows
PASS = {
    "pure quad manifold": lambda r: bool(r["pure_quad"] and r["manifold"] and not r.get("holes")),
    "all SJ>0": lambda r: r["sj_min"] > 0,
    "mean SJ>=0.97": lambda r: r["sj_mean"] >= 0.97,
    "IV<=2%": lambda r: r["iv_pct"] <= 2.0,
    "max dist<1%": lambda r: r["dist_max"] < 0.01,
}


# --------------------------------------------------------------------------------- mesh list


def find_meshes(mesh_dir: str) -> dict[str, str]:
    """Mesh name (file stem; 'spot' for spot/spot_triangulated.obj) -> path."""
    out = {}
    for name in sorted(os.listdir(mesh_dir)):
        stem, ext = os.path.splitext(name)
        if ext.lower() in (".obj", ".off", ".ply", ".stl") and stem not in SKIP:
            out[stem] = os.path.join(mesh_dir, name)
    spot = os.path.join(mesh_dir, "spot", "spot_triangulated.obj")
    if os.path.exists(spot):
        out["spot"] = spot
    # the triangle remeshes of the artist layouts (artist/NAME_remeshed.obj, beside NAME_quads.obj)
    artist = os.path.join(mesh_dir, "artist")
    for name in sorted(os.listdir(artist)) if os.path.isdir(artist) else []:
        if name.endswith("_remeshed.obj"):
            out[name[: -len("_remeshed.obj")]] = os.path.join(artist, name)
    return out


# ------------------------------------------------------------------------------- the methods
# Each runs in a child process and returns a dict with Vq, faces, time and notes.


def _quiet():
    """Silence the C-level stdout/stderr of the peers (Instant Meshes logs every stage)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)


def field_option(text):
    """``NAME=VALUE`` of --field-option: the value as a number where it reads as one."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    for kind in (int, float):
        try:
            return name, kind(value)
        except ValueError:
            pass
    return name, value


def run_crosslift(V, F, target, timeout, scale, field=None, curl_reduction=True, relax=True, prior="geometry",
                  adaptive=0.0, count_reruns=None, geometry_strength=None, smoothness="intrinsic", square=True,
                  geometry_region_cost=None, field_options=None, size_uniformity=None):
    from crosslift.mesh.types import Mesh
    from crosslift.pipeline import FieldOptions, geometric_field

    try:
        from crosslift.quad.count import map_and_quads
    except ImportError as exc:
        return dict(status="not available", note=f"{exc}")
    t0 = time.perf_counter()
    if field is None:
        # the field `crosslift field --prior geometry` (or curvature, smooth) computes, with its
        # default options
        kw = dict(smoothness=smoothness)
        if geometry_strength is not None:
            kw["geometry_strength"] = geometry_strength
        if geometry_region_cost is not None:
            kw["geometry_region_cost"] = geometry_region_cost
        kw.update(field_options or {})
        if target is not None:
            # as `crosslift run --quads N` does (crosslift.pipeline.job.field_for_count)
            kw.setdefault("geometry_region_quads", int(target))
        opts = FieldOptions(**kw)
        fr = geometric_field(Mesh(V=V, F=F), prior, opts)
        power = fr.power
        s = fr.diagnostics["singularities"]
        # singularities of the solved field, after the field-stage dipole cancellation
        sing = [fr.diagnostics.get("dipoles", {}).get("singularities_before", s["positive"] + s["negative"]),
                s["positive"] + s["negative"]]
    else:
        power = field()
        sing = []
    t1 = time.perf_counter()
    from crosslift.quad.count import COUNT_RERUNS, quads_for_count
    from crosslift.quad.density import quad_density
    from crosslift.quad.size import target_edge_length

    kw = dict(time_limit=timeout, curl_reduction=curl_reduction)
    if size_uniformity is not None:
        kw["size_uniformity"] = size_uniformity
    if adaptive:
        kw["density"] = quad_density(V, F, target_edge_length(V, F, scale, target), adaptive)
    ex = {} if relax else dict(relax_iterations=0)
    if not square:
        ex["square_sweeps"] = 0
    if target is not None:
        # the count asked for, calibrated as `crosslift run --quads` does (the times include the reruns)
        param, res, _ = quads_for_count(V, F, power, int(target), reruns=COUNT_RERUNS if count_reruns is None
                                        else count_reruns, extract_options=ex, **kw)
        t2 = t3 = time.perf_counter()
    else:
        # as `crosslift run` does: broken quads of even sizes made again with less even ones
        param, res = map_and_quads(V, F, power, extract_options=ex, scale=scale, **kw)
        t2 = t3 = time.perf_counter()
    Vq = getattr(res, "Vq", None)
    if Vq is None:
        Vq = res.V
    faces = getattr(res, "Q", None)
    if faces is None:
        faces = res.faces
    flipped = int(np.sum(getattr(param, "flipped", np.zeros(0, bool))))
    d = param.diagnostics
    # after the quad stage's own cancellation, and with the collapsed close pairs merged
    sing += [d["n_singular"], d["n_singular"] - 2 * d["cancelled_pairs"]]
    return dict(Vq=np.asarray(Vq, np.float64), faces=faces, time=t3 - t0,
                claimed=(getattr(res, "is_pure_quad", None), getattr(res, "is_manifold", None),
                         bool(getattr(res, "has_holes", False))),
                singularities=sing,
                note=f"field {t1 - t0:.1f}s param {t2 - t1:.1f}s extract {t3 - t2:.1f}s flipped-tris {flipped} "
                     + (f"maps {len(d['count']['tries'])} " if "count" in d else "") +
                     f"singularities {'->'.join(str(x) for x in sing)}")


def run_quadriflow(V, F, target, timeout, scale):
    _quiet()
    from pyQuadriFlow.pyQuadriFlow import pyquadriflow

    t0 = time.perf_counter()
    r = pyquadriflow(int(target), 0, V.tolist(), F.tolist(), False, False, False, False, False)
    t1 = time.perf_counter()
    return dict(Vq=np.asarray(r["vertices"], np.float64), faces=np.asarray(r["faces"], np.int64), time=t1 - t0)


def run_instant_meshes(V, F, target, timeout, scale):
    _quiet()
    import pynanoinstantmeshes as pim

    t0 = time.perf_counter()
    # pure-quad output = one subdivision of a quad-dominant mesh: ask for a quarter of the faces
    Vq, Q = pim.remesh(V.astype(np.float32), F.astype(np.uint32), -1, 4, 4,
                       face_count=max(int(round(target / 4)), 1), deterministic=True)
    t1 = time.perf_counter()
    return dict(Vq=np.asarray(Vq, np.float64), faces=_drop_repeats(np.asarray(Q, np.int64)), time=t1 - t0)


def _drop_repeats(Q):
    """Quads stored as (k, 4) with a repeated index are triangles; return polygons then."""
    rep = (Q == np.roll(Q, -1, axis=1)).any(1)
    if not rep.any():
        return Q
    return [np.array([q[i] for i in range(4) if q[i] != q[(i + 1) % 4]]) for q in Q]


class _WireframeField:
    """The wireframe-prior field of CrossLift from the mesh's artist layout (picklable)."""

    def __init__(self, V, F, reference, resolution=512):
        self.V, self.F, self.reference, self.resolution = V, F, reference, resolution

    def __call__(self):
        from crosslift.mesh.load import from_arrays
        from crosslift.pipeline import FieldOptions, compute_field
        from crosslift.priors import get_prior

        mesh = from_arrays(self.V, self.F, repair=False)
        prior = get_prior("wireframe", reference=self.reference)
        return compute_field(mesh, prior, FieldOptions(resolution=self.resolution)).power


def run_crosslift_wireframe(V, F, target, timeout, scale, reference=None, prior=None, **kw):
    if reference is None:
        return dict(status="no reference", note="no artist layout for this mesh")
    return run_crosslift(V, F, target, timeout, scale, field=_WireframeField(V, F, reference), **kw)


RUNNERS = {"crosslift": run_crosslift, "crosslift-wireframe": run_crosslift_wireframe,
           "quadriflow": run_quadriflow, "instant-meshes": run_instant_meshes}


def _child(conn, method, V, F, target, timeout, scale, extra=None):
    try:
        out = RUNNERS[method](V, F, target, timeout, scale, **(extra or {}))
    except BaseException as exc:  # noqa: BLE001 - reported in the row, never fatal
        out = dict(status="failed", note=f"{type(exc).__name__}: {exc}".splitlines()[0][:160],
                   trace=traceback.format_exc())
    conn.send(out)
    conn.close()


def run_method(method, V, F, target, timeout, scale, extra=None):
    """Run one method in a spawned process with a wall-clock limit; never raises."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_child, args=(child, method, V, F, target, timeout, scale, extra), daemon=True)
    p.start()
    child.close()
    # the child's own time limit plus start-up (imports) and result transfer
    limit = timeout + 30.0
    out = None
    if parent.poll(limit):
        try:
            out = parent.recv()
        except EOFError:
            out = None
    p.join(5)
    if p.is_alive():
        p.kill()
        p.join()
        if out is None:
            return dict(status="timeout", note=f"no result within {timeout:.0f} s")
    if out is None:
        return dict(status="crashed", note=f"process ended with exit code {p.exitcode}")
    return out


# ------------------------------------------------------------------------------- the table


def measure(out, V, F, pictures=None):
    """Metrics row of a method result (status 'ok'), or the failure row; with ``pictures`` (a
    PNG path) also its SJ heat map."""
    from crosslift.evaluate.quality import quad_metrics

    row = dict(status=out.get("status", "ok"), note=out.get("note", ""), time=out.get("time"))
    if out.get("singularities"):
        row["singularities"] = "->".join(str(x) for x in out["singularities"])
    if row["status"] != "ok":
        return row
    try:
        m = quad_metrics(out["Vq"], out["faces"], V, F)
    except Exception as exc:  # noqa: BLE001 - an empty or broken output is a result too
        row.update(status="bad output", note=f"{type(exc).__name__}: {exc}"[:160])
        return row
    row.update(faces=m.faces, pure_quad=m.is_pure_quad, manifold=m.is_manifold, sj_mean=m.sj_mean,
               sj_min=m.sj_min, sj_nonpos_pct=m.sj_nonpositive_pct, iv_pct=m.iv_pct,
               irregular=m.irregular, area_cv=m.area_cv, area_p99_p1=m.area_p99_p1,
               non_quad_pct=m.non_quad_pct, dist_max=m.dist_max, dist_mean=m.dist_mean,
               nonmanifold_edges=m.nonmanifold_edges, nonmanifold_vertices=m.nonmanifold_vertices,
               misoriented_edges=m.misoriented_edges)
    # a closed input must give a closed quad mesh: quad boundary vertices there are holes (on
    # open inputs CrossLift's own check below says whether its boundary is the input's)
    from crosslift.core.topology import edge_topology

    closed_input = not edge_topology(F, len(V)).boundary.any()
    n_hole = m.boundary_vertices if closed_input else 0
    row["holes"] = n_hole > 0
    if row["holes"]:
        row["note"] = (row["note"] + "; " if row["note"] else "") + f"holes ({n_hole} boundary vertices)"
    if not m.is_manifold:
        why = (f"{m.nonmanifold_edges} edges on >2 faces, {m.nonmanifold_vertices} vertices with >1 fan, "
               f"{m.misoriented_edges} misoriented edges")
        row["note"] = f"{row['note']}; {why}" if row["note"] else why
    claimed = out.get("claimed")
    if claimed is not None and (claimed[0], claimed[1]) != (m.is_pure_quad, m.is_manifold):
        # the extractor's own flags disagree with crosslift.metrics: worth a look
        row["note"] += f"; extractor says pure_quad={claimed[0]} manifold={claimed[1]}"
    if claimed is not None and len(claimed) > 2 and claimed[2]:
        # CrossLift's own hole check (what makes `crosslift quad` write *_broken.obj)
        row["holes"] = True
        row["note"] += "; extractor reports holes"
    if pictures:
        _picture(pictures, out["Vq"], out["faces"])
    return row


def _picture(path, Vq, faces):
    """The paper's SJ heat map of a result (faces coloured by min-corner SJ in [0.8, 1])."""
    from crosslift.evaluate.quality import face_scaled_jacobian
    from crosslift.io.images import save_png
    from crosslift.viz.pictures import quad_picture

    save_png(path, quad_picture(Vq, faces, face_values=face_scaled_jacobian(Vq, faces), resolution=512))


COLUMNS = [("mesh", "{}", 12), ("method", "{}", 14), ("faces", "{:.0f}", 6), ("pure quad?", "{}", 10),
           ("manifold?", "{}", 9), ("SJ mean", "{:.4f}", 7), ("SJ min", "{:.3f}", 7),
           ("% SJ<=0", "{:.2f}", 7), ("IV%", "{:.2f}", 6), ("irr", "{:.0f}", 5), ("area CV", "{:.3f}", 7),
           ("p99:p1", "{:.1f}", 6), ("non-quad%", "{:.2f}", 9),
           ("maxdist/diag", "{:.2e}", 12), ("time (s)", "{:.2f}", 8), ("asked", "{:.0f}", 6),
           ("count err%", "{:+.1f}", 10)]
KEYS = ["mesh", "method", "faces", "pure_quad", "manifold", "sj_mean", "sj_min", "sj_nonpos_pct",
        "iv_pct", "irregular", "area_cv", "area_p99_p1", "non_quad_pct", "dist_max", "time", "target", "count_err_pct"]


def _fmt(row):
    cells = []
    for (_title, fmt, width), key in zip(COLUMNS, KEYS):
        v = row.get(key)
        if v is None or (isinstance(v, float) and not np.isfinite(v)):
            s = "-"
        elif isinstance(v, (bool, np.bool_)):
            s = "yes" if v else "no"
        else:
            s = fmt.format(v)
        cells.append(s.rjust(width) if key not in ("mesh", "method") else s.ljust(width))
    line = " ".join(cells)
    if row.get("status", "ok") != "ok":
        line += f"  [{row['status']}: {row.get('note', '')}]"
    elif row.get("singularities"):
        # field solve -> field-stage cancellation -> quad-stage cancellation -> close pairs merged
        line += f"  singularities {row['singularities']}"
    return line


def header():
    return " ".join(t.rjust(w) if k not in ("mesh", "method") else t.ljust(w) for (t, _, w), k in zip(COLUMNS, KEYS))


def summarize(rows, methods):
    """Per method: mean over meshes with a result, share of meshes passing each criterion (a
    failed run does not pass), and the total-time ratio to QuadriFlow on common meshes."""
    out = []
    qf = {r["mesh"]: r for r in rows if r["method"] == "quadriflow" and r["status"] == "ok"}
    for method in methods:
        rs = [r for r in rows if r["method"] == method]
        ok = [r for r in rs if r["status"] == "ok"]
        s = dict(method=method, meshes=len(rs), ok=len(ok))
        for key in ("faces", "sj_mean", "sj_min", "sj_nonpos_pct", "iv_pct", "irregular", "area_cv", "area_p99_p1",
                    "non_quad_pct", "dist_max", "time"):
            vals = [r[key] for r in ok if r.get(key) is not None]
            s[key] = float(np.mean(vals)) if vals else None
        errs = [r["count_err_pct"] for r in ok if r.get("count_err_pct") is not None]
        # the worst count error over the meshes, with its sign (the issue asks for 5 % on every mesh)
        s["count_err_pct"] = float(max(errs, key=abs)) if errs else None
        s["pass count within 5%"] = (sum(abs(r["count_err_pct"]) <= 5.0 for r in ok if r.get("count_err_pct")
                                         is not None) / len(errs)) if errs else None
        for name, test in PASS.items():
            s["pass " + name] = sum(bool(test(r)) for r in ok) / max(len(rs), 1)
        common = [r for r in ok if r["mesh"] in qf and r.get("time") is not None]
        tq = sum(qf[r["mesh"]]["time"] for r in common)
        s["time ratio to QuadriFlow"] = (sum(r["time"] for r in common) / tq) if common and tq > 0 else None
        s["pure_quad"] = s["manifold"] = None
        out.append(s)
    return out


def print_summary(summary):
    print()
    print("summary: mean over meshes with a result")
    print(header())
    for s in summary:
        print(_fmt(dict(s, mesh=f"mean ({s['ok']}/{s['meshes']})")))
    print()
    names = list(PASS)
    print("share of meshes passing".ljust(27) + " ".join(n.rjust(max(len(n), 6)) for n in names)
          + "  time ratio to QuadriFlow  count within 5% (worst |err|)")
    for s in summary:
        ratio = s["time ratio to QuadriFlow"]
        within = s.get("pass count within 5%")
        count = "-" if within is None else f"{within:.0%} ({abs(s['count_err_pct']):.1f} %)"
        print(s["method"].ljust(27) + " ".join(f"{s['pass ' + n]:.0%}".rjust(max(len(n), 6)) for n in names)
              + "  " + ("-" if ratio is None else f"{ratio:.2f}").ljust(24) + count)


def write_out(path, rows, summary):
    from crosslift.io.atomic import atomic_write

    clean = [{k: (v.item() if isinstance(v, np.generic) else v) for k, v in r.items() if k != "trace"} for r in rows]
    if path.lower().endswith(".json"):
        with atomic_write(path) as fh:
            json.dump({"rows": clean, "summary": summary}, fh, indent=1)
    else:
        keys = ["mesh", "method", "status"] + KEYS[2:] + ["singularities", "dist_mean", "nonmanifold_edges",
                                                          "nonmanifold_vertices", "misoriented_edges", "note"]
        with atomic_write(path, "w") as fh:
            w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
            w.writeheader()
            for r in clean:
                w.writerow(r)


# ------------------------------------------------------------------------------------- main


def _png(args, mesh, method):
    return None if not args.pictures else os.path.join(args.pictures, f"{mesh}_{method}_sj.png")


def run_mesh(args, name, V, F, target, refused, crosslift_target):
    """The rows of every method on one mesh; CrossLift gets ``target`` when ``crosslift_target``
    (else its scale), the peers CrossLift's count (``target`` where CrossLift has no result)."""
    rows = []
    matched = target
    for method in args.methods:
        ours = method.startswith("crosslift")
        t_arg = matched if not ours else (target if crosslift_target else None)
        extra = dict(curl_reduction=not args.no_curl_reduction, relax=not args.no_relax, square=not args.no_square,
                     prior=args.prior, adaptive=args.adaptive, count_reruns=args.count_reruns,
                     geometry_strength=args.geometry_strength, smoothness=args.smoothness,
                     geometry_region_cost=args.geometry_region_cost, size_uniformity=args.size_uniformity,
                     field_options=dict(args.field_option or [])) if ours else None
        if method == "crosslift-wireframe":
            if name not in REFERENCE:
                continue  # the wireframe field needs an artist layout
            extra["reference"] = os.path.join(args.mesh_dir, REFERENCE[name])
        if ours and refused is not None:
            out = dict(status="input refused", note=refused[:160])
        else:
            out = run_method(method, V, F, t_arg, args.timeout, args.scale, extra)
        row = dict(mesh=name, method=method, target=t_arg, **measure(out, V, F, _png(args, name, method)))
        if t_arg and row.get("faces"):
            row["count_err_pct"] = 100.0 * (row["faces"] - t_arg) / t_arg
        if method == "crosslift" and row["status"] == "ok" and row.get("faces"):
            matched = row["faces"]  # the peers get CrossLift's quad count
        rows.append(row)
        print(_fmt(row), flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", nargs="+", default=None, help="mesh names (file stems; 'spot'); default all")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per mesh and method")
    ap.add_argument("--target", type=int, default=None,
                    help="face count for the peers where CrossLift has no result (default: A / h^2 of scale 16)")
    ap.add_argument("--scale", type=float, default=16.0, help="CrossLift quad scale s")
    ap.add_argument("--crosslift-target", action="store_true",
                    help="give CrossLift the --target / default face count too, instead of its scale")
    ap.add_argument("--no-reference", action="store_true", help="leave out the artist quad layouts")
    ap.add_argument("--quads", type=int, nargs="+", default=None, metavar="N",
                    help="ask CrossLift for N quads (several: one row per count), as `crosslift run --quads N`; "
                         "the 'count err%%' column gives the error of the count got (the peers get CrossLift's count)")
    ap.add_argument("--adaptive", type=float, default=0.0, help="CrossLift's adaptive size (0 to 1, default 0)")
    ap.add_argument("--count-reruns", type=int, default=None, help="CrossLift's count calibration reruns (default 2)")
    ap.add_argument("--prior", default="geometry", choices=["geometry", "curvature", "smooth"],
                    help="geometric field of the 'crosslift' rows (default geometry, the default of "
                         "`crosslift run`; curvature: the paper's baseline)")
    ap.add_argument("--field-option", action="append", type=field_option, metavar="NAME=VALUE",
                    help="any FieldOptions value of the geometric field (repeatable; e.g. geometry_scale=2)")
    ap.add_argument("--geometry-strength", type=float, default=None, metavar="X",
                    help="the geometry prior's alignment strength (default: the library's, "
                         "`crosslift field --geometry-strength`)")
    ap.add_argument("--geometry-region-cost", type=float, default=None, metavar="QUADS",
                    help="the geometry prior's region cost (default: the library's, `crosslift field "
                         "--geometry-region-cost`; 0: every aligned region followed)")
    ap.add_argument("--smoothness", default="intrinsic", choices=["intrinsic", "extrinsic"],
                    help="smoothness energy of the smooth and geometry fields (as `crosslift run "
                         "--smoothness`; benchmarks/README.md, 'Extrinsic smoothness')")
    ap.add_argument("--no-curl-reduction", action="store_true",
                    help="CrossLift integrates the unit cross (ablation of the curl reduction)")
    ap.add_argument("--size-uniformity", type=float, default=None, metavar="U",
                    help="CrossLift's size uniformity (0 to 1; default: the library's, "
                         "`crosslift run --size-uniformity`)")
    ap.add_argument("--subdivide-to", type=int, default=None, metavar="FACES",
                    help="split every triangle in four until the mesh has at least FACES faces (speed runs)")
    ap.add_argument("--no-relax", action="store_true",
                    help="CrossLift quads as extracted, without relaxation and untangling (ablation)")
    ap.add_argument("--no-square", action="store_true",
                    help="CrossLift quads without the last corner-angle step (quad.relax.square_quads; ablation)")
    ap.add_argument("--mesh-dir", default=DEFAULT_MESH_DIR)
    ap.add_argument("--out", default=None, help="write the rows and summary to a .csv or .json file")
    ap.add_argument("--pictures", default=None, metavar="DIR",
                    help="also write the SJ heat map of every result to DIR/<mesh>_<method>_sj.png")
    args = ap.parse_args(argv)

    from crosslift.io.polymesh import read_polygon_mesh
    from crosslift.mesh.load import load_mesh

    available = find_meshes(args.mesh_dir)
    names = args.meshes or list(available)
    unknown = [n for n in names if n not in available]
    if unknown:
        print(f"unknown meshes: {', '.join(unknown)}; choose from {', '.join(available)}", file=sys.stderr)
        return 2
    rows = []
    print(header(), flush=True)
    for name in names:
        refused = None
        try:
            mesh = load_mesh(available[name])
        except Exception as exc:  # noqa: BLE001
            # CrossLift refuses meshes its validator cannot repair (suzanne has an edge on 3
            # faces); the peers still get the file's triangles as they are.
            refused = str(exc)
            try:
                mesh = load_mesh(available[name], repair=False)
            except Exception as exc2:  # noqa: BLE001
                rows.append(dict(mesh=name, method="-", status="bad input", note=str(exc2)[:160]))
                print(_fmt(rows[-1]), flush=True)
                continue
        V, F = mesh.V, mesh.F
        if args.subdivide_to:
            import trimesh

            while len(F) < args.subdivide_to:
                V, F = trimesh.remesh.subdivide(V, F)
            V, F = np.asarray(V, np.float64), np.asarray(F, np.int64)
        target = args.target
        if target is None:
            try:
                from crosslift.quad.size import target_edge_length

                h = target_edge_length(V, F, scale=args.scale)
                area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
                target = max(int(round(area / h**2)), 50)
            except ImportError:
                target = 2000
        for asked in (args.quads or [None]):
            rows += run_mesh(args, name, V, F, target if asked is None else asked, refused,
                             crosslift_target=args.crosslift_target or asked is not None)
        if not args.no_reference and name in REFERENCE:
            ref = os.path.join(args.mesh_dir, REFERENCE[name])
            Vq, faces = read_polygon_mesh(ref)
            row = dict(mesh=name, method="artist", **measure(dict(Vq=Vq, faces=faces), V, F,
                                                             _png(args, name, "artist")))
            rows.append(row)
            print(_fmt(row), flush=True)
    methods = list(args.methods) + ([] if args.no_reference else ["artist"])
    methods = [m for m in methods if any(r["method"] == m for r in rows)]
    summary = summarize(rows, methods)
    print_summary(summary)
    if args.out:
        write_out(args.out, rows, summary)
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
