"""The two-stage interpolation of CrossLift (Sec. 3.5 and 3.6), its ablation variants
(Sec. "Interpolation Ablation") and view RANSAC (appendix).

Stage 1, :func:`per_view_field`: for every guidance image ``b``, a power-field solve with the
constraints ``(G_tan)^4`` and weights ``w_c`` of its back-projected pixels; edges touching faces
that view does not see are cut out of E_s, so the result ``F^b`` lives on the visible faces.

Stage 2, :func:`multi_view_field`: all ``F^b`` as constraints with ``w_c = w_coh * w_view``,
``w_view = (l_b . N_f)^2`` and the per-face multi-view coherence
``w_coh_f = |sum_c w_view_c F*_c| / sum_c w_view_c``; the unit result covers every face, the
unseen ones too, through the smoothness term.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .fields import PowerFieldResult, PowerFieldSolver, rosy_angle_difference

__all__ = ["ViewField", "per_view_field", "view_weights", "multi_view_field",
           "MultiViewResult", "single_solve_field", "image_space_view_field", "ransac_views",
           "RansacResult"]


@dataclass
class ViewField:
    """Per-view cross field ``F^b``.

    Attributes
    ----------
    field : (m,) complex128, unit power values on ``defined`` faces, 0 elsewhere
    defined : (m,) bool
    camera_position : (3,) float64
    view : int
        Index of the view (camera) the guidance image belongs to.
    n_constraints : int
    """

    field: np.ndarray
    defined: np.ndarray
    camera_position: np.ndarray
    view: int
    n_constraints: int = 0
    visible: np.ndarray | None = None


def _constrained_components(solver: PowerFieldSolver, active, edge_keep, faces) -> np.ndarray:
    """(m,) bool: active faces in a component (through kept edges) holding a constraint."""
    m = solver.m
    keep = edge_keep & active[solver.f] & active[solver.g]
    g = sp.coo_matrix((np.ones(keep.sum()), (solver.f[keep], solver.g[keep])), shape=(m, m))
    _, comp = connected_components(g, directed=False)
    has = np.zeros(comp.max() + 1, dtype=bool)
    has[comp[faces]] = True
    return active & has[comp]


def per_view_field(solver: PowerFieldSolver, visible: np.ndarray, bp, camera_position, view: int = 0,
                   lambda_s: float = 1.0, lambda_c: float = 1.0) -> ViewField:
    """Stage 1 for one guidance image (CrossLift Sec. 3.5).

    Parameters
    ----------
    solver : PowerFieldSolver
        Smoothness operator of the mesh (shared by all views).
    visible : (m,) bool
        Faces the view sees.
    bp : crosslift.backproject.BackProjected
    """
    m = solver.m
    n = solver.n
    if len(bp) == 0:
        return ViewField(np.zeros(m, complex), np.zeros(m, bool), np.asarray(camera_position), view, 0, visible)
    # edges touching a non-visible face are left out of E_s (the paper); with ``active`` the
    # non-visible faces take no part at all
    keep = visible[solver.f] & visible[solver.g]
    defined = _constrained_components(solver, visible, keep, bp.faces)
    res = solver.solve(bp.faces, bp.tangent**n, bp.weights, lambda_s=lambda_s, lambda_c=lambda_c,
                       edge_mask=~keep, active=defined)
    return ViewField(res.field * defined, defined, np.asarray(camera_position, dtype=np.float64), view,
                     len(bp), visible)


def view_weights(solver: PowerFieldSolver, vf: ViewField) -> np.ndarray:
    """``w_view = (l_b . N_f)^2`` on the faces where ``F^b`` is defined, (m,) float64.

    ``l_b`` is taken per face as the unit vector from the face centroid towards the camera
    centre, which is what "the look-at vector pointing towards the camera" means under
    perspective (for an orthographic camera it is the constant viewing direction).
    """
    c = solver.V[solver.F].mean(axis=1)
    l = vf.camera_position[None, :] - c
    l /= np.linalg.norm(l, axis=1, keepdims=True)
    w = np.einsum("ij,ij->i", l, solver.normals) ** 2
    return np.where(vf.defined, w, 0.0)


@dataclass
class MultiViewResult:
    """Final field of the multi-view solve.

    Attributes
    ----------
    field : (m,) complex128 unit power field on every face
    result : PowerFieldResult
    coherence : (m,) float64 per-face multi-view coherence ``w_coh`` (0 where no view)
    coverage : float
        Share of faces with at least one view constraint.
    """

    field: np.ndarray
    result: PowerFieldResult
    coherence: np.ndarray
    coverage: float
    views_used: list = field(default_factory=list)


def _multi_view_constraints(solver, view_fields):
    m = solver.m
    faces, values, wview = [], [], []
    for vf in view_fields:
        w = view_weights(solver, vf)
        idx = np.flatnonzero(vf.defined & (w > 0))
        faces.append(idx)
        values.append(vf.field[idx])
        wview.append(w[idx])
    if not faces:
        return np.zeros(0, np.int64), np.zeros(0, complex), np.zeros(0), np.zeros(m)
    faces = np.concatenate(faces)
    values = np.concatenate(values)
    wview = np.concatenate(wview)
    num = np.zeros(m, dtype=np.complex128)
    np.add.at(num, faces, wview * values)
    den = np.bincount(faces, weights=wview, minlength=m)
    coh = np.divide(np.abs(num), den, out=np.zeros(m), where=den > 0)
    return faces, values, wview, coh


def multi_view_field(solver: PowerFieldSolver, view_fields: list[ViewField], lambda_s: float = 1.0,
                     lambda_c: float = 1.0, hard_faces=None, hard_values=None) -> MultiViewResult:
    """Stage 2 (CrossLift Sec. 3.6): one unit cross field from all per-view fields."""
    faces, values, wview, coh = _multi_view_constraints(solver, view_fields)
    w = coh[faces] * wview
    keep = w > 0
    res = solver.solve(faces[keep], values[keep], w[keep], lambda_s=lambda_s, lambda_c=lambda_c,
                       hard_faces=hard_faces, hard_values=hard_values)
    covered = np.zeros(solver.m, dtype=bool)
    covered[faces] = True
    return MultiViewResult(res.field, res, coh, float(covered.mean()), [vf.view for vf in view_fields])


# ---------------------------------------------------------------------------- ablations


def single_solve_field(solver: PowerFieldSolver, bps, lambda_s: float = 1.0, lambda_c: float = 1.0,
                       hard_faces=None, hard_values=None) -> PowerFieldResult:
    """Ablation "Multi-view solve": every back-projected pixel of every view as a constraint of
    one solve (views with denser lines dominate)."""
    n = solver.n
    faces = np.concatenate([bp.faces for bp in bps]) if bps else np.zeros(0, np.int64)
    vals = np.concatenate([bp.tangent**n for bp in bps]) if bps else np.zeros(0, complex)
    w = np.concatenate([bp.weights for bp in bps]) if bps else np.zeros(0)
    return solver.solve(faces, vals, w, lambda_s=lambda_s, lambda_c=lambda_c,
                        hard_faces=hard_faces, hard_values=hard_values)


def image_space_view_field(solver: PowerFieldSolver, raster, directions, view: int = 0,
                           sigma_px: float = 8.0, basis=None) -> ViewField:
    """Ablation "Image Interpolation": interpolate the 4-RoSy power of the image directions in
    image space (normalised Gaussian convolution of ``d**4`` over the kept pixels, ``sigma_px``
    wide), then give every visible face the 4th root of its mean image power back-projected.

    This treats image-space directions as 4-RoSy, which perspective does not preserve (the
    reason the paper interpolates on the surface); it exists to be measured against that.
    """
    import cv2

    from .backproject import back_project
    from .directions import ImageDirections

    n = solver.n
    mask = directions.mask.astype(np.float64)
    p = directions.directions**n * mask
    k = int(2 * round(3 * sigma_px) + 1)
    num_r = cv2.GaussianBlur(p.real, (k, k), sigma_px)
    num_i = cv2.GaussianBlur(p.imag, (k, k), sigma_px)
    den = cv2.GaussianBlur(mask, (k, k), sigma_px)
    hit = raster.face_id >= 0
    dense = hit & (den > 1e-3)
    q = np.zeros(hit.shape, dtype=np.complex128)
    q[dense] = (num_r[dense] + 1j * num_i[dense]) / den[dense]
    mag = np.abs(q)
    dense &= mag > 1e-9
    d = np.zeros_like(q)
    d[dense] = np.exp(1j * np.angle(q[dense]) / n)
    dd = ImageDirections(dense, d, mag, np.ones_like(mag), {})
    bp = back_project(solver.V, solver.F, raster, dd, basis=basis)
    m = solver.m
    acc = np.zeros(m, dtype=np.complex128)
    np.add.at(acc, bp.faces, bp.tangent**n)
    defined = np.abs(acc) > 1e-9
    fld = np.zeros(m, dtype=np.complex128)
    fld[defined] = acc[defined] / np.abs(acc[defined])
    return ViewField(fld, defined, raster.camera.position, view, len(bp), raster.visible_faces(m))


# ---------------------------------------------------------------------------- RANSAC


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
                 **solve_kw) -> RansacResult:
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
    them better whatever their quality), dropping good views: on the horse with 30 % line dropout
    it kept 3 of 6 views and made the alignment error 1.6x worse (``benchmarks/alignment.py``). The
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
        warnings.warn("view RANSAC found no consistent set of views; using all views", RuntimeWarning)
        final = multi_view_field(solver, view_fields, **solve_kw)
        errs = {i: _view_error_deg(solver, view_fields[i], final.field) for i in usable}
        return RansacResult(final, usable, errs, iterations, fallback=True)
    errs = {i: _view_error_deg(solver, view_fields[i], best[1].field) for i in usable}
    return RansacResult(best[1], best[2], errs, iterations)
