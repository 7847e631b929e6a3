"""The input's attributes carried to the quads: UVs per quad corner (across seams), vertex
colours, materials and face groups.

Every quad vertex lies on the input surface; its closest input triangle and the barycentric
coordinates there give it the interpolated colour. UVs are interpolated per quad *corner*,
continuous over the quad: a vertex on a UV seam has one UV on each side, and a quad crossing a
seam takes its corners' UVs in the chart of the triangle under its centre, shifted by whole
texture periods across a periodic seam, clamped to the seam across an atlas seam
(:func:`corner_uvs`). A quad gets the material and group of the input triangle under its centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from crosslift.mesh.features import uv_charts
from crosslift.mesh.types import Mesh
from crosslift.quad.relax import ClosestPoints


@dataclass
class QuadAttributes:
    """What the quads keep of the input (None / empty where the input has none).

    Attributes
    ----------
    corner_uv : (q, 4, 2) float64 or None
        Texture coordinates of every quad corner.
    vertex_colors : (k, 3) float64 in [0, 1] or None
    quad_material : (q,) int64 or None
        Index into ``materials`` (-1: none).
    materials : list of str
    quad_group : (q,) int64 or None
        Index into ``groups`` (-1: none).
    groups : list of str
    material_file : str or None
        The input's material library (copied beside an OBJ output).
    texture : (h, w, 3) uint8 or None
        The input's texture image (written beside an OBJ output without a material library).
    texture_file : str or None
        The file it was read from (its copy is never more readable than it).
    """

    corner_uv: np.ndarray | None = None
    vertex_colors: np.ndarray | None = None
    quad_material: np.ndarray | None = None
    materials: list = field(default_factory=list)
    quad_group: np.ndarray | None = None
    groups: list = field(default_factory=list)
    material_file: str | None = None
    texture: np.ndarray | None = None
    texture_file: str | None = None


def barycentric_coordinates(P: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(p, 3) barycentric coordinates of the points ``P`` (p, 3) in the triangles ``A, B, C``
    (each (p, 3)), of their projections onto the triangles' planes; degenerate triangles give
    the first corner."""
    v0, v1, v2 = B - A, C - A, P - A
    d00 = np.einsum("ij,ij->i", v0, v0)
    d01 = np.einsum("ij,ij->i", v0, v1)
    d11 = np.einsum("ij,ij->i", v1, v1)
    d20 = np.einsum("ij,ij->i", v2, v0)
    d21 = np.einsum("ij,ij->i", v2, v1)
    den = d00 * d11 - d01 * d01
    ok = np.abs(den) > 1e-300
    den = np.where(ok, den, 1.0)
    b1 = np.where(ok, (d11 * d20 - d01 * d21) / den, 0.0)
    b2 = np.where(ok, (d00 * d21 - d01 * d20) / den, 0.0)
    return np.stack([1.0 - b1 - b2, b1, b2], axis=1)


def _interpolate(V, F, faces, points, values_per_corner):
    """Values at ``points`` on triangles ``faces``: barycentric mix of ``values_per_corner``
    (p, 3, d)."""
    T = F[faces]
    lam = barycentric_coordinates(points, V[T[:, 0]], V[T[:, 1]], V[T[:, 2]])
    return np.einsum("pk,pkd->pd", lam, values_per_corner)


#: a corner's UV is "continuous" with its quad's when it lies within this fraction of the quad's
#: UV diameter of the UV the quad's centre triangle extends to it (a seam jump is many quads)
SEAM_TOLERANCE = 0.5


def _extend(V, F, uv, faces, points):
    """UVs of ``points`` on the planes of the triangles ``faces`` by the triangles' affine UV
    maps, extended beyond their edges (barycentric coordinates unclamped)."""
    T = F[faces]
    lam = barycentric_coordinates(points, V[T[:, 0]], V[T[:, 1]], V[T[:, 2]])
    return np.einsum("pk,pkd->pd", lam, uv[faces])


def corner_uvs(V: np.ndarray, F: np.ndarray, uv: np.ndarray, Q: np.ndarray, corner_face: np.ndarray,
               corner_point: np.ndarray, centre_face: np.ndarray) -> np.ndarray:
    """(q, 4, 2) UV of every quad corner, continuous over the quad (one chart per quad).

    A corner's UV is interpolated on its closest input triangle unless that triangle lies
    across a UV seam from the quad's centre triangle, which the UV the centre triangle's
    affine map extends to the corner (``pred``) tells: the two differ by far more than the
    quad's size in UV. Then

    - *a periodic seam* (the two sides differ by a whole number of texture periods, as where
      a cylinder's ``u`` goes from 0.98 to 0.02 again): the corner keeps its UV shifted by
      those periods, which samples the same texel under the texture's repeat wrap and is
      continuous with the quad's other corners (0.98 and 1.02, not 0.98 and 0.02);
    - *an atlas seam* (the other side lies elsewhere in the texture): no UV of a quad crossing
      it is right, the corner takes the closest point of ``pred`` in the UV image of the
      centre triangle's chart (the seam, on the quad's side). ``--feature-lines seams`` puts
      such seams on quad edges, so that no quad crosses one.

    Parameters
    ----------
    V, F, uv : the input mesh and its per-corner UVs (m, 3, 2)
    Q : (q, 4) int64
    corner_face : (q, 4) int64, closest input triangle of every corner
    corner_point : (q, 4, 3) float64, the closest point there
    centre_face : (q,) int64, input triangle under every quad's centre
    """
    q = len(Q)
    raw = _interpolate(V, F, corner_face.ravel(), corner_point.reshape(-1, 3),
                       uv[corner_face.ravel()]).reshape(q, 4, 2)
    cf = np.repeat(centre_face, 4)
    pred = _extend(V, F, uv, cf, corner_point.reshape(-1, 3)).reshape(q, 4, 2)
    # the quad's UV diameter as its centre triangle sees it
    diam = np.max(np.linalg.norm(pred[:, :, None] - pred[:, None, :], axis=-1), axis=(1, 2))
    tol = (SEAM_TOLERANCE * diam + 1e-9)[:, None]
    T = F[centre_face]
    area2 = np.linalg.norm(np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]]), axis=1)
    flat = area2 <= 1e-12 * max(float(np.ptp(V, axis=0).max()) ** 2, 1e-300)
    # a degenerate centre triangle extends no UV: its corners keep theirs
    off = (np.linalg.norm(raw - pred, axis=-1) > tol) & ~flat[:, None]
    out = raw.copy()
    if not np.any(off):
        return out
    # periodic seams: a whole number of texture periods apart
    wrapped = raw + np.round(pred - raw)
    periodic = off & (np.linalg.norm(wrapped - pred, axis=-1) <= tol)
    out[periodic] = wrapped[periodic]
    atlas = off & ~periodic
    if np.any(atlas):
        chart = uv_charts(F, uv)
        quad_chart = np.broadcast_to(chart[centre_face][:, None], atlas.shape)
        for c in np.unique(quad_chart[atlas]):
            sel = atlas & (quad_chart == c)
            in_chart = np.flatnonzero(chart == c)
            # the closest point on the surface of the quad's chart (the seam, where the corner
            # lies on it), unless that is the chart's other side (a chart cut open by the seam)
            _, idx, pts = ClosestPoints(V, F[in_chart]).closest_faces(corner_point[sel])
            got = _interpolate(V, F, in_chart[idx], pts, uv[in_chart[idx]])
            far = np.linalg.norm(got - pred[sel], axis=-1) > np.broadcast_to(tol, sel.shape)[sel]
            if np.any(far):
                # the closest point of pred in the chart's UV image, a flat triangle mesh
                Vuv = np.column_stack([uv[in_chart].reshape(-1, 2), np.zeros(3 * len(in_chart))])
                tri = np.arange(3 * len(in_chart)).reshape(-1, 3)
                _, C = ClosestPoints(Vuv, tri).squared_distance(
                    np.column_stack([pred[sel][far], np.zeros(int(far.sum()))]))
                got[far] = C[:, :2]
            out[sel] = got
    return out


def quad_attributes(mesh: Mesh, Vq: np.ndarray, Q: np.ndarray, closest: ClosestPoints | None = None) -> QuadAttributes:
    """The attributes of ``mesh`` (a :class:`crosslift.mesh.types.Mesh`) on the quads ``(Vq, Q)``
    lying on its surface (see the module).

    Parameters
    ----------
    mesh : Mesh
    Vq : (k, 3) float64
    Q : (q, 4) int64
    closest : ClosestPoints of ``(mesh.V, mesh.F)``, optional (reused when given)
    """
    Vq = np.asarray(Vq, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.int64).reshape(-1, 4)
    out = QuadAttributes(materials=list(mesh.materials), groups=list(mesh.groups),
                         material_file=mesh.material_file, texture=mesh.texture,
                         texture_file=mesh.texture_file)
    need_uv = mesh.uv is not None
    if not (need_uv or mesh.vertex_colors is not None or mesh.face_material is not None
            or mesh.face_group is not None) or len(Q) == 0:
        return out
    V, F = mesh.V, mesh.F
    closest = closest or ClosestPoints(V, F)
    _, vface, vpoint = closest.closest_faces(Vq)
    _, cface, _ = closest.closest_faces(Vq[Q].mean(axis=1))
    if mesh.vertex_colors is not None:
        col = np.asarray(mesh.vertex_colors, dtype=np.float64)
        out.vertex_colors = np.clip(_interpolate(V, F, vface, vpoint, col[F[vface]]), 0.0, 1.0)
    if need_uv:
        out.corner_uv = corner_uvs(V, F, np.asarray(mesh.uv, dtype=np.float64), Q, vface[Q], vpoint[Q], cface)
    if mesh.face_material is not None:
        out.quad_material = np.asarray(mesh.face_material, dtype=np.int64)[cface]
    if mesh.face_group is not None:
        out.quad_group = np.asarray(mesh.face_group, dtype=np.int64)[cface]
    return out
