"""Guidance strokes: the vector document ``OUT/strokes.json`` and its rasterization.

The document is ``{"version": 1, "views": {VIEW: [op, ...]}}``; each view's ops are applied in
order to a blank guidance image of the view (:func:`plain_image`: light grey where the view sees
the mesh, white elsewhere, the look of the wireframe prior's images):

* ``{"mode": "pen", "width": W, "points": [[u, v], ...]}`` draws a dark line of ``W`` pixels;
* ``{"mode": "erase", "width": W, "points": [...]}`` paints the blank image back under the line;
* ``{"mode": "base", "prior": NAME or null}`` replaces the whole image by a prior's guidance for
  the view (``OUT/studio/priors/NAME/VIEW.png``) or, with ``null``, by the blank image ("clear").

Points are in the pixel coordinates of :mod:`crosslift.views.cameras`: ``u`` the column, ``v`` the
row, pixel centres at integers. Lines are anti-aliased by the exact coverage of a round-capped
thick polyline, ``a = clip(W / 2 + 1/2 - d, 0, 1)`` with ``d`` the distance of the pixel centre to
the polyline, so the result depends only on the document (no drawing library, no fonts): the
same strokes give the same PNG bytes on every machine. The images are what ``--prior images``
reads (dark lines on a light surface).
"""

from __future__ import annotations

import math
import os

import numpy as np

from crosslift.errors import InputError

__all__ = [
    "BACKGROUND",
    "INK",
    "MAX_OPS",
    "MAX_POINTS",
    "SURFACE",
    "empty_document",
    "plain_image",
    "polyline_coverage",
    "prior_image_path",
    "rasterize_view",
    "validate_document",
]

INK = 20.0  # line grey level
SURFACE = 200.0  # blank surface grey level (as the wireframe prior draws the object)
BACKGROUND = 255.0
MAX_OPS = 5000  # per view
MAX_POINTS = 200_000  # per document
MAX_WIDTH = 64.0
MODES = ("pen", "erase", "base")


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
                clean.append({"mode": "base", "prior": prior})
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
    H, W = shape
    P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    cov = np.zeros((H, W)) if out is None else out
    r = 0.5 * float(width) + 0.5  # coverage reaches 0 this far from the centre line
    segs = [(P[i], P[i + 1]) for i in range(len(P) - 1)] or [(P[0], P[0])]
    for a, b in segs:
        lo = np.floor(np.minimum(a, b) - r).astype(int)
        hi = np.ceil(np.maximum(a, b) + r).astype(int)
        j0, i0 = max(lo[0], 0), max(lo[1], 0)
        j1, i1 = min(hi[0], W - 1), min(hi[1], H - 1)
        if j0 > j1 or i0 > i1:
            continue
        uu, vv = np.meshgrid(np.arange(j0, j1 + 1, dtype=np.float64), np.arange(i0, i1 + 1, dtype=np.float64))
        d = b - a
        L2 = float(d @ d)
        t = np.zeros_like(uu) if L2 == 0 else np.clip(((uu - a[0]) * d[0] + (vv - a[1]) * d[1]) / L2, 0, 1)
        dist = np.hypot(uu - a[0] - t * d[0], vv - a[1] - t * d[1])
        c = np.clip(r - dist, 0.0, 1.0)
        np.maximum(cov[i0:i1 + 1, j0:j1 + 1], c, out=cov[i0:i1 + 1, j0:j1 + 1])
    return cov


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
    for op in ops:
        if op["mode"] == "base":
            if op["prior"] is None:
                img = plain.copy()
            else:
                if base_image is None:
                    raise InputError(f"strokes: no guidance image of prior '{op['prior']}' is available")
                b = np.asarray(base_image(op["prior"]), dtype=np.float64)
                img = b @ np.array([0.299, 0.587, 0.114]) if b.ndim == 3 else b.copy()
                if img.shape != mask.shape:
                    raise InputError(f"strokes: the '{op['prior']}' guidance is {img.shape[1]}x{img.shape[0]}, "
                                     f"the view {mask.shape[1]}x{mask.shape[0]}")
            continue
        a = polyline_coverage(op["points"], op["width"], mask.shape)
        target = INK if op["mode"] == "pen" else plain
        img = img * (1.0 - a) + target * a
    g = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2)


def prior_image_path(out_dir, prior: str, view: str) -> str:
    """Where a prior's guidance for ``view`` is kept: ``OUT/studio/priors/PRIOR/VIEW.png``."""
    return os.path.join(out_dir, "studio", "priors", prior, f"{view}.png")
