"""Per-pixel alignment directions of a guidance image (CrossLift Sec. 3.2, "Gradient Extraction").

Scharr gradients ``G = G_u + i G_v`` of the grey image, rotated by 90 degrees so they run *along*
the drawn grid lines, kept where

1. ``|G|`` is at least ``magnitude_threshold`` (12 %) of the per-image maximum (grid-line pixels),
2. the structure-tensor coherence ``(l1 - l2) / (l1 + l2)`` of the ``window`` x ``window``
   (11 x 11) Gaussian-smoothed tensor is at least ``coherence_threshold`` (0.5), which removes the
   averaged directions at grid-line crossings,
3. the pixel sees the mesh, and
4. the pixel is not within ``silhouette_px`` of an object silhouette or depth discontinuity.

Where the lines are closer than the window resolves (``dense``, from
:func:`crosslift.field.line_spacing.spacing_map`), rule 2 uses a smaller ``fine_window`` instead
(ours, issue 31): an 11 px window over lines 5 px apart always holds crossings of both families,
so the coherence test drops nearly every pixel there, or keeps only the denser family's; a 5 px
window between the crossings sees one line at a time. The Scharr directions themselves (3 x 3)
are the same either way.

Rule 4 is ours (the paper leaves it open): a generated image draws the object's outline against
the white background and occlusion contours inside it; those strong, coherent edges follow the
view-dependent contour, not the surface's edge flow. We find contours from the raster (background
boundary and depth jumps larger than a surface at about 88 degrees to the view produces) and drop
pixels near them. ``benchmarks/alignment.py`` measures the effect (``silhouette_px=0`` turns it
off).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from crosslift.errors import ImageError


@dataclass
class ImageDirections:
    """Directions kept in one guidance image.

    Attributes
    ----------
    mask : (H, W) bool
        Kept pixels.
    directions : (H, W) complex128
        Unit direction along the grid line at kept pixels (``du + i dv`` in pixel axes, v down),
        0 elsewhere.
    magnitude : (H, W) float64
        ``|G|`` of the Scharr gradient.
    coherence : (H, W) float64
    counts : dict
        Pixels on the mesh, after the magnitude, coherence and contour filters.
    """

    mask: np.ndarray
    directions: np.ndarray
    magnitude: np.ndarray
    coherence: np.ndarray
    counts: dict = field(default_factory=dict)


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W[, 3|4]) uint8 or float image -> (H, W) float64 grey in [0, 1]."""
    img = np.asarray(image)
    if img.ndim == 3:
        img = img[..., :3]
        img = img @ np.array([0.299, 0.587, 0.114])  # ITU-R BT.601 luma, as cv2.COLOR_RGB2GRAY
    img = img.astype(np.float64)
    if np.asarray(image).dtype == np.uint8:
        img /= 255.0
    return img


def contour_mask(hit: np.ndarray, depth: np.ndarray | None, fx: float | None = None,
                 silhouette_px: int = 2, depth_jump_px: float = 30.0) -> np.ndarray:
    """Pixels within ``silhouette_px`` of a silhouette or depth discontinuity, (H, W) bool.

    A depth jump between 4-neighbours counts as a discontinuity when it exceeds
    ``depth_jump_px * z / fx``, the depth change across ``depth_jump_px`` pixel footprints: a
    surface tilted by ``arctan(30)`` (about 88 degrees) away from the camera changes depth that
    fast, a genuine occlusion contour faster.
    """

    if silhouette_px <= 0:
        return np.zeros(hit.shape, dtype=bool)
    edge = np.zeros(hit.shape, dtype=bool)

    def mark(jh, jv):
        # a jump between horizontal (vertical) neighbours marks the pixels on both sides
        edge[:, 1:] |= jh
        edge[:, :-1] |= jh
        edge[1:, :] |= jv
        edge[:-1, :] |= jv

    # silhouette: a hit pixel next to background (and vice versa)
    mark(hit[:, 1:] != hit[:, :-1], hit[1:, :] != hit[:-1, :])
    if depth is not None and fx:
        z = np.where(hit, depth, np.nan)
        tol = depth_jump_px * np.nan_to_num(z) / fx
        with np.errstate(invalid="ignore"):
            mark(np.abs(z[:, 1:] - z[:, :-1]) > np.minimum(tol[:, 1:], tol[:, :-1]),
                 np.abs(z[1:, :] - z[:-1, :]) > np.minimum(tol[1:, :], tol[:-1, :]))
    k = 2 * int(silhouette_px) - 1
    if k > 1:
        edge = cv2.dilate(edge.astype(np.uint8), np.ones((k, k), np.uint8)) > 0
    return edge


def _coherence(gu, gv, window: int) -> np.ndarray:
    """Structure-tensor coherence ``(l1 - l2) / (l1 + l2)`` over a ``window`` Gaussian window."""
    jxx = cv2.GaussianBlur(gu * gu, (window, window), 0)
    jxy = cv2.GaussianBlur(gu * gv, (window, window), 0)
    jyy = cv2.GaussianBlur(gv * gv, (window, window), 0)
    tr = jxx + jyy
    return np.divide(np.sqrt((jxx - jyy) ** 2 + 4 * jxy**2), tr, out=np.zeros_like(tr), where=tr > 1e-20)


def family_weights(directions: ImageDirections, sigma: float = 8.0, n: int = 4, clip: float = 4.0) -> np.ndarray:
    """Per-pixel weights that give the two line families of a neighbourhood equal weight, (H, W).

    A cross follows two families of lines; where one family is denser (a layout of long, thin
    quads: many lines one way, few the other) its pixels outnumber the other's, and the mean of
    ``d**n`` over them leans towards it. On a sheared layout (families not at right angles) the
    cross that is as close to both as it can be is their bisector, which the unweighted mean
    misses by up to the shear. The kept pixels of a ``sigma``-wide Gaussian neighbourhood are
    split by the side of the neighbourhood's mean ``d**n`` they lie on (a family each; for one
    family with noise, the two halves of its noise), and each pixel is weighted by half the
    neighbourhood's kept density over its side's, clipped to ``[1/clip, clip]``: both sides then
    weigh the same. Ours (issue 31); the paper weights every kept pixel alike.
    """
    mask = directions.mask
    w = np.zeros(mask.shape)
    if not mask.any():
        return w
    p = directions.directions**n
    k = int(2 * round(3 * sigma) + 1)
    blur = lambda a: cv2.GaussianBlur(a, (k, k), sigma)  # noqa: E731
    mf = mask.astype(np.float64)
    mean = blur(p.real * mf) + 1j * blur(p.imag * mf)
    side = (np.imag(p * np.conj(mean)) >= 0) & mask
    d_all = blur(mf)
    d_pos = blur(side.astype(np.float64))
    d_own = np.where(side, d_pos, d_all - d_pos)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(mask, 0.5 * d_all / np.maximum(d_own, 1e-12), 0.0)
    return np.clip(w, 1.0 / clip, clip) * mask


def extract_directions(
    image: np.ndarray,
    hit: np.ndarray | None = None,
    depth: np.ndarray | None = None,
    fx: float | None = None,
    magnitude_threshold: float = 0.12,
    coherence_threshold: float = 0.5,
    window: int = 11,
    silhouette_px: int = 2,
    depth_jump_px: float = 30.0,
    fine_window: int = 0,
    dense: np.ndarray | None = None,
) -> ImageDirections:
    """Extract the kept per-pixel directions of a guidance image (CrossLift Sec. 3.2).

    Parameters
    ----------
    image : (H, W, 3) uint8 or (H, W) float
        Guidance image.
    hit : (H, W) bool, optional
        Pixels that see the mesh (from the raster); all pixels when omitted.
    depth : (H, W) float, optional
        Camera-space depth, for the depth-discontinuity filter.
    fx : float, optional
        Focal length in pixels (depth-jump tolerance).
    magnitude_threshold : float
        Fraction of the per-image maximum ``|G|`` a kept pixel needs (paper: 0.12).
    coherence_threshold : float
        Minimum structure-tensor coherence (paper: 0.5).
    window : int
        Gaussian window of the structure tensor (paper: 11); sigma follows OpenCV's rule for
        the kernel size (2.0 for 11).
    silhouette_px : int
        Contour exclusion radius in pixels (0: off).
    fine_window : int
        Structure-tensor window used instead of ``window`` on the ``dense`` pixels (0: never).
    dense : (H, W) bool, optional
        Pixels whose lines are closer than ``window`` resolves.

    Returns
    -------
    ImageDirections
    """

    gray = to_gray(image)
    H, W = gray.shape
    if hit is None:
        hit = np.ones((H, W), dtype=bool)
    hit = np.asarray(hit, dtype=bool)
    if hit.shape != (H, W):

        raise ImageError(f"guidance image is {W}x{H} but the view is {hit.shape[1]}x{hit.shape[0]}; "
                         "give images at the render resolution")
    # Scharr: k_u = [[-3,0,3],[-10,0,10],[-3,0,3]] (d/du, along columns), k_v = k_u^T
    gu = cv2.Scharr(gray, cv2.CV_64F, 1, 0, borderType=cv2.BORDER_REPLICATE)
    gv = cv2.Scharr(gray, cv2.CV_64F, 0, 1, borderType=cv2.BORDER_REPLICATE)
    mag = np.hypot(gu, gv)
    coh = _coherence(gu, gv, window)
    if fine_window and dense is not None and np.any(dense):
        dense = np.asarray(dense, dtype=bool)
        if dense.shape != (H, W):
            raise ValueError(f"dense must have shape {(H, W)}, got {dense.shape}")
        coh = np.where(dense, _coherence(gu, gv, int(fine_window)), coh)

    gmax = float(mag.max())
    strong = mag >= magnitude_threshold * gmax if gmax > 0 else np.zeros((H, W), dtype=bool)
    coherent = coh >= coherence_threshold
    near_contour = contour_mask(hit, depth, fx, silhouette_px, depth_jump_px)
    m1 = hit & strong
    m2 = m1 & coherent
    keep = m2 & ~near_contour
    g = (gu + 1j * gv) * 1j  # rotate by 90 degrees: along the line, not across it
    dirs = np.zeros((H, W), dtype=np.complex128)
    dirs[keep] = g[keep] / mag[keep]
    counts = dict(on_mesh=int(hit.sum()), magnitude=int(m1.sum()), coherence=int(m2.sum()),
                  kept=int(keep.sum()))
    return ImageDirections(keep, dirs, mag, coh, counts)
