"""Alignment of a cross field with a reference quad layout (the measure of the CrossLift core).

For every triangle face, the reference cross ``r`` comes from the nearest face of the reference
quad (or polygon) mesh: its two edge directions ``e1`` (first to second side) and ``e2`` (across)
as unit complex numbers in the triangle's tangent basis, combined as
``r = normalise(e1^4 + e2^4)`` (robust to a non-orthogonal quad). The face's error is the 4-RoSy
angle ``|arg(d^4 conj(r))| / 4`` in degrees (0..45).
"""

from __future__ import annotations

from dataclasses import dataclass

import igl
import numpy as np

from crosslift.core.geometry import face_areas, tangent_basis, to_complex


def _polygon_axes(Vq, polys):
    """Two edge axes per polygon: mean of the 'horizontal' and of the 'vertical' sides.

    For a quad (a, b, c, d): e1 = (b - a) + (c - d), e2 = (d - a) + (c - b). Other polygons use
    their first edge and the edge after it.
    """
    sizes = np.array([len(p) for p in polys])
    first3 = np.array([list(p[:3]) for p in polys], dtype=np.int64)
    P0, P1, P2 = Vq[first3[:, 0]], Vq[first3[:, 1]], Vq[first3[:, 2]]
    e1, e2 = P1 - P0, P2 - P1
    q = np.flatnonzero(sizes == 4)
    if len(q):
        Q = np.array([polys[i] for i in q], dtype=np.int64)
        A, B, C, D = (Vq[Q[:, k]] for k in range(4))
        e1[q] = (B - A) + (C - D)
        e2[q] = (D - A) + (C - B)
    return e1, e2


def nearest_polygon(V, F, Vq, polys) -> np.ndarray:
    """(m,) int64: the reference polygon nearest each triangle's centroid."""
    polys = [list(p) for p in polys]
    # fan-triangulate the reference to find, per triangle centroid, the nearest polygon
    tris, owner = [], []
    for i, p in enumerate(polys):
        for k in range(1, len(p) - 1):
            tris.append((p[0], p[k], p[k + 1]))
            owner.append(i)
    c = V[F].mean(axis=1)
    _, tri_id, _ = igl.point_mesh_squared_distance(c, np.asarray(Vq, dtype=np.float64),
                                                   np.asarray(tris, dtype=np.int64))
    return np.asarray(owner, dtype=np.int64)[tri_id]


def _reference_axes(V, F, Vq, polys, poly=None):
    polys = [list(p) for p in polys]
    if poly is None:
        poly = nearest_polygon(V, F, Vq, polys)
    e1, e2 = _polygon_axes(np.asarray(Vq, dtype=np.float64), polys)
    bx, by, _ = tangent_basis(V, F)
    z1 = to_complex(e1[poly], bx, by)
    z2 = to_complex(e2[poly], bx, by)
    z1 /= np.maximum(np.abs(z1), 1e-300)
    z2 /= np.maximum(np.abs(z2), 1e-300)
    return z1, z2


def reference_power_field(V, F, Vq, polys, n: int = 4, poly=None) -> np.ndarray:
    """Unit reference power field (m,) complex of a triangle mesh from a polygon mesh.

    Parameters
    ----------
    V, F : the triangle mesh
    Vq : (k, 3) float64 reference vertices
    polys : list of index sequences, or (q, 4) int array of quads
    poly : (m,) int, optional
        :func:`nearest_polygon` when already known.
    """
    z1, z2 = _reference_axes(V, F, Vq, polys, poly)
    r = z1**n + z2**n
    return r / np.maximum(np.abs(r), 1e-300)


def layout_floor(V, F, Vq, polys, n: int = 4, poly=None) -> np.ndarray:
    """Per-face skew of the layout (degrees): a quad whose sides meet at ``90 + d`` degrees has
    each side ``|d| / 2`` from its reference cross (the 4-RoSy bisector of the two), so a field
    that follows one family of lines exactly is that far from the reference, (m,) float64."""
    z1, z2 = _reference_axes(V, F, Vq, polys, poly)
    r = z1**n + z2**n
    r = r / np.maximum(np.abs(r), 1e-300)
    return alignment_errors(z1**n, r, n)


def alignment_errors(power: np.ndarray, reference: np.ndarray, n: int = 4) -> np.ndarray:
    """Per-face 4-RoSy angle error in degrees, (m,) float64 in [0, 180/n]."""
    return np.degrees(np.abs(np.angle(power * np.conj(reference))) / n)


@dataclass
class AlignmentSummary:
    mean: float
    median: float
    p90: float
    above15: float

    def row(self) -> list[str]:
        return [f"{self.mean:.2f}", f"{self.median:.2f}", f"{self.p90:.2f}", f"{100 * self.above15:.1f}%"]


def _weighted_quantile(x, w, q):
    order = np.argsort(x)
    cw = np.cumsum(w[order])
    return float(x[order][np.searchsorted(cw, q * cw[-1])])


def summarize_alignment(V, F, errors_deg: np.ndarray) -> AlignmentSummary:
    """Area-weighted mean, median, 90th percentile and share of area above 15 degrees."""
    a = face_areas(V, F)
    return AlignmentSummary(float(np.average(errors_deg, weights=a)), _weighted_quantile(errors_deg, a, 0.5),
                            _weighted_quantile(errors_deg, a, 0.9),
                            float(a[errors_deg > 15].sum() / a.sum()))
