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
