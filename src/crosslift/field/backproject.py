"""Back-projection of image directions to face tangent planes (CrossLift Sec. 3.3).

For a pixel seeing point ``p`` (camera coordinates ``(x, y, z)``) of face ``f``, the image of a
tangent vector ``B_f g`` is ``J_p R B_f g`` with the perspective Jacobian

    J_p = [[fx / z, 0, -fx x / z^2], [0, fy / z, -fy y / z^2]]

and ``R`` the rotation of ``M_WtoC`` (directions ignore the translation). So
``G_tan = (J_p R B_f)^-1 G_img`` (eq. unproj), a 2 x 2 solve per pixel, done for all pixels at
once. Each kept pixel becomes a constraint with the Gaussian weight
``w_c = exp(-d_p^2 / (2 sigma_f^2))`` (eq. wc1): ``d_p`` the distance of ``p`` from the face
centroid, ``sigma_f`` the distance of the face's farthest vertex from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crosslift.core.geometry import Basis, tangent_basis
from crosslift.field.directions import ImageDirections
from crosslift.views.cameras import Camera
from crosslift.views.raycast import ViewRaster


@dataclass
class BackProjected:
    """Back-projected directions of one guidance image.

    Attributes
    ----------
    faces : (k,) int64
    tangent : (k,) complex128
        Unit tangent directions in the face bases (``G_tan`` normalised).
    weights : (k,) float64
        ``w_c`` of eq. wc1.
    pixels : (k, 2) int64
        (row, column) of each constraint.
    """

    faces: np.ndarray
    tangent: np.ndarray
    weights: np.ndarray
    pixels: np.ndarray

    def __len__(self) -> int:
        return len(self.faces)


def _jacobian_times_basis(camera, points, bx, by):
    """(k, 2, 2) matrices ``J_p R B_f`` for world points (k, 3) with bases (k, 3) each."""
    pc = camera.to_camera(points)
    x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
    R = camera.R
    # tangent basis vectors in camera space
    cbx = bx @ R.T
    cby = by @ R.T
    out = np.empty((len(points), 2, 2))
    for col, b in enumerate((cbx, cby)):
        out[:, 0, col] = camera.fx * (b[:, 0] / z - x * b[:, 2] / z**2)
        out[:, 1, col] = camera.fy * (b[:, 1] / z - y * b[:, 2] / z**2)
    return out


def project_tangent(camera: Camera, points: np.ndarray, faces: np.ndarray, tangent: np.ndarray, V: np.ndarray,
                    F: np.ndarray, basis: Basis | None = None) -> np.ndarray:
    """Image direction (complex, pixel axes) of tangent directions ``tangent`` (k,) complex of
    ``faces`` at world ``points``: the forward map ``J_p R B_f``, for tests and pictures."""
    bx, by, _ = basis if basis is not None else tangent_basis(V, F)
    A = _jacobian_times_basis(camera, points, bx[faces], by[faces])
    g = np.stack([tangent.real, tangent.imag], axis=1)
    img = np.einsum("kij,kj->ki", A, g)
    return img[:, 0] + 1j * img[:, 1]


def gaussian_weights(V: np.ndarray, F: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``w_c = exp(-d_p^2 / (2 sigma_f^2))`` (CrossLift eq. wc1), (k,) float64."""
    tri = V[F[faces]]
    c = tri.mean(axis=1)
    d2 = np.sum((points - c) ** 2, axis=1)
    s2 = np.max(np.sum((tri - c[:, None, :]) ** 2, axis=2), axis=1)
    return np.exp(-d2 / (2.0 * np.maximum(s2, 1e-300)))


def back_project(V: np.ndarray, F: np.ndarray, raster: ViewRaster, directions: ImageDirections,
                 basis: Basis | None = None, min_conditioning: float = 1e-3,
                 pixel_weights: np.ndarray | None = None) -> BackProjected:
    """Back-project the kept directions of one view to the tangent planes of the faces they hit.

    Parameters
    ----------
    V, F : mesh arrays
    raster : crosslift.views.raycast.ViewRaster
    directions : crosslift.field.directions.ImageDirections
    basis : tuple (bx, by, n), optional
        Precomputed :func:`crosslift.core.geometry.tangent_basis`.
    min_conditioning : float
        Pixels whose 2 x 2 map is nearly singular (the face seen edge-on: ratio of its singular
        values below this) are dropped, since any image direction maps to the same tangent
        direction there.
    pixel_weights : (H, W) float, optional
        A factor on every pixel's ``w_c`` (:func:`crosslift.field.directions.family_weights`).

    Returns
    -------
    BackProjected
    """
    bx, by, _ = basis if basis is not None else tangent_basis(V, F)
    rows, cols = np.nonzero(directions.mask)
    faces = raster.face_id[rows, cols]
    ok = faces >= 0
    rows, cols, faces = rows[ok], cols[ok], faces[ok]
    points = raster.position[rows, cols]
    A = _jacobian_times_basis(raster.camera, points, bx[faces], by[faces])
    g_img = directions.directions[rows, cols]
    # closed-form inverse of the 2x2 maps
    a, b, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
    det = a * d - b * c
    fro2 = a * a + b * b + c * c + d * d
    # sigma_min / sigma_max = 2|det| / (fro2 + sqrt(fro2^2 - 4 det^2)) >= ... use |det| / fro2
    good = np.abs(det) > min_conditioning * fro2
    gu, gv = g_img.real, g_img.imag
    tx = np.where(good, (d * gu - b * gv) / np.where(good, det, 1), 0)
    ty = np.where(good, (-c * gu + a * gv) / np.where(good, det, 1), 0)
    t = tx + 1j * ty
    mag = np.abs(t)
    good &= mag > 0
    t = t[good] / mag[good]
    faces, points = faces[good], points[good]
    w = gaussian_weights(V, F, faces, points)
    rr, cc = rows[good], cols[good]
    if pixel_weights is not None:
        w = w * np.asarray(pixel_weights, dtype=np.float64)[rr, cc]
    return BackProjected(faces.astype(np.int64), t, w, np.stack([rr, cc], axis=1))
