"""Guidance strokes: the vector document ``OUT/strokes.json`` and its rasterization.

The document is ``{"version": 1, "views": {VIEW: [op, ...]}}``; each view's ops are applied in
order to a blank guidance image of the view (:func:`plain_image`: light grey where the view sees
the mesh, white elsewhere, the look of the wireframe prior's images):

* ``{"mode": "pen", "width": W, "points": [[u, v], ...]}`` draws a dark line of ``W`` pixels;
* ``{"mode": "erase", "width": W, "points": [...]}`` paints the blank image back under the line;
* ``{"mode": "base", "prior": NAME or null}`` replaces the whole image by a prior's guidance for
  the view (``OUT/studio/priors/NAME/VIEW.png``) or, with ``null``, by the blank image ("clear");
  with ``"under": true`` the strokes drawn since the previous base op are drawn again over the
  new image (a prior loaded under the user's strokes, which stay on top).

Points are in the pixel coordinates of :mod:`crosslift.views.cameras`: ``u`` the column, ``v`` the
row, pixel centres at integers. Lines are anti-aliased by the exact coverage of a round-capped
thick polyline, ``a = clip(W / 2 + 1/2 - d, 0, 1)`` with ``d`` the distance of the pixel centre to
the polyline, so the result depends only on the document: the same strokes give the same PNG
bytes on every machine. OpenCV only picks the pixels near each segment (a band wider than the
line), where the distance is measured; the pixels are those of measuring every pixel. The
images are what ``--prior images`` reads (dark lines on a light surface).
"""

from __future__ import annotations

import math
import os

import cv2
import numpy as np

from crosslift.errors import InputError

__all__ = [
    "BACKGROUND",
    "INK",
    "MAX_OPS",
    "MAX_POINTS",
    "MAX_WIDTH",
    "SURFACE",
    "empty_document",
    "density_image",
    "validate_density_document",
    "view_density_vertices",
    "plain_image",
    "polyline_coverage",
    "prior_image_path",
    "rasterize_view",
    "surface_stroke_ops",
    "validate_document",
]

INK = 20.0  # line grey level
SURFACE = 200.0  # blank surface grey level (as the wireframe prior draws the object)
BACKGROUND = 255.0
MAX_OPS = 5000  # per view
MAX_POINTS = 200_000  # per document
MAX_WIDTH = 64.0
MODES = ("pen", "erase", "base")
DENSITY_FACTORS = (1 / 16, 16.0)  # the painted quad density's range (quad.density.MAX_DENSITY_RATIO each way)


def empty_document(views) -> dict:
    return {"version": 1, "views": {v: [] for v in views}}


def _number(x, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise InputError(f"strokes: {what} must be a finite number, got {x!r}")
    return float(x)


def validate_document(doc, views, priors=None) -> dict:
    """Check a strokes document and return it normalized (floats, known keys only).

    Parameters
    ----------
    doc : dict
        As read from JSON.
    views : sequence of str
        The view names of the session; ops for other views are an error.
    priors : sequence of str, optional
        Names allowed in ``base`` ops (any name when omitted).

    Raises
    ------
    InputError
        Naming the first bad entry.
    """
    if not isinstance(doc, dict) or not isinstance(doc.get("views"), dict):
        raise InputError("strokes: expected an object {'version': 1, 'views': {VIEW: [ops]}}")
    out = empty_document(views)
    total = 0
    for name, ops in doc["views"].items():
        if name not in out["views"]:
            raise InputError(f"strokes: unknown view '{name}'; the views are {', '.join(views)}")
        if not isinstance(ops, list) or len(ops) > MAX_OPS:
            raise InputError(f"strokes: view '{name}' needs a list of at most {MAX_OPS} ops")
        clean = []
        for k, op in enumerate(ops):
            where = f"view '{name}' op {k}"
            if not isinstance(op, dict) or op.get("mode") not in MODES:
                raise InputError(f"strokes: {where} needs a mode of {', '.join(MODES)}")
            if op["mode"] == "base":
                prior = op.get("prior")
                if prior is not None and (not isinstance(prior, str) or (priors is not None and prior not in priors)):
                    raise InputError(f"strokes: {where} names an unknown prior {prior!r}")
                clean.append({"mode": "base", "prior": prior, **({"under": True} if op.get("under") else {})})
                continue
            width = _number(op.get("width", 3), f"{where} width")
            if not 0.5 <= width <= MAX_WIDTH:
                raise InputError(f"strokes: {where} width must be in 0.5..{MAX_WIDTH:g} pixels, got {width:g}")
            pts = op.get("points")
            if not isinstance(pts, list) or not pts:
                raise InputError(f"strokes: {where} needs a non-empty list of [u, v] points")
            total += len(pts)
            if total > MAX_POINTS:
                raise InputError(f"strokes: more than {MAX_POINTS} points in all; draw fewer or simpler strokes")
            P = []
            for p in pts:
                if not isinstance(p, (list, tuple)) or len(p) != 2:
                    raise InputError(f"strokes: {where} has a point that is not [u, v]")
                P.append([_number(p[0], f"{where} u"), _number(p[1], f"{where} v")])
            clean.append({"mode": op["mode"], "width": width, "points": P})
        out["views"][name] = clean
    return out


def plain_image(mask: np.ndarray) -> np.ndarray:
    """The blank guidance of a view, (H, W) float64: :data:`SURFACE` on ``mask``, white elsewhere.

    Flat, so it gives no directions: its only edge is the silhouette, which the contour filter
    of :func:`crosslift.field.directions.extract_directions` drops."""
    return np.where(np.asarray(mask, dtype=bool), SURFACE, BACKGROUND)


def segment_pixels(a, b, width: float, shape):
    """Coverage of one round-capped segment ``a``-``b`` near it: ``(flat pixel indices,
    coverage)`` of the pixels of a band around the segment (empty when it misses the image).

    OpenCV draws the band (a thick line 1.5 px wider than the coverage on each side, so no
    covered pixel is left out) and the exact distance is taken on its pixels alone: a long
    diagonal stroke costs its own area, not its bounding box's."""
    H, W = shape
    r = 0.5 * float(width) + 0.5  # coverage reaches 0 this far from the centre line
    lo = np.floor(np.minimum(a, b) - r).astype(int)
    hi = np.ceil(np.maximum(a, b) + r).astype(int)
    j0, i0 = max(lo[0], 0), max(lo[1], 0)
    j1, i1 = min(hi[0], W - 1), min(hi[1], H - 1)
    if j0 > j1 or i0 > i1:
        return np.zeros(0, np.int64), np.zeros(0)
    band = np.zeros((i1 - i0 + 1, j1 - j0 + 1), np.uint8)
    fix = 16  # OpenCV's sub-pixel coordinates: 4 fractional bits
    pa = (round((a[0] - j0) * fix), round((a[1] - i0) * fix))
    pb = (round((b[0] - j0) * fix), round((b[1] - i0) * fix))
    cv2.line(band, pa, pb, 1, thickness=2 * math.ceil(r) + 3, lineType=cv2.LINE_8, shift=4)
    ii, jj = np.nonzero(band)
    ii, jj = ii + i0, jj + j0
    uu, vv = jj.astype(np.float64), ii.astype(np.float64)
    d = b - a
    L2 = float(d @ d)
    t = np.zeros_like(uu) if L2 == 0 else np.clip(((uu - a[0]) * d[0] + (vv - a[1]) * d[1]) / L2, 0, 1)
    c = np.clip(r - np.hypot(uu - a[0] - t * d[0], vv - a[1] - t * d[1]), 0.0, 1.0)
    return ii.astype(np.int64) * W + jj, c


def stroke_pixels(points, width: float, shape):
    """Coverage of a round-capped polyline near it: ``(unique flat pixel indices, coverage)``,
    the largest of its segments' (:func:`segment_pixels`) at each pixel."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    segs = [(P[i], P[i + 1]) for i in range(len(P) - 1)] or [(P[0], P[0])]
    parts = [segment_pixels(a, b, width, shape) for a, b in segs]
    if len(parts) == 1:
        return parts[0]
    idx = np.concatenate([p[0] for p in parts])
    val = np.concatenate([p[1] for p in parts])
    order = np.lexsort((val, idx))  # by pixel, then coverage: each pixel's last entry is its largest
    idx, val = idx[order], val[order]
    last = np.ones(len(idx), bool)
    last[:-1] = idx[1:] != idx[:-1]
    return idx[last], val[last]


def polyline_coverage(points, width: float, shape, out: np.ndarray | None = None) -> np.ndarray:
    """Coverage in [0, 1] of a round-capped polyline of ``width`` pixels, (H, W) float64.

    Parameters
    ----------
    points : (k, 2) float, ``(u, v)`` pixel coordinates (k >= 1; one point draws a dot)
    width : float
    shape : (H, W)
    out : (H, W) float64, optional
        Coverage so far; the polyline's is maxed into it (many lines, one buffer).
    """
    cov = np.zeros(tuple(shape)) if out is None else out
    idx, c = stroke_pixels(points, width, shape)
    flat = cov.reshape(-1)
    flat[idx] = np.maximum(flat[idx], c)
    return cov


def base_of(op, mask: np.ndarray, plain: np.ndarray, base_image) -> np.ndarray:
    """The grey image a ``base`` op starts from: the blank one, or a prior's guidance."""
    if op["prior"] is None:
        return plain.copy()
    if base_image is None:
        raise InputError(f"strokes: no guidance image of prior '{op['prior']}' is available")
    b = np.asarray(base_image(op["prior"]), dtype=np.float64)
    img = b @ np.array([0.299, 0.587, 0.114]) if b.ndim == 3 else b.copy()
    if img.shape != mask.shape:
        raise InputError(f"strokes: the '{op['prior']}' guidance is {img.shape[1]}x{img.shape[0]}, "
                         f"the view {mask.shape[1]}x{mask.shape[0]}")
    return img


def apply_stroke(img: np.ndarray, op, plain: np.ndarray) -> None:
    """Blend one pen or eraser op into ``img`` in place (only where it covers)."""
    idx, a = stroke_pixels(op["points"], op["width"], img.shape)
    flat = img.reshape(-1)
    target = INK if op["mode"] == "pen" else plain.reshape(-1)[idx]
    flat[idx] = flat[idx] * (1.0 - a) + target * a


def rasterize_view(ops, mask: np.ndarray, base_image=None) -> np.ndarray:
    """The guidance image of one view from its ops, (H, W, 3) uint8.

    Parameters
    ----------
    ops : list of dict
        A view's entry of a validated document.
    mask : (H, W) bool
        Pixels that see the mesh.
    base_image : callable(prior name) -> (H, W[, 3]) uint8, optional
        The prior guidance images of ``base`` ops; a missing one raises InputError.
    """
    mask = np.asarray(mask, dtype=bool)
    plain = plain_image(mask)
    img = plain.copy()
    since: list = []  # the strokes since the last base op: an "under" base keeps them on top
    for op in ops:
        if op["mode"] == "base":
            img = base_of(op, mask, plain, base_image)
            if op.get("under"):
                for s in since:
                    apply_stroke(img, s, plain)
            else:
                since = []
            continue
        apply_stroke(img, op, plain)
        since.append(op)
    g = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2)


def surface_stroke_ops(points, width: float, rasters: dict) -> dict:
    """A stroke drawn on the 3D surface as pen ops of the views that see it: ``{view: [op]}``.

    Parameters
    ----------
    points : (k, 3) float
        The stroke's points on the surface (world coordinates).
    width : float
        Pen width in pixels of each view.
    rasters : dict of view name -> :class:`crosslift.views.raycast.ViewRaster`
        What each view sees: a point is drawn in a view where the view's depth at its pixel is
        the point's (within a few pixels' footprint), so never through the surface; each run of
        seen points is one op.
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = {}
    for name, r in rasters.items():
        uv, z = r.camera.project(P)
        H, W = r.face_id.shape
        ok = np.isfinite(uv).all(axis=1) & (z > 0)
        ij = np.zeros((len(P), 2), np.int64)
        ij[ok] = np.rint(uv[ok][:, ::-1]).astype(np.int64)
        ok &= (ij[:, 0] >= 0) & (ij[:, 0] < H) & (ij[:, 1] >= 0) & (ij[:, 1] < W)
        seen = np.zeros(len(P), bool)
        d = r.depth[ij[ok, 0], ij[ok, 1]]
        tol = 3.0 * z[ok] / r.camera.fx + 0.003 * z[ok]  # a few pixels' footprint, and 0.3 % of the distance
        seen[ok] = (r.face_id[ij[ok, 0], ij[ok, 1]] >= 0) & (np.abs(d - z[ok]) <= tol)
        ops = []
        for run in np.split(np.arange(len(P)), np.flatnonzero(np.diff(seen.astype(np.int8)) != 0) + 1):
            if len(run) and seen[run[0]]:
                ops.append({"mode": "pen", "width": float(width),
                            "points": np.round(uv[run], 2).tolist()})
        if ops:
            out[name] = ops
    return out


def prior_image_path(out_dir, prior: str, view: str) -> str:
    """Where a prior's guidance for ``view`` is kept: ``OUT/studio/priors/PRIOR/VIEW.png``."""
    return os.path.join(out_dir, "studio", "priors", prior, f"{view}.png")


def validate_density_document(doc, views) -> dict:
    """Check a view density document, ``{"version": 1, "views": {VIEW: [op, ...]}}`` with ops
    ``{"width": W, "points": [[u, v], ...], "factor": F}`` (quads per area ``F`` times as many
    under the stroke; 1 paints the painting away), and return it normalized.

    Raises
    ------
    InputError
        Naming the first bad entry.
    """
    if not isinstance(doc, dict) or not isinstance(doc.get("views"), dict):
        raise InputError("density: expected an object {'version': 1, 'views': {VIEW: [ops]}}")
    pen = {"version": 1, "views": {}}
    factors: dict = {}
    for name, ops in doc["views"].items():
        if not isinstance(ops, list):
            raise InputError(f"density: view '{name}' needs a list of ops")
        pen["views"][name] = [dict(op, mode="pen") if isinstance(op, dict) else op for op in ops]
        for k, op in enumerate(ops):
            f = _number(op.get("factor") if isinstance(op, dict) else None, f"density view '{name}' op {k} factor")
            if not DENSITY_FACTORS[0] <= f <= DENSITY_FACTORS[1]:
                raise InputError(f"density: view '{name}' op {k} factor must be in 1/16..16, got {f:g}")
            factors[(name, k)] = f
    try:
        clean = validate_document(pen, views)  # the same checks of views, widths and points as strokes
    except InputError as exc:
        raise InputError(str(exc).replace("strokes:", "density:", 1)) from None
    out = {"version": 1, "views": {}}
    for name, ops in clean["views"].items():
        out["views"][name] = [{"width": op["width"], "points": op["points"], "factor": factors[(name, k)]}
                              for k, op in enumerate(ops)]
    return out


def density_image(ops, shape) -> np.ndarray:
    """(H, W) float64: ``log2`` of the quad density painted on a view by ``ops`` (of
    :func:`validate_density_document`), in order, each setting the pixels it covers at least
    half (0: unpainted; no anti-aliasing, so a 1x stroke over another paints it away exactly)."""
    img = np.zeros(tuple(shape))
    for op in ops:
        cov = polyline_coverage(np.asarray(op["points"], np.float64), op["width"], shape)
        img[cov >= 0.5] = math.log2(op["factor"])
    return img


def view_density_vertices(images: dict, rasters: dict, F: np.ndarray, n_vertices: int) -> np.ndarray | None:
    """The density painted on the views, back-projected to the mesh's vertices (n,), or None
    where nothing is painted.

    Each face takes the mean ``log2`` density of the pixels that see it in each view, and of
    the views the one painted most (the one furthest from 1: a view that sees the face but was
    not painted there does not undo another's painting); each vertex the mean of its faces'
    (in log space) that a painted view sees, so a painted region's rim blends over one ring of
    faces and the faces no such view sees change nothing.

    Parameters
    ----------
    images : {view: (H, W) float64} from :func:`density_image`
    rasters : {view: crosslift.views.raycast.ViewRaster}
    F : (m, 3) int64
    n_vertices : int
    """
    F = np.asarray(F, np.int64)
    m = len(F)
    best = np.zeros(m)
    seen = np.zeros(m, dtype=bool)
    for name, img in images.items():
        if not np.any(img):
            continue
        fid = rasters[name].face_id.ravel()
        ok = fid >= 0
        total = np.bincount(fid[ok], weights=img.ravel()[ok], minlength=m)
        count = np.bincount(fid[ok], minlength=m)
        seen |= count > 0
        mean = total / np.maximum(count, 1)
        take = np.abs(mean) > np.abs(best)
        best[take] = mean[take]
    if not np.any(best):
        return None
    # a face no painted view sees says nothing: its vertices take their seen faces' value
    w = np.repeat(seen.astype(np.float64), 3)
    total = np.bincount(F.ravel(), weights=np.repeat(best, 3) * w, minlength=n_vertices)
    count = np.bincount(F.ravel(), weights=w, minlength=n_vertices)
    return np.exp2(total / np.maximum(count, 1))
