"""views.grid."""

from __future__ import annotations

import cv2
import numpy as np

from crosslift.errors import ImageError, InputError
from crosslift.views.cameras import CANONICAL_NAMES

# The appendix's 3 x 2 grid: rows (Left, Front), (Right, Back), (Top, Bottom).
GRID_LAYOUT = (("left", "front"), ("right", "back"), ("top", "bottom"))


def compose_grid(images) -> np.ndarray:
    """The appendix's 3 x 2 grid of the canonical views.

    Parameters
    ----------
    images : dict name -> (H, W[, C]) array, or a sequence of 6 arrays in
        :data:`crosslift.views.cameras.CANONICAL_NAMES` order (left, right, front, back, top, bottom)

    Returns
    -------
    (3 H, 2 W[, C]) array
        Rows (left, front), (right, back), (top, bottom), see :data:`GRID_LAYOUT`.

    Raises
    ------
    InputError
        A missing view or views of different shapes.
    """
    if not isinstance(images, dict):
        images = list(images)
        if len(images) != len(CANONICAL_NAMES):
            raise InputError(f"a grid needs the 6 canonical views, got {len(images)} images")
        images = dict(zip(CANONICAL_NAMES, images))
    missing = [n for n in CANONICAL_NAMES if n not in images or images[n] is None]
    if missing:
        raise InputError(f"a grid needs all 6 canonical views; missing: {', '.join(missing)} "
                         "(render with --views 6)")
    arrs = {n: np.asarray(images[n]) for n in CANONICAL_NAMES}
    shapes = {a.shape for a in arrs.values()}
    if len(shapes) != 1:
        raise InputError(f"grid views must all have the same shape, got {sorted(shapes)}")
    return np.concatenate([np.concatenate([arrs[a], arrs[b]], axis=1) for a, b in GRID_LAYOUT], axis=0)


def split_grid(grid, view_size) -> dict:
    """Split a 3 x 2 grid image back into its 6 views (inverse of :func:`compose_grid`).

    Parameters
    ----------
    grid : (h, w[, C]) array
        A grid image; when it is not ``(3 H, 2 W)`` (a model returned another size) it is first
        resized to that size (area filter when shrinking, bilinear when enlarging).
    view_size : (H, W) or int
        Size of one view.

    Returns
    -------
    dict name -> (H, W[, C]) array, in canonical order
    """

    if np.isscalar(view_size):
        view_size = (int(view_size), int(view_size))
    H, W = (int(s) for s in view_size)
    grid = np.asarray(grid)
    if grid.ndim not in (2, 3) or grid.shape[0] < 1 or grid.shape[1] < 1:
        raise ImageError(f"a grid image must be (h, w) or (h, w, channels), got shape {grid.shape}")
    if grid.shape[:2] != (3 * H, 2 * W):
        shrink = grid.shape[0] * grid.shape[1] > 6 * H * W
        interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
        resized = cv2.resize(grid, (2 * W, 3 * H), interpolation=interp)
        if grid.ndim == 3 and resized.ndim == 2:  # cv2 drops a single channel axis
            resized = resized[..., None]
        grid = resized
    out = {}
    for r, row in enumerate(GRID_LAYOUT):
        for c, name in enumerate(row):
            out[name] = grid[r * H:(r + 1) * H, c * W:(c + 1) * W].copy()
    return {n: out[n] for n in CANONICAL_NAMES}
