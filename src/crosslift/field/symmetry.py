"""Mirror-symmetric cross fields (``--symmetry``): the guidance of both sides merged.

A cross is a set of four tangent directions, so its mirror image is well defined without a
choice of orientation: one direction ``d`` of the cross is reflected (``R d = d - 2 (d . n) n``),
put into the tangent plane of the face it lands on and raised to the fourth power there. (The
reflection reverses the orientation of the face frames, which a 4-RoSy power ``u^4`` in a frame
would need handled; going through a world direction avoids it.) Averaging a face's power with
the mirrored power of the face under its mirror image gives a field that is symmetric up to the
triangulation; where the two are 45 degrees apart they cancel and the face keeps its own cross.
"""

from __future__ import annotations

import numpy as np

from crosslift.core.geometry import field_directions, tangent_basis, to_complex
from crosslift.mesh.symmetry import (
    HalfMesh,
    closest_points,
    reflect_points,
    reflect_vectors,
)

__all__ = ["half_field", "merge_mirrored", "mirrored_power", "symmetric_field"]


def _power_in(D, bx, by, nrm, n: int):
    """Unit power (k,) of world directions ``D`` (k, 3) put into the tangent planes ``(bx, by)``."""
    D = D - np.einsum("ij,ij->i", D, nrm)[:, None] * nrm
    z = to_complex(D, bx, by)
    mag = np.abs(z)
    z = np.divide(z, mag, out=np.ones_like(z), where=mag > 1e-300)
    return z**n


def mirrored_power(V: np.ndarray, F: np.ndarray, power: np.ndarray, point: np.ndarray, normal: np.ndarray,
                   Vt: np.ndarray, Ft: np.ndarray, n: int = 4) -> np.ndarray:
    """The mirror image of the field ``power`` of ``(V, F)`` on the faces of ``(Vt, Ft)``.

    Parameters
    ----------
    V : (n, 3) float64, F : (m, 3) int64, power : (m,) complex128 unit power field
    point, normal : (3,) float64 the mirror plane
    Vt, Ft : the target mesh (may be ``(V, F)`` itself, or a part of the same surface)

    Returns
    -------
    (m_t,) complex128 unit power values in the frames of :func:`tangent_basis` of ``(Vt, Ft)``:
    at each target face, the cross of the source face closest to its centroid's mirror image,
    mirrored.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    Vt = np.asarray(Vt, dtype=np.float64)
    Ft = np.asarray(Ft, dtype=np.int64)
    _, src, _ = closest_points(V, F, reflect_points(Vt[Ft].mean(1), point, normal))
    d = field_directions(V, F, np.asarray(power, dtype=np.complex128), n)[src]
    return _power_in(reflect_vectors(d, normal), *tangent_basis(Vt, Ft), n)


def merge_mirrored(own: np.ndarray, mirrored: np.ndarray) -> np.ndarray:
    """Normalised mean of two unit power fields; a face where they cancel (crosses 45 degrees
    apart: no symmetric cross is closer to one than to the other) keeps ``own``."""
    own = np.asarray(own, dtype=np.complex128)
    acc = 0.5 * (own + np.asarray(mirrored, dtype=np.complex128))
    mag = np.abs(acc)
    return np.where(mag > 1e-6, acc / np.maximum(mag, 1e-300), own)


def symmetric_field(V: np.ndarray, F: np.ndarray, power: np.ndarray, point: np.ndarray, normal: np.ndarray,
                    n: int = 4) -> np.ndarray:
    """(m,) complex128: the field of ``(V, F)`` merged with its own mirror image."""
    return merge_mirrored(power, mirrored_power(V, F, power, point, normal, V, F, n))


def half_field(V: np.ndarray, F: np.ndarray, power: np.ndarray, half: HalfMesh, point: np.ndarray, normal: np.ndarray,
               n: int = 4) -> np.ndarray:
    """The symmetric field on the faces of the cut half (:func:`crosslift.mesh.symmetry.cut_along_plane`).

    A triangle of the half lies in its input face (``half.parent``), so its own cross is the
    parent's, put into its frame; the mirrored one comes from the face under its mirror image.
    The alignment with the plane is left to the seamless parameterization, which turns the field
    to every boundary edge (:func:`crosslift.quad.prepare.align_to_boundary`), the plane included.

    Returns
    -------
    (m_h,) complex128 unit power values in the half's face frames
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    power = np.asarray(power, dtype=np.complex128)
    d = field_directions(V, F, power, n)[half.parent]
    own = _power_in(d, *tangent_basis(half.V, half.F), n)
    return merge_mirrored(own, mirrored_power(V, F, power, point, normal, half.V, half.F, n))
