"""Guidance without a generative model: the wireframe, images and texture priors."""

import numpy as np
import pytest

from crosslift.errors import ImageError, InputError
from crosslift.io.images import save_png
from crosslift.mesh.load import from_arrays
from crosslift.priors import get_prior
from crosslift.priors.wireframe import polygon_edges
from crosslift.views.cameras import CANONICAL_NAMES, canonical_views, save_cameras
from crosslift.views.grid import compose_grid
from crosslift.views.render import render_views

RES = 128


def _cube_quads(n=4):
    """Cube [-1, 1]^3 with every side split into n x n quads (outward orientation)."""
    g = np.linspace(-1, 1, n + 1)
    a, b = np.meshgrid(g, g, indexing="ij")
    a, b = a.ravel(), b.ravel()
    Vs, Qs = [], []
    k = np.arange(n)
    i, j = np.meshgrid(k, k, indexing="ij")
    i, j = i.ravel(), j.ravel()
    q = np.stack([i * (n + 1) + j, (i + 1) * (n + 1) + j, (i + 1) * (n + 1) + j + 1, i * (n + 1) + j + 1], 1)
    for axis in range(3):
        for s in (-1.0, 1.0):
            P = np.zeros((len(a), 3))
            u, v = (axis + 1) % 3, (axis + 2) % 3
            P[:, axis], P[:, u], P[:, v] = s, a, b
            Qs.append((q if s > 0 else q[:, ::-1]) + sum(len(x) for x in Vs))
            Vs.append(P)
    V = np.concatenate(Vs)
    Q = np.concatenate(Qs)
    # merge the copies of vertices on cube edges
    key = np.round(V * 1e6).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return V[first], inv.ravel()[Q]


def _triangulate(Q):
    return np.concatenate([Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]])


@pytest.fixture(scope="module")
def cube():
    V, Q = _cube_quads()
    mesh = from_arrays(V, _triangulate(Q))
    views = render_views(mesh, canonical_views(mesh.V, RES))
    return V, Q, mesh, views


def _dist_to_segments(P, A, B):
    d = B - A
    t = np.clip(np.einsum("ped,ed->pe", P[:, None] - A[None], d) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
    C = A[None] + t[..., None] * d[None]
    return np.linalg.norm(P[:, None] - C, axis=2).min(1)


def _face_edges(V, Q, cam, keep):
    E = polygon_edges(Q[keep])
    A, _ = cam.project(V[E[:, 0]])
    B, _ = cam.project(V[E[:, 1]])
    return A, B


def test_polygon_edges_of_mixed_polygons():
    E = polygon_edges([[0, 1, 2, 3], [1, 4, 2]])
    assert E.tolist() == [[0, 1], [0, 3], [1, 2], [1, 4], [2, 3], [2, 4]]
    V, Q = _cube_quads(3)
    assert len(polygon_edges(Q)) == 2 * len(Q)  # closed quad mesh: E = 2 F


def test_wireframe_lines_land_on_projected_edges_and_are_occluded(cube):
    V, Q, mesh, views = cube
    prior = get_prior("wireframe", reference=(V, Q), line_width=1.0)
    g = prior.guidance(views)
    assert g.view == list(range(6)) and g.record["prior"] == "wireframe"
    front = views[CANONICAL_NAMES.index("front")]
    img = g.images[CANONICAL_NAMES.index("front")][..., 0].astype(float)
    cam = front.camera
    centres = V[Q].mean(1)
    fA, fB = _face_edges(V, Q, cam, centres[:, 2] > 0.99)  # the side facing the camera
    bA, bB = _face_edges(V, Q, cam, centres[:, 2] < -0.99)  # the hidden far side
    surface = 0.85 * 255
    dark = np.argwhere(img < 0.5 * surface)[:, ::-1].astype(float)  # (u, v)
    assert len(dark) > 200
    # every dark pixel lies within a pixel of a projected front edge (line half-width 0.5)
    assert _dist_to_segments(dark, fA, fB).max() <= 1.0 + 1e-6
    # and the front edges are drawn: samples along them are dark
    t = np.linspace(0.05, 0.95, 15)
    S = (fA[:, None] * (1 - t[:, None]) + fB[:, None] * t[:, None]).reshape(-1, 2)
    ij = np.rint(S[:, ::-1]).astype(int)
    assert np.mean(img[ij[:, 0], ij[:, 1]] < 0.6 * surface) > 0.95
    # far-side edges (away from front edges) are hidden behind the near side
    Sb = (bA[:, None] * (1 - t[:, None]) + bB[:, None] * t[:, None]).reshape(-1, 2)
    far = Sb[_dist_to_segments(Sb, fA, fB) > 2.5]
    assert len(far) > 20
    ij = np.rint(far[:, ::-1]).astype(int)
    assert img[ij[:, 0], ij[:, 1]].min() >= surface - 2
    # white background away from the silhouette (lines there spill over by half their width)
    import cv2
    near = cv2.dilate(front.raster.mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert img[~near].min() >= 254


def test_wireframe_hidden_behind_an_occluder():
    V, Q = _cube_quads()
    # input mesh: the cube plus a plate in front of its upper half; reference: the cube only
    plate = np.array([[-0.8, 0.1, 1.6], [0.8, 0.1, 1.6], [0.8, 0.9, 1.6], [-0.8, 0.9, 1.6]])
    Vi = np.concatenate([V, plate])
    n = len(V)
    Fi = np.concatenate([_triangulate(Q), [[n, n + 1, n + 2], [n, n + 2, n + 3]]])
    mesh = from_arrays(Vi, Fi)
    views = render_views(mesh, canonical_views(mesh.V, RES))
    f = CANONICAL_NAMES.index("front")
    img = get_prior("wireframe", reference=(V, Q)).guidance(views).images[f][..., 0]
    r = views[f].raster
    on_plate = r.face_id >= len(Fi) - 2
    import cv2
    # lines may reach 1 pixel (the occlusion test's neighbourhood) + half a width under the plate's rim
    inner = cv2.erode(on_plate.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    assert inner.sum() > 100
    assert img[inner].min() >= round(0.85 * 255) - 1  # no lines on the plate
    below = r.mask & ~on_plate
    assert (img[below] < 100).sum() > 50  # the visible part of the cube has its lines


def test_wireframe_degradations_are_seeded(cube):
    V, Q, mesh, views = cube
    ref = (V, Q)
    base = get_prior("wireframe", reference=ref).guidance(views).images
    dark = lambda ims: sum(int((im[..., 0] < 100).sum()) for im in ims)  # noqa: E731

    drop = get_prior("wireframe", reference=ref, dropout=0.5, seed=1)
    g = drop.guidance(views)
    assert abs(g.record["n_edges_drawn"] / g.record["n_edges"] - 0.5) < 0.15
    assert 0.25 < dark(g.images) / dark(base) < 0.75

    j1 = get_prior("wireframe", reference=ref, jitter=1.5, seed=7).guidance(views).images
    j2 = get_prior("wireframe", reference=ref, jitter=1.5, seed=7).guidance(views).images
    j3 = get_prior("wireframe", reference=ref, jitter=1.5, seed=8).guidance(views).images
    assert all(np.array_equal(a, b) for a, b in zip(j1, j2))
    assert not np.array_equal(j1[2], j3[2]) and not np.array_equal(j1[2], base[2])

    low = get_prior("wireframe", reference=ref, contrast=0.5).guidance(views).images[2][..., 0]
    assert abs(int(low.min()) - round(0.5 * 0.85 * 255)) <= 2
    wide = get_prior("wireframe", reference=ref, line_width=3.0).guidance(views).images
    assert dark(wide) > 1.5 * dark(base)
    blur = get_prior("wireframe", reference=ref, blur=1.5).guidance(views).images[2]
    assert blur[..., 0].min() > base[2][..., 0].min()
    jpg = get_prior("wireframe", reference=ref, jpeg_quality=10).guidance(views).images[2]
    assert jpg.shape == base[2].shape and jpg.dtype == np.uint8 and not np.array_equal(jpg, base[2])


@pytest.mark.parametrize("mode", ["rotate", "grid"])
def test_wireframe_inconsistent_views(cube, mode):
    V, Q, mesh, views = cube
    base = get_prior("wireframe", reference=(V, Q)).guidance(views).images
    g = get_prior("wireframe", reference=(V, Q), inconsistent_views=["front", "top"],
                  inconsistent_mode=mode, seed=2).guidance(views)
    assert g.record["inconsistent"] == ["front", "top"]
    if mode == "rotate":  # never near a multiple of 90 degrees (a cross could not tell)
        assert all(25 <= abs(g.record["views"][k]["rotation_deg"]) <= 65 for k in (2, 4))
    for k, name in enumerate(CANONICAL_NAMES):
        same = np.array_equal(g.images[k], base[k])
        assert same == (name not in ("front", "top"))
    # still lines on the silhouette only, over the grey surface
    im = g.images[2][..., 0]
    assert (im < 100).sum() > 100 and im[~views[2].raster.mask].min() >= 254
    g2 = get_prior("wireframe", reference=(V, Q), inconsistent_views=2, seed=5).guidance(views)
    assert len(g2.record["inconsistent"]) == 2
    g3 = get_prior("wireframe", reference=(V, Q), inconsistent_views="top, front").guidance(views[2:5])
    assert g3.record["inconsistent"] == ["front", "top"]
    assert get_prior("wireframe", reference=(V, Q), inconsistent_views=0).guidance(views[:1]).record[
        "inconsistent"] == []
    with pytest.raises(InputError, match="only 6 views"):
        get_prior("wireframe", reference=(V, Q), inconsistent_views=7).guidance(views)
    with pytest.raises(InputError, match="unknown view"):
        get_prior("wireframe", reference=(V, Q), inconsistent_views=["side"]).guidance(views)


def test_wireframe_reference_file_and_bad_options(tmp_path, cube):
    V, Q, mesh, views = cube
    lines = [f"v {x} {y} {z}" for x, y, z in V] + [f"f {a} {b} {c} {d}" for a, b, c, d in Q + 1]
    p = tmp_path / "quads.obj"
    p.write_text("\n".join(lines) + "\n")
    from_file = get_prior("wireframe", reference=str(p))
    assert from_file.n_faces == len(Q) and len(from_file.E_all) == 2 * len(Q)
    a = from_file.guidance(views[:1], out_dir=str(tmp_path / "out")).images[0]
    b = get_prior("wireframe", reference=(V, Q)).guidance(views[:1]).images[0]
    np.testing.assert_array_equal(a, b)
    assert (tmp_path / "out" / "guidance" / "record.json").exists()
    with pytest.raises(InputError, match="not found"):
        get_prior("wireframe", reference=str(tmp_path / "missing.obj"))
    with pytest.raises(InputError, match="dropout"):
        get_prior("wireframe", reference=(V, Q), dropout=1.0)
    with pytest.raises(InputError, match="inconsistent_mode"):
        get_prior("wireframe", reference=(V, Q), inconsistent_mode="swirl")


# ------------------------------------------------------------------------------- images


def _folder(tmp_path, views, names=None):
    d = tmp_path / "views"
    d.mkdir(exist_ok=True)
    save_cameras(d / "cameras.json", [v.camera for v in views])
    for v in views:
        if names is None or v.name in names:
            img = v.render.copy()
            img[::8] = 0  # hand-drawn lines over the render
            save_png(d / f"{v.name}_guidance.png", img)
    return d


def test_images_prior_reads_a_render_folder(tmp_path, cube):
    views = cube[3]
    d = _folder(tmp_path, views)
    extra = views[2].render.copy()
    extra[:, ::5] = 0
    save_png(d / "front_guidance_1.png", extra)
    g = get_prior("images", directory=str(d)).guidance(views)
    assert g.view == [0, 1, 2, 2, 3, 4, 5]
    np.testing.assert_array_equal(g.images[3], extra)
    exp = views[0].render.copy()
    exp[::8] = 0
    np.testing.assert_array_equal(g.images[0], exp)


def test_images_prior_accepts_a_grid(tmp_path, cube):
    views = cube[3]
    d = tmp_path / "g"
    d.mkdir()
    imgs = [v.render.copy() for v in views]
    for im in imgs:
        im[::6] = 0
    save_png(d / "grid_guidance.png", compose_grid(imgs))
    g = get_prior("images", directory=str(d)).guidance(views)
    assert g.view == list(range(6))
    for a, b in zip(g.images, imgs):
        np.testing.assert_array_equal(a, b)


def test_images_prior_errors(tmp_path, cube):
    views = cube[3]
    with pytest.raises(ImageError, match="guidance folder not found.*crosslift render"):
        get_prior("images", directory=str(tmp_path / "none")).guidance(views)
    d = _folder(tmp_path, views, names=["left", "right", "front", "back"])
    with pytest.raises(ImageError, match=r"view\(s\) top, bottom .*top_guidance.png, bottom_guidance.png"):
        get_prior("images", directory=str(d)).guidance(views)
    g = get_prior("images", directory=str(d), allow_missing=True).guidance(views)
    assert g.view == [0, 1, 2, 3] and g.record["missing"] == ["top", "bottom"]
    save_png(d / "top_guidance.png", np.zeros((RES // 2, RES // 2, 3), np.uint8))
    save_png(d / "bottom_guidance.png", views[5].render)
    with pytest.raises(ImageError, match=r"top_guidance.png is 64x64 pixels .* resize it to 128x128"):
        get_prior("images", directory=str(d)).guidance(views)
    save_png(d / "top_guidance.png", np.full((RES, RES, 3), 255, np.uint8))
    # one blank view: no constraints from it and a warning naming it; the others are used
    with pytest.warns(UserWarning, match="top_guidance.png is blank.*no constraints"):
        g = get_prior("images", directory=str(d)).guidance(views)
    assert 4 not in g.view and g.view == [0, 1, 2, 3, 5]
    assert g.record["blank"][0].endswith("top_guidance.png")
    (d / "top_guidance.png").write_bytes(b"\x89PNG broken")
    with pytest.raises(ImageError, match="cannot read guidance image .*top_guidance.png"):
        get_prior("images", directory=str(d)).guidance(views)


def test_images_prior_refuses_other_cameras(tmp_path, cube):
    V, Q, mesh, views = cube
    d = _folder(tmp_path, views)
    save_cameras(d / "cameras.json", canonical_views(mesh.V, RES, up="z"))
    with pytest.raises(ImageError, match="other cameras.*--up"):
        get_prior("images", directory=str(d)).guidance(views)
    assert len(get_prior("images", directory=str(d), check_cameras=False).guidance(views).images) == 6


# ------------------------------------------------------------------------------ texture


def test_texture_prior(cube):
    V, Q, mesh, views = cube
    with pytest.raises(ImageError, match="--texture"):
        get_prior("texture").guidance(views)
    tm = mesh.copy()
    tm.uv = (tm.V[tm.F][..., :2] + 1) / 2  # planar projection
    tex = np.zeros((16, 16, 3), np.uint8)
    tex[:, ::4] = 255
    tm.texture = tex
    tv = render_views(tm, canonical_views(tm.V, 64)[2:4])
    g = get_prior("texture").guidance(tv)
    assert g.view == [0, 1]
    for im, v in zip(g.images, tv):
        np.testing.assert_array_equal(im, v.textured)
    tm.texture = np.full((4, 4, 3), 90, np.uint8)
    with pytest.raises(ImageError, match="single colour"):
        get_prior("texture").guidance(render_views(tm, canonical_views(tm.V, 32)[:1]))


def test_wireframe_reference_off_the_surface_is_refused(cube):
    V, Q, mesh, views = cube
    with pytest.raises(InputError, match="does not lie on the input surface"):
        get_prior("wireframe", reference=(V * 0.6, Q)).guidance(views)
    with pytest.raises(InputError, match="outside every view"):
        get_prior("wireframe", reference=(V + 100.0, Q)).guidance(views)
    # close to, not on, the input: still drawn (the tolerance is 1% of the diagonal)
    g = get_prior("wireframe", reference=(V * 1.005, Q)).guidance(views)
    assert sum(p["samples_visible"] for p in g.record["views"]) > 0.3 * sum(
        p["samples_on_mesh"] for p in g.record["views"])
