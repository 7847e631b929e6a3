"""The seamless map: analytic cases (plane, cylinder, torus, sphere), errors and time limit."""

import numpy as np
import pytest
import scipy.sparse

from crosslift.core.geometry import directions_to_power, edge_transport, tangent_basis
from crosslift.core.topology import edge_indices, edge_topology
from crosslift.errors import InputError, TimeLimitError
from crosslift.field.power_field import smoothest_field
from crosslift.progress import Deadline
from crosslift.quad.comb import comb_field, find_singularities
from crosslift.quad.cut import cut_graph, cut_open, local_edge_index
from crosslift.quad.extract import extract_quads
from crosslift.quad.rounding import greedy_round, schur_complement
from crosslift.quad.seamless import (
    SeamlessSystem,
    build_seamless_system,
    collapse_close_pairs,
    integer_unknowns,
    parameterize,
)
from crosslift.quad.size import quad_size
from quad.helpers import (
    concatenate,
    constant_field,
    cylinder,
    euler_characteristic,
    grid_square,
    icosphere,
    shared_mesh,
    smooth_field,
    torus,
)


def test_square_grid_map_is_affine_and_integer_on_the_boundary():
    V, F = grid_square()
    p = parameterize(V, F, constant_field(V, F, [1, 0, 0]), h=0.1)
    uv = p.uv
    # grad u = x / h, grad v = y / h: uv is an affine image of xy with unit Jacobian / h
    xy = V[F][..., :2]
    d_uv = (uv - uv[:, :1]).reshape(-1, 2)
    d_xy = (xy - xy[:, :1]).reshape(-1, 2)
    assert np.allclose(d_uv, d_xy / 0.1, atol=1e-6)
    assert len(p.singular_vertices) == 0
    assert not p.flipped.any()
    # boundary vertices lie on integer iso-lines: x = 0 and 1 -> u integer, y = 0, 1 -> v integer
    on_x = np.isclose(xy[..., 0], 0) | np.isclose(xy[..., 0], 1)
    assert np.allclose(uv[..., 0][on_x], np.round(uv[..., 0][on_x]), atol=1e-6)


def test_cylinder_seam_transition_is_integer():
    V, F = cylinder()
    p = parameterize(V, F, constant_field(V, F, [0, 0, 1]), h=2 * np.pi / 20)
    assert p.diagnostics["seam_error"] < 1e-8
    cut = p.edge_translation[p.edge_translation != 0]
    assert len(cut) > 0
    assert np.allclose(cut.real, np.round(cut.real)) and np.allclose(cut.imag, np.round(cut.imag))
    # going once around is exactly 20 quads (2 pi / h) of the coordinate across the axis
    assert np.allclose(np.sort(np.abs(np.abs(cut) - 20)), 0, atol=1e-9)


def test_sphere_smoothest_field_has_eight_quarter_singularities_on_integer_points():
    V, F = icosphere(3)
    r = smoothest_field(V, F)
    p = parameterize(V, F, r.field)
    assert len(p.singular_vertices) == 8
    assert np.allclose(p.singular_indices, 0.25)
    assert p.diagnostics["singular_offgrid"] < 1e-9
    assert p.diagnostics["seam_error"] < 1e-8
    # Poincare-Hopf on the combed matchings: indices sum to chi = 2
    assert np.isclose(p.singular_indices.sum(), 2.0)


def test_torus_principal_field_is_singularity_free():
    V, F = torus()
    c = V[F].mean(1)
    d = np.c_[-c[:, 1], c[:, 0], np.zeros(len(c))]
    p = parameterize(V, F, directions_to_power(V, F, d), h=0.35)
    assert len(p.singular_vertices) == 0
    assert not p.flipped.any()
    assert p.diagnostics["seam_error"] < 1e-8


def test_errors():
    V, F = grid_square(4)
    with pytest.raises(InputError, match="faces"):
        parameterize(V, F, np.ones(3, complex))
    with pytest.raises(InputError, match="NaN"):
        parameterize(V, F, np.full(len(F), np.nan + 0j))
    with pytest.raises(InputError, match="scale"):
        quad_size(V, F, -1)
    Vs, Fs = icosphere(3)
    with pytest.raises(TimeLimitError, match="time limit"):
        parameterize(Vs, Fs, smoothest_field(Vs, Fs).field, time_limit=1e-9)


def check_transitions(p):
    """Across every interior edge of every face ``f`` (into ``g``) both shared corners satisfy
    ``uv_g = i^k uv_f + t``; ``k`` is the edge's matching, ``t`` an integer (0 off the cut)."""
    uv = p.uv_complex
    f, j = np.nonzero(p.neighbor >= 0)
    g, jg = p.neighbor[f, j], p.neighbor_edge[f, j]
    k, t = p.edge_rotation[f, j], p.edge_translation[f, j]
    # corner j of f (vertex a) is corner jg + 1 of g; corner j + 1 of f is corner jg of g
    assert np.array_equal(p.F[f, j], p.F[g, (jg + 1) % 3])
    assert np.allclose(uv[g, (jg + 1) % 3], (1j ** k) * uv[f, j] + t, atol=1e-8)
    assert np.allclose(uv[g, jg], (1j ** k) * uv[f, (j + 1) % 3] + t, atol=1e-8)
    assert np.array_equal(t, np.round(t.real) + 1j * np.round(t.imag))
    # the rotation is the matching of the edge, inverted from the other side
    assert np.array_equal(np.mod(k + p.edge_rotation[g, jg], 4), np.zeros(len(k)))
    # where both endpoints have one copy on either side the map is continuous
    cv = p.cut_vertex
    same_copy = (cv[f, j] == cv[g, (jg + 1) % 3]) & (cv[f, (j + 1) % 3] == cv[g, jg])
    assert np.all((k[same_copy] == 0) & (t[same_copy] == 0))
    return f, j


def test_transition_functions_hold_on_every_edge_of_the_sphere():
    V, F = icosphere(3)
    p = parameterize(V, F, smoothest_field(V, F).field)
    f, j = check_transitions(p)
    assert np.any(p.edge_rotation[f, j] != 0) and np.any(p.edge_translation[f, j] != 0)


def test_genus_three_surface(shared_meshes):
    # the docstring promises any genus: 3holes (genus 3) at about 1000 quads
    m = shared_mesh(shared_meshes, "3holes.off")
    p = parameterize(m.V, m.F, smoothest_field(m.V, m.F).field, target_quads=1000)
    assert p.singular_indices.sum() == pytest.approx(-4.0)  # chi = 2 - 2 g
    assert p.diagnostics["components"] == 1
    assert p.diagnostics["seam_error"] < 1e-8 and p.diagnostics["singular_offgrid"] == 0
    assert not p.flipped.any()
    check_transitions(p)
    q = extract_quads(p)
    assert q.is_manifold and not q.has_holes
    assert euler_characteristic(q.Q) == -4


def test_several_components_are_parameterized_each_on_its_own():
    V, F = concatenate(icosphere(3), torus())
    p = parameterize(V, F, smooth_field(V, F), h=0.3)
    assert p.diagnostics["components"] == 2
    on_sphere = p.singular_vertices < len(icosphere(3)[0])
    assert p.singular_indices[on_sphere].sum() == pytest.approx(2.0)
    assert p.singular_indices[~on_sphere].sum() == pytest.approx(0.0)
    assert not p.flipped.any()
    check_transitions(p)
    # no transition joins the two components
    f, j = np.nonzero(p.neighbor >= 0)
    assert np.array_equal(f < 1280, p.neighbor[f, j] < 1280)  # icosphere(3) has 1280 faces
    q = extract_quads(p)
    assert q.is_manifold and euler_characteristic(q.Q) == 2 + 0


def test_integer_unknowns_on_the_square_boundary_are_the_coordinates_across_it():
    V, F = grid_square(4)
    P4 = constant_field(V, F, [1, 0, 0])
    topo = edge_topology(F, len(V))
    loc = local_edge_index(F, topo)
    bx, by, _ = tangent_basis(V, F)
    cm = cut_open(F, topo, loc, topo.boundary.copy())
    is_int, (bca, bcb, bcoord) = integer_unknowns(V, F, topo, loc, bx, by, P4 ** 0.25, cm, np.zeros(len(V), bool))
    assert len(bca) == 16 and cm.n_copies == len(V)  # no interior cut on a disk
    x = V[cm.copy_vertex[bca]]
    y = V[cm.copy_vertex[bcb]]
    # edges along x (y constant) hold v: coordinate 1; edges along y hold u
    assert np.array_equal(bcoord == 1, np.isclose(x[:, 1], y[:, 1]))
    assert is_int.sum() == len(np.unique(np.r_[2 * bca + bcoord, 2 * bcb + bcoord]))


def seamless_system_of(V, F, P4, h):
    """The steps of :func:`parameterize` up to the seamless system, one by one."""
    topo = edge_topology(F, len(V))
    loc = local_edge_index(F, topo)
    ei = np.flatnonzero(topo.interior)
    f0, f1 = topo.edge_faces[ei, 0], topo.edge_faces[ei, 1]
    bx, by, _ = tangent_basis(V, F)
    ef, eg = edge_transport(V, F, topo, bx, by)
    comb = comb_field(P4, f0, f1, ef, eg)
    sing = find_singularities(V, F, topo, ei, comb.rho)
    cm = cut_open(F, topo, loc, cut_graph(topo, comb.is_tree, comb.matching, sing.singular | sing.on_boundary))
    system, info = build_seamless_system(V, F, topo, loc, comb, cm, sing, h, 0.5, True, Deadline(None))
    return system, info, cm


def test_seamless_system_solve_is_the_least_squares_optimum_and_flips_detect_a_mirror():
    V, F = icosphere(2)
    system, info, cm = seamless_system_of(V, F, smoothest_field(V, F).field, 0.3)
    assert system.n_integer == info["n_integer"] > 0 and system.n_free == info["n_unknowns"]
    factored = system.assemble(np.ones(len(F)), Deadline(None))
    Kz, rz = factored.K, factored.r
    S, rI = schur_complement(system, factored, Deadline(None))
    zI = greedy_round(S, rI, Deadline(None), 1e-9)
    z = np.zeros(system.n_free)
    z[system.ii] = zI
    z[system.ci] = system.solve_continuous(factored, zI)
    # the energy gradient vanishes in the continuous unknowns (up to the tiny ridge)
    grad = Kz @ z - rz
    assert np.abs(grad[system.ci]).max() < 1e-6 * np.abs(rz).max()
    uv, flipped = system.flips(z)
    assert len(uv) == cm.n_copies and not flipped.any()
    # the mirror image u - i v of a fold-free map has every triangle inverted: read through a
    # system whose free unknowns are the coordinates themselves
    c = cm.n_copies
    plain = SeamlessSystem.__new__(SeamlessSystem)
    plain.cut_vertex = system.cut_vertex
    eye, zero = scipy.sparse.identity(c), scipy.sparse.csr_matrix((c, c))
    plain.Pu = scipy.sparse.hstack([eye, zero]).tocsr()
    plain.Pv = scipy.sparse.hstack([zero, eye]).tocsr()
    assert not plain.flips(np.r_[uv.real, uv.imag])[1].any()
    assert plain.flips(np.r_[uv.real, -uv.imag])[1].all()
    # a face squeezed to a segment because two corners share one point is collapsed, not flipped
    f = 0
    a, b, _ = system.cut_vertex[f]
    squeezed = uv.copy()
    squeezed[b] = squeezed[a]
    flips = plain.flips(np.r_[squeezed.real, squeezed.imag])[1]
    assert not flips[f]


def test_the_time_limit_names_the_step_and_what_to_do():
    V, F = icosphere(2)
    with pytest.raises(TimeLimitError, match=r"quad meshing passed its time limit of 1e-09 s during "
                                             r"'comb field, matchings, singularities'; the field is kept"):
        parameterize(V, F, smoothest_field(V, F).field, time_limit=1e-9)
    lines = []
    p = parameterize(V, F, smoothest_field(V, F).field, progress=lines.append)
    assert [ln.split(":")[0] for ln in lines[:2]] == ["comb field, matchings, singularities", "cut to disk (" +
                                                       str(p.diagnostics["n_cut_edges"]) + " cut edges)"]
    assert set(p.timings) == {ln.rsplit(":", 1)[0] for ln in lines}


class Recorder:
    def __init__(self):
        self.constraints = []

    def add(self, terms):
        self.constraints.append(sorted(terms))


def test_close_singularities_are_pinned_to_one_point_along_their_shortest_path():
    V, F = grid_square(8)  # spacing 1/8; vertex (i, j) is 9 j + i
    topo = edge_topology(F, len(V))
    loc = local_edge_index(F, topo)
    cut_vertex = F.copy()  # a disk: one copy per vertex
    on_boundary = np.zeros(len(V), bool)
    on_boundary[topo.edges[topo.boundary].ravel()] = True
    index = np.zeros(len(V))
    index[[9 * 4 + 2, 9 * 4 + 4]] = [0.25, -0.25]  # two apart along a row
    index[[9 * 1 + 6, 9 * 2 + 6]] = [0.25, 0.5]     # would merge into +3/4: kept apart
    singular = index != 0
    rec = Recorder()
    n = collapse_close_pairs(V, topo, loc, cut_vertex, singular, index, on_boundary, 0.3, rec)
    assert n == 1
    # u and v of (2, 4) = (3, 4) = (4, 4): two path edges, two coordinates each
    pairs = {tuple(sorted((a // 2, b // 2))) for (a, _), (b, _) in rec.constraints}
    assert pairs == {(38, 39), (39, 40)} and len(rec.constraints) == 4
    assert all(sorted(c for _, c in t) == [-1.0, 1.0] for t in rec.constraints)
    # a path through the boundary is not taken
    index[:] = 0
    index[[1, 3]] = [0.25, -0.25]
    rec = Recorder()
    assert collapse_close_pairs(V, topo, loc, cut_vertex, index != 0, index, on_boundary, 0.3, rec) == 0
    assert rec.constraints == []


def _capped_cylinder_with_rims():
    """The barber pole's capped cylinder, a field aligned with its two rims (hard constraints)
    and the rims as vertex pairs."""
    from crosslift.examples import barber_pole
    from crosslift.field.constraints import sharp_edge_constraints
    from crosslift.field.power_field import PowerFieldSolver

    V, F, _, _ = barber_pole(sections=48, rings=24)
    hf, hv, edges = sharp_edge_constraints(V, F, 35.0)
    power = PowerFieldSolver(V, F).solve(hard_faces=hf, hard_values=hv).field
    return V, F, power, edge_topology(F, len(V)).edges[edges]


def _rim_coordinates(p, pairs):
    """Per rim edge, the |difference| of both coordinates between its ends (face side 0) and
    how far the smaller one's value is from an integer."""
    topo = edge_topology(p.F, len(p.V))
    loc = local_edge_index(p.F, topo)
    e = np.flatnonzero(np.isin(topo.edges[:, 0] * len(p.V) + topo.edges[:, 1],
                               pairs[:, 0] * len(p.V) + pairs[:, 1]))
    f, j = topo.edge_faces[e, 0], loc[e, 0]
    a, b = p.uv[f, j], p.uv[f, (j + 1) % 3]
    d = np.abs(a - b)
    k = np.argmin(d, axis=1)
    held = a[np.arange(len(e)), k]
    return d[np.arange(len(e)), k], np.abs(held - np.round(held))


def test_feature_edges_become_integer_iso_lines():
    V, F, power, rims = _capped_cylinder_with_rims()
    assert len(rims) == 2 * 48
    p = parameterize(V, F, power, h=0.25, feature_edges=rims)
    assert np.array_equal(np.sort(p.feature_edges), np.sort(edge_indices(edge_topology(F, len(V)), rims)))
    change, off = _rim_coordinates(p, rims)
    # along every rim edge one coordinate stays put, on an integer: the rim is a grid line
    assert change.max() < 1e-6 and off.max() < 1e-6
    q = extract_quads(p)
    assert q.is_manifold and len(q.Q) > 100
    # without them the same field's map crosses the rims (a sawtooth of quads)
    p0 = parameterize(V, F, power, h=0.25)
    change0, off0 = _rim_coordinates(p0, rims)
    assert off0.max() > 0.1
