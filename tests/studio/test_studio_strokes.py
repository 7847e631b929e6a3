"""The studio's strokes document and rasterizer, and the hatching of geometric priors (no browser)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from studio_helpers import cylinder_obj

from crosslift.errors import InputError
from crosslift.studio.strokes import (
    BACKGROUND,
    INK,
    SURFACE,
    plain_image,
    polyline_coverage,
    rasterize_view,
    validate_document,
)

VIEWS = ["left", "right", "front", "back", "top", "bottom"]


def test_studio_coverage_is_the_distance_ramp_of_a_round_capped_line():
    # a horizontal line v = 10 from u = 5 to u = 25, 4 px wide: coverage clip(2.5 - d, 0, 1)
    cov = polyline_coverage([[5, 10], [25, 10]], 4.0, (21, 31))
    for dv, want in ((0, 1.0), (1, 1.0), (2, 0.5), (3, 0.0)):
        assert cov[10 + dv, 15] == pytest.approx(want)
        assert cov[10 - dv, 15] == pytest.approx(want)
    # round cap: at the end point the ramp is radial
    assert cov[10, 27] == pytest.approx(0.5)
    assert cov[12, 27] == pytest.approx(np.clip(2.5 - np.hypot(2, 2), 0, 1))
    # a single point is a dot, symmetric about its centre
    dot = polyline_coverage([[7, 7]], 5.0, (15, 15))
    assert np.allclose(dot, dot[::-1, :]) and np.allclose(dot, dot.T)
    assert dot[7, 7] == 1.0 and dot[7, 11] == 0.0


def test_studio_rasterize_pen_erase_clear_base():
    mask = np.zeros((40, 40), bool)
    mask[5:35, 5:35] = True
    pen = {"mode": "pen", "width": 3.0, "points": [[10.0, 20.0], [30.0, 20.0]]}
    img = rasterize_view([pen], mask)
    assert img.shape == (40, 40, 3) and img.dtype == np.uint8
    assert img[20, 20, 0] == INK and img[25, 20, 0] == SURFACE and img[0, 0, 0] == BACKGROUND
    erase = {"mode": "erase", "width": 5.0, "points": [[15.0, 20.0], [25.0, 20.0]]}
    img = rasterize_view([pen, erase], mask)
    assert img[20, 20, 0] == SURFACE and img[20, 11, 0] == INK
    # clear: the blank image, whatever came before
    cleared = rasterize_view([pen, erase, {"mode": "base", "prior": None}], mask)
    assert np.array_equal(cleared[..., 0], plain_image(mask).astype(np.uint8))
    # a prior's image as the base, drawn over
    base = np.full((40, 40, 3), 90, np.uint8)
    img = rasterize_view([{"mode": "base", "prior": "x"}, pen], mask, base_image=lambda name: base)
    assert img[0, 0, 0] == 90 and img[20, 20, 0] == INK
    with pytest.raises(InputError, match="no guidance image of prior 'x'"):
        rasterize_view([{"mode": "base", "prior": "x"}], mask)
    # deterministic: the same document gives the same pixels
    assert np.array_equal(rasterize_view([pen, erase], mask), rasterize_view([pen, erase], mask))


@pytest.mark.parametrize("doc, message", [
    ({"views": {"side": []}}, "unknown view 'side'"),
    ({"views": {"front": [{"mode": "brush"}]}}, "needs a mode"),
    ({"views": {"front": [{"mode": "pen", "width": 0.1, "points": [[1, 1]]}]}}, "width must be"),
    ({"views": {"front": [{"mode": "pen", "width": 3, "points": [[1, float("nan")]]}]}}, "finite number"),
    ({"views": {"front": [{"mode": "pen", "width": 3, "points": []}]}}, "non-empty list"),
    ({"views": {"front": [{"mode": "base", "prior": "nope"}]}}, "unknown prior"),
    ([1, 2], "expected an object"),
])
def test_studio_strokes_document_errors(doc, message):
    with pytest.raises(InputError, match=message):
        validate_document(doc, VIEWS, priors=["curvature"])


def test_studio_document_normalized():
    doc = validate_document({"views": {"front": [{"mode": "pen", "width": 2, "points": [[1, 2]], "extra": 1}]}},
                            VIEWS)
    assert doc["views"]["front"] == [{"mode": "pen", "width": 2.0, "points": [[1.0, 2.0]]}]
    assert set(doc["views"]) == set(VIEWS) and doc["views"]["top"] == []


@pytest.fixture(scope="module")
def cylinder_views(tmp_path_factory):
    """``crosslift render`` of the cylinder at 96 px: the folder the images prior reads."""
    from crosslift.cli import main

    d = tmp_path_factory.mktemp("studio_strokes")
    mesh = cylinder_obj(d / "cylinder.obj")
    assert main(["render", mesh, "-o", str(d / "views"), "--resolution", "96"]) == 0
    return mesh, d / "views"


def test_studio_strokes_round_trip_through_images_prior(cylinder_views):
    """Rasterized strokes are what ``--prior images`` reads, and a straight stroke reads back
    as its own direction."""
    from crosslift.field.directions import extract_directions
    from crosslift.io.images import save_png
    from crosslift.mesh.load import load_mesh
    from crosslift.pipeline import FieldOptions, render_stage
    from crosslift.priors.images import ImagesPrior

    mesh_path, views = cylinder_views
    render = render_stage(load_mesh(mesh_path), FieldOptions(resolution=96))
    angle = np.deg2rad(25.0)
    made = {}
    for v in render.views:
        mask = v.raster.face_id >= 0
        ops = []
        for k in range(-4, 5):  # parallel lines at 25 degrees, 9 px apart
            c = np.array([48.0, 48.0]) + 9 * k * np.array([-np.sin(angle), np.cos(angle)])
            d = 60 * np.array([np.cos(angle), np.sin(angle)])
            ops.append({"mode": "pen", "width": 2.5, "points": [list(c - d), list(c + d)]})
        made[v.name] = rasterize_view(ops, mask)
        save_png(os.path.join(views, f"{v.name}_guidance.png"), made[v.name])
    g = ImagesPrior(views).guidance(render.views)
    for img, k in zip(g.images, g.view):
        assert np.array_equal(img, made[render.views[k].name])
    front = render.views[[v.name for v in render.views].index("front")]
    d = extract_directions(made["front"], front.raster.mask, front.raster.depth, front.camera.fx)
    assert d.counts["kept"] > 300
    z = (d.directions[d.mask] * np.exp(-1j * angle)) ** 2  # a line has no sign: compare doubled angles
    # per pixel the Scharr gradients of a thin anti-aliased line scatter by a few degrees, and
    # their mean leans towards the nearer image axis (measured 2.1 deg at 25 deg here, 1.8 deg on a
    # 256 px image without a mask, 0 at 45 deg); the field solve averages over many pixels
    assert np.rad2deg(np.median(np.abs(np.angle(z)) / 2)) < 5.0
    assert np.rad2deg(abs(np.angle(z.mean())) / 2) < 3.0


def test_studio_hatching_reads_back_as_its_field(cylinder_views):
    """The curvature field drawn as hatching gives the field's own screen directions back."""
    from crosslift.core.geometry import face_normals
    from crosslift.field.directions import extract_directions
    from crosslift.mesh.load import load_mesh
    from crosslift.pipeline import FieldOptions, geometric_field, render_stage
    from crosslift.studio.hatching import hatching_image, image_directions

    mesh = load_mesh(cylinder_views[0])
    opts = FieldOptions(resolution=96)
    fr = geometric_field(mesh, "curvature", opts)
    normals = face_normals(mesh.V, mesh.F)
    view = render_stage(mesh, opts).views[2]
    assert view.name == "front"
    img = hatching_image(view.raster, fr.face_dirs, normals, spacing=10)
    d = extract_directions(img, view.raster.mask, view.raster.depth, view.camera.fx)
    assert d.counts["kept"] > 300
    want = image_directions(view.raster, fr.face_dirs, normals)[..., 0][d.mask]
    err = np.abs(np.angle((d.directions[d.mask] / want) ** 4)) / 4  # 4-RoSy: modulo 90 degrees
    assert np.rad2deg(err).mean() < 5.0



def test_studio_surface_stroke_goes_to_the_views_that_see_it(tmp_path):
    """A ring around the cylinder's side, drawn in 3D: each side view gets the half that faces
    it, never the half behind the surface; the caps' views see it edge-on at most."""
    from crosslift.mesh.load import load_mesh
    from crosslift.pipeline import FieldOptions, render_stage
    from crosslift.studio.strokes import surface_stroke_ops

    mesh = load_mesh(cylinder_obj(tmp_path / "c.obj", sections=48, rings=6))
    render = render_stage(mesh, FieldOptions(resolution=96).validate())
    rasters = {v.name: v.raster for v in render.views}
    t = np.linspace(-np.pi, np.pi, 361)
    ring = np.stack([np.cos(t), np.full_like(t, 0.3), np.sin(t)], axis=1) * [0.999, 1, 0.999]
    ops = surface_stroke_ops(ring, 3.0, rasters)
    for name in ("left", "right", "front", "back"):
        cam = rasters[name].camera
        facing = np.einsum("kd,kd->k", ring * [1, 0, 1], cam.position - ring) > 0
        drawn = sum(len(op["points"]) for op in ops[name])
        assert 0.6 * facing.sum() <= drawn <= facing.sum() + 2, (name, drawn, facing.sum())
        assert all(op["mode"] == "pen" and op["width"] == 3.0 for op in ops[name])
    assert sum(len(op["points"]) for op in ops.get("top", [])) < 0.5 * len(ring)
