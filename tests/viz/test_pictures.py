"""Pictures: shapes and dtypes, glyphs on a plane, occlusion of hidden points, the 4-RoSy colour
scheme, SJ colour mapping, checkerboard cells, atomic PNG writing."""

import os

import numpy as np
import pytest

from crosslift.io.images import save_png
from crosslift.views.cameras import Camera
from crosslift.views.raycast import Raycaster
from crosslift.viz import pictures as P


def plane(n=8, size=2.0, z=0.0):
    """Triangulated square [0, size]^2 at height z, normals +z."""
    x, y = np.meshgrid(np.linspace(0, size, n + 1), np.linspace(0, size, n + 1))
    V = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], 1)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    F = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    return V, F


def front_camera(center, dist=5.0, res=128, f=None):
    """Camera on +z looking down -z at ``center``: image x = world +x, image y (down) = world -y."""
    center = np.asarray(center, dtype=np.float64)
    eye = center + [0, 0, dist]
    R = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = -R @ eye
    f = res * 1.2 if f is None else f
    c = (res - 1) / 2
    return Camera("front", res, res, f, f, c, c, M)


@pytest.fixture(scope="module")
def plane_view():
    V, F = plane()
    cam = front_camera([1.0, 1.0, 0.0])
    return V, F, cam, Raycaster(V, F).render(cam)


def test_shade_shape_dtype_and_headlight(plane_view):
    V, F, cam, raster = plane_view
    img = P.shade(raster)
    assert img.shape == (128, 128, 3) and img.dtype == np.uint8
    # background white, surface at most the base colour, brightest where it faces the camera
    assert np.all(img[~raster.mask] == 255)
    centre = img[64, 64]
    assert np.all(centre <= P.LIGHT_GREY) and np.all(centre >= np.array(P.LIGHT_GREY) - 3)


def test_field_picture_of_plane_has_glyph_pixels(plane_view):
    V, F, cam, raster = plane_view
    from crosslift.core.geometry import directions_to_power

    power = directions_to_power(V, F, np.tile([1.0, 0, 0], (len(F), 1)))
    img = P.field_picture(V, F, power, views=[cam], glyphs=200)
    # one tile of 128 px plus padding, RGB uint8
    assert img.dtype == np.uint8 and img.shape == (128 + 8, 128 + 8, 3)
    tile = img[4:132, 4:132]
    plain = P.shade(raster)
    dark = (tile.astype(int).sum(2) < 300) & raster.mask
    assert dark.sum() > 50
    assert not ((plain.astype(int).sum(2) < 300) & raster.mask).any()
    # the picture shows crosses, not representatives: rotating every cross by 90 degrees gives the
    # same picture, by 45 degrees a different one
    rot90 = P.field_picture(V, F, directions_to_power(V, F, np.tile([0, 1.0, 0], (len(F), 1))), views=[cam],
                            glyphs=200)
    rot45 = P.field_picture(V, F, directions_to_power(V, F, np.tile([1.0, 1.0, 0] / np.sqrt(2), (len(F), 1))),
                            views=[cam], glyphs=200)
    # (up to anti-aliasing: the arms are drawn in another order)
    diff90 = np.abs(rot90.astype(int) - img.astype(int))
    diff45 = np.abs(rot45.astype(int) - img.astype(int))
    assert diff90.max() <= 8 and diff90.sum() * 50 < diff45.sum()
    # several views side by side
    multi = P.field_picture(V, F, power, views=2, resolution=96)
    assert multi.shape == (96 + 8, 2 * 100 + 4, 3)


def test_view_field_picture_skips_undefined_faces(plane_view):
    from crosslift.core.geometry import directions_to_power

    V, F, cam, raster = plane_view
    power = directions_to_power(V, F, np.tile([1.0, 0, 0], (len(F), 1)))
    none = P.view_field_picture(V, F, power, np.zeros(len(F), bool), raster)
    assert np.array_equal(none, P.shade(raster))
    some = P.view_field_picture(V, F, power, np.ones(len(F), bool), raster)
    assert some.shape == (128, 128, 3) and not np.array_equal(some, none)


def test_hidden_point_is_not_drawn():
    Vf, Ff = plane(4, 2.0, z=0.0)
    Vb, Fb = plane(4, 2.0, z=-1.0)
    V = np.vstack([Vf, Vb])
    F = np.vstack([Ff, Fb + len(Vf)])
    cam = front_camera([1.0, 1.0, 0.0])
    raster = Raycaster(V, F).render(cam)
    front, back = [1.0, 1.0, 0.0], [1.0, 1.0, -1.0]
    behind_cam, off_image = [1.0, 1.0, 10.0], [50.0, 1.0, 0.0]
    vis, uv = P.visible_points(raster, np.array([front, back, behind_cam, off_image]))
    assert vis.tolist() == [True, False, False, False]
    assert np.allclose(uv[0], uv[1])  # the same pixel: only the depth test tells them apart
    base = P.shade(raster)
    img = P.draw_points(base.copy(), raster, np.array([back]), (255, 0, 0), radius=5)
    assert np.array_equal(img, base)
    img = P.draw_points(base.copy(), raster, np.array([front]), (255, 0, 0), radius=5)
    assert not np.array_equal(img, base)
    # a segment on the back plane is hidden, one on the front plane drawn
    seg = P.draw_segments(base.copy(), raster, np.array([[0.5, 1.0, -1.0]]), np.array([[1.5, 1.0, -1.0]]), (0, 0, 0))
    assert np.array_equal(seg, base)
    seg = P.draw_segments(base.copy(), raster, np.array([[0.5, 1.0, 0.0]]), np.array([[1.5, 1.0, 0.0]]), (0, 0, 0))
    assert (seg.astype(int).sum(2) < 200).sum() >= 20


def test_singularity_colours_and_occlusion():
    from crosslift.core.geometry import directions_to_power

    Vf, Ff = plane(4, 2.0, z=0.0)
    cam = front_camera([1.0, 1.0, 0.0])
    power = directions_to_power(Vf, Ff, np.tile([1.0, 0, 0], (len(Ff), 1)))
    center = int(np.argmin(np.linalg.norm(Vf - [1, 1, 0], axis=1)))
    pos = P.field_picture(Vf, Ff, power, views=[cam], singular_vertices=[center], singular_indices=[0.25])
    neg = P.field_picture(Vf, Ff, power, views=[cam], singular_vertices=[center], singular_indices=[-0.25])
    r, g, b = (pos[4 + 64, 4 + 64].astype(int))
    assert r > 180 and g < 80 and b < 80
    r, g, b = (neg[4 + 64, 4 + 64].astype(int))
    assert b > 180 and r < 80


def test_rosy_colour_is_fourfold_symmetric():
    rng = np.random.default_rng(1)
    d = np.exp(1j * rng.uniform(0, 2 * np.pi, 50)) * rng.uniform(0.5, 2, 50)
    c = P.rosy_colors(d)
    assert c.shape == (50, 3) and c.dtype == np.uint8
    assert np.array_equal(c, P.rosy_colors(1j * d))
    assert np.array_equal(c, P.rosy_colors(-d))
    # an eighth of a turn (45 degrees) is half a hue turn: a different colour
    assert np.abs(c.astype(int) - P.rosy_colors(d * np.exp(1j * np.pi / 4)).astype(int)).sum(1).min() > 100
    assert P.rosy_colors(np.array([1.0 + 0j]))[0].tolist() == [255, 0, 0]  # hue 0 is red


def test_direction_overlay_colours_kept_pixels_over_grey():
    H, W = 20, 30
    rng = np.random.default_rng(2)
    g = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    mask = rng.random((H, W)) < 0.3
    d = np.exp(1j * rng.uniform(0, 2 * np.pi, (H, W)))
    out = P.direction_overlay(g, mask, d)
    assert out.shape == (H, W, 3) and out.dtype == np.uint8
    assert np.array_equal(out[mask], P.rosy_colors(d[mask]))
    rest = out[~mask].astype(int)
    assert np.all(rest[:, 0] == rest[:, 1]) and np.all(rest[:, 1] == rest[:, 2])
    assert rest.min() >= int(0.6 * 255) - 1  # faded towards white
    with pytest.raises(ValueError, match="must match"):
        P.direction_overlay(g, mask[:, :5], d)


def test_sj_colours_map_range_ends_to_colormap_ends():
    # Moreland's coolwarm ends (matplotlib's table): (59, 76, 192) and (180, 4, 38)
    top, bottom = np.array([180, 4, 38]), np.array([59, 76, 192])
    c = P.value_colors([1.0, 0.8, 1.3, 0.1, -1.0, 0.9]).astype(int)
    assert c[0].tolist() == top.tolist() and c[2].tolist() == top.tolist()
    assert c[1].tolist() == bottom.tolist() and c[3].tolist() == bottom.tolist() and c[4].tolist() == bottom.tolist()
    assert c[5].tolist() not in (top.tolist(), bottom.tolist())
    # a quad picture of a plane seen head-on with all SJ = 1 shows the top colour, Lambert-shaded
    x, y = np.meshgrid(np.arange(5.0), np.arange(5.0))
    Vq = np.stack([x.ravel(), y.ravel(), np.zeros(25)], 1)
    i, j = np.meshgrid(np.arange(4), np.arange(4))
    a = (j * 5 + i).ravel()
    Q = np.stack([a, a + 1, a + 6, a + 5], 1)
    cam = front_camera([2.0, 2.0, 0.0], dist=8.0)
    img = P.quad_picture(Vq, Q, views=[cam], face_values=np.ones(16))
    assert img.shape[0] == 136 and img.shape[1] > 136  # colour bar on the right
    tile = img[4:132, 4:132].astype(int)
    uv, _ = cam.project(np.array([[0.5, 0.5, 0.0]]))
    px = tile[int(round(uv[0, 1])), int(round(uv[0, 0]))]
    ray = np.array([0.5, 0.5, 0.0]) - cam.position
    lam = 0.3 + 0.7 * abs(ray[2]) / np.linalg.norm(ray)
    assert np.abs(px - top * lam).max() <= 2
    # edges are drawn: dark pixels on the projected grid lines
    uv, _ = cam.project(np.array([[2.0, 0.5, 0.0]]))
    assert tile[int(round(uv[0, 1])), int(round(uv[0, 0]))].sum() < 300
    plain = P.quad_picture(Vq, Q, views=[cam])
    assert plain.shape == (136, 136, 3)


def test_checkerboard_alternates_integer_cells():
    V, F = plane(8, 2.0)
    uv = V[:, :2][F]  # parameter = position: cells of size 1
    cam = front_camera([1.0, 1.0, 0.0])
    img = P.checkerboard_picture(V, F, uv, views=[cam], colors=((250, 250, 250), (0, 0, 200)))
    tile = img[4:132, 4:132].astype(int)
    pts = np.array([[0.5, 0.5, 0], [1.5, 0.5, 0], [0.5, 1.5, 0], [1.5, 1.5, 0.0]])
    uvp, _ = cam.project(pts)
    px = tile[np.rint(uvp[:, 1]).astype(int), np.rint(uvp[:, 0]).astype(int)]
    assert np.abs(px[0] - 250).max() <= 2 and np.abs(px[3] - 250).max() <= 2
    assert np.abs(px[1] - [0, 0, 200]).max() <= 2 and np.abs(px[2] - [0, 0, 200]).max() <= 2
    with pytest.raises(ValueError, match="corner_uv"):
        P.checkerboard_picture(V, F, uv[:, :2], views=[cam])


def test_view_grid_tiles_and_labels():
    a = np.full((10, 20, 3), 100, np.uint8)
    b = np.full((12, 8, 3), 50, np.uint8)
    g = P.view_grid([a, b, a], cols=2, pad=2)
    assert g.shape == (2 * (12 + 2) + 2, 2 * (20 + 2) + 2, 3) and g.dtype == np.uint8
    assert np.all(g[2:12, 2:22] == 100)
    big = np.full((100, 200, 3), 200, np.uint8)
    labelled = P.view_grid([big], ["front"])
    assert (labelled[4:104, 4:204].astype(int).sum(2) < 100).any()  # dark label text
    with pytest.raises(ValueError):
        P.view_grid([])


def test_save_png_is_atomic_and_round_trips(tmp_path):
    from PIL import Image

    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (17, 23, 3), dtype=np.uint8)
    path = tmp_path / "out" / "pic.png"
    save_png(path, img)
    with Image.open(path) as im:
        back = np.asarray(im.convert("RGB"))
    assert np.array_equal(back, img)
    grey = rng.integers(0, 256, (5, 6), dtype=np.uint8)
    save_png(tmp_path / "grey.png", grey)
    with Image.open(tmp_path / "grey.png") as im:
        assert np.array_equal(np.asarray(im), grey)
    with pytest.raises(ValueError, match="uint8"):
        save_png(tmp_path / "bad.png", img.astype(np.float32))
    names = os.listdir(tmp_path) + os.listdir(tmp_path / "out")
    assert not [n for n in names if n.endswith(".tmp")]
    assert "bad.png" not in names


def test_hsv_wheel_and_coolwarm_without_matplotlib():
    from crosslift.viz.colors import colormap, hsv_to_rgb

    # primaries and secondaries of the hexcone at hue k/6
    hsv = np.stack([np.arange(6) / 6, np.ones(6), np.ones(6)], axis=1)
    expect = [[1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [1, 0, 1]]
    assert np.allclose(hsv_to_rgb(hsv), expect)
    assert np.allclose(hsv_to_rgb([[0.3, 0.0, 0.5]]), [[0.5, 0.5, 0.5]])  # no saturation: grey
    c = colormap(np.linspace(0, 1, 101))
    warm = c[:, 0] - c[:, 2]  # diverging: cool (blue) below the middle, warm (red) above
    assert np.all(warm[:49] < 0) and np.all(warm[52:] > 0)
    assert np.ptp(c[50]) < 0.01  # a neutral grey in the middle
    assert np.all((c >= 0) & (c <= 1))


def test_relative_log_areas_of_a_grid_with_one_row_doubled():
    from crosslift.viz.pictures import AREA_SCALE, quad_pictures, relative_log_areas

    x, y = np.meshgrid(np.arange(5.0), np.r_[0.0, 2.0, 3.0, 4.0, 5.0])
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i, j = np.meshgrid(np.arange(4), np.arange(4))
    a = (j * 5 + i).ravel()
    Q = np.stack([a, a + 1, a + 6, a + 5], axis=1)
    r = relative_log_areas(V, Q)
    # the median quad has area 1: the bottom row's (area 2) is one doubling above it
    assert np.allclose(r[:4], 1.0) and np.allclose(r[4:], 0.0)
    plain, area = quad_pictures(V, Q, [None, r], views=1, resolution=64, scales=[None, AREA_SCALE])
    assert area.shape[0] == plain.shape[0] and area.shape[1] > plain.shape[1]  # the colour bar
