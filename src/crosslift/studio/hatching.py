"""Hatching: a cross field drawn into a view as short streamlines, a guidance image to edit.

The studio offers the geometric priors (``geometry``, ``curvature``, ``smooth``) as a starting point for the
drawing like the image priors: their field is drawn over each view as a "plus" per grid cell,
two streamlines through the cell's centre that follow the field's two directions on screen. The
lines are rasterized with :func:`crosslift.studio.strokes.polyline_coverage`, so the image reads
back (``--prior images``) as the field it was drawn from.
"""

from __future__ import annotations

import numpy as np

from crosslift.studio.strokes import INK, plain_image, polyline_coverage

__all__ = ["hatching_image", "hatching_lines", "image_directions"]


def image_directions(raster, face_dirs: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Screen directions of both cross branches at every pixel, (H, W, 2) complex128.

    ``face_dirs`` (m, 3) is one unit direction per face, ``normals`` (m, 3) the unit normals; the
    second branch is ``n x d``. Each is pushed through the camera Jacobian (CrossLift Sec. 3.3,
    ``J_p R``) at the pixel's surface point and normalized; 0 on the background.
    """
    cam = raster.camera
    fid = raster.face_id
    H, W = fid.shape
    out = np.zeros((H, W, 2), np.complex128)
    on = fid >= 0
    f = fid[on]
    pc = cam.to_camera(raster.position[on])
    x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
    for b, d in enumerate((face_dirs[f], np.cross(normals[f], face_dirs[f]))):
        dc = d @ cam.R.T
        du = cam.fx * (dc[:, 0] / z - x * dc[:, 2] / z**2)
        dv = cam.fy * (dc[:, 1] / z - y * dc[:, 2] / z**2)
        w = du + 1j * dv
        out[on, b] = np.divide(w, np.abs(w), out=np.zeros_like(w), where=np.abs(w) > 1e-12)
    return out


def _trace(dirs, mask, start, branch, length: float, step: float = 1.0):
    """One streamline of ``branch`` from ``start`` (u, v), both ways; (k, 2) points."""
    H, W = mask.shape
    halves = []
    for sign in (1.0, -1.0):
        p = np.array(start, dtype=np.float64)
        prev = None
        pts = []
        for _ in range(int(length / step)):
            j, i = round(p[0]), round(p[1])
            if not (0 <= i < H and 0 <= j < W) or not mask[i, j]:
                break
            cand = dirs[i, j]  # the two branches; with their negatives the four cross directions
            if prev is None:
                d = sign * cand[branch]
            else:
                # the one of the four closest to where the line was going (screen directions of
                # the two branches need not stay 90 degrees apart)
                opts = np.concatenate([cand, -cand])
                d = opts[np.argmax((opts * np.conj(prev)).real)]
            if d == 0:
                break
            pts.append(p.copy())
            p = p + step * np.array([d.real, d.imag])
            prev = d
        halves.append(pts)
    back, fwd = halves[1][1:][::-1], halves[0]
    return np.array(back + fwd).reshape(-1, 2)


def hatching_lines(raster, face_dirs, normals, spacing: float) -> list[np.ndarray]:
    """Streamlines through the centres of a ``spacing``-pixel grid on the mesh, both branches,
    each ``0.8 spacing`` long either way; list of (k, 2) ``(u, v)`` point arrays."""
    dirs = image_directions(raster, face_dirs, normals)
    mask = raster.face_id >= 0
    H, W = mask.shape
    lines = []
    half = 0.5 * spacing
    for v in np.arange(half, H, spacing):
        for u in np.arange(half, W, spacing):
            i, j = int(v), int(u)
            if not mask[i, j]:
                continue
            for b in (0, 1):
                pts = _trace(dirs, mask, (u, v), b, 0.8 * spacing)
                if len(pts) >= 2:
                    lines.append(pts)
    return lines


def hatching_image(raster, face_dirs, normals, spacing: float | None = None, width: float = 1.5) -> np.ndarray:
    """A view's guidance image of the field, (H, W, 3) uint8 (dark lines on the blank image)."""
    mask = raster.face_id >= 0
    H, W = mask.shape
    spacing = spacing or max(8.0, W / 24.0)
    img = plain_image(mask)
    cov = np.zeros((H, W))
    for pts in hatching_lines(raster, face_dirs, normals, spacing):
        polyline_coverage(pts, width, (H, W), out=cov)
    img = img * (1 - cov) + INK * cov
    g = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2)
