"""View planning (views.planning): visibility weights, coverage shares and the greedy planner."""

import numpy as np
import pytest

from crosslift.views.cameras import Camera, canonical_views
from crosslift.views.planning import (
    best_view_weights,
    closeup_camera,
    coverage_summary,
    face_view_weights,
    plan_views,
)
from crosslift.views.raycast import Raycaster


def rectangle(origin, a, b, n):
    """An n x n grid of triangle pairs on the rectangle origin + s a + t b, s, t in [0, 1]."""
    s = np.linspace(0, 1, n + 1)
    S, T = np.meshgrid(s, s, indexing="ij")
    V = np.asarray(origin) + S.reshape(-1, 1) * np.asarray(a) + T.reshape(-1, 1) * np.asarray(b)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    q = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    F = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    return V, F


def soup(rects):
    Vs, Fs, off = [], [], 0
    for V, F in rects:
        Vs.append(V)
        Fs.append(F + off)
        off += len(V)
    return np.concatenate(Vs), np.concatenate(Fs)


def cube(n=4):
    """Unit cube [-1, 1]^3 as a triangle soup with outward normals."""
    e = np.eye(3)
    rects = []
    for ax in range(3):
        u, v = e[(ax + 1) % 3], e[(ax + 2) % 3]
        for sgn in (1, -1):
            o = sgn * e[ax] - u - v
            a, b = (2 * u, 2 * v) if sgn > 0 else (2 * v, 2 * u)  # orientation: a x b along +-e[ax]
            rects.append(rectangle(o, a, b, n))
    return soup(rects)


def slot_block(n=6, width=0.2, depth=2.0):
    """A block 2.2 x 3 x 3 with a narrow slot (``width`` wide, ``depth`` deep) cut from the top
    (+y): the slot's walls face each other across ``width``. Returns (V, F, wall faces)."""
    x0, x1 = 1.0, 1.0 + width
    top, z = 3.0, 3.0
    R = []
    walls = []
    def add(o, a, b, wall=False):
        R.append(rectangle(o, a, b, n))
        walls.append(wall)
    # outer sides
    add((0, 0, 0), (0, 0, z), (0, top, 0))                     # x = 0, normal -x
    add((2.2, 0, 0), (0, top, 0), (0, 0, z))                   # x = 2.2, normal +x
    add((0, 0, 0), (2.2, 0, 0), (0, 0, z))                     # bottom, normal -y
    add((0, 0, z), (2.2, 0, 0), (0, top, 0))                   # front z = 3, normal +z
    add((0, 0, 0), (0, top, 0), (2.2, 0, 0))                   # back z = 0, normal -z
    # top on both sides of the slot
    add((0, top, 0), (0, 0, z), (x0, 0, 0))
    add((x1, top, 0), (0, 0, z), (2.2 - x1, 0, 0))
    # slot walls (facing each other) and floor
    add((x0, top - depth, 0), (0, depth, 0), (0, 0, z), wall=True)   # x = x0, normal +x
    add((x1, top - depth, 0), (0, 0, z), (0, depth, 0), wall=True)   # x = x1, normal -x
    add((x0, top - depth, 0), (0, 0, z), (width, 0, 0))              # floor, normal +y
    V, F = soup(R)
    wall = np.concatenate([np.full(len(f), w) for (_, f), w in zip(R, walls)])
    return V, F, wall


def test_cube_canonical_views_weights_match_hand_computation():
    V, F = cube()
    cams = canonical_views(V, 256)
    w = best_view_weights(V, F, cams)
    # by hand: each face is seen by the camera on its own axis, w = ((e - c) . n / |e - c|)^2
    c = V[F].mean(1)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    expect = np.zeros(len(F))
    for cam in cams:
        look = cam.position - c
        dot = np.einsum("ij,ij->i", look, n)
        wc = np.where(dot > 0, (dot / np.linalg.norm(look, axis=1)) ** 2, 0.0)
        expect = np.maximum(expect, wc)
    np.testing.assert_allclose(w, expect, atol=1e-12)
    assert w.min() > 0.85  # perspective: corners of a face are seen slightly obliquely
    s = coverage_summary(V, F, w)
    assert s["no_guidance"] == 0 and s["weak_guidance"] == 0 and s["covered"] == pytest.approx(1.0)
    # far (nearly orthographic) cameras: w = 1 on every face
    w_far = best_view_weights(V, F, canonical_views(V, 256, fov_deg=0.5))
    np.testing.assert_allclose(w_far, 1.0, atol=1e-4)


def test_face_view_weights_occlusion_and_frame():
    V, F = cube()
    rc = Raycaster(V, F)
    front = canonical_views(V, 128)[2]  # +z
    w = face_view_weights(V, F, front, rc)
    nz = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])[:, 2]
    assert np.all(w[nz > 0] > 0.85) and np.all(w[nz < 0] == 0)  # the back is hidden
    # a camera looking away sees nothing
    away = Camera("away", 64, 64, 50, 50, 31.5, 31.5, np.diag([-1.0, 1, -1, 1]) @ front.world_to_camera)
    assert face_view_weights(V, F, away, rc).max() == 0


def test_coverage_summary_shares_and_shapes():
    V, F = cube(1)  # 12 equal triangles
    w = np.zeros(12)
    w[:6] = 1.0
    w[6:9] = 0.1
    s = coverage_summary(V, F, w, weak=0.25)
    assert s["no_guidance"] == pytest.approx(0.25) and s["weak_guidance"] == pytest.approx(0.25)
    assert s["covered"] == pytest.approx(0.5) and s["mean_weight"] == pytest.approx((6 + 0.3) / 12)
    with pytest.raises(ValueError, match="shape"):
        coverage_summary(V, F, np.zeros(3))


def test_planner_covers_a_slot_the_canonical_views_miss():
    V, F, wall = slot_block()
    cams = canonical_views(V, 256)
    rc = Raycaster(V, F)
    before = best_view_weights(V, F, cams, rc)
    a = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    weak_before = a[before < 0.25].sum() / a.sum()
    assert weak_before > 0.1  # the slot walls: edge-on from above, hidden from the sides
    plan = plan_views(V, F, cams, weak=0.25, max_weak_area=0.01, budget=6, resolution=256, raycaster=rc)
    weak_after = a[plan.weights_after < 0.25].sum() / a.sum()
    assert plan.reason == "covered" and weak_after <= 0.01 and 1 <= len(plan.cameras) <= 6
    assert np.all(plan.weights_after[wall] >= 0.25 - 1e-12) or weak_after <= 0.01
    np.testing.assert_allclose(plan.weights_after, best_view_weights(V, F, cams + plan.cameras, rc), atol=1e-12)
    assert [c.name for c in plan.cameras] == [f"auto{i:02d}" for i in range(len(plan.cameras))]
    assert plan.history[-1]["weak_area"] == pytest.approx(weak_after)


def test_planner_stops_at_the_budget():
    V, F, _ = slot_block()
    cams = canonical_views(V, 128)
    plan = plan_views(V, F, cams, max_weak_area=0.0, budget=1, resolution=128)
    assert plan.reason == "budget" and len(plan.cameras) == 1
    # the one view still helps
    assert (plan.weights_after >= 0.25).sum() > (plan.weights_before >= 0.25).sum()
    assert plan_views(V, F, cams, budget=0).cameras == []


def test_closeup_uses_a_near_plane_across_a_cavity():
    V, F, wall = slot_block()
    rc = Raycaster(V, F)
    walls = np.flatnonzero(wall)
    # the wall at x = 1.0 (normal +x): the opposite wall is 0.2 away
    n = np.cross(V[F[walls, 1]] - V[F[walls, 0]], V[F[walls, 2]] - V[F[walls, 0]])
    left = walls[n[:, 0] > 0]
    cam = closeup_camera(V, F, left, "c", 128, np.array([0.0, 1.0, 0.0]), rc, use_near=True)
    assert cam.near > 0
    w = face_view_weights(V, F, cam, rc)
    assert (w[left] > 0.25).mean() > 0.9
    cam2 = closeup_camera(V, F, left, "c", 128, np.array([0.0, 1.0, 0.0]), rc, use_near=False)
    assert cam2.near == 0 and np.linalg.norm(cam2.position - V[F[left]].mean((0, 1))) < 0.2
    # the near plane also clips the ray-cast image: the wall is what the centre pixel shows
    r = rc.render(cam)
    assert r.face_id[64, 64] in set(left.tolist())


def _sphere_in_sphere():
    import trimesh

    outer, inner = trimesh.creation.icosphere(3), trimesh.creation.icosphere(2)
    V = np.vstack([outer.vertices, 0.3 * inner.vertices])
    F = np.vstack([outer.faces, inner.faces + len(outer.vertices)])
    return V, F, len(outer.faces)


def test_enclosed_faces_are_those_inside_the_outer_surface():
    from crosslift.core.geometry import face_areas
    from crosslift.views.planning import enclosed_faces

    V, F, n_outer = _sphere_in_sphere()
    enc = enclosed_faces(V, F)
    assert not enc[:n_outer].any() and enc[n_outer:].all()
    a = face_areas(V, F)
    rep = coverage_summary(V, F, np.ones(len(F)), enclosed=enc)
    assert np.isclose(rep["enclosed"], a[n_outer:].sum() / a.sum())
    assert np.isclose(rep["covered_visible"], 1.0)
    # an open surface (a hemisphere bowl) has nothing enclosed, inside or out
    import trimesh

    s = trimesh.creation.icosphere(3)
    keep = s.vertices[s.faces].mean(1)[:, 2] < 0.2
    assert not enclosed_faces(s.vertices, s.faces[keep]).any()


def test_planner_spends_no_views_on_enclosed_faces():
    V, F, n_outer = _sphere_in_sphere()
    plan = plan_views(V, F, canonical_views(V, 64), budget=12, resolution=64)
    # the hidden sphere (8 % of the area) is never seen; counted, it would keep the weak share
    # above 1 % whatever the views, and the planner would spend its whole budget
    assert plan.enclosed[n_outer:].all() and not plan.weights_after[n_outer:].any()
    assert plan.reason == "covered" and len(plan.cameras) < 12
    assert plan.history[-1]["weak_area"] <= 0.01


def test_a_run_casts_the_enclosed_faces_once(tmp_path, monkeypatch):
    """The planner and the coverage report share one cast (pipeline.enclosed_stage)."""
    import textured

    import crosslift.views.planning as planning
    from crosslift.mesh.load import load_mesh
    from crosslift.pipeline import FieldOptions, compute_field

    calls = []
    real = planning.enclosed_faces

    def counted(V, F, raycaster=None, directions=64):
        calls.append(len(F))
        return real(V, F, raycaster, directions)

    # both the planner's own cast and the pipeline's are counted
    monkeypatch.setattr(planning, "enclosed_faces", counted)
    monkeypatch.setattr("crosslift.pipeline.guided.enclosed_faces", counted)
    mesh = load_mesh(textured.write_box_obj(str(tmp_path), n=4))
    fr = compute_field(mesh, "texture", FieldOptions(resolution=64, extra_views="auto", view_budget=2))
    assert calls == [mesh.n_faces]
    assert fr.diagnostics["coverage_report"]["enclosed"] == 0.0 and "enclosed_area" in fr.diagnostics["view_plan"]
