"""The ``strokes`` prior: 3D polylines an artist drew over the surface (Blender annotation or
Grease Pencil strokes), drawn into every view as dark lines on a light surface.

This is the method's own idea (2D lines in the views -> a cross field on the surface) with the
lines drawn in the 3D tool instead of over exported renders: each stroke is resampled finely,
projected into each view, and the parts that the view sees (the point's depth is at most the
rendered depth at its pixel plus a tolerance) are drawn as antialiased dark lines. Views that see
no stroke get no image. With a ``base`` prior the lines are drawn over the base's guidance
images instead (darkest of both), so strokes add to generated, textured or hand-drawn guidance.

Strokes are expected on or near the surface; :func:`snap_strokes` moves their points onto the
closest surface point and drops the points farther than a given distance.
"""

from __future__ import annotations

import cv2
import igl
import numpy as np

from crosslift.errors import ImageError, InputError
from crosslift.priors.base import Guidance, Prior, register_prior
from crosslift.views.render import ViewInputs

__all__ = ["StrokesPrior", "snap_strokes", "resample_polyline", "draw_strokes"]

BACKGROUND = 235
INK = 20


def _as_strokes(strokes) -> list[np.ndarray]:
    out = []
    for s in strokes:
        s = np.asarray(s, dtype=np.float64)
        if s.ndim != 2 or s.shape[1] != 3:
            raise InputError(f"a stroke must be a (k, 3) array of points, got shape {s.shape}")
        if len(s) >= 2 and np.isfinite(s).all():
            out.append(s)
    return out


def resample_polyline(P, step: float) -> np.ndarray:
    """Points along the polyline ``P`` (k, 3) at most ``step`` apart (its vertices included)."""
    P = np.asarray(P, dtype=np.float64)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    parts = [P[:1]]
    for a, b, L in zip(P[:-1], P[1:], seg):
        k = max(1, int(np.ceil(L / step)))
        t = np.arange(1, k + 1)[:, None] / k
        parts.append(a + t * (b - a))
    return np.concatenate(parts)


def snap_strokes(V, F, strokes, max_distance: float) -> list[np.ndarray]:
    """Move stroke points onto the closest point of the surface ``(V, F)``; points farther than
    ``max_distance`` split the stroke there (and are dropped). Returns the pieces with >= 2 points."""

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    out = []
    for s in _as_strokes(strokes):
        d2, _, C = igl.point_mesh_squared_distance(s, V, F)
        near = np.sqrt(d2) <= max_distance
        # split into runs of near points
        edges = np.flatnonzero(np.diff(np.concatenate([[0], near.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a >= 2:
                out.append(np.asarray(C[a:b], dtype=np.float64))
    return out


def draw_strokes(view: ViewInputs, strokes, line_width: float, step: float, depth_tol: float):
    """Draw the visible parts of ``strokes`` into one view.

    Returns ``(image (H, W, 3) uint8, drawn_pixels)``: dark lines on a light background."""

    cam = view.camera
    r = view.raster
    H, W = r.face_id.shape
    img = np.full((H, W), BACKGROUND, np.uint8)
    shift = 4  # cv2 sub-pixel coordinates: 1/16 px
    for s in strokes:
        P = resample_polyline(s, step)
        uv, z = cam.project(P)
        j = np.rint(uv[:, 0]).astype(np.int64)
        i = np.rint(uv[:, 1]).astype(np.int64)
        inside = (z > 0) & (i >= 0) & (i < H) & (j >= 0) & (j < W)
        vis = np.zeros(len(P), bool)
        ii, jj = i[inside], j[inside]
        d = r.depth[ii, jj]
        # seen: on the object in this pixel and not behind its surface there
        vis[inside] = (r.face_id[ii, jj] >= 0) & (z[inside] <= d + depth_tol)
        both = vis[:-1] & vis[1:]
        pts = np.rint(uv * (1 << shift)).astype(np.int32)
        for k in np.flatnonzero(both):
            cv2.line(img, tuple(map(int, pts[k])), tuple(map(int, pts[k + 1])), INK,
                     thickness=max(1, int(round(line_width))), lineType=cv2.LINE_AA, shift=shift)
    drawn = int((img < BACKGROUND - 60).sum())
    return np.repeat(img[:, :, None], 3, axis=2), drawn


@register_prior("strokes")
class StrokesPrior(Prior):
    """Guidance images drawn from 3D strokes (see the module docstring).

    Parameters
    ----------
    strokes : list of (k, 3) float arrays
        World-space polylines on (or just in front of) the surface.
    base : Prior, optional
        Draw the strokes over this prior's guidance images; views without strokes keep them.
    line_width : float, optional
        Line width in pixels (default: resolution / 170, at least 2).
    depth_tol : float, optional
        How far behind the rendered surface a point may lie and still count as seen (world
        units; default 1 % of the views' scene size).
    """

    def __init__(self, strokes, base: Prior | None = None, line_width: float | None = None,
                 depth_tol: float | None = None):
        self.strokes = _as_strokes(strokes)
        self.base = base
        self.line_width = line_width
        self.depth_tol = depth_tol

    def guidance(self, views: list[ViewInputs], out_dir: str | None = None) -> Guidance:
        """Draw the strokes into every view (over the base prior's images, when given).

        Raises
        ------
        ImageError
            When no stroke is seen by any view (and there is no base prior).
        """
        if not views:
            raise ImageError("the strokes prior got no views; render at least one view")
        pos = np.concatenate([v.raster.position[v.raster.mask] for v in views if v.raster.mask.any()]
                             or [np.zeros((1, 3))])
        size = float(np.linalg.norm(pos.max(0) - pos.min(0))) or 1.0
        res = max(v.raster.face_id.shape[1] for v in views)
        width = self.line_width if self.line_width is not None else max(2.0, res / 170.0)
        tol = self.depth_tol if self.depth_tol is not None else 0.01 * size
        # a few samples per pixel at the finest view's scale
        step = size / (3.0 * res)
        drawn = [draw_strokes(v, self.strokes, width, step, tol) for v in views]
        base = self.base.guidance(views, out_dir) if self.base is not None else None
        images, index, counts = [], [], {}
        if base is not None:
            for img, k in zip(base.images, base.view):
                lines, n = drawn[k]
                images.append(np.minimum(img, lines) if n else img)
                index.append(k)
        else:
            for k, (lines, n) in enumerate(drawn):
                if n:
                    images.append(lines)
                    index.append(k)
        for v, (_, n) in zip(views, drawn):
            counts[v.name] = n
        if not images:
            raise ImageError("none of the strokes lies on the surface that the views see; draw them on the "
                             "object (annotation placement 'Surface') or choose another prior")
        record = dict(prior="strokes", strokes=len(self.strokes), line_width=width, pixels=counts,
                      base=None if base is None else base.record)
        return Guidance(images=images, view=index, record=record)
