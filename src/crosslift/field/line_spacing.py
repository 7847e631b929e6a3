"""How far apart the lines of a guidance image are, from the image alone.

The direction filters of CrossLift Sec. 3.2 (Scharr gradients, an 11 x 11 structure tensor and
its coherence) need the lines of one family to be apart by about the tensor window: the window
then holds one line at a time. Measured on anti-aliased grids (``benchmarks/README.md``, "Line
spacing"): with the 11 px window the kept share of pixels is 0.30-0.38 from 10 px spacing up,
0.22 at 9 px, 0.05-0.07 at 8 px and nothing below 7 px, for line widths of 1.5-2.5 px; lines 5 px
wide need 12 px. So :data:`RESOLVED_SPACING` is ``window - 1``.

:func:`line_spacing` estimates the spacing of parallel lines per image tile from the
autocorrelation of the (high-passed, windowed) grey image: a family of parallel lines with
spacing ``p`` correlates with itself shifted by ``p`` across the lines, so the nearest strong
off-centre peak of the autocorrelation is at the spacing of the densest line family of the
tile (a single line, or lines at random distances, give no such peak). The spectrum's peak was
tried first and measured worse: with two or three lines in a tile its harmonics and the
crossings of two families dominate.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.ndimage import distance_transform_edt

from crosslift.field.directions import to_gray

__all__ = ["LineSpacing", "line_spacing", "resolved_spacing", "spacing_map", "RESOLVED_SPACING"]


def resolved_spacing(window: int = 11) -> float:
    """Smallest line spacing (pixels) the direction filters resolve with a structure-tensor
    window of ``window`` pixels (measured, see the module docstring)."""
    return float(window - 1)


RESOLVED_SPACING = resolved_spacing(11)


@dataclass
class LineSpacing:
    """Line spacing of one image.

    Attributes
    ----------
    centers : (k, 2) float64
        Tile centres ``(u, v)`` in pixels of the tiles where lines were found.
    spacing : (k,) float64
        Spacing in pixels of the densest line family of each of those tiles.
    tiles : int
        Tiles examined (enough surface in them).
    """

    centers: np.ndarray
    spacing: np.ndarray
    tiles: int
    tile: int = 64
    resolved: np.ndarray | None = None  # (j, 2) centres of the examined tiles without a repeat

    def densest(self, q: float = 0.1) -> float | None:
        """The ``q`` quantile of the tile spacings (None without lines)."""
        return float(np.quantile(self.spacing, q)) if len(self.spacing) else None

    def dense_share(self, spacing: float) -> float:
        """Share of the examined tiles whose lines are closer than ``spacing``."""
        return float((self.spacing < spacing).sum() / max(self.tiles, 1))


def _hann(n):
    return 0.5 - 0.5 * np.cos(2 * np.pi * (np.arange(n) + 0.5) / n)


def _nearest_repeat(C, band, n, min_correlation, min_dip):
    """Distance of the nearest strong off-centre peak of a centred autocorrelation ``C`` (n, n)
    that dips at half its lag, or None."""
    peaks = (C >= min_correlation) & (C >= cv2.dilate(C, np.ones((3, 3), np.uint8))) & band
    ii, jj = np.nonzero(peaks)
    if len(ii) == 0:
        return None
    # a repeat across lines dips in between (half the lag falls between two lines); along a
    # line the correlation stays high and its local maxima are no repeat
    hi = np.rint(n // 2 + (ii - n // 2) / 2.0).astype(int)
    hj = np.rint(n // 2 + (jj - n // 2) / 2.0).astype(int)
    dip = C[ii, jj] - C[hi, hj] >= min_dip
    if not dip.any():
        return None
    ii, jj = ii[dip], jj[dip]
    k = int(np.argmin(np.hypot(ii - n // 2, jj - n // 2)))
    return _refine(C, ii[k], jj[k], n)


def _refine(C, i, j, n):
    """Sub-pixel distance from the zero lag of the autocorrelation peak at bin (i, j)
    (a parabola through the peak and its neighbours along each axis)."""
    off = []
    for a, b in (((i - 1, j), (i + 1, j)), ((i, j - 1), (i, j + 1))):
        lo, hi, c = float(C[a]), float(C[b]), float(C[i, j])
        den = lo - 2 * c + hi
        off.append(0.5 * (lo - hi) / den if den < 0 else 0.0)
    return float(np.hypot(i + off[0] - n // 2, j + off[1] - n // 2))


def line_spacing(image: np.ndarray, mask: np.ndarray | None = None, tile: int = 64, min_period: float = 2.5,
                 min_correlation: float = 0.3, min_dip: float = 0.25, min_cover: float = 0.5) -> LineSpacing:
    """Spacing of parallel lines per ``tile`` x ``tile`` tile (non-overlapping tiles).

    Parameters
    ----------
    image : (H, W, 3) uint8 or (H, W) float
    mask : (H, W) bool, optional
        Pixels of the surface (all when omitted); tiles with less than ``min_cover`` of it are
        skipped, and outside it the image counts as its mean.
    tile : int
        Tile size in pixels; spacings up to ``tile / 2`` are found (larger ones are resolved by
        the filters anyway).
    min_period : float
        Shortest spacing looked for (2 px is the Nyquist limit).
    min_correlation : float
        A repeat counts when the normalised autocorrelation at its lag is at least this (a
        single line, or lines at random distances, have none).
    min_dip : float
        ... and the autocorrelation at half that lag is lower by at least this (between two
        parallel lines); along a line it stays high.

    Returns
    -------
    LineSpacing
    """
    g = to_gray(image).astype(np.float64)
    H, W = g.shape
    m = np.ones((H, W), bool) if mask is None else np.asarray(mask, bool)
    if m.shape != (H, W):
        raise ValueError(f"mask must have shape {(H, W)}, got {m.shape}")
    tile = int(tile)
    if tile < 8:
        raise ValueError(f"tile must be >= 8 pixels, got {tile}")
    # high-pass: shading and the surface/background step are not lines
    fill = np.where(m, g, g[m].mean() if m.any() else 0.0)
    hp = fill - cv2.GaussianBlur(fill, (0, 0), tile / 4.0)
    win = np.outer(_hann(tile), _hann(tile))
    n = 2 * tile  # zero padding: the autocorrelation does not wrap around
    lag = np.fft.fftfreq(n) * n  # lag in pixels of each bin
    dy, dx = lag[:, None], lag[None, :]
    dist = np.hypot(dx, dy)
    band_c = np.fft.fftshift((dist >= min_period) & (dist <= tile / 2.0))
    step = tile
    origins = [(i0, j0) for i0 in range(0, max(H - tile, 0) + 1, step)
               for j0 in range(0, max(W - tile, 0) + 1, step)
               if m[i0:i0 + tile, j0:j0 + tile].shape == (tile, tile)
               and m[i0:i0 + tile, j0:j0 + tile].mean() >= min_cover]
    centers, spacing, resolved = [], [], []
    for b0 in range(0, len(origins), 64):  # batches of tiles: one FFT call each
        batch = origins[b0:b0 + 64]
        mt = np.stack([m[i0:i0 + tile, j0:j0 + tile] for i0, j0 in batch]).astype(np.float64)
        t = np.stack([hp[i0:i0 + tile, j0:j0 + tile] for i0, j0 in batch])
        mean = (t * mt).sum((1, 2)) / mt.sum((1, 2))
        t = (t - mean[:, None, None]) * mt * win
        # autocorrelation (Wiener-Khinchin), divided by the window's own so that a lag counts
        # as much as the overlap it has
        A = np.fft.ifft2(np.abs(np.fft.fft2(t, s=(n, n))) ** 2).real
        Wa = np.fft.ifft2(np.abs(np.fft.fft2(mt * win, s=(n, n))) ** 2).real
        for k, (i0, j0) in enumerate(batch):
            a, wa = A[k], Wa[k]
            centre = (j0 + (tile - 1) / 2.0, i0 + (tile - 1) / 2.0)
            if a[0, 0] <= 1e-12 * max(wa[0, 0], 1e-300):
                resolved.append(centre)
                continue  # a flat tile
            ok = wa > 0.2 * wa[0, 0]
            C = np.where(ok, a / np.where(ok, wa, 1.0), 0.0) / (a[0, 0] / wa[0, 0])
            sp = _nearest_repeat(np.fft.fftshift(C).astype(np.float32), band_c, n, min_correlation, min_dip)
            if sp is not None:
                spacing.append(sp)
                centers.append(centre)
            else:
                resolved.append(centre)
    tiles = len(origins)
    return LineSpacing(np.asarray(centers, dtype=np.float64).reshape(-1, 2), np.asarray(spacing, dtype=np.float64),
                       tiles, tile, np.asarray(resolved, dtype=np.float64).reshape(-1, 2))


def spacing_map(ls: LineSpacing, shape) -> np.ndarray:
    """Per-pixel line spacing, (H, W) float64: the spacing of the tile's lines where a repeat was
    found, ``inf`` in the examined tiles without one (flat, or lines further apart than half a
    tile: resolved anyway), and in the tiles with too little surface (at silhouettes) that of
    the nearest examined tile; ``inf`` everywhere when no tile found lines."""
    H, W = int(shape[0]), int(shape[1])
    t = int(ls.tile)
    if len(ls.spacing) == 0:
        return np.full((H, W), np.inf)
    gh, gw = -(-H // t), -(-W // t)
    grid = np.full((gh, gw), np.nan)
    gi = np.clip(((ls.centers[:, 1] - (t - 1) / 2.0) / t).round().astype(int), 0, gh - 1)
    gj = np.clip(((ls.centers[:, 0] - (t - 1) / 2.0) / t).round().astype(int), 0, gw - 1)
    grid[gi, gj] = ls.spacing
    if ls.resolved is not None and len(ls.resolved):
        ri = np.clip(((ls.resolved[:, 1] - (t - 1) / 2.0) / t).round().astype(int), 0, gh - 1)
        rj = np.clip(((ls.resolved[:, 0] - (t - 1) / 2.0) / t).round().astype(int), 0, gw - 1)
        grid[ri, rj] = np.inf
    missing = np.isnan(grid)
    if missing.any():
        _, (ii, jj) = distance_transform_edt(missing, return_indices=True)
        grid = grid[ii, jj]
    return np.repeat(np.repeat(grid, t, axis=0), t, axis=1)[:H, :W]
