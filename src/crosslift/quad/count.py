"""The quad count asked for: ``--quads N`` within a few percent.

``h = sqrt(A / N)`` predicts ``N`` quads, but the extraction gives fewer: the grid loses part of
a quad along every boundary, around every singularity and where close singularities are put on
one grid point, and the curl reduction moves area between faces. On the shared meshes the first
map lands 0 to 9 % short at 1000 to 1500 quads (coarse maps lose relatively more).
:func:`quads_for_count` calibrates: when the first extraction is off by more than ``tolerance``,
it scales the edge length by ``sqrt(got / asked)`` (the count goes with ``1 / h**2``; later the
secant through the last two tries, :func:`next_edge_length`), maps and extracts again, at most
``reruns`` times and only while the time limit leaves room for another try, and keeps the best
try (:func:`try_rank`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.progress import Deadline
from crosslift.quad.extract import extract_quads
from crosslift.quad.quadmesh import QuadMesh
from crosslift.quad.seamless import SIZE_UNIFORMITY, Parameterization, parameterize
from crosslift.quad.size import target_edge_length

__all__ = ["COUNT_TOLERANCE", "COUNT_RERUNS", "COUNT_ACCEPT", "count_error", "next_edge_length", "try_rank",
           "quads_for_count", "calibrate_count", "count_line", "map_and_quads"]

# a rerun is made when the count is off by more than this (the promise is 5 %, and a rescaled map
# lands within a few percent of its own prediction, so a try that triggers no rerun and a
# rescaled one are both inside 5 %). A rerun costs a whole map, so a tighter threshold doubled
# the quad stage of a large scan that was only a little short (CHANGELOG.md, session 4)
COUNT_TOLERANCE = 0.04
# at most this many reruns: the count is a noisy step function of the edge length at coarse sizes,
# and the third rerun is the first that can interpolate inside a bracket found by the first two
COUNT_RERUNS = 3
# the error the issue accepts: a try within it and without inverted quads beats a closer count
COUNT_ACCEPT = 0.05


#: the shares of the size uniformity that broken quads are made again with, in turn
#: (:func:`map_and_quads`): a little less even first, the curl reduction's sizes last
FALLBACK_SHARES = (1.0, 0.9, 0.5, 0.0)


def count_line(record: dict) -> str:
    """One line of a calibration ``record``: ``"N faces for M asked (+x.x %, k tries)"``."""
    k = len(record["tries"])
    return (f"{record['got']} faces for {record['asked']} asked ({100 * record['error']:+.1f} %, "
            f"{k} {'try' if k == 1 else 'tries'})")


def count_error(got: int, asked: int) -> float:
    """Relative error of a quad count, ``(got - asked) / asked``."""
    return (float(got) - float(asked)) / float(asked)


def next_edge_length(tries: list[list], target_quads: int) -> float:
    """The edge length of the next try from the ``[h, quads]`` pairs so far: ``h sqrt(got /
    asked)`` after one (the count goes with ``1 / h**2``), then the secant of ``log quads`` over
    ``log h`` through the last two, its slope kept within [-4, -1] (the rounding makes the count
    a step function of ``h``, so two close tries can give any slope)."""
    below = [t for t in tries if 0 < t[1] < target_quads]
    above = [t for t in tries if t[1] > target_quads]
    if below and above:
        # the count is bracketed: interpolate (log-log) between the closest try on either side.
        # The rounding makes the count a noisy step function of h (a smaller h may even give
        # fewer quads), so a secant through the last two can leave a bracket it had found
        # of tries with the same count, the one nearest the other side (a tie on the count would
        # otherwise give the same edge length, and the same map, again)
        hb, gb = max(below, key=lambda t: (t[1], -t[0]))
        ha, ga = min(above, key=lambda t: (t[1], -t[0]))
        if gb != ga and hb != ha:
            t = np.log(target_quads / gb) / np.log(ga / gb)
            return float(np.exp(np.log(hb) + float(np.clip(t, 0.1, 0.9)) * np.log(ha / hb)))
        return float(np.sqrt(ha * hb))
    h, got = tries[-1]
    slope = -2.0
    if len(tries) > 1:
        (h0, g0), (h1, g1) = tries[-2], tries[-1]
        if h0 != h1 and g0 > 0 and g1 > 0:
            slope = float(np.clip(np.log(g1 / g0) / np.log(h1 / h0), -4.0, -1.0))
    return float(h * (target_quads / got) ** (1.0 / slope))


def try_rank(q: QuadMesh, target_quads: int, accept: float = COUNT_ACCEPT) -> tuple:
    """Sort key of a try (smaller is better): within ``accept`` of the count first, then without
    inverted quads (the maps of two edge lengths differ in their rounding, and one may fold a
    quad the other does not), then the closest count."""
    err = abs(count_error(len(q.Q), target_quads))
    inverted = bool(len(q.Q)) and float(np.min(face_scaled_jacobian(q.Vq, q.Q))) <= 0
    return (err > accept, inverted, err)


def quads_for_count(V: np.ndarray, F: np.ndarray, power: np.ndarray, target_quads: int, h: float | None = None,
                    deadline: Deadline | None = None, tolerance: float = COUNT_TOLERANCE, reruns: int = COUNT_RERUNS,
                    extract_options: dict | None = None, **param_options: Any) -> tuple[Parameterization, QuadMesh,
                    dict]:
    """Map and extract ``target_quads`` quads, rescaling the edge length until the count is
    within ``tolerance`` (see the module docstring).

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    power : (m,) complex128
    target_quads : int
        The count asked for.
    h : float, optional
        First edge length (default ``sqrt(A / target_quads)``, :func:`target_edge_length`).
    deadline : Deadline, optional
        Shared time limit; a rerun starts only when the time left holds one more try of the
        length of the longest so far.
    tolerance, reruns : the rerun trigger and the most reruns (0: one try, no calibration)
    extract_options : dict, keyword arguments of :func:`crosslift.quad.extract.extract_quads`
    **param_options : keyword arguments of :func:`crosslift.quad.seamless.parameterize`

    Returns
    -------
    (Parameterization, QuadMesh, record)
        The best try (:func:`try_rank`: within 5 % and without inverted quads, then the closest);
        ``record`` (also in ``param.diagnostics["count"]``)
        holds ``asked``, ``got``, ``error`` and the ``tries`` as ``[h, quads]`` pairs.
    """
    deadline = deadline or Deadline(param_options.pop("time_limit", None))
    param_options.pop("target_quads", None)
    param_options.pop("scale", None)
    h = float(target_edge_length(V, F, target_quads=target_quads) if h is None else h)

    def make(edge):
        # only the try kept is improved (extract_quads' defer_improvement; calibrate_count)
        return map_and_quads(V, F, power, deadline, {**(extract_options or {}), "defer_improvement": True},
                             h=edge, **param_options)

    return calibrate_count(make, target_quads, h, deadline, tolerance, reruns)


def map_and_quads(V: np.ndarray, F: np.ndarray, power: np.ndarray, deadline: Deadline | None = None,
                  extract_options: dict | None = None, **param_options: Any) -> tuple[Parameterization, QuadMesh]:
    """:func:`crosslift.quad.seamless.parameterize` and :func:`crosslift.quad.extract.extract_quads`;
    where even sizes (``size_uniformity`` > 0) give quads that are broken (holes, not pure quad
    or not manifold), the map is made again at the shares :data:`FALLBACK_SHARES` of the size
    uniformity (the last 0: the curl reduction's sizes), and the first unbroken result (else
    the last) is returned.

    Even sizes ask for targets further from integrable; now and then the rounding folds the map
    where the extraction then leaves a hole (at 5000 quads cow has one at 1, none at 0.9;
    fertility at scale 16 at 1 and 0.9, none at 0.5).
    ``param.diagnostics["even_sizes"]["share"]`` says which size uniformity was kept.
    """
    u = float(param_options.pop("size_uniformity", SIZE_UNIFORMITY))
    param = q = None
    for share in fallback_shares(u, param_options.get("curl_reduction", True)):
        param = parameterize(V, F, power, deadline=deadline, size_uniformity=share, **param_options)
        q = extract_quads(param, deadline=deadline, **(extract_options or {}))
        if not is_broken(q):
            break
    assert param is not None and q is not None  # fallback_shares is never empty
    return param, q


def fallback_shares(size_uniformity: float, curl_reduction: bool = True) -> list[float]:
    """The size uniformities :func:`map_and_quads` tries in turn: ``size_uniformity`` times
    :data:`FALLBACK_SHARES` where even sizes are asked (and the curl reduction is on), else
    ``size_uniformity`` alone."""
    u = float(size_uniformity)
    return [u * f for f in FALLBACK_SHARES] if u > 0 and curl_reduction else [u]


def is_broken(q: QuadMesh) -> bool:
    """Whether extracted quads are broken (holes, not pure quad or not manifold); no quads at
    all are not broken here (a mesh too coarse for the size: the caller says so)."""
    return bool(len(q.Q)) and not (q.is_pure_quad and q.is_manifold and not q.has_holes)


def _finished(entry: list) -> Any:
    """The improved quads of a try ``[param, quads]`` (improved once, in place)."""
    q = entry[1]
    if getattr(q, "finish", None) is not None:
        entry[1] = q.finish()
    return entry[1]


def _inverted(entry: list) -> bool:
    """Whether the (improved) quads of a try have an inverted quad (:func:`try_rank`)."""
    return try_rank(_finished(entry), 1)[1]


def _best_try(made: list[list], target_quads: int) -> tuple[Any, Any]:
    """``(param, quads)`` of the try :func:`try_rank` puts first (the earliest on a tie), improving
    only the tries that decides: by the count first (within ``COUNT_ACCEPT``, then the error),
    the first of them without inverted quads, else the first."""
    def count_key(i):
        err = abs(count_error(len(made[i][1].Q), target_quads))
        return (err > COUNT_ACCEPT, err, i)

    order = sorted(range(len(made)), key=count_key)
    group = [i for i in order if count_key(i)[0] == count_key(order[0])[0]]
    pick = next((i for i in group if not _inverted(made[i])), group[0])
    _finished(made[pick])
    return made[pick][0], made[pick][1]


def calibrate_count(make: Callable[[float], tuple[Any, Any]], target_quads: int, h: float,
                    deadline: Deadline | None = None, tolerance: float = COUNT_TOLERANCE,
                    reruns: int = COUNT_RERUNS) -> tuple[Any, Any, dict]:
    """The loop of :func:`quads_for_count` around any quad maker: ``make(h)`` returns
    ``(param, quads)`` for an edge length ``h`` (one map and extraction, or the mirrored halves
    of ``--symmetry``). Returns ``(param, quads, record)`` as :func:`quads_for_count`."""
    tries: list[list] = []
    made: list[list] = []  # [param, quads] of every try; quads with ``finish`` set are not improved yet
    longest = 0.0
    for attempt in range(int(reruns) + 1):
        t0 = time.perf_counter()
        param, q = make(h)
        longest = max(longest, time.perf_counter() - t0)
        got = len(q.Q)
        tries.append([h, got])
        made.append([param, q])
        # a count within the tolerance ends it, unless that map folded a quad
        if (got == 0 or (abs(count_error(got, target_quads)) <= tolerance and not _inverted(made[-1]))
                or attempt == reruns):
            break
        if (deadline is not None and deadline.limit is not None
                and deadline.limit - (time.perf_counter() - deadline.t0) < 1.5 * longest):
            break  # no room for another try: the best so far
        h = next_edge_length(tries, target_quads)
    param, q = _best_try(made, target_quads)
    got = len(q.Q)
    record = {"asked": int(target_quads), "got": int(got), "error": count_error(got, target_quads),
              "tries": tries, "tolerance": tolerance}
    param.diagnostics["count"] = record
    q.diagnostics["count"] = record
    return param, q, record
