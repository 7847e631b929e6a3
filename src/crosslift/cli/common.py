"""What the commands that run the pipeline share: the job's keyword arguments from the flags,
the prior's options, the configuration recorded, the output folder and the coverage lines."""

from __future__ import annotations

from crosslift.cli.options import field_options
from crosslift.errors import InputError

__all__ = ["prior_options", "job_kwargs", "used_config", "coverage_lines", "input_paths", "output_folder"]


def prior_options(args) -> dict:
    """Constructor options of the chosen prior from the flags."""
    opts = _prior_specific(args)
    for item in getattr(args, "prior_option", None) or []:
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip():
            raise InputError(f"--prior-option takes KEY=VALUE, got '{item}'")
        opts[key.strip().replace("-", "_")] = _parse_value(value.strip())
    return opts


def _parse_value(text: str):
    """'3' -> 3, '0.5' -> 0.5, 'true'/'false' -> bool, 'none' -> None, else the text."""
    low = text.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("none", "null"):
        return None
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def _prior_specific(args) -> dict:
    name = args.prior
    if not name:
        from crosslift.priors import available_priors

        raise InputError(f"--prior is required; choose one of: {', '.join(available_priors())}")
    from crosslift.priors import available_priors

    if name not in available_priors():
        raise InputError(f"unknown prior '{name}'; choose one of: {', '.join(available_priors())}")
    if name == "wireframe":
        if not args.reference:
            raise InputError("the wireframe prior needs --reference QUADS (a quad mesh of the same surface)")
        inc = args.inconsistent_views
        inc = int(inc) if str(inc).strip().isdigit() else [t.strip() for t in str(inc).split(",") if t.strip()]
        return dict(reference=args.reference, dropout=args.dropout, jitter=args.jitter,
                    inconsistent_views=inc, inconsistent_mode=args.inconsistent_mode,
                    line_width=args.line_width, contrast=args.contrast, blur=args.blur,
                    jpeg_quality=args.jpeg_quality, seed=args.seed)
    if name == "images":
        if not args.images:
            raise InputError("the images prior needs --images DIR (a folder of VIEW_guidance.png files)")
        return dict(directory=args.images)
    if name in ("flux", "sd", "gemini", "openai"):
        opts = {k: getattr(args, k) for k in ("samples", "prompt", "model", "controlnet", "steps")
                if getattr(args, k, None) is not None}
        if name in ("gemini", "openai"):
            opts.pop("controlnet", None)
            opts.pop("steps", None)
        if name == "gemini" and getattr(args, "grid", False):
            opts["grid"] = True
        opts["seed"] = args.seed
        return opts
    return {}


def job_kwargs(args) -> dict:
    """Keyword arguments of :func:`crosslift.pipeline.run` from the flags (checked up front)."""
    opts = field_options(args)
    pres = getattr(args, "picture_resolution", 768)
    if not 16 <= pres <= 8192:
        raise InputError(f"--picture-resolution {pres} is out of range; use 16..8192 pixels")
    return dict(prior=args.prior, prior_options=prior_options(args), texture=args.texture,
                picture_resolution=pres, pictures=not getattr(args, "no_pictures", False), **opts.to_dict())


def used_config(args) -> dict:
    """The options of this run, as a config file would give them."""
    skip = {"mesh", "out", "config", "debug", "_run", "command", "quiet", "json", "overwrite"}
    return {k: v for k, v in vars(args).items() if k not in skip and not k.startswith("_")}


def coverage_lines(res) -> list[str]:
    """The coverage report of the CLI summary (field and run)."""
    from crosslift.pipeline import coverage_line

    d = res.field.diagnostics
    out = []
    if d.get("coverage_report"):
        line = coverage_line(d["coverage_report"])
        if "coverage" in res.paths:
            line += f"; picture: {res.paths['coverage']}"
        out.append(line)
    refined = (d.get("line_spacing") or {}).get("refined")
    if refined:
        out.append("line refinement: " + (", ".join(f"{k} x{v:.2f}" for k, v in refined["scales"].items()) or "none")
                   + (" (pixel cap hit: --max-pixels)" if refined["cap_hit"] else ""))
    plan = d.get("view_plan")
    if plan:
        out.append(f"view planning: {plan['added']} views added (stopped: {plan['stopped']})")
    return out


def input_paths(args) -> list:
    """The files a run reads (never removed from its output folder)."""
    return [getattr(args, k, None) for k in ("mesh", "reference", "images", "texture", "config")]


def output_folder(args, command: str):
    """The :class:`crosslift.io.outdir.OutputFolder` of ``args.out``: lock, manifest, no stale files."""
    from crosslift.io.outdir import OutputFolder

    return OutputFolder(args.out, overwrite=getattr(args, "overwrite", False), keep=input_paths(args),
                        command=command)
