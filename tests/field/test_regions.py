"""Aligned regions of the geometry prior and the singularities each one costs (issue 19)."""

import numpy as np
import pytest
import trimesh

from crosslift.core.geometry import directions_to_power
from crosslift.core.topology import edge_topology
from crosslift.errors import InputError
from crosslift.field.power_field import rosy_angle_difference
from crosslift.field.regions import REGION_COST, face_regions, region_singularity_cost
from crosslift.mesh.load import from_arrays
from crosslift.pipeline import FieldOptions, geometric_field

AXES = np.r_[np.eye(3), -np.eye(3)]


def strip(k):
    """A row of ``k`` unit squares (two triangles each) along x."""
    x = np.arange(k + 1, dtype=np.float64)
    V = np.r_[np.c_[x, np.zeros(k + 1), np.zeros(k + 1)], np.c_[x, np.ones(k + 1), np.zeros(k + 1)]]
    i = np.arange(k)
    F = np.r_[np.c_[i, i + 1, i + k + 2], np.c_[i, i + k + 2, i + k + 1]]
    return V, F


def six_bumps(height=0.4, sigma=0.2):
    """A unit sphere with a short Gaussian bump on each axis (bumpy-cube's layout): each bump's
    flanks are anisotropic at the quad scale (radius about 2 quads)."""
    t = trimesh.creation.icosphere(subdivisions=4)
    V = np.asarray(t.vertices, np.float64)
    theta = np.arccos(np.clip(V @ AXES.T, -1.0, 1.0))
    return V * (1 + height * np.exp(-theta**2 / (2 * sigma**2)).sum(1))[:, None], np.asarray(t.faces)


def test_face_regions_are_the_edge_connected_parts_of_the_set():
    V, F = strip(6)
    topo = edge_topology(F, len(V))
    # squares 0-1 and 4-5 in the set: two regions of 4 triangles each, square 2-3 outside
    in_set = np.isin(np.r_[np.arange(6), np.arange(6)], [0, 1, 4, 5])
    labels = face_regions(topo, in_set)
    assert labels.max() == 1 and np.all(labels[~in_set] == -1)
    left, right = labels[[0, 1, 6, 7]], labels[[4, 5, 10, 11]]
    assert len(set(left)) == 1 and len(set(right)) == 1 and left[0] != right[0]


def test_singularities_count_for_the_nearest_region():
    V, F = strip(6)
    topo = edge_topology(F, len(V))
    in_set = np.isin(np.r_[np.arange(6), np.arange(6)], [0, 5])
    labels = face_regions(topo, in_set)
    # two +1/4 at the left end (x = 0, 1), one -1/4 in the middle nearer the right square
    # (x = 4): the left region adds 2, the right 1; the reference's +1/4 at x = 5 cancels that
    index = np.zeros(len(V))
    index[[0, 1, 4]] = [0.25, 0.25, -0.25]
    ref = np.zeros(len(V))
    ref[5] = 0.25
    rc = region_singularity_cost(V, F, topo, in_set, index, ref)
    added = {int(labels[0]): 2, int(labels[5]): 0}
    assert {k: int(rc.added[k]) for k in added} == added
    assert rc.area == pytest.approx([1.0, 1.0])
    # within a radius of half an edge the middle vertex counts for no region
    rc = region_singularity_cost(V, F, topo, in_set, index, ref, radius=0.5)
    assert rc.vertex_labels[3] == -1 and rc.added[labels[5]] == -1


def test_short_bumps_are_not_followed():
    m = from_arrays(*six_bumps())
    follow = geometric_field(m, "geometry", FieldOptions(geometry_region_cost=0))
    smooth = geometric_field(m, "smooth", FieldOptions())
    fr = geometric_field(m, "geometry", FieldOptions())
    s = follow.diagnostics["singularities"]
    # followed, each bump takes valence-3 vertices at its tip and valence-5 at its foot
    assert s["negative"] >= 12 and s["positive"] + s["negative"] >= 36
    r = fr.diagnostics["regions"]
    assert r["dropped"] >= 1 and r["dropped_added_defects"] >= 24
    # the bumps' area per added singularity is far below the default cost
    assert r["dropped_area_quads"] < REGION_COST * r["dropped_added_defects"] / 2
    # not followed: the smoothest field's singularities, all of index +1/4 (the sphere's 2 turns)
    got, want = fr.diagnostics["singularities"], smooth.diagnostics["singularities"]
    assert got["negative"] == 0 and got["positive"] == want["positive"] <= 8
    assert fr.diagnostics["aligned_area"] < 0.05 < follow.diagnostics["aligned_area"]


def test_a_long_capped_cylinder_is_followed():
    t = trimesh.creation.cylinder(radius=1.0, height=6.0, sections=64).subdivide_to_size(0.25)
    m = from_arrays(t.vertices, t.faces)
    fr = geometric_field(m, "geometry", FieldOptions())
    follow = geometric_field(m, "geometry", FieldOptions(geometry_region_cost=0))
    assert fr.diagnostics["regions"]["dropped"] == 0
    assert np.array_equal(fr.power, follow.power)
    # on the side (|z| < 2.5) the crosses follow the axis
    c = m.V[m.F].mean(1)
    side = np.abs(c[:, 2]) < 2.5
    axis = directions_to_power(m.V, m.F, np.tile([0.0, 0.0, 1.0], (len(m.F), 1)))
    err = np.rad2deg(rosy_angle_difference(fr.power[side], axis[side]))
    assert np.percentile(err, 95) < 3.0


def test_region_cost_option_is_checked_and_reaches_the_field_options():
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(InputError, match="region cost"):
            FieldOptions(geometry_region_cost=bad).validate()
    from crosslift.cli import build_parser
    from crosslift.cli.options import field_options

    o = field_options(build_parser().parse_args(["field", "m.obj", "-o", "o", "--geometry-region-cost", "0"]))
    assert o.geometry_region_cost == 0.0
    # the flag's default (written out: the command line does not import the numerics) is the library's
    o = field_options(build_parser().parse_args(["field", "m.obj", "-o", "o"]))
    assert o.geometry_region_cost == FieldOptions().geometry_region_cost == REGION_COST


def test_the_reference_on_a_decimated_copy_counts_the_spheres_turns_at_input_vertices():
    from crosslift.field.regions import proxy_reference_index
    from crosslift.mesh.simplify import decimate

    t = trimesh.creation.icosphere(subdivisions=4)
    V, F = np.asarray(t.vertices, np.float64), np.asarray(t.faces)
    ref = proxy_reference_index(V, F, decimate(V, F, 1500, compact=True))
    # Poincare-Hopf: the smoothest field's singularities on a sphere add up to 2 turns (eight
    # of +1/4 at most), each counted at an input vertex
    assert ref.shape == (len(V),) and ref.sum() == pytest.approx(2.0)
    assert 1 <= np.count_nonzero(ref) <= 8 and np.all(np.isin(np.round(4 * ref[ref > 0]), [1, 2, 3, 4, 8]))


def test_regions_judged_against_a_decimated_reference_are_the_same():
    m = from_arrays(*six_bumps())
    full = geometric_field(m, "geometry", FieldOptions(region_reference_faces=0))
    copy = geometric_field(m, "geometry", FieldOptions(region_reference_faces=m.n_faces // 3))
    assert "region_reference_faces" not in full.diagnostics
    assert 0 < copy.diagnostics["region_reference_faces"] <= m.n_faces // 3 + 10
    assert copy.diagnostics["regions"] == full.diagnostics["regions"] and copy.diagnostics["regions"]["dropped"] >= 1
    assert np.array_equal(copy.power, full.power)
    with pytest.raises(InputError, match="--region-reference-faces must be an integer >= 0"):
        FieldOptions(region_reference_faces=-1).validate()


@pytest.mark.slow
def test_the_geometry_field_of_a_large_mesh_solved_on_a_decimated_copy_follows_the_same_shape():
    from crosslift.core.geometry import face_areas
    from crosslift.pipeline import FIELD_COPY_TRIANGLES_PER_QUAD, field_copy
    from crosslift.progress import Progress
    from crosslift.quad.size import target_edge_length
    from crosslift.quad.working_mesh import quad_count

    t = trimesh.creation.torus(2.0, 0.7, 384, 128)
    m = from_arrays(t.vertices, t.faces)
    full = geometric_field(m, "geometry", FieldOptions(field_proxy_faces=0))
    fr = geometric_field(m, "geometry", FieldOptions(field_proxy_faces=40000))
    assert "field_copy_faces" not in full.diagnostics
    assert 30000 < fr.diagnostics["field_copy_faces"] <= 40000 and fr.power.shape == (m.n_faces,)
    # the input's singularities: none on a torus (Poincare-Hopf: 0 turns), as on the mesh itself
    assert fr.indices.shape == (m.n_vertices,) and np.count_nonzero(fr.indices) == np.count_nonzero(full.indices) == 0
    # the crosses follow the torus's circles as the field solved on the mesh itself does (mean
    # 0.83 deg apart: the copy's faces are 2.5 input faces in area)
    err = np.rad2deg(rosy_angle_difference(fr.power, full.power))
    assert np.average(err, weights=face_areas(m.V, m.F)) < 1.0 and np.percentile(err, 99) < 4.0
    # not made: a copy with fewer than a dozen triangles per default quad, or no smaller mesh
    quads = quad_count(m.V, m.F, target_edge_length(m.V, m.F))
    few = int(0.9 * FIELD_COPY_TRIANGLES_PER_QUAD * quads)
    assert field_copy(m, FieldOptions(field_proxy_faces=few), Progress(quiet=True)) is None
    assert field_copy(m, FieldOptions(field_proxy_faces=m.n_faces), Progress(quiet=True)) is None
    # nor where the input's own edges are named (vertex pairs, attribute lines)
    assert field_copy(m, FieldOptions(field_proxy_faces=40000, feature_edges=[[0, 1]]), Progress(quiet=True)) is None
    assert field_copy(m, FieldOptions(field_proxy_faces=40000), Progress(quiet=True)) is not None


def test_the_copy_and_dipole_flags_reach_the_field_options_with_the_librarys_defaults():
    from crosslift.cli import build_parser
    from crosslift.cli.options import field_options

    args = ["field", "m.obj", "-o", "o", "--field-proxy-faces", "0", "--region-reference-faces", "1000",
            "--geometry-dipole-radius", "2"]
    o = field_options(build_parser().parse_args(args))
    assert (o.field_proxy_faces, o.region_reference_faces, o.geometry_dipole_radius) == (0, 1000, 2.0)
    d = field_options(build_parser().parse_args(["field", "m.obj", "-o", "o"]))
    lib = FieldOptions()
    assert (d.field_proxy_faces, d.region_reference_faces, d.geometry_dipole_radius) == (
        lib.field_proxy_faces, lib.region_reference_faces, lib.geometry_dipole_radius)
    with pytest.raises(InputError, match="--field-proxy-faces must be an integer >= 0"):
        FieldOptions(field_proxy_faces=-5).validate()


def test_the_region_cost_counted_in_finer_quads_follows_the_bumps_the_default_drops():
    # six_bumps' bumps cost more singularities than their area in default quads buys; counted in
    # the quads of a remesh with 8 times as many, each is worth its singularities
    from crosslift.core.geometry import face_areas
    from crosslift.quad.size import target_edge_length

    m = from_arrays(*six_bumps())
    n0 = face_areas(m.V, m.F).sum() / target_edge_length(m.V, m.F) ** 2
    default = geometric_field(m, "geometry", FieldOptions())
    same = geometric_field(m, "geometry", FieldOptions(geometry_region_quads=int(round(n0))))
    fine = geometric_field(m, "geometry", FieldOptions(geometry_region_quads=int(8 * n0)))
    assert default.diagnostics["regions"]["dropped"] >= 1
    assert same.diagnostics["regions"]["dropped"] == default.diagnostics["regions"]["dropped"]
    assert fine.diagnostics["regions"]["dropped"] < default.diagnostics["regions"]["dropped"]
    assert fine.diagnostics["aligned_area"] > default.diagnostics["aligned_area"]
    with pytest.raises(InputError, match="region-quads"):
        FieldOptions(geometry_region_quads=0).validate()


def test_a_run_with_a_count_counts_the_region_cost_in_its_quads():
    from crosslift.pipeline.job import field_for_count, split_options
    from crosslift.pipeline.options import QuadOptions

    assert field_for_count(FieldOptions(), QuadOptions(quads=500)).geometry_region_quads == 500
    assert field_for_count(FieldOptions(), QuadOptions()).geometry_region_quads is None
    assert field_for_count(FieldOptions(geometry_region_quads=90), QuadOptions(quads=500)).geometry_region_quads == 90
    fopts, _ = split_options(None, None, {"quads": 700})
    assert fopts.geometry_region_quads == 700
