"""field.per_view."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from crosslift.core.geometry import Basis
from crosslift.field.backproject import BackProjected, back_project
from crosslift.field.directions import ImageDirections
from crosslift.field.power_field import PowerFieldSolver
from crosslift.views.raycast import ViewRaster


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


def per_view_field(solver: PowerFieldSolver, visible: np.ndarray, bp: BackProjected, camera_position: np.ndarray,
                   view: int = 0, lambda_s: float = 1.0, lambda_c: float = 1.0) -> ViewField:
    """Stage 1 for one guidance image (CrossLift Sec. 3.5).

    Parameters
    ----------
    solver : PowerFieldSolver
        Smoothness operator of the mesh (shared by all views).
    visible : (m,) bool
        Faces the view sees.
    bp : crosslift.field.backproject.BackProjected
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


def image_space_view_field(solver: PowerFieldSolver, raster: ViewRaster, directions: ImageDirections, view: int = 0,
                           sigma_px: float = 8.0, basis: Basis | None = None) -> ViewField:
    """Ablation "Image Interpolation": interpolate the 4-RoSy power of the image directions in
    image space (normalised Gaussian convolution of ``d**4`` over the kept pixels, ``sigma_px``
    wide), then give every visible face the 4th root of its mean image power back-projected.

    This treats image-space directions as 4-RoSy, which perspective does not preserve (the
    reason the paper interpolates on the surface); it exists to be measured against that.
    """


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
