"""The ``wireframe`` prior: guidance images drawn from a reference quad (or polygon) mesh.

Without any generative model this draws what CrossLift Sec. 3.1 asks a model to draw: the
object from the exact camera of each view, light grey on a white background, with the edges of
a quad mesh of the same surface as dark anti-aliased lines of constant screen-space width. It
serves two purposes: a deterministic stand-in for the generative priors (tests, demos, the
alignment benchmarks against an artist layout), and a controlled way to study robustness
(Sec. 4.6) through seeded degradations.

How a view is drawn
-------------------
1. Every reference edge is sampled in 3D at about ``sample_px`` pixel spacing on screen; each
   sample is projected with the view's camera (so lines are perspective-correct).
2. Occlusion: a sample is visible when its camera depth matches the ray-cast depth of the
   *input* mesh near its pixel: ``z`` lies within ``[min - tol, max + tol]`` of the input depths
   in the 3 x 3 pixel neighbourhood, with ``tol = depth_tolerance`` times the reference's
   bounding-box diagonal. The reference surface is close to, not identical with, the input, so
   an exact test would fail; the neighbourhood keeps silhouettes and grazing surfaces.
3. Consecutive visible samples of an edge are joined by line segments drawn at ``supersample``
   times the resolution with width ``line_width * supersample`` and area-averaged down: lines
   are anti-aliased and of constant (fractional) pixel width.
4. The line coverage ``a`` is composited over the light grey surface / white background with
   line colour ``base * (1 - contrast)``.

Degradations (all seeded by ``seed``, view ``i`` uses ``seed + i`` where per view)
------------------------------------------------------------------------------
``dropout``: fraction of reference edges removed (the same edges in every view); ``jitter``:
Gaussian perturbation (standard deviation in pixels) of every reference vertex's projection,
drawn per view, so lines wobble but stay connected; ``line_width``, ``contrast``; ``blur``
(Gaussian sigma in pixels); ``jpeg_quality`` (re-encode as JPEG); ``inconsistent_views`` (names
or a count): those views get an image that disagrees with the others, either the view's own
wireframe rotated in the image plane by a random 25..65 degrees about the object's centre
(``inconsistent_mode="rotate"``, i.e. the reference rotated about the view axis; never near a
multiple of 90 degrees, which a cross field could not tell apart; enlarged where needed to cover
the silhouette) or a random straight grid
(``"grid"``), both clipped to the object's silhouette.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from crosslift.errors import InputError
from crosslift.io.polymesh import read_polygon_mesh
from crosslift.priors.base import Guidance, Prior, register_prior
from crosslift.priors.cache import save_guidance
from crosslift.views.render import ViewInputs

__all__ = ["WireframePrior", "polygon_edges", "draw_wireframe", "visible_samples", "load_reference"]

_MODES = ("rotate", "grid")


# -------------------------------------------------------------------------- reference mesh


def load_reference(reference):
    """The reference polygon mesh as ``(V (n, 3) float64, faces)``.

    Parameters
    ----------
    reference : path, ``(V, faces)`` or an object with ``V`` and ``faces`` (or ``F``)
        ``faces`` is an (m, k) int array or a list of index sequences (polygons of any size);
        files are read keeping their polygons (OBJ, OFF; other formats are triangulated).

    Raises
    ------
    InputError
        Missing/unreadable files or malformed arrays.
    """
    if isinstance(reference, (str, os.PathLike)):

        V, faces = read_polygon_mesh(reference)
    elif isinstance(reference, tuple) and len(reference) == 2:
        V, faces = reference
    elif hasattr(reference, "V"):
        V = reference.V
        faces = getattr(reference, "faces", None)
        if faces is None:
            faces = reference.F
    else:
        raise InputError("the wireframe reference must be a mesh file, a (V, faces) pair or a mesh object; "
                         f"got {type(reference).__name__}")
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0 or not np.all(np.isfinite(V)):
        raise InputError(f"the wireframe reference needs finite vertices of shape (n, 3), got {V.shape}")
    if isinstance(faces, np.ndarray) and faces.ndim == 2:
        faces = faces.astype(np.int64)
    else:
        faces = [np.asarray(f, dtype=np.int64).reshape(-1) for f in faces]
    if len(faces) == 0:
        raise InputError("the wireframe reference mesh has no faces; give a quad mesh of the same surface")
    return V, faces


def polygon_edges(faces, n_vertices: int | None = None) -> np.ndarray:
    """Unique undirected edges of polygons.

    Parameters
    ----------
    faces : (m, k) int array or list of (k_i,) int arrays
    n_vertices : int, optional
        Checked against the indices.

    Returns
    -------
    (e, 2) int64
        Sorted pairs ``a < b``, in lexicographic order.
    """
    if isinstance(faces, np.ndarray) and faces.ndim == 2:
        groups = [faces]
    else:
        by_len: dict[int, list] = {}
        for f in faces:
            by_len.setdefault(len(f), []).append(f)
        groups = [np.array(g, dtype=np.int64) for g in by_len.values()]
    pairs = []
    for g in groups:
        if g.shape[1] < 2:
            continue
        pairs.append(np.stack([g, np.roll(g, -1, axis=1)], axis=2).reshape(-1, 2))
    if not pairs:
        return np.zeros((0, 2), dtype=np.int64)
    e = np.sort(np.concatenate(pairs), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    e = np.unique(e, axis=0)
    if n_vertices is not None and len(e) and (e.min() < 0 or e.max() >= n_vertices):
        raise InputError(f"the wireframe reference has a face index outside its {n_vertices} vertices")
    return e


# ------------------------------------------------------------------------------- drawing


def visible_samples(raster, V, E, tol: float, sample_px: float = 0.5, neighbourhood: int = 1):
    """Sample reference edges on screen and test their visibility against the input raster.

    Parameters
    ----------
    raster : ViewRaster of the input mesh
    V : (n, 3) float64, E : (e, 2) int64
        Reference vertices and edges.
    tol : float
        Depth tolerance (world units).
    sample_px : float
        Approximate screen spacing of the samples.
    neighbourhood : int
        Radius in pixels of the depth neighbourhood of the test.

    Returns
    -------
    edge : (s,) int64
        Edge of each sample, samples of one edge consecutive from ``E[:, 0]`` to ``E[:, 1]``.
    t : (s,) float64
        Parameter along the edge.
    uv : (s, 2) float64
        Projected pixel coordinates.
    visible : (s,) bool
    """

    cam = raster.camera
    H, W = raster.depth.shape
    if len(E) == 0:
        z0 = np.zeros(0)
        return np.zeros(0, np.int64), z0, np.zeros((0, 2)), np.zeros(0, bool)
    uva, za = cam.project(V[E[:, 0]])
    uvb, zb = cam.project(V[E[:, 1]])
    front = (za > 0) & (zb > 0)
    L = np.where(front, np.linalg.norm(uvb - uva, axis=1), 0.0)
    # cap per-edge samples: an edge can never need more than the image diagonal allows
    L = np.minimum(np.nan_to_num(L, nan=0.0), 4.0 * (H + W))
    n = np.where(front, np.ceil(L / sample_px).astype(np.int64) + 1, 0)
    edge = np.repeat(np.arange(len(E)), n)
    first = np.cumsum(n) - n
    k = np.arange(len(edge)) - np.repeat(first, n)
    t = k / np.maximum(n[edge] - 1, 1)
    P = (1 - t)[:, None] * V[E[edge, 0]] + t[:, None] * V[E[edge, 1]]
    uv, z = cam.project(P)
    j = np.rint(uv[:, 0])
    i = np.rint(uv[:, 1])
    inside = (z > 0) & (i >= 0) & (i < H) & (j >= 0) & (j < W)
    mask = raster.mask
    d = raster.depth.astype(np.float32)
    kern = np.ones((2 * neighbourhood + 1,) * 2, np.uint8)
    dmin = cv2.erode(np.where(mask, d, np.inf).astype(np.float32), kern, borderType=cv2.BORDER_CONSTANT,
                     borderValue=np.inf)
    dmax = cv2.dilate(np.where(mask, d, -np.inf).astype(np.float32), kern, borderType=cv2.BORDER_CONSTANT,
                      borderValue=-np.inf)
    ii = np.where(inside, i, 0).astype(np.int64)
    jj = np.where(inside, j, 0).astype(np.int64)
    # float32 depths: widen the tolerance by their rounding error
    tz = tol + 1e-6 * np.abs(z)
    visible = inside & (z >= dmin[ii, jj] - tz) & (z <= dmax[ii, jj] + tz)
    return edge, t, uv, visible


def _segments(edge, uv, visible):
    """(k, 2, 2) endpoints of the segments between consecutive visible samples of one edge."""
    same = edge[1:] == edge[:-1]
    ok = same & visible[1:] & visible[:-1]
    a = np.flatnonzero(ok)
    return np.stack([uv[a], uv[a + 1]], axis=1)


def _draw_coverage(segs, shape, width: float, ss: int) -> np.ndarray:
    """Line coverage in [0, 1] (H, W) float32 of segments drawn at ``ss`` x resolution."""

    H, W = shape
    hi = np.zeros((H * ss, W * ss), np.uint8)
    if len(segs):
        shift = 4
        # low-res pixel centre u maps to high-res centre (u + 0.5) ss - 0.5
        p = np.rint(((segs + 0.5) * ss - 0.5) * (1 << shift)).astype(np.int64)
        # keep far-off coordinates in cv2's int range (they are clipped by the drawing anyway)
        lim = (1 << 30) // (1 << shift)
        p = np.clip(p, -lim, lim).astype(np.int32)
        thick = max(1, int(round(width * ss)))
        cv2.polylines(hi, list(p.reshape(-1, 2, 1, 2)), False, 255, thickness=thick, lineType=cv2.LINE_8,
                      shift=shift)
    if ss == 1:
        return hi.astype(np.float32) / 255.0
    return cv2.resize(hi, (W, H), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0


def _grid_coverage(shape, width, ss, rng):
    """A random straight grid (spacing 1/15 .. 1/6 of the image, random angle) in [0, 1]."""
    H, W = shape
    spacing = rng.uniform(min(H, W) / 15.0, min(H, W) / 6.0)
    ang = rng.uniform(0, np.pi / 2)
    c = np.array([(W - 1) / 2.0, (H - 1) / 2.0])
    r = np.hypot(H, W)
    ks = np.arange(-np.ceil(r / spacing), np.ceil(r / spacing) + 1) * spacing + rng.uniform(0, spacing)
    segs = []
    for a in (ang, ang + np.pi / 2):
        d = np.array([np.cos(a), np.sin(a)])
        nrm = np.array([-d[1], d[0]])
        mid = c + ks[:, None] * nrm
        segs.append(np.stack([mid - r * d, mid + r * d], axis=1))
    return _draw_coverage(np.concatenate(segs), shape, width, ss)


def _rotation(mask, rng):
    """A random image-plane rotation about the silhouette's centroid by +-25..65 degrees.

    The rotated silhouette does not cover the original one, so the rotation also enlarges by
    the smallest of 1, 1.2, 1.4, 1.7, 2 that brings 85% of the silhouette under the rotated
    silhouette (otherwise parts of the view would have no lines at all).

    Returns
    -------
    M : (2, 3) float64
        Affine map of pixel coordinates ``(u, v)``.
    angle : float, degrees
    scale : float
    """

    H, W = mask.shape
    ii, jj = np.nonzero(mask)
    centre = (float(jj.mean()), float(ii.mean())) if len(ii) else ((W - 1) / 2.0, (H - 1) / 2.0)
    ang = float(rng.uniform(25.0, 65.0) * rng.choice([-1.0, 1.0]))
    m8 = mask.astype(np.uint8)
    n = max(int(m8.sum()), 1)
    for scale in (1.0, 1.2, 1.4, 1.7, 2.0):
        M = cv2.getRotationMatrix2D(centre, ang, scale)
        covered = cv2.warpAffine(m8, M, (W, H), flags=cv2.INTER_NEAREST, borderValue=0)
        if int((covered & m8).sum()) >= 0.85 * n:
            break
    return M, ang, scale


def draw_wireframe(raster, V, E, line_width: float, contrast: float = 1.0, surface: float = 0.85,
                   tol: float = 0.0, jitter_px: np.ndarray | None = None, supersample: int = 4,
                   sample_px: float = 0.5, coverage: np.ndarray | None = None):
    """Draw one view: reference edges as dark lines over the light grey input mesh.

    Parameters
    ----------
    raster : ViewRaster of the input mesh
    V : (n, 3) float64, E : (e, 2) int64
        Reference vertices and the edges to draw.
    line_width : float
        Line width in pixels.
    contrast : float in [0, 1]
        1 draws black lines; 0 invisible ones.
    surface : float
        Grey level of the mesh surface (fraction of white).
    tol : float
        Depth tolerance of the occlusion test (world units).
    jitter_px : (n, 2) float, optional
        Screen offset of every reference vertex, interpolated along its edges.
    supersample : int
    sample_px : float
    coverage : (H, W) float, optional
        Draw this line coverage instead of the reference's (inconsistent views).

    Returns
    -------
    image : (H, W, 3) uint8
    coverage : (H, W) float32
        Line coverage in [0, 1] before compositing.
    """
    H, W = raster.depth.shape
    if coverage is None:
        edge, t, uv, vis = visible_samples(raster, V, E, tol, sample_px)
        if jitter_px is not None and len(edge):
            uv = uv + (1 - t)[:, None] * jitter_px[E[edge, 0]] + t[:, None] * jitter_px[E[edge, 1]]
        coverage = _draw_coverage(_segments(edge, uv, vis), (H, W), line_width, supersample)
    base = np.where(raster.mask, surface, 1.0).astype(np.float32)
    a = np.clip(coverage, 0.0, 1.0)
    img = base * (1.0 - a) + base * (1.0 - contrast) * a
    out = np.clip(np.rint(255.0 * img), 0, 255).astype(np.uint8)
    return np.repeat(out[..., None], 3, axis=2), coverage


# --------------------------------------------------------------------------------- prior


def _pick_views(spec, names, rng) -> list[str]:
    if spec is None or spec is False:
        return []
    if isinstance(spec, str):
        s = spec.strip()
        if not s:
            return []
        spec = int(s) if s.isdigit() else [t.strip() for t in s.split(",") if t.strip()]
    if isinstance(spec, (int, np.integer)):
        k = int(spec)
        if k < 0:
            raise InputError(f"inconsistent_views must be >= 0, got {k}")
        if k > len(names):
            raise InputError(f"inconsistent_views={k} but there are only {len(names)} views")
        return [names[i] for i in sorted(rng.choice(len(names), size=k, replace=False))]
    chosen = [str(s) for s in spec]
    bad = [s for s in chosen if s not in names]
    if bad:
        raise InputError(f"inconsistent_views names unknown view(s) {', '.join(bad)}; the views are "
                         f"{', '.join(names)}")
    return [n for n in names if n in chosen]


@register_prior("wireframe")
class WireframePrior(Prior):
    """Guidance images of a reference quad mesh's wireframe (see the module docstring).

    Parameters
    ----------
    reference : path, ``(V, faces)`` or mesh object
        Polygon mesh of (nearly) the same surface as the input mesh, in the same coordinates.
    line_width : float, optional
        Pixels; default ``max(1.5, 2.5 * W / 1024)`` for a view of width ``W``.
    contrast : float in (0, 1]
    dropout : float in [0, 1)
        Fraction of reference edges removed.
    jitter : float >= 0
        Standard deviation of the per-vertex screen perturbation, pixels.
    blur : float >= 0
        Gaussian blur sigma, pixels.
    jpeg_quality : int in 1..100, optional
        Re-encode every image as JPEG of this quality.
    inconsistent_views : int, str or list of str, optional
        Count (chosen at random with ``seed``) or names of views that get an inconsistent image.
    inconsistent_mode : {"rotate", "grid"}
    surface : float
        Grey level of the surface (fraction of white, default 0.85).
    depth_tolerance : float
        Occlusion tolerance as a fraction of the reference's bounding-box diagonal.
    seed : int
    supersample : int
        Drawing resolution factor for anti-aliasing.
    """

    cheap_redraw = True  # drawn from the mesh: a redraw is a render

    MIN_VISIBLE = 0.05

    def __init__(self, reference, line_width: float | None = None, contrast: float = 1.0, dropout: float = 0.0,
                 jitter: float = 0.0, blur: float = 0.0, jpeg_quality: int | None = None,
                 inconsistent_views=None, inconsistent_mode: str = "rotate", surface: float = 0.85,
                 depth_tolerance: float = 0.01, seed: int = 0, supersample: int = 4):
        checks = [
            (line_width is None or line_width > 0, f"line_width must be > 0 pixels, got {line_width}"),
            (0 < contrast <= 1, f"contrast must be in (0, 1], got {contrast}"),
            (0 <= dropout < 1, f"dropout must be in [0, 1) (a fraction of the edges), got {dropout}"),
            (jitter >= 0, f"jitter must be >= 0 pixels, got {jitter}"),
            (blur >= 0, f"blur must be >= 0 pixels, got {blur}"),
            (jpeg_quality is None or 1 <= int(jpeg_quality) <= 100, f"jpeg_quality must be 1..100, got {jpeg_quality}"),
            (inconsistent_mode in _MODES,
             f"inconsistent_mode must be one of {', '.join(_MODES)}, got {inconsistent_mode!r}"),
            (0 < surface <= 1, f"surface grey must be in (0, 1], got {surface}"),
            (depth_tolerance >= 0, f"depth_tolerance must be >= 0, got {depth_tolerance}"),
            (1 <= int(supersample) <= 8, f"supersample must be 1..8, got {supersample}"),
        ]
        for ok, msg in checks:
            if not ok:
                raise InputError(f"wireframe prior: {msg}")
        self.reference_source = os.fspath(reference) if isinstance(reference, (str, os.PathLike)) else "<mesh>"
        self.V, faces = load_reference(reference)
        self.E_all = polygon_edges(faces, len(self.V))
        if len(self.E_all) == 0:
            raise InputError("the wireframe reference mesh has no edges; give a quad mesh of the same surface")
        self.n_faces = len(faces)
        self.line_width = line_width
        self.contrast = float(contrast)
        self.dropout = float(dropout)
        self.jitter = float(jitter)
        self.blur = float(blur)
        self.jpeg_quality = None if jpeg_quality is None else int(jpeg_quality)
        self.inconsistent_views = inconsistent_views
        self.inconsistent_mode = inconsistent_mode
        self.surface = float(surface)
        self.depth_tolerance = float(depth_tolerance)
        self.seed = int(seed)
        self.supersample = int(supersample)
        rng = np.random.default_rng([self.seed, 1])
        keep = rng.random(len(self.E_all)) >= self.dropout
        self.E = self.E_all[keep]
        self.diagonal = float(np.linalg.norm(self.V.max(0) - self.V.min(0)))

    def parameters(self) -> dict:
        return dict(reference=self.reference_source, line_width=self.line_width, contrast=self.contrast,
                    dropout=self.dropout, jitter=self.jitter, blur=self.blur, jpeg_quality=self.jpeg_quality,
                    inconsistent_views=self.inconsistent_views if not isinstance(self.inconsistent_views, tuple)
                    else list(self.inconsistent_views), inconsistent_mode=self.inconsistent_mode,
                    surface=self.surface, depth_tolerance=self.depth_tolerance, seed=self.seed,
                    supersample=self.supersample)

    def draw(self, view: ViewInputs, index: int = 0, inconsistent: bool = False):
        """Guidance image of one view (``index`` seeds its per-view randomness).

        Returns
        -------
        image : (H, W, 3) uint8
        info : dict
            What was done to this view (rotation angle of an inconsistent view, ...).
        """

        r = view.raster
        H, W = r.depth.shape
        rng = np.random.default_rng([self.seed, 2, index])
        width = self.line_width if self.line_width is not None else max(1.5, 2.5 * W / 1024.0)
        jit = rng.normal(0.0, self.jitter, size=(len(self.V), 2)) if self.jitter > 0 else None
        info: dict = {}
        tol = self.depth_tolerance * self.diagonal
        edge, t, uv, vis = visible_samples(r, self.V, self.E, tol)
        # how well the reference lies on the input: visible share of the samples over the mesh
        ij = np.rint(uv).astype(np.int64) if len(uv) else np.zeros((0, 2), np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < W) & (ij[:, 1] >= 0) & (ij[:, 1] < H)
        on_mesh = np.zeros(len(uv), bool)
        on_mesh[inside] = r.mask[ij[inside, 1], ij[inside, 0]]
        info["samples_on_mesh"] = int(on_mesh.sum())
        info["samples_visible"] = int(vis.sum())
        if jit is not None and len(edge):
            uv = uv + (1 - t)[:, None] * jit[self.E[edge, 0]] + t[:, None] * jit[self.E[edge, 1]]
        segs = _segments(edge, uv, vis)
        if inconsistent and self.inconsistent_mode == "rotate":
            # rotate the line geometry (not the drawn image), so line width stays the same
            M, info["rotation_deg"], info["scale"] = _rotation(r.mask, rng)
            segs = segs @ M[:, :2].T + M[:, 2]
        if inconsistent and self.inconsistent_mode == "grid":
            coverage = _grid_coverage((H, W), width, self.supersample, rng)
            info["grid"] = True
        else:
            coverage = _draw_coverage(segs, (H, W), width, self.supersample)
        if inconsistent:
            coverage = coverage * r.mask
        img, _ = draw_wireframe(r, self.V, self.E, width, self.contrast, self.surface, coverage=coverage)
        if self.blur > 0:
            img = cv2.GaussianBlur(img, (0, 0), self.blur)
        if self.jpeg_quality is not None:
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        return np.ascontiguousarray(img), info

    def guidance(self, views: list[ViewInputs], out_dir: str | None = None) -> Guidance:
        """One wireframe image per view; saved under ``out_dir/guidance`` when given."""
        names = [v.name for v in views]
        rng = np.random.default_rng([self.seed, 3])
        bad = _pick_views(self.inconsistent_views, names, rng)
        images, per_view = [], []
        for i, v in enumerate(views):
            img, info = self.draw(v, i, v.name in bad)
            images.append(img)
            per_view.append(dict(name=v.name, **info))
        on = sum(p["samples_on_mesh"] for p in per_view)
        seen = sum(p["samples_visible"] for p in per_view)
        # a reference on the input surface shows about half its samples (the near side); one in
        # other coordinates, or of another object, almost none
        if on > 0 and seen < self.MIN_VISIBLE * on:
            raise InputError(f"the wireframe reference {self.reference_source} does not lie on the input surface "
                             f"(only {100.0 * seen / on:.1f}% of its edge samples over the mesh match its depth); "
                             "give a quad mesh of the same surface in the same coordinates, or raise "
                             "depth_tolerance")
        if on == 0:
            raise InputError(f"the wireframe reference {self.reference_source} is outside every view; give a quad "
                             "mesh of the same surface in the same coordinates")
        record = dict(prior="wireframe", parameters=self.parameters(), n_reference_faces=self.n_faces,
                      n_edges=int(len(self.E_all)), n_edges_drawn=int(len(self.E)), inconsistent=bad,
                      views=per_view)
        g = Guidance(images=images, view=list(range(len(views))), record=record)
        if out_dir is not None:

            save_guidance(out_dir, g, views)
        return g
