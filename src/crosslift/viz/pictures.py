"""The pictures a person looks at: shaded views of a mesh with cross-field glyphs and
singularities, quad meshes (optionally coloured by a per-face value such as the scaled Jacobian,
as in the paper's SJ figure), checkerboard parameterizations and the 4-RoSy colour coding of the
kept image directions (CrossLift Fig. "Gradient Extraction").

Everything is drawn on the CPU: :class:`crosslift.views.raycast.Raycaster` gives per-pixel face ids,
barycentrics and depths; the surface is shaded with a headlight Lambert model; overlays are drawn
in image space with OpenCV's anti-aliased lines. An overlay point is drawn only where it is
visible, i.e. where its camera depth matches the ray-cast depth near its pixel
(:func:`visible_points`). Images are RGB ``(H, W, 3) uint8``; functions return arrays and
:func:`save_png` writes them (atomically).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

from crosslift.core.geometry import face_normals, field_directions
from crosslift.core.topology import (
    polygon_corners,
    triangulate_polygons,
    undirected_edges,
)
from crosslift.evaluate.quality import polygon_areas
from crosslift.views.cameras import Camera, frame_cameras, orthonormal_frame
from crosslift.views.raycast import Raycaster, ViewRaster
from crosslift.views.render import textured_image
from crosslift.viz.colors import colormap, hsv_to_rgb

LIGHT_GREY = (205, 205, 205)


BACKGROUND = (255, 255, 255)


GLYPH_COLOR = (30, 30, 30)


EDGE_COLOR = (35, 35, 35)


POSITIVE_COLOR = (220, 30, 30)   # singularity of index > 0 (e.g. +1/4): red


NEGATIVE_COLOR = (30, 60, 220)   # singularity of index < 0: blue


#: threads that make the views of one picture at once (the ray casts and most numpy steps release
#: the GIL); the views are independent, so the picture is the same with any number
PICTURE_THREADS = min(4, os.cpu_count() or 1)


def picture_threads() -> int:
    """:data:`PICTURE_THREADS`, or 1 while the machine is busy (a 1-minute load average above
    its cores less one half): there the threads found no free core and made the quad pictures
    10 to 20 % slower (measured at load 8 on 2 cores)."""
    try:
        busy = os.getloadavg()[0] > (os.cpu_count() or 1) - 0.5
    except OSError:  # no load average on this platform
        busy = False
    return 1 if busy else PICTURE_THREADS


def per_camera(view, cams) -> list:
    """``[view(cam) for cam in cams]``, the views made in :func:`picture_threads` threads."""
    threads = picture_threads()
    if threads <= 1 or len(cams) <= 1:
        return [view(cam) for cam in cams]
    with ThreadPoolExecutor(min(threads, len(cams)), thread_name_prefix="crosslift-picture") as pool:
        return list(pool.map(view, cams))


def picture_cameras(V, views=3, resolution: int = 768, up=(0.0, 1.0, 0.0), elevation_deg: float = 20.0):
    """Oblique cameras framing the mesh, or the cameras given.

    Parameters
    ----------
    V : (n, 3) float64
    views : int or list of Camera
        An int ``k`` gives ``k`` views at azimuths ``-30 + 360 j / k`` degrees around ``up``
        (starting from the front, see :func:`crosslift.views.cameras.canonical_views`), looking
        ``elevation_deg`` down; a list of cameras is returned as is.
    resolution : int
        Image width and height in pixels.
    up : (3,) float
        The mesh's up axis.

    Returns
    -------
    list of Camera
    """
    if not isinstance(views, (int, np.integer)):
        return list(views)
    if views < 1:
        raise ValueError(f"views must be >= 1, got {views}")

    up_, front, right = orthonormal_frame(up)
    az = np.deg2rad(-30.0 + 360.0 * np.arange(views) / views)
    el = np.deg2rad(elevation_deg)
    dirs = (np.cos(el) * (np.cos(az)[:, None] * front + np.sin(az)[:, None] * right)
            + np.sin(el) * up_)
    names = [f"view {j + 1}" for j in range(views)]
    return frame_cameras(V, dirs, names, [up_] * views, resolution)


def headlight(raster: ViewRaster) -> np.ndarray:
    """``|n . d|`` at the hit pixels of a ray-cast view (face normal ``n``, unit viewing ray ``d``),
    in the order of ``raster.face_id >= 0``: what :func:`shade` lights with, computed once for
    the several colourings of one view (``light=``)."""
    hit = raster.face_id >= 0
    d = raster.position[hit] - raster.camera.position
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    return np.abs(np.einsum("ij,ij->i", raster.normal[hit], d))


def shade(raster: ViewRaster, base_color=LIGHT_GREY, face_colors=None, pixel_colors=None,
          background=BACKGROUND, ambient: float = 0.3, light: np.ndarray | None = None) -> np.ndarray:
    """Headlight Lambert shading of a ray-cast view.

    ``color = base * (ambient + (1 - ambient) |n . d|)`` with ``n`` the face normal and ``d`` the
    viewing ray; ``|.|`` so that back faces of open meshes are lit like front faces.

    Parameters
    ----------
    raster : ViewRaster
    base_color : (3,) int
        Surface colour (RGB 0..255) where neither ``face_colors`` nor ``pixel_colors`` is given.
    face_colors : (m, 3) uint8, optional
        Colour of every face of the ray-cast mesh.
    pixel_colors : (H, W, 3) uint8, optional
        Colour of every pixel (a texture lookup, a checkerboard).
    background : (3,) int
    ambient : float
    light : (hits,) float64, optional
        :func:`headlight` of ``raster``, when the caller has it.

    Returns
    -------
    (H, W, 3) uint8
    """
    H, W = raster.face_id.shape
    hit = raster.face_id >= 0
    if not hit.any():
        img = np.empty((H, W, 3), dtype=np.float64)
        img[:] = np.asarray(background, dtype=np.float64)
        return img.astype(np.uint8)
    lam = headlight(raster) if light is None else light
    if pixel_colors is not None:
        base = np.asarray(pixel_colors, dtype=np.float64)[hit]
    elif face_colors is not None:
        base = np.asarray(face_colors, dtype=np.float64)[raster.face_id[hit]]
    else:
        base = np.broadcast_to(np.asarray(base_color, dtype=np.float64), (int(hit.sum()), 3))
    # rounded and clipped per pixel as a whole float image would be, on the hit pixels only
    out = np.empty((H, W, 3), dtype=np.uint8)
    out[:] = np.clip(np.rint(np.asarray(background, dtype=np.float64)), 0, 255).astype(np.uint8)
    out[hit] = np.clip(np.rint(base * (ambient + (1.0 - ambient) * lam)[:, None]), 0, 255).astype(np.uint8)
    return out


def visible_points(raster: ViewRaster, points, rel_tol: float = 0.01, window: int = 1):
    """Which world points are visible in a ray-cast view, and where they project.

    A point is visible when it lies in front of the camera, inside the image, and within
    ``rel_tol * z`` of the ray-cast depth at some surface pixel of the ``(2 window + 1)^2``
    neighbourhood of its pixel (the neighbourhood keeps points on silhouettes and on steep
    surfaces, whose own pixel centre sees a slightly different depth).

    Parameters
    ----------
    raster : ViewRaster
    points : (k, 3) float64
    rel_tol : float
        Depth tolerance relative to the point's depth.
    window : int

    Returns
    -------
    visible : (k,) bool
    uv : (k, 2) float64
        Pixel coordinates (u column, v row).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    uv, z = raster.camera.project(P)
    H, W = raster.depth.shape
    ok = np.isfinite(uv).all(1) & (z > 0)
    col = np.rint(np.where(ok, uv[:, 0], -1)).astype(np.int64)
    row = np.rint(np.where(ok, uv[:, 1], -1)).astype(np.int64)
    ok &= (col >= 0) & (col < W) & (row >= 0) & (row < H)
    vis = np.zeros(len(P), dtype=bool)
    tol = rel_tol * np.abs(z)
    for di in range(-window, window + 1):
        for dj in range(-window, window + 1):
            r = np.clip(row + di, 0, H - 1)
            c = np.clip(col + dj, 0, W - 1)
            surf = raster.face_id[r, c] >= 0
            vis |= ok & surf & (np.abs(raster.depth[r, c] - z) <= tol)
    return vis, uv


def draw_segments(image, raster: ViewRaster, P0, P1, color, thickness: int = 1, samples: int = 3,
                  rel_tol: float = 0.003) -> np.ndarray:
    """Draw world segments ``P0[i] -> P1[i]`` (k, 3) with anti-aliased lines where visible.

    A segment is drawn when most of ``samples`` points along it (end points excluded) are
    visible (:func:`visible_points`). ``image`` is modified in place and returned.
    """
    _polylines(image, *visible_segments(raster, P0, P1, samples, rel_tol), color, thickness)
    return image


def visible_segments(raster: ViewRaster, P0, P1, samples: int = 3, rel_tol: float = 0.003):
    """``(uv0, uv1)``: image end points of the segments :func:`draw_segments` draws (found once
    for several images of one view)."""
    P0 = np.asarray(P0, dtype=np.float64).reshape(-1, 3)
    P1 = np.asarray(P1, dtype=np.float64).reshape(-1, 3)
    if len(P0) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    t = (np.arange(samples) + 1.0) / (samples + 1)
    S = P0[None] + t[:, None, None] * (P1 - P0)[None]
    vis, _ = visible_points(raster, S.reshape(-1, 3), rel_tol)
    keep = vis.reshape(samples, -1).sum(0) * 2 > samples
    uv0, z0 = raster.camera.project(P0[keep])
    uv1, z1 = raster.camera.project(P1[keep])
    good = np.isfinite(uv0).all(1) & np.isfinite(uv1).all(1) & (z0 > 0) & (z1 > 0)
    return uv0[good], uv1[good]


def _polylines(image, uv0, uv1, color, thickness):
    """One OpenCV call for all segments; sub-pixel end points through ``shift``."""

    if len(uv0) == 0:
        return
    shift = 4
    # clamp far-away end points: OpenCV's fixed-point coordinates must not overflow
    lim = 4.0 * max(image.shape[:2])
    pts = np.stack([uv0, uv1], axis=1).clip(-lim, lim)
    pts = np.rint(pts * (1 << shift)).astype(np.int32).reshape(-1, 2, 1, 2)
    cv2.polylines(image, list(pts), False, tuple(int(c) for c in color), thickness, cv2.LINE_AA, shift)


def draw_points(image, raster: ViewRaster, points, colors, radius: int = 4, rel_tol: float = 0.01):
    """Draw filled anti-aliased discs at the visible world ``points`` (k, 3); ``colors`` (3,) or
    (k, 3). ``image`` is modified in place and returned."""

    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0:
        return image
    cols = np.broadcast_to(np.asarray(colors), (len(P), 3))
    vis, uv = visible_points(raster, P, rel_tol)
    shift = 4
    for (u, v), c in zip(uv[vis], cols[vis]):  # a handful of singularities: a loop is fine
        center = (int(round(u * (1 << shift))), int(round(v * (1 << shift))))
        cv2.circle(image, center, int(radius) << shift, tuple(int(x) for x in c), -1, cv2.LINE_AA, shift)
        cv2.circle(image, center, int(radius) << shift, (255, 255, 255), 1, cv2.LINE_AA, shift)
    return image


def value_colors(values, cmap: str = "coolwarm", vmin: float = 0.8, vmax: float = 1.0) -> np.ndarray:
    """Colour per value: clamp to ``[vmin, vmax]``, map through a colour map (:func:`colors.colormap`).

    ``vmin`` gets the colormap's bottom colour and ``vmax`` its top colour (the paper's SJ figure:
    per-face minimum SJ clamped to [0.8, 1] with 'coolwarm', so 1 is red and <= 0.8 blue).

    Returns
    -------
    (k, 3) uint8
    """
    v = np.asarray(values, dtype=np.float64)
    t = np.clip((v - vmin) / max(vmax - vmin, 1e-300), 0.0, 1.0)
    t = np.where(np.isfinite(t), t, 0.0)
    return np.rint(colormap(t, cmap) * 255).astype(np.uint8)


def rosy_colors(directions, n: int = 4) -> np.ndarray:
    """The n-RoSy colour scheme: hue = ``arg(d**n) / 2 pi``, full saturation and value.

    All ``n`` rotations of a direction (``d`` and ``i d`` for n = 4) get the same colour.

    Parameters
    ----------
    directions : (...) complex
        Image-space directions ``du + i dv``.

    Returns
    -------
    (..., 3) uint8
    """
    d = np.asarray(directions, dtype=np.complex128)
    hue = np.mod(np.angle(d ** n) / (2 * np.pi), 1.0)
    hsv = np.stack([hue, np.ones_like(hue), np.ones_like(hue)], axis=-1)
    return np.rint(hsv_to_rgb(hsv) * 255).astype(np.uint8)


def _put_label(img, text, org=(8, 22), scale=0.6):

    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)


def view_grid(images, labels=None, cols: int | None = None, pad: int = 4, background=BACKGROUND) -> np.ndarray:
    """Tile images (each (H_i, W_i, 3) uint8) in a grid of ``cols`` columns with labels.

    Tiles are as large as the largest image; each label is written in its tile's top-left corner.

    Returns
    -------
    (rows * (H + pad) + pad, cols * (W + pad) + pad, 3) uint8
    """
    images = [np.asarray(im) for im in images]
    if not images:
        raise ValueError("view_grid needs at least one image")
    images = [np.repeat(im[..., None], 3, axis=2) if im.ndim == 2 else im[..., :3] for im in images]
    cols = len(images) if cols is None else max(1, min(int(cols), len(images)))
    rows = -(-len(images) // cols)
    H = max(im.shape[0] for im in images)
    W = max(im.shape[1] for im in images)
    out = np.empty((rows * (H + pad) + pad, cols * (W + pad) + pad, 3), dtype=np.uint8)
    out[:] = np.asarray(background, dtype=np.uint8)
    for k, im in enumerate(images):
        r, c = divmod(k, cols)
        y, x = pad + r * (H + pad), pad + c * (W + pad)
        tile = out[y:y + H, x:x + W]
        tile[:im.shape[0], :im.shape[1]] = im
        if labels is not None and k < len(labels) and labels[k]:
            _put_label(tile, str(labels[k]), scale=max(0.4, H / 1280))
    return out


def colorbar(height: int, cmap: str = "coolwarm", vmin: float = 0.8, vmax: float = 1.0,
             label: str = "", width: int = 110) -> np.ndarray:
    """A vertical colour bar image ((height, width, 3) uint8): top ``vmax``, bottom ``vmin``."""

    img = np.full((height, width, 3), 255, dtype=np.uint8)
    top, bot = int(0.15 * height), int(0.85 * height)
    bar = np.linspace(vmax, vmin, max(bot - top, 2))
    img[top:top + len(bar), 10:34] = value_colors(bar, cmap, vmin, vmax)[:, None, :]
    cv2.rectangle(img, (10, top), (33, top + len(bar) - 1), (0, 0, 0), 1)
    scale = max(0.4, height / 1600)
    for val, y in ((vmax, top), (0.5 * (vmin + vmax), top + len(bar) // 2), (vmin, top + len(bar) - 1)):
        cv2.putText(img, f"{val:.2f}", (40, y + 5), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)
    if label:
        cv2.putText(img, label, (4, max(top - 12, 14)), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1,
                    cv2.LINE_AA)
    return img


def _glyph_sites(raster: ViewRaster, centroids, candidates, glyphs: int):
    """Choose at most one visible face per image cell for a glyph.

    The cell size is ``sqrt(mask area / glyphs)`` pixels, but never smaller than the mean
    projected face size (``sqrt(mask area / visible faces)``), so glyphs neither crowd nor
    outnumber the faces. Returns the chosen faces (k,) and the cell size in pixels.
    """
    area = float(raster.mask.sum())
    vis, uv = visible_points(raster, centroids[candidates])
    faces = candidates[vis]
    if len(faces) == 0 or area == 0:
        return faces, 1.0
    n_vis = max(len(np.unique(raster.face_id[raster.mask])), 1)
    cell = max(np.sqrt(area / max(glyphs, 1)), np.sqrt(area / n_vis), 3.0)
    uv = uv[vis]
    key = np.floor(uv / cell).astype(np.int64)
    frac = uv / cell - key - 0.5
    dist = np.einsum("ij,ij->i", frac, frac)
    cid = key[:, 0] * (1 << 31) + key[:, 1]
    order = np.lexsort((dist, cid))  # per cell, the face nearest the cell centre first
    first = np.ones(len(order), dtype=bool)
    first[1:] = cid[order][1:] != cid[order][:-1]
    return faces[order[first]], cell


def _draw_field(image, raster, V, F, dirs, normals, faces, cell, n, color=GLYPH_COLOR):
    """Draw the n directions of the crosses of ``faces`` as rays from the face centroids, each
    ``0.42 cell`` pixels long at the centroid's depth."""
    if len(faces) == 0:
        return image
    C = V[F[faces]].mean(1)
    _, z = raster.camera.project(C)
    h = 0.42 * cell * z / raster.camera.fx  # world length of 0.42 cell pixels at depth z
    d1 = dirs[faces]
    d2 = np.cross(normals[faces], d1)
    P0, P1 = [], []
    for k in range(n):
        a = 2 * np.pi * k / n
        dk = np.cos(a) * d1 + np.sin(a) * d2
        P0.append(C)
        P1.append(C + h[:, None] * dk)
    P0 = np.concatenate(P0)
    P1 = np.concatenate(P1)
    # Glyphs are drawn whole when their centre is visible: they are short, and a test per
    # arm would cut arms at the face's own depth slope.
    uv0, _ = raster.camera.project(P0)
    uv1, _ = raster.camera.project(P1)
    good = np.isfinite(uv0).all(1) & np.isfinite(uv1).all(1)
    _polylines(image, uv0[good], uv1[good], color, 1)
    return image


def _field_view(rc: Raycaster, cam: Camera, V, F, dirs, normals, defined, glyphs, n,
                singular_vertices, singular_indices, raster=None):
    raster = rc.render(cam) if raster is None else raster
    img = shade(raster)
    C = V[F].mean(1)
    cand = np.flatnonzero(defined & raster.visible_faces(len(F)))
    faces, cell = _glyph_sites(raster, C, cand, glyphs)
    _draw_field(img, raster, V, F, dirs, normals, faces, cell, n)
    if singular_vertices is not None and len(singular_vertices):
        sv = np.asarray(singular_vertices, dtype=np.int64)
        si = np.asarray(singular_indices, dtype=np.float64) if singular_indices is not None else np.ones(len(sv))
        cols = np.where((si > 0)[:, None], POSITIVE_COLOR, NEGATIVE_COLOR)
        radius = max(3, int(round(cam.width / 160)))
        draw_points(img, raster, V[sv], cols, radius)
    return img


def _unit_dirs(V, F, power, n):

    power = np.asarray(power, dtype=np.complex128)
    if power.shape != (len(F),):
        raise ValueError(f"power must have shape ({len(F)},), got {power.shape}")
    dirs = field_directions(V, F, power, n)
    defined = np.isfinite(power) & (np.abs(power) > 0) & np.isfinite(dirs).all(1)
    return dirs, face_normals(V, F), defined


def field_picture(V, F, power, n: int = 4, singular_vertices=None, singular_indices=None, views=3,
                  resolution: int = 768, glyphs: int = 2000, up=(0.0, 1.0, 0.0), cols: int | None = None):
    """Shaded views of a mesh with the cross field as short glyphs and its singularities.

    Parameters
    ----------
    V : (n, 3) float64, F : (m, 3) int64
    power : (m,) complex128
        Power field ``u**n`` in the bases of :func:`crosslift.core.geometry.tangent_basis`; faces with
        ``power == 0`` (inactive) get no glyph.
    n : int
        Symmetry: every glyph shows the ``n`` directions of its face.
    singular_vertices : (k,) int64, optional
    singular_indices : (k,) float64, optional
        Index of each singular vertex (turns): index > 0 is drawn as a red dot, < 0 blue.
    views : int or list of Camera
        See :func:`picture_cameras`.
    resolution : int
        Pixels of each view (square).
    glyphs : int
        About this many glyphs per view (fewer when the mesh has fewer visible faces); glyph
        sites are spread evenly in the image, one per cell.
    up : (3,) float
        The mesh's up axis.
    cols : int, optional
        Views per row (all in one row by default).

    Returns
    -------
    (H, W, 3) uint8
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    dirs, normals, defined = _unit_dirs(V, F, power, n)
    cams = picture_cameras(V, views, resolution, up)
    rc = Raycaster(V, F)
    imgs = per_camera(lambda cam: _field_view(rc, cam, V, F, dirs, normals, defined, glyphs, n, singular_vertices,
                                              singular_indices), cams)
    return view_grid(imgs, [c.name for c in cams], cols)


def view_field_picture(V, F, power, defined, raster: ViewRaster, n: int = 4, glyphs: int = 2000,
                       singular_vertices=None, singular_indices=None):
    """One view of a (per-view) field: glyphs on the faces ``defined`` (m,) bool, drawn over the
    shaded ``raster`` of that view (the camera the guidance image was made for).

    Returns
    -------
    (H, W, 3) uint8
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    dirs, normals, ok = _unit_dirs(V, F, power, n)
    defined = ok if defined is None else ok & np.asarray(defined, dtype=bool)
    return _field_view(None, raster.camera, V, F, dirs, normals, defined, glyphs, n,
                       singular_vertices, singular_indices, raster=raster)


def quad_picture(Vq, faces, views=3, face_values=None, cmap: str = "coolwarm", vmin: float = 0.8,
                 vmax: float = 1.0, resolution: int = 768, up=(0.0, 1.0, 0.0), cols: int | None = None,
                 label: str = "min corner SJ"):
    """Shaded views of a quad (polygon) mesh with its edges drawn.

    Parameters
    ----------
    Vq : (n, 3) float64
    faces : (m, 4) int64 or list of index sequences
    views : int or list of Camera
    face_values : (m,) float64, optional
        When given, faces are coloured by value through ``cmap`` clamped to ``[vmin, vmax]``
        (:func:`value_colors`) and a colour bar is added on the right: the paper's SJ heat map
        with the per-face minimum corner SJ (:func:`crosslift.evaluate.quality.face_scaled_jacobian`).
    resolution : int
    up : (3,) float
    cols : int, optional
    label : str
        Title of the colour bar.

    Returns
    -------
    (H, W, 3) uint8
    """
    return quad_pictures(Vq, faces, [face_values], views, cmap, vmin, vmax, resolution, up, cols, label)[0]


def quad_pictures(Vq, faces, face_values_list, views=3, cmap: str = "coolwarm", vmin: float = 0.8,
                  vmax: float = 1.0, resolution: int = 768, up=(0.0, 1.0, 0.0), cols: int | None = None,
                  label: str = "min corner SJ", scales: list | None = None):
    """:func:`quad_picture` for each entry of ``face_values_list`` (None: plain shading) from one
    ray cast of the views: ``quads.png``, ``quads_sj.png`` and ``quads_area.png`` show the same
    mesh from the same cameras. ``scales``, one ``(cmap, vmin, vmax, label)`` or None per entry,
    gives an entry its own colour scale (None: the common one)."""
    Vq = np.asarray(Vq, dtype=np.float64)
    c = polygon_corners(faces, len(Vq))
    T, poly = triangulate_polygons(c)
    common = (cmap, vmin, vmax, label)
    scales = [(s or common) for s in (scales or [None] * len(face_values_list))]
    colors = []
    for face_values, (cm_, lo, hi, _lab) in zip(face_values_list, scales):
        if face_values is None:
            colors.append(None)
            continue
        fv = np.asarray(face_values, dtype=np.float64)
        if fv.shape != (c.n_faces,):
            raise ValueError(f"face_values must have shape ({c.n_faces},), got {fv.shape}")
        colors.append(value_colors(fv, cm_, lo, hi)[poly])
    edges, _, _ = undirected_edges(c)
    cams = picture_cameras(Vq, views, resolution, up)
    rc = Raycaster(Vq, T)
    P0, P1 = Vq[edges[:, 0]], Vq[edges[:, 1]]

    def view(cam):
        # one ray cast, one lighting and one visibility test of the edges for every colouring
        raster = rc.render(cam)
        light = headlight(raster)
        segments = visible_segments(raster, P0, P1)
        out = []
        for face_colors in colors:
            img = shade(raster, face_colors=face_colors, light=light)
            _polylines(img, *segments, EDGE_COLOR, 1)
            out.append(img)
        return out

    per_view = per_camera(view, cams)
    imgs = [[v[i] for v in per_view] for i in range(len(colors))]
    grids = []
    for views_img, face_colors, (cm_, lo, hi, lab) in zip(imgs, colors, scales):
        grid = view_grid(views_img, [cm.name for cm in cams], cols)
        if face_colors is not None:
            grid = np.concatenate([grid, colorbar(grid.shape[0], cm_, lo, hi, lab)], axis=1)
        grids.append(grid)
    return grids


#: colour scale of the relative-area picture: log2 of a quad's area over the median, a quarter
#: (blue) to four times (red) the median
AREA_SCALE = ("coolwarm", -2.0, 2.0, "log2 area / median")


def relative_log_areas(Vq, faces) -> np.ndarray:
    """``log2(area / median area)`` of every face, (m,) float64: 0 for a quad of the median size,
    +1 for twice its area (the values of the relative-area picture, :data:`AREA_SCALE`)."""
    a = polygon_areas(Vq, faces)
    med = float(np.median(a)) if len(a) else 0.0
    return np.log2(np.maximum(a, 1e-300) / med) if med > 0 else np.zeros(len(a))


def checkerboard_picture(V, F, corner_uv, views=3, resolution: int = 768, up=(0.0, 1.0, 0.0),
                         colors=((235, 235, 235), (70, 95, 160)), cols: int | None = None):
    """Shaded views of a parameterization as a checkerboard texture.

    Per pixel, ``uv = sum_k bary_k corner_uv[f, k]`` (barycentric interpolation in the hit face
    ``f``) and the colour is ``colors[(floor(u) + floor(v)) mod 2]``: the integer cells of the
    parameterization (the quads of an integer-grid map) alternate.

    Parameters
    ----------
    V : (n, 3) float64, F : (m, 3) int64
    corner_uv : (m, 3, 2) float64
        Per-corner parameter values (seams allowed).

    Returns
    -------
    (H, W, 3) uint8
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    UV = np.asarray(corner_uv, dtype=np.float64)
    if UV.shape != (len(F), 3, 2):
        raise ValueError(f"corner_uv must have shape ({len(F)}, 3, 2), got {UV.shape}")
    pal = np.asarray(colors, dtype=np.uint8)
    cams = picture_cameras(V, views, resolution, up)
    rc = Raycaster(V, F)

    def view(cam):
        raster = rc.render(cam)
        hit = raster.mask
        pix = np.zeros(raster.face_id.shape + (3,), dtype=np.uint8)
        uv = np.einsum("kj,kjd->kd", raster.bary[hit], UV[raster.face_id[hit]])
        parity = (np.floor(uv[:, 0]).astype(np.int64) + np.floor(uv[:, 1]).astype(np.int64)) % 2
        pix[hit] = pal[parity]
        return shade(raster, pixel_colors=pix)

    return view_grid(per_camera(view, cams), [c.name for c in cams], cols)


def direction_overlay(guidance_image, mask, directions, n: int = 4, fade: float = 0.6) -> np.ndarray:
    """Kept per-pixel image directions in the paper's n-RoSy colours over a faded guidance image.

    Parameters
    ----------
    guidance_image : (H, W, 3) uint8
    mask : (H, W) bool
        Pixels whose direction was kept.
    directions : (H, W) complex
        Image-space directions ``du + i dv``; colour hue ``arg(d**n) / 2 pi`` (:func:`rosy_colors`).
    fade : float
        How far the grey background is faded towards white (0: plain grey, 1: white).

    Returns
    -------
    (H, W, 3) uint8
    """
    img = np.asarray(guidance_image)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] < 3:
        raise ValueError(f"guidance_image must be (H, W, 3), got {img.shape}")
    mask = np.asarray(mask, dtype=bool)
    d = np.asarray(directions)
    if mask.shape != img.shape[:2] or d.shape != img.shape[:2]:
        raise ValueError(f"mask {mask.shape} and directions {d.shape} must match the image {img.shape[:2]}")
    lum = img[..., :3].astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    grey = fade * 255.0 + (1.0 - fade) * lum
    out = np.repeat(np.clip(np.rint(grey), 0, 255).astype(np.uint8)[..., None], 3, axis=2)
    out[mask] = rosy_colors(d[mask], n)
    return out


NO_GUIDANCE_COLOR = (230, 0, 230)  # faces no view guides: magenta, apart from the colour map


def coverage_picture(V, F, weights, weak: float = 0.25, views=4, resolution: int = 640, up=(0.0, 1.0, 0.0),
                     cols: int | None = 2):
    """Where the guidance reaches: faces coloured by their best view weight ``w_view``.

    Parameters
    ----------
    V : (n, 3) float64, F : (m, 3) int64
    weights : (m,) float64
        Best ``w_view = (l . N)^2`` per face over the views that guide it (0: none).
    weak : float
        Shown on the colour bar's label (faces below it are weakly guided).
    views, resolution, up, cols
        As in :func:`field_picture`; views look from above and (with ``views=4``) all around.

    Returns
    -------
    (H, W, 3) uint8
        coolwarm from blue (w = 0) to red (w = 1); faces with no guidance at all in magenta.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (len(F),):
        raise ValueError(f"weights must have shape ({len(F)},), got {w.shape}")
    colors = value_colors(w, "coolwarm", 0.0, 1.0)
    colors[w <= 0] = NO_GUIDANCE_COLOR
    cams = picture_cameras(V, views, resolution, up)
    rc = Raycaster(V, F)
    imgs = [shade(rc.render(cam), face_colors=colors) for cam in cams]
    grid = view_grid(imgs, [c.name for c in cams], cols)
    bar = colorbar(grid.shape[0], "coolwarm", 0.0, 1.0, "best w_view")
    return np.concatenate([grid, bar], axis=1)


def textured_quad_picture(Vq, Q, corner_uv, texture, views=3, resolution: int = 768, up=(0.0, 1.0, 0.0),
                          cols: int | None = None):
    """Shaded views of a quad mesh with its texture (looked up through the UVs of the quad
    corners, :func:`crosslift.views.render.textured_image`) and its edges: what the quads carried
    over from a textured input.

    Parameters
    ----------
    Vq : (k, 3) float64
    Q : (q, 4) int64
    corner_uv : (q, 4, 2) float64
    texture : (h, w, 3) uint8

    Returns
    -------
    (H, W, 3) uint8
    """
    Vq = np.asarray(Vq, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.int64).reshape(-1, 4)
    cuv = np.asarray(corner_uv, dtype=np.float64)
    if cuv.shape != (len(Q), 4, 2):
        raise ValueError(f"corner_uv must have shape ({len(Q)}, 4, 2), got {cuv.shape}")
    # the two triangles of every quad, with their corners' UVs
    T = np.concatenate([Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]])
    Tuv = np.concatenate([cuv[:, [0, 1, 2]], cuv[:, [0, 2, 3]]])
    edges, _, _ = undirected_edges(polygon_corners(Q, len(Vq)))
    cams = picture_cameras(Vq, views, resolution, up)
    rc = Raycaster(Vq, T)
    imgs = []
    for cam in cams:
        raster = rc.render(cam)
        img = shade(raster, pixel_colors=textured_image(raster, Tuv, texture), ambient=0.6)
        draw_segments(img, raster, Vq[edges[:, 0]], Vq[edges[:, 1]], EDGE_COLOR)
        imgs.append(img)
    return view_grid(imgs, [c.name for c in cams], cols)
