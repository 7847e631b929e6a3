import warnings

import numpy as np
import pytest
import trimesh
from synthetic import CoordinateGridPrior, cylinder_coords, render_views_simple

from crosslift.core.geometry import directions_to_power
from crosslift.field.power_field import rosy_angle_difference
from crosslift.mesh.load import from_arrays
from crosslift.pipeline import FieldOptions, compute_field
from crosslift.views.cameras import canonical_views


@pytest.fixture(scope="module")
def cylinder():
    c = trimesh.creation.cylinder(radius=1, height=4, sections=48).subdivide()
    return from_arrays(c.vertices, c.faces)


def _axial_error(mesh, power, side_only=True):
    ref = directions_to_power(mesh.V, mesh.F, np.tile([0, 0, 1.0], (len(mesh.F), 1)))
    err = np.degrees(rosy_angle_difference(power, ref))
    side = np.abs(mesh.V[mesh.F].mean(1)[:, 2]) < 1.9
    return err[side] if side_only else err


def _field(mesh, prior, res=160, views=6, **kw):
    opts = FieldOptions(views=views, resolution=res, up="z", **kw)
    cams = canonical_views(mesh.V, res, up=(0, 0, 1.0))[:views]
    stages = {"render": render_views_simple(mesh.V, mesh.F, cams)}
    return compute_field(mesh, prior, opts, stages=stages), stages


def test_plane_with_stripes_recovers_the_stripe_direction():
    mesh = _plane()
    F = mesh.F
    theta = np.deg2rad(25.0)
    prior = CoordinateGridPrior(lambda P: (P[..., 0], P[..., 1]), 0.25, angles={"top": theta})
    fr, _ = _field(mesh, prior, views=5)  # 'top' looks down +z onto the plane
    ref = directions_to_power(mesh.V, mesh.F, np.tile([np.cos(theta), -np.sin(theta), 0], (len(F), 1)))
    ref2 = directions_to_power(mesh.V, mesh.F, np.tile([np.cos(theta), np.sin(theta), 0], (len(F), 1)))
    err = np.minimum(np.degrees(rosy_angle_difference(fr.power, ref)),
                     np.degrees(rosy_angle_difference(fr.power, ref2)))
    assert np.median(err) < 2.0 and np.percentile(err, 90) < 4.0


def test_cylinder_grid_gives_the_axial_field(cylinder):
    fr, _ = _field(cylinder, CoordinateGridPrior(cylinder_coords(), 0.35))
    err = _axial_error(cylinder, fr.power)
    assert np.mean(err) < 2.0 and np.percentile(err, 95) < 5.0
    assert np.allclose(np.abs(fr.power), 1)
    assert fr.indices.sum() == pytest.approx(2.0)  # Poincare-Hopf on the closed cylinder


def test_faces_no_view_sees_still_get_a_unit_cross(cylinder):
    # only the left and right views: the front and back strips of the cylinder are unseen
    fr, stages = _field(cylinder, CoordinateGridPrior(cylinder_coords(), 0.35), views=2)
    vis = np.zeros(len(cylinder.F), bool)
    for v in stages["render"].views:
        vis |= v.raster.visible_faces(len(cylinder.F))
    assert (~vis).sum() > 50
    assert np.allclose(np.abs(fr.power), 1)
    err = _axial_error(cylinder, fr.power, side_only=False)
    side = np.abs(cylinder.V[cylinder.F].mean(1)[:, 2]) < 1.9
    assert np.median(err[~vis & side]) < 5.0  # smoothness carries the axial field around


def test_blank_guidance_warns_and_falls_back_to_smooth(cylinder):
    with pytest.warns(RuntimeWarning, match="no usable directions"):
        fr, _ = _field(cylinder, CoordinateGridPrior(cylinder_coords(), 0.35, blank=True), views=2)
    assert fr.diagnostics["fallback"] == "smooth"
    assert np.allclose(np.abs(fr.power), 1)


def _plane(n=24):
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    V = np.stack([x.ravel(), y.ravel(), 0 * x.ravel()], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return from_arrays(V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]))


def test_each_view_counts_equally_in_two_stage_but_density_dominates_single_solve():
    """Paper Fig. "Interpolation Ablation": two views at the same angle to a plane disagree by
    +-20 degrees; one draws a 3x denser grid. Two-stage: the views count equally (result near the
    middle); one solve over all pixels: the dense view dominates."""
    from crosslift.views.cameras import Camera, look_at

    mesh = _plane()
    cams = [Camera(name, 128, 128, 110, 110, 63.5, 63.5, look_at(eye, [0, 0, 0], [0, 1, 0]))
            for name, eye in (("a", [-1.6, 0, 2.4]), ("b", [1.6, 0, 2.4]))]
    stages = {"render": render_views_simple(mesh.V, mesh.F, cams)}
    prior = CoordinateGridPrior(lambda P: (P[..., 0], P[..., 1]), 0.45,
                                angles={"a": np.deg2rad(20), "b": np.deg2rad(-20)}, periods={"a": 0.15})

    def mean_angle(interp):
        opts = FieldOptions(views=2, resolution=128, interpolation=interp, silhouette_px=0)
        fr = compute_field(mesh, prior, opts, stages=dict(stages))
        ref = directions_to_power(mesh.V, mesh.F, np.tile([1.0, 0, 0], (len(mesh.F), 1)))
        return np.degrees(np.angle(np.mean(fr.power * np.conj(ref))) / 4)

    two, single = mean_angle("two-stage"), mean_angle("single")
    print("two-stage", two, "single", single)
    assert 0 < single and abs(two) < 0.6 * abs(single)


def test_ransac_drops_an_inconsistent_view(cylinder):
    prior = CoordinateGridPrior(cylinder_coords(), 0.35, angles={"front": np.deg2rad(30)})
    plain, _ = _field(cylinder, prior)
    rs, _ = _field(cylinder, prior, ransac=True, ransac_iterations=10)
    inl = rs.diagnostics["ransac"]["inliers"]
    assert 2 not in inl and len(inl) >= 4  # view 2 is 'front'
    assert np.mean(_axial_error(cylinder, rs.power)) < np.mean(_axial_error(cylinder, plain.power))


def test_sharp_edges_are_hard_constraints():
    box = trimesh.creation.box().subdivide().subdivide()
    mesh = from_arrays(box.vertices, box.faces)
    prior = CoordinateGridPrior(lambda P: (P[..., 0] + P[..., 2], P[..., 1]), 0.2, blank=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fr, _ = _field(mesh, prior, res=64, sharp_edges=35.0)
    assert fr.hard_faces is not None and len(fr.hard_faces) > 0
    from crosslift.field.constraints import sharp_edge_constraints

    hf, hv, _ = sharp_edge_constraints(mesh.V, mesh.F, 35.0)
    assert np.allclose(fr.power[hf], hv)
