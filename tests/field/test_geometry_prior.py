"""The geometry prior: principal directions where the curvature is anisotropic at the quad scale,
the smoothest field elsewhere (issue 19)."""

import os
from itertools import pairwise

import numpy as np
import pytest
import synthetic
import trimesh

from crosslift.core.geometry import directions_to_power, face_areas, face_normals
from crosslift.errors import InputError
from crosslift.evaluate.alignment import alignment_errors
from crosslift.field.constraints import (
    GEOMETRY_STRENGTH,
    curvature_constraints,
    geometry_constraints,
    principal_curvatures,
)
from crosslift.field.power_field import rosy_angle_difference
from crosslift.mesh.load import from_arrays, load_mesh
from crosslift.pipeline import FieldOptions, geometric_field
from crosslift.quad.size import target_edge_length


def tangent_power(V, F, d):
    n = face_normals(V, F)
    return directions_to_power(V, F, d - np.einsum("ij,ij->i", d, n)[:, None] * n)


def errors_deg(a, b):
    return np.rad2deg(rosy_angle_difference(a, b))


def test_cylinder_field_follows_the_axis():
    m = from_arrays(*synthetic.open_cylinder(48, 24, 1.0, 3.0))
    fr = geometric_field(m, "geometry", FieldOptions())
    err = errors_deg(fr.power, tangent_power(m.V, m.F, np.tile([0, 0, 1.0], (len(m.F), 1))))
    # k2 = 0 everywhere: anisotropy 1 at every scale, the whole surface aligns
    assert fr.diagnostics["aligned_area"] > 0.9
    assert np.percentile(err, 95) < 2.0 and err.max() < 5.0
    assert not np.any(fr.indices != 0)


def test_torus_field_follows_the_principal_directions():
    R, r = 3.0, 1.0
    t = trimesh.creation.torus(R, r, 96, 32)
    m = from_arrays(t.vertices, t.faces)
    fr = geometric_field(m, "geometry", FieldOptions())
    c = m.V[m.F].mean(1)
    # the parallels (around the z axis) are a principal direction; with k1 = 1/r, the anisotropy
    # |k1 - k2| / (|k1| + |k2|) is >= (1 - r/(R + r)) / (1 + r/(R + r)) = 0.6 (outer equator)
    ring = np.c_[-c[:, 1], c[:, 0], np.zeros(len(c))]
    err = errors_deg(fr.power, tangent_power(m.V, m.F, ring))
    assert np.percentile(err, 90) < 3.0 and np.mean(err) < 2.0
    assert fr.diagnostics["singularities"]["index_sum"] == pytest.approx(0.0)
    assert fr.diagnostics["singularities"]["positive"] == 0


@pytest.mark.slow
def test_sphere_gets_the_smoothest_field():
    s = trimesh.creation.icosphere(4)
    m = from_arrays(s.vertices, s.faces)
    geo = geometric_field(m, "geometry", FieldOptions())
    smooth = geometric_field(m, "smooth", FieldOptions())
    # umbilic everywhere: no face has anisotropy at the quad scale ...
    assert geo.diagnostics["aligned_area"] < 0.01
    # ... so the field is the smoothest one, up to a global rotation (a constant phase of the power)
    rot = np.mean(geo.power * np.conj(smooth.power))
    assert abs(rot) > 0.999
    # Poincare-Hopf: the indices add up to the Euler characteristic 2; the smoothest 4-RoSy field
    # of a round sphere has its 8 singularities of +1/4 at the corners of a cube
    idx = geo.indices[geo.indices != 0]
    assert idx.sum() == pytest.approx(2.0)
    assert sorted(idx) == [0.25] * 8


def test_curvature_noise_is_not_followed():
    # a sphere with small bumps: the paper's per-face baseline sees principal directions on most
    # faces, all of them noise at the quad scale
    s = trimesh.creation.icosphere(4)
    rng = np.random.default_rng(0)
    V = s.vertices * (1 + 0.04 * rng.standard_normal(len(s.vertices)))[:, None]
    c = curvature_constraints(V, s.faces)
    assert len(c) > 0.8 * len(s.faces) and c.weights.mean() > 0.15
    h = target_edge_length(V, s.faces)
    g = geometry_constraints(V, s.faces, h)
    area = trimesh.Trimesh(V, s.faces, process=False).area_faces
    assert np.average(g.weight, weights=area) < 0.05
    assert np.all((g.weight >= 0) & (g.weight <= 1)) and np.all((g.anisotropy >= 0) & (g.anisotropy <= 1))


def test_geometry_options_are_checked():
    with pytest.raises(InputError, match="low < high"):
        FieldOptions(geometry_low=0.5, geometry_high=0.2).validate()
    V, F = synthetic.open_cylinder(8, 2)
    with pytest.raises(InputError, match="averaging length"):
        geometry_constraints(V, F, 0.0)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="alignment strength"):
            FieldOptions(geometry_strength=bad).validate()
        with pytest.raises(InputError, match="alignment strength"):
            geometry_constraints(V, F, 1.0, strength=bad)


def test_geometry_flags_reach_the_field_options():
    from crosslift.cli import build_parser
    from crosslift.cli.options import field_options

    args = build_parser().parse_args(["field", "m.obj", "-o", "o", "--prior", "geometry", "--geometry-low", "0.1",
                                      "--geometry-high", "0.3", "--geometry-scale", "2", "--geometry-strength", "2.5"])
    o = field_options(args)
    assert (o.geometry_low, o.geometry_high, o.geometry_scale, o.geometry_strength) == (0.1, 0.3, 2.0, 2.5)
    # the flag's default (written out: the command line does not import the numerics) is the library's
    o = field_options(build_parser().parse_args(["field", "m.obj", "-o", "o"]))
    assert o.geometry_strength == FieldOptions().geometry_strength == GEOMETRY_STRENGTH


def shape(name, request):
    """A torus, a capped cylinder or a mesh of the shared set (the test skips where it is absent)."""
    if name == "torus":
        t = trimesh.creation.torus(2.0, 0.7, 96, 32)
    elif name == "capped cylinder":  # anisotropic side, flat (isotropic) caps
        t = trimesh.creation.cylinder(radius=1.0, height=3.0, sections=64).subdivide_to_size(0.2)
    else:
        return load_mesh(os.path.join(request.getfixturevalue("shared_meshes"), name))
    return from_arrays(t.vertices, t.faces)


def alignment(m, prior, **opts):
    """(singularities, area-weighted 4-RoSy angle in degrees to the per-face principal directions
    on the faces where the curvature baseline's own weight is above 0.5), as
    benchmarks/geometry_prior.py measures it."""
    c = curvature_constraints(m.V, m.F)
    w = np.zeros(len(m.F))
    ref = np.zeros(len(m.F), complex)
    w[c.faces], ref[c.faces] = c.weights, c.values
    sel = w > 0.5
    fr = geometric_field(m, prior, FieldOptions(**opts))
    s = fr.diagnostics["singularities"]
    err = np.average(alignment_errors(fr.power[sel], ref[sel]), weights=face_areas(m.V, m.F)[sel])
    return s["positive"] + s["negative"], err


@pytest.mark.parametrize("name", ["torus", "capped cylinder", "screwdriver.off", "lilium.obj"])
def test_curvature_aligned_shapes_follow_the_principal_directions(name, request):
    # issue 19: on curvature-aligned shapes the geometry prior's field is no further from the
    # principal directions than the paper's curvature prior's by more than 0.5 degrees (measured:
    # screwdriver 4.44 against 4.09, lilium 3.27 against 3.20; with strength 1, 5.89 and 5.19)
    m = shape(name, request)
    _, curvature = alignment(m, "curvature")
    _, geometry = alignment(m, "geometry")
    assert geometry <= curvature + 0.5


@pytest.mark.slow
def test_strength_holds_the_aligned_parts(request):
    m = shape("screwdriver.off", request)
    errs = [alignment(m, "geometry", geometry_strength=x)[1] for x in (1.0, 2.0, 4.0, 8.0)]
    # the stronger the weight where the anisotropy is sure, the closer the field to the directions
    assert all(a > b for a, b in pairwise(errs))
    # and strength 1 (the curvature baseline's weight, faded by the anisotropy) is not close enough
    assert errs[0] > alignment(m, "curvature")[1] + 1.0


def test_strength_leaves_the_fringe_soft(request):
    m = shape("capped cylinder", request)
    cv = principal_curvatures(m.V, m.F)
    h = 0.3
    one = geometry_constraints(m.V, m.F, h, curvatures=cv, strength=1.0)
    four = geometry_constraints(m.V, m.F, h, curvatures=cv, strength=4.0)
    assert np.array_equal(one.constraints.faces, four.constraints.faces)
    s = one.weight[one.constraints.faces]
    ratio = four.constraints.weights / one.constraints.weights
    # where the anisotropy at the quad scale is sure (the cylinder's side) the full factor ...
    assert np.allclose(ratio[s == 1], 4.0) and np.sum(s == 1) > len(m.F) / 2
    # ... and where it fades towards the caps, little of it: the transition stays as it was
    fringe = s < 0.3
    assert fringe.any() and np.all(ratio[fringe] < 1.3) and np.all(ratio >= 1.0)


@pytest.mark.parametrize("name", ["bunny.off", pytest.param("bumpy-cube.obj", marks=pytest.mark.slow)])
def test_organic_shapes_keep_the_singularity_savings(name, request):
    # measured: bunny 70 -> 54, bumpy-cube 104 -> 56 singularities (curvature -> geometry)
    m = shape(name, request)
    assert alignment(m, "geometry")[0] <= 0.8 * alignment(m, "curvature")[0]
