"""``crosslift studio MESH [-o OUT]``: draw the edge flow over the views in a browser, see the quads.

Starts a local web app (127.0.0.1 only, guarded by a random token) and opens it in the default
browser. The first line on stdout is exactly ``studio: http://127.0.0.1:PORT/?token=...``; Ctrl-C
stops it. The strokes are kept as vectors in ``OUT/strokes.json`` and rasterized into
``OUT/views/VIEW_guidance.png``, the folder ``--prior images --images OUT/views`` reads, so
``crosslift field MESH --prior images --images OUT/views`` (with the same view options)
reproduces the studio's field. ``--prior NAME`` (with its options) starts every view from that
prior's guidance.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shlex
import signal
import sys
import threading

from crosslift import signals
from crosslift.cli.common import job_kwargs, prior_options, used_config
from crosslift.cli.options import add_field_options, add_quad_options, field_options, quad_options
from crosslift.errors import InputError
from crosslift.priors.base import GEOMETRIC

# the geometric priors are offered as hatching, the image priors as their images
PRIORS = ("geometry", "curvature", "smooth", "wireframe", "texture", "images", "flux", "sd", "gemini", "openai")
PACKAGES = {"flux": ("diffusers", "diffusion"), "sd": ("diffusers", "diffusion"),
            "gemini": ("google.genai", "gemini"), "openai": ("openai", "openai")}
CHECKING = "checking whether it can run here (an API key, the weights) …"
VIEW_FLAGS = ("views", "extra_views", "coverage_threshold", "weak_area", "view_budget", "resolution", "up",
              "silhouette_px", "interpolation", "ransac", "ransac_iterations", "ransac_threshold", "lambda_s",
              "lambda_c", "lambda_c_multi", "sharp_edges", "seed")


def add_parser(sub):
    p = sub.add_parser("studio", help="draw guidance strokes over the views in a browser, solve, see the quads",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("mesh", help="input triangle mesh")
    p.add_argument("-o", "--out", default=None, help="output folder (default: MESHNAME_studio)")
    p.add_argument("--port", type=int, default=0, help="port on 127.0.0.1 (default 0: any free port)")
    p.add_argument("--no-browser", action="store_true", help="do not open the page in the default browser")
    add_field_options(p, helps={"prior": "start every view from this prior's guidance (optional; default: blank "
                                         "views, or the strokes kept in OUT/strokes.json): " + ", ".join(PRIORS)})
    add_quad_options(p)
    return p


def _find_spec(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def offered_priors(args, mesh) -> tuple[list, dict]:
    """``[{"name", "ready", "reason"}]`` of the page's "start from" menu and the options of each."""
    out, options = [], {}
    for name in PRIORS:
        ns = argparse.Namespace(**{**vars(args), "prior": name, "prior_option": []})
        reason = ""
        try:
            options[name] = prior_options(ns) if name not in GEOMETRIC else {}
        except InputError as exc:
            reason = str(exc)
        if not reason and name == "texture" and (mesh.uv is None or mesh.texture is None):
            reason = "the mesh has no texture (UVs and a texture image; --texture PNG)"
        if not reason and name in PACKAGES and not _find_spec(PACKAGES[name][0]):
            reason = f"pip install 'crosslift[{PACKAGES[name][1]}]'"
        if not reason and name in PACKAGES:
            # a look at the key or the weights takes seconds (the model packages' imports): done
            # after the start (check_model_priors), unavailable until then
            reason = CHECKING
        out.append({"name": name, "ready": not reason, "reason": reason})
    if args.prior and args.prior_option:  # the command line's --prior-option belongs to its --prior
        options[args.prior] = prior_options(args)
    return out, options


def check_model_priors(session, options: dict) -> None:
    """Tell the session which model priors can run here. The look runs in a second process
    (a daemon, ended with the studio): the model packages' imports would hold the server's
    interpreter for seconds."""
    import multiprocessing
    import queue

    names = [p["name"] for p in session.priors if p["reason"] == CHECKING]
    if not names:
        return
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    proc = ctx.Process(target=report_missing, args=(names, options, q), daemon=True, name="crosslift-studio-priors")
    proc.start()
    for _ in names:
        try:
            name, reason = q.get(timeout=300)
        except queue.Empty:
            break
        session.set_prior_status(name, reason)
    proc.join(5)


def report_missing(names, options: dict, q) -> None:
    """``(name, reason)`` of :func:`missing_on_this_machine` for each prior, into ``q``."""
    for n in names:
        try:
            reason = missing_on_this_machine(n, options.get(n, {}))
        except Exception as exc:  # noqa: BLE001 - a broken install is a reason like any other
            reason = f"cannot check it: {type(exc).__name__}: {exc}"
        q.put((n, reason))


def missing_on_this_machine(name: str, options: dict) -> str:
    """Why a model prior cannot run here ('' when it can): no API key in the environment, or
    weights not on this machine (a cheap look, so that the page says so at once rather than
    the job failing after its renders)."""
    from crosslift.errors import CrossLiftError
    from crosslift.priors import get_prior

    try:
        prior = get_prior(name, **options)
        check = getattr(prior, "check_weights", None) or getattr(prior, "api_key", None)
        if check is not None:
            check()
    except CrossLiftError as exc:
        return str(exc)
    except (ImportError, OSError, ValueError) as exc:
        return f"{type(exc).__name__}: {exc}"
    return ""


def shell_command(args, out: str) -> str:
    """``crosslift field`` with the images prior on ``OUT/views`` and the view options that differ
    from the defaults: the shell command that reproduces the studio's field."""
    ref = argparse.ArgumentParser()
    add_field_options(ref)
    defaults = vars(ref.parse_args([]))
    words = ["crosslift", "field", args.mesh, "-o", os.path.join(out, "shell"), "--prior", "images",
             "--images", os.path.join(out, "views")]
    for k in VIEW_FLAGS:
        v = getattr(args, k)
        if v != defaults[k]:
            flag = "--" + k.replace("_", "-")
            words += [flag] if v is True else [flag, str(v)]
    if args.texture:
        words += ["--texture", args.texture]
    return shlex.join(words)


def _stop(signum, frame):
    raise KeyboardInterrupt


def run(args) -> int:
    from crosslift.mesh.load import load_mesh
    from crosslift.progress import Progress
    from crosslift.studio.server import make_server
    from crosslift.studio.session import Session
    from crosslift.studio.worker import prepare_views

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be in 0..65535, got {args.port}")
    opts = field_options(args)
    qopts = quad_options(args)
    out = os.path.abspath(args.out or os.path.splitext(os.path.basename(args.mesh))[0] + "_studio")
    progress = Progress(quiet=args.quiet)
    mesh = load_mesh(args.mesh, texture=args.texture)
    priors, popts = offered_priors(args, mesh)
    os.makedirs(out, exist_ok=True)
    render = prepare_views(mesh, opts, out, progress)
    solve_args = argparse.Namespace(**{**vars(args), "prior": "images", "images": os.path.join(out, "views"),
                                       "prior_option": []})
    config = {k: v for k, v in used_config(solve_args).items() if k not in ("port", "no_browser")}
    solve_spec = {"mesh": os.path.abspath(args.mesh), "out": out, "run": job_kwargs(solve_args),
                  "quad": not args.no_quads, "quad_options": qopts, "config": config}
    prior_spec = {"mesh": os.path.abspath(args.mesh), "out": out, "texture": args.texture,
                  "field": opts.to_dict(), "prior_options": popts}
    if args.prior:
        chosen = next((p for p in priors if p["name"] == args.prior), None)
        if chosen is None:
            raise InputError(f"unknown prior '{args.prior}' for the studio; choose one of: {', '.join(PRIORS)}")
        if chosen["reason"] == CHECKING:
            chosen["reason"] = missing_on_this_machine(args.prior, popts.get(args.prior, {}))
            chosen["ready"] = not chosen["reason"]
        if not chosen["ready"]:
            raise InputError(f"prior '{args.prior}' is not available: {chosen['reason']}")
    session = Session(out, render, solve_spec, prior_spec, priors, shell_command(args, out),
                      mesh_name=os.path.basename(args.mesh), surface=(mesh.V, mesh.F))
    try:
        server = make_server(session, args.port)
    except OSError as exc:
        raise InputError(f"cannot listen on 127.0.0.1:{args.port} ({exc.strerror or exc}); "
                         "choose another --port or 0 for any free one") from exc
    print(f"studio: {server.url}", flush=True)
    threading.Thread(target=check_model_priors, args=(session, popts), daemon=True).start()
    print(f"[crosslift] studio: output folder {out}; Ctrl-C stops the studio", file=sys.stderr, flush=True)
    if args.prior and not any(session.strokes["views"].values()):  # a session with strokes keeps them
        session.load_prior(args.prior)
    if not args.no_browser:
        import webbrowser

        threading.Thread(target=webbrowser.open, args=(server.url,), daemon=True).start()
    old = signal.signal(signal.SIGTERM, _stop)
    try:
        server.serve_forever(poll_interval=0.25)
    except KeyboardInterrupt:
        signals.delivered()  # Ctrl-C is how the studio is meant to stop: exit 0, not 130
    finally:
        signal.signal(signal.SIGTERM, old)
        session.close()
        server.server_close()
    print("[crosslift] studio stopped", file=sys.stderr, flush=True)
    return 0
