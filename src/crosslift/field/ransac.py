"""field.ransac."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from crosslift.errors import CrossLiftWarning
from crosslift.field.multi_view import MultiViewResult, multi_view_field, view_weights
from crosslift.field.per_view import ViewField
from crosslift.field.power_field import PowerFieldSolver, rosy_angle_difference


@dataclass
class RansacResult:
    field: MultiViewResult
    inliers: list
    errors_deg: dict
    iterations_run: int
    fallback: bool = False


def _view_error_deg(solver, vf: ViewField, model: np.ndarray, support=None,
                    min_overlap: float = 0.02) -> float:
    """Mean 4-RoSy angle between a view's crosses and a model field, weighted by the view's
    ``w_view`` times the model's ``support`` (per face, the best ``w_view`` among the views the
    model was solved from): where the model's views see the surface badly the model is mostly
    smooth interpolation, and a view must not be blamed for the subset's blind spots.

    Returns NaN when the overlap (weighted share of the view's faces the model supports) is
    below ``min_overlap``: such a view can be neither confirmed nor refuted.
    """
    w = view_weights(solver, vf)
    total = float(w[vf.defined].sum())
    if support is not None:
        w = w * support
    idx = np.flatnonzero(vf.defined & (w > 0))
    if len(idx) == 0 or total == 0 or w[idx].sum() < min_overlap * total:
        return float("nan")
    ang = rosy_angle_difference(vf.field[idx], model[idx], solver.n)
    return float(np.degrees(np.average(ang, weights=w[idx])))


def _support(solver, view_fields, ids) -> np.ndarray:
    sup = np.zeros(solver.m)
    for i in ids:
        sup = np.maximum(sup, view_weights(solver, view_fields[i]))
    return sup


def ransac_views(solver: PowerFieldSolver, view_fields: list[ViewField], iterations: int = 20,
                 subset_size: int | None = None, threshold_deg: float = 20.0,
                 min_inliers: int | None = None, seed: int = 0, select: str = "loo",
                 **solve_kw: Any) -> RansacResult:
    """View RANSAC (CrossLift appendix): keep the views that agree.

    Each iteration solves the multi-view field on a random subset of ``subset_size`` views
    (default: half the views, at least 2) and counts as inliers the views whose mean angle to
    that model is below ``threshold_deg`` (measured where the subset sees the surface, see
    ``_view_error_deg``). When there are at least ``min_inliers`` (default: half the views, at
    least 2), the inliers are re-solved and the set is scored:

    * ``select="error"`` (the paper's rule): the mean of the inliers' errors against their own
      field; the lowest wins;
    * ``select="loo"`` (default): the mean leave-one-out error, each inlier against the field of
      the other inliers.

    We measured the paper's rule to favour small inlier sets (a field solved on fewer views fits
    them better whatever their quality), dropping good views: on the horse with line dropout it
    kept half of the views and made the alignment error worse (``benchmarks/alignment.py``). The
    leave-one-out score has no such bias and still rejects a view that disagrees with the rest.
    A view that no other view sees enough of to judge stays in. If no iteration finds enough
    inliers the field of all views is returned with ``fallback=True``.
    """
    if select not in ("loo", "error"):
        raise ValueError(f"select must be 'loo' or 'error', got {select!r}")
    usable = [i for i, vf in enumerate(view_fields) if vf.defined.any()]
    if subset_size is None:
        subset_size = max(2, len(usable) // 2)
    if min_inliers is None:
        min_inliers = max(2, (len(usable) + 1) // 2)
    rng = np.random.default_rng(seed)
    scored: dict = {}

    def score(inl):
        key = tuple(inl)
        if key not in scored:
            final = multi_view_field(solver, [view_fields[i] for i in inl], **solve_kw)
            if select == "error":
                val = np.nanmean([_view_error_deg(solver, view_fields[i], final.field) for i in inl])
            else:
                errs = []
                for i in inl:
                    rest = [j for j in inl if j != i]
                    loo = multi_view_field(solver, [view_fields[j] for j in rest], **solve_kw).field
                    errs.append(_view_error_deg(solver, view_fields[i], loo, _support(solver, view_fields, rest)))
                val = np.nanmean(errs) if np.any(np.isfinite(errs)) else 0.0
            scored[key] = (float(val), final)
        return scored[key]

    best = None
    for _ in range(iterations):
        if len(usable) < max(subset_size, min_inliers):
            break
        subset = sorted(rng.choice(usable, size=subset_size, replace=False).tolist())
        model = multi_view_field(solver, [view_fields[i] for i in subset], **solve_kw).field
        sup = _support(solver, view_fields, subset)
        err = {i: _view_error_deg(solver, view_fields[i], model, sup) for i in usable}
        # a view the subset cannot judge (no overlap: NaN) is kept; only disagreement removes one
        inl = [i for i in usable if not err[i] >= threshold_deg]
        if len(inl) < min_inliers:
            continue
        val, final = score(inl)
        if best is None or val < best[0]:
            best = (val, final, inl)
    if best is None:
        warnings.warn("view RANSAC found no consistent set of views; using all views", CrossLiftWarning, stacklevel=2)
        final = multi_view_field(solver, view_fields, **solve_kw)
        errs = {i: _view_error_deg(solver, view_fields[i], final.field) for i in usable}
        return RansacResult(final, usable, errs, iterations, fallback=True)
    errs = {i: _view_error_deg(solver, view_fields[i], best[1].field) for i in usable}
    return RansacResult(best[1], best[2], errs, iterations)
