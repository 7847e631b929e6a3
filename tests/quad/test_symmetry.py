"""Mirror-symmetric quads (issue 15): a symmetric shape with an asymmetric triangulation gives
quads whose mirror image matches within 1e-4 of the diagonal, with the mirror plane made of quad
edges, for every geometric prior; and the welding of a half grid."""

import numpy as np
import pytest
from synthetic import mirror_shape

from crosslift.mesh.load import from_arrays
from crosslift.mesh.symmetry import MirrorPlane, mirror_plane, reflect_points
from crosslift.pipeline import compute_field, quad_stages
from crosslift.quad.quadmesh import QuadMesh
from crosslift.quad.repair import boundary_vertices
from crosslift.quad.symmetry import mirror_quads, plane_quad_edges, quad_mirror_error

from .helpers import assert_valid, cylinder, grid_square

PLANE_X = MirrorPlane(np.zeros(3), np.array([1.0, 0.0, 0.0]), "x", 0.0, 0.0)


def half_grid():
    """A 2 x 2 quad grid on [0, 2] x [0, 2] (z = 0), counter-clockwise seen from +z."""
    x, y = np.meshgrid(np.arange(3.0), np.arange(3.0))
    Vq = np.c_[x.ravel(), y.ravel(), np.zeros(9)]
    i = np.arange(9).reshape(3, 3)
    Q = np.c_[i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()]
    return Vq, Q


def test_mirroring_a_half_grid_welds_it_on_the_plane():
    Vq, Q = half_grid()
    Vin, Fin = grid_square(4, 4.0)
    Vin = Vin - np.array([2.0, 0.0, 0.0])  # the input square [-2, 2] x [0, 4]
    q = QuadMesh(Vq, Q, True, True, {"hole_vertices": 0}, vertex_face=np.zeros(9, np.int64))
    out = mirror_quads(q, PLANE_X, Vin, Fin, parent=np.arange(len(Fin)), tol=1e-9)
    assert len(out.Q) == 8 and len(out.Vq) == 15  # 3 plane vertices shared
    sj = assert_valid(out)
    assert sj.min() > 0.999  # the mirrored quads are oriented like the others
    assert out.diagnostics["symmetry"]["plane_edges"] == 2 and out.diagnostics["symmetry"]["plane_vertices"] == 3
    assert quad_mirror_error(out.Vq, out.Q, PLANE_X) == 0.0
    # the mirrored vertices' input faces are under them
    c = Vin[Fin[out.vertex_face[9:]]].mean(1)
    assert np.all(c[:, 0] < 0)


def test_the_mirror_error_sees_quads_that_do_not_mirror():
    Vq, Q = half_grid()
    assert quad_mirror_error(Vq - np.array([1.0, 0, 0]), Q, PLANE_X) == 0.0  # centred: symmetric
    Vs = Vq - np.array([1.0, 0, 0])
    Vs[4, 0] += 0.1
    # the centre vertex's image is 0.2 from it, over a diagonal of 2 sqrt(2)
    assert quad_mirror_error(Vs, Q, PLANE_X) == pytest.approx(0.2 / np.sqrt(8))
    # one quad left out: its mirror image is no quad
    assert quad_mirror_error(Vq - np.array([1.0, 0, 0]), Q[:3], PLANE_X) == 1.0


def section_length(V, F, plane):
    """Length of the section of the surface by the plane (sum over the triangles it crosses)."""
    s = plane.signed_distance(V)
    total = 0.0
    for f in F:
        pts = []
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            if s[a] * s[b] < 0:
                t = s[a] / (s[a] - s[b])
                pts.append(V[a] + t * (V[b] - V[a]))
        if len(pts) == 2:
            total += np.linalg.norm(pts[0] - pts[1])
    return total


@pytest.mark.parametrize("prior", ["smooth", "curvature", "geometry"])
def test_a_symmetric_shape_gives_mirror_symmetric_quads_with_edges_on_the_plane(prior):
    V, F = mirror_shape()
    mesh = from_arrays(V, F)
    fr = compute_field(mesh, prior)
    _, q, met = quad_stages(mesh, fr, symmetry="auto", quads=400)
    assert_valid(q)
    assert met.is_pure_quad and met.is_manifold
    plane = mirror_plane(V, F, "x")
    assert abs(q.diagnostics["symmetry"]["normal"][0]) == pytest.approx(1.0)
    # every vertex's mirror image is a vertex, every quad's a quad (independent of mirror_quads)
    diag = np.linalg.norm(q.Vq.max(0) - q.Vq.min(0))
    from scipy.spatial import cKDTree

    d, near = cKDTree(q.Vq).query(reflect_points(q.Vq, plane.point, plane.normal))
    assert d.max() < 1e-4 * diag
    assert {tuple(sorted(f)) for f in near[q.Q].tolist()} == {tuple(sorted(f)) for f in q.Q.tolist()}
    # the plane is made of quad edges: none crosses it, and the edges on it run all along the section
    s = plane.signed_distance(q.Vq) / diag
    a, b = q.Q.ravel(), np.roll(q.Q, -1, axis=1).ravel()
    assert not np.any((s[a] < -1e-9) & (s[b] > 1e-9))
    on = plane_quad_edges(q.Vq, q.Q, plane, 1e-9 * diag)
    length = np.linalg.norm(q.Vq[on[:, 0]] - q.Vq[on[:, 1]], axis=1).sum()
    assert length == pytest.approx(section_length(V, F, plane), rel=0.03)
    # the chain is a closed loop: every vertex on it has two edges on it
    assert np.all(np.bincount(on.ravel())[np.unique(on)] == 2)
    # the count asked for holds for the mirrored whole (issue 15: within 5 %)
    rec = q.diagnostics["count"]
    assert rec["asked"] == 400 and abs(len(q.Q) - 400) <= 0.05 * 400


def test_the_mirrored_count_is_calibrated_and_one_try_is_not():
    V, F = mirror_shape()
    mesh = from_arrays(V, F)
    fr = compute_field(mesh, "smooth")
    # the sizes of the curl reduction alone: with even sizes the mirrored half's count jumps from
    # 266 to 228 between two edge lengths 0.8 % apart (a row of quads), which no length meets
    _, q, _ = quad_stages(mesh, fr, symmetry="x", quads=250, size_uniformity=0.0)
    tries = q.diagnostics["count"]["tries"]
    assert abs(len(q.Q) - 250) <= 0.05 * 250 and len(tries) >= 1
    one = quad_stages(mesh, fr, symmetry="x", quads=250, count_reruns=0, size_uniformity=0.0)[1]
    assert tries[0][1] == one.Q.shape[0]


def test_an_open_mesh_is_mirrored_with_its_boundary():
    # an open tube whose 31 sections put no vertex pair on either side of the plane x = 0
    V, F = cylinder(n_around=31, n_height=10, radius=1.0, height=2.0)
    mesh = from_arrays(V, F)
    fr = compute_field(mesh, "geometry")
    _, q, _ = quad_stages(mesh, fr, symmetry="x", quads=200)
    assert_valid(q)
    sym = q.diagnostics["symmetry"]
    assert sym["quad_mirror_error"] < 1e-12 and sym["error"] < 1e-3
    # two runs of plane edges (one down each side of the tube), from rim to rim: 2 x the height
    plane = MirrorPlane(np.asarray(sym["point"]), np.asarray(sym["normal"]), "x", 0.0, 0.0)
    on = plane_quad_edges(q.Vq, q.Q, plane, 1e-9)
    assert np.linalg.norm(q.Vq[on[:, 0]] - q.Vq[on[:, 1]], axis=1).sum() == pytest.approx(4.0, rel=1e-6)
    # the rims stay on the input's rims
    rim = q.Vq[np.isin(np.arange(len(q.Vq)), boundary_vertices(q.Q, len(q.Vq)))]
    assert np.all(np.minimum(np.abs(rim[:, 2]), np.abs(rim[:, 2] - 2.0)) < 1e-9)


def test_a_fin_on_the_plane_is_dropped_not_folded_onto_its_mirror():
    # the half grid with a quad hanging from its plane edge into the plane itself (x = 0): a part
    # thinner than a quad lying on the plane, whose mirror image would be the same quad reversed
    Vq, Q = half_grid()
    Vq = np.vstack([Vq, [[0.0, 0.0, -1.0], [0.0, 1.0, -1.0]]])
    Q = np.vstack([Q, [[0, 3, 10, 9]]])
    Vin, Fin = grid_square(4, 4.0)
    Vin = Vin - np.array([2.0, 0.0, 0.0])
    q = QuadMesh(Vq, Q, True, True, {"hole_vertices": 0}, vertex_face=np.zeros(len(Vq), np.int64))
    out = mirror_quads(q, PLANE_X, Vin, Fin, parent=np.arange(len(Fin)), tol=1e-9)
    assert_valid(out)
    assert len(out.Q) == 8 and len(out.Vq) == 15  # the fin and its two own vertices are gone
    assert out.diagnostics["symmetry"]["dropped_flat_quads"] == 1


def test_a_notch_at_the_plane_is_closed_by_one_quad_that_is_its_own_mirror_image():
    # two quads whose boundary runs r -> x -> p with x off the plane: the half of a part crossing
    # the plane narrower than a quad; welded, the notch and its mirror image are a hole p x r x'
    Vq = np.array([[0, 0, 0], [0.8, 1, 0], [0, 2, 0], [2, 0, 0], [2, 1, 0], [2, 2, 0]], float)
    Q = np.array([[0, 3, 4, 1], [1, 4, 5, 2]])
    Vin, Fin = grid_square(4, 4.0)
    Vin = Vin - np.array([2.0, 0.0, 0.0])
    q = QuadMesh(Vq, Q, True, True, {"hole_vertices": 0}, vertex_face=np.zeros(len(Vq), np.int64))
    rim = Vq[[[0, 3], [3, 4], [4, 5], [5, 2]]]  # the input's own boundary on this side
    out = mirror_quads(q, PLANE_X, Vin, Fin, parent=np.arange(len(Fin)), tol=1e-9, other_segments=rim)
    assert out.diagnostics["symmetry"]["closed_notches"] == 1 and not out.has_holes
    assert len(out.Q) == 5
    sj = assert_valid(out)
    assert sj.min() > 0.3
    assert quad_mirror_error(out.Vq, out.Q, PLANE_X) == 0.0
