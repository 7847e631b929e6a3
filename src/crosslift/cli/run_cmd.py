"""``crosslift run MESH -o OUT --prior NAME``: mesh -> cross field -> quad mesh, with every file the
stages write, ``metrics.json``, ``config.toml`` and ``report.html``."""

from __future__ import annotations

import os
import sys
import time

from ..errors import CrossLiftError
from .field_cmd import add_field_options


def add_quad_options(p):
    q = p.add_argument_group("quads")
    size = q.add_mutually_exclusive_group()
    size.add_argument("--scale", type=float, default=None, help="quad scale s of the paper's gradient size (default 16)")
    size.add_argument("--quads", type=int, default=None, help="target number of quads")
    q.add_argument("--time-limit", type=float, default=600.0, help="seconds for parameterization + extraction")
    q.add_argument("--no-quads", action="store_true", help="stop after the field")
    return p


def add_parser(sub):
    p = sub.add_parser("run", help="the whole job: field, quads, metrics, pictures and report.html")
    p.add_argument("mesh", help="input triangle mesh")
    p.add_argument("-o", "--out", required=True, help="output folder")
    add_field_options(p)
    add_quad_options(p)
    return p


def used_config(args) -> dict:
    skip = {"mesh", "out", "config", "debug", "_run", "command", "quiet", "json"}
    return {k: v for k, v in vars(args).items() if k not in skip and not k.startswith("_")}


def run_job(args, progress) -> dict:
    """Run everything; returns a summary dict. Writes what each stage produced as it goes, so a
    failing later stage leaves the earlier results usable."""
    from ..config import write_toml
    from ..outputs import write_json
    from ..report import write_report
    from . import field_cmd

    out = args.out
    os.makedirs(out, exist_ok=True)
    write_toml(os.path.join(out, "config.toml"), used_config(args))
    t0 = time.perf_counter()
    summary: dict = {"out": out, "status": []}
    mesh, fr, stages, opts = field_cmd.compute(args, progress)
    if stages.get("render") is not None:
        with progress.stage("write renders"):
            from ..cameras import save_cameras
            from ..render import write_view_images

            save_cameras(os.path.join(out, "cameras.json"), stages["render"].cameras)
            write_view_images(stages["render"].views, os.path.join(out, "views"))
    paths = field_cmd.write_outputs(args, mesh, fr, stages, opts, progress)
    summary["field"] = paths["field"]
    sections = {"views": paths.get("views", []), "field": paths.get("picture"),
                "diagnostics": {k: v for k, v in fr.diagnostics.items() if k not in ("views", "timings")},
                "parameters": used_config(args)}
    error = None
    if not args.no_quads:
        try:
            qpaths, metrics = quad_job(args, mesh, fr, progress)
            sections.update(quads=qpaths.get("picture"), sj=qpaths.get("sj"), param=qpaths.get("param"),
                            metrics=metrics)
            summary.update(quads=qpaths["quads"], metrics=metrics)
            ok = metrics["pure_quad"] and metrics["manifold"]
            summary["status"].append((ok, "pure quad, manifold" if ok else
                                      "the quad mesh is not pure quad or not manifold (see metrics)"))
        except CrossLiftError as exc:
            error = exc
            summary["status"].append((False, f"quad stage failed: {exc}; the field is in {paths['field']}"))
    summary["timings"] = dict(progress.timings, total=time.perf_counter() - t0)
    sections["timings"] = summary["timings"]
    sections["status"] = summary["status"]
    sections["files"] = {k: v for k, v in {**paths, **summary}.items() if isinstance(v, str)}
    summary["report"] = write_report(os.path.join(out, "report.html"), f"CrossLift: {os.path.basename(args.mesh)}",
                                     sections)
    if error is not None:
        raise error
    return summary


def quad_job(args, mesh, fr, progress):
    """Parameterize, extract, measure and draw the quads; returns (paths, metrics dict)."""
    from ..metrics import quad_metrics, write_polygon_obj
    from ..outputs import save_image, write_json
    from ..parameterization import parameterize
    from ..pictures import checkerboard_picture, quad_picture
    from ..quad_extraction import extract_quads

    out = args.out
    kw = {"time_limit": args.time_limit}
    if args.scale is not None:
        kw["scale"] = args.scale
    if args.quads is not None:
        kw["target_quads"] = args.quads
    with progress.stage("parameterization") as st:
        param = parameterize(mesh.V, mesh.F, fr.power, **kw)
    with progress.stage("quad extraction") as st:
        q = extract_quads(param)
        st["info"] = f"{len(q.Q)} faces"
    with progress.stage("metrics"):
        met = quad_metrics(q.Vq, q.Q, mesh.V, mesh.F)
    metrics = met.to_dict()
    paths = {"quads": os.path.join(out, "quads.obj"), "metrics": os.path.join(out, "metrics.json")}
    write_polygon_obj(paths["quads"], q.Vq, q.Q)
    write_json(paths["metrics"], metrics)
    with progress.stage("quad pictures"):
        paths["picture"] = os.path.join(out, "quads.png")
        save_image(paths["picture"], quad_picture(q.Vq, q.Q))
        paths["sj"] = os.path.join(out, "quads_sj.png")
        from ..metrics import face_scaled_jacobian

        save_image(paths["sj"], quad_picture(q.Vq, q.Q, face_values=face_scaled_jacobian(q.Vq, q.Q)))
        uv = getattr(param, "uv", None)
        if uv is not None:
            paths["param"] = os.path.join(out, "quads_param.png")
            save_image(paths["param"], checkerboard_picture(param_mesh(param, mesh)[0], param_mesh(param, mesh)[1], uv))
    return paths, metrics


def param_mesh(param, mesh):
    """(V, F) on which ``param.uv`` (per corner) lives: the input mesh unless the parameterization
    says otherwise."""
    return getattr(param, "V", mesh.V), getattr(param, "F", mesh.F)


def run(args) -> int:
    from ..progress import Progress

    progress = Progress(quiet=args.quiet, json_lines=args.json)
    summary = run_job(args, progress)
    if args.json:
        import json

        print(json.dumps({k: v for k, v in summary.items() if k != "status"}, default=str))
    else:
        for ok, text in summary["status"]:
            print(("" if ok else "warning: ") + text, file=sys.stdout if ok else sys.stderr)
        if "metrics" in summary:
            m = summary["metrics"]
            print(f"quads: {summary['quads']} ({m['faces']} faces, SJ mean {m['sj_mean']:.4f}, "
                  f"irregular {m['iv_pct']:.2f} %)")
        print(f"report: {summary['report']}")
    bad = any(not ok for ok, _ in summary["status"])
    return 4 if bad else 0
