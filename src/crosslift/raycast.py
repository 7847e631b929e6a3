"""Per-pixel ray casting of a mesh through Embree (embreex): face id, barycentrics, position,
depth and normal for every pixel of a camera. One Embree scene per mesh serves all views."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cameras import Camera
from .geometry import face_normals

__all__ = ["ViewRaster", "Raycaster", "rasterize"]


@dataclass
class ViewRaster:
    """What one camera sees, per pixel (H, W).

    Attributes
    ----------
    face_id : (H, W) int64, -1 for background
    bary : (H, W, 3) float64, barycentric coordinates of the hit in its face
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
        return self.face_id >= 0

    def visible_faces(self, n_faces: int) -> np.ndarray:
        """(m,) bool: faces hit by at least one pixel."""
        vis = np.zeros(n_faces, dtype=bool)
        vis[self.face_id[self.face_id >= 0]] = True
        return vis


class Raycaster:
    """An Embree scene of one mesh; :meth:`render` casts one ray per pixel of a camera."""

    def __init__(self, V, F):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        self.normals = face_normals(self.V, self.F)
        self._scene = rtcore_scene.EmbreeScene()
        # Embree works in float32: centre the mesh to keep precision for far-away meshes.
        self._offset = 0.5 * (self.V.min(0) + self.V.max(0))
        tris = (self.V - self._offset)[self.F].astype(np.float32)
        TriangleMesh(self._scene, tris)

    def intersect(self, origins: np.ndarray, directions: np.ndarray):
        """First hits of rays: face id (k,) int64 (-1: miss), distance (k,), barycentrics (k, 3)."""
        o = np.ascontiguousarray((np.broadcast_to(origins, directions.shape) - self._offset), dtype=np.float32)
        d = np.ascontiguousarray(directions, dtype=np.float32)
        res = self._scene.run(o, d, output=1)
        fid = np.asarray(res["primID"], dtype=np.int64)
        geom = np.asarray(res["geomID"], dtype=np.int64)
        fid[geom < 0] = -1
        u = np.asarray(res["u"], dtype=np.float64)
        v = np.asarray(res["v"], dtype=np.float64)
        t = np.asarray(res["tfar"], dtype=np.float64)
        bary = np.stack([1 - u - v, u, v], axis=1)
        return fid, t, bary

    def render(self, camera: Camera) -> ViewRaster:
        H, W = camera.height, camera.width
        origin, dirs = camera.rays()
        fid, _, bary = self.intersect(origin, dirs)
        hit = fid >= 0
        pos = np.zeros((H * W, 3))
        # positions from barycentrics in double precision (exact on the face plane)
        pos[hit] = np.einsum("kj,kjd->kd", bary[hit], self.V[self.F[fid[hit]]])
        depth = np.zeros(H * W)
        depth[hit] = camera.to_camera(pos[hit])[:, 2]
        nrm = np.zeros((H * W, 3))
        nrm[hit] = self.normals[fid[hit]]
        bary[~hit] = 0
        return ViewRaster(camera, fid.reshape(H, W), bary.reshape(H, W, 3), pos.reshape(H, W, 3),
                          depth.reshape(H, W), nrm.reshape(H, W, 3))


def rasterize(V, F, cameras) -> list[ViewRaster]:
    """Ray-cast every camera of ``cameras`` (one scene for all)."""
    rc = Raycaster(V, F)
    return [rc.render(c) for c in cameras]
