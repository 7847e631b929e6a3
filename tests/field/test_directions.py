import numpy as np
import pytest

from crosslift.field.directions import contour_mask, extract_directions


def _line_image(H=64, W=64, vertical=True, col=32):
    img = np.full((H, W), 220.0)
    if vertical:
        img[:, col - 1:col + 2] = 20
    else:
        img[col - 1:col + 2, :] = 20
    return np.repeat(img[..., None], 3, 2).astype(np.uint8)


def test_vertical_line_gives_vertical_directions():
    d = extract_directions(_line_image(vertical=True), silhouette_px=0)
    assert d.mask.sum() > 50
    # along the line: du ~ 0, |dv| ~ 1 (pixel axes, v down)
    ang = np.angle(d.directions[d.mask] ** 2)  # 2-RoSy: +-i -> -1
    assert np.allclose(np.abs(ang), np.pi, atol=1e-6)
    # kept pixels hug the line
    cols = np.nonzero(d.mask)[1]
    assert cols.min() >= 28 and cols.max() <= 36


def test_horizontal_line_gives_horizontal_directions():
    d = extract_directions(_line_image(vertical=False), silhouette_px=0)
    assert np.allclose(np.abs(d.directions[d.mask].real), 1, atol=1e-6)


def test_crossing_is_removed_by_coherence():
    img = np.minimum(_line_image(vertical=True), _line_image(vertical=False))
    d = extract_directions(img, silhouette_px=0)
    d_nocoh = extract_directions(img, coherence_threshold=0.0, silhouette_px=0)
    near = np.zeros(d.mask.shape, bool)
    near[29:36, 29:36] = True
    assert (d_nocoh.mask & near).sum() > (d.mask & near).sum()
    # what survives is axis aligned (the averaged diagonal directions at the crossing are gone)
    z4 = d.directions[d.mask] ** 4
    assert np.all(np.real(z4) > 0.9)


def test_blank_image_keeps_nothing():
    d = extract_directions(np.full((32, 32, 3), 255, np.uint8))
    assert d.mask.sum() == 0 and d.counts["kept"] == 0


def test_magnitude_threshold_is_relative_to_image_max():
    img = _line_image().astype(float)
    faint = img.copy()
    faint[:, 10] = 150  # a fainter extra line (about a third of the contrast)
    a = extract_directions(faint.astype(np.uint8), silhouette_px=0, magnitude_threshold=0.12)
    b = extract_directions(faint.astype(np.uint8), silhouette_px=0, magnitude_threshold=0.5)
    assert a.mask[:, 8:13].sum() > 0 and b.mask[:, 8:13].sum() == 0


def test_only_pixels_on_the_mesh_are_kept_and_contours_dropped():
    img = _line_image()
    hit = np.zeros((64, 64), bool)
    hit[:, :40] = True
    d = extract_directions(img, hit=hit, silhouette_px=0)
    assert not d.mask[:, 40:].any()
    # a silhouette right on the line removes it
    hit2 = np.zeros((64, 64), bool)
    hit2[:, :32] = True
    c = contour_mask(hit2, None, None, silhouette_px=3)
    assert c[:, 29:35].all() and not c[:, :25].any()
    d2 = extract_directions(img, hit=hit2, silhouette_px=3)
    assert d2.mask.sum() == 0


def test_depth_jump_is_a_contour():
    hit = np.ones((32, 32), bool)
    depth = np.full((32, 32), 10.0)
    depth[:, 16:] = 20.0  # occlusion step
    c = contour_mask(hit, depth, fx=100.0, silhouette_px=1)
    assert c[:, 15:17].all() and not c[:, :14].any()
    smooth = 10.0 + 0.01 * np.arange(32)[None, :].repeat(32, 0)  # a tilted plane
    assert not contour_mask(hit, smooth, fx=100.0, silhouette_px=1)[2:-2, 2:-2].any()


def test_wrong_size_is_an_image_error():
    from crosslift.errors import ImageError

    with pytest.raises(ImageError, match="expected|view is"):
        extract_directions(np.zeros((10, 10, 3), np.uint8), hit=np.ones((12, 12), bool))


def _two_families(share_a, angle_b_deg, shape=(64, 64)):
    """ImageDirections of two interleaved line families: direction 0 on ``share_a`` of the
    columns, ``angle_b_deg`` on the rest."""
    from crosslift.field.directions import ImageDirections

    H, W = shape
    period = 8
    col = np.arange(W) % period
    a = np.broadcast_to(col < round(share_a * period), (H, W))
    d = np.where(a, 1.0 + 0j, np.exp(1j * np.radians(angle_b_deg)))
    mask = np.ones((H, W), bool)
    return ImageDirections(mask, d, np.ones((H, W)), np.ones((H, W)), {})


def test_family_weights_put_a_sheared_grid_on_its_bisector():
    from crosslift.field.directions import family_weights

    dirs = _two_families(0.75, 70.0)  # three pixels of the 0-degree family for one of the 70-degree one
    p = dirs.directions**4
    inner = (slice(16, 48), slice(16, 48))
    plain = np.degrees(np.angle(p[inner].mean())) / 4
    w = family_weights(dirs, sigma=4.0)
    balanced = np.degrees(np.angle((w * p)[inner].mean())) / 4
    # the bisector of lines at 0 and 70 degrees as a cross: -10 (80) degrees, 10 from each
    assert balanced == pytest.approx(-10.0, abs=0.5)
    assert abs(plain - -10.0) > 3.0
    # both families weigh the same after the weights
    fam_a = np.broadcast_to((np.arange(64) % 8) < 6, (64, 64))[inner]
    wa, wb = w[inner][fam_a].sum(), w[inner][~fam_a].sum()
    assert wa == pytest.approx(wb, rel=0.05)


def test_family_weights_leave_one_noisy_family_alone():
    from crosslift.field.directions import ImageDirections, family_weights

    rng = np.random.default_rng(0)
    d = np.exp(1j * np.radians(20.0 + rng.normal(0, 3.0, (64, 64))))
    dirs = ImageDirections(np.ones((64, 64), bool), d, np.ones((64, 64)), np.ones((64, 64)), {})
    w = family_weights(dirs, sigma=6.0)
    p = d**4
    assert np.degrees(np.angle((w * p).mean())) / 4 == pytest.approx(20.0, abs=0.3)
    assert np.all(w[~dirs.mask] == 0) and 0.7 < np.median(w) < 1.3
    empty = ImageDirections(np.zeros((8, 8), bool), np.zeros((8, 8), complex), np.zeros((8, 8)), np.zeros((8, 8)), {})
    assert not family_weights(empty).any()
