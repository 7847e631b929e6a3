"""Where the field leaves the drawn edge flow, and why (issue 31).

Every face of the mesh gets the first of these causes that holds for it (a fixed order, the
rule of the table in ``benchmarks/README.md``, "Alignment: causes"):

1. ``weak``: no view sees it well, best ``w_view = (l . N)^2`` below ``weak`` (0.25);
2. ``silhouette``: in its best view the face is closer to a silhouette or depth contour than
   half the structure window, so the direction filters there see the outline too;
3. ``dense``: in its best view the drawn lines of its layout face are closer than the filters
   resolve (:func:`crosslift.field.line_spacing.resolved_spacing`, 10 px for the 11 px window);
4. ``singular``: within one local layout edge of an irregular vertex of the layout (interior
   valence other than 4, boundary other than 3), where the layout itself turns and its quads
   are skewed: no orthogonal cross follows them closely;
5. ``thin``: on a part thinner (shape diameter) than one filter window in pixels of its best
   view: every view that sees the part edge-on draws both its sides and its outline into one
   window;
6. ``other``: none of these (well seen, resolved, regular layout).

The first cause wins because the earlier ones are about whether any guidance reaches the face at
all, the later about how good it is. Besides, each cause's area where it holds at all (overlaps
counted) is reported. The functions are pure array code on the views' rasters, so that a test
can build a case whose cause is known by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from crosslift.core.geometry import face_areas, face_normals

__all__ = ["CAUSES", "CauseRow", "best_view", "face_pixel_mean", "contour_distance", "projected_line_spacing",
           "irregular_vertices", "near_points", "shape_diameter", "classify_causes", "cause_table"]

#: causes in the order they are assigned (first that holds)
CAUSES = ("weak", "silhouette", "dense", "singular", "thin", "other")

#: one line per cause, for tables
CAUSE_LABELS = {
    "weak": "weakly seen (best w_view < 0.25)",
    "silhouette": "near a silhouette in its best view",
    "dense": "lines denser than the filters resolve",
    "singular": "near a layout singularity",
    "thin": "thin part (thinner than the filter window)",
    "other": "none of these",
}


def best_view(V, F, camera_positions, defined) -> tuple[np.ndarray, np.ndarray]:
    """Every face's best view: the largest ``w_view = (l . N)^2`` among the views whose field is
    defined on it (``defined`` (k, m) bool), as (weight (m,), view index (m,), -1 where none)."""
    if len(camera_positions) == 0:
        m = len(F)
        return np.zeros(m), np.full(m, -1, dtype=np.int64)
    c = V[F].mean(axis=1)
    N = face_normals(V, F)
    look = np.asarray(camera_positions, dtype=np.float64)[:, None, :] - c[None]
    look /= np.linalg.norm(look, axis=2, keepdims=True)
    w = np.einsum("kmd,md->km", look, N) ** 2 * np.asarray(defined, dtype=bool)
    idx = np.argmax(w, axis=0)
    best = w[idx, np.arange(len(F))]
    return best, np.where(best > 0, idx, -1).astype(np.int64)


def face_pixel_mean(face_id: np.ndarray, values: np.ndarray, m: int) -> np.ndarray:
    """Mean of a per-pixel map over each face's pixels, (m,) float64 (NaN on faces without one)."""
    hit = face_id >= 0
    f = face_id[hit]
    s = np.bincount(f, weights=np.asarray(values, dtype=np.float64)[hit], minlength=m)
    n = np.bincount(f, minlength=m)
    return np.divide(s, n, out=np.full(m, np.nan), where=n > 0)


def contour_distance(contour: np.ndarray) -> np.ndarray:
    """Euclidean distance in pixels from every pixel to the nearest ``contour`` pixel, (H, W)."""
    c = np.asarray(contour, dtype=bool)
    if not c.any():
        return np.full(c.shape, np.inf)
    return cv2.distanceTransform((~c).astype(np.uint8), cv2.DIST_L2, 5).astype(np.float64)


def projected_line_spacing(camera, Vq, quads, poly_of_face) -> np.ndarray:
    """Pixel distance between neighbouring drawn lines at each face: its layout quad projected
    into ``camera``, the smaller of ``area / |side|`` over its two side directions (the distance
    across one family of lines is the quad's area over its length along them), (m,) float64.

    ``quads`` (q, 4) int are the layout's quads and ``poly_of_face`` (m,) the quad of each face
    (-1: not a quad, NaN out)."""
    m = len(poly_of_face)
    out = np.full(m, np.nan)
    ok = poly_of_face >= 0
    if not ok.any():
        return out
    Q = np.asarray(quads, dtype=np.int64)[poly_of_face[ok]]
    uv, z = camera.project(np.asarray(Vq, dtype=np.float64)[Q.ravel()])
    uv = uv.reshape(-1, 4, 2)
    A, B, C, D = (uv[:, k] for k in range(4))
    e1 = 0.5 * ((B - A) + (C - D))
    e2 = 0.5 * ((D - A) + (C - B))
    area = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    s = np.minimum(area / np.maximum(np.linalg.norm(e1, axis=1), 1e-12),
                   area / np.maximum(np.linalg.norm(e2, axis=1), 1e-12))
    s[(z.reshape(-1, 4) <= 0).any(axis=1)] = np.nan
    out[ok] = s
    return out


def irregular_vertices(polys, n_vertices: int) -> np.ndarray:
    """Vertices of a polygon layout whose valence is irregular: interior vertices with other than
    4 edges, boundary vertices with other than 3 (2 at a corner of the boundary counts as
    regular too). (k,) int64."""
    polys = [list(p) for p in polys]
    a = np.concatenate([np.asarray(p, dtype=np.int64) for p in polys])
    b = np.concatenate([np.roll(np.asarray(p, dtype=np.int64), -1) for p in polys])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * n_vertices + hi
    uk, count = np.unique(key, return_counts=True)
    ev = np.stack([uk // n_vertices, uk % n_vertices], axis=1)
    valence = np.bincount(ev.ravel(), minlength=n_vertices)
    boundary = np.zeros(n_vertices, dtype=bool)
    boundary[ev[count == 1].ravel()] = True
    used = valence > 0
    irregular = used & np.where(boundary, ~np.isin(valence, (2, 3)), valence != 4)
    return np.flatnonzero(irregular)


def near_points(V, F, points, radius) -> np.ndarray:
    """(m,) bool: faces whose centroid lies within ``radius`` (scalar or (k,) per point) of one
    of ``points`` (k, 3)."""
    m = len(F)
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0:
        return np.zeros(m, dtype=bool)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(P),))
    c = V[F].mean(axis=1)
    d, k = cKDTree(P).query(c, k=min(8, len(P)))
    d, k = d.reshape(m, -1), k.reshape(m, -1)
    return (d <= r[k]).any(axis=1)


def shape_diameter(V, F, raycaster) -> np.ndarray:
    """Thickness at every face: the distance along the inward normal from its centroid to the
    next surface (the shape diameter with one ray), (m,) float64; ``inf`` where the ray leaves
    the mesh (an open or inside-out part)."""
    N = face_normals(V, F)
    c = V[F].mean(axis=1)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    o = c - 1e-5 * diag * N
    fid, t, _ = raycaster.intersect(o, -N)
    return np.where(fid >= 0, t, np.inf)


def classify_causes(masks: dict) -> np.ndarray:
    """(m,) int: index in :data:`CAUSES` of each face's first cause among ``masks`` (cause name ->
    (m,) bool; missing causes never hold); ``other`` where none holds."""
    m = len(next(iter(masks.values())))
    label = np.full(m, CAUSES.index("other"), dtype=np.int64)
    for k in range(len(CAUSES) - 2, -1, -1):  # the first cause is written last and wins
        mask = masks.get(CAUSES[k])
        if mask is not None:
            label[np.asarray(mask, dtype=bool)] = k
    return label


@dataclass
class CauseRow:
    """One cause of the table: area and error carried by the faces assigned to it, and the area
    where it holds at all (overlaps counted)."""

    cause: str
    area: float  # share of the area assigned to it
    error_share: float  # share of the area-weighted mean error it carries
    mean: float  # its faces' mean error (deg; NaN without faces)
    contribution: float  # degrees of the overall mean it carries (mean * area)
    holds: float  # share of the area where the cause holds

    def row(self) -> list[str]:
        mean = "-" if np.isnan(self.mean) else f"{self.mean:.2f}"
        return [CAUSE_LABELS.get(self.cause, self.cause), f"{100 * self.area:.1f}%", f"{100 * self.error_share:.1f}%",
                mean, f"{self.contribution:.2f}", f"{100 * self.holds:.1f}%"]


def cause_table(V, F, errors_deg, masks: dict) -> tuple[np.ndarray, list[CauseRow]]:
    """Per-face causes (:func:`classify_causes`) and one :class:`CauseRow` per cause: the shares
    sum to 1 and the contributions to the overall area-weighted mean error."""
    a = face_areas(V, F)
    err = np.asarray(errors_deg, dtype=np.float64)
    label = classify_causes(masks)
    total_a = a.sum()
    total_e = float((a * err).sum())
    rows = []
    for k, name in enumerate(CAUSES):
        sel = label == k
        aa = a[sel].sum()
        ee = float((a[sel] * err[sel]).sum())
        holds = masks.get(name, sel if name == "other" else None)
        rows.append(CauseRow(name, float(aa / total_a), ee / total_e if total_e > 0 else 0.0,
                             ee / aa if aa > 0 else float("nan"), ee / total_a,
                             float(a[np.asarray(holds, bool)].sum() / total_a) if holds is not None else 0.0))
    return label, rows
