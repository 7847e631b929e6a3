"""Quads by splitting triangles, the fallback where the map gives a component no quads."""

import io

import numpy as np

from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.mesh.load import from_arrays
from crosslift.outputs import quads_ok
from crosslift.pipeline import FieldOptions, compute_field, quad_stages
from crosslift.progress import Progress
from crosslift.quad.repair import boundary_vertices
from crosslift.quad.split import split_into_quads

TRI_V = np.array([[10, 20, 30], [15, 5, 25], [5, 15, 20]], float)  # a lone sliver triangle of a downloaded OBJ


def _area(P):
    return 0.5 * np.linalg.norm(np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1]), axis=1)


def test_split_covers_the_triangles_with_convex_quads_of_the_count():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.5]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    h = 0.1
    q = split_into_quads(V, F, h)
    assert q.is_pure_quad and q.is_manifold
    # 6 quads split into four while at most 1.5 times area / h^2
    assert 6 * 4 ** 2 == len(q.Q) and len(q.Q) <= 1.5 * area / h**2 < 4 * len(q.Q)
    np.testing.assert_allclose(_area(q.Vq[q.Q]).sum(), area, rtol=1e-12)  # planar quads tile the triangles
    assert face_scaled_jacobian(q.Vq, q.Q).min() > 0
    # every vertex on its triangle: barycentric coordinates in [0, 1]
    from crosslift.quad.attributes import barycentric_coordinates
    T = F[q.vertex_face]
    lam = barycentric_coordinates(q.Vq, V[T[:, 0]], V[T[:, 1]], V[T[:, 2]])
    assert lam.min() > -1e-12
    # the boundary is the input's: the square's outline, no hole
    b = boundary_vertices(q.Q, len(q.Vq))
    P = q.Vq[b]
    on_outline = (np.isclose(P[:, 0], 0) | np.isclose(P[:, 0], 1) | np.isclose(P[:, 1], 0) | np.isclose(P[:, 1], 1))
    assert on_outline.all() and b.sum() == 4 * 8


def test_a_lone_triangle_gets_quads_not_a_refusal():
    # its three boundary sides are no square grid's lines: the map gives it no quads
    m = from_arrays(TRI_V, np.array([[0, 1, 2]]))
    log = io.StringIO()
    fr = compute_field(m, "geometry", FieldOptions())
    param, q, met = quad_stages(m, fr, Progress(stream=log), quads=200)
    assert quads_ok(q) and not q.has_holes and 70 <= len(q.Q) <= 300
    assert "split into" in log.getvalue() and q.diagnostics["split_components"] == 1
