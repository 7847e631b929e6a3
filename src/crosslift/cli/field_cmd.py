"""``crosslift field MESH -o OUT --prior NAME``: the cross field of a mesh."""

from __future__ import annotations

import time

from crosslift.cli.common import coverage_lines, job_kwargs, output_folder, used_config
from crosslift.cli.options import add_field_options, add_symmetry_options, from_args
from crosslift.pipeline.options import QuadOptions


def add_parser(sub):
    p = sub.add_parser("field", help="compute a cross field and write OUT/field.npz with pictures")
    p.add_argument("mesh", help="input triangle mesh")
    p.add_argument("-o", "--out", required=True, help="output folder")
    add_field_options(p)
    add_symmetry_options(p)
    return p


def run(args) -> int:
    from crosslift.pipeline import run as run_pipeline
    from crosslift.progress import Progress

    progress = Progress(quiet=args.quiet, json_lines=args.json)
    t0 = time.perf_counter()
    kwargs = job_kwargs(args)
    sym = from_args(QuadOptions, args).validate()
    with output_folder(args, "field"):
        res = run_pipeline(args.mesh, out_dir=args.out, progress=progress, quad=False, report=False,
                           config=used_config(args), quad_options=sym, **kwargs)
    d = res.field.diagnostics["singularities"]
    paths = res.paths
    nz = res.field.diagnostics.get("near_zero_faces", 0)
    if nz:
        import sys

        print(f"warning: {nz} faces had a vanishing solved cross (conflicting constraints); they were "
              "filled from their neighbours (see diagnostics.json)", file=sys.stderr)
    if args.json:
        import json

        print(json.dumps({"field": paths["field"], "singularities": d, "seconds": time.perf_counter() - t0,
                          "coverage": res.field.diagnostics.get("coverage_report")}))
    else:
        print(f"field: {paths['field']} ({res.mesh.n_faces} faces, {d['positive']} + / {d['negative']} - "
              f"singularities, index sum {d['index_sum']:g})")
        if "picture" in paths:
            print(f"picture: {paths['picture']}")
        if "symmetry" in res.field.diagnostics:
            sym = res.field.diagnostics["symmetry"]
            print(f"mirror plane: {sym['label']} (the input's mirror error {100 * sym['error']:.2g} % of the "
                  "diagonal); the field is merged with its mirror image")
        for line in coverage_lines(res):
            print(line)
    return 0
