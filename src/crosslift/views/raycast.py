"""Per-pixel ray casting of a mesh through Embree (embreex): face id, barycentrics, position,
depth and normal for every pixel of a camera. One Embree scene per mesh serves all views.

This is CrossLift's "rasterizer" (Sec. 3.1 renders depth maps, Sec. 3.3 back-projects image
gradients through the same per-pixel face ids and barycentrics). Rays go through pixel centres
in the convention of :mod:`crosslift.views.cameras` (pixel ``(i, j)`` has its centre at ``u = j,
v = i``), so ``raster.face_id[i, j]`` is the face seen at the projection ``(u, v) = (j, i)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from crosslift.core.geometry import face_normals
from crosslift.views.cameras import Camera


@dataclass
class ViewRaster:
    """What one camera sees, per pixel (H, W).

    Attributes
    ----------
    camera : crosslift.views.cameras.Camera
    face_id : (H, W) int64, -1 for background
    bary : (H, W, 3) float64, barycentric coordinates of the hit in its face (weights of the
        face's vertices ``F[f, 0..2]``; 0 on background)
    position : (H, W, 3) float64, world position (0 on background)
    depth : (H, W) float64, camera-space z (0 on background)
    normal : (H, W, 3) float64, unit world face normal (0 on background)
    """

    camera: Camera
    face_id: np.ndarray
    bary: np.ndarray
    position: np.ndarray
    depth: np.ndarray
    normal: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """(H, W) bool: pixels that see the mesh."""
        return self.face_id >= 0

    def visible_faces(self, n_faces: int) -> np.ndarray:
        """(m,) bool: faces hit by at least one pixel."""
        vis = np.zeros(n_faces, dtype=bool)
        vis[self.face_id[self.face_id >= 0]] = True
        return vis


class Raycaster:
    """An Embree scene of one mesh; :meth:`render` casts one ray per pixel of a camera.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64

    Notes
    -----
    Embree works in float32, so the scene is built around the bounding-box centre (a mesh far
    from the origin keeps its precision); hit positions and depths are then recomputed in
    float64 from the barycentrics, so they lie exactly on the face plane.
    """

    #: Embree scenes made in this process (a forked child must not use its parent's Embree:
    #: crosslift.pipeline writes field files in a child only before the first)
    scenes_built = 0

    def __init__(self, V, F):
        Raycaster.scenes_built += 1
        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        if self.V.ndim != 2 or self.V.shape[1] != 3 or self.F.ndim != 2 or self.F.shape[1] != 3:
            raise ValueError(f"Raycaster needs V (n, 3) and F (m, 3), got {self.V.shape} and {self.F.shape}")
        self.normals = face_normals(self.V, self.F)
        # corner positions per face, so a hit's position is one gather (much faster than V[F[f]])
        self._corners = np.ascontiguousarray(self.V[self.F])
        self._scene = rtcore_scene.EmbreeScene()
        self._offset = 0.5 * (self.V.min(0) + self.V.max(0))
        tris = (self.V - self._offset)[self.F].astype(np.float32)
        TriangleMesh(self._scene, tris)

    def intersect(self, origins: np.ndarray, directions: np.ndarray):
        """First hits of rays.

        Parameters
        ----------
        origins : (3,) or (k, 3) float
        directions : (k, 3) float, need not be unit

        Returns
        -------
        face_id : (k,) int64, -1 for a miss
        t : (k,) float64, ray parameter of the hit (distance in units of ``|direction|``)
        bary : (k, 3) float64, barycentrics of the hit (0 for a miss)
        """
        d = np.ascontiguousarray(directions, dtype=np.float32)
        o = np.ascontiguousarray(np.broadcast_to(np.asarray(origins) - self._offset, d.shape), dtype=np.float32)
        res = self._scene.run(o, d, output=1)
        fid = np.asarray(res["primID"]).astype(np.int64)
        miss = np.asarray(res["geomID"]) < 0
        fid[miss] = -1
        bary = np.empty((len(d), 3))
        bary[:, 1] = res["u"]
        bary[:, 2] = res["v"]
        bary[:, 0] = 1.0 - bary[:, 1] - bary[:, 2]
        bary[miss] = 0
        t = np.asarray(res["tfar"], dtype=np.float64)
        return fid, t, bary

    def render(self, camera: Camera) -> ViewRaster:
        """Cast one ray through every pixel centre of ``camera``.

        Returns
        -------
        ViewRaster
        """
        H, W = camera.height, camera.width
        i0, i1, j0, j1 = self._footprint(camera)
        h, w = i1 - i0, j1 - j0
        # Camera-space directions with z = 1 (not normalised: Embree does not need it) for the
        # pixels of the mesh's projected bounding rectangle only (no ray outside it can hit),
        # built in float32 by one outer sum per world component.
        x = ((np.arange(j0, j1, dtype=np.float64) - camera.cx) / camera.fx).astype(np.float32)
        y = ((np.arange(i0, i1, dtype=np.float64) - camera.cy) / camera.fy).astype(np.float32)
        R = camera.R.astype(np.float32)
        dirs = np.empty((h, w, 3), dtype=np.float32)
        for k in range(3):  # world component k of x R[0] + y R[1] + R[2]
            np.add(y[:, None] * R[1, k] + R[2, k], x[None, :] * R[0, k], out=dirs[..., k])
        if h * w:
            origins = camera.position
            if camera.near > 0:
                # directions have camera-space z = 1, so depth ``near`` is ``near`` along each ray
                origins = camera.position + camera.near * dirs.reshape(-1, 3).astype(np.float64)
            fid_r, _, bary_r = self.intersect(origins, dirs.reshape(-1, 3))
        else:  # the mesh projects outside the image
            fid_r, bary_r = np.zeros(0, np.int64), np.zeros((0, 3))
        # scatter the rectangle into the full image
        sub = np.flatnonzero(fid_r >= 0)
        hit = (sub // w + i0) * W + (sub % w + j0)
        fh = fid_r[sub]
        bh = bary_r[sub]
        fid = np.full(H * W, -1, dtype=np.int64)
        fid[hit] = fh
        bary = np.zeros((H * W, 3))
        bary[hit] = bh
        return raster_from_hits(camera, fid.reshape(H, W), bary.reshape(H, W, 3), self._corners, self.normals)

    def _footprint(self, camera: Camera):
        """Pixel rectangle ``[i0, i1) x [j0, j1)`` that contains the projection of every vertex
        (the whole image when a vertex is at or behind the camera plane)."""
        H, W = camera.height, camera.width
        uv, z = camera.project(self.V)
        if len(z) == 0 or not np.all(z > 0) or not np.all(np.isfinite(uv)):
            return 0, H, 0, W
        lo = np.floor(uv.min(0)) - 1
        hi = np.ceil(uv.max(0)) + 2
        j0, i0 = (int(max(0, v)) for v in lo)
        j1, i1 = int(min(W, max(hi[0], 0))), int(min(H, max(hi[1], 0)))
        if i1 <= i0 or j1 <= j0:
            return 0, 0, 0, 0
        return i0, i1, j0, j1


def raster_from_hits(camera: Camera, face_id: np.ndarray, bary: np.ndarray, corners: np.ndarray,
                     normals: np.ndarray) -> ViewRaster:
    """The full :class:`ViewRaster` of per-pixel hits.

    Parameters
    ----------
    face_id : (H, W) int64, -1 for background
    bary : (H, W, 3) float64
    corners : (m, 3, 3) float64, ``V[F]``
    normals : (m, 3) float64 unit face normals

    Positions are interpolated in float64 from the barycentrics (exact on the face plane), so a
    raster rebuilt from stored hits equals the ray-cast one.
    """
    H, W = face_id.shape
    fid = face_id.reshape(-1)
    hit = np.flatnonzero(fid >= 0)
    fh = fid[hit]
    bh = bary.reshape(-1, 3)[hit]
    tri = np.take(corners, fh, axis=0)  # (k, 3, 3)
    ph = bh[:, 0:1] * tri[:, 0] + bh[:, 1:2] * tri[:, 1] + bh[:, 2:3] * tri[:, 2]
    pos = np.zeros((H * W, 3))
    pos[hit] = ph
    depth = np.zeros(H * W)
    depth[hit] = np.einsum("kd,d->k", ph, camera.R[2]) + camera.t[2]
    nrm = np.zeros((H * W, 3))
    nrm[hit] = normals[fh]
    return ViewRaster(camera, face_id, bary, pos.reshape(H, W, 3), depth.reshape(H, W), nrm.reshape(H, W, 3))


def rasterize(V, F, cameras) -> list[ViewRaster]:
    """Ray-cast every camera of ``cameras`` (one scene for all)."""
    rc = Raycaster(V, F)
    return [rc.render(c) for c in cameras]
