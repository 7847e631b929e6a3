"""One BLAS thread for the small dense steps.

numpy's and scipy's OpenBLAS start one thread per core. On the small dense matrices of the
greedy rounding (a few hundred integer unknowns: one inverse, then a rank update per fixed
unknown) those threads gain nothing and, where the cores are shared (the field files are written by a second process
alongside the quad stage; a user's other programs), their hand-offs cost ten times the work:
measured on Spot at 2000 quads on two cores, the greedy rounding took 1.5 s with two threads
and 0.12 s with one (benchmarks/README.md, First click). The limit holds only inside
:func:`one_blas_thread` (``threadpoolctl``, BSD-3; without it, nothing is limited).
"""

from __future__ import annotations

import contextlib
from typing import Any

try:
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover - a required dependency; kept optional for embedders
    threadpool_limits = None


def one_blas_thread() -> Any:
    """A context manager limiting the BLAS libraries to one thread while it is open."""
    if threadpool_limits is None:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")
