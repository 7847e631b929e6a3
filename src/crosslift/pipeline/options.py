"""Every option of a run as small typed objects, with one table of names, help and ranges.

The field stage's options are grouped by concern (:class:`ViewOptions`, :class:`DirectionOptions`,
:class:`SolveOptions`, :class:`FeatureOptions`, :class:`GeometryOptions`, :class:`ProxyOptions`),
held together by :class:`FieldOptions`; the quad stage's are :class:`QuadOptions` and the
prior's flags :class:`GuidanceOptions`. Each dataclass field carries its command-line help in
its metadata (:func:`option`): the command line builds its flags from them
(:mod:`crosslift.cli.options`), config files and batch manifests take the same names, and the
numeric ranges are those of :data:`crosslift.limits.RANGES`.
"""

from __future__ import annotations

import warnings
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import Any

import numpy as np

from crosslift.errors import InputError
from crosslift.field.constraints import CURVATURE_PROXY_FACES, GEOMETRY_STRENGTH
from crosslift.field.regions import REFERENCE_PROXY_FACES, REGION_COST
from crosslift.field.transitions import MIN_TURN_DEG
from crosslift.limits import check_range
from crosslift.mesh.features import parse_feature_lines
from crosslift.quad.count import COUNT_RERUNS
from crosslift.views.cameras import parse_up, select_canonical

__all__ = ["option", "OptionSpec", "specs", "ViewOptions", "DirectionOptions", "SolveOptions", "FeatureOptions",
           "GeometryOptions", "ProxyOptions", "FieldOptions", "QuadOptions", "GuidanceOptions",
           "INTERPOLATIONS", "SMOOTHNESS", "WORKING_MESH", "AUTO", "FIELD_PROXY_FACES", "parse_extra_views"]

INTERPOLATIONS = ("two-stage", "single", "image")
# the smoothness energy of the smooth and geometry priors (crosslift.field.extrinsic)
SMOOTHNESS = ("intrinsic", "extrinsic")
WORKING_MESH = ("auto", "on", "off")
AUTO = "auto"
# the geometry prior of meshes above this many faces is solved on a copy decimated to it: the
# size of the curvature fit's copy, which resolves the quad scale many times over
FIELD_PROXY_FACES = 250_000


def option(default: Any = None, help: str = "", *, type: Any = None, metavar: str | None = None,
           choices: tuple | None = None, kind: str = "value", dest: str | None = None, cli: bool = True,
           short: str | None = None, default_factory: Any = MISSING):
    """A dataclass field that is also an option of the command line and of config files.

    Parameters
    ----------
    default, default_factory
        The library's default.
    help : str
        The flag's help text.
    type : int, float or None
        What a flag's text is converted to (None: kept as text).
    kind : str
        ``value`` (``--name VALUE``), ``switch`` (``--name`` sets True), ``negated`` (``--dest``
        sets the field False, e.g. ``--no-curl-reduction``), ``tristate`` (``--name`` True,
        ``--no-name`` False, neither ``"auto"``) or ``append`` (repeatable ``--name ITEM``).
    dest : str, optional
        The flag's and config key's name when it is not the field's (``no_curl_reduction``).
    cli : bool
        False for options that only the library takes (arrays, the field's symmetry order).
    short : str, optional
        A one-letter flag besides the long one (``-j``).
    """
    meta = {"help": help, "type": type, "metavar": metavar, "choices": choices, "kind": kind,
            "dest": dest, "cli": cli, "short": short}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class OptionSpec:
    """One row of the option table: a dataclass field as a flag and a config key."""

    name: str  # the field
    dest: str  # the flag's dest and the config key (underscores)
    default: Any
    help: str
    type: Any
    metavar: str | None
    choices: tuple | None
    kind: str
    short: str | None = None

    @property
    def flag(self) -> str:
        return "--" + self.dest.replace("_", "-")

    def value_of(self, given: dict) -> Any:
        """The field's value from flag values ``given`` (``dest -> value``; absent: the default)."""
        if self.kind == "tristate":
            if given.get(self.dest):
                return True
            return False if given.get("no_" + self.dest) else AUTO
        if self.dest not in given or (given[self.dest] is None and self.kind != "value"):
            return self.default
        value = given[self.dest]
        if self.kind == "negated":
            return not value
        return list(value) if self.kind == "append" else value


def _default(f) -> Any:
    if f.default is not MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not MISSING else None


def specs(cls: type, cli_only: bool = True) -> list[OptionSpec]:
    """The option table of one options dataclass (its groups' rows for :class:`FieldOptions`)."""
    if cls is FieldOptions:
        return [s for g in FIELD_GROUPS.values() for s in specs(g, cli_only)]
    out = []
    for f in fields(cls):
        m = f.metadata
        if "kind" not in m or (cli_only and not m["cli"]):
            continue
        out.append(OptionSpec(f.name, m["dest"] or f.name, _default(f), m["help"], m["type"], m["metavar"],
                              m["choices"], m["kind"], m["short"]))
    return out


def parse_extra_views(spec) -> int | str:
    """``--extra-views``: a count >= 0 or ``"auto"`` (view planning).

    Raises
    ------
    InputError
        Anything else.
    """
    if isinstance(spec, str):
        t = spec.strip().lower()
        if t == AUTO:
            return AUTO
        if not t.lstrip("+").isdigit():
            raise InputError(f"--extra-views takes a count >= 0 or 'auto', got '{spec}'")
        spec = int(t)
    if isinstance(spec, bool) or not isinstance(spec, (int, np.integer)) or spec < 0:
        raise InputError(f"--extra-views takes a count >= 0 or 'auto', got {spec!r}")
    # the view cap of crosslift.limits (the memory of a render is checked when it starts)
    return check_range("extra_views", int(spec))


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise InputError(message)


# ----------------------------------------------------------------------------- the field's groups


@dataclass
class ViewOptions:
    """Cameras and renders (Sec. 3.1), view planning and the line refinement."""

    views: int | str = option(6, "canonical views: a count 0..6 (the first k of left, right, front, back, top, "
                                  "bottom) or names like front,back (default 6)")
    # "auto": planned where the views so far see the surface poorly (crosslift.views.planning)
    extra_views: int | str = option(0, "extra views: K on a Fibonacci sphere, or 'auto': planned where the views "
                                       "so far see the surface poorly, until at most --weak-area of it is weakly "
                                       "seen or --view-budget views were added", metavar="K|auto")
    # 0.25: a face seen at more than 60 degrees from its normal is weakly guided
    coverage_threshold: float = option(0.25, "a face whose best view weight (l . N)^2 is below W is weakly guided "
                                             "(default 0.25)", type=float, metavar="W")
    weak_area: float = option(0.01, "--extra-views auto stops when at most this share of the area is weakly seen "
                                    "(default 0.01)", type=float, metavar="SHARE")
    view_budget: int = option(12, "--extra-views auto adds at most this many views (default 12)", type=int)
    # True, False or "auto": for the priors whose redraw is a render (Prior.cheap_redraw)
    refine_lines: bool | str = option(AUTO, "re-render views whose guidance lines are closer than the filters "
                                            "resolve (10 px) at a higher resolution and ask the prior again "
                                            "(--no-refine-lines: never; default: only for priors drawn from the "
                                            "mesh, wireframe and texture, whose redraw is a render)",
                                      kind="tristate")
    max_line_scale: float = option(4.0, "--refine-lines: at most this factor on a view's resolution (default 4)",
                                   type=float)
    # the renders take about 90 bytes a pixel
    max_pixels: int = option(16_000_000, "--refine-lines: pixels of all views together at most (default "
                                         "16000000, about 1.4 GB of renders)", type=int)
    dense_closeups: int = option(4, "with the line refinement: at most this many close-up views of the regions "
                                    "whose lines are still too dense in their best view (default 4; 0: none)",
                                 type=int)
    resolution: int = option(1024, "render resolution in pixels (default 1024)", type=int)
    up: str = option("y", "up axis of the mesh: x, y, z, -x, ... (default y)")

    def validate(self) -> None:
        if isinstance(self.views, str) and self.views.strip().lstrip("+").isdigit():
            self.views = int(self.views)  # a flag's text: the same views as the count
        self.extra_views = parse_extra_views(self.extra_views)
        _check(self.refine_lines in (True, False, AUTO),
               f"refine_lines is true, false or 'auto', got {self.refine_lines!r}")
        check_range("resolution", self.resolution)
        _check(0 < self.coverage_threshold <= 1,
               f"--coverage-threshold must be in (0, 1], got {self.coverage_threshold}")
        _check(0 <= self.weak_area < 1, f"--weak-area must be a share of the area in [0, 1), got {self.weak_area}")
        _check(self.max_line_scale >= 1, f"--max-line-scale must be >= 1, got {self.max_line_scale}")
        _check(int(self.max_pixels) >= 1, f"--max-pixels must be positive, got {self.max_pixels}")
        _check(int(self.view_budget) >= 0, f"--view-budget must be >= 0, got {self.view_budget}")
        _check(int(self.dense_closeups) >= 0, f"--dense-closeups must be >= 0, got {self.dense_closeups}")
        _check(bool(select_canonical(self.views)) or self.extra_views not in (0, AUTO),
               "no views selected; use --views 1..6 (or names) and/or --extra-views K")
        parse_up(self.up)


@dataclass
class DirectionOptions:
    """Per-pixel directions of the guidance images (Sec. 3.2)."""

    magnitude_threshold: float = option(0.12, "keep pixels whose Scharr gradient is above this share of the "
                                              "image's largest (default 0.12, the paper's)", type=float)
    coherence_threshold: float = option(0.5, "keep pixels whose structure-tensor coherence is at least this "
                                             "(default 0.5, the paper's)", type=float)
    structure_window: int = option(11, "side of the structure tensor's Gaussian window in pixels (default 11, "
                                       "the paper's)", type=int)
    silhouette_px: int = option(2, "drop directions within this many pixels of contours (0: keep)", type=int)
    fine_window: int = option(5, "structure-tensor window where the guidance lines are closer than "
                                 "--structure-window resolves (default 5; 0: the one window everywhere)", type=int)

    balance_families: float = option(8.0, "weigh the two line families of every SIGMA-pixel neighbourhood alike, "
                                          "so that the denser family of long, thin quads does not pull the cross "
                                          "off the bisector of a sheared layout; for priors that draw a quad "
                                          "layout, not the texture prior (default 8; 0: every pixel alike, the "
                                          "paper)", type=float, metavar="SIGMA")

    def validate(self) -> None:
        _check(0 <= self.magnitude_threshold < 1,
               f"--magnitude-threshold must be in [0, 1), got {self.magnitude_threshold}")
        _check(0 <= self.coherence_threshold <= 1,
               f"--coherence-threshold must be in [0, 1], got {self.coherence_threshold}")
        _check(int(self.structure_window) >= 3 and int(self.structure_window) % 2 == 1,
               f"--structure-window must be an odd number of pixels >= 3, got {self.structure_window}")
        check_range("silhouette_px", self.silhouette_px)
        _check(int(self.fine_window) == 0 or (int(self.fine_window) >= 3 and int(self.fine_window) % 2 == 1),
               f"--fine-window must be 0 or an odd number of pixels >= 3, got {self.fine_window}")
        _check(self.balance_families >= 0, f"--balance-families must be >= 0 pixels, got {self.balance_families}")


@dataclass
class SolveOptions:
    """The power-field solves (Secs. 3.4-3.6), view RANSAC and the smoothness energy."""

    lambda_s: float = option(1.0, "smoothness weight", type=float)
    lambda_c: float = option(1.0, "alignment weight", type=float)
    # clean and noisy guidance want different multi-view weights
    lambda_c_multi: float | None = option(None, "alignment weight of the multi-view solve (default: --lambda-c)",
                                          type=float)
    interpolation: str = option("two-stage", "two-stage (the paper) or an ablation variant",
                                choices=INTERPOLATIONS)
    # True, False or "auto": on for the generative priors (Prior.view_ransac)
    ransac: bool | str = option(AUTO, "view RANSAC (appendix): drop the views that disagree with the consensus "
                                      "(--no-ransac: never; default: on for the generative priors flux, sd, gemini "
                                      "and openai, whose views can disagree, off for the priors drawn from the "
                                      "mesh or given as images)", kind="tristate")
    ransac_iterations: int = option(20, "view RANSAC: subsets tried (default 20)", type=int)
    ransac_subset: int | None = option(None, "view RANSAC: views per subset (default: half of them)", type=int)
    ransac_threshold: float = option(20.0, "inlier angle in degrees", type=float)
    ransac_min_inliers: int | None = option(None, "view RANSAC: fewest inlier views of a consensus (default: "
                                                  "the subset size)", type=int)
    # "extrinsic": crosses compared in space as Instant Meshes and QuadriFlow do, refined from the
    # intrinsic field by linearised steps and Gauss-Seidel sweeps (crosslift.field.extrinsic)
    smoothness: str = option("intrinsic", "smooth and geometry priors: compare neighbouring crosses unfolded "
                                          "(intrinsic, default) or in space as Instant Meshes does (extrinsic: "
                                          "turns to the folds)", choices=SMOOTHNESS)
    extrinsic_steps: int = option(10, "--smoothness extrinsic: linearised steps at most (default 10)", type=int)
    extrinsic_sweeps: int = option(100, "--smoothness extrinsic: Gauss-Seidel sweeps at most (default 100)",
                                   type=int)
    # 0: the face normals, whose single-edge folds pull the crosses towards the triangulation's edges
    extrinsic_normal_scale: float = option(1.0, "--smoothness extrinsic: compare the crosses through normals "
                                                "smoothed over this many default quad edge lengths (default 1)",
                                           type=float, metavar="QUADS")
    seed: int = option(0, "random seed (RANSAC, priors)", type=int)
    n: int = option(4, "the field's symmetry (4: a cross field)", type=int, cli=False)

    def validate(self) -> None:
        _check(self.interpolation in INTERPOLATIONS, f"unknown interpolation '{self.interpolation}'; use one of "
                                                      f"{', '.join(INTERPOLATIONS)}")
        for name in ("lambda_s", "lambda_c", "lambda_c_multi", "ransac_iterations", "ransac_threshold", "seed"):
            check_range(name, getattr(self, name))
        _check(self.smoothness in SMOOTHNESS, f"unknown smoothness '{self.smoothness}'; use one of "
                                              f"{', '.join(SMOOTHNESS)}")
        _check(self.extrinsic_normal_scale >= 0,
               f"the extrinsic normal smoothing must be >= 0 quads, got {self.extrinsic_normal_scale}")
        _check(int(self.extrinsic_steps) >= 0 and int(self.extrinsic_sweeps) >= 0,
               f"the extrinsic steps and sweeps must be >= 0, got {self.extrinsic_steps} and {self.extrinsic_sweeps}")
        _check(self.ransac in (True, False, AUTO), f"ransac is true, false or 'auto', got {self.ransac!r}")
        for name in ("ransac_subset", "ransac_min_inliers"):
            value = getattr(self, name)
            _check(value is None or int(value) >= 1, f"--{name.replace('_', '-')} must be >= 1, got {value}")


@dataclass
class FeatureOptions:
    """Sharp edges and feature lines held by the field (and made quad edges)."""

    # None: the chains of sharp edges that are real features (crosslift.field.sharp_chains);
    # 0: none; DEG: every edge sharper than DEG (the paper's rule)
    sharp_edges: float | None = option(None, "hard-constrain every edge with dihedral angle above DEG (the paper: "
                                             "35) and make it a quad edge; 0: none (default: the edges above 35 "
                                             "degrees in long, steady chains, the rims and creases of CAD-like "
                                             "shapes; noise on scans is left alone)", type=float, metavar="DEG")
    # (k, 2) vertex index pairs an artist marked as features; pairs that are not edges are ignored
    feature_edges: Any = option(None, "vertex index pairs of edges to align with", cli=False)
    feature_lines: str | None = option(None, "also make these attribute borders hard constraints and quad edges, "
                                             "comma-separated: materials (material borders), seams (UV seams), "
                                             "boundaries", metavar="KINDS")
    # image priors only: their guidance may meet a held rim at an angle (crosslift.field.transitions)
    rim_transitions: bool = option(True, "image priors: let the field meet held rims at an angle without "
                                         "shearing the quads (default: a strip of singularity pairs by each "
                                         "closed rim the guidance crosses at 10 degrees or more)",
                                   kind="negated", dest="no_rim_transitions")
    # crosslift.field.transitions.MIN_TURN_DEG, measured there
    rim_transition_angle: float = option(MIN_TURN_DEG, "image priors: the least angle (degrees, 0 to 45) between the "
                                               "guidance and a held rim that gets a strip of singularity pairs "
                                               "(default 10; below it the quads shear a little, SJ about 0.97 "
                                               "at 10)", type=float, metavar="DEG")

    def validate(self) -> None:
        check_range("sharp_edges", self.sharp_edges)
        check_range("rim_transition_angle", self.rim_transition_angle)
        parse_feature_lines(self.feature_lines)
        _check(self.feature_edges is None or np.asarray(self.feature_edges).reshape(-1).size % 2 == 0,
               "feature edges must be (k, 2) vertex index pairs")


@dataclass
class GeometryOptions:
    """The geometric priors: the curvature baseline and the default geometry prior."""

    # principal directions of a fine mesh turn with every bump, and each turn costs singularities
    curvature_smoothing: float = option(2.0, "curvature prior: smooth the field over this many default quad edge "
                                             "lengths (0: follow the curvature at the size of a face; default 2)",
                                        type=float, metavar="QUADS")
    geometry_low: float = option(0.25, "geometry prior: curvature anisotropy at the quad scale below which the "
                                       "field follows the smoothest field (default 0.25)", type=float, metavar="A")
    geometry_high: float = option(0.5, "geometry prior: anisotropy above which it follows the principal "
                                       "directions fully (default 0.5; lower both to follow the curvature on more "
                                       "of the surface)", type=float, metavar="A")
    geometry_scale: float = option(1.0, "geometry prior: average the curvature over this many default quad edge "
                                        "lengths (default 1)", type=float, metavar="QUADS")
    # holds the aligned parts on the principal directions against their free neighbours
    geometry_strength: float = option(GEOMETRY_STRENGTH, "geometry prior: alignment weight factor where the "
                                                         "curvature is surely anisotropic (default 4; 1: the "
                                                         "curvature prior's weight, fewer singularities on CAD parts "
                                                         "and tubes but a field further from their principal "
                                                         "directions)", type=float, metavar="X")
    # a tube or a fillet is worth its singularities, a short bump is not (crosslift.field.regions)
    geometry_region_cost: float = option(REGION_COST, "geometry prior: follow a connected region of anisotropic "
                                                      "faces only where it has at least this much area (in default "
                                                      "quads) per irregular vertex it adds over the smoothest field "
                                                      "(default 80: tubes and fillets are followed, short bumps are "
                                                      "not; 0: follow every region)", type=float, metavar="QUADS")
    # pairs closer than this are cancelled where the alignment weight is low (crosslift.field.dipoles)
    geometry_dipole_radius: float = option(3.0, "geometry prior: cancel pairs of opposite singularities closer "
                                                "than this many default quads where the field follows no feature "
                                                "(default 3; 0: keep them)", type=float, metavar="QUADS")

    # the region cost is in quads: those of the default size unless the quad stage asks for
    # another count (`crosslift run --quads N` sets it to N), so that a coarse remesh of a scan
    # does not pay singularities for curvature regions only a few of its quads cover
    # (benchmarks/README.md, "Smooth scans")
    geometry_region_quads: int | None = option(None, "geometry prior: count the region cost in quads of a mesh of "
                                                     "N quads (default: the default quad size; `run --quads N` "
                                                     "sets N)", type=int, metavar="N")

    def validate(self) -> None:
        _check(self.geometry_region_quads is None or self.geometry_region_quads > 0,
               f"--geometry-region-quads must be a positive count, got {self.geometry_region_quads}")
        for name in ("curvature_smoothing", "geometry_low", "geometry_high"):
            check_range(name, getattr(self, name))
        _check(0 <= self.geometry_low < self.geometry_high,
               f"the geometry prior needs 0 <= low < high anisotropy thresholds, got {self.geometry_low} and "
               f"{self.geometry_high}")
        _check(self.geometry_scale > 0,
               f"the geometry prior's averaging scale must be > 0 quads, got {self.geometry_scale}")
        _check(bool(np.isfinite(self.geometry_strength)) and self.geometry_strength > 0,
               f"the geometry prior's alignment strength must be > 0, got {self.geometry_strength}")
        _check(bool(np.isfinite(self.geometry_region_cost)) and self.geometry_region_cost >= 0,
               f"the geometry prior's region cost must be a number >= 0 (0: follow every aligned region), got "
               f"{self.geometry_region_cost}")
        _check(self.geometry_dipole_radius >= 0,
               f"the geometry prior's dipole radius must be >= 0, got {self.geometry_dipole_radius}")


@dataclass
class ProxyOptions:
    """Decimated copies that the geometric priors of large meshes work on (0: never)."""

    curvature_proxy_faces: int = option(CURVATURE_PROXY_FACES, "fit the principal curvatures of larger meshes on "
                                                               "a copy decimated to N faces (default 250000; 0: "
                                                               "always on the mesh itself)", type=int, metavar="N")
    region_reference_faces: int = option(REFERENCE_PROXY_FACES, "geometry prior: solve the region cost's "
                                                                "smoothest reference field of larger meshes on a "
                                                                "copy decimated to N faces (default 250000; 0: "
                                                                "always on the mesh itself)", type=int, metavar="N")
    # carried back where the copy still has a dozen triangles per default quad (pipeline.geometric_field)
    field_proxy_faces: int = option(FIELD_PROXY_FACES, "geometry prior: solve the field of larger meshes on a copy "
                                                       "decimated to N faces and carry it back (default 250000; 0: "
                                                       "always on the mesh itself)", type=int, metavar="N")

    def validate(self) -> None:
        for name in ("curvature_proxy_faces", "region_reference_faces", "field_proxy_faces"):
            check_range(name, getattr(self, name))


FIELD_GROUPS: dict[str, type] = {"view": ViewOptions, "directions": DirectionOptions, "solve": SolveOptions,
                                 "features": FeatureOptions, "geometry": GeometryOptions, "proxies": ProxyOptions}
# option name -> its group's attribute in FieldOptions
_GROUP_OF = {f.name: g for g, cls in FIELD_GROUPS.items() for f in fields(cls)}


class FieldOptions:
    """Every parameter of the field stages, with the paper's defaults, in six typed groups.

    ``FieldOptions(resolution=512, lambda_c=2.0)`` takes any option by name,
    ``FieldOptions(view=ViewOptions(...))`` a whole group; ``opts.resolution`` reads an option
    through its group (``opts.view.resolution``).

    Attributes
    ----------
    view : ViewOptions
    directions : DirectionOptions
    solve : SolveOptions
    features : FeatureOptions
    geometry : GeometryOptions
    proxies : ProxyOptions
    """

    view: ViewOptions
    directions: DirectionOptions
    solve: SolveOptions
    features: FeatureOptions
    geometry: GeometryOptions
    proxies: ProxyOptions

    def __init__(self, **options: Any) -> None:
        groups = {g: options.pop(g) for g in list(options) if g in FIELD_GROUPS}
        unknown = sorted(set(options) - set(_GROUP_OF))
        if unknown:
            raise TypeError(f"unknown field option(s): {', '.join(unknown)}")
        for g, cls in FIELD_GROUPS.items():
            given = groups.get(g)
            if isinstance(given, dict):
                given = cls(**given)
            object.__setattr__(self, g, replace(given) if given is not None else cls())
        for name, value in options.items():
            setattr(getattr(self, _GROUP_OF[name]), name, value)

    def __getattr__(self, name: str) -> Any:
        # only called for names that are not the groups themselves
        group = _GROUP_OF.get(name)
        if group is None:
            raise AttributeError(f"FieldOptions has no option {name!r}")
        return getattr(object.__getattribute__(self, group), name)

    def __setattr__(self, name: str, value: Any) -> None:
        if name in FIELD_GROUPS:
            object.__setattr__(self, name, value)
        elif name in _GROUP_OF:
            setattr(getattr(self, _GROUP_OF[name]), name, value)
        else:
            raise AttributeError(f"FieldOptions has no option {name!r}")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FieldOptions) and all(getattr(self, g) == getattr(other, g) for g in FIELD_GROUPS)

    def __repr__(self) -> str:
        return "FieldOptions(" + ", ".join(f"{g}={getattr(self, g)!r}" for g in FIELD_GROUPS) + ")"

    def validate(self) -> FieldOptions:
        """Check every option (the ranges of :data:`crosslift.limits.RANGES`); returns self.

        Raises
        ------
        InputError
            The first option out of its range, with the flag that sets it.
        """
        for g in FIELD_GROUPS:
            getattr(self, g).validate()
        return self

    def to_dict(self) -> dict:
        """Every option by name (flat), as :meth:`from_dict` and ``crosslift.run`` take them."""
        return {f.name: getattr(getattr(self, g), f.name) for g, cls in FIELD_GROUPS.items() for f in fields(cls)}

    def with_options(self, **options: Any) -> FieldOptions:
        """A copy with some options changed."""
        return FieldOptions(**dict(self.to_dict(), **options))

    @classmethod
    def from_dict(cls, d: dict) -> FieldOptions:
        """From option names (flat) or group names; other keys are left out."""
        return cls(**{k: v for k, v in d.items() if k in _GROUP_OF or k in FIELD_GROUPS})

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Every option name."""
        return tuple(_GROUP_OF)


# ----------------------------------------------------------------------------- quads and guidance


# renamed keywords of the quad stage: old -> new (the old ones warn)
QUAD_ALIASES = {"target_quads": "quads"}


@dataclass
class QuadOptions:
    """The quad stage's options (Sec. 4.1): size, time limit, working mesh, density, symmetry."""

    scale: float | None = option(None, "quad scale s of the paper's gradient size s*sqrt(k/sqrt(A)) (default 16)",
                                 type=float)
    quads: int | None = option(None, "target number of quads instead", type=int)
    time_limit: float = option(600.0, "seconds for parameterization + extraction before giving up with a clear "
                                      "message (default 600)", type=float)
    keep_small_components: bool = option(False, "mesh components smaller than a quad with smaller quads (default: "
                                                "leave them out, with a warning giving their count and size)",
                                         kind="switch")
    curl_reduction: bool = option(True, "integrate the unit cross as it is (default: rescale it per face towards "
                                        "curl free)", kind="negated", dest="no_curl_reduction")
    size_uniformity: float | None = option(None, "0 to 1: how far the quad sizes are evened out (or brought to "
                                                  "--adaptive/--density) before rounding. 1: areas about as even as "
                                                  "QuadriFlow's, corners a little less square on curved parts; 0: "
                                                  "the curl reduction's sizes alone, the squarest corners but quads "
                                                  "up to 10x larger in some regions (default 1)", type=float,
                                           metavar="U")
    working_mesh: str = option("auto", "parameterize and extract on a simplified copy whose size follows the quads "
                                       "(auto: when the input has more than twice its triangles and more than "
                                       "100k; default auto)", choices=WORKING_MESH)
    triangles_per_quad: float | None = option(None, "triangles of the working mesh per target quad (default 4)",
                                              type=float)
    adaptive: float = option(0.0, "0 to 1: smaller quads where the curvature is high (edge length down to "
                                  "1/(1+3A) of the flattest place's); the count still follows --quads (default 0: "
                                  "uniform)", type=float, metavar="A")
    # a file, "vertex-colors" or a per-vertex array (crosslift.quad.density.painted_vertex_density)
    density: Any = option(None, "painted quad density: a .npy or text file with one positive value per input "
                                "vertex (quads per area, relative), or 'vertex-colors': the mesh file's vertex "
                                "colours, 4^(red-blue) (red 4x the quads, blue a quarter, white/grey/black 1x)",
                          metavar="FILE|vertex-colors")
    count_reruns: int | None = option(None, "with --quads: map again with a rescaled quad size, up to N times, while "
                                            "the count is off by more than 4%% (default 3; 0: one try)",
                                      type=int, metavar="N")
    symmetry: str | None = option(None, "mirror symmetry: the field merged with its mirror image and the quads of "
                                        "the half on the + side of a mirror plane normal to the axis (its offset "
                                        "fitted; auto: the best plane along the principal or coordinate axes, "
                                        "refused when none fits) mirrored, with quad edges on the plane",
                                  choices=("x", "y", "z", "auto"))
    symmetry_tolerance: float | None = option(None, "largest mean distance of the mirrored surface from the "
                                                    "surface, as a fraction of the diagonal, that --symmetry auto "
                                                    "accepts (default 0.005)", type=float)
    # feature lines asked of the quads alone (a field made without them): quad edges too
    feature_lines: str | None = option(None, "put these attribute borders on quad edges", cli=False)
    # the working mesh of a large input simplified in a second process while the field is computed
    overlap: bool = option(True, "run every stage in this process, one after the other (default: the working mesh "
                                 "of a large input is simplified in a second process while the field is computed)",
                           kind="negated", dest="no_overlap", cli=False)

    def validate(self) -> QuadOptions:
        """Check every option; returns self.

        Raises
        ------
        InputError
            A value out of its range, or options that exclude each other.
        """
        _check(self.scale is None or self.quads is None, "give --scale or --quads, not both")
        _check(self.time_limit is None or self.time_limit > 0,
               f"--time-limit must be positive seconds, got {self.time_limit}")
        _check(self.scale is None or self.scale > 0, f"--scale must be positive, got {self.scale}")
        _check(self.quads is None or self.quads >= 1, f"--quads must be a positive number of quads, got {self.quads}")
        _check(self.working_mesh in WORKING_MESH,
               f"unknown working mesh mode '{self.working_mesh}'; use one of {', '.join(WORKING_MESH)}")
        _check(self.triangles_per_quad is None or self.triangles_per_quad > 0,
               f"--triangles-per-quad must be positive, got {self.triangles_per_quad}")
        _check(self.symmetry_tolerance is None or self.symmetry is not None,
               "--symmetry-tolerance needs --symmetry (x, y, z or auto)")
        _check(self.size_uniformity is None or 0.0 <= self.size_uniformity <= 1.0,
               f"--size-uniformity must be in [0, 1], got {self.size_uniformity}")
        for name in ("adaptive", "count_reruns", "symmetry_tolerance", "time_limit"):
            check_range(name, getattr(self, name))
        parse_feature_lines(self.feature_lines)
        return self

    @property
    def reruns(self) -> int:
        """The count calibration's reruns (the default when not given)."""
        return COUNT_RERUNS if self.count_reruns is None else int(self.count_reruns)

    @classmethod
    def from_dict(cls, d: dict | None) -> QuadOptions:
        """From option names; the old names of :data:`QUAD_ALIASES` work with a deprecation warning.

        Raises
        ------
        TypeError
            An unknown name.
        """
        d = dict(d or {})
        for old, new in QUAD_ALIASES.items():
            if old in d:
                warnings.warn(f"the quad option '{old}' is now '{new}'", DeprecationWarning, stacklevel=3)
                value = d.pop(old)
                if d.get(new) is None:
                    d[new] = value
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise TypeError(f"unknown quad option(s): {', '.join(unknown)}")
        return cls(**d)

    def to_dict(self) -> dict:
        """Every option by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass
class GuidanceOptions:
    """The command line's flags of the priors (turned into a prior's constructor options by
    :func:`crosslift.cli.common.prior_options`)."""

    prior: str | None = option(None, "geometry, smooth, curvature, wireframe, images, texture, flux, sd, gemini, "
                                     "openai")
    reference: str | None = option(None, "reference quad/polygon mesh of the wireframe prior")
    images: str | None = option(None, "folder of VIEW_guidance.png images for the images prior")
    texture: str | None = option(None, "texture image of the mesh (textured renders, texture prior)")
    samples: int | None = option(None, "generated samples per view (generative priors)", type=int)
    prompt: str | None = option(None, "prompt of a generative prior (default: the paper's)")
    model: str | None = option(None, "base model id or local path of a generative prior")
    controlnet: str | None = option(None, "ControlNet id or local path of a diffusion prior")
    steps: int | None = option(None, "diffusion steps", type=int)
    grid: bool = option(False, "gemini prior: all 6 views in one 3x2 grid image", kind="switch")
    prior_option: list = option(help="any other option of the prior (e.g. guidance_scale=3.5, cpu_offload=model); "
                                     "repeatable", metavar="KEY=VALUE", kind="append", default_factory=list)
    dropout: float = option(0.0, "wireframe prior: share of reference edges dropped", type=float)
    jitter: float = option(0.0, "wireframe prior: line jitter in pixels", type=float)
    inconsistent_views: str = option("0", "wireframe prior: number (or comma-separated names) of views replaced by "
                                          "an inconsistent image")
    inconsistent_mode: str = option("rotate", "wireframe prior: an inconsistent view is the wireframe rotated, or an "
                                              "unrelated grid", choices=("rotate", "grid"))
    line_width: float | None = option(None, "wireframe prior: line width in pixels", type=float)
    contrast: float = option(1.0, "wireframe prior: line contrast in (0, 1]", type=float)
    blur: float = option(0.0, "wireframe prior: Gaussian blur in pixels", type=float)
    jpeg_quality: int | None = option(None, "wireframe prior: JPEG artefacts at this quality", type=int)
