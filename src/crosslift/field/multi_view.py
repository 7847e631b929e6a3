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

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from crosslift.field.backproject import BackProjected
from crosslift.field.per_view import ViewField
from crosslift.field.power_field import PowerFieldResult, PowerFieldSolver


def view_weights(solver: PowerFieldSolver, vf: ViewField) -> np.ndarray:
    """``w_view = (l_b . N_f)^2`` on the faces where ``F^b`` is defined, (m,) float64.

    ``l_b`` is taken per face as the unit vector from the face centroid towards the camera
    centre, which is what "the look-at vector pointing towards the camera" means under
    perspective (for an orthographic camera it is the constant viewing direction).
    """
    c = solver.V[solver.F].mean(axis=1)
    look = vf.camera_position[None, :] - c
    look /= np.linalg.norm(look, axis=1, keepdims=True)
    w = np.einsum("ij,ij->i", look, solver.normals) ** 2
    return np.where(vf.defined, w, 0.0)


def best_view_weight(solver: PowerFieldSolver, view_fields: list[ViewField]) -> np.ndarray:
    """(m,) float64: every face's largest ``w_view`` over the per-view fields defined on it, 0 on
    the faces no view guides (the multi-view solve fills those by smoothness alone)."""
    best = np.zeros(solver.m)
    for vf in view_fields:
        np.maximum(best, view_weights(solver, vf), out=best)
    return best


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
    views_used: list = dataclasses.field(default_factory=list)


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
                     lambda_c: float = 1.0, hard_faces: np.ndarray | None = None,
                     hard_values: np.ndarray | None = None) -> MultiViewResult:
    """Stage 2 (CrossLift Sec. 3.6): one unit cross field from all per-view fields."""
    faces, values, wview, coh = _multi_view_constraints(solver, view_fields)
    w = coh[faces] * wview
    keep = w > 0
    res = solver.solve(faces[keep], values[keep], w[keep], lambda_s=lambda_s, lambda_c=lambda_c,
                       hard_faces=hard_faces, hard_values=hard_values)
    covered = np.zeros(solver.m, dtype=bool)
    covered[faces] = True
    return MultiViewResult(res.field, res, coh, float(covered.mean()), [vf.view for vf in view_fields])


def single_solve_field(solver: PowerFieldSolver, bps: Sequence[BackProjected], lambda_s: float = 1.0,
                       lambda_c: float = 1.0, hard_faces: np.ndarray | None = None,
                       hard_values: np.ndarray | None = None) -> PowerFieldResult:
    """Ablation "Multi-view solve": every back-projected pixel of every view as a constraint of
    one solve (views with denser lines dominate)."""
    n = solver.n
    faces = np.concatenate([bp.faces for bp in bps]) if bps else np.zeros(0, np.int64)
    vals = np.concatenate([bp.tangent**n for bp in bps]) if bps else np.zeros(0, complex)
    w = np.concatenate([bp.weights for bp in bps]) if bps else np.zeros(0)
    return solver.solve(faces, vals, w, lambda_s=lambda_s, lambda_c=lambda_c,
                        hard_faces=hard_faces, hard_values=hard_values)
