"""Conditioning images of the views: depth maps, normal maps, shaded and textured renders, the
3 x 2 grid of the paper's appendix, and PNG input/output.

CrossLift Sec. 3.1 conditions a depth ControlNet on depth maps of ``B = 6`` canonical views; the
appendix conditions Gemini / GPT image models on depth, normal and untextured renders, optionally
all six views in one 3 x 2 grid image. Everything here is computed from one
:class:`crosslift.views.raycast.ViewRaster` per view (one Embree scene for all views), with array
expressions only.

Image conventions (all ``uint8``, rows top to bottom):

* **depth** ``(H, W)``: the depth-ControlNet convention, near bright, far dark, background black,
  normalised per view: the nearest visible point is 255, the farthest ``round(255 * floor)``
  (default 26, so the far side of the object stays distinguishable from the background),
  linear in camera depth in between;
* **normal** ``(H, W, 3)``: camera-space unit normals turned towards the camera, encoded like a
  tangent-space normal map: ``R = 255 (x + 1) / 2`` (image right), ``G = 255 (y + 1) / 2`` (image
  up), ``B = 255 (z + 1) / 2`` (towards the viewer), so a surface facing the camera is
  (128, 128, 255); background black;
* **render** ``(H, W, 3)``: light grey, Lambert-shaded by a light near the camera (above left)
  plus ambient light, white background;
* **textured** ``(H, W, 3)``: the mesh's texture looked up through its per-corner UVs with
  bilinear filtering, unlit (so image gradients are texture gradients only), white background.

Normals for the normal map and the shading are per-corner normals smoothed across edges whose
dihedral angle is below ``crease_deg`` (default 40 degrees), so curved surfaces look smooth and
CAD creases stay sharp.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np

from crosslift.core.geometry import face_areas, face_normals
from crosslift.errors import InputError
from crosslift.io.images import save_png
from crosslift.limits import render_bytes, require_memory
from crosslift.views.cameras import CANONICAL_NAMES
from crosslift.views.grid import compose_grid
from crosslift.views.raycast import Raycaster

# conditioning image kinds, in the order they are written (file VIEW_<kind>.png)
IMAGE_KINDS = ("depth", "normal", "render", "textured")


BACKGROUND_WHITE = 255


def corner_normals(V, F, crease_deg: float = 40.0, block_pairs: int = 1 << 22) -> np.ndarray:
    """Per-corner shading normals, smoothed across edges flatter than ``crease_deg``.

    The normal of corner ``(f, k)`` is the area-weighted sum of the normals of the faces around
    vertex ``F[f, k]`` whose normal is within ``crease_deg`` of face ``f``'s normal.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    crease_deg : float
        0 gives flat (face) normals, 180 fully smooth vertex normals.
    block_pairs : int
        Corner pairs handled at once (bounds the memory on large meshes).

    Returns
    -------
    (m, 3, 3) float64
        Unit normal of corner ``k`` of face ``f`` at ``[f, k]``.
    """

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    fn = face_normals(V, F)
    if crease_deg <= 0 or m == 0:
        return np.repeat(fn[:, None, :], 3, axis=1)
    area = face_areas(V, F)
    cv = F.ravel()  # vertex of each corner
    cf = np.repeat(np.arange(m), 3)  # face of each corner
    order = np.argsort(cv, kind="stable")
    deg = np.bincount(cv, minlength=len(V))
    start = np.concatenate([[0], np.cumsum(deg)[:-1]])
    # all (corner, other corner at the same vertex) pairs, sum over vertices of deg^2 of them,
    # in blocks of corners so that memory stays bounded on large meshes
    reps = deg[cv]
    cos_min = np.cos(np.deg2rad(crease_deg)) - 1e-12
    acc = np.zeros((3 * m, 3))
    ends = np.cumsum(reps)
    block = max(int(block_pairs), 1)
    c0 = 0
    while c0 < 3 * m:
        c1 = int(np.searchsorted(ends, (ends[c0 - 1] if c0 else 0) + block, side="right"))
        c1 = max(c1, c0 + 1)
        r = reps[c0:c1]
        rows = np.repeat(np.arange(c0, c1), r)
        offs = np.arange(len(rows)) - np.repeat(np.cumsum(r) - r, r)
        cols = order[start[cv[rows]] + offs]
        fa, fb = cf[rows], cf[cols]
        cos = np.einsum("ij,ij->i", fn[fa], fn[fb])
        w = np.where(cos >= cos_min, area[fb], 0.0)
        for d in range(3):
            acc[c0:c1, d] = np.bincount(rows - c0, weights=w * fn[fb, d], minlength=c1 - c0)
        c0 = c1
    nrm = np.linalg.norm(acc, axis=1, keepdims=True)
    bad = nrm[:, 0] < 1e-300
    acc[~bad] /= nrm[~bad]
    acc[bad] = fn[cf[bad]]
    return acc.reshape(m, 3, 3)


def _hit_normals(raster, corner_n=None):
    """Flat indices (k,) of the pixels that see the mesh and their unit world normals (k, 3),
    turned towards the camera."""
    idx = np.flatnonzero(raster.face_id.ravel() >= 0)
    if corner_n is None:
        n = raster.normal.reshape(-1, 3)[idx]
    else:
        fid = raster.face_id.ravel()[idx]
        b = raster.bary.reshape(-1, 3)[idx]
        c = np.take(corner_n, fid, axis=0)
        n = b[:, 0:1] * c[:, 0] + b[:, 1:2] * c[:, 1] + b[:, 2:3] * c[:, 2]
    # open surfaces seen from behind: show the side facing the camera
    view = raster.position.reshape(-1, 3)[idx] - raster.camera.position
    n = np.where((np.einsum("kd,kd->k", n, view) > 0)[:, None], -n, n)
    norm = np.sqrt(np.einsum("kd,kd->k", n, n))[:, None]
    return idx, np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def pixel_normals(raster, corner_n: np.ndarray | None = None) -> np.ndarray:
    """Unit world normals per pixel ``(H, W, 3)``, turned towards the camera (0 on background).

    ``corner_n`` (m, 3, 3) from :func:`corner_normals` is interpolated with the barycentrics;
    without it the raster's face normals are used.
    """
    idx, n = _hit_normals(raster, corner_n)
    out = np.zeros((raster.face_id.size, 3))
    out[idx] = n
    return out.reshape(raster.face_id.shape + (3,))


def _normals_of(raster, normals):
    """(idx, camera-space normals (k, 3)) from optional (H, W, 3) world normals."""
    if normals is None:
        idx, n = _hit_normals(raster)
    else:
        idx = np.flatnonzero(raster.face_id.ravel() >= 0)
        n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)[idx]
    return idx, np.einsum("kd,ed->ke", n, raster.camera.R)  # world -> camera (OpenCV axes)


def _normal_map(shape, idx, nc):
    out = np.zeros((shape[0] * shape[1], 3), dtype=np.uint8)
    # OpenCV camera axes (x right, y down, z forward) -> normal-map axes (right, up, to viewer)
    enc = nc * np.array([1.0, -1.0, -1.0])
    out[idx] = np.clip(np.rint(127.5 * (enc + 1.0)), 0, 255).astype(np.uint8)
    return out.reshape(shape + (3,))


def _shade(shape, idx, nc, albedo, ambient):
    light = np.array([-0.3, -0.45, -1.0])
    light /= np.linalg.norm(light)
    lam = np.clip(np.einsum("kd,d->k", nc, light), 0.0, 1.0)
    val = np.clip(np.rint(255.0 * albedo * (ambient + (1.0 - ambient) * lam)), 0, 255).astype(np.uint8)
    out = np.full(shape[0] * shape[1], BACKGROUND_WHITE, dtype=np.uint8)
    out[idx] = val
    return np.repeat(out.reshape(shape)[..., None], 3, axis=2)


def depth_image(raster, floor: float = 0.1) -> np.ndarray:
    """Depth map in the depth-ControlNet convention (see the module docstring).

    Parameters
    ----------
    raster : ViewRaster
    floor : float in [0, 1)
        Brightness of the farthest visible point, as a fraction of 255.

    Returns
    -------
    (H, W) uint8
    """
    mask = raster.mask
    out = np.zeros(mask.shape, dtype=np.uint8)
    if not mask.any():
        return out
    d = raster.depth[mask]
    lo, hi = float(d.min()), float(d.max())
    s = (hi - d) / (hi - lo) if hi > lo else np.ones_like(d)
    out[mask] = np.clip(np.rint(255.0 * (floor + (1.0 - floor) * s)), 0, 255).astype(np.uint8)
    return out


def normal_image(raster, normals: np.ndarray | None = None) -> np.ndarray:
    """Camera-space normal map (see the module docstring).

    Parameters
    ----------
    raster : ViewRaster
    normals : (H, W, 3) float, optional
        World normals per pixel (default: the face normals, turned towards the camera).

    Returns
    -------
    (H, W, 3) uint8
    """
    idx, nc = _normals_of(raster, normals)
    return _normal_map(raster.face_id.shape, idx, nc)


def shaded_image(raster, normals: np.ndarray | None = None, albedo: float = 0.82,
                 ambient: float = 0.35) -> np.ndarray:
    """Untextured render: light grey Lambert shading, white background.

    The light sits near the camera, a little above and to the left (camera-space direction to
    the light ``(-0.3, -0.45, -1)`` normalised), so every visible surface gets some light.

    Parameters
    ----------
    raster : ViewRaster
    normals : (H, W, 3) float, optional
        World normals per pixel (default: the face normals, turned towards the camera).
    albedo, ambient : float
        Grey level of a fully lit surface and the share of ambient light.

    Returns
    -------
    (H, W, 3) uint8
    """
    idx, nc = _normals_of(raster, normals)
    return _shade(raster.face_id.shape, idx, nc, albedo, ambient)


def textured_image(raster, uv: np.ndarray, texture: np.ndarray) -> np.ndarray:
    """Textured render: bilinear texture lookup through per-corner UVs, unlit, white background.

    Parameters
    ----------
    raster : ViewRaster
    uv : (m, 3, 2) float
        Per-corner texture coordinates; ``v = 1`` is the top row of ``texture``. Coordinates
        outside [0, 1] repeat the texture.
    texture : (h, w, 3) uint8

    Returns
    -------
    (H, W, 3) uint8
    """

    texture = np.ascontiguousarray(texture)
    if texture.ndim == 2:
        texture = np.repeat(texture[..., None], 3, axis=2)
    if texture.ndim != 3 or texture.shape[2] < 3 or texture.dtype != np.uint8:
        raise InputError(f"texture must be an (h, w, 3) uint8 image, got {texture.shape} {texture.dtype}")
    texture = np.ascontiguousarray(texture[..., :3])
    h, w = texture.shape[:2]
    mask = raster.mask
    fid = raster.face_id[mask]
    tuv = np.einsum("kj,kjd->kd", raster.bary[mask], np.asarray(uv, dtype=np.float64)[fid])
    # repeat outside [0, 1] only, so u = 1 stays on the last column of an atlas
    out_of_range = (tuv < 0) | (tuv > 1)
    tuv = np.where(out_of_range, tuv - np.floor(tuv), tuv)
    mx = np.zeros(mask.shape, dtype=np.float32)
    my = np.zeros(mask.shape, dtype=np.float32)
    # texel centres: column j at u = (j + 0.5) / w, row i at v = 1 - (i + 0.5) / h
    mx[mask] = tuv[:, 0] * w - 0.5
    my[mask] = (1.0 - tuv[:, 1]) * h - 0.5
    img = cv2.remap(texture, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    img[~mask] = BACKGROUND_WHITE
    return img


def render_views(mesh, cameras, raycaster=None, crease_deg: float = 40.0,
                 depth_floor: float = 0.1) -> list:
    """Ray-cast every camera once and build all its conditioning images.

    Parameters
    ----------
    mesh : crosslift.mesh.Mesh
        Anything with ``V``, ``F`` and optional ``uv`` (m, 3, 2) and ``texture`` (h, w, 3).
    cameras : list of Camera
    raycaster : Raycaster, optional
        Reuse an existing scene of ``mesh``.
    crease_deg : float
        Shading-normal crease angle (:func:`corner_normals`).
    depth_floor : float
        :func:`depth_image` ``floor``.

    Returns
    -------
    list of crosslift.priors.base.ViewInputs
        One per camera, with ``textured`` set when the mesh has UVs and a texture.
    """

    cameras = list(cameras)
    if cameras:
        # refuse before the first ray is cast what the machine cannot hold
        res = max(max(c.width, c.height) for c in cameras)
        require_memory(render_bytes(len(cameras), res), f"rendering {len(cameras)} views at {res} px",
                       "use a lower --resolution or fewer views")
    if raycaster is None:
        raycaster = Raycaster(mesh.V, mesh.F)
    cn = corner_normals(mesh.V, mesh.F, crease_deg)
    uv = getattr(mesh, "uv", None)
    tex = getattr(mesh, "texture", None)
    views = []
    for cam in cameras:
        r = raycaster.render(cam)
        idx, n = _hit_normals(r, cn)
        nc = np.einsum("kd,ed->ke", n, cam.R)
        shape = r.face_id.shape
        textured = textured_image(r, uv, tex) if uv is not None and tex is not None else None
        views.append(ViewInputs(cam.name, cam, r, depth_image(r, depth_floor), _normal_map(shape, idx, nc),
                                _shade(shape, idx, nc, 0.82, 0.35), textured))
    return views


def write_view_images(views, out_dir, kinds=IMAGE_KINDS, grid: bool = True, progress=None) -> list[str]:
    """Write ``VIEW_<kind>.png`` for every view and ``grid_<kind>.png`` when all 6 canonical
    views are present (and of one size), all atomically.

    Parameters
    ----------
    views : list of ViewInputs
    out_dir : str
    kinds : sequence of str
        Subset of :data:`IMAGE_KINDS`; ``textured`` is skipped for views without one.
    grid : bool
        Also write the 3 x 2 grids.
    progress : callable(str), optional

    Returns
    -------
    list of str
        Paths written.
    """
    paths = []
    for kind in kinds:
        if kind not in IMAGE_KINDS:
            raise InputError(f"unknown image kind '{kind}'; choose from {', '.join(IMAGE_KINDS)}")
        imgs = {v.name: getattr(v, kind) for v in views}
        if all(im is None for im in imgs.values()):
            continue
        for name, im in imgs.items():
            if im is not None:
                p = os.path.join(out_dir, f"{name}_{kind}.png")
                save_png(p, im)
                paths.append(p)
        # the grid needs one size (views refined for dense lines have more pixels: no grid then)
        if (grid and all(imgs.get(n) is not None for n in CANONICAL_NAMES)
                and len({imgs[n].shape for n in CANONICAL_NAMES}) == 1):
            p = os.path.join(out_dir, f"grid_{kind}.png")
            save_png(p, compose_grid(imgs))
            paths.append(p)
        if progress:
            progress(f"wrote {kind} images")
    return paths


@dataclass
class ViewInputs:
    """Everything a prior may look at for one view (all images (H, W[, 3]) uint8).

    Attributes
    ----------
    name : str
        View name ("front", ..., "fib03").
    camera : crosslift.views.cameras.Camera
    raster : crosslift.views.raycast.ViewRaster
    depth : (H, W) uint8
        Depth-ControlNet convention: near bright, far dark, background black.
    normal : (H, W, 3) uint8
        Camera-space normals as RGB.
    render : (H, W, 3) uint8
        Untextured shaded render (light grey).
    textured : (H, W, 3) uint8 or None
        Textured render when the mesh has a texture.
    """

    name: str
    camera: object
    raster: object
    depth: np.ndarray
    normal: np.ndarray
    render: np.ndarray
    textured: np.ndarray | None = None
