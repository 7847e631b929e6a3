"""The geometry prior: principal directions where the curvature is anisotropic at the quad scale,
the smoothest field elsewhere (issue 19)."""

import numpy as np
import pytest
import synthetic
import trimesh

from crosslift.core.geometry import directions_to_power, face_normals
from crosslift.errors import InputError
from crosslift.field.constraints import curvature_constraints, geometry_constraints
from crosslift.field.power_field import rosy_angle_difference
from crosslift.mesh.load import from_arrays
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


def test_geometry_flags_reach_the_field_options():
    from crosslift.cli import build_parser
    from crosslift.cli.field_cmd import field_options

    args = build_parser().parse_args(["field", "m.obj", "-o", "o", "--prior", "geometry", "--geometry-low", "0.1",
                                      "--geometry-high", "0.3", "--geometry-scale", "2"])
    o = field_options(args)
    assert (o.geometry_low, o.geometry_high, o.geometry_scale) == (0.1, 0.3, 2.0)
