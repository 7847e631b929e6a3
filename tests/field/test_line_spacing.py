"""field.line_spacing: the spacing of parallel lines, from the image alone."""

import cv2
import numpy as np
import pytest

from crosslift.errors import InputError
from crosslift.field.directions import extract_directions
from crosslift.field.line_spacing import line_spacing, resolved_spacing
from crosslift.pipeline import line_scales
from crosslift.views.cameras import Camera, canonical_views, scaled_camera


def lines_image(period, width=2.0, angle=0.5, grid=False, N=256, ss=4):
    """Dark anti-aliased lines (stripes, or a grid) of a known spacing on light grey."""
    y, x = np.mgrid[0:N * ss, 0:N * ss] / ss
    u = np.cos(angle) * x + np.sin(angle) * y
    v = -np.sin(angle) * x + np.cos(angle) * y
    d = np.abs((u / period + 0.5) % 1 - 0.5) * period
    if grid:
        d = np.minimum(d, np.abs((v / period + 0.5) % 1 - 0.5) * period)
    a = cv2.resize((d < width / 2).astype(np.float32), (N, N), interpolation=cv2.INTER_AREA)
    return np.repeat((255 * 0.85 * (1 - a)).astype(np.uint8)[..., None], 3, axis=2)


@pytest.mark.parametrize("period", [3.0, 5.0, 7.5, 12.0, 20.0])
@pytest.mark.parametrize("grid", [False, True])
def test_recovers_the_period_of_synthetic_stripes_and_grids(period, grid):
    ls = line_spacing(lines_image(period, grid=grid))
    assert len(ls.spacing) > 0.8 * ls.tiles
    assert np.median(ls.spacing) == pytest.approx(period, rel=0.05)
    assert ls.densest(0.1) == pytest.approx(period, rel=0.06)


def test_no_lines_no_spacing():
    flat = np.full((128, 128, 3), 200, np.uint8)
    assert line_spacing(flat).densest() is None
    one = flat.copy()
    cv2.line(one, (0, 64), (127, 70), (20, 20, 20), 2)  # a single line repeats nowhere
    assert line_spacing(one).densest() is None
    # lines further apart than half a tile are resolved anyway: not reported
    assert line_spacing(lines_image(45.0)).densest() is None


def test_mask_limits_the_tiles():
    img = lines_image(6.0)
    mask = np.zeros(img.shape[:2], bool)
    mask[:128, :128] = True
    ls = line_spacing(img, mask)
    assert ls.tiles == 4 and np.all(ls.centers < 128)
    with pytest.raises(ValueError, match="mask"):
        line_spacing(img, mask[:10])


def test_resolved_spacing_is_where_the_filters_start_keeping_pixels():
    # the measured threshold: below it the 11 x 11 structure tensor sees two lines at once
    need = resolved_spacing(11)
    kept = {p: extract_directions(lines_image(p, width=2.5, grid=True)).mask.mean() for p in (7.0, need, 14.0)}
    assert kept[7.0] < 0.02 and kept[need] > 0.2 and kept[14.0] > 0.2


def test_line_scales_meet_the_need_within_the_cap():
    sizes = [(100, 100)] * 3
    scales, capped = line_scales(sizes, [5.0, None, 20.0], 10.0, 4.0, 10 ** 9)
    assert scales == [2.0, 1.0, 1.0] and not capped
    scales, _ = line_scales(sizes, [1.0, None, None], 10.0, 4.0, 10 ** 9)
    assert scales[0] == 4.0  # at most max_scale
    scales, capped = line_scales(sizes, [5.0, 5.0, None], 10.0, 4.0, 50_000)
    total = sum(w * h * s * s for (w, h), s in zip(sizes, scales))
    assert capped and total <= 50_000 and total > 49_000 and scales[0] == scales[1] > 1


def test_scaled_camera_keeps_the_projection():
    cam = canonical_views(np.array([[0, 0, 0], [1, 1, 1.0]]), 64)[2]
    big = scaled_camera(cam, 2.5)
    assert (big.width, big.height) == (160, 160)
    p = np.array([[0.3, 0.6, 0.9], [0.5, 0.5, 0.5]])
    uv, _ = cam.project(p)
    uv2, _ = big.project(p)
    # pixel centres: u maps to (u + 0.5) k - 0.5
    np.testing.assert_allclose(uv2, (uv + 0.5) * 2.5 - 0.5, atol=1e-9)
    assert isinstance(big, Camera) and big.name == cam.name


def test_refine_lines_rerenders_only_the_dense_view_and_keeps_the_order():
    import trimesh
    from synthetic import grid_image

    from crosslift.priors.base import Guidance, Prior

    class Grid(Prior):
        """Lines of constant world width 0.03 (~2.5 px at 192 px) along x and y, period 0.1 in
        the front view (~8 px: too dense) and 0.5 elsewhere; redrawn at any resolution."""

        name = "grid"

        def guidance(self, views, out_dir=None):
            imgs = []
            for v in views:
                per = 0.1 if v.name == "front" else 0.5
                p = v.raster.position
                imgs.append(grid_image(v.raster.mask, p[..., 0], p[..., 1], per, width=0.03 / per))
            return Guidance(imgs, list(range(len(views))), {"prior": self.name})

    from crosslift.mesh.load import from_arrays
    from crosslift.pipeline import FieldOptions, compute_field

    s = trimesh.creation.icosphere(3)
    mesh = from_arrays(np.asarray(s.vertices), np.asarray(s.faces))
    prior = Grid()
    stages = {}
    # the refinement alone (its close-ups of what stays dense: test_dense_closeups_...)
    fr = compute_field(mesh, prior, FieldOptions(resolution=192, refine_lines=True, dense_closeups=0), stages=stages)
    refined = fr.diagnostics["line_spacing"]["refined"]
    assert list(refined["scales"]) == ["front"] and refined["scales"]["front"] > 1.05
    front = [r for r in fr.diagnostics["line_spacing"]["views"] if r["view"] == "front"][0]
    assert 6 < front["spacing_px"] < 10
    r = stages["render"]
    names = ["left", "right", "front", "back", "top", "bottom"]
    assert [v.name for v in r.views] == [c.name for c in r.cameras] == names
    sizes = {v.name: v.raster.face_id.shape[0] for v in r.views}
    assert sizes["front"] > 192 and all(sizes[n] == 192 for n in sizes if n != "front")
    assert [row["view"] for row in fr.diagnostics["views"]] == [c.name for c in r.cameras]
    # by default ("auto") only a prior whose redraw is a render refines: this one does not say so
    for opts in (FieldOptions(resolution=192), FieldOptions(resolution=192, refine_lines=False)):
        fr0 = compute_field(mesh, prior, opts)
        spacing = fr0.diagnostics["line_spacing"]
        assert spacing["dense"] == ["front"] and "refined" not in spacing
    prior.cheap_redraw = True
    fr1 = compute_field(mesh, prior, FieldOptions(resolution=192))
    assert list(fr1.diagnostics["line_spacing"]["refined"]["scales"]) == ["front"]
    fr2 = compute_field(mesh, prior, FieldOptions(resolution=192, refine_lines=False))
    assert "refined" not in fr2.diagnostics["line_spacing"]
    with pytest.raises(InputError, match="refine_lines"):
        FieldOptions(refine_lines="sometimes").validate()


def test_spacing_map_paints_each_tile_and_fills_the_rest_from_the_nearest():
    from crosslift.field.line_spacing import spacing_map

    img = lines_image(6.0, N=256)
    img[:, 128:] = lines_image(16.0, N=256)[:, 128:]  # dense left half, sparse right half
    sm = spacing_map(line_spacing(img), img.shape[:2])
    assert sm.shape == (256, 256)
    assert np.median(sm[:, :128]) == pytest.approx(6.0, rel=0.06)
    assert np.median(sm[:, 128:]) == pytest.approx(16.0, rel=0.06)
    # no tile with lines: infinite spacing everywhere (the standard window)
    assert np.isinf(spacing_map(line_spacing(np.full((128, 128, 3), 200, np.uint8)), (128, 128))).all()
    # an examined tile without a repeat (a flat quarter) is resolved; one with too little surface
    # (masked out) takes its neighbour's spacing
    img2 = lines_image(6.0, N=128)
    img2[:64, :64] = 200
    sm2 = spacing_map(line_spacing(img2), (128, 128))
    assert np.isinf(sm2[:64, :64]).all() and np.median(sm2[64:, 64:]) == pytest.approx(6.0, rel=0.06)
    mask = np.ones((128, 128), bool)
    mask[:64, :64] = False
    sm3 = spacing_map(line_spacing(lines_image(6.0, N=128), mask), (128, 128))
    assert np.isfinite(sm3).all() and np.median(sm3[:64, :64]) == pytest.approx(6.0, rel=0.06)


@pytest.mark.parametrize("period", [5.0, 6.0, 7.0])
def test_fine_window_keeps_dense_grid_directions_and_they_follow_the_lines(period):
    angle = 0.5
    img = lines_image(period, width=1.5, angle=angle, grid=True)
    dense = np.ones(img.shape[:2], bool)
    coarse = extract_directions(img)
    fine = extract_directions(img, fine_window=5, dense=dense)
    assert coarse.mask.mean() < 0.01  # the 11 px window drops nearly everything at these spacings
    assert fine.mask.mean() > 0.1
    # the kept directions lie along one of the two line families: 4-RoSy angle to the grid small
    # (about 3 degrees: the pixelation of 1.5 px lines; the same with the 11 px window at 8 px)
    d = fine.directions[fine.mask]
    err = np.degrees(np.abs(np.angle(d**4 * np.exp(-4j * angle)))) / 4
    assert np.median(err) < 5.0
    # only the dense pixels change
    half = dense.copy()
    half[:, 128:] = False
    part = extract_directions(img, fine_window=5, dense=half)
    np.testing.assert_array_equal(part.mask[:, 133:], coarse.mask[:, 133:])
    np.testing.assert_array_equal(part.mask[:, :123], fine.mask[:, :123])
    with pytest.raises(ValueError, match="dense"):
        extract_directions(img, fine_window=5, dense=dense[:10])


def test_dense_closeups_frame_the_dense_region_so_that_its_lines_are_resolved():
    import trimesh
    from synthetic import grid_image

    from crosslift.field.line_spacing import line_spacing
    from crosslift.mesh.load import from_arrays
    from crosslift.pipeline import FieldOptions, compute_field
    from crosslift.priors.base import Guidance, Prior

    class Dense(Prior):
        """Lines 0.04 apart (about 3 px at 192 px) where x < -0.5, 0.5 apart elsewhere."""

        name = "dense"
        cheap_redraw = True

        def guidance(self, views, out_dir=None):
            imgs = []
            for v in views:
                p = v.raster.position
                dense = v.raster.mask & (p[..., 0] < -0.5)
                a = grid_image(v.raster.mask & ~dense, p[..., 0], p[..., 1], 0.5, width=0.04)
                b = grid_image(dense, p[..., 0], p[..., 1], 0.04, width=0.3)
                imgs.append(np.where(dense[..., None], b, a))
            return Guidance(imgs, list(range(len(views))), {"prior": self.name})

    s = trimesh.creation.icosphere(3)
    mesh = from_arrays(np.asarray(s.vertices), np.asarray(s.faces))
    stages = {}
    opts = FieldOptions(resolution=192, max_line_scale=1.0, dense_closeups=2)
    fr = compute_field(mesh, Dense(), opts, stages=stages)
    rec = fr.diagnostics["line_spacing"]["closeups"]
    assert rec["dense_area"] > 0.1 and 1 <= len(rec["closeups"]) <= 2
    r = stages["render"]
    names = [c.name for c in r.cameras]
    assert names[:6] == ["left", "right", "front", "back", "top", "bottom"] and names[6] == "dense00"
    # it looks at the dense side: the centre of its image is there
    view = r.views[6]
    assert view.raster.position[96, 96, 0] < -0.5
    # in the close-up the dense lines are about the resolved spacing apart (10 px), not 3
    img = stages["guidance"].images[stages["guidance"].view.index(6)]
    sp = line_spacing(img, view.raster.mask & (view.raster.position[..., 0] < -0.5)).spacing
    assert len(sp) and np.median(sp) > 7.0
    # off: no close-ups
    fr0 = compute_field(mesh, Dense(), FieldOptions(resolution=192, max_line_scale=1.0, dense_closeups=0))
    assert "closeups" not in fr0.diagnostics["line_spacing"]
    assert len(fr0.diagnostics["views"]) == 6
