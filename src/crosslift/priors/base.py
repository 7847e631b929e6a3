"""The prior interface and registry."""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass, field

from crosslift.errors import InputError
from crosslift.views.render import ViewInputs


@dataclass
class Guidance:
    """Guidance images returned by a prior.

    Attributes
    ----------
    images : list of (H, W, 3) uint8
    view : list of int
        Index (into the views given to the prior) of each image; a view may have several images
        (several samples), each enters the multi-view solve as its own constraint set.
    record : dict
        What produced them (prior, model ids, prompt, seeds, parameters), saved beside them.
    """

    images: list
    view: list
    record: dict = field(default_factory=dict)


class Prior:
    """Base class. Subclasses set ``name`` and implement :meth:`guidance`."""

    name = "prior"
    # whether the prior can draw a view again at another resolution (the line-density refinement
    # of crosslift.pipeline re-renders views whose lines are too dense); not for fixed images
    redraws = True
    # whether a redraw costs no more than a render (wireframe, texture): then the refinement is on
    # by default (FieldOptions.refine_lines "auto"); a generative model or an API would run again
    cheap_redraw = False
    # whether the prior's lines draw a quad layout, two families of lines (a wireframe, a model's
    # quad drawing): then the direction extraction weighs the two families of a neighbourhood
    # alike (FieldOptions.balance_families); a texture's lines are whatever the texture has (one
    # family of stripes, crossed by its own edges at any angle), which the balance would tilt
    draws_layout = True

    def guidance(self, views: list[ViewInputs], out_dir: str | None = None) -> Guidance:
        raise NotImplementedError

    @classmethod
    def option_names(cls) -> tuple[str, ...] | None:
        """The names of the options the prior takes (None: any name)."""
        params = inspect.signature(cls.__init__).parameters
        if any(p.kind is p.VAR_KEYWORD for p in params.values()):
            return None
        return tuple(k for k in params if k != "self")


_REGISTRY: dict[str, type] = {}


# name -> module that registers it (imported on first use)
_MODULES = {
    "images": "crosslift.priors.images",
    "wireframe": "crosslift.priors.wireframe",
    "texture": "crosslift.priors.texture",
    "flux": "crosslift.priors.flux",
    "sd": "crosslift.priors.sd",
    "gemini": "crosslift.priors.gemini",
    "openai": "crosslift.priors.openai_prior",
}


# geometry-only fields: handled by the field stage directly, no images involved
GEOMETRIC = ("geometry", "smooth", "curvature")


def register_prior(name: str):
    """Class decorator: register a :class:`Prior` subclass under ``name``."""

    def deco(cls):
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def available_priors() -> list[str]:
    return list(GEOMETRIC) + list(_MODULES)


def prior_class(name: str) -> type:
    """The class of the prior ``name`` (its module imported); unknown names get an
    :class:`InputError`."""
    if name not in _REGISTRY:
        mod = _MODULES.get(name)
        if mod is None:
            raise InputError(f"unknown prior '{name}'; choose one of: {', '.join(available_priors())}")
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name == mod:
                raise InputError(f"prior '{name}' is not available in this version") from exc
            raise
    return _REGISTRY[name]


def prior_option_names(name: str) -> tuple[str, ...]:
    """The option names the prior ``name`` takes; none for a geometric prior (computed from the
    mesh alone, it takes no options)."""
    if name in GEOMETRIC:
        return ()
    names = prior_class(name).option_names()
    return () if names is None else names


def get_prior(name: str, **options) -> Prior:
    """Build the prior ``name`` with its options; unknown names get an :class:`InputError`."""
    cls = prior_class(name)
    accepted = cls.option_names()
    if accepted is not None:
        unknown = sorted(set(options) - set(accepted))
        if unknown:
            raise InputError(f"prior '{name}' has no option {', '.join(unknown)}; "
                             f"its options are: {', '.join(accepted)}")
    return cls(**options)
