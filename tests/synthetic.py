"""Synthetic guidance for tests: dark grid lines drawn from known surface coordinates, so the
expected cross field is known analytically."""

from __future__ import annotations

import numpy as np

from crosslift.pipeline import RenderStage
from crosslift.priors.base import Guidance, Prior
from crosslift.views.raycast import Raycaster
from crosslift.views.render import ViewInputs


def grid_image(mask, u, v, period, width=0.06, angle=0.0):
    """(H, W, 3) uint8: light grey surface, white background, dark lines where the surface
    coordinates (u, v) (rotated by ``angle``) are near multiples of ``period``."""
    import cv2

    c, s = np.cos(angle), np.sin(angle)
    uu, vv = c * u - s * v, s * u + c * v
    du = np.abs(((uu / period) + 0.5) % 1 - 0.5)
    dv = np.abs(((vv / period) + 0.5) % 1 - 0.5)
    line = np.minimum(du, dv)
    img = np.where(mask, 200.0, 255.0)
    img = np.where(mask & (line < width / 2), 30.0, img)
    img = cv2.GaussianBlur(img, (3, 3), 0)
    return np.repeat(img[..., None].clip(0, 255).astype(np.uint8), 3, axis=2)


def render_views_simple(V, F, cams):
    """ViewInputs from the ray caster alone (no conditioning images needed by these tests)."""
    rc = Raycaster(V, F)
    out = []
    for cam in cams:
        r = rc.render(cam)
        blank = np.zeros(r.face_id.shape + (3,), np.uint8)
        out.append(ViewInputs(cam.name, cam, r, np.zeros(r.face_id.shape, np.uint8), blank, blank))
    return RenderStage(list(cams), out)


class CoordinateGridPrior(Prior):
    """Guidance drawn from a function ``coords(position) -> (u, v)`` of world positions;
    ``angles`` optionally rotates the grid of some views (inconsistent views)."""

    name = "coordinate-grid"

    def __init__(self, coords, period, angles=None, blank=False, periods=None):
        self.coords, self.period, self.angles, self.blank = coords, period, angles or {}, blank
        self.periods = periods or {}

    def guidance(self, views, out_dir=None):
        imgs = []
        for v in views:
            r = v.raster
            if self.blank:
                imgs.append(np.full(r.face_id.shape + (3,), 255, np.uint8))
                continue
            u, w = self.coords(r.position)
            imgs.append(grid_image(r.mask, u, w, self.periods.get(v.name, self.period),
                                   angle=self.angles.get(v.name, 0.0)))
        return Guidance(imgs, list(range(len(views))), {"prior": self.name})


def cylinder_coords(radius=1.0, axis=2):
    """(arc length around the axis, height) on a cylinder around the z axis; caps get (x, y)."""

    def coords(P):
        th = np.arctan2(P[..., 1], P[..., 0])
        cap = np.abs(P[..., 2]) > np.abs(P[..., 2]).max() - 1e-6
        return np.where(cap, P[..., 0], th * radius), np.where(cap, P[..., 1], P[..., 2])

    return coords


def cube_sphere_quads(n=8, radius=1.0):
    """Quad mesh of a sphere: each cube face an n x n grid, projected radially. Returns (V, Q)."""
    faces = []
    verts = []
    t = np.linspace(-1, 1, n + 1)
    a, b = np.meshgrid(t, t, indexing="ij")
    for axis in range(3):
        for sign in (-1.0, 1.0):
            P = np.zeros((n + 1, n + 1, 3))
            P[..., axis] = sign
            P[..., (axis + 1) % 3] = a
            P[..., (axis + 2) % 3] = b
            base = sum(len(v) for v in verts)
            verts.append(P.reshape(-1, 3))
            idx = base + np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
            q = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
            if sign < 0:
                q = q[:, ::-1]
            faces.append(q)
    V = np.concatenate(verts)
    Q = np.concatenate(faces)
    # merge the shared cube edges
    key = np.round(V * 1e6).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    V = V[first]
    Q = inv.ravel()[Q]
    V = radius * V / np.linalg.norm(V, axis=1, keepdims=True)
    # orient outward
    c = V[Q].mean(1)
    nrm = np.cross(V[Q[:, 1]] - V[Q[:, 0]], V[Q[:, 2]] - V[Q[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, c) < 0
    Q[flip] = Q[flip][:, ::-1]
    return V, Q


def open_cylinder(sections=48, rings=12, radius=1.0, height=3.0):
    """Open cylinder around the z axis (two boundary loops), as (V, F) arrays."""
    t = 2 * np.pi * np.arange(sections) / sections
    z = np.linspace(0, height, rings + 1)
    V = np.stack([np.tile(radius * np.cos(t), rings + 1), np.tile(radius * np.sin(t), rings + 1),
                  np.repeat(z, sections)], 1)
    i, j = np.meshgrid(np.arange(sections), np.arange(rings), indexing="ij")
    i, j = i.ravel(), j.ravel()
    a, b = j * sections + i, j * sections + (i + 1) % sections
    c, d = b + sections, a + sections
    return V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def mirror_shape(sub=3, symmetric=True, shift=0.0):
    """A sphere with smooth bumps, mirror-symmetric in x (two mirrored bumps off the other planes)
    or, with ``symmetric=False``, with three unequal bumps and no mirror plane; its icosphere is
    turned by a generic rotation first, so the triangulation is not symmetric about any plane.
    Returns (V, F), moved by ``shift`` along x."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=sub)
    V = np.asarray(s.vertices, float)
    F = np.asarray(s.faces, np.int64)
    a, b = 0.7, 0.4
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    V = V @ (Rx @ Rz).T
    if symmetric:
        bumps = [((0.5, 0.6, 0.62), 0.3), ((-0.5, 0.6, 0.62), 0.3)]
    else:
        bumps = [((0.5, 0.6, 0.62), 0.35), ((-0.7, -0.2, 0.68), 0.2), ((0.1, -0.8, -0.59), 0.12)]
    r = np.ones(len(V))
    for c, amp in bumps:
        c = np.asarray(c) / np.linalg.norm(c)
        r += amp * np.exp(-np.sum((V - c) ** 2, axis=1) / 0.15)
    V = V * r[:, None] * np.array([1.0, 1.3, 0.8])
    return V + np.array([shift, 0.0, 0.0]), F
