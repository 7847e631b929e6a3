"""Reuse of renders between runs into the same output folder.

The per-pixel rasters of every view (face ids and barycentrics, from which positions, depths and
normals follow exactly) are stored in ``OUT/views/rasters.npz`` with a key hashing the mesh
(vertices, faces, UVs, texture) and the cameras. A re-run with the same key rebuilds the views
from the file instead of ray casting again; any change of mesh or cameras invalidates it.
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from crosslift.core.geometry import face_normals
from crosslift.io.atomic import atomic_write
from crosslift.io.npz import save_npz
from crosslift.views.raycast import ViewRaster, raster_from_hits


def render_key(mesh, cameras) -> str:
    h = hashlib.sha256()
    for a in (mesh.V, mesh.F, mesh.uv, mesh.texture):
        if a is not None:
            a = np.ascontiguousarray(a)
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
    h.update(json.dumps([c.to_dict() for c in cameras], sort_keys=True).encode())
    return h.hexdigest()


def save_rasters(path, key: str, rasters: list) -> None:
    arrays = {"key": np.array(key)}
    for k, r in enumerate(rasters):
        arrays[f"face_id_{k}"] = r.face_id.astype(np.int32)
        arrays[f"bary_{k}"] = r.bary  # float64: the reused views must equal the fresh ones exactly
    with atomic_write(path, "wb") as fh:
        save_npz(fh, **arrays)


def load_rasters(path, key: str, mesh, cameras) -> list | None:
    """The cached rasters when ``path`` holds ``key``, else None."""
    if not os.path.exists(path):
        return None
    try:
        z = np.load(path, allow_pickle=False)
        if str(z["key"]) != key:
            return None
        corners = mesh.V[mesh.F]
        normals = face_normals(mesh.V, mesh.F)
        return [raster_from_hits(cam, z[f"face_id_{k}"].astype(np.int64), z[f"bary_{k}"].astype(np.float64),
                                 corners, normals) for k, cam in enumerate(cameras)]
    except (OSError, KeyError, ValueError):
        return None  # a damaged cache is simply rebuilt


class CachedRaycaster:
    """Stands in for :class:`crosslift.views.raycast.Raycaster` with rasters loaded from disk."""

    def __init__(self, rasters: list):
        self._by_name = {r.camera.name: r for r in rasters}

    def render(self, camera) -> ViewRaster:
        return self._by_name[camera.name]
