"""Ray casting and conditioning images: analytic depth, visibility, grids, textures, the CLI."""

import json
import os

import numpy as np
import pytest
import trimesh

from crosslift.errors import ImageError, InputError
from crosslift.io.images import read_image, save_png
from crosslift.views.cameras import CANONICAL_NAMES, Camera, canonical_views, look_at
from crosslift.views.grid import GRID_LAYOUT, compose_grid, split_grid
from crosslift.views.raycast import Raycaster
from crosslift.views.render import (
    corner_normals,
    depth_image,
    normal_image,
    render_views,
    shaded_image,
    textured_image,
)


def _box(scale=1.0, offset=(3.0, -1.0, 2.0)):
    m = trimesh.creation.box(extents=(2.0, 1.0, 1.5))
    return np.asarray(m.vertices, float) * scale + offset, np.asarray(m.faces, np.int64)


@pytest.mark.parametrize("scale,offset", [(1.0, (3.0, -1.0, 2.0)), (1e-3, (1e4, -2e4, 5e3)), (1e3, (0, 0, 0))])
def test_projected_point_ray_casts_back_to_its_face(scale, offset):
    V, F = _box(scale, offset)
    rc = Raycaster(V, F)
    rng = np.random.default_rng(0)
    for cam in canonical_views(V, 96):
        r = rc.render(cam)
        # points well inside faces that face the camera
        n = rc.normals
        front = np.flatnonzero(n @ cam.forward < -0.5)
        assert len(front) >= 2
        b = rng.dirichlet([4, 4, 4], size=len(front))
        P = np.einsum("kj,kjd->kd", b, V[F[front]])
        uv, z = cam.project(P)
        # exact ray through the projection
        d = cam.unproject(uv, np.ones(len(uv))) - cam.position
        fid, t, bary = rc.intersect(cam.position, d)
        np.testing.assert_array_equal(fid, front)
        np.testing.assert_allclose(bary, b, atol=1e-4)
        # the pixel containing the projection sees the same face (faces are many pixels wide)
        ij = np.rint(uv[:, ::-1]).astype(int)
        np.testing.assert_array_equal(r.face_id[ij[:, 0], ij[:, 1]], front)
        np.testing.assert_allclose(r.depth[ij[:, 0], ij[:, 1]], z, rtol=0.02)
        # hit positions lie on their face's plane in double precision, even far from the origin
        hitpos = r.position[ij[:, 0], ij[:, 1]]
        off_plane = np.einsum("kd,kd->k", hitpos - V[F[front, 0]], n[front])
        assert np.abs(off_plane).max() < 1e-9 * (scale + np.abs(offset).max())


def test_sphere_depth_matches_analytic_depth():
    c0, rad = np.array([0.3, -2.0, 5.0]), 1.7
    s = trimesh.creation.icosphere(subdivisions=5)
    V = np.asarray(s.vertices) * rad + c0
    F = np.asarray(s.faces, np.int64)
    rc = Raycaster(V, F)
    cam = canonical_views(V, 128)[2]
    r = rc.render(cam)
    o, d = cam.rays()
    oc = c0 - o
    b = d @ oc
    disc = b**2 - oc @ oc + rad**2
    hit = disc > 0.05 * rad**2  # away from the silhouette, where facets differ most
    t = b - np.sqrt(np.where(disc > 0, disc, 0))
    z = (t * (d @ cam.forward)).reshape(r.depth.shape)
    inside = hit.reshape(r.depth.shape)
    assert r.mask[inside].all()
    np.testing.assert_allclose(r.depth[inside], z[inside], atol=2e-3 * rad)
    # background where the ray misses the sphere
    assert not r.mask[(disc < -0.05 * rad**2).reshape(r.depth.shape)].any()
    # positions lie on the (faceted) sphere and project back to their pixel
    pos = r.position[r.mask]
    np.testing.assert_allclose(np.linalg.norm(pos - c0, axis=1), rad, atol=2e-3 * rad)
    uv, _ = cam.project(pos)
    ii, jj = np.nonzero(r.mask)
    np.testing.assert_allclose(uv, np.stack([jj, ii], 1), atol=1e-3)


def test_canonical_views_see_every_face_of_a_convex_mesh():
    s = trimesh.creation.icosphere(subdivisions=3)
    V = np.asarray(s.vertices) * [1.0, 2.0, 0.6] * 40.0 + [-100.0, 5.0, 30.0]
    F = np.asarray(s.faces, np.int64)
    rc = Raycaster(V, F)
    seen = np.zeros(len(F), bool)
    for cam in canonical_views(V, 160):
        seen |= rc.render(cam).visible_faces(len(F))
    assert seen.all()
    # one view alone does not
    assert not rc.render(canonical_views(V, 160)[0]).visible_faces(len(F)).all()


def _plane_camera(res=32):
    # a unit square z = 0 seen from +Z, filling the middle of the image
    V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0.0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    cam = Camera("front", res, res, res, res, (res - 1) / 2, (res - 1) / 2, look_at([0, 0, 4.0], [0, 0, 0], [0, 1, 0]))
    return V, F, cam


def test_depth_normal_and_shaded_conventions():
    V, F, cam = _plane_camera()
    # tilt the plane so depth varies: top (+Y) farther away
    V = V.copy()
    V[:, 2] = -0.5 * V[:, 1]
    r = Raycaster(V, F).render(cam)
    d = depth_image(r)
    m = r.mask
    assert d[~m].max() == 0 and d[m].max() == 255 and d[m].min() == round(255 * 0.1)
    col = d[:, 16]
    rows = np.flatnonzero(m[:, 16])
    assert np.all(np.diff(col[rows].astype(int)) >= 0)  # lower rows are nearer: brighter
    # normal (0, 0.5, 1)/|.| in world; camera looks along -Z with +Y up -> normal-map G > 128
    nrm = normal_image(r)
    exp = np.array([0.0, 0.5, 1.0]) / np.linalg.norm([0.0, 0.5, 1.0])
    np.testing.assert_allclose(nrm[m].astype(float), np.rint(127.5 * (exp + 1)) * np.ones((m.sum(), 3)), atol=1)
    assert nrm[~m].max() == 0
    sh = shaded_image(r)
    assert sh[~m].min() == 255 and 60 < sh[m].mean() < 230
    assert np.all(sh[m][:, 0] == sh[m][:, 1])  # grey


def test_backfaces_are_shown_towards_the_camera():
    V, F, cam = _plane_camera()
    r = Raycaster(V, F[:, ::-1]).render(cam)  # normals point away from the camera
    nrm = normal_image(r)
    assert nrm[r.mask][:, 2].min() == 255


def test_corner_normals_smooth_and_crease():
    s = trimesh.creation.icosphere(subdivisions=2)
    V, F = np.asarray(s.vertices), np.asarray(s.faces, np.int64)
    cn = corner_normals(V, F, 60.0)
    np.testing.assert_allclose(cn, V[F], atol=0.03)  # sphere: vertex normal ~ position
    # smooth: every corner of a vertex has the same normal
    per_vertex = np.zeros_like(V)
    per_vertex[F.ravel()] = cn.reshape(-1, 3)
    np.testing.assert_allclose(cn, per_vertex[F], atol=1e-12)
    # processing in small blocks gives the same normals
    np.testing.assert_allclose(corner_normals(V, F, 60.0, block_pairs=97), cn, atol=1e-14)
    Vb, Fb = _box()
    cb = corner_normals(Vb, Fb, 40.0)  # 90 degree edges: stay flat
    from crosslift.core.geometry import face_normals
    np.testing.assert_allclose(cb, np.repeat(face_normals(Vb, Fb)[:, None], 3, 1), atol=1e-12)


def test_textured_render_bilinear_uv_lookup():
    V, F, cam = _plane_camera(64)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])[F]  # per corner
    tex = np.zeros((2, 2, 3), np.uint8)
    tex[0, 0] = [255, 0, 0]  # top-left texel (v = 1, u = 0)
    tex[0, 1] = [0, 255, 0]
    tex[1, 0] = [0, 0, 255]
    tex[1, 1] = [255, 255, 0]
    r = Raycaster(V, F).render(cam)
    img = textured_image(r, uv, tex)
    ii, jj = np.nonzero(r.mask)
    i0, i1, j0, j1 = ii.min(), ii.max(), jj.min(), jj.max()
    # near the corners of the square: pure texel colours (v = 1 is the top row)
    np.testing.assert_array_equal(img[i0, j0], [255, 0, 0])
    np.testing.assert_array_equal(img[i0, j1], [0, 255, 0])
    np.testing.assert_array_equal(img[i1, j0], [0, 0, 255])
    np.testing.assert_array_equal(img[i1, j1], [255, 255, 0])
    # at the centre: the bilinear mean of all four
    ci, cj = (i0 + i1) // 2, (j0 + j1) // 2
    win = img[ci:ci + 2, cj:cj + 2].reshape(-1, 3).mean(0)
    np.testing.assert_allclose(win, tex.reshape(-1, 3).mean(0), atol=12)
    assert img[~r.mask].min() == 255


def test_render_views_builds_every_image():
    V, F = _box()
    from crosslift.mesh.load import from_arrays

    mesh = from_arrays(V, F)
    cams = canonical_views(V, 48)
    views = render_views(mesh, cams)
    assert [v.name for v in views] == list(CANONICAL_NAMES)
    for v in views:
        assert v.depth.shape == (48, 48) and v.depth.dtype == np.uint8
        assert v.normal.shape == v.render.shape == (48, 48, 3)
        assert v.textured is None
        assert v.raster.camera is v.camera


def test_grid_round_trip_and_layout():
    rng = np.random.default_rng(0)
    for shape in [(20, 30), (20, 30, 3)]:
        imgs = [rng.integers(0, 256, shape, dtype=np.uint8) for _ in CANONICAL_NAMES]
        g = compose_grid(imgs)
        assert g.shape[:2] == (60, 60)
        by = dict(zip(CANONICAL_NAMES, imgs))
        np.testing.assert_array_equal(g[:20, :30], by["left"])
        np.testing.assert_array_equal(g[:20, 30:], by["front"])
        np.testing.assert_array_equal(g[20:40, :30], by["right"])
        np.testing.assert_array_equal(g[20:40, 30:], by["back"])
        np.testing.assert_array_equal(g[40:, :30], by["top"])
        np.testing.assert_array_equal(g[40:, 30:], by["bottom"])
        back = split_grid(g, shape[:2])
        assert list(back) == list(CANONICAL_NAMES)
        for n in CANONICAL_NAMES:
            np.testing.assert_array_equal(back[n], by[n])
    assert GRID_LAYOUT[0] == ("left", "front")


def test_split_grid_resizes_other_sizes():
    imgs = {n: np.full((16, 16, 3), 40 * k, np.uint8) for k, n in enumerate(CANONICAL_NAMES)}
    g = compose_grid(imgs)
    import cv2
    big = cv2.resize(g, (64, 96), interpolation=cv2.INTER_NEAREST)
    small = cv2.resize(g, (16, 24), interpolation=cv2.INTER_AREA)
    for other in (big, small):
        back = split_grid(other, 16)
        for n in CANONICAL_NAMES:
            assert back[n].shape == (16, 16, 3)
            # the interior of each view keeps its constant value
            assert abs(int(back[n][4:12, 4:12].mean()) - int(imgs[n][0, 0, 0])) <= 1


def test_compose_grid_errors():
    with pytest.raises(InputError, match="missing: bottom"):
        compose_grid({n: np.zeros((4, 4)) for n in CANONICAL_NAMES[:5]})
    imgs = [np.zeros((4, 4))] * 5 + [np.zeros((4, 5))]
    with pytest.raises(InputError, match="same shape"):
        compose_grid(imgs)


def test_image_io(tmp_path):
    img = np.random.default_rng(1).integers(0, 256, (9, 7, 3), dtype=np.uint8)
    save_png(tmp_path / "a.png", img)
    np.testing.assert_array_equal(read_image(tmp_path / "a.png"), img)
    assert [p for p in os.listdir(tmp_path) if p.endswith(".tmp")] == []
    with pytest.raises(ImageError, match="not found"):
        read_image(tmp_path / "b.png")
    (tmp_path / "c.png").write_bytes(b"not a png")
    with pytest.raises(ImageError, match="cannot read"):
        read_image(tmp_path / "c.png")


def test_render_cli(tmp_path, capsys):
    from crosslift.cli import main

    s = trimesh.creation.icosphere(subdivisions=2)
    uvs = np.asarray(s.vertices)[:, :2] * 0.5 + 0.5
    lines = [f"v {x} {y} {z}" for x, y, z in s.vertices] + [f"vt {u} {v}" for u, v in uvs]
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in np.asarray(s.faces) + 1]
    (tmp_path / "s.obj").write_text("\n".join(lines) + "\n")
    tex = np.zeros((8, 8, 3), np.uint8)
    tex[:, :4] = 200
    save_png(tmp_path / "t.png", tex)
    out = tmp_path / "views"
    rc = main(["render", str(tmp_path / "s.obj"), "-o", str(out), "--resolution", "32", "--extra-views", "2",
               "--texture", str(tmp_path / "t.png"), "--up", "z"])
    assert rc == 0
    names = list(CANONICAL_NAMES) + ["fib00", "fib01"]
    for n in names:
        for k in ("depth", "normal", "render", "textured"):
            assert read_image(out / f"{n}_{k}.png").shape[:2] == (32, 32)
    for k in ("depth", "normal", "render", "textured"):
        assert read_image(out / f"grid_{k}.png").shape[:2] == (96, 64)
    cams = json.loads((out / "cameras.json").read_text())["cameras"]
    assert [c["name"] for c in cams] == names
    # a subset of the canonical views, no texture: no grid, no textured images
    out2 = tmp_path / "v2"
    assert main(["render", str(tmp_path / "s.obj"), "-o", str(out2), "--resolution", "16", "--views", "front,top"]) == 0
    assert sorted(os.listdir(out2)) == sorted(["cameras.json"] + [f"{n}_{k}.png" for n in ("front", "top")
                                                                  for k in ("depth", "normal", "render")])
    err = capsys.readouterr().err
    assert "wrote cameras.json" in err and "wrote depth images" in err and "done:" in err
    assert main(["render", str(tmp_path / "s.obj"), "-o", str(out2), "--views", "9"]) == 2
    assert "--extra-views" in capsys.readouterr().err
    # --texture on a mesh without UVs
    plain = tmp_path / "p.obj"
    lines2 = [f"v {x} {y} {z}" for x, y, z in s.vertices] + [f"f {a} {b} {c}" for a, b, c in np.asarray(s.faces) + 1]
    plain.write_text("\n".join(lines2) + "\n")
    assert main(["render", str(plain), "-o", str(tmp_path / "v3"), "--texture", str(tmp_path / "t.png")]) == 2
    assert "no texture coordinates" in capsys.readouterr().err


def test_mesh_outside_the_image_renders_empty():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]) + [100.0, 0, 0]
    F = np.array([[0, 1, 2]])
    cam = Camera("c", 16, 16, 16.0, 16.0, 7.5, 7.5, look_at([0, 0, 5.0], [0, 0, 0], [0, 1, 0]))
    r = Raycaster(V, F).render(cam)
    assert not r.mask.any() and r.face_id.shape == (16, 16)
    assert depth_image(r).max() == 0 and shaded_image(r).min() == 255
