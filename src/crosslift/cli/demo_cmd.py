"""``crosslift demo [-o OUT]``: the whole job offline on two bundled examples.

1. Spot (an isotropic triangulation) with wireframe guidance drawn from its artist quad layout;
2. a barber pole (a tube with a spiral stripe texture) with the texture prior: quads that follow
   a pattern with no geometric trace (the paper's texture-aligned application).
"""

from __future__ import annotations

import os
import time

from crosslift.cli.options import add_options
from crosslift.pipeline.options import ViewOptions


def add_parser(sub):
    p = sub.add_parser("demo", help="run the whole job on the bundled examples")
    p.add_argument("-o", "--out", default=os.path.join("out", "demo"), help="output folder (default out/demo)")
    add_options(p, ViewOptions, only=("resolution",), defaults={"resolution": 512},
                helps={"resolution": "render resolution (default 512 for speed)"})
    p.add_argument("--quiet", action="store_true")
    return p


def run(args) -> int:
    from crosslift.cli import build_parser
    from crosslift.cli.run_cmd import run_job, summary_lines
    from crosslift.examples import barber_pole, spot_paths, write_textured_obj
    from crosslift.progress import Progress

    progress = Progress(quiet=args.quiet)
    t0 = time.perf_counter()
    parser = build_parser()
    spot, reference = spot_paths()
    jobs = [("spot", ["run", spot, "-o", os.path.join(args.out, "spot"), "--prior", "wireframe",
                      "--reference", reference, "--resolution", str(args.resolution)])]
    pole_dir = os.path.join(args.out, "barber_pole")
    # the input (mesh, material, texture) in a folder of its own: the run owns pole_dir
    # (io.outdir) and would not take files it did not write
    in_dir = os.path.join(args.out, "inputs")
    os.makedirs(in_dir, exist_ok=True)
    pole = write_textured_obj(os.path.join(in_dir, "barber_pole.obj"), *barber_pole())
    jobs.append(("barber_pole", ["run", pole, "-o", pole_dir, "--prior", "texture", "--up", "z",
                                 "--resolution", str(args.resolution)]))
    reports = []
    failed = 0
    for name, argv in jobs:
        progress.message(f"demo: {name}")
        a = parser.parse_args(argv)
        a.quiet = args.quiet
        res = run_job(a, progress)
        reports.append(res.paths["report"])
        for ok, text in summary_lines(res):
            if not text.startswith("report:"):
                print(f"{name}: {text}")
            failed += not ok
    print(f"demo finished in {time.perf_counter() - t0:.1f} s")
    for r in reports:
        print(f"report: {r}")
    return 4 if failed else 0
