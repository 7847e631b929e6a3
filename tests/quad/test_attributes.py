"""The input's attributes on the quads: UVs per corner across seams, colours, materials."""

import io

import numpy as np
import pytest
import textured

from crosslift.mesh.load import from_arrays
from crosslift.outputs import quads_ok
from crosslift.pipeline import FieldOptions, compute_field, quad_stages
from crosslift.progress import Progress
from crosslift.quad.attributes import barycentric_coordinates, corner_uvs, quad_attributes


@pytest.fixture(scope="module")
def box_quads():
    """Quads of the textured two-material box with every attribute, material borders and UV
    seams held as feature lines."""
    V, F, uv, _ = textured.box(8)
    top = (V[F].mean(1)[:, 2] > textured.BORDER_Z).astype(np.int64)
    m = from_arrays(V, F, uv=uv, face_material=top, materials=["bottom", "top"], vertex_colors=V / 2 + 0.5,
                    face_group=np.zeros(len(F), np.int64), groups=["box"])
    lines = "materials,seams"
    fr = compute_field(m, "geometry", FieldOptions(feature_lines=lines))
    param, q, met = quad_stages(m, fr, feature_lines=lines, quads=300)
    return m, param, q, met


def test_barycentric_coordinates_reproduce_the_point():
    rng = np.random.default_rng(1)
    A, B, C = rng.random((3, 50, 3))
    lam = rng.dirichlet([1, 1, 1], 50)
    P = lam[:, :1] * A + lam[:, 1:2] * B + lam[:, 2:] * C
    np.testing.assert_allclose(barycentric_coordinates(P, A, B, C), lam, atol=1e-9)


def test_corner_uvs_sample_the_texture_like_the_input(box_quads):
    m, param, q, met = box_quads
    a = q.attributes
    assert q.is_manifold and a.corner_uv.shape == (len(q.Q), 4, 2)
    side = textured.side_of(q.Vq[q.Q].mean(1))
    want = np.stack([textured.atlas_uv(q.Vq[q.Q[i]], side[i]) for i in range(len(q.Q))])
    # the UV of the input's atlas at every quad corner, on the side of its quad
    np.testing.assert_allclose(a.corner_uv, want, atol=1e-9)
    img = textured.checker()
    assert np.array_equal(textured.sample(img, a.corner_uv.reshape(-1, 2)), textured.sample(img, want.reshape(-1, 2)))
    # across the seams (the cube edges) a vertex has a UV per side
    per_vertex = {}
    for v, t in zip(q.Q.ravel(), np.round(a.corner_uv.reshape(-1, 2), 9)):
        per_vertex.setdefault(int(v), set()).add(tuple(t))
    counts = np.array([len(s) for s in per_vertex.values()])
    assert counts.max() == 3 and np.sum(counts >= 2) > 20  # cube corners: 3 sides


def test_vertex_colours_are_interpolated(box_quads):
    m, param, q, met = box_quads
    # the input colours are linear in the position, so are the quad vertices' (on the surface)
    np.testing.assert_allclose(q.attributes.vertex_colors, q.Vq / 2 + 0.5, atol=1e-9)


def test_two_materials_kept_with_the_border_on_quad_edges(box_quads):
    m, param, q, met = box_quads
    a = q.attributes
    assert a.materials == ["bottom", "top"] and set(a.quad_material.tolist()) == {0, 1}
    assert a.groups == ["box"] and np.all(a.quad_group == 0)
    z = q.Vq[q.Q][..., 2]
    top = a.quad_material == 1
    tol = 1e-9
    # no quad crosses the border: top quads above it, bottom quads below
    assert np.all(z[top] >= textured.BORDER_Z - tol) and np.all(z[~top] <= textured.BORDER_Z + tol)
    # the border is a closed loop of quad edges: every edge shared by a top and a bottom quad lies on it
    sides = {}
    for k, quad in enumerate(q.Q.tolist()):
        for c in range(4):
            sides.setdefault(tuple(sorted((quad[c], quad[(c + 1) % 4]))), set()).add(bool(top[k]))
    assert all(len(v) <= 2 for v in sides.values())
    border = np.array([e for e, s in sides.items() if len(s) == 2])
    assert len(border) >= 8
    np.testing.assert_allclose(q.Vq[border][..., 2], textured.BORDER_Z, atol=tol)
    # the border loop goes round the box: its edges add up to the perimeter 8
    assert np.isclose(np.linalg.norm(q.Vq[border[:, 0]] - q.Vq[border[:, 1]], axis=1).sum(), 8.0)
    assert param.diagnostics["feature_edges"] == 4 * 8 + 12 * 8


def test_mesh_without_attributes_gives_none():
    V, F, _, _ = textured.box(2)
    m = from_arrays(V, F)
    a = quad_attributes(m, m.V, np.array([[0, 1, 2, 3]]))
    assert a.corner_uv is None and a.vertex_colors is None and a.quad_material is None and a.materials == []


@pytest.mark.slow
def test_feature_lines_closer_than_a_quad_fall_back_to_a_valid_mesh():
    # materials in random patches a quad across: holding every border on quad edges collapses
    # the map between borders closer than a quad (holes); the borders near the trouble are let
    # go, the rest held, and the quads are valid
    V, F, _, _ = textured.box(16)
    c = V[F].mean(1)
    key = np.floor((c + 1) / 0.25).astype(np.int64) @ [1, 97, 9973]
    _, patch = np.unique(key, return_inverse=True)
    m = from_arrays(V, F, face_material=np.random.default_rng(0).integers(0, 2, patch.max() + 1)[patch])
    fr = compute_field(m, "geometry", FieldOptions(feature_lines="materials"))
    log = io.StringIO()
    param, q, met = quad_stages(m, fr, Progress(stream=log), quads=300)
    dropped = param.diagnostics["feature_edges_dropped"]
    assert quads_ok(q) and 0 < dropped < len(fr.feature_edges)
    assert param.diagnostics["feature_edges"] == len(fr.feature_edges) - dropped
    assert f"holding all {len(fr.feature_edges)} feature-line edges" in log.getvalue()


def _strip(u_right):
    """Two unit squares side by side (x in [0, 1] and [1, 2]), a UV seam between them: the left
    one has UV (x / 4, y / 4), the right one ``u_right(x)`` and y / 4."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    P = V[F]
    uv = np.stack([P[..., 0] / 4, P[..., 1] / 4], -1)
    uv[2:, :, 0] = u_right(P[2:, :, 0])
    return V, F, uv


def _crossing_quad(V, F):
    from crosslift.quad.relax import ClosestPoints
    Vq = np.array([[0.7, 0.2, 0], [1.2, 0.2, 0], [1.2, 0.6, 0], [0.7, 0.6, 0]])
    Q = np.array([[0, 1, 2, 3]])
    cp = ClosestPoints(V, F)
    _, face, pts = cp.closest_faces(Vq)
    _, centre, _ = cp.closest_faces(Vq.mean(0, keepdims=True))
    assert face[1] >= 2 and centre[0] < 2  # the quad crosses the seam, its centre on the left
    return Vq, Q, face[Q], pts[Q], centre


def test_quad_across_a_periodic_seam_takes_its_chart_shifted_by_the_period():
    # the right square is the left one's map continued, one period lower (0.3 - 1 = -0.7 at x = 1.2)
    V, F, uv = _strip(lambda x: x / 4 - 1.0)
    Vq, Q, face, pts, centre = _crossing_quad(V, F)
    got = corner_uvs(V, F, uv, Q, face, pts, centre)[0]
    np.testing.assert_allclose(got, Vq[:, :2] / 4, atol=1e-12)  # the left chart extended across


def test_quad_across_an_atlas_seam_is_clamped_to_the_seam_on_its_side():
    # the right square lies elsewhere in the texture (0.5 + (x - 1) / 4): not a whole period away
    V, F, uv = _strip(lambda x: 0.5 + (x - 1) / 4)
    Vq, Q, face, pts, centre = _crossing_quad(V, F)
    got = corner_uvs(V, F, uv, Q, face, pts, centre)[0]
    want = np.minimum(Vq[:, :2], 1.0) / 4  # the seam x = 1 of the left chart: u = 0.25
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_cylinder_quads_across_its_seam_carry_the_analytic_uvs():
    # the barber pole's side: u = theta / 2 pi with its seam at u = 0 / 1, v linear in z; no
    # quad may mix the seam's two sides (0.98 and 0.02 averaging to 0.5 in a zigzag band)
    from crosslift.examples import barber_pole
    V, F, UV, _ = barber_pole(sections=48, rings=24)
    m = from_arrays(V, F, uv=UV)
    param, q, met = quad_stages(m, compute_field(m, "geometry", FieldOptions()), quads=300)
    P, a = q.Vq[q.Q], q.attributes.corner_uv
    side = np.all(np.abs(P[..., 2]) < 2 - 1e-6, axis=1)  # quads off the caps (a constant UV)
    u = np.arctan2(P[..., 1], P[..., 0]) / (2 * np.pi)
    assert np.sum(side) > 100
    # quads across the seam: corners on both sides of theta = 0
    across = side & (np.ptp(u % 1.0, axis=1) > 0.5)
    assert np.sum(across) >= 3
    span = np.ptp(a, axis=1).max(axis=1)
    assert span[side].max() < 0.15  # a quad's size in UV, not the texture's width
    du = a[..., 0] - u
    np.testing.assert_allclose((du - np.round(du))[side], 0.0, atol=1e-4)  # theta, up to the period
    np.testing.assert_allclose(a[..., 1][side], (0.9 * (P[..., 2] + 2) / 4)[side], atol=1e-9)
