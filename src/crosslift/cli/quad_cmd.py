"""``crosslift quad MESH --field FIELD.npz -o QUADS.obj``: seamless parameterization of a cross
field and quad extraction (CrossLift Sec. 4.1), with an SJ heat map and a checkerboard picture."""

from __future__ import annotations

import os
import sys
import time


def add_parser(sub):
    p = sub.add_parser("quad", help="quad mesh from a cross field (seamless map + extraction)")
    p.add_argument("mesh", help="triangle mesh the field was computed on (OBJ, OFF, PLY, ...)")
    p.add_argument("--field", required=True, help="field.npz written by 'crosslift field'")
    p.add_argument("-o", "--output", required=True, help="quad mesh to write (OBJ)")
    from crosslift.cli.run_cmd import add_quad_options

    add_quad_options(p, stop_option=False)
    p.add_argument("--no-pictures", action="store_true", help="do not write the PNG pictures")
    p.add_argument("--quiet", action="store_true", help="no stage lines on stderr")
    return p


def _stage(quiet):
    def emit(text):
        if not quiet:
            print(f"[crosslift] {text}", file=sys.stderr, flush=True)
    return emit


def run(args) -> int:
    import numpy as np

    from crosslift.cli.run_cmd import quad_options
    from crosslift.errors import InputError
    from crosslift.io.fieldfiles import load_field
    from crosslift.mesh.load import load_mesh
    from crosslift.quad.extract import extract_quads
    from crosslift.quad.seamless import parameterize

    emit = _stage(args.quiet)
    kw = quad_options(args)
    if not args.output.lower().endswith(".obj"):
        raise InputError(f"the quad mesh is written as OBJ; give an output name ending in .obj, got {args.output}")
    t0 = time.perf_counter()
    mesh = load_mesh(args.mesh)
    fd = load_field(args.field)
    if len(fd.F) != len(mesh.F) or len(fd.V) != len(mesh.V):
        raise InputError(
            f"the field has {len(fd.F)} faces / {len(fd.V)} vertices but {args.mesh} has {len(mesh.F)} / "
            f"{len(mesh.V)} after validation; compute the field on this mesh with 'crosslift field'"
        )
    if int(fd.n) != 4:
        raise InputError(f"quad meshing needs a cross field (4-RoSy); {args.field} holds a {fd.n}-RoSy field")
    # the field stores the exact (validated) mesh it lives on; use it so that faces match
    V, F = np.asarray(fd.V, np.float64), np.asarray(fd.F, np.int64)
    emit(f"parameterization of {len(F)} faces ...")
    param = parameterize(V, F, fd.power, progress=emit, **kw)
    emit("quad extraction ...")
    t1 = time.perf_counter()
    q = extract_quads(param)
    emit(f"quad extraction: {time.perf_counter() - t1:.2f} s ({len(q.Q)} quads)")
    elapsed = time.perf_counter() - t0

    from crosslift.outputs import write_quads

    # never leave a broken mesh under the requested name as if it were fine
    _, ok = write_quads(args.output, q)
    base, _ = os.path.splitext(args.output)

    sj_line = ""
    if len(q.Q):
        from crosslift.evaluate.quality import face_scaled_jacobian

        sj = face_scaled_jacobian(q.Vq, q.Q)
        sj_line = f"scaled Jacobian  mean {sj.mean():.4f}  min {sj.min():.4f}"
    pictures = []
    if not args.no_pictures and len(q.Q):
        try:
            from crosslift.io.images import save_png
            from crosslift.viz import pictures as pics
        except ImportError:
            pics = None
            emit("pictures skipped: the pictures module is not available")
        if pics is not None:
            try:
                save_png(base + "_sj.png", pics.quad_picture(q.Vq, q.Q, face_values=sj))
                pictures.append(base + "_sj.png")
                save_png(base + "_param.png", pics.checkerboard_picture(V, F, param.uv))
                pictures.append(base + "_param.png")
            except Exception as exc:  # noqa: BLE001 - a picture must not lose the quad mesh
                emit(f"pictures skipped: {type(exc).__name__}: {exc}")

    d = q.diagnostics
    print(f"mesh             {args.mesh} ({len(F)} triangles)")
    print(f"singularities    {len(param.singular_vertices)}")
    print(f"target edge      {param.h:.4g} (world units)")
    print(f"quads            {len(q.Q)} ({len(q.Vq)} vertices)")
    print(f"pure quad        {'yes' if q.is_pure_quad else 'no'}")
    print(f"manifold         {'yes' if q.is_manifold else 'no'} ({d['nonmanifold_edges']} non-manifold edges, "
          f"{d['nonmanifold_vertices']} non-manifold vertices, {d['misoriented_edges']} misoriented)")
    print(f"holes            {'yes' if q.has_holes else 'no'} ({d['hole_vertices']} quad boundary vertices inside the "
          f"input surface; {d['filled_holes']} small holes closed, {d['dropped_squares']} squares dropped, "
          f"{param.diagnostics.get('flipped', 0)} flipped triangles in the map)")
    if sj_line:
        print(sj_line)
    print(f"time             {elapsed:.2f} s")
    if ok:
        print(f"wrote            {args.output}" + "".join(f", {p}" for p in pictures))
        return 0
    why = "empty" if not q.is_pure_quad else ("not manifold" if not q.is_manifold else "not closed (holes)")
    print(f"FAILED           the quad mesh is {why}; "
          f"{'kept for inspection as ' + base + '_broken.obj' if len(q.Q) else 'nothing written'}; "
          f"{args.output} was not written"
          + (" (the file there is from an earlier run)" if os.path.exists(args.output) else ""), file=sys.stderr)
    return 4
