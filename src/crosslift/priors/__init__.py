"""Guidance sources ("priors"): turn rendered views into guidance images.

A prior is a small class with one method, :meth:`Prior.guidance`, registered by name with
:func:`register_prior`; :func:`get_prior` builds one by name. A new model is one new module
listed in ``_MODULES`` (imported lazily, so heavy dependencies load only when used).
"""

from crosslift.priors.base import (
    Guidance,
    Prior,
    available_priors,
    get_prior,
    register_prior,
)
from crosslift.views.render import ViewInputs

__all__ = ["Guidance", "Prior", "ViewInputs", "available_priors", "get_prior", "register_prior"]
